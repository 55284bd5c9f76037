"""Nonlinear drive (Ch. 11.2-11.3) through ROS: plant-side dither at runtime lowers the low-rate
tracking error caused by dry friction; the nonlinear plant parameters are runtime-tunable and
validated; per-motor currents on /drive_state.

The dither here is the plant-side one (velocity_loop_plant `dither_*`, injected at the 1-kHz
internal rate ahead of the friction, Ch. 11.2.3); the position_controller dither is wired by
the lead (core.drive.Dither) and tested there.
"""
from __future__ import annotations

import time

import pytest
from antenna_interfaces.msg import DriveState, ServoState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from antenna_pointing.core.scenarios_drive import (DITHER_AMPLITUDE_DEG_S, DITHER_FREQUENCY_HZ,
                                                   GBT_LIKE, TRACK_RATE_DEG_S)
from ros_harness import sim_s, stamped_between, start_lockstep_loop, wait_until

pytestmark = pytest.mark.integration

PLANT = {'model': 'dsn34m', **GBT_LIKE, 'dither_enabled': False,
         'dither_amplitude_deg_s': DITHER_AMPLITUDE_DEG_S,
         'dither_frequency_hz': DITHER_FREQUENCY_HZ}
CONTROLLER = {'kp': 0.6, 'ki': 0.06, 'feedforward': True, 'cpp': True}


def peak_error(msgs):
    return max(abs(m.az.servo_error_mdeg) for m in msgs)


def test_dither_at_runtime_lowers_low_rate_tracking_error(ros_loop):
    """In lock-step (sim time: the same physics, faster than real time, deterministic)."""
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=1000)
    drive = ros_loop.subscribe(DriveState, '/drive_state')
    start_lockstep_loop(ros_loop, {
        'position_controller': CONTROLLER,
        'trajectory_predict': {'profile': 'ramp', 'ramp_az_rate_deg_s': TRACK_RATE_DEG_S,
                               'ramp_el_rate_deg_s': 0.0}}, PLANT)
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 30.0), \
        ros_loop.log('position_controller')[-2000:] + ros_loop.log('velocity_loop_plant')[-2000:]
    t0 = sim_s(servo.last()) + 10.0                    # after the acquisition transient
    assert wait_until(lambda: sim_s(servo.last()) >= t0 + 7.0, 60.0)
    without = peak_error(stamped_between(servo, t0, t0 + 7.0))
    # the plant (the clock) starts last, and lock-step runs ~7x real time: these 17 sim s can
    # pass before this probe has discovered the plant's /drive_state (published every tick)
    assert wait_until(lambda: drive.last() is not None, 10.0), 'no /drive_state'
    d = drive.last()
    assert d.az_active and not d.el_active
    assert d.az_friction_regime in ('moving', 'stuck', 'breakaway')
    r = ros_loop.set_params('velocity_loop_plant', {'dither_enabled': True})
    assert r[0].successful, r[0].reason
    t1 = sim_s(servo.last()) + 25.0
    assert wait_until(lambda: sim_s(servo.last()) >= t1 + 7.0, 120.0)
    with_dither = peak_error(stamped_between(servo, t1, t1 + 7.0))
    assert without > 0.5, f'friction should cause stick-slip error (got {without:.3f} mdeg)'
    assert with_dither < 0.5 * without, (without, with_dither)


def test_nonlinear_parameters_runtime_tunable_and_validated(ros_loop):
    drive = ros_loop.subscribe(DriveState, '/drive_state')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m'})
    ros_loop.start('position_controller', CONTROLLER)
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 0.0, 'el_deg': 45.0})
    time.sleep(2.0)
    assert drive.last() is None                       # linear path: nothing on /drive_state
    r = ros_loop.set_params('velocity_loop_plant', {'backlash_gap_deg': -0.001})
    assert not r[0].successful and 'backlash_gap_deg' in r[0].reason
    assert 'Min: 0.0' in r[0].reason                 # the descriptor's range (rclpy's reason)
    r = ros_loop.set_params('velocity_loop_plant', {'friction_alpha': 0.9})
    assert not r[0].successful and 'friction_alpha' in r[0].reason and 'Min: 1.0' in r[0].reason
    r = ros_loop.set_params('velocity_loop_plant', {'torque_bias_pct': 60.0})
    assert not r[0].successful and 'torque_bias' in r[0].reason
    r = ros_loop.set_params('velocity_loop_plant', {'friction_location': 'wheel'})
    assert not r[0].successful and 'friction_location' in r[0].reason
    # the rest of the friction, bias and dither set: each bad value refused with its name
    for node, change in (
            ('velocity_loop_plant', {'friction_mu': -0.001}),
            ('velocity_loop_plant', {'friction_velocity_threshold_deg_s': 0.0}),
            ('velocity_loop_plant', {'friction_normal_force_n': float('nan')}),
            ('velocity_loop_plant', {'torque_bias_fade_pct': -5.0}),
            ('velocity_loop_plant', {'max_motor_torque_nm': 0.0}),
            ('velocity_loop_plant', {'dither_amplitude_deg_s': -0.1}),
            # above the 500-Hz Nyquist frequency, with the dither on (off, it is not used)
            ('velocity_loop_plant', {'dither_enabled': True, 'dither_frequency_hz': 900.0}),
            ('position_controller', {'dither_amplitude_deg_s': -0.1}),
            ('position_controller', {'dither_frequency_hz': 30.0})):    # above the 25-Hz Nyquist
        r = (ros_loop.set_params_atomically(node, change) if len(change) > 1
             else ros_loop.set_params(node, change)[0])
        name = list(change)[-1]
        assert not r.successful and name in r.reason, (node, change, r.reason)
    r = ros_loop.set_params('velocity_loop_plant', {'backlash_enabled': True,
                                                    'torque_bias_pct': 15.0,
                                                    'friction_enabled': True,
                                                    'friction_location': 'motors',
                                                    'friction_alpha': 1.3,
                                                    'backlash_gap_deg': 0.004})
    assert all(x.successful for x in r), [x.reason for x in r]
    assert wait_until(lambda: drive.last() is not None, 5.0), \
        ros_loop.log('velocity_loop_plant')[-2000:]
    time.sleep(2.0)
    d = drive.last()
    assert d.az_active
    assert d.az_motor_current_a[0] > 0.3 > -0.3 > d.az_motor_current_a[1]   # counter-torque
    got = ros_loop.get_params('velocity_loop_plant', ['backlash_gap_deg', 'friction_alpha',
                                                      'friction_location'])
    assert got == {'backlash_gap_deg': 0.004, 'friction_alpha': 1.3,
                   'friction_location': 'motors'}
    # /diagnostics: the 2kb rule of Ch. 11.3.1 (k the gearbox stiffness); 15 % meets it for a
    # 0.004-deg gap (needs 3.7 %: the torque difference 2 beta T_max N > 2kb), 3 % does not and
    # the plant warns
    diag = ros_loop.subscribe(DiagnosticArray, '/diagnostics')

    def plant_status():
        for arr in reversed(diag.msgs):
            for st in arr.status:
                if st.name == 'velocity_loop_plant':
                    return st, {kv.key: kv.value for kv in st.values}
        return None, {}
    assert wait_until(lambda: 'torque_bias_needed_pct' in plant_status()[1], 5.0)
    st, kv = plant_status()
    assert float(kv['torque_bias_needed_pct']) == pytest.approx(3.715, abs=0.01)
    assert float(kv['backlash_stiffness_nm_rad']) == pytest.approx(1.7e6)
    assert st.level == DiagnosticStatus.OK, st.message
    r = ros_loop.set_params('velocity_loop_plant', {'torque_bias_pct': 3.0})
    assert r[0].successful, r[0].reason
    n = len(diag)
    assert wait_until(lambda: len(diag) > n + 1 and plant_status()[0].level
                      == DiagnosticStatus.WARN, 5.0), plant_status()[0]
    assert '2kb' in plant_status()[0].message


def _plant_diagnostics(plant, **params):
    """velocity_loop_plant's drive diagnostics on ``plant`` (the node's own methods, on a stand-in
    for the node: its plant and parameter values)."""
    from types import SimpleNamespace
    from antenna_pointing.nodes.common import DiagnosticState
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    from antenna_pointing.core.plant import drive_effects
    from antenna_pointing.core.drive import EFFECT_FIELDS
    eff = drive_effects(plant.config)
    values = {k: getattr(eff, k) for k in EFFECT_FIELDS}
    values.update(params)
    node = SimpleNamespace(plant=plant, params=SimpleNamespace(values=values),
                           CURRENT_OVER_MAX_WINDOW_S=VelocityLoopPlantNode.CURRENT_OVER_MAX_WINDOW_S)
    node._backlash_diagnostics = lambda st: VelocityLoopPlantNode._backlash_diagnostics(node, st)
    node._motor_rating_diagnostics = (
        lambda st: VelocityLoopPlantNode._motor_rating_diagnostics(node, st))
    st = DiagnosticState(DiagnosticStatus.OK, 'tracking velocity commands')
    VelocityLoopPlantNode._drive_diagnostics(node, st)
    return st


def test_plant_diagnostics_warn_of_motor_overload():
    """Audit helper-132, F2: the GBT-like plant's friction (Ts 158 % of 2 T_max N Np) is a WARN
    as long as it is set; the 34-m's own friction is OK. Audit helper-145, R1: the plant-side
    dither at its defaults (0.18 deg/s, 30 Hz: ~130 A, 26x i_max) is a WARN of both ratings,
    its counts and peaks on /diagnostics under the rating they are judged against."""
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    gbt = VelocityLoopPlant(PlantConfig(**GBT_LIKE))
    for _ in range(100):
        gbt.step(0.01, 0.0, 0.02)
    st = _plant_diagnostics(gbt)
    assert st.level == DiagnosticStatus.WARN and '2 T_max N Np' in st.message
    assert st.values['friction_above_motor_torque'] is True
    assert float(st.values['motor_current_continuous_rating_a']) == pytest.approx(5.05, abs=0.01)
    dith = VelocityLoopPlant(PlantConfig(dither_enabled=True))
    st = _plant_diagnostics(dith)
    assert st.level == DiagnosticStatus.OK and st.values['motor_current_over_peak_rating_steps'] == 0
    for _ in range(100):
        dith.step(0.0, 0.0, 0.02)
    st = _plant_diagnostics(dith)
    assert st.level == DiagnosticStatus.WARN, st.message
    assert 'above its peak rating' in st.message and 'above its continuous rating' in st.message
    assert st.values['motor_current_over_peak_rating_steps'] == 100
    assert st.values['motor_current_rms_over_continuous_rating_steps'] > 0
    assert st.values['friction_above_motor_torque'] is False
    peak_az = float(st.values['motor_current_peak_a'].split(',')[0].split()[1])
    rating_az = float(st.values['motor_current_peak_rating_a'].split(',')[0].split()[1])
    rms_az = float(st.values['motor_current_rms_60s_a'].split(',')[0].split()[1])
    assert peak_az > 20 * 5.05 and peak_az > 4 * rating_az and rms_az > 5.05
    # the 34-m friction (Tc 5.3e4 N m): sliding on ~1 A per motor, its stiction within rating
    own = VelocityLoopPlant(PlantConfig(friction_enabled=True))
    for _ in range(100):
        own.step(0.01, 0.0, 0.02)
    st = _plant_diagnostics(own)
    assert st.level == DiagnosticStatus.OK, st.message
    assert st.values['motor_current_over_peak_rating_steps'] == 0
    assert st.values['friction_above_motor_torque'] is False


def test_plant_diagnostics_rated_slew_and_small_repoint_are_ok():
    """Audit helper-145, R1: with the demo's drives (demo.DRIVE_EFFECTS) at the dsn34m.yaml
    limits, a slew at 0.8 deg/s and 0.4 deg/s^2 (16 A per motor at the onset: 3x i_max, every
    time) and a 2-mdeg re-point of the dsn34m PI + CPP (6 A) are no WARN: the drive within its
    rated acceleration is not overloaded (Ch. 11.1.1)."""
    from antenna_pointing.core.controller import PositionController
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    from antenna_pointing.core.scenarios import SERVICE_PI
    from antenna_pointing.demo import DRIVE_EFFECTS
    cfg = PlantConfig(model='dsn34m', internal_rate_hz=1000.0, rate_limit_deg_s=0.8,
                      accel_limit_deg_s2=0.4, **DRIVE_EFFECTS)
    p = VelocityLoopPlant(cfg, az_deg=100.0, el_deg=40.0)
    for cmd, ticks in ((0.8, 150), (-0.8, 250), (0.0, 150)):
        for _ in range(ticks):
            p.step(cmd, cmd, 0.02)
        st = _plant_diagnostics(p)
        assert st.level == DiagnosticStatus.OK, st.message
    assert float(st.values['motor_current_peak_a'].split(',')[0].split()[1]) > 2 * 5.05
    assert st.values['motor_current_over_peak_rating_steps'] == 0
    assert st.values['motor_current_rms_over_continuous_rating_steps'] == 0
    p = VelocityLoopPlant(cfg, az_deg=100.0, el_deg=40.0)
    ctl = PositionController(0.02, az0_deg=100.0, el0_deg=40.0, **SERVICE_PI)
    s = p.step(0.0, 0.0, 0.0)
    for k in range(300):
        off = 0.002 if k >= 50 else 0.0
        u_az, u_el, _ = ctl.step(100.0 + off, 40.0 + off, 0.0, 0.0, s.az_deg, s.el_deg)
        s = p.step(u_az, u_el, 0.02)
    assert abs(s.az_deg - 100.002) < 2e-4
    st = _plant_diagnostics(p)
    assert st.level == DiagnosticStatus.OK, st.message
    assert float(st.values['motor_current_peak_a'].split(',')[0].split()[1]) > 5.05


def test_plant_diagnostics_overload_warn_clears_after_the_window():
    """The peak-rating WARN covers CURRENT_OVER_MAX_WINDOW_S of plant time, the continuous one
    lasts as long as the 60-s rms is above i_max; the counts stay."""
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    p = VelocityLoopPlant(PlantConfig(friction_enabled=True, dither_enabled=True))
    for _ in range(25):      # a 0.5-s dither burst (~130 A), then none
        p.step(0.0, 0.0, 0.02)
    p.set_params(dither_enabled=False)
    n = p.motor_overload()['current_over_peak_rating_steps']
    assert n > 0 and _plant_diagnostics(p).level == DiagnosticStatus.WARN
    for _ in range(int(3.0 / 0.02)):
        p.step(0.0, 0.0, 0.02)
    last = p.motor_overload()['current_over_peak_rating_last_t_s']
    assert _plant_diagnostics(p).level == DiagnosticStatus.WARN
    while p.t_s - last <= 10.0:
        p.step(0.0, 0.0, 0.02)
    st = _plant_diagnostics(p)
    assert 'peak rating' not in st.message and 'continuous rating' in st.message
    assert st.level == DiagnosticStatus.WARN
    while p.t_s < 0.5 + 60.0 + 0.1:            # the burst has left the 60-s window
        p.step(0.0, 0.0, 0.02)
    st = _plant_diagnostics(p)
    assert st.level == DiagnosticStatus.OK, st.message
    assert p.motor_overload()['current_over_peak_rating_last_t_s'] == last
    assert st.values['motor_current_over_peak_rating_steps'] >= n          # counted since start


def test_backlash_without_gap_is_no_warning():
    """Audit helper-132, F4: backlash on with a zero gap and no bias warned '2kb'."""
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    p = VelocityLoopPlant(PlantConfig(backlash_enabled=True, backlash_gap_deg=0.0))
    st = _plant_diagnostics(p)
    assert st.values['backlash_2kb_nm'] == '0.0'
    assert st.level == DiagnosticStatus.OK and '2kb' not in st.message, st.message
    st = _plant_diagnostics(VelocityLoopPlant(PlantConfig(backlash_enabled=True)))
    assert st.level == DiagnosticStatus.WARN and '2kb' in st.message    # the 0.003-deg gap
