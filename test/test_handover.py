"""ControllerBank hand-overs and changes at a tick (audit helper-96): a rate-limit cut with a
type switch, a request whose new weights need its own lower kaw, all-or-nothing changes, a
switch right after bad-input ticks, readings and positions that are not numbers, and the
schedule's hysteresis message."""
from __future__ import annotations

import numpy as np
import pytest

from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
from test_schedule import DT, _bank


def _request(bank, **changes):
    candidate = dict(bank._values, **changes)
    reason, staged = bank.validate(candidate, changes)
    assert reason is None, reason
    bank.apply(candidate, changes, staged)


def _slew(bank, cut_at, changes, n=1200):
    """A 30-deg AZ slew with the CPP on; ``changes`` requested at tick ``cut_at``. The
    velocity commands and the AZ CPP rate per tick."""
    plant = VelocityLoopPlant(PlantConfig(encoder_noise_deg=0.0, encoder_resolution_deg=0.0),
                              az_deg=10.0, el_deg=45.0)
    s = plant.step(0.0, 0.0, 0.0)
    bank.reset(s.az_deg, s.el_deg)
    us, cpp = [], []
    for i in range(n):
        if i == cut_at:
            _request(bank, **changes)
        u, ue, _ = bank.step(40.0, 45.0, 0.0, 0.0, s.az_deg, s.el_deg)
        us.append(u)
        cpp.append(bank.axes['az'].preprocessor.u_deg_s)
        s = plant.step(u, ue, DT)
    return np.array(us), np.array(cpp)


@pytest.mark.parametrize('to', ['lqg', 'pid'])
def test_a_rate_cut_with_a_switch_ramps_down_at_the_acceleration_limit(to):
    """The preprocessor reaches a lowered rate limit at the acceleration limit; a hand-over
    in the same request clamped the carried rate to it in one tick (0.8 -> 0.1 deg/s), and the
    antenna backed away for 2.6 s with the target 30 deg ahead."""
    b = _bank(controller_type='pi', cpp=True, pid_kp=0.6, pid_ki=0.06)
    us, cpp = _slew(b, 500, {'rate_limit_deg_s': 0.1, 'controller_type': to})
    accel = b._values['accel_limit_deg_s2'] * b._values['cpp_accel_fraction']
    assert np.abs(np.diff(cpp[495:900])).max() <= accel * DT * 1.001
    assert us[500:].min() > 0.09, 'never backs away from the target ahead'


def test_new_weights_that_need_the_requests_lower_kaw_go_in():
    """q_i = q_p = 1e4 (k_i 57.6) needs kaw 0.5 (eq 11.8): the gain swap checked the old kaw,
    and the request validate() accepted raised after the EL axis had its new gains."""
    b = _bank(controller_type='lqg')
    b.reset(10.0, 45.0)
    for _ in range(5):
        b.step(10.0, 45.0, 0.0, 0.0, 10.0, 45.0)
    _request(b, lqg_q_i=1e4, lqg_q_p=1e4, kaw=0.5)
    assert b.axes['az'].gains.ki > 50.0 and b.axes['el'].gains.ki > 5.0
    assert b.axes['az'].kaw == b.axes['el'].kaw == 0.5


def test_a_change_that_fails_at_the_tick_leaves_the_bank_as_it_was(monkeypatch):
    b = _bank(controller_type='lqg')
    b.reset(10.0, 45.0)
    b.step(10.0, 45.0, 0.0, 0.0, 10.0, 45.0)
    changes = {'lqg_q_i': 10.0}
    candidate = dict(b._values, **changes)
    reason, staged = b.validate(candidate, changes)
    assert reason is None
    el_before, az_before = b.axes['el'], b.axes['az']
    ki_el = el_before.gains.ki
    install = b._install

    def failing(a, *args, **kw):      # EL goes in first, then AZ fails (a check missed)
        if a == 'az':
            raise ValueError('a check validate missed')
        install(a, *args, **kw)
    monkeypatch.setattr(b, '_install', failing)
    with pytest.raises(ValueError, match='check validate missed'):
        b.apply(candidate, changes, staged)
    assert b.axes['el'].gains.ki == ki_el, 'the EL axis keeps its gains'
    assert b.axes['az'].gains.ki == az_before.gains.ki
    assert b._values['lqg_q_i'] != 10.0


@pytest.mark.parametrize('first,to', [('pi', 'lqg'), ('lqg', 'pi'), ('pi', 'pid')])
def test_a_switch_right_after_bad_input_ticks_keeps_the_tracking_integral(first, to):
    """Five NaN encoder ticks on a 0.1-deg/s ramp (feedforward off), then a type switch on the
    first good tick: the hand-over solved for the braked output, the integral was lost (52
    mdeg peak against 4 without the switch, 2.6 mdeg 30 s later)."""
    def run(switch):
        b = _bank(controller_type=first, feedforward=False, pid_kp=0.6, pid_ki=0.06)
        y, err = 10.0, []
        b.reset(y, 45.0)
        for i in range(6500):
            if switch and i == 5005:
                _request(b, controller_type=to)
            yy = float('nan') if 5000 <= i < 5005 else y
            u, _, _ = b.step(10.0 + 0.1 * i * DT, 45.0, 0.1, 0.0, yy, 45.0)
            err.append(1e3 * (10.0 + 0.1 * i * DT - y))
            y += u * DT
        return np.abs(np.array(err[5000:])).max(), abs(err[-1])
    peak_no_switch, _ = run(False)
    peak, end = run(True)
    assert peak < 1.1 * peak_no_switch + 0.1, (peak, peak_no_switch)
    assert end < 0.1


def test_readings_and_positions_that_are_not_numbers():
    """One EL reading of 1e300 (refused by the axis controllers) moved the AZ design 15 ->
    75 -> 15 deg; a string raised. A NaN position given to reset / start_moving / resume made
    every later output NaN: now a ValueError."""
    b = _bank(controller_type='hinf', az_schedule_step_deg=30.0)
    b.reset(10.0, 20.0)
    for el in [20.0] * 3 + [1e300, 'x', -1e300] + [20.0] * 3:
        b.step(10.0, 20.0, 0.0, 0.0, 10.0, el)
        assert b.schedule_el_deg == 15.0
    for call in (lambda: b.reset(float('nan'), 45.0), lambda: b.resume(10.0, float('inf')),
                 lambda: b.start_moving(float('nan'), 45.0, 0.1, 0.0)):
        with pytest.raises(ValueError, match='not a finite number'):
            call()
    u = b.step(10.0, 20.0, 0.0, 0.0, 10.0, 20.0)[0]
    assert np.isfinite(u)


def test_the_hysteresis_refusal_names_the_limit_it_enforces():
    b = _bank(controller_type='hinf')
    changes = {'az_schedule_step_deg': 30.0, 'az_schedule_hysteresis_deg': 15.0}
    reason, _ = b.validate(dict(b._values, **changes), changes)
    assert 'must be below 15 deg' in reason


def _ramp_with_bad_ticks(first, to, switch_at, n=6500, nbad=5, **values):
    """A 0.1-deg/s AZ ramp (feedforward off), ``nbad`` NaN encoder ticks at tick 5000 and a
    switch to ``to`` at ``switch_at`` (None: none): the peak error after the bad ticks."""
    b = _bank(controller_type=first, feedforward=False, pid_kp=0.6, pid_ki=0.06, **values)
    y, err = 10.0, []
    b.reset(y, 80.0)
    for i in range(n):
        if i == switch_at:
            _request(b, controller_type=to)
        yy = float('nan') if 5000 <= i < 5000 + nbad else y
        u, _, _ = b.step(10.0 + 0.1 * i * DT, 80.0, 0.1, 0.0, yy, 80.0)
        err.append(1e3 * (10.0 + 0.1 * i * DT - y))
        y += u * DT
    return np.abs(np.array(err[5000:])).max()


@pytest.mark.parametrize('delay', [1, 3])
@pytest.mark.parametrize('first,to', [('pi', 'lqg'), ('pi', 'pid')])
def test_a_switch_a_few_ticks_after_bad_input_ticks_solves_for_the_unlimited_output(
        first, to, delay):
    """Review helper-101: on the ticks after the bad ones the limiter climbs back from the
    braked output; solved for that output, the hand-over lost the integral all the same (44,
    34, 24 mdeg a tick, two, three after). It solves for the outgoing unlimited output."""
    peak_no_switch = _ramp_with_bad_ticks(first, to, None)
    peak = _ramp_with_bad_ticks(first, to, 5005 + delay)
    assert peak < 1.1 * peak_no_switch + 0.1, (peak, peak_no_switch)


def test_a_scheduled_switch_after_bad_input_ticks_hands_the_brake_on():
    """Review helper-101: with an AZ schedule the switch hands over twice (the type's design,
    then the band's); the second hand-over solved for the braked output again: 9.3 mdeg,
    against 2.5 without the schedule."""
    peak_no_switch = _ramp_with_bad_ticks('pi', 'lqg', None)
    peak = _ramp_with_bad_ticks('pi', 'lqg', 5005, az_schedule_step_deg=30.0)
    assert peak < 1.1 * peak_no_switch + 0.1, (peak, peak_no_switch)


def test_a_reset_ends_the_brake_a_later_switch_would_hand_over():
    """Review helper-101: ``braked`` outlived a reset, and a switch after it handed the
    pre-reset output (0.1 deg/s) to the new controller: a held antenna moved 129 mdeg."""
    nan = float('nan')
    b = _bank(controller_type='lqg', pid_kp=0.6, pid_ki=0.06)
    y = 10.0
    b.reset(y, 45.0)
    for i in range(1000):
        u, _, _ = b.step(10.0 + 0.1 * i * DT, 45.0, 0.1, 0.0, y, 45.0)
        y += u * DT
    for i in range(5):
        b.step(10.0 + 0.1 * (1000 + i) * DT, 45.0, 0.1, 0.0, nan, 45.0)
    y_hold = y
    b.reset(y, 45.0)
    _request(b, controller_type='pi')
    moved = 0.0
    for _ in range(1000):
        u, _, _ = b.step(y_hold, 45.0, 0.0, 0.0, y, 45.0)
        y += u * DT
        moved = max(moved, abs(y - y_hold))
    assert moved < 1e-5


def test_a_switch_after_bad_ticks_on_a_rate_limited_slew_leaves_the_integral_alone():
    """Review helper-101: the brake tick cleared the limiter's held flag, and the hand-over
    solved the integral against the rate limit (ei -215; 10 mdeg reached 31 s later)."""
    b = _bank(controller_type='lqg', feedforward=False, cpp=False)
    y = 10.0
    b.reset(y, 45.0)
    for i in range(505):
        yy = float('nan') if i >= 500 else y
        u, _, _ = b.step(40.0, 45.0, 0.0, 0.0, yy, 45.0)
        y += u * DT
    _request(b, controller_type='pi')
    assert abs(b.axes['az'].ei) < 1e-6
