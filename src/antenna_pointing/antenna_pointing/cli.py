"""`antenna-pointing`: batch scenarios of the book's figures, and the tools below.

    antenna-pointing scenario list
    antenna-pointing scenario run NAME [--json] [--plot FILE]
    antenna-pointing tlc build RECORDING [-o TABLE]      (Ch. 13)
    antenna-pointing tune lqg [--axis az|el] ...          (Ch. 8.4.3)
    antenna-pointing identify RECORDING [--out MODEL.npz]  (Ch. 3)
    antenna-pointing record FILE.mcap / report FILE.mcap

Scenarios step the same core objects as the ROS nodes (plant, controller, trajectory),
deterministically and faster than real time. `--json` prints one JSON object
{"scenario": NAME, "metrics": {...}, "book": {...}, "kinds": {...}} (``kinds``: a compared metric
that is not a plain simulation result, core.scenarios.KINDS).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys


# -- bad input: one-line reasons (the tools print `error: REASON` and exit 2) ------------------

def exc_reason(exc: BaseException) -> str:
    """A one-line reason for an exception raised while reading or writing a file: its message,
    else (an empty message, e.g. mcap's EndOfFile) what its kind means."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    msg = ' '.join(str(exc).split())
    if isinstance(exc, EOFError) or type(exc).__name__ in ('EndOfFile', 'EOFError'):
        return 'unexpected end of file (empty or truncated)' + (f': {msg}' if msg else '')
    return msg or type(exc).__name__


def input_file_error(path) -> str | None:
    """Why `path` cannot be read as an input file (None if it is a readable, non-empty regular
    file)."""
    p = os.fspath(path)
    if not p:
        return 'no file given'
    if os.path.isdir(p):
        return 'is a directory'
    if not os.path.exists(p):
        return 'no such file'
    if not os.path.isfile(p):
        return 'not a regular file'
    if os.path.getsize(p) == 0:
        return 'empty file (0 bytes)'
    if not os.access(p, os.R_OK):
        return 'permission denied'
    return None


def check_input_file(path, what: str = 'file') -> str:
    """`path` as a string if it is a readable non-empty regular file, else ValueError
    "cannot read {what} '{path}': {reason}" (the wording of core.files)."""
    why = input_file_error(path)
    if why:
        raise ValueError(f'cannot read {what} {os.fspath(path)!r}: {why}')
    return os.fspath(path)


def _parent_error(p: str, real: str | None = None) -> str | None:
    """Why `p`'s directory (that of `real`, the file a symlink `p` names, when given) cannot
    take a new file; None if it can."""
    parent = os.path.dirname(os.path.abspath(p))
    name = os.path.dirname(p) or parent
    if real is not None and os.path.dirname(real) != os.path.realpath(parent):
        parent = os.path.dirname(real)
        name = f'{parent} (where {p} links to)'
    if not os.path.exists(parent):
        return f'directory {name!r} does not exist'
    if not os.path.isdir(parent):
        return f'{name!r} is not a directory'
    if not os.access(parent, os.W_OK | os.X_OK):
        return f'directory {name!r} is not writable'
    return None


def check_output_suffix(path, what: str, kind: str, suffixes: tuple,
                        bare_ok: bool = False) -> None:
    """Refuse, before any work, an output whose suffix the tool does not write (``suffixes``;
    without one, refused unless ``bare_ok``): ValueError "WHAT 'PATH': KIND is written as
    ...". A recording named x.txt was written as x.npz, over an .npz of that name, and
    `tune --out slew.csv` overwrote a recording with the YAML (audit helper-197, 8, 10)."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix in suffixes or (bare_ok and not suffix):
        return
    raise ValueError(f'{what} {os.fspath(path)!r}: {kind} is written as '
                     f'{" or ".join(suffixes)} (got {suffix or "no suffix"!r})')


def check_output_file(path, what: str = 'output file', inputs=()) -> str:
    """Refuse, before any work, an output file that cannot be written: a directory, an existing
    file that is not writable, a new file whose directory (of the file a symlink names) is
    missing (never created) or not writable, or one of the run's ``inputs`` (it would
    overwrite the data it is made from).  ValueError
    "cannot write {what} '{path}': {reason}"."""
    p = os.fspath(path)
    if not p:
        raise ValueError(f'cannot write {what}: no file name given')
    why = None
    same = [i for i in inputs if os.path.exists(p) and os.path.exists(i)
            and os.path.samefile(p, i)]
    if same:
        why = f'it is the input file {os.fspath(same[0])!r}'
    elif os.path.isdir(p):
        why = 'is a directory'
    elif p.endswith(os.sep):
        why = 'names a directory (ends with /), not a file'
    elif os.path.exists(p):
        # an existing file needs to be writable itself, not its directory: the writers open it
        # in place, and core.files.replace_atomically (a TLC table) renames a new one over it
        # in the directory of its real file, or, that directory not writable, copies it in
        # place (review helper-146, F1: the link's own directory was checked, the writer used
        # the real file's: a symlink to a writable table in a read-only directory passed the
        # check and failed after the build, one in a read-only directory was refused)
        if not os.access(p, os.W_OK):
            why = 'not writable'
    else:
        # a new file (a dangling symlink: the file it names) is made in its real directory
        why = _parent_error(p, os.path.realpath(p))
    if why:
        raise ValueError(f'cannot write {what} {p!r}: {why}')
    return p


def check_output_dir(path, what: str = 'output folder') -> str:
    """Refuse, before any work, an output folder that is not a directory or cannot be created
    (only the folder itself is created, not missing parents).  ValueError with the reason."""
    p = os.fspath(path)
    if not p:
        raise ValueError(f'cannot write {what}: no folder name given')
    why = None
    if os.path.exists(p):
        if not os.path.isdir(p):
            why = 'exists and is not a directory'
        elif not os.access(p, os.W_OK | os.X_OK):
            why = 'directory is not writable'
    else:
        why = _parent_error(p.rstrip(os.sep) or p)
    if why:
        raise ValueError(f'cannot write {what} {p!r}: {why}')
    return p


def check_positive(name: str, value, allow_zero: bool = False) -> None:
    """ValueError unless `value` is finite and > 0 (>= 0 with allow_zero)."""
    ok = value is not None and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f'{name} must be finite and {">= 0" if allow_zero else "> 0"} '
                         f'(got {value})')


def _jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ('inf' if x > 0 else '-inf')
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, 'item'):   # numpy scalar
        return _jsonable(x.item())
    return x


def _check_plot_path(path: str) -> None:
    """--plot: a writable file whose extension matplotlib can write (none = PNG)."""
    check_output_file(path, '--plot')
    ext = os.path.splitext(path)[1].lstrip('.').lower()
    if not ext:                       # matplotlib writes PATH.png
        check_output_file(path + '.png', '--plot')
    else:
        from matplotlib.backend_bases import FigureCanvasBase
        types = FigureCanvasBase.get_supported_filetypes()
        if ext not in types:
            raise ValueError(f'cannot write --plot {path!r}: unsupported image format .{ext} '
                             '(use one of '
                             + ', '.join(f'.{t}' for t in sorted(types)) + ')')


def _plot(result: dict, path: str) -> None:
    """The scenario's series, one axis per x quantity (``Scenario.series_x``: time, or the
    frequency, angle, gain the series is against; every plot said "time, s", the Davenport
    filter's frequency axis too, and Fig. 12.8's gain sweep shared the time axis of its error
    series: audit helper-197, 1)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from antenna_pointing.core import scenario_index
    from antenna_pointing.core.files import replace_atomically
    series = result.get('series') or {}
    sc = scenario_index.SCENARIOS.get(result['scenario'])
    groups: dict[tuple[str, str], list[str]] = {}
    for name in series:
        groups.setdefault(sc.x_of(name) if sc else ('time, s', 'linear'), []).append(name)
    groups = groups or {('time, s', 'linear'): []}
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 5 if len(groups) == 1 else
                                                      3.2 * len(groups)), squeeze=False)
    for ax, ((xlabel, xscale), names) in zip(axes[:, 0], groups.items()):
        for name in names:
            ax.plot(series[name]['t'], series[name]['y'], label=name)
        ax.set_xlabel(xlabel)
        ax.set_xscale(xscale)
        ax.grid(True, alpha=0.3)
        if names:
            ax.legend(fontsize=8)
    axes[0, 0].set_title(result['scenario'])
    fig.tight_layout()
    ext = os.path.splitext(path)[1].lstrip('.').lower()
    # atomically: saved in place, a full disk left a truncated image (audit helper-197, 2);
    # without an extension matplotlib wrote PATH.png, as it still does
    with replace_atomically(path if ext else path + '.png', binary=True) as fh:
        fig.savefig(fh, format=ext or 'png', dpi=90)
    plt.close(fig)


def cmd_scenario(args) -> int:
    from antenna_pointing.core import scenario_index as scenarios
    if args.action == 'list':
        if args.name:
            print(f'error: scenario list takes no name (got {args.name!r}); to run one: '
                  f'antenna-pointing scenario run {args.name}', file=sys.stderr)
            return 2
        for name in scenarios.list_scenarios():
            print(f'{name:32s} {scenarios.SCENARIOS[name].description}')
        return 0
    if not args.name:
        print('error: scenario run needs a NAME (see: antenna-pointing scenario list)',
              file=sys.stderr)
        return 2
    if args.plot:
        try:
            _check_plot_path(args.plot)
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
    # the name is checked before the run: a KeyError raised inside a valid scenario (a bug)
    # read "unknown scenario NAME" beside NAME in the list of valid ones (audit rec-9); an
    # exception of the run is its own traceback
    if args.name not in scenarios.SCENARIOS:
        print(f'error: unknown scenario {args.name!r}; valid: '
              + ', '.join(scenarios.list_scenarios()), file=sys.stderr)
        return 2
    result = scenarios.run_scenario(args.name)
    if args.plot:
        try:
            _plot(result, args.plot)
        except (OSError, ValueError) as exc:     # e.g. the folder removed during the run
            print(f'error: cannot write --plot {args.plot!r}: {exc_reason(exc)}',
                  file=sys.stderr)
            return 2
    out = {'scenario': result['scenario'], 'metrics': _jsonable(result['metrics']),
           'book': _jsonable(result['book']), 'kinds': result['kinds']}
    if args.json:
        print(json.dumps(out))
    else:
        print(f'scenario {out["scenario"]}')
        for k, v in out['metrics'].items():
            book = out['book'].get(k, '')
            kind = out['kinds'].get(k)
            print(f'  {k:40s} {v!s:>24s}   book: {book}' + (f' ({kind})' if kind else ''))
        if result.get('notes'):
            print('notes:', result['notes'])
    return 0


#: subcommand -> (module with main(argv), argv prefix, help)
TOOLS = {
    'tlc': ('antenna_pointing.tlc_cli', [], 'track-level compensation table: tlc build RECORDING'),
    'tune': ('antenna_pointing.tune_cli', [], 'LQG fine tuning (Ch. 8.4.3): tune lqg'),
    'identify': ('antenna_pointing.ident_cli', ['identify'],
                 'system identification (Ch. 3): identify RECORDING [--out MODEL.npz]'),
    'ident': ('antenna_pointing.ident_cli', [], 'ident simulate-test OUT.npz (a white-noise test '
              'on the simulated antenna)'),
    'record': ('antenna_pointing.record', [], 'record FILE.mcap: the loop topics to MCAP'),
    'report': ('antenna_pointing.report', [], 'report FILE.mcap: book-style figures'),
}


def main(argv=None) -> int:
    """The command line; a reader that closes the pipe (``scenario list | head -1``) ends it
    quietly with 141, as a Unix tool (it was a BrokenPipeError traceback: audit helper-197,
    5)."""
    try:
        return _main(argv)
    except BrokenPipeError:
        fd = os.open(os.devnull, os.O_WRONLY)   # (the flush at exit would raise again)
        os.dup2(fd, sys.stdout.fileno())
        return 141


def _main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in TOOLS:
        import importlib
        try:
            tool = importlib.import_module(TOOLS[argv[0]][0])
        except ModuleNotFoundError:
            print(f'error: {argv[0]} is not available in this installation', file=sys.stderr)
            return 2
        return tool.main(TOOLS[argv[0]][1] + argv[1:])
    ap = argparse.ArgumentParser(prog='antenna-pointing', description=__doc__.splitlines()[0],
                                 epilog='tools: ' + '; '.join(f'{k}: {v[2]}'
                                                              for k, v in TOOLS.items()))
    sub = ap.add_subparsers(dest='command', required=True)
    sc = sub.add_parser('scenario', help='batch scenarios of the book figures')
    sc.add_argument('action', choices=('list', 'run'))
    sc.add_argument('name', nargs='?')
    sc.add_argument('--json', action='store_true', help='print one JSON object')
    sc.add_argument('--plot', metavar='FILE', help='write a PNG of the scenario series')
    sc.set_defaults(func=cmd_scenario)
    for name, (_, _, about) in TOOLS.items():   # (dispatched above: listed in the usage and
        sub.add_parser(name, help=about, add_help=False)   # "choose from": helper-197, 6)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == '__main__':
    raise SystemExit(main())
