"""wind_disturbance drives the plant through ROS; the position controller stows in high wind."""
from __future__ import annotations

import math
import time

import pytest
from antenna_interfaces.msg import ServoState, WindDisturbance
from diagnostic_msgs.msg import DiagnosticArray

from ros_harness import sim_s, stamped_between, start_lockstep_loop, wait_until

pytestmark = pytest.mark.integration


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def test_servo_error_grows_with_wind_speed(ros_loop):
    """In lock-step: the plant awaits the wind of each tick (sim time, deterministic)."""
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=1000)
    start_lockstep_loop(ros_loop, {
        'position_controller': {'kp': 0.6, 'ki': 0.06},
        'trajectory_predict': {'profile': 'fixed', 'az_deg': 0.0, 'el_deg': 45.0},
        'wind_disturbance': {'mean_speed_kmh': 16.0, 'gust_model': 2, 'steady_enabled': False,
                             'seed': 3}},
        {'model': 'dsn34m', 'lockstep_wait_for': 'velocity_command,wind_disturbance'})
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 60.0)
    t0 = sim_s(servo.last()) + 3.0
    assert wait_until(lambda: sim_s(servo.last()) >= t0 + 8.0, 60.0)
    slow = stamped_between(servo, t0, t0 + 8.0)
    res = ros_loop.set_params('wind_disturbance', {'mean_speed_kmh': 32.0})
    assert res[0].successful, res[0].reason
    t1 = sim_s(servo.last()) + 3.0
    assert wait_until(lambda: sim_s(servo.last()) >= t1 + 8.0, 60.0)
    fast = stamped_between(servo, t1, t1 + 8.0)
    assert len(slow) > 350 and len(fast) > 350          # ~400 ticks each
    e_slow = rms([m.el.servo_error_mdeg for m in slow])
    e_fast = rms([m.el.servo_error_mdeg for m in fast])
    assert e_slow > 0.01, 'the wind must move the antenna'
    assert 2.0 < e_fast / e_slow < 8.0, (e_slow, e_fast)
    # gust model 1, front wind (direction 0, antenna AZ 0): the gust moment rocks the dish
    # about EL and enters the plant's structure at the dish, which the lightly damped modes
    # amplify (Table 5.2 scenario: EL 5.1 mdeg through the dish, 1.3 as a drive torque)
    wind = ros_loop.subscribe(WindDisturbance, '/wind_disturbance', depth=1000)
    res = ros_loop.set_params('wind_disturbance', {'gust_model': 1})
    assert res[0].successful, res[0].reason
    t2 = sim_s(servo.last()) + 3.0
    assert wait_until(lambda: sim_s(servo.last()) >= t2 + 8.0, 60.0)
    dish = stamped_between(servo, t2, t2 + 8.0)
    e_dish = rms([m.el.servo_error_mdeg for m in dish])
    assert e_dish > 1.5 * e_fast, (e_fast, e_dish)
    w = [m for m in wind.msgs if m.gust_model == 1]
    assert w and max(abs(m.el_dish_moment_nm) for m in w) > 0.0
    peak = max(abs(m.el_dish_moment_nm) for m in w)
    # yaw = direction - antenna AZ, the antenna within mdeg of AZ 0: sin^2(yaw) ~ 1e-10
    assert all(abs(m.az_dish_moment_nm) < 1e-6 * peak and abs(m.el_torque_nm) < 1e-6 * peak
               for m in w)


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_wind_stow_engages_and_releases_with_hysteresis(ros_loop):
    """In lock-step: the stow slews and the release hold time run in sim time."""
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=1000)
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    wind = ros_loop.subscribe(WindDisturbance, '/wind_disturbance', depth=20000)
    start_lockstep_loop(ros_loop, {
        'position_controller': {'stow_wind_speed_m_s': 10.0, 'stow_release_wind_speed_m_s': 7.0,
                                'stow_release_hold_s': 3.0, 'stow_el_deg': 50.0,
                                'lockstep_wait_for': 'pointing_command,wind_disturbance'},
        'trajectory_predict': {'profile': 'fixed', 'az_deg': 0.0, 'el_deg': 45.0},
        'wind_disturbance': {'mean_speed_m_s': 5.0, 'gusts_enabled': False,
                             'steady_enabled': False}},
        {'model': 'dsn34m', 'lockstep_wait_for': 'velocity_command,wind_disturbance'})
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 60.0)
    assert ros_loop.set_params('wind_disturbance', {'mean_speed_m_s': 12.0})[0].successful
    assert wait_until(lambda: servo.last().mode == 'STOW', 5.0), 'stow must engage above 10 m/s'
    assert servo.last().el.command_deg == pytest.approx(50.0)
    assert wait_until(lambda: abs(servo.last().el.encoder_deg - 50.0) < 0.01, 40.0)
    assert ros_loop.set_params('wind_disturbance', {'mean_speed_m_s': 8.5})[0].successful
    t_hold = sim_s(servo.last())
    assert wait_until(lambda: sim_s(servo.last()) >= t_hold + 4.0, 20.0)
    assert all(m.mode == 'STOW' for m in stamped_between(servo, t_hold, t_hold + 4.0))
    assert ros_loop.set_params('wind_disturbance', {'mean_speed_m_s': 5.0})[0].successful
    assert wait_until(lambda: servo.last().mode == 'TRACK', 10.0)
    # the hold starts at the first wind sample below the release speed (its sim stamp); the
    # probe's latest servo sample when the change was accepted lags the lock-step loop by
    # an unknown number of ticks on a loaded machine, so it is no reference
    last_windy = max(i for i, m in enumerate(wind.msgs) if m.mean_speed_m_s > 8.0)
    calm = wind.msgs[last_windy + 1]
    assert calm.mean_speed_m_s == pytest.approx(5.0)
    released = next(m for m in servo.msgs
                    if stamp_ns(m.header.stamp) > stamp_ns(calm.header.stamp)
                    and m.mode == 'TRACK')
    # in integer nanoseconds: seconds near 1.77e9 as floats lose 1e-7 s
    held_s = 1e-9 * (stamp_ns(released.header.stamp) - stamp_ns(calm.header.stamp))
    # the controller awaits the wind: each tick works on its own sample, so the release comes
    # at the tick 3 s after the calm sample's (a hold in wall time would be ~30 s of sim time;
    # not awaited, the sample reached the tick it happened to, 3.04 s measured)
    assert 2.999 <= held_s <= 3.021, ('release at the 3-s hold time (sim time)', held_s)
    assert wait_until(lambda: abs(servo.last().el.encoder_deg - 45.0) < 0.01, 40.0)
    stow_diag = [kv.value for a in diags.msgs for st in a.status
                 if st.name == 'position_controller' for kv in st.values
                 if kv.key == 'stow_engagements']
    assert stow_diag and stow_diag[-1] == '1'
