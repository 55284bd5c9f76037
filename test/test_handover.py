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
