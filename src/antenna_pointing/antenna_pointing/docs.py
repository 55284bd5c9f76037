"""The README's parameter tables (from the nodes' own declarations) and scenario results.

    python -m antenna_pointing.docs              # print the parameter tables
    python -m antenna_pointing.docs --readme     # rewrite README.md's parameter tables
    python -m antenna_pointing.docs --readme --scenarios   # ... and the scenario results
                                                           # (runs every scenario)

A node module that cannot be imported (no rclpy) is refused, exit 2, README.md untouched
(it wrote empty tables: audit helper-161, M2). test/test_docs.py checks that README.md lists
every declared parameter.
"""
from __future__ import annotations

import importlib

NODE_MODULES = {
    'velocity_loop_plant': 'antenna_pointing.nodes.velocity_loop_plant',
    'position_controller': 'antenna_pointing.nodes.position_controller',
    'trajectory_predict': 'antenna_pointing.nodes.trajectory_predict',
    'wind_disturbance': 'antenna_pointing.nodes.wind_disturbance',
    'rf_sensor': 'antenna_pointing.nodes.rf_sensor',
    'tlc_lookup': 'antenna_pointing.nodes.tlc_lookup',
}


def node_params(node: str):
    """Every parameter the node declares: its module's ``ALL_PARAMS`` (the list the node hands
    to its ParameterBridge), or None without ROS (:func:`import_error` says why)."""
    try:
        mod = importlib.import_module(NODE_MODULES[node])
    except ImportError:          # incl. a missing shared library of a ROS build
        return None
    return list(mod.ALL_PARAMS)


def import_error(node: str) -> str | None:
    """Why the node's module cannot be imported (None if it can)."""
    try:
        importlib.import_module(NODE_MODULES[node])
    except ImportError as exc:
        return str(exc)
    return None


def _range(s) -> str:
    if s.choices:
        return ' / '.join(str(c) for c in s.choices)
    if s.min is None and s.max is None:
        return ''
    return f'[{_num(s.min)}, {_num(s.max)}]'


def _num(v) -> str:
    """A number as a user would type it back: ints exact, floats to 12 digits (``:g`` gave
    1.76723e+09 for the lock-step epoch 1767225600, 4400 s off when copied)."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    return f'{v:.12g}'


def _fmt_default(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_fmt_default(x) for x in v) + ']'
    return _num(v)


def table(node: str) -> str:
    specs = node_params(node)
    if specs is None:
        return ''
    lines = [f'#### `{node}`', '', '| parameter | default | range | description |',
             '|---|---|---|---|']
    for s in specs:
        default = _fmt_default(s.default)
        ro = ' (read-only: set at start)' if s.read_only else ''
        lines.append(f'| `{s.name}` | {default} | {_range(s)} | {s.description}{ro} |')
    return '\n'.join(lines) + '\n'


def scenario_table() -> str:
    import json
    from antenna_pointing.cli import _jsonable
    from antenna_pointing.core.scenario_index import SCENARIOS
    lines = ['| scenario | metric | this suite | book | kind |', '|---|---|---|---|---|']
    for name, sc in SCENARIOS.items():
        r = sc.run()
        m, b = _jsonable(r['metrics']), _jsonable(r['book'])
        kinds = r['kinds']              # (Scenario.run checks them against KINDS)
        first = True
        for k, v in m.items():
            if k not in b:
                continue
            fmt = lambda x: (f'{x:.4g}' if isinstance(x, float) else json.dumps(x))  # noqa: E731
            lines.append(f'| {name if first else ""} | `{k}` | {fmt(v)} | {fmt(b[k])} | '
                         f'{kinds.get(k, "")} |')
            first = False
    return '\n'.join(lines) + '\n'


def params_section() -> str:
    """The README's parameter tables (between ``<!-- params:begin/end -->``)."""
    return '\n'.join(t for t in (table(n) for n in NODE_MODULES) if t)


def _replace(text: str, tag: str, body: str) -> str:
    begin, end = f'<!-- {tag}:begin -->', f'<!-- {tag}:end -->'
    i, j = text.index(begin) + len(begin), text.index(end)
    return text[:i] + '\n' + body + text[j:]


def main(argv=None) -> int:
    """Exit 0 done, 2 refused (one ``error:`` line on stderr, README.md untouched)."""
    import sys
    from pathlib import Path
    from antenna_pointing.core.files import replace_atomically
    argv = sys.argv[1:] if argv is None else argv
    unknown = [a for a in argv if a not in ('--readme', '--scenarios')]
    if unknown or ('--scenarios' in argv and '--readme' not in argv):
        # (`--scenarios` without --readme was silently ignored: audit helper-161, M2)
        print(f'error: unknown arguments {unknown}' if unknown else
              'error: --scenarios only with --readme', file=sys.stderr)
        print('usage: python -m antenna_pointing.docs [--readme [--scenarios]]', file=sys.stderr)
        return 2
    # a node module that cannot be imported (no rclpy, a missing dependency) gave no table:
    # --readme wrote empty parameter tables, exit 0 (audit helper-161, M2)
    failed = {n: why for n in NODE_MODULES for why in (import_error(n),) if why}
    if failed:
        print('error: cannot import the node module(s) '
              + '; '.join(f'{NODE_MODULES[n]} ({why})' for n, why in failed.items())
              + (': README.md left as it is' if '--readme' in argv else ''), file=sys.stderr)
        return 2
    tables = params_section()
    if '--readme' not in argv:
        print(tables)
        return 0
    readme = Path('README.md')
    text = _replace(readme.read_text(), 'params', tables)
    if '--scenarios' in argv:
        text = _replace(text, 'scenarios', scenario_table())
    with replace_atomically(readme) as f:     # (the old README whole until the new one is)
        f.write(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
