"""The console scripts of `pip install .` and the `antenna-pointing scenario` CLI."""
import json
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest

SCRIPTS = ('antenna-pointing', 'velocity_loop_plant', 'position_controller', 'trajectory_predict',
           'wind_disturbance', 'rf_sensor', 'tlc_lookup')


@pytest.mark.parametrize('name', SCRIPTS)
def test_console_script_installed(name):
    eps = {ep.name: ep for ep in entry_points(group='console_scripts')}
    assert name in eps, f'{name} is not an installed console script'
    assert callable(eps[name].load())
    assert (Path(sys.executable).parent / name).exists()


def test_scenario_list_and_run_json():
    exe = str(Path(sys.executable).parent / 'antenna-pointing')
    out = subprocess.run([exe, 'scenario', 'list'], capture_output=True, text=True, check=True)
    assert 'fig11_6_cpp_large_step' in out.stdout
    out = subprocess.run([exe, 'scenario', 'run', 'fig11_6_cpp_large_step', '--json'],
                         capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert res['scenario'] == 'fig11_6_cpp_large_step'
    assert set(res) == {'scenario', 'metrics', 'book'}
    assert res['metrics']['max_rate_deg_s'] == pytest.approx(res['book']['max_rate_deg_s'], rel=0.3)


def test_unknown_scenario_is_a_clear_error():
    exe = str(Path(sys.executable).parent / 'antenna-pointing')
    out = subprocess.run([exe, 'scenario', 'run', 'nope'], capture_output=True, text=True)
    assert out.returncode == 2 and 'unknown scenario' in out.stderr
