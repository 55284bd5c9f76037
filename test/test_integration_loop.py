"""The three foundation nodes as separate processes, checked through ROS only.

velocity_loop_plant + position_controller + trajectory_predict in one ROS domain; the test sees
them as `ros2 topic echo` and `ros2 param set` would.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from antenna_interfaces.msg import EncoderState, ServoState

from ros_harness import wait_until

pytestmark = pytest.mark.integration

PLANT = {'model': 'dsn34m'}
# P-only controller, no feedforward, no CPP: the velocity-offset error is v/kp (eq 7.6-7.7).
P_ONLY = {'kp': 0.5, 'ki': 0.0, 'feedforward': False, 'cpp': False}


def start_loop(loop, plant=None, controller=None, trajectory=None, spawn=None):
    loop.start('velocity_loop_plant', {**PLANT, **(plant or {})}, spawn=spawn)
    loop.start('position_controller', controller or {}, spawn=spawn)
    loop.start('trajectory_predict', trajectory or {'profile': 'fixed', 'az_deg': 0.0,
                                                    'el_deg': 45.0}, spawn=spawn)


def wait_tracking(loop, servo, timeout=30.0):
    ok = wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', timeout)
    assert ok, ('loop did not start tracking:\n' + loop.log('position_controller')[-2000:]
                + loop.log('velocity_loop_plant')[-2000:])


def mean_error(msgs, axis='az'):
    xs = [getattr(m, axis).servo_error_mdeg for m in msgs]
    return sum(xs) / len(xs)


def test_loop_tracks_ramp(ros_loop):
    """PI + feedforward follows a 0.02 deg/s azimuth ramp; the encoder moves at the ramp rate.
    The three nodes start as `ros2 run` starts them (`python -m antenna_pointing.nodes.<node>`,
    not forked from the test worker's preloaded forkserver as in the other tests)."""
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    start_loop(ros_loop, controller={'kp': 0.6, 'ki': 0.06, 'feedforward': True, 'cpp': True},
               trajectory={'profile': 'ramp', 'ramp_az_rate_deg_s': 0.02,
                           'ramp_el_rate_deg_s': -0.01}, spawn='exec')
    wait_tracking(ros_loop, servo)

    def acquired():
        # the transient of acquiring the moving ramp: the ramp starts with the trajectory node,
        # which is up 1-3 s before the controller (tens of mdeg to acquire); acquired when a
        # whole second of samples is within 1.5 mdeg on both axes (~6 s after tracking begins)
        last = servo.since(time.monotonic() - 1.0)
        return len(last) > 40 and all(abs(m.az.servo_error_mdeg) < 1.5 and
                                      abs(m.el.servo_error_mdeg) < 1.5 for m in last)
    assert wait_until(acquired, 30.0), 'ramp not acquired in 30 s'
    t0 = time.monotonic()
    time.sleep(4.0)
    window = servo.since(t0)
    encs = enc.since(t0)
    assert len(window) > 150, 'expected ~50 Hz servo state'
    rate_az = (encs[-1].az_deg - encs[0].az_deg) / ((encs[-1].tick - encs[0].tick) / 50.0)
    rate_el = (encs[-1].el_deg - encs[0].el_deg) / ((encs[-1].tick - encs[0].tick) / 50.0)
    assert rate_az == pytest.approx(0.02, rel=0.05)
    assert rate_el == pytest.approx(-0.01, rel=0.05)
    # with feedforward and integral action the ramp is followed within a few tenths of a mdeg
    # (max 0.26-0.51 mdeg in five runs; 1.4 mdeg in a run where the whole machine was slow); a
    # stall of the machine itself (this VM freezes its CPUs for 11-60 ms every 120 s,
    # BENCHMARKS.md) once gave a 3.3-mdeg spike in the window, so the original 3-mdeg bound is
    # on the 95th percentile, with the maximum only sanity-checked
    for axis in ('az', 'el'):
        err = sorted(abs(getattr(m, axis).servo_error_mdeg) for m in window)
        assert err[int(0.95 * len(err))] < 3.0, (axis, err[-10:])
        assert err[-1] < 10.0, (axis, err[-10:])


def test_runtime_kp_change_changes_response(ros_loop):
    """A P loop lags a ramp by v/kp; `ros2 param set kp` (0.4 -> 0.8) halves the lag. In
    lock-step (sim time, ~5x real time), so the 21 s of settling and windows cost ~5 s; the
    real-time parameter services are the next test's."""
    from ros_harness import sim_s, stamped_between, start_lockstep_loop
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=2000)
    start_lockstep_loop(ros_loop, {
        'position_controller': dict(P_ONLY, kp=0.4),
        'trajectory_predict': {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.02,
                               'ramp_el_rate_deg_s': 0.0}}, PLANT)
    wait_tracking(ros_loop, servo)
    # 1/kp = 2.5 s time constant: 11 sim s settle to the steady lag, then a 2-s window
    t0 = sim_s(servo.last()) + 11.0
    assert wait_until(lambda: sim_s(servo.last()) >= t0 + 2.0, 60.0)
    lag_before = mean_error(stamped_between(servo, t0, t0 + 2.0))
    assert lag_before == pytest.approx(1000 * 0.02 / 0.4, rel=0.1)
    res = ros_loop.set_params('position_controller', {'kp': 0.8})
    assert res[0].successful, res[0].reason
    t1 = sim_s(servo.last()) + 6.0      # the change is in by the next tick; 1/kp = 1.25 s
    assert wait_until(lambda: sim_s(servo.last()) >= t1 + 2.0, 60.0)
    after = stamped_between(servo, t1, t1 + 2.0)
    assert mean_error(after) == pytest.approx(1000 * 0.02 / 0.8, rel=0.1)
    kp_index = list(after[-1].gain_names).index('kp')
    assert after[-1].gain_values[kp_index] == pytest.approx(0.8)


def test_rejected_parameters_keep_old_value_and_loop_runs(ros_loop):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    start_loop(ros_loop, controller={'kp': 0.6, 'ki': 0.06})
    wait_tracking(ros_loop, servo)
    # ki above the critical integral gain 0.25 kp^2 = 0.09 (eq 7.10)
    res = ros_loop.set_params('position_controller', {'ki': 0.2})
    assert not res[0].successful
    assert 'critical' in res[0].reason and '7.10' in res[0].reason
    res = ros_loop.set_params('position_controller', {'kp': -1.0})
    assert not res[0].successful and res[0].reason
    res = ros_loop.set_params('position_controller', {'kp': math.nan})
    assert not res[0].successful and 'kp' in res[0].reason
    res = ros_loop.set_params('velocity_loop_plant', {'rate_limit_deg_s': -0.5})
    assert not res[0].successful and res[0].reason
    assert ros_loop.get_params('position_controller', ['kp', 'ki']) == {'kp': 0.6, 'ki': 0.06}
    n = len(servo)
    time.sleep(1.0)
    assert len(servo) - n > 30, 'the loop must keep running after rejected changes'
    assert servo.last().mode == 'TRACK'


def test_stopping_trajectory_holds_position(ros_loop):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    # P + feedforward: the hold transient decays with 1/kp = 1.7 s (no slow integral mode)
    start_loop(ros_loop, controller={'kp': 0.6, 'ki': 0.0, 'feedforward': True},
               trajectory={'profile': 'ramp', 'ramp_az_rate_deg_s': 0.05})
    wait_tracking(ros_loop, servo)
    time.sleep(3.0)
    assert ros_loop.stop('trajectory_predict') == 0
    assert wait_until(lambda: servo.last().mode == 'HOLD', 5.0)
    held_cmd = servo.last().az.command_deg
    time.sleep(8.0)            # come to rest at the held position (4.7 time constants;
    #                            it holds where it can stop: no slew back)
    t0 = time.monotonic()
    time.sleep(3.0)
    held = enc.since(t0)
    span = max(m.az_deg for m in held) - min(m.az_deg for m in held)
    assert span < 0.001, f'antenna must hold (moved {span * 1000:.3f} mdeg)'
    assert abs(held[-1].az_deg - held_cmd) < 0.001
    assert all(m.mode == 'HOLD' and m.az.command_deg == held_cmd for m in servo.since(t0))


def test_stopping_controller_brakes_plant(ros_loop):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    start_loop(ros_loop, plant={'command_timeout_s': 0.2},
               controller={'kp': 0.6, 'ki': 0.06, 'feedforward': True},
               trajectory={'profile': 'ramp', 'ramp_az_rate_deg_s': 0.1})
    wait_tracking(ros_loop, servo)
    time.sleep(8.0)            # acquired the ramp (it started before the loop tracked)
    t_move = time.monotonic()
    time.sleep(1.0)
    w = enc.since(t_move)
    assert not any(m.braking for m in w)
    moving_rate = (w[-1].az_deg - w[0].az_deg) / ((w[-1].tick - w[0].tick) / 50.0)
    assert moving_rate == pytest.approx(0.1, rel=0.1)
    t_stop = time.monotonic()
    assert ros_loop.stop('position_controller') == 0
    assert wait_until(lambda: enc.last().braking, 2.0), 'plant must brake'
    brake_msgs = [m for m in enc.since(t_stop) if m.braking]
    first = brake_msgs[0]
    after_stop = enc.since(t_stop)
    # the brake engages within the timeout (+ one tick and the process exit time)
    assert after_stop.index(first) <= (0.2 + 0.5) * 50
    # the commanded rate ramps to zero at the 0.4 deg/s^2 limit (0.25 s); the lightly damped
    # 2-3 Hz structural modes ring on for a few seconds about the rest position, so the rest
    # rate is the least-squares slope over 2 s (5 cycles), not an endpoint difference, which
    # reads the ringing as motion
    time.sleep(1.5)
    t1 = time.monotonic()
    time.sleep(2.0)
    w = enc.since(t1)
    ticks = np.array([m.tick for m in w], float) / 50.0
    mean_rate = np.polyfit(ticks - ticks[0], [m.az_deg for m in w], 1)[0]
    assert abs(mean_rate) < 0.0005, f"plant must come to rest (mean rate {mean_rate} deg/s)"
    assert all(m.braking for m in w)


def test_station_scheduling_and_statistics_reset(ros_loop):
    """`realtime_priority` puts every thread of plant and controller under SCHED_FIFO (or, without
    the privilege, says why not on /diagnostics), `nice` renices an auxiliary node, and the
    plant's `~/reset_statistics` restarts its latency / missed-tick window."""
    import os
    from diagnostic_msgs.msg import DiagnosticArray
    from std_srvs.srv import Trigger
    from test_integration_faults import diag_value
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    start_loop(ros_loop, plant={'realtime_priority': 10}, controller={'realtime_priority': 10},
               trajectory={'profile': 'fixed', 'az_deg': 0.0, 'el_deg': 45.0, 'nice': 3})
    wait_tracking(ros_loop, servo)
    names = ('velocity_loop_plant', 'position_controller', 'trajectory_predict')
    assert wait_until(lambda: all(diag_value(diags, n, 'scheduling') for n in names), 5.0)
    sched = {n: diag_value(diags, n, 'scheduling') for n in names}
    pids = {n: ros_loop.procs[n].pid for n in names}
    for n in names[:2]:
        tids = [int(t) for t in os.listdir(f'/proc/{pids[n]}/task')]
        if sched[n].startswith('SCHED_FIFO 10'):
            assert all(os.sched_getscheduler(t) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
                       for t in tids), n
        else:                                  # no privilege here: reported, not applied
            assert sched[n].startswith('normal (refused'), sched[n]
            assert all(os.sched_getscheduler(t) == os.SCHED_OTHER for t in tids), n
    assert sched['trajectory_predict'].startswith('nice 3'), sched['trajectory_predict']
    tids = [int(t) for t in os.listdir(f'/proc/{pids["trajectory_predict"]}/task')]
    assert all(os.getpriority(os.PRIO_PROCESS, t) == 3 for t in tids)
    # statistics reset: the window restarts near zero ticks and keeps counting
    time.sleep(1.5)
    before = int(diag_value(diags, 'velocity_loop_plant', 'statistics_ticks'))
    assert before >= 50
    client = ros_loop.node.create_client(Trigger, '/velocity_loop_plant/reset_statistics')
    assert client.wait_for_service(timeout_sec=10.0)
    fut = client.call_async(Trigger.Request())
    assert wait_until(fut.done, 10.0) and fut.result().success, fut.result()
    t_reset = time.monotonic()
    n0 = len(diags.msgs)

    def fresh():
        if len(diags.msgs) <= n0:
            return None
        return diag_value(diags, 'velocity_loop_plant', 'statistics_ticks')
    assert wait_until(lambda: fresh() is not None and
                      int(fresh()) < 50 * (time.monotonic() - t_reset) + 10, 3.0), fresh()
    assert int(fresh()) < before
    assert int(diag_value(diags, 'velocity_loop_plant', 'missed_ticks')) <= 1
