"""`antenna-pointing`: batch scenarios of the book's figures (and, later, tools).

    antenna-pointing scenario list
    antenna-pointing scenario run NAME [--json] [--plot FILE]
    antenna-pointing tlc build RECORDING [-o TABLE]      (Ch. 13)
    antenna-pointing tune lqg [--axis az|el] ...          (Ch. 8.4.3)
    antenna-pointing identify RECORDING [--out MODEL.npz]  (Ch. 3)
    antenna-pointing record FILE.mcap / report FILE.mcap

Scenarios step the same core objects as the ROS nodes (plant, controller, trajectory),
deterministically and faster than real time. `--json` prints one JSON object
{"scenario": NAME, "metrics": {...}, "book": {...}}.
"""
from __future__ import annotations

import argparse
import json
import math
import sys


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


def _plot(result: dict, path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    series = result.get('series') or {}
    fig, ax = plt.subplots(figsize=(9, 5))
    for name, s in series.items():
        ax.plot(s['t'], s['y'], label=name)
    ax.set_xlabel(series and next(iter(series.values())).get('xlabel', 'time, s') or 'time, s')
    ax.set_title(result['scenario'])
    ax.grid(True, alpha=0.3)
    if series:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def cmd_scenario(args) -> int:
    from antenna_pointing.core import scenario_index as scenarios
    if args.action == 'list':
        for name in scenarios.list_scenarios():
            print(f'{name:32s} {scenarios.SCENARIOS[name].description}')
        return 0
    if not args.name:
        print('error: scenario run needs a NAME (see: antenna-pointing scenario list)',
              file=sys.stderr)
        return 2
    try:
        result = scenarios.run_scenario(args.name)
    except KeyError:
        print(f'error: unknown scenario {args.name!r}; valid: '
              + ', '.join(scenarios.list_scenarios()), file=sys.stderr)
        return 2
    if args.plot:
        _plot(result, args.plot)
    out = {'scenario': result['scenario'], 'metrics': _jsonable(result['metrics']),
           'book': _jsonable(result['book'])}
    if args.json:
        print(json.dumps(out))
    else:
        print(f'scenario {out["scenario"]}')
        for k, v in out['metrics'].items():
            book = out['book'].get(k, '')
            print(f'  {k:40s} {v!s:>24s}   book: {book}')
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
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == '__main__':
    raise SystemExit(main())
