"""launch/pointing.launch.py against the nodes it starts.

`launch` and `launch_ros` are not on PyPI, so the launch file runs here against recording
stand-ins of the five names it imports; what is checked is what the file hands to them: that
every node it starts is a console script, that every parameter override it passes is a
parameter of that node, of the node's type, and that every launch argument is declared with a
default of the type it is read as (launch_ros reads an untyped argument by YAML rules).
"""
from __future__ import annotations

import importlib.util
import re
import sys
import tomllib
import types
from pathlib import Path

import pytest

from antenna_pointing import docs
from antenna_pointing.nodes import common

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'src' / 'antenna_pointing' / 'launch' / 'pointing.launch.py'


class _Rec:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(_Rec):
    pass


class ParameterValue(_Rec):
    pass


def _stub_modules():
    mods = {}
    for name in ('launch', 'launch.actions', 'launch.substitutions', 'launch_ros',
                 'launch_ros.actions', 'launch_ros.parameter_descriptions',
                 'ament_index_python', 'ament_index_python.packages'):
        mods[name] = types.ModuleType(name)
    mods['launch'].LaunchDescription = _Rec
    mods['launch.actions'].DeclareLaunchArgument = type('DeclareLaunchArgument', (_Rec,), {})
    mods['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    mods['launch_ros.actions'].Node = type('Node', (_Rec,), {})
    mods['launch_ros.parameter_descriptions'].ParameterValue = ParameterValue
    mods['ament_index_python.packages'].get_package_share_directory = \
        lambda pkg: f'/opt/share/{pkg}'
    return mods


@pytest.fixture(scope='module')
def description(request):
    saved = {k: sys.modules.get(k) for k in _stub_modules()}
    sys.modules.update(_stub_modules())
    try:
        spec = importlib.util.spec_from_file_location('pointing_launch', LAUNCH_FILE)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        entities = mod.generate_launch_description().args[0]
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    args = {e.args[0]: e.kwargs['default_value'] for e in entities
            if type(e).__name__ == 'DeclareLaunchArgument'}
    nodes = [e for e in entities if type(e).__name__ == 'Node']
    return args, nodes


def _console_scripts():
    setup_py = (ROOT / 'src' / 'antenna_pointing' / 'setup.py').read_text()
    from_setup = set(re.findall(r"'([\w-]+) = antenna_pointing\.", setup_py))
    pyproject = tomllib.loads((ROOT / 'pyproject.toml').read_text())
    return from_setup, set(pyproject['project']['scripts'])


def _typed(value_type, text):
    """What launch_ros makes of a typed argument's text (perform_typed_substitution)."""
    if value_type is bool:
        assert text.lower() in ('true', 'false'), text
        return text.lower() == 'true'
    return value_type(text)


def test_launch_starts_the_six_nodes_as_console_scripts(description):
    _, nodes = description
    executables = [n.kwargs['executable'] for n in nodes]
    assert sorted(executables) == sorted(docs.NODE_MODULES)
    from_setup, from_pyproject = _console_scripts()
    assert set(executables) <= from_setup
    assert set(executables) <= from_pyproject
    for n in nodes:
        assert n.kwargs['package'] == 'antenna_pointing'
        assert n.kwargs['name'] == n.kwargs['executable']
        params_file, overrides = n.kwargs['parameters']
        assert params_file.args == ('params_file',)


def test_launch_overrides_are_parameters_of_the_node_of_its_type(description):
    args, nodes = description
    used = {'params_file'}
    for n in nodes:
        node = n.kwargs['executable']
        specs = {s.name: s for s in docs.node_params(node)}
        _, overrides = n.kwargs['parameters']
        for name, value in overrides.items():
            assert name in specs, f'{node} has no parameter {name!r}'
            want = type(specs[name].default)
            if isinstance(value, ParameterValue):
                (cfg,) = value.args
                arg = cfg.args[0]
                used.add(arg)
                assert value.kwargs['value_type'] is want, (node, name)
                assert arg in args, f'launch argument {arg!r} is not declared'
                default = _typed(want, args[arg])
                assert type(default) is want
            else:
                assert not isinstance(value, LaunchConfiguration), \
                    f'{node}.{name}: an untyped launch argument is read by YAML rules'
                assert type(value) is want, (node, name)
                default = value
            if specs[name].min is not None:
                assert specs[name].min <= default <= specs[name].max, (node, name, default)
            if name == 'lockstep_wait_for':
                inputs = importlib.import_module(docs.NODE_MODULES[node]).LOCKSTEP_INPUTS
                assert common.parse_wait_for(value, inputs)     # raises on an unknown input
    assert used == set(args), 'declared but unused launch arguments'
