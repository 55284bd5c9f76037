"""White-noise test in the running suite, recorded through ROS, identified from the MCAP (Ch. 3).

plant + controller in lock-step (deterministic, faster than real time); the controller runs an
open-loop white-noise test on elevation (ident_mode, Fig. 3.2) while `antenna-pointing record`
records /servo_state; `antenna-pointing ident identify FILE.mcap` turns it into a model whose
fundamental mode is the plant's. A recording without a test is refused with the reason.
"""
from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest
from antenna_interfaces.msg import ServoState

from ros_harness import wait_until

pytestmark = pytest.mark.integration

TEST_S = 90.0          # 4500 samples at 50 Hz: Welch segments of 512 as at 120 s (>= 2048 needed)


def test_white_noise_test_recorded_and_identified(ros_loop, tmp_path):
    from antenna_pointing.core.ident import fundamental_frequency_hz, true_axis_model
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=500)
    ros_loop.start('position_controller', {
        'lockstep': True, 'lockstep_wait_for': 'none', 'ident_mode': 'open_loop',
        'ident_axis': 'el', 'ident_duration_s': TEST_S, 'ident_el_deg': 45.0,
        'ident_amplitude_deg_s': 0.01, 'ident_seed': 3})
    path = tmp_path / 'wn.mcap'
    rec = subprocess.Popen([sys.executable, '-m', 'antenna_pointing.record', str(path),
                            '--topics', '/servo_state'], env=ros_loop.env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # recorder and probe subscribed, and the controller's /servo_state writer discovered
        # (the controller imports more than the recorder: seeing the recorder's reader does
        # not mean the controller is up), before the clock starts
        assert wait_until(lambda: ros_loop.node.count_subscribers('/servo_state') >= 2, 30.0)
        assert wait_until(lambda: ros_loop.node.count_publishers('/servo_state') >= 1, 30.0)
        time.sleep(1.0)
        # limiters off: the 0.4 deg/s^2 limit would clip the noise (nonlinear, lower coherence)
        ros_loop.start('velocity_loop_plant', {'lockstep': True, 'model': 'dsn34m',
                                               'limits_enabled': False})
        ctl = ros_loop.procs['position_controller']
        assert wait_until(lambda: ctl.poll() is not None or (
            servo.last() is not None and servo.last().mode == 'IDENT_DONE'), 240.0)
        assert ctl.poll() is None and servo.last().mode == 'IDENT_DONE', (
            servo.last().mode if servo.last() else None,
            ros_loop.log('position_controller')[-1500:])
        time.sleep(1.0)
    finally:
        rec.send_signal(signal.SIGINT)
        out, err = rec.communicate(timeout=30)
    assert rec.returncode == 0, out + err
    modes = [m.mode for m in servo.msgs]
    assert 'IDENT_POSITIONING' in modes and 'IDENT' in modes, (len(modes), modes[:3])
    # the test input: offset + noise on EL only, within the rate limit
    run = [m for m in servo.msgs if m.mode == 'IDENT']
    u_el = [m.el.velocity_command_deg_s for m in run]
    assert abs(sum(u_el) / len(u_el) - 0.008) < 0.002
    assert all(abs(x) <= 0.8 for x in u_el)

    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.cli', 'ident', 'identify',
                           str(path), '--out', str(tmp_path / 'el.npz')],
                          capture_output=True, text=True, timeout=240)
    # (--plots: test_ident.py's test_cli_simulate_and_identify checks the three figures; the
    # same code after the recording is read, 2 s of CPU here: review helper-191, B2)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'axis' in proc.stdout and "'el'" in proc.stdout, proc.stdout
    coh = float(re.search(r'coherence mean 0.06-6 Hz: ([0-9.]+)', proc.stdout).group(1))
    assert coh > 0.85, proc.stdout                  # no disturbance: coherence high
    f_id = float(re.search(r'fundamental ([0-9.]+) Hz', proc.stdout).group(1))
    f_true = fundamental_frequency_hz(true_axis_model('el', 45.0))
    assert abs(f_id - f_true) / f_true < 0.05, (f_id, f_true)
    assert (tmp_path / 'el.npz').is_file()


def test_recording_without_a_test_is_refused(ros_loop, tmp_path):
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m'})
    ros_loop.start('position_controller')
    path = tmp_path / 'plain.mcap'
    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.record', str(path),
                           '--topics', '/servo_state', '/encoder', '--duration', '1'],
                          env=ros_loop.env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.cli', 'ident', 'identify',
                           str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'no white-noise test' in proc.stderr, proc.stderr
