"""Faults through ROS: a node killed and restarted, a parameter-request storm, fuzzed bad input.

(a) position_controller is SIGKILLed while tracking a ramp: the plant brakes (no velocity commands,
    README "Safety"); the restarted controller initializes from the current encoder and its
    velocity commands ramp up through the acceleration limiter (Fig. 3.7): |du| <= 0.4 * 0.02
    between consecutive commands, starting from rest.
(b) 100 parameter-set requests per second for 3 s (valid kp within eq 7.10 alternating with
    invalid ones) leave the loop undisturbed: no missed plant ticks beyond a couple, servo error
    bounded, every invalid request rejected, every valid one accepted.
(c) hypothesis-generated NaN / inf / huge / negative values on every topic the six nodes subscribe
    to, and garbage service requests (modes, coordinates, paths: directories, /dev/zero,
    binary and NaN files) and list parameters of any length: no node crashes, the drive rates
    stay within 0.8 deg/s, every drop is counted by every node that subscribes to the topic and
    every refused request by its node on /diagnostics.
"""
from __future__ import annotations

import math
import re
import time

import pytest
from antenna_interfaces.msg import (EncoderState, Inclinometers, PointingCommand,
                                    PointingCorrection, ServoState, VelocityCommand,
                                    WindDisturbance)
from antenna_interfaces.srv import LoadFile, SetMode
from diagnostic_msgs.msg import DiagnosticArray
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ros_harness import RosLoop, wait_until

pytestmark = pytest.mark.integration

DT_S = 0.02                 # servo period at 50 Hz
ACCEL_LIMIT = 0.4           # deg/s^2, controller velocity-command acceleration limit (Fig. 3.7)
RATE_LIMIT = 0.8            # deg/s, drive rate limit (34-m)
ENCODER_RATE_BOUND = 1.08 * RATE_LIMIT   # measured rate: the limit plus the structure's ringing
RAMP = {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.02, 'ramp_el_rate_deg_s': -0.01}
CONTROLLER = {'kp': 0.6, 'ki': 0.06}


def diag_value(diags, node, key, default=None):
    for arr in reversed(diags.msgs):
        for s in arr.status:
            if s.name == node:
                for kv in s.values:
                    if kv.key == key:
                        return kv.value
    return default


def start_loop(loop, trajectory, controller=CONTROLLER):
    loop.start('velocity_loop_plant', {'model': 'dsn34m'})
    loop.start('position_controller', controller)
    loop.start('trajectory_predict', trajectory)


def wait_tracking(loop, servo, timeout=30.0):
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK',
                      timeout), loop.log('position_controller')[-2000:]


# -- (a) kill and restart ---------------------------------------------------------------------
def test_controller_sigkill_restart_resumes_smoothly(ros_loop):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    # with its design worker from the start (a station's default): it must die with the node
    start_loop(ros_loop, RAMP, dict(CONTROLLER, design_worker_at_start=True))
    wait_tracking(ros_loop, servo)
    assert wait_until(lambda: enc.last() is not None and abs(enc.last().az_rate_deg_s) > 0.01,
                      8.0), \
        'the antenna should be moving on the ramp'
    proc = ros_loop.procs.pop('position_controller')
    import os
    from pathlib import Path

    def children(pid):
        return [int(c) for t in Path(f'/proc/{pid}/task').iterdir()
                for c in (t / 'children').read_text().split()]
    # the design worker (started with the node) is up before the kill
    assert wait_until(lambda: children(proc.pid), 10.0), 'no design worker process'
    workers = children(proc.pid)
    proc.kill()                                  # SIGKILL: no clean shutdown, no last command
    proc.wait(5)
    t_kill = time.monotonic()
    # no velocity commands: the plant brakes (command_timeout_s 0.2 s, through the accel limiter)
    assert wait_until(lambda: any(m.braking for m in enc.since(t_kill)), 3.0)
    time.sleep(1.0)
    braked = enc.since(t_kill)
    assert all(abs(m.az_rate_deg_s) <= RATE_LIMIT and abs(m.el_rate_deg_s) <= RATE_LIMIT
               for m in braked)
    t_restart = time.monotonic()
    ros_loop.start('position_controller', CONTROLLER)
    assert wait_until(lambda: any(m.mode == 'TRACK' for m in servo.since(t_restart)), 30.0), \
        ros_loop.log('position_controller')[-2000:]
    time.sleep(2.5)
    states = servo.since(t_restart)
    cmd_msgs = cmds.since(t_restart)
    assert len(states) > 100 and len(cmd_msgs) > 100, (len(states), len(cmd_msgs))
    tol = ACCEL_LIMIT * DT_S + 1e-9
    # DDS discovery of the new process takes a few ticks: the first samples we see carry the
    # controller's tick counter; from rest, |u| can have grown by at most one accel step a tick
    first = states[0]
    for ax in ('az', 'el'):
        u0 = getattr(first, ax).velocity_command_deg_s
        assert abs(u0) <= first.ticks * tol, (ax, first.ticks, u0)
        seq = [(m.ticks, getattr(m, ax).velocity_command_deg_s) for m in states]
        for (k0, a), (k1, b) in zip(seq, seq[1:]):
            assert abs(b - a) <= (k1 - k0) * tol, (ax, k0, k1, a, b)
        u = [getattr(m, f'{ax}_rate_deg_s') for m in cmd_msgs]
        jumps = [abs(b - a) for a, b in zip(u, u[1:])]
        assert max(jumps) <= tol, (ax, max(jumps))
    # initialized from the encoder of that moment: the position it logs is a plant sample
    line = [ln for ln in ros_loop.log('position_controller').splitlines()
            if 'initialized at encoder' in ln][-1]
    az0, el0 = (float(x) for x in re.findall(r'(?:az|el) (-?[0-9.]+)', line)[:2])
    assert any(abs(m.az_deg - az0) <= 6e-5 and abs(m.el_deg - el0) <= 6e-5
               for m in enc.since(t_restart)), (line, enc.since(t_restart)[0])
    # and the loop resumes tracking: the servo error shrinks as the ramp is re-acquired (first
    # TRACK sample 48-176 mdeg, 2.5 s later -1.7 / -0.18 / -1.07 / 2.53 mdeg in four runs). When
    # this subscription is discovered late (one CI run: first sample at controller tick 119,
    # -0.43 mdeg, re-acquisition already done) the error must stay within those few mdeg
    assert all(m.mode == 'TRACK' for m in states[-50:])
    first_track = next(m for m in states if m.mode == 'TRACK')
    assert abs(states[-1].az.servo_error_mdeg) < max(abs(first_track.az.servo_error_mdeg), 3.0), \
        (first_track.ticks, first_track.az.servo_error_mdeg, states[-1].az.servo_error_mdeg)
    assert ros_loop.procs['velocity_loop_plant'].poll() is None
    assert ros_loop.procs['trajectory_predict'].poll() is None
    # the killed controller's design worker noticed and exited: no orphan left behind. It
    # runs at nice 10 and checks its parent every 0.5 s between its own computations: on the
    # loaded CI machine (three loops at once) it was still runnable, unscheduled, after 5 s
    assert wait_until(lambda: not any(os.path.exists(f'/proc/{w}') and
                                      'Z' not in Path(f'/proc/{w}/stat').read_text().split()[2]
                                      for w in workers), 30.0), \
        {w: Path(f'/proc/{w}/stat').read_text()[:80] for w in workers
         if os.path.exists(f'/proc/{w}')}


# -- (b) parameter storm ----------------------------------------------------------------------
def test_parameter_storm_does_not_disturb_loop(ros_loop):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    # the fixed profile at the start position: the servo error is then the loop's own noise,
    # so a disturbance by the storm would show
    start_loop(ros_loop, {'profile': 'fixed', 'az_deg': 0.0, 'el_deg': 45.0})
    wait_tracking(ros_loop, servo)
    def missed_after(t):
        """missed_ticks of the first plant diagnostics published after monotonic time t."""
        assert wait_until(lambda: any(any(x.name == 'velocity_loop_plant' for x in a.status)
                                      for a in diags.since(t)), 3.0)
        return int(diag_value(diags, 'velocity_loop_plant', 'missed_ticks'))
    # a quiet window first: on a loaded machine the plant misses a tick now and then anyway
    missed_q0 = missed_after(time.monotonic())
    time.sleep(3.0)
    missed0 = missed_after(time.monotonic())
    quiet = missed0 - missed_q0
    # valid: kp in {0.5, 0.7} with ki 0.06 <= 0.25 kp^2 (eq 7.10); invalid: every 4th request
    invalid = [{'kp': -1.0}, {'kp': math.nan}, {'ki': 0.5}, {'kp': 1e6}]
    # ros_harness.set_params makes a client per call (~40 ms of discovery each, like
    # `ros2 param set`); a storm of 100 requests/s needs one persistent client, pipelined
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    # (history 1000, as the parameter services keep: the default service QoS keeps 10, and
    # a reliable writer overwrites its oldest unacknowledged sample when full; with 300
    # pipelined requests on a loaded machine 10 requests were lost, their futures never done)
    from rclpy.qos import qos_profile_parameters
    client = ros_loop.node.create_client(SetParameters, '/position_controller/set_parameters',
                                         qos_profile=qos_profile_parameters)
    assert client.wait_for_service(timeout_sec=10.0)
    sent = []                                   # (valid?, request, future)
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < 3.0:
        if i % 4 == 3:
            req, valid = invalid[(i // 4) % len(invalid)], False
        else:
            req, valid = {'kp': 0.5 if i % 2 else 0.7}, True
        r = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                              for k, v in req.items()])
        sent.append((valid, req, client.call_async(r)))
        i += 1
        time.sleep(max(0.0, t0 + i * 0.01 - time.monotonic()))   # 100 requests per second
    t_end = time.monotonic()
    rate = i / (t_end - t0)
    # paced at 100/s; this Python sender shares 2 CPUs with the nodes and, with the machine
    # loaded, got out 86/s once. 75/s is still 1.5 requests per 50-Hz servo tick: a storm
    assert rate >= 75.0, f'only {rate:.0f} requests/s sent'
    assert wait_until(lambda: all(f.done() for _, _, f in sent), 10.0), \
        sum(not f.done() for _, _, f in sent)
    ros_loop.node.destroy_client(client)
    ok_results = [(q, f.result().results[0]) for v, q, f in sent if v]
    bad_results = [(q, f.result().results[0]) for v, q, f in sent if not v]
    assert all(r.successful for _, r in ok_results), [r.reason for _, r in ok_results
                                                        if not r.successful][:3]
    assert bad_results and not any(r.successful for _, r in bad_results), \
        [q for q, r in bad_results if r.successful]
    assert all(r.reason for _, r in bad_results)
    window = servo.since(t0)
    assert len(window) >= 0.9 * 50 * (t_end - t0), len(window)
    assert all(m.mode == 'TRACK' for m in window)
    assert max(max(abs(m.az.servo_error_mdeg), abs(m.el.servo_error_mdeg))
               for m in window) < 1.0
    missed1 = missed_after(time.monotonic())
    assert missed1 - missed0 <= quiet + 2, {'quiet 3 s': quiet, 'storm 3 s': missed1 - missed0}
    # every refusal is counted: the on-set callback's (eq 7.10) and the descriptors' (out of
    # range, refused in rclpy before it). /diagnostics comes at 1 Hz: the array after the last
    # rejection (the one just before it once had 17 of 18)
    n_bad = len(bad_results)
    assert wait_until(lambda: int(diag_value(diags, 'position_controller',
                                             'rejected_parameters', '0')) >= n_bad, 3.0), \
        (diag_value(diags, 'position_controller', 'rejected_parameters', '0'), n_bad)
    kp = ros_loop.get_params('position_controller', ['kp'])['kp']
    assert kp in (0.5, 0.7)


# -- (c) fuzzed bad input ---------------------------------------------------------------------
NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE = st.floats(min_value=1e9, max_value=1e300) | st.floats(min_value=-1e300, max_value=-1e9)
BAD = NONFINITE | HUGE
NEGATIVE = st.floats(min_value=-1e6, max_value=-1e-3)
BAD_EL = BAD | st.floats(-1e6, -90.001)
CTRL, PLANT, TRAJ = 'position_controller', 'velocity_loop_plant', 'trajectory_predict'
WIND, RF, TLC = 'wind_disturbance', 'rf_sensor', 'tlc_lookup'
ENC_SUBS = (CTRL, TRAJ, WIND, RF, TLC)

#: topic -> (message type, good base fields, [(field, values the nodes must drop, the nodes
#: that subscribe to the field and must each drop and count the message)]). Every topic a node
#: subscribes to is here. The fixed-size arrays of /inclinometers cannot carry a wrong length
#: (rosidl refuses it at the publisher); their entries are fuzzed, and wrong-length list
#: parameters go through the parameter services below.
FUZZ = {
    '/pointing_command': (PointingCommand, {'az_deg': 0.0, 'el_deg': 45.0, 'mode': 'TRACK'},
                          [('az_deg', BAD, (CTRL, RF)), ('el_deg', BAD_EL, (CTRL, RF)),
                           ('az_rate_deg_s', BAD, (CTRL, RF)),
                           ('el_rate_deg_s', BAD, (CTRL, RF))]),
    '/encoder': (EncoderState, {'az_deg': 0.0, 'el_deg': 45.0, 'beam_az_deg': 0.0,
                                'beam_el_deg': 45.0},
                 [('az_deg', BAD, ENC_SUBS), ('el_deg', BAD_EL, ENC_SUBS),
                  ('beam_el_deg', BAD_EL, (RF,))]),
    '/velocity_command': (VelocityCommand, {}, [('az_rate_deg_s', BAD, (PLANT,)),
                                                ('el_rate_deg_s', BAD, (PLANT,))]),
    '/pointing_correction': (PointingCorrection, {'source': 'fuzz'},
                             [('az_offset_mdeg', BAD, (CTRL,)), ('el_offset_mdeg', BAD, (CTRL,)),
                              ('xel_offset_mdeg', BAD, (CTRL,))]),
    '/wind_disturbance': (WindDisturbance, {'mean_speed_m_s': 0.0},
                          [('mean_speed_m_s', BAD | NEGATIVE, (CTRL,)),
                           ('az_torque_nm', BAD, (PLANT,)),
                           ('el_velocity_deg_s', BAD, (PLANT,))]),
    '/inclinometers': (Inclinometers, {'az_deg': 0.0},
                       [('az_deg', BAD, (TLC,)), ('x_mdeg', BAD, (TLC,)),
                        ('y_mdeg', BAD, (TLC,))]),
}
ALL_NODES = (PLANT, CTRL, TRAJ, WIND, RF, TLC)


@st.composite
def bad_message(draw):
    topic = draw(st.sampled_from(sorted(FUZZ)))
    cls, base, fields = FUZZ[topic]
    field, values, _ = draw(st.sampled_from(fields))
    return topic, field, draw(values)


@pytest.fixture(scope='module')
def fuzz_loop(tmp_path_factory):
    """One loop of all six nodes (trajectory holding the start position) for all examples."""
    loop = RosLoop(tmp_path_factory.mktemp('fuzz') / 'logs')
    try:
        servo = loop.subscribe(ServoState, '/servo_state')
        enc = loop.subscribe(EncoderState, '/encoder')
        cmds = loop.subscribe(PointingCommand, '/pointing_command')
        diags = loop.subscribe(DiagnosticArray, '/diagnostics')
        pubs = {t: loop.publisher(cls, t) for t, (cls, _, _) in FUZZ.items()}
        loop.start(WIND, {'mean_speed_kmh': 10.0})
        loop.start(RF, {'mode': 'conscan'})
        loop.start(TLC, {})
        start_loop(loop, {'profile': 'fixed', 'az_deg': 0.0, 'el_deg': 45.0})
        wait_tracking(loop, servo)
        # every subscriber of every topic matched (discovery is pair by pair): the nodes that
        # must drop the topic's bad messages, plus this probe's own /encoder and command
        want = {t: len({n for f in fields for n in f[2]}) + (t in ('/encoder', '/pointing_command'))
                for t, (_, _, fields) in FUZZ.items()}
        assert wait_until(lambda: all(pubs[t].get_subscription_count() >= k
                                      for t, k in want.items()), 20.0), \
            {t: (pubs[t].get_subscription_count(), k) for t, k in want.items()}
        assert wait_until(lambda: all(diag_value(diags, n, 'dropped_total') is not None
                                      for n in ALL_NODES), 10.0)
        state = {'loop': loop, 'servo': servo, 'enc': enc, 'cmds': cmds, 'diags': diags,
                 'pubs': pubs, 'sent': {}, 't0': time.monotonic(), 'refused': {},
                 'topic0': {(n, t): int(diag_value(diags, n, f'dropped{t}', '0'))
                            for n in ALL_NODES for t in FUZZ}}
        yield state
    finally:
        loop.close()


def plant_encoders(enc, t0):
    """The plant's encoder samples (not the test's own fuzzed ones, marked frame_id 'fuzz')."""
    return [m for m in enc.since(t0) if m.header.frame_id != 'fuzz']


def assert_loop_alive(fuzz_loop, what):
    loop = fuzz_loop['loop']
    for name, proc in loop.procs.items():
        assert proc.poll() is None, f'{name} died on {what}:\n' + loop.log(name)[-2000:]
    # the plant still runs (a busy machine can stall a tick by tens of ms: a 0.5 s window)
    m = plant_encoders(fuzz_loop["enc"], time.monotonic() - 0.5)[-1]
    assert math.isfinite(m.az_deg) and math.isfinite(m.el_deg)
    # the drives are limited to 0.8 deg/s; the encoder rate of the flexible structure rings
    # above it at the end of an accelerating slew (0.4 deg/s^2 into the 2-4 Hz modes): a
    # 5 deg/s command step through the limiters peaks at 0.840 deg/s (+5.0 %) in the batch plant
    assert abs(m.az_rate_deg_s) <= ENCODER_RATE_BOUND and abs(m.el_rate_deg_s) <= \
        ENCODER_RATE_BOUND, (m.az_rate_deg_s, m.el_rate_deg_s)


@pytest.mark.xdist_group('fuzz_loop')   # one worker keeps the shared loop
@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=bad_message())
def test_fuzzed_bad_input_never_crashes(fuzz_loop, case):
    topic, field, value = case
    cls, base, fields = FUZZ[topic]
    msg = cls(**base)
    if field in ('x_mdeg', 'y_mdeg'):
        setattr(msg, field, [0.0, value, 0.0, 0.0])
    else:
        setattr(msg, field, value)
    if topic == '/encoder':
        msg.header.frame_id = 'fuzz'
    fuzz_loop['pubs'][topic].publish(msg)
    key = (topic, field)
    fuzz_loop['sent'][key] = fuzz_loop['sent'].get(key, 0) + 1
    time.sleep(0.03)
    assert_loop_alive(fuzz_loop, f'{topic}.{field} = {value!r}')


@pytest.mark.xdist_group('fuzz_loop')   # one worker keeps the shared loop
def test_fuzzed_bad_input_counted_on_diagnostics(fuzz_loop):
    """After the examples: every bad message was dropped and counted by every node that
    subscribes to it; the loop still runs."""
    sent = fuzz_loop['sent']
    assert sum(sent.values()) >= 30 and len({t for t, _ in sent}) == len(FUZZ), sent
    expect: dict = {}
    for (topic, field), k in sent.items():
        for node in next(f[2] for f in FUZZ[topic][2] if f[0] == field):
            expect[(node, topic)] = expect.get((node, topic), 0) + k
    diags = fuzz_loop['diags']

    def grew(node, topic):
        return int(diag_value(diags, node, f'dropped{topic}', '0')) \
            - fuzz_loop['topic0'][(node, topic)]
    assert wait_until(lambda: all(grew(n, t) >= k for (n, t), k in expect.items()), 3.0), \
        {f'{n} {t}': (grew(n, t), k) for (n, t), k in expect.items() if grew(n, t) < k}
    encs = plant_encoders(fuzz_loop['enc'], fuzz_loop['t0'])
    assert encs and all(abs(m.az_rate_deg_s) <= ENCODER_RATE_BOUND
                        and abs(m.el_rate_deg_s) <= ENCODER_RATE_BOUND for m in encs)
    assert fuzz_loop['servo'].last().mode == 'TRACK'
    assert all(p.poll() is None for p in fuzz_loop['loop'].procs.values())


# services and list parameters: garbage requests are refused with a reason and counted
BAD_FILES = {
    'empty.csv': b'', 'binary.csv': bytes(range(256)) * 4, 'nan.csv': b'az_deg,x_mdeg,y_mdeg,'
    b'z_mdeg\nnan,nan,nan,nan\n', 'huge.csv': b'time_s,az_deg,el_deg\n0,1e300,1e300\n1,-1e300,'
    b'1e300\n', 'text.csv': b'hello\nworld\n', 'bad.npz': b'PK\x03\x04garbage',
}


@pytest.fixture(scope='module')
def bad_paths(tmp_path_factory):
    d = tmp_path_factory.mktemp('bad_files')
    paths = ['/', '/dev/zero', '/proc/self/mem', str(d / 'missing.csv'), str(d)]
    for name, data in BAD_FILES.items():
        (d / name).write_bytes(data)
        paths.append(str(d / name))
    return paths


MODES = st.sampled_from(['SLEW', 'STOW', 'STOP', 'TRACK', 'slew', '', 'FLY', 'TRACK\x00'])
COORD = BAD | NEGATIVE | st.floats(-1e3, 1e3)
SERVICES = {'/trajectory_predict/set_mode': TRAJ, '/trajectory_predict/load_predicts': TRAJ,
            '/tlc_lookup/load_table': TLC, '/tlc_lookup/build_table': TLC}


@st.composite
def bad_request(draw):
    srv = draw(st.sampled_from(sorted(SERVICES) + ['param']))
    if srv == '/trajectory_predict/set_mode':
        return srv, SetMode.Request(mode=draw(MODES), az_deg=draw(COORD), el_deg=draw(COORD),
                                    target=draw(st.sampled_from(['', 'tle', 'celestial', 'x'])))
    if srv == 'param':             # list parameters of any length, with bad entries
        name = draw(st.sampled_from(['lqg_q_f', 'hinf_q_f']))
        value = draw(st.lists(BAD | NEGATIVE | st.floats(0.0, 10.0), min_size=0, max_size=40))
        return srv, (name, value)
    return srv, draw(st.sampled_from(range(len(BAD_FILES) + 5)) | st.text(max_size=40))


@pytest.mark.xdist_group('fuzz_loop')   # one worker keeps the shared loop
@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=bad_request())
def test_fuzzed_service_requests_refused_and_counted(fuzz_loop, bad_paths, case):
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    srv, req = case
    loop = fuzz_loop['loop']
    if srv == 'param':
        name, value = req
        client = loop.node.create_client(SetParameters, f'/{CTRL}/set_parameters')
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=value)
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=pv)])
    else:
        if srv != '/trajectory_predict/set_mode':
            req = LoadFile.Request(path=bad_paths[req] if isinstance(req, int)
                                   and req < len(bad_paths) else str(req))
        client = loop.node.create_client(SetMode if srv.endswith('set_mode') else LoadFile, srv)
        request = req
    try:
        assert client.wait_for_service(timeout_sec=10.0), srv
        fut = client.call_async(request)
        assert wait_until(fut.done, 30.0), (srv, request)
        res = fut.result()
    finally:
        loop.node.destroy_client(client)
    if srv == 'param':
        r = res.results[0]
        ok, reason = r.successful, r.reason
        if any(not math.isfinite(x) or x < 0 for x in req[1]):
            assert not ok, (req, reason)
    elif srv.endswith('set_mode'):
        ok, reason = res.accepted, res.reason
        # a ROS string is a C string: the node receives the mode up to the first NUL
        mode = req.mode.split('\x00')[0].strip().upper()
        if mode == 'SLEW' and (
                not (math.isfinite(req.az_deg) and math.isfinite(req.el_deg))
                or abs(req.az_deg) > 720.0 or not 6.0 <= req.el_deg <= 90.0):
            assert not ok, (req, reason)
        if mode not in ('SLEW', 'STOW', 'STOP', 'TRACK'):
            assert not ok, (req, reason)
    else:
        ok, reason = res.success, res.message
        # every bad file is refused, and tlc_lookup refuses '' too (nothing to load: its
        # `enabled` parameter stops the table)
        if req.path or srv.startswith('/tlc_lookup/'):
            assert not ok, (srv, req.path, reason)
    if not ok:
        assert reason, (srv, req)
        if srv != 'param':
            fuzz_loop['refused'][srv] = fuzz_loop['refused'].get(srv, 0) + 1
    assert_loop_alive(fuzz_loop, f'{srv} {req!r}')
    m = fuzz_loop['cmds'].last()
    assert math.isfinite(m.az_deg) and 6.0 <= m.el_deg <= 90.0 and abs(m.az_deg) <= 720.0


@pytest.mark.xdist_group('fuzz_loop')   # one worker keeps the shared loop
def test_fuzzed_service_refusals_counted_on_diagnostics(fuzz_loop):
    refused = fuzz_loop['refused']
    assert sum(refused.values()) >= 10 and len(refused) == len(SERVICES), refused
    diags = fuzz_loop['diags']
    assert wait_until(lambda: all(int(diag_value(diags, SERVICES[s], f'refused{s}', '0')) >= k
                                  for s, k in refused.items()), 3.0), \
        {s: (diag_value(diags, SERVICES[s], f'refused{s}'), k) for s, k in refused.items()}
    assert all(p.poll() is None for p in fuzz_loop['loop'].procs.values())
