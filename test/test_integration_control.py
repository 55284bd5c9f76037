"""controller_type switched at runtime through ROS parameters while tracking (Ch. 8-9)."""
from __future__ import annotations

import time

import pytest
from antenna_interfaces.msg import ServoState, VelocityCommand

from ros_harness import wait_until

pytestmark = pytest.mark.integration

ACCEL_LIMIT = 0.4
DT = 0.02


def test_switch_pi_lqg_hinf_while_tracking(ros_loop):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m'})
    ros_loop.start('position_controller', {'kp': 0.6, 'ki': 0.06, 'feedforward': True,
                                           'cpp': True, 'design_worker_at_start': True})
    ros_loop.start('trajectory_predict', {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.02,
                                          'ramp_el_rate_deg_s': 0.01})
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 30.0), \
        ros_loop.log('position_controller')

    def acquired():
        # switch while tracking, not while acquiring the ramp: the ramp starts with the
        # trajectory node, seconds before the controller on a loaded machine, and an
        # acquisition at the acceleration limit would make the first switch start from a
        # limited output (a jump of one tick's limit in the unlimited outputs)
        last = servo.since(time.monotonic() - 1.0)
        return len(last) > 40 and all(
            abs(m.az.servo_error_mdeg) < 1.5 and abs(m.el.servo_error_mdeg) < 1.5
            and not (m.az.accel_limited or m.el.accel_limited) for m in last)
    assert wait_until(acquired, 30.0), 'ramp not acquired in 30 s'
    time.sleep(1.0)
    t_switch = time.monotonic()
    for kind in ('lqg', 'hinf', 'pi', 'lqg'):
        # the parameter answer waits for the design, in a nice-10 worker process: on a loaded
        # CI machine (three loops at once) the first LQG design once took more than 10 s
        res = ros_loop.set_params('position_controller', {'controller_type': kind},
                                   timeout=60.0)
        assert res[0].successful, res[0].reason
        assert wait_until(lambda: servo.last().controller_type == kind, 5.0), kind
        time.sleep(2.0)
        window = [m for m in servo.msgs[-50:]]
        assert all(m.mode == 'TRACK' for m in window)
        # keeps tracking the ramp within a few mdeg under every controller
        assert max(abs(m.az.servo_error_mdeg) for m in window) < 5.0, kind
        assert max(abs(m.el.servo_error_mdeg) for m in window) < 5.0, kind
        names = list(servo.last().gain_names)
        assert ('q_i' in names) if kind != 'pi' else ('kp' in names and 'q_i' not in names)
    # no jump in the velocity command above one tick's acceleration limit across the switches
    # (between the answers to consecutive encoder samples: a message the probe missed under
    # load would look like a jump over two ticks, and the encoder watchdog's zero-rate command
    # after a machine stall -- encoder_stamp 0, a safety stop tested on its own in
    # test_integration_bad_input -- is no switch; CI saw a 0.0198 deg/s step of that kind once)
    after = [c for c, t in zip(cmds.msgs, cmds.times) if t >= t_switch]

    def enc_s(c):
        return c.encoder_stamp.sec + 1e-9 * c.encoder_stamp.nanosec
    steps = [(a, b) for a, b in zip(after, after[1:])
             if abs(enc_s(b) - enc_s(a) - DT) < 0.25 * DT]
    assert len(steps) > 300, (len(steps), len(after))     # ~4 x 2 s of 50-Hz answers
    jumps = [abs(b.az_rate_deg_s - a.az_rate_deg_s) for a, b in steps]
    jumps += [abs(b.el_rate_deg_s - a.el_rate_deg_s) for a, b in steps]
    assert max(jumps) <= ACCEL_LIMIT * DT + 1e-9
    # ... and the limiter did not hide a bump: at each handover (the first tick of the new
    # type) the controllers' own, unlimited output moves less than one tick's acceleration
    # limit, and the limiter does not act (a core run of the same switches: 0.0004 deg/s).
    # Away from the handovers the real-time loop's timing jitter moves the high-gain H-inf
    # output by more than that, so only the handover ticks are judged.
    states = [m for m, t in zip(servo.msgs, servo.times) if t >= t_switch]
    pairs = [(a, b) for a, b in zip(states, states[1:]) if b.ticks == a.ticks + 1]
    switches = [(a, b) for a, b in pairs if a.controller_type != b.controller_type]
    assert len(switches) >= 3, [(a.controller_type, b.controller_type) for a, b in switches]
    for a, b in switches:
        for ax in ('az', 'el'):
            jump = abs(getattr(b, ax).velocity_command_unlimited_deg_s
                       - getattr(a, ax).velocity_command_unlimited_deg_s)
            assert jump <= ACCEL_LIMIT * DT, (a.controller_type, b.controller_type, ax, jump)
            assert not (getattr(b, ax).accel_limited or getattr(b, ax).rate_limited)
    # weights retuned at runtime (design off the control path), invalid weights refused
    res = ros_loop.set_params('position_controller', {'lqg_q_p': 20.0})
    assert res[0].successful, res[0].reason
    res = ros_loop.set_params('position_controller', {'lqg_q_p': -1.0})
    assert not res[0].successful and 'lqg_q_p' in res[0].reason
    res = ros_loop.set_params('position_controller', {'lqg_q_f': [float('nan')]})
    assert not res[0].successful
    # the estimator's velocity-input noise (wind rejection) at runtime; negative refused
    res = ros_loop.set_params('position_controller', {'lqg_v_u': 1e6})
    assert res[0].successful, res[0].reason
    res = ros_loop.set_params('position_controller', {'lqg_v_u': -1.0})
    assert not res[0].successful and 'lqg_v_u' in res[0].reason
    # V = Q off: the estimator's own process noise (the wind-tuned LQG of Table 8.1), and back
    res = ros_loop.set_params('position_controller', {'lqg_v_equals_q': False, 'lqg_v_p': 1e-6,
                                                      'lqg_v_f': [0.0]})
    assert res[0].successful, res[0].reason
    res = ros_loop.set_params('position_controller', {'lqg_v_equals_q': True})
    assert res[0].successful, res[0].reason
    n = len(servo)
    time.sleep(1.0)
    assert len(servo) - n > 30 and servo.last().controller_type == 'lqg'
    q_p = list(servo.last().gain_values)[list(servo.last().gain_names).index('q_p')]
    assert q_p == pytest.approx(20.0)
    v_u = list(servo.last().gain_values)[list(servo.last().gain_names).index('v_u')]
    assert v_u == pytest.approx(1e6)
    # EL weights of its own at runtime (one request, as a params file sets them)
    res = ros_loop.set_params('position_controller', {'lqg_el_separate': True,
                                                      'lqg_el_q_p': 30.0})
    assert all(r.successful for r in res), [r.reason for r in res]
    def gains():
        return dict(zip(servo.last().gain_names, servo.last().gain_values))
    # (rclpy sets a request's parameters one by one: each is validated and applied in turn)
    assert wait_until(lambda: gains().get('el_q_p') == pytest.approx(30.0), 5.0), gains()
    g = gains()
    assert g['el_q_p'] == pytest.approx(30.0) and g['q_p'] == pytest.approx(20.0)
    assert g['el_kp'] != pytest.approx(g['kp'], rel=0.05)
    # the AZ gain schedule by elevation at runtime (designs and band checks in the worker): the
    # antenna near 45 deg EL runs the 45-deg design of the 30-deg bands; a step below 5 deg is
    # refused with the reason and the schedule stays; off again: no design elevation reported
    res = ros_loop.set_params('velocity_loop_plant', {'az_elevation_dependent': True})
    assert res[0].successful, res[0].reason
    # (the answer waits for three designs and their band checks in the low-priority design
    # worker, 1.5 s on an idle machine: a CI run at three tests a time took over 10 s)
    res = ros_loop.set_params('position_controller', {'az_schedule_step_deg': 30.0},
                              timeout=60.0)
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: gains().get('az_design_el_deg') == pytest.approx(45.0), 5.0), \
        gains()
    res = ros_loop.set_params('position_controller', {'az_schedule_step_deg': 3.0})
    assert not res[0].successful and '>= 5.0' in res[0].reason, res[0].reason
    time.sleep(1.0)
    window = servo.since(time.monotonic() - 0.8)
    assert len(window) > 20 and gains().get('az_design_el_deg') == pytest.approx(45.0)
    assert all(abs(m.az.servo_error_mdeg) < 5.0 and m.mode == 'TRACK' for m in window)
    res = ros_loop.set_params('position_controller', {'az_schedule_step_deg': 0.0}, timeout=60.0)
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: 'az_design_el_deg' not in gains(), 5.0), gains()


def test_the_gain_schedule_changes_band_through_ros(ros_loop):
    """The AZ gain schedule as the nodes run it (lock-step): the elevation-dependent plant,
    the H-inf with 30-deg bands and an EL ramp from 57 deg at 0.5 deg/s. /servo_state reports
    the 45-deg design, then the 75-deg one from where the elevation passes 61 deg (the band
    edge plus the hysteresis); at that tick the AZ controller's own output moves less than one
    tick's acceleration limit and no limiter acts."""
    from ros_harness import start_lockstep_loop
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=2000)
    start_lockstep_loop(ros_loop, {
        'position_controller': {'controller_type': 'hinf', 'az_schedule_step_deg': 30.0,
                                'design_worker_at_start': False},
        'trajectory_predict': {'profile': 'ramp', 'az_deg': 10.0, 'el_deg': 57.0,
                               'ramp_az_rate_deg_s': 0.01, 'ramp_el_rate_deg_s': 0.5}},
        {'model': 'dsn34m', 'az_elevation_dependent': True, 'initial_az_deg': 10.0,
         'initial_el_deg': 57.0})
    assert wait_until(lambda: len(servo) >= 600, 120.0), (
        len(servo), ros_loop.log('position_controller')[-2000:])
    with servo.lock:
        msgs = sorted(servo.msgs, key=lambda m: m.ticks)[:600]

    def design_el(m):
        g = dict(zip(m.gain_names, m.gain_values))
        return g.get('az_design_el_deg')
    els = [design_el(m) for m in msgs]
    changes = [k for k in range(1, len(els)) if els[k] != els[k - 1]]
    assert els[0] == 45.0 and els[-1] == 75.0 and len(changes) == 1, (els[0], els[-1], changes)
    k = changes[0]
    a, b = msgs[k - 1], msgs[k]
    assert b.ticks == a.ticks + 1
    assert 60.9 < b.el.encoder_deg < 61.2, b.el.encoder_deg
    jump = abs(b.az.velocity_command_unlimited_deg_s - a.az.velocity_command_unlimited_deg_s)
    assert jump <= ACCEL_LIMIT * DT, jump
    assert not (b.az.accel_limited or b.az.rate_limited)
    after = [abs(m.az.servo_error_mdeg) for m in msgs[k:k + 100]]
    assert max(after) < 0.5, max(after)
