"""The console scripts of `pip install .` and the `antenna-pointing scenario` CLI."""
import json
import os
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest

from cli_checks import one_line_error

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
    assert set(res) == {'scenario', 'metrics', 'book', 'kinds'}
    assert res['kinds'] == {'max_rate_deg_s': 'limit', 'max_accel_deg_s2': 'limit'}
    assert res['metrics']['max_rate_deg_s'] == pytest.approx(res['book']['max_rate_deg_s'], rel=0.3)


def test_unknown_scenario_is_a_clear_error():
    exe = str(Path(sys.executable).parent / 'antenna-pointing')
    out = subprocess.run([exe, 'scenario', 'run', 'nope'], capture_output=True, text=True)
    assert out.returncode == 2 and 'unknown scenario' in out.stderr


def test_a_keyerror_inside_a_scenario_is_not_an_unknown_scenario(capsys, monkeypatch):
    """Audit rec-9: `except KeyError` around the run turned a bug inside a valid scenario (a
    missing dict key) into "unknown scenario 'NAME'; valid: ... NAME ..." and hid it."""
    from antenna_pointing import cli
    from antenna_pointing.core import scenario_index

    def buggy(name):
        assert name in scenario_index.SCENARIOS
        return {}['metrics']
    monkeypatch.setattr(scenario_index, 'run_scenario', buggy)
    with pytest.raises(KeyError, match='metrics'):
        cli.main(['scenario', 'run', 'fig5_5_steady_torque'])
    assert 'unknown scenario' not in capsys.readouterr().err
    assert cli.main(['scenario', 'run', 'nope']) == 2              # a wrong name still is
    one_line_error(capsys, "unknown scenario 'nope'", 'fig5_5_steady_torque')


def test_scenario_list_takes_no_name(capsys):
    from antenna_pointing import cli
    assert cli.main(['scenario', 'list', 'extra']) == 2          # (it was silently ignored)
    assert "scenario list takes no name (got 'extra')" in capsys.readouterr().err


# -- bad input: one-line errors, exit 2, output paths refused before the work -------------------



def test_exc_reason_is_never_empty():
    from antenna_pointing.cli import exc_reason
    EndOfFile = type('EndOfFile', (Exception,), {})      # mcap's, with an empty message
    assert 'end of file' in exc_reason(EndOfFile())
    assert 'end of file' in exc_reason(EOFError('No data left in file'))
    assert exc_reason(KeyError()) == 'KeyError'
    assert exc_reason(ValueError('a\nb')) == 'a b'


def _file(name, data=b''):
    def make(d):
        (d / name).write_bytes(data)
        return d / name
    return make


def _somedir(d):
    (d / 'SOMEDIR').mkdir()
    return str(d / 'SOMEDIR') + '/'


@pytest.mark.parametrize('make, reason', [
    (_file('EMPTY.npz'), 'empty file'),
    (lambda d: Path('/dev/null'), 'not a regular file'),
    (_somedir, 'is a directory'),
    (_file('x.json', b'{}'), 'unsupported format .json'),
    (_file('empty.mcap'), 'empty file'),
    (_file('bad.npz', b't,u,y\n'), 'not an .npz archive'),
    (_file('junk.mcap', b'junk' * 20), 'invalid magic'),
    (lambda d: d / 'missing.csv', 'no such file'),
])
def test_identify_bad_recording_is_aone_line_error(tmp_path, capsys, make, reason):
    from antenna_pointing import cli
    path = make(tmp_path)
    assert cli.main(['identify', str(path)]) == 2
    one_line_error(capsys, str(path), reason)


def test_identify_refuses_bad_output_paths_before_loading(tmp_path, capsys, monkeypatch):
    from antenna_pointing import cli, ident_cli

    def no_load(*a, **k):
        raise AssertionError('the recording was loaded before the output paths were checked')
    monkeypatch.setattr(ident_cli, 'load_recording', no_load)
    rec = tmp_path / 'rec.npz'
    rec.write_bytes(b'x')
    missing = tmp_path / 'nonexistent_dir'
    for argv, words in ((['--out', str(missing / 'm.npz')], ('--out', 'does not exist')),
                        (['--out', str(tmp_path)], ('--out', 'is a directory')),
                        (['--plots', str(missing / 'p')], ('--plots', 'does not exist')),
                        (['--plots', str(rec)], ('--plots', 'not a directory'))):
        assert cli.main(['identify', str(rec), *argv]) == 2
        one_line_error(capsys, *words)
    assert not missing.exists()


def test_scenario_plot_path_checked_before_running(tmp_path, capsys, monkeypatch):
    from antenna_pointing import cli
    from antenna_pointing.core import scenario_index

    def no_run(name):
        raise AssertionError('the scenario ran before --plot was checked')
    monkeypatch.setattr(scenario_index, 'run_scenario', no_run)
    for plot, words in ((tmp_path / 'nonexistent_dir' / 'x.png', ('--plot', 'does not exist')),
                        (tmp_path, ('--plot', 'is a directory')),
                        (tmp_path / 'x.xyz', ('--plot', 'unsupported image format .xyz'))):
        assert cli.main(['scenario', 'run', 'fig7_7_pi_flexible', '--plot', str(plot)]) == 2
        one_line_error(capsys, *words)


@pytest.fixture(scope='module')
def slew_recording(tmp_path_factory):
    from antenna_pointing import tlc_cli
    path = tmp_path_factory.mktemp('slew') / 'slew.csv'
    assert tlc_cli.main(['simulate-slew', str(path), '--rate-hz', '1']) == 0
    return path


@pytest.mark.parametrize('cutoff', ['-1', '0', 'nan', 'inf'])
def test_tlc_build_refuses_a_nonpositive_cutoff(slew_recording, tmp_path, capsys, cutoff):
    from antenna_pointing import cli
    out = tmp_path / 't.csv'
    assert cli.main(['tlc', 'build', str(slew_recording), '--cutoff=' + cutoff,
                     '-o', str(out)]) == 2
    one_line_error(capsys, '--cutoff', '> 0')
    assert not out.exists()


def test_tlc_build_refuses_a_missing_output_folder(slew_recording, tmp_path, capsys):
    from antenna_pointing import cli
    out = tmp_path / 'nonexistent_dir' / 't.csv'
    assert cli.main(['tlc', 'build', str(slew_recording), '-o', str(out)]) == 2
    one_line_error(capsys, str(out), 'does not exist')


def _deny(monkeypatch, denied: Path, mode: int):
    """The os.access answer of a user without `mode` on `denied` (the tests run as root, for
    whom every file is readable and writable)."""
    real = os.access

    def access(p, m, *a, **k):
        if os.path.abspath(os.fspath(p)) == str(denied.resolve()) and m & mode:
            return False
        return real(p, m, *a, **k)
    monkeypatch.setattr(os, 'access', access)


def test_permission_denied_paths_are_one_line_errors(tmp_path, capsys, monkeypatch):
    """An unreadable input and an unwritable output or output folder are refused before any
    work, with the reason; an open that fails all the same (the permission taken away
    after the check) is one error line too."""
    from antenna_pointing import cli, ident_cli, tlc_cli
    rec = tmp_path / 'rec.npz'
    rec.write_bytes(b'x')
    with monkeypatch.context() as m:
        _deny(m, rec, os.R_OK)
        assert cli.main(['identify', str(rec)]) == 2
        one_line_error(capsys, str(rec), 'permission denied')
    locked = tmp_path / 'locked'
    locked.mkdir()
    with monkeypatch.context() as m:
        _deny(m, locked, os.W_OK)
        assert tlc_cli.main(['simulate-slew', str(locked / 's.csv')]) == 2
        one_line_error(capsys, 'not writable')
    out = tmp_path / 'old.npz'
    out.write_bytes(b'')
    with monkeypatch.context() as m:
        _deny(m, out, os.W_OK)
        assert cli.main(['identify', str(rec), '--out', str(out)]) == 2
        one_line_error(capsys, '--out', 'not writable')

    def refused(*a, **k):
        raise PermissionError(13, 'Permission denied')
    good = tmp_path / 'good.npz'
    good.write_bytes(b'PK\x05\x06' + b'\x00' * 18)          # an empty zip: passes the checks
    with monkeypatch.context() as m:
        m.setattr(np, 'load', refused)
        assert ident_cli.main(['identify', str(good)]) == 2
        one_line_error(capsys, 'Permission denied')


# -- audit helper-197 -----------------------------------------------------------------------------
def _failing_midway(real):
    """`real(...)`, then ENOSPC after it wrote part of its bytes (a full disk midway)."""
    import errno

    def write(*a, **k):
        real(*a, **k)
        fh = next(x for x in a if hasattr(x, 'truncate'))   # (savefig: after the Figure)
        fh.truncate(max(1, fh.tell() // 2))
        raise OSError(errno.ENOSPC, 'No space left on device')
    return write


def test_outputs_failing_midway_keep_the_old_file(tmp_path, monkeypatch):
    """Audit helper-197, 2-3: `scenario run --plot`, `ident simulate-test OUT` (.npz, .csv) and
    `identify --out MODEL` wrote in place: a full disk left a truncated file where a good one
    had been (a design model position_controller loads: BadZipFile). Written atomically now:
    a write that fails keeps the old file whole."""
    import matplotlib.figure
    from antenna_pointing import cli
    from antenna_pointing.core import ident, model_prep
    # a recording (.npz and .csv)
    rec = ident.Recording(np.arange(5.0), np.ones(5), np.zeros(5), 50.0, {'axis': 'el'})
    for suffix in ('.npz', '.csv'):
        p = rec.save(tmp_path / f'r{suffix}')
        good = p.read_bytes()
        with monkeypatch.context() as m:
            if suffix == '.npz':
                m.setattr(ident.np, 'savez', _failing_midway(np.savez))
            else:
                m.setattr(ident.csv, 'writer', lambda fh: (_ for _ in ()).throw(
                    OSError(28, 'No space left on device')))
            with pytest.raises(OSError):
                ident.Recording(np.arange(9.0), np.ones(9), np.ones(9), 30.0).save(p)
        assert p.read_bytes() == good, suffix
        assert ident.Recording.load(p).rate_hz == 50.0
    # a design model
    dm = model_prep.design_model_builtin('rigid', 'az', 0.02)
    p = model_prep.save_design_model(dm, tmp_path / 'm.npz')
    good = p.read_bytes()
    with monkeypatch.context() as m:
        m.setattr(model_prep.np, 'savez', _failing_midway(np.savez))
        with pytest.raises(OSError):
            model_prep.save_design_model(dm, p)
    assert p.read_bytes() == good
    model_prep.load_design_model(p)
    # a scenario plot
    result = {'scenario': 'fig5_9_davenport_filter',
              'series': {'sqrt_davenport': {'t': [0.01, 0.1, 1.0], 'y': [1.0, 0.5, 0.1]}}}
    png = tmp_path / 'p.png'
    cli._plot(result, str(png))
    good = png.read_bytes()
    with monkeypatch.context() as m:
        m.setattr(matplotlib.figure.Figure, 'savefig',
                  _failing_midway(matplotlib.figure.Figure.savefig))
        with pytest.raises(OSError):
            cli._plot(result, str(png))
    assert png.read_bytes() == good


def test_plot_axes_are_the_series_own_x_quantities():
    """Audit helper-197, 1: every plot's x axis said "time, s" (the Davenport filter's
    frequencies, Fig. 5.5's angles, Ch. 13.3's azimuth, Fig. 12.8's RF-gain sweep drawn on the
    time axis of its error series). Each series has its x quantity (Scenario.series_x)."""
    from antenna_pointing.core import scenario_index as S
    x = lambda n, s: S.SCENARIOS[n].x_of(s)          # noqa: E731
    assert x('fig5_9_davenport_filter', 'filter_magnitude') == ('frequency, Hz', 'log')
    assert x('fig5_5_steady_torque', 'az_el10') == ('yaw angle, deg', 'linear')
    assert x('fig5_5_steady_torque', 'el') == ('elevation, deg', 'linear')
    assert x('sec13_3_axis_tilt', 'table_x_mdeg') == ('azimuth, deg', 'linear')
    assert x('fig12_8_monopulse_errors', 'rms_vs_gain_pi_el')[0] == 'RF gain, x nominal'
    assert x('fig12_8_monopulse_errors', 'err_el_pi_nominal_mdeg') == ('time, s', 'linear')
    assert x('fig12_11_monopulse_acquisition', 'beam_el_vs_xel_snr40')[0].startswith('beam EL')
    assert x('fig7_7_pi_flexible', 'anything') == ('time, s', 'linear')


def test_a_closed_pipe_is_no_traceback():
    """Audit helper-197, 5: `scenario list | head -1` ended in a BrokenPipeError traceback;
    it ends quietly (141, as a Unix tool)."""
    r = subprocess.run(f'{sys.executable} -m antenna_pointing.cli scenario list | head -c 10; '
                       'exit ${PIPESTATUS[0]}', shell=True, executable='/bin/bash',
                       capture_output=True, text=True, timeout=120)
    assert 'Traceback' not in r.stderr and 'BrokenPipe' not in r.stderr, r.stderr
    assert r.returncode in (0, 141), (r.returncode, r.stderr)


def test_the_usage_names_every_command(capsys):
    """Audit helper-197, 6: `antenna-pointing --help` and an unknown command named only
    `scenario`; the tools are commands too."""
    from antenna_pointing import cli
    with pytest.raises(SystemExit):
        cli.main(['nosuchcmd'])
    err = capsys.readouterr().err
    for name in cli.TOOLS:
        assert f"'{name}'" in err, err


def test_an_output_of_another_suffix_is_refused(tmp_path, capsys):
    """Audit helper-197, 8 and 7: `ident simulate-test x.txt` wrote x.npz, and `identify --out
    m.txt` m.npz, without a word (over an existing .npz of that name); refused now, naming the
    suffixes. A name without a suffix is still given .npz. `--seed -1` named no option."""
    from antenna_pointing import ident_cli
    assert ident_cli.main(['simulate-test', str(tmp_path / 'x.txt'), '--duration', '10']) == 2
    one_line_error(capsys, "output", "x.txt", "a recording is written as .npz or .csv",
                   "(got '.txt')")
    assert not (tmp_path / 'x.npz').exists()
    assert ident_cli.main(['simulate-test', str(tmp_path / 'y'), '--seed', '-1']) == 2
    one_line_error(capsys, '--seed must be an integer >= 0 (got -1)')
    rec = tmp_path / 'w.npz'
    assert ident_cli.main(['simulate-test', str(rec), '--duration', '60']) == 0
    capsys.readouterr()
    assert ident_cli.main(['identify', str(rec), '--out', str(tmp_path / 'm.txt')]) == 2
    one_line_error(capsys, "--out", "m.txt", "a design model is written as .npz or .json")
    assert not (tmp_path / 'm.npz').exists()
