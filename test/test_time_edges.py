"""Time, ordering and restarts: the holes an audit found (stamps, clocks, restarts, stalls).

Core parts without ROS (the stamp rule, the sim-time rule, the wind stow's calm period, the
lock-step gate's restart, the controller starting on a moving antenna), and through ROS the
plant's brake on stale answers, the controller's stamp checks and refusal of use_sim_time, and
a frozen lock-step loop reported on /diagnostics, with a stopped wind stream expired in sim
time.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from antenna_pointing.core.stow import NORMAL, STOW, StowParams, WindStow
from antenna_pointing.nodes.common import LockstepGate, sim_time_reason, stamp_reason


# -- core ----------------------------------------------------------------------------------------
def test_stamp_rule():
    """A zero stamp (`ros2 topic pub` without a header) or one beyond the window is refused;
    an unknown clock (sim time before the first /clock) judges the zero stamp only."""
    assert 'zero header.stamp' in stamp_reason(0.0, 1000.0, 0.5)
    assert 'stamped -100.000 s' in stamp_reason(900.0, 1000.0, 0.5)
    assert 'stamped +30' in stamp_reason(1030.0, 1000.0, 0.5)
    assert stamp_reason(999.7, 1000.0, 0.5) is None
    assert stamp_reason(5.0, 0.0, 0.5) is None


def test_sim_time_only_with_lockstep():
    """use_sim_time true without lock-step left every watchdog on a /clock nobody publishes
    (no hold, no zero rate on a lost encoder, no /diagnostics): refused at start and at
    runtime; a lock-step node switches itself to sim time after its parameters."""
    assert 'sim time is for lock-step' in sim_time_reason(True, False)
    assert sim_time_reason(True, False, at_start=True) is not None
    assert sim_time_reason(False, True, at_start=True) is None     # the node sets it itself
    assert sim_time_reason(False, True) is not None                # and may not unset it
    assert sim_time_reason(True, True) is None and sim_time_reason(False, False) is None


def test_stow_release_needs_calm_samples_over_the_hold():
    """The node re-uses its latest wind sample at every tick until it is stale: one calm
    reading followed by 3.2 s of silence released a stow held for 3 s. The calm period now
    runs between the samples' own times."""
    s = WindStow(StowParams(stow_speed_m_s=20.0, release_speed_m_s=15.0, release_hold_s=3.0))
    assert s.update(0.0, 25.0, 0.0) == STOW
    for t in np.arange(1.05, 5.0, 0.02):            # one calm sample at 1.05 s, then silence
        assert s.update(t, 5.0, 1.05) == STOW, t
    for t in np.arange(5.0, 8.2, 0.1):              # a calm stream: released 3 s into it
        state = s.update(t, 5.0, t)
    assert state == NORMAL and 'released' in s.reason


def test_lockstep_gate_starts_over_when_time_goes_back():
    """A restarted plant begins again at its epoch, and a stray sample stamped ahead of the
    loop made every later tick look old: the gate ignored every tick for good (the loop froze,
    silently). A tick older than the last one done now starts the gate over."""
    gate, worked, restarts = LockstepGate(('pointing_command',)), [], []
    gate.on_restart = lambda old, new: restarts.append((old, new))
    for t in (100, 120):
        gate.arrived('pointing_command', t)
        assert gate.offer(t, lambda t=t: worked.append(t))
    # the restarted plant's tick 20: its command came first, then the sample that shows it
    gate.arrived('pointing_command', 20)
    assert gate.offer(20, lambda: worked.append(20))
    assert restarts == [(120, 20)] and gate.restarts == 1
    assert gate.offer(40, lambda: worked.append(40)) is False        # waits for its command
    gate.arrived('pointing_command', 40)
    assert worked == [100, 120, 20, 40]
    # a stray sample far ahead is worked (nothing tells it from a plant started later), and
    # the loop's next real tick starts the gate over instead of being ignored
    gate.arrived('pointing_command', 10**12)
    assert gate.offer(10**12, lambda: worked.append('stray'))
    gate.arrived('pointing_command', 60)
    assert gate.offer(60, lambda: worked.append(60)) and worked[-1] == 60


def test_lockstep_gate_counts_skipped_ticks_and_keeps_a_restarts_input_in_any_order():
    """Audit helper-71, M3 and M5: a pending tick replaced by a newer one (its input never
    came) was skipped uncounted; at a restart the gate kept only each stream's last stamp, so
    an old run's duplicate that came after the new run's input made it forget that input."""
    gate, worked = LockstepGate(('rf_sensor',)), []
    gate.arrived('rf_sensor', 100)
    assert gate.offer(100, lambda: worked.append(100))
    assert gate.offer(120, lambda: worked.append(120)) is False      # no input for 120 ...
    assert gate.offer(140, lambda: worked.append(140)) is False      # ... and 140 comes
    gate.arrived('rf_sensor', 140)
    assert worked == [100, 140] and gate.skipped == 1
    # a restart: the new run's tick-0 input, then an old run's duplicate, then the sample
    for order in (('new', 'old'), ('old', 'new')):
        g, done = LockstepGate(('pointing_command',)), []
        g.arrived('pointing_command', 500)
        assert g.offer(500, lambda: done.append(500))
        for which in order:
            g.arrived('pointing_command', 20 if which == 'new' else 500)
        assert g.offer(20, lambda: done.append(20)), order      # worked at once, either way
        assert done == [500, 20] and g.restarts == 1
    # ... but not on the old run's own input: a plant restarted at the same epoch after five
    # ticks (review helper-75: the old tick-0 input let the new tick 0 run without its own)
    g, done = LockstepGate(('pointing_command',)), []
    for t in (0, 20, 40, 60, 80):
        g.arrived('pointing_command', t)
        assert g.offer(t, lambda t=t: done.append(t))
    assert g.offer(0, lambda: done.append('new 0')) is False and g.restarts == 1
    g.arrived('pointing_command', 0)                        # the new run's answer
    assert done[-1] == 'new 0'


def test_lockstep_gate_tells_a_stale_sample_from_a_restart_and_an_input_from_the_future():
    """Audit (helper-71, high): any /encoder sample older than the last tick done was taken
    for a plant restart (every node started over and worked an old tick again); an input
    stamped several ticks ahead counted as arrived for every tick before it. Only a plant's
    tick 0 is a restart now; an older sample at another tick is stale (the node drops it),
    and an input more than one tick ahead of the newest /encoder tick has a reason to drop."""
    gate, worked = LockstepGate(('pointing_command',)), []
    for t in (100, 120, 140):
        gate.arrived('pointing_command', t)
        assert gate.offer(t, lambda t=t: worked.append(t))
    assert gate.stale(120, first_tick=False) and gate.stale_samples == 1
    assert not gate.stale(140, first_tick=False)            # the last tick again: a re-send
    assert not gate.stale(160, first_tick=False)            # the next tick
    assert not gate.stale(20, first_tick=True)              # a restarted plant's tick 0
    assert gate.restarts == 0 and gate.stale_samples == 1
    period = 20
    assert gate.ahead_reason(160, 140, period) is None      # one tick ahead: a faster node
    reason = gate.ahead_reason(240, 140, period)
    assert reason is not None and 'ticks ahead' in reason
    assert gate.ahead_reason(240, -1, period) is None       # no tick seen yet
    assert gate.ahead_reason(240, 140, 0) is None           # period not known


def test_lockstep_gate_knows_a_plant_restarted_at_the_same_or_a_later_epoch():
    """Lock-step audit L1 and L2: only a tick 0 stamped before the last tick done was taken for
    a restart. A plant started again at a later epoch (its tick 0 after tick 4) was worked as
    the next tick, on the old run's state; one started again at the last tick's stamp, or
    after its tick 0 only from another position, was taken for a re-send (the old answer
    re-published, and the new run's tick 1 worked on the old run's inputs). The tick number
    and the sample tell them apart now; a re-sent tick 0 is still a re-send."""
    pc = 'pointing_command'
    g, done, restarts = LockstepGate((pc,)), [], []
    g.on_restart = lambda old, new: restarts.append((old, new))
    for k in range(5):
        g.arrived(pc, 20 * k)
        assert g.offer(20 * k, lambda k=k: done.append(k), tick=k, sample=('a', k))
    # a later epoch: the new run's tick 0 at 1000 waits for its own command
    assert g.offer(1000, lambda: done.append('b0'), tick=0, sample=('b', 0)) is False
    assert restarts == [(80, 1000)] and g.restarts == 1
    g.arrived(pc, 1000)
    for k in (1, 2):
        g.arrived(pc, 1000 + 20 * k)
        assert g.offer(1000 + 20 * k, lambda k=k: done.append(f'b{k}'), tick=k,
                       sample=('b', k))
    assert done[-3:] == ['b0', 'b1', 'b2']
    # a plant started at the stamp of the last tick done (its tick 2): a restart, not a re-send
    repeats = []
    assert g.offer(1040, lambda: done.append('c0'), repeat=lambda: repeats.append(1040),
                   tick=0, sample=('c', 0)) is False
    assert repeats == [] and restarts[-1] == (1040, 1040) and g.restarts == 2
    g.arrived(pc, 1040)
    assert done[-1] == 'c0'
    # tick 0 re-sent (the same sample): re-published, not worked again, no restart
    assert g.offer(1040, lambda: done.append('again'), repeat=lambda: repeats.append(1040),
                   tick=0, sample=('c', 0)) is False
    assert repeats == [1040] and g.restarts == 2 and done[-1] == 'c0'
    # started again right after its tick 0, at the same epoch but elsewhere: a restart, and
    # the old run's tick 1, pending, is not worked on the new run's inputs
    assert g.offer(1060, lambda: done.append('c1'), tick=1, sample=('c', 1)) is False
    assert g.offer(1040, lambda: done.append('d0'), tick=0, sample=('d', 0)) is False
    assert g.restarts == 3 and g.pending[0] == 1040
    g.arrived(pc, 1040)                     # the new run's command for its tick 0
    assert done[-1] == 'd0'
    assert g.offer(1060, lambda: done.append('d1'), tick=1, sample=('d', 1)) is False
    g.arrived(pc, 1060)
    assert done[-1] == 'd1' and 'c1' not in done
    # a NaN in the sample: its re-send is still a re-send (NaN != NaN made it a restart)
    from antenna_interfaces.msg import EncoderState
    from antenna_pointing.nodes.common import encoder_sample_key
    m = EncoderState(tick=0, az_deg=1.0, el_deg=45.0, az_rate_deg_s=math.nan)
    assert encoder_sample_key(m) == encoder_sample_key(m)
    # samples without their tick numbers: the stamp alone (an older one is a restart)
    g2, done2 = LockstepGate(()), []
    assert g2.offer(100, lambda: done2.append(100))
    assert g2.offer(100, lambda: done2.append('again')) is False and g2.restarts == 0
    assert g2.offer(120, lambda: done2.append(120), tick=0) and g2.restarts == 0
    assert g2.offer(20, lambda: done2.append(20)) and g2.restarts == 1
    assert done2 == [100, 120, 20]


def test_controller_starts_from_the_moving_antennas_rate():
    """A controller (re)started on a moving antenna (lock-step: nothing brakes between ticks)
    started its output from 0: a velocity-command step of 0.05 deg/s, 6.7x the per-tick
    acceleration limit. bank.start_moving starts it at the measured rate (PI, LQG)."""
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.switching import ControllerBank
    from test_safety_limits import node_values
    dt = 0.02
    for kind in ('pi', 'lqg'):
        v = dict(node_values(), controller_type=kind)
        bank = ControllerBank(dt, v, lambda a: design_model_builtin('dsn34m', a, dt))
        bank.reset(10.0, 45.0)
        bank.start_moving(10.0, 45.0, 0.05, -0.02)
        # tracking a ramp at that rate from there: the first output is within one step of it
        u_az, u_el, _ = bank.step(10.0 + 0.05 * dt, 45.0 - 0.02 * dt, 0.05, -0.02,
                                  10.0 + 0.05 * dt, 45.0 - 0.02 * dt)
        step = 0.4 * dt + 1e-9
        assert abs(u_az - 0.05) <= step and abs(u_el + 0.02) <= step, (kind, u_az, u_el)
        fresh = ControllerBank(dt, v, lambda a: design_model_builtin('dsn34m', a, dt))
        fresh.reset(10.0, 45.0)                         # before: from zero
        u0, _, _ = fresh.step(10.0 + 0.05 * dt, 45.0, 0.05, 0.0, 10.0 + 0.05 * dt, 45.0)
        assert abs(u0 - 0.05) > 5 * step, (kind, u0)


# -- through ROS ---------------------------------------------------------------------------------
def _values(diags, node):
    from ros_harness import node_status
    st = node_status(diags, node)
    return None if st is None else (st, {kv.key: kv.value for kv in st.values})


@pytest.mark.integration
def test_stale_stamps_and_sim_time_in_real_time(ros_loop):
    """Real time. (1) The plant alone, the test playing the controller: velocity commands that
    answer an encoder sample 10 s old are dropped and counted, the plant stays braked (it drove
    on them at 0.3 deg/s), and the latency statistics stay clean (one such stamp made
    latency_max_ms 50 000). (2) use_sim_time is refused at runtime on the plant, and a node
    started with it (no lock-step) exits with the reason. (3) The controller drops pointing
    commands with a zero or a 100-s-old stamp (they were extrapolated by command_timeout_s of
    rate) and holds; stamped ones it tracks; a duplicated encoder sample is dropped."""
    from antenna_interfaces.msg import EncoderState, PointingCommand, ServoState, VelocityCommand
    from diagnostic_msgs.msg import DiagnosticArray
    from ros_harness import wait_until
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    ros_loop.start('velocity_loop_plant', {'model': 'rigid'})
    pub = ros_loop.publisher(VelocityCommand, '/velocity_command')
    assert wait_until(lambda: len(enc) > 10 and pub.get_subscription_count() > 0, 30.0)
    for _ in range(100):                                   # 2 s of stale answers
        m = enc.last()
        st = m.header.stamp
        cmd = VelocityCommand(az_rate_deg_s=0.3, el_rate_deg_s=0.0)
        cmd.encoder_stamp.sec, cmd.encoder_stamp.nanosec = st.sec - 10, st.nanosec
        pub.publish(cmd)
        time.sleep(0.02)
    assert all(e.braking for e in enc.msgs[-20:])
    assert max(abs(e.az_rate_deg_s) for e in enc.msgs[-20:]) < 1e-3
    assert wait_until(lambda: _values(diags, 'velocity_loop_plant') is not None and int(
        _values(diags, 'velocity_loop_plant')[1].get('dropped/velocity_command', 0)) >= 90, 5.0)
    kv = _values(diags, 'velocity_loop_plant')[1]
    # none of them counted as a loop latency (one 10-s-old stamp counted 10 000 ms)
    assert kv['latency_samples'] == '0', kv
    res = ros_loop.set_params('velocity_loop_plant', {'use_sim_time': True})
    assert not res[0].successful and 'sim time is for lock-step' in res[0].reason
    proc = ros_loop.start('wind_disturbance', {}, extra_args=['-p', 'use_sim_time:=true'])
    assert proc.wait(timeout=60) == 2
    assert 'sim time is for lock-step' in ros_loop.log('wind_disturbance')
    # (3) the controller on the plant, the test sending the pointing commands
    ros_loop.start('position_controller', {'design_model': 'rigid'})
    pcmd = ros_loop.publisher(PointingCommand, '/pointing_command')
    assert wait_until(lambda: pcmd.get_subscription_count() > 0 and len(servo) > 10, 30.0)
    now = ros_loop.node.get_clock().now

    def dropped():
        v = _values(diags, 'position_controller')
        return int(v[1].get('dropped/pointing_command', 0)) if v else 0
    # first until the controller has seen one (the writer's match on this side can come before
    # the reader's: under CI load the first samples of a new writer were lost), then 1 s of them
    for _ in range(20):
        if dropped() > 0:
            break
        pcmd.publish(PointingCommand(az_deg=0.05, el_deg=45.0, mode='TRACK'))
        wait_until(lambda: dropped() > 0, 1.2)
    n0 = dropped()
    assert n0 > 0, _values(diags, 'position_controller')
    for k in range(50):                                    # 1 s: zero, then 100-s-old stamps
        c = PointingCommand(az_deg=0.05, el_deg=45.0, az_rate_deg_s=0.2, mode='TRACK')
        if k % 2:
            c.header.stamp = (now() - rclpy_duration(100.0)).to_msg()
        pcmd.publish(c)
        time.sleep(0.02)
    assert all(s.mode == 'HOLD' for s in servo.msgs[-10:]), servo.last().mode
    assert wait_until(lambda: dropped() >= n0 + 50, 5.0), (n0, _values(diags,
                                                                       'position_controller'))
    for _ in range(25):
        c = PointingCommand(az_deg=0.05, el_deg=45.0, mode='TRACK')
        c.header.stamp = now().to_msg()
        pcmd.publish(c)
        time.sleep(0.02)
    assert wait_until(lambda: servo.last().mode == 'TRACK', 2.0), servo.last().mode
    # a duplicated /encoder sample (a replayed message) is not a second servo tick
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    assert wait_until(lambda: pub_enc.get_subscription_count() > 0, 10.0)
    pub_enc.publish(enc.last())
    assert wait_until(lambda: int(_values(diags, 'position_controller')[1].get(
        'dropped/encoder', 0)) >= 1, 5.0), _values(diags, 'position_controller')


def rclpy_duration(seconds: float):
    from rclpy.duration import Duration
    return Duration(seconds=seconds)


@pytest.mark.integration
def test_frozen_lockstep_loop_is_reported_and_old_wind_expires(ros_loop):
    """Lock-step, the plant alone and the test playing the controller (it answers each tick
    with zero rate). One /wind_disturbance sample (0.05 deg/s at the velocity input) stamped
    for the current tick moves the antenna until wind_timeout_s (2 s) of sim time, then
    expires, as in real time (it was applied for ever); one stamped with the wall clock (a year
    from the sim time) is dropped. When the test stops answering, the loop freezes (the safe
    state) and the plant says so on /diagnostics within ~3 s: its reports used to run on sim
    time and stopped with the loop."""
    from antenna_interfaces.msg import EncoderState, VelocityCommand, WindDisturbance
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from ros_harness import sim_s, wait_until
    enc = ros_loop.subscribe(EncoderState, '/encoder', depth=2000)
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('velocity_loop_plant', {'lockstep': True, 'model': 'rigid',
                                           'lockstep_resend_s': 0.2})
    pub = ros_loop.publisher(VelocityCommand, '/velocity_command')
    wind = ros_loop.publisher(WindDisturbance, '/wind_disturbance')
    assert wait_until(lambda: len(enc) >= 1 and pub.get_subscription_count() > 0
                      and wind.get_subscription_count() > 0, 30.0)

    def answer(ticks: int):
        last = None
        for _ in range(ticks):
            assert wait_until(lambda: enc.last() is not None
                              and enc.last().header.stamp != last, 5.0)
            last = enc.last().header.stamp
            pub.publish(VelocityCommand(encoder_stamp=last))
    answer(10)
    w = WindDisturbance(az_velocity_deg_s=0.05)
    w.header.stamp = enc.last().header.stamp
    wind.publish(w)
    bogus = WindDisturbance(el_velocity_deg_s=0.05)
    bogus.header.stamp = ros_loop.node.get_clock().now().to_msg()       # wall clock
    wind.publish(bogus)
    time.sleep(0.2)
    t_w = sim_s(enc.last())
    answer(200)                                            # 4 s of sim time
    moved = [m for m in enc.msgs if t_w + 0.2 <= sim_s(m) <= t_w + 0.8]
    late = [m for m in enc.msgs if sim_s(m) >= t_w + 3.0]
    assert moved and max(m.az_rate_deg_s for m in moved) > 0.02       # the wind acted
    assert late and max(abs(m.az_rate_deg_s) for m in late) < 1e-3    # and expired
    assert max(abs(m.el_rate_deg_s) for m in enc.msgs) < 1e-6         # the wall-stamped one
    st, kv = _values(diags, 'velocity_loop_plant')
    assert int(kv.get('dropped/wind_disturbance', 0)) == 1, kv
    # no more answers: frozen, and reported
    t0 = time.monotonic()
    assert wait_until(lambda: 'lock-step frozen' in _values(diags, 'velocity_loop_plant')[0]
                      .message, 6.0), _values(diags, 'velocity_loop_plant')
    assert _values(diags, 'velocity_loop_plant')[0].level == DiagnosticStatus.WARN
    assert time.monotonic() - t0 < 4.5


@pytest.mark.parametrize('kind', ['pi', 'lqg'])
def test_hold_at_the_stopping_point_does_not_reverse(kind):
    """A slew at 0.8 deg/s whose command stream stops: holding the encoder position of that
    moment ran the antenna 0.89 deg past it and back; the hold at the stopping point
    (core.controller.stopping_point_deg, the CPP's 0.36 deg/s^2) stops within 10 mdeg of it."""
    from antenna_pointing.core.controller import stopping_point_deg
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    from antenna_pointing.core.switching import ControllerBank
    from test_safety_limits import DT, node_values
    v = dict(node_values(), controller_type=kind)
    past = {}
    for rule in ('encoder', 'stop'):
        bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
        plant = VelocityLoopPlant(PlantConfig(), az_deg=0.0, el_deg=45.0)
        s = plant.step(0.0, 0.0, 0.0)
        bank.reset(s.az_deg, s.el_deg)
        for _ in range(int(10.0 / DT)):                  # slewing toward 20 deg
            u_az, u_el, _ = bank.step(20.0, 45.0, 0.0, 0.0, s.az_deg, s.el_deg)
            s = plant.step(u_az, u_el, DT)
        assert s.az_rate_deg_s == pytest.approx(0.8, abs=0.01)
        a = v['cpp_accel_fraction'] * v['accel_limit_deg_s2']
        hold = s.az_deg if rule == 'encoder' else stopping_point_deg(s.az_deg,
                                                                     s.az_rate_deg_s, a)
        top = -1e9
        for _ in range(int(40.0 / DT)):
            u_az, u_el, _ = bank.step(hold, 45.0, 0.0, 0.0, s.az_deg, s.el_deg)
            s = plant.step(u_az, u_el, DT)
            top = max(top, s.az_deg)
        past[rule] = top - hold
        assert abs(s.az_deg - hold) < 1e-4                # at rest at the hold point
    assert past['encoder'] > 0.85 and past['stop'] < 0.01, past


@pytest.mark.parametrize('kind, extra', [('lqg', {}), ('hinf', {'hinf_b1_gain': 1000.0})])
def test_a_controller_started_on_a_moving_antenna_meets_no_innovation(kind, extra):
    """Review helper-79, M1: the node starts a controller on a moving antenna with
    bank.reset + bank.start_moving and steps it at the same encoder reading; start_moving's
    hand-over, which now predicts the estimate one tick on, then met an innovation of -u dt:
    1.4 mdeg (LQG) and 3.0 mdeg (H-inf, b1_gain 1000) at 0.5 deg/s. It hands over from a
    controller one tick back along the motion now. The AZ design model as the plant, moving
    steadily at 0.5 deg/s."""
    from test_schedule import _bank
    rate, dt = 0.5, 0.02
    b = _bank(controller_type=kind, **extra)
    m = b.model('az')
    A, B, C = m.A, m.B.ravel(), m.C.ravel()
    x = np.zeros(m.nstates)
    x[1:] = np.linalg.solve(np.eye(m.nstates - 1) - A[1:, 1:], B[1:] * rate)
    x[0] = 100.0
    y = float(C @ x)
    b.reset(y, 45.0)
    b.start_moving(y, 45.0, rate, 0.0)
    errs = []
    for k in range(300):
        y, r = float(C @ x), 100.0 + rate * k * dt
        u, _, _ = b.step(r, 45.0, rate, 0.0, y, 45.0)
        errs.append(1000.0 * abs(r - y))
        x = A @ x + B * u
    assert max(errs) < 0.05, max(errs)
