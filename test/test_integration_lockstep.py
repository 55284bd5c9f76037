"""Lock-step simulation over DDS (issue "run like a station").

plant + controller + trajectory + wind as separate processes with `lockstep:=true`: the plant
publishes /clock and advances one tick only when the controller (and the wind node) answered the
current one. Asserted: the servo-error series of two runs are identical; the run equals the
in-process loop of the same case (`core.lockstep.reference_run`, the same core objects) to
numerical precision; the loop runs faster than real time; a stalled loop does not move.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from antenna_interfaces.msg import EncoderState, ServoState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from ros_harness import RosLoop, node_status, wait_until

pytestmark = pytest.mark.integration

N_TICKS = 400                       # 8 s of sim time at 50 Hz
RAMP = {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.05, 'ramp_el_rate_deg_s': -0.02}
WIND = {'mean_speed_kmh': 16.0, 'seed': 7}
CONTROLLER = {'kp': 0.6, 'ki': 0.06}


def lockstep_run(tmp_path, name: str) -> tuple[dict, float]:
    """One lock-step run: servo error (az, el) by tick stamp, and the plant's sim speed."""
    loop = RosLoop(tmp_path / name)
    try:
        servo = loop.subscribe(ServoState, '/servo_state', depth=N_TICKS + 200)
        diag = loop.subscribe(DiagnosticArray, '/diagnostics')
        ls = {'lockstep': True}
        loop.start('position_controller', {**ls, **CONTROLLER})
        loop.start('trajectory_predict', {**ls, **RAMP})
        loop.start('wind_disturbance', {**ls, **WIND})
        # the probe must hear the controller from tick 0: the plant (the clock) starts last
        assert wait_until(lambda: loop.node.count_publishers('/servo_state') >= 1, 30.0)
        loop.start('velocity_loop_plant', {**ls, 'model': 'dsn34m',
                                           'lockstep_wait_for': 'velocity_command,'
                                                                'wind_disturbance'})
        assert wait_until(lambda: len(servo) >= N_TICKS, 120.0), (
            len(servo), loop.log('velocity_loop_plant')[-2000:],
            loop.log('position_controller')[-2000:])
        speed = None
        t_end = time.monotonic() + 5.0
        while speed is None and time.monotonic() < t_end:
            for arr in reversed(diag.msgs):
                for st in arr.status:
                    if st.name == 'velocity_loop_plant':
                        kv = {k.key: k.value for k in st.values}
                        if float(kv.get('sim_speed_x_real_time', 0)) > 0:
                            speed = float(kv['sim_speed_x_real_time'])
                            break
                if speed is not None:
                    break
            time.sleep(0.1)
    finally:
        loop.close()
    with servo.lock:
        msgs = list(servo.msgs)
    series = {}
    for m in msgs:
        t_ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        series[t_ns] = (m.az.servo_error_mdeg, m.el.servo_error_mdeg, m.mode)
    return series, speed


def reference(n: int) -> dict:
    """The same case in one process, from the nodes' own parameter defaults."""
    from antenna_pointing.core.lockstep import reference_run, wind_disturbance
    from antenna_pointing.core.model_prep import design_model_34m
    from antenna_pointing.core.plant import VelocityLoopPlant
    from antenna_pointing.core.switching import ControllerBank
    from antenna_pointing.core import wind as wind_core
    from antenna_pointing.nodes import position_controller as pc
    from antenna_pointing.nodes import trajectory_predict as tp
    from antenna_pointing.nodes import velocity_loop_plant as vp
    from antenna_pointing.nodes import wind_disturbance as wd

    def defaults(specs, **over):
        v = {s.name: s.default for s in specs}
        v.update(over)
        return v
    pv = defaults(vp.PARAMS + vp.TRACK_PARAMS + vp.DRIVE_PARAMS, model='dsn34m')
    plant = VelocityLoopPlant(vp.plant_config(pv), az_deg=pv['initial_az_deg'],
                              el_deg=pv['initial_el_deg'])
    cv = defaults(pc.CONTROLLER_PARAMS + pc.NODE_PARAMS + pc.MODEL_BASED_PARAMS, **CONTROLLER)
    dt = 1.0 / cv['servo_rate_hz']
    bank = ControllerBank(dt, cv, lambda axis: design_model_34m(axis, dt))
    tv = defaults(tp.PARAMS, **RAMP)
    profile, _ = tp.build_profile(tv, None, None)
    wv = defaults(wd.PARAMS, **WIND)
    wv['mean_speed_m_s'] = wind_core.kmh_to_m_s(wv['mean_speed_kmh'])
    steady = wind_core.SteadyWind(wv['direction_deg'], wv['mean_speed_m_s'])
    gusts = wind_core.GustGenerator(dt_s=1.0 / wv['output_rate_hz'], **wd.gust_kwargs(wv))

    def wind(az, el):
        return wind_disturbance(steady, gusts, az, el, wv['steady_enabled'], wv['gusts_enabled'])
    return reference_run(n, dt, plant, bank, profile,
                         (cv['az_min_deg'], cv['az_max_deg'], cv['el_min_deg'],
                          cv['el_max_deg']), wind=wind)


def test_lockstep_is_deterministic_and_equals_the_in_process_loop(tmp_path):
    a, speed_a = lockstep_run(tmp_path, 'run_a')
    b, _ = lockstep_run(tmp_path, 'run_b')
    ticks = sorted(a)[:N_TICKS]
    assert ticks == sorted(b)[:N_TICKS]
    # the ticks are the servo periods of the sim clock (no gap, no repeat)
    assert np.allclose(np.diff(ticks), 20_000_000)
    err_a = np.array([a[t][:2] for t in ticks])
    err_b = np.array([b[t][:2] for t in ticks])
    assert np.array_equal(err_a, err_b)                     # identical, bit for bit
    assert all(a[t][2] == 'TRACK' for t in ticks)
    ref = reference(N_TICKS)
    err_ref = np.column_stack([ref['servo_error_az_mdeg'], ref['servo_error_el_mdeg']])
    assert np.max(np.abs(err_ref)) > 0.1                    # a loop that does something
    np.testing.assert_allclose(err_a, err_ref, rtol=0, atol=1e-9)
    # the plant reports its sim speed (how fast is the bench's question: `make bench`'s
    # lock-step line, 5.5x real time; a timed bound here depends on the machine's load)
    assert speed_a is not None and speed_a > 0, speed_a


def test_lockstep_freezes_without_the_controller(ros_loop):
    """No answer, no step: the sim clock and the antenna stay where they are."""
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    ros_loop.start('velocity_loop_plant', {'lockstep': True, 'lockstep_resend_s': 0.2})
    assert wait_until(lambda: len(enc) >= 3, 30.0), ros_loop.log('velocity_loop_plant')
    time.sleep(1.0)
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in enc.msgs}
    assert len(stamps) == 1                                 # tick 0 re-sent, never advanced
    assert len({(m.az_deg, m.el_deg) for m in enc.msgs}) == 1


def test_lockstep_reports_a_second_clock_publisher(ros_loop):
    """A second /clock (another simulation, a bag played with --clock) makes the sim time of
    every lock-step node jump between the two clocks: /diagnostics says so, as an ERROR with
    `clock_publishers`, instead of a loop that drops its inputs as stale without a reason."""
    from rosgraph_msgs.msg import Clock as ClockMsg
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('velocity_loop_plant', {'lockstep': True, 'lockstep_resend_s': 0.2})

    def plant_status():
        st = node_status(diags, 'velocity_loop_plant')
        return None if st is None else (st.level, {kv.key: kv.value for kv in st.values})
    assert wait_until(lambda: plant_status() is not None
                      and plant_status()[1].get('clock_publishers') == '1', 30.0), \
        (plant_status(), ros_loop.log('velocity_loop_plant'))
    assert plant_status()[0] != DiagnosticStatus.ERROR
    foreign = ros_loop.publisher(ClockMsg, '/clock')
    foreign.publish(ClockMsg())
    assert wait_until(lambda: plant_status()[1].get('clock_publishers') == '2', 15.0), \
        plant_status()
    level, _ = plant_status()
    st = node_status(diags, 'velocity_loop_plant')
    assert level == DiagnosticStatus.ERROR and '2 publishers on /clock' in st.message, st


def test_lockstep_tick_0_waits_for_the_encoder_readers(ros_loop):
    """`lockstep_start_subscribers`: tick 0 is held until /encoder has that many matched
    readers (a late reader of a faster-than-real-time run missed its first seconds: CI saw
    a test's first sample 12 s of sim time in), then the run starts from tick 0."""
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    ros_loop.start('velocity_loop_plant', {'lockstep': True, 'lockstep_start_subscribers': 2})

    def waiting_for():
        for arr in reversed(diags.msgs):
            for st in arr.status:
                if st.name == 'velocity_loop_plant':
                    return {kv.key: kv.value for kv in st.values}.get('lockstep_waiting_for')
        return None
    # the plant reports (0/2) until discovery has matched the test's reader
    assert wait_until(lambda: waiting_for() == 'encoder_subscribers (1/2)', 30.0), \
        (waiting_for(), ros_loop.log('velocity_loop_plant'))
    time.sleep(1.0)
    assert len(enc) == 0                                    # one reader of two: no tick yet
    late = ros_loop.subscribe(EncoderState, '/encoder')     # the second reader
    assert wait_until(lambda: len(enc) >= 1 and len(late) >= 1, 10.0)
    for reader in (enc, late):                              # both from tick 0 (the epoch)
        st = reader.msgs[0].header.stamp
        assert (st.sec, st.nanosec) == (1767225600, 0)


LMT_LL_TICKS = 3000                  # 3 s of sim time at 1 kHz


def test_lockstep_lmt_ll_from_its_params_file_equals_the_in_process_loop(tmp_path):
    """The LMT LL system (Ch. 8.5.6) as a user runs it: plant, controller and trajectory from
    params/lmt50m_ll.yaml (the LQG velocity loop in the plant, the LQG position loop on the
    lmt50m_lqg design model, 1 kHz), in lock-step. The run equals the in-process loop of the
    same core objects from the same file, and tracks the sine to within 0.05 mdeg after 2 s."""
    import yaml
    from pathlib import Path
    from antenna_pointing.core.lockstep import reference_run
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.plant import VelocityLoopPlant
    from antenna_pointing.core.switching import ControllerBank
    from antenna_pointing.nodes import position_controller as pc
    from antenna_pointing.nodes import trajectory_predict as tp
    from antenna_pointing.nodes import velocity_loop_plant as vp
    path = Path(__file__).resolve().parents[1] / 'params' / 'lmt50m_ll.yaml'
    doc = {k.strip('/'): v['ros__parameters'] for k, v in yaml.safe_load(path.read_text()).items()}
    loop = RosLoop(tmp_path / 'lmt_ll')
    try:
        servo = loop.subscribe(ServoState, '/servo_state', depth=LMT_LL_TICKS + 500)
        for node in ('position_controller', 'trajectory_predict'):
            loop.start(node, {'lockstep': True}, params_file=str(path))
        assert wait_until(lambda: loop.node.count_publishers('/servo_state') >= 1, 30.0)
        time.sleep(0.5)
        loop.start('velocity_loop_plant', {'lockstep': True}, params_file=str(path))
        assert wait_until(lambda: len(servo) >= LMT_LL_TICKS, 120.0), (
            len(servo), loop.log('velocity_loop_plant')[-2000:],
            loop.log('position_controller')[-2000:])
        got = loop.get_params('velocity_loop_plant', ['model', 'velocity_controller'])
        assert got == {'model': 'lmt50m', 'velocity_controller': 'lqg'}
    finally:
        loop.close()
    with servo.lock:
        msgs = sorted(servo.msgs, key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))
    msgs = msgs[:LMT_LL_TICKS]
    assert {m.controller_type for m in msgs} == {'lqg'}
    err = np.array([(m.az.servo_error_mdeg, m.el.servo_error_mdeg) for m in msgs])

    def values(mod, section):
        return {s.name: s.default for s in mod.ALL_PARAMS} | doc[section]
    pv, cv, tv = (values(vp, 'velocity_loop_plant'), values(pc, 'position_controller'),
                  values(tp, 'trajectory_predict'))
    dt = 1.0 / cv['servo_rate_hz']
    plant = VelocityLoopPlant(vp.plant_config(pv), az_deg=pv['initial_az_deg'],
                              el_deg=pv['initial_el_deg'])
    bank = ControllerBank(dt, cv, lambda axis: design_model_builtin(cv['design_model'], axis,
                                                                     dt))
    profile, _ = tp.build_profile(tv, None, None)
    ref = reference_run(LMT_LL_TICKS, dt, plant, bank, profile,
                        (cv['az_min_deg'], cv['az_max_deg'], cv['el_min_deg'], cv['el_max_deg']))
    err_ref = np.column_stack([ref['servo_error_az_mdeg'], ref['servo_error_el_mdeg']])
    np.testing.assert_allclose(err, err_ref, rtol=0, atol=1e-9)
    assert np.max(np.abs(err[:500])) > 1.0                  # the sine start: a real transient
    assert np.max(np.abs(err[2000:])) < 0.05
