"""Tests of core/controller.py (PI eq 7.1/7.4, CPP eq 11.1-11.7, anti-windup eq 11.8, Fig. 3.7)."""

import math

import control
import numpy as np
import pytest

from antenna_pointing.core.controller import (
    AxisServoState, CommandPreprocessor, PIAxisController, PositionController, RateAccelLimiter,
    cpp_no_overshoot_ko, cpp_overshoot_warning)
from antenna_pointing.core.metrics import pi_closed_loop

INF = math.inf


def simulate_integrator(ctl, r_of_k, n, y0=0.0, rate_of_k=None, dt=None):
    """Rigid antenna: velocity loop = pure integrator (eq 7.1), y[k+1] = y[k] + dt u[k]."""
    dt = ctl.dt_s if dt is None else dt
    y = y0
    ys, us, uos, states = [], [], [], []
    for k in range(n):
        ys.append(y)
        r = r_of_k(k)
        rr = 0.0 if rate_of_k is None else rate_of_k(k)
        u, s = ctl.step(r, rr, y)
        us.append(u)
        uos.append(s.velocity_command_unlimited_deg_s)
        states.append(s)
        y += dt * u
    return np.array(ys), np.array(us), np.array(uos), states


# ------------------------------------------------------------------ limiter (Fig. 3.7)

def test_limiter_rate_and_accel():
    lim = RateAccelLimiter(0.8, 0.4, 0.02)
    u, rl, al = lim.step(5.0)
    assert u == pytest.approx(0.008) and al and rl
    outs = [lim.step(5.0)[0] for _ in range(200)]
    assert max(outs) == pytest.approx(0.8)
    assert np.all(np.abs(np.diff([0.008] + outs)) <= 0.4 * 0.02 + 1e-12)
    u, rl, al = lim.step(0.8)
    assert (u, rl, al) == (pytest.approx(0.8), False, False)
    u, rl, al = lim.step(-5.0)   # reversal: decelerate at the accel limit
    assert u == pytest.approx(0.8 - 0.008) and rl and al


def test_limiter_inf_means_no_limit_and_validation():
    lim = RateAccelLimiter(INF, INF, 0.02)
    assert lim.step(123.0) == (123.0, False, False)
    assert lim.validate({"rate_limit_deg_s": 0.0}) is not None
    assert lim.validate({"accel_limit_deg_s2": float("nan")}) is not None
    assert lim.validate({"foo": 1.0}) is not None
    with pytest.raises(ValueError):
        lim.set_params(rate_limit_deg_s=-1.0)
    assert lim.rate_limit_deg_s == INF


# ------------------------------------------------------------------ PI (eq 7.1, 7.4)

@pytest.mark.parametrize("kp,ki", [(1.0, 0.2), (0.6, 0.06), (2.0, 1.0)])
def test_pi_integrator_matches_eq_7_4(kp, ki):
    dt = 1e-3
    ctl = PIAxisController(dt, kp=kp, ki=ki, rate_limit_deg_s=INF, accel_limit_deg_s2=INF)
    n = int(15.0 / dt)
    ys, *_ = simulate_integrator(ctl, lambda k: 1.0, n)
    t = np.arange(n) * dt
    _, y_ref = control.step_response(control.tf([kp, ki], [1.0, kp, ki]), T=t)
    assert np.max(np.abs(ys - y_ref)) < 3 * kp * dt   # O(dt) discretisation difference


def test_pi_matches_discrete_closed_loop_helper_with_and_without_ff():
    dt, kp, ki = 0.02, 1.0, 0.2
    plant = control.tf([1.0], [1.0, 0.0])
    t = np.arange(500) * dt
    r = 0.01 * np.sin(2 * np.pi * 0.3 * t) + 0.002 * t
    for ff in (False, True):
        ctl = PIAxisController(dt, kp=kp, ki=ki, feedforward=ff, cpp=True,
                               rate_limit_deg_s=INF, accel_limit_deg_s2=INF, cpp_kv=0.0)
        ys, *_ = simulate_integrator(ctl, lambda k: r[k], len(t))
        resp = control.forced_response(pi_closed_loop(plant, kp, ki, dt, feedforward=ff), T=t, U=r)
        # with CPP on (linear regime, zero initial error) rp == r, FF rate = backward difference
        assert np.max(np.abs(ys - resp.outputs)) < 1e-10


def test_feedforward_removes_ramp_lag_transient():
    dt = 0.02
    errs = {}
    for ff in (False, True):
        ctl = PIAxisController(dt, kp=1.0, ki=0.2, feedforward=ff)
        ys, *_ = simulate_integrator(ctl, lambda k: 0.01 * k * dt, 1000,
                                     rate_of_k=lambda k: 0.01)
        r = 0.01 * np.arange(1000) * dt
        errs[ff] = np.max(np.abs(r - ys)[10:])
    assert errs[True] < 0.1 * errs[False]


# ------------------------------------------------------------------ CPP (eq 11.1-11.7)

def test_cpp_linear_error_dynamics_eq_11_6():
    cpp = CommandPreprocessor(0.02)
    cpp.reset(0.001, rp0_deg=0.0)          # initial CPP error 1 mdeg, constant command
    e_prev = 0.001
    for _ in range(100):
        rp, rate, limited, k = cpp.step(0.001)
        assert not limited
        assert k == pytest.approx(0.88 + 5.0 * math.exp(-20.0 * abs(e_prev)))   # eq 11.7
        e = 0.001 - rp
        assert e == pytest.approx((1.0 - 0.02 * k) * e_prev, abs=1e-15)         # eq 11.6
        assert 0 <= e <= e_prev                                                 # no overshoot
        e_prev = e


def test_cpp_tracks_exactly_with_zero_initial_error_eq_11_5():
    cpp = CommandPreprocessor(0.02)
    cpp.reset(0.0)
    for i in range(1, 300):
        r = 0.01 * (1.0 - math.cos(0.5 * 0.02 * i))   # within the CPP limits
        rp, *_ = cpp.step(r)
        assert rp == pytest.approx(r, abs=1e-14)


def test_cpp_large_step_book_values():
    dt = 0.02
    cpp = CommandPreprocessor(dt)               # ko=0.88, kv=5, beta=20, 0.8 deg/s, 0.36 deg/s^2
    cpp.reset(0.0)
    out = np.array([cpp.step(10.0)[:2] for _ in range(int(40 / dt))])
    rp, rate = out[:, 0], out[:, 1]
    assert rp.max() <= 10.0 + 1e-9                       # no overshoot (Fig. 11.5)
    assert rate.max() == pytest.approx(0.8)              # reaches the velocity limit
    acc = np.diff(np.concatenate([[0.0], rate])) / dt
    assert np.max(np.abs(acc)) <= 0.9 * 0.4 + 1e-9       # 90 % of the drive accel limit
    assert abs(rp[-1] - 10.0) < 1e-9


def test_cpp_does_not_feed_a_correction_forward():
    """A pointing correction in the command (``offset_deg``, Ch. 12-13) passes the CPP with the
    command but its rate is not fed forward: in the linear regime the feed-forward rate is the
    command's own (fed forward, the RF loop's correction rate passed the velocity loop's 1.7-Hz
    resonance), the preprocessed command is the whole command (eq 11.5); a jump in the
    correction is still shaped like a command step (limited, no jump in the profile)."""
    dt = 0.02
    cpp = CommandPreprocessor(dt)
    cpp.restore((0.0, 0.0, 0.01, 0.0, 0.0))        # tracking the command, no correction yet
    for i in range(1, 300):
        t = i * dt
        c = 0.002 * math.sin(2.0 * math.pi * 1.7 * t)           # 2 mdeg at 1.7 Hz
        rp, ff, limited, _ = cpp.step(0.01 * t + c, offset_deg=c)
        assert not limited
        assert rp == pytest.approx(0.01 * t + c, abs=1e-13)
        if i > 1:
            assert ff == pytest.approx(0.01, abs=1e-9)
    # a 20-mdeg jump of the correction: profiled at the CPP's acceleration limit
    c0, r0 = c, 0.01 * t + c
    out = []
    for j in range(1, 200):
        r = r0 + 0.01 * j * dt + 0.02
        out.append(cpp.step(r, offset_deg=c0 + 0.02))
    rp = np.array([o[0] for o in out])
    assert out[0][2]                                         # limited: shaped
    assert np.abs(np.diff(rp)).max() < 0.02 * 0.5            # no jump
    assert rp[-1] == pytest.approx(r, abs=1e-6)
    # after a reset the correction before is not known: its first value is shaped (a jump)
    cpp.reset(0.0)
    _, ff, limited, _ = cpp.step(0.0001, offset_deg=0.0001)
    assert not limited and ff == pytest.approx(0.0001 / dt)
    _, ff, _, _ = cpp.step(0.0002, offset_deg=0.0002)
    assert ff == pytest.approx(0.0, abs=1e-9)


def test_a_switch_while_a_feedback_correction_ramps_is_bumpless():
    """A controller taking over (core.switching.handover: a type switch, the AZ gain schedule)
    while the RF correction ramps (10 mdeg/s, an acquisition): the incoming preprocessor goes
    on with the outgoing one's feed-forward rate and last correction.
    Reset without them, the integral was solved against a feed-forward holding the
    correction's rate, which the next tick took out: -10 mdeg/s in the velocity command,
    -2.5 mdeg/s 2 s later."""
    from antenna_pointing.core.pid import PIDAxisController
    from antenna_pointing.core.switching import handover
    dt = 0.02

    def run(change=None, cpp=True, n=400, at=200):
        c = PIAxisController(dt, kp=0.6, ki=0.06, feedforward=True, cpp=cpp)
        c.reset(45.0)
        y, us = 45.0, []
        for i in range(n):
            t = i * dt
            off = 0.010 * t                                 # the RF correction, ramping
            if i == at and change is not None:
                c = change(c)
            u, _ = c.step(45.0 + 0.005 * t + off, 0.005, y, off)
            us.append(u)
            y += u * dt                                     # an ideal velocity loop
        return np.array(us)

    def to(cls, **kw):
        def change(old):
            new = cls(dt, kp=0.6, ki=0.06, feedforward=True, cpp=True, **kw)
            handover(old, new)
            return new
        return change

    base = run()
    for changed in (run(to(PIAxisController)), run(to(PIDAxisController, kd=0.0))):
        assert np.abs(changed - base).max() < 1e-4                 # deg/s


def test_cpp_validation():
    cpp = CommandPreprocessor(0.02)
    assert cpp.validate({"ko": -1.0}) is not None
    assert cpp.validate({"kv": float("inf")}) is not None
    assert cpp.validate({"ko": 60.0, "kv": 50.0}) is not None   # dt*k >= 2 unstable
    assert cpp.validate({"beta": 40.0}) is None


def _cpp_step_overshoot(ko, accel, rate, step, dt=0.02, t_s=200.0, kv=5.0, beta=20.0):
    cpp = CommandPreprocessor(dt, ko=ko, kv=kv, beta=beta, rate_limit_deg_s=rate,
                              accel_limit_deg_s2=accel)
    rp = np.array([cpp.step(step)[0] for _ in range(int(t_s / dt))])
    return rp.max() - step, np.abs(rp[-int(20 / dt):] - step).max()


@pytest.mark.parametrize("accel, rate", [(0.36, 0.8), (0.45, 1.0), (0.2, 0.8)])
def test_cpp_no_overshoot_bound_separates_large_step_overshoot(accel, rate):
    """Audit helper-160, F3: dt (ko + kv) < 2 (eq 11.6) is only linear stability; a large step
    decelerates without overshoot only for ko <= 2 a/v_max (the book's 0.88 at 0.36 deg/s^2
    and 0.8 deg/s, Fig. 11.5). Just below the bound no large step overshoots; above it they
    all do, by several ticks of travel, and the preprocessed command comes back."""
    bound = cpp_no_overshoot_ko(accel, rate)
    # (review-B F3: the discrete stop; within 2e-5 of 2 a/(v_max + a dt) at these limits,
    # v_max / (a dt) = 111.1 or 200)
    assert bound == pytest.approx(2.0 * accel / (rate + accel * 0.02), rel=1e-4)
    for step in (1.5 * rate ** 2 / accel, 10.0, 30.0):     # large: each reaches v_max
        over, _ = _cpp_step_overshoot(0.97 * bound, accel, rate, step)
        assert over <= 1e-6, (step, over)
        over, _ = _cpp_step_overshoot(1.2 * bound, accel, rate, step)
        assert over > 5 * rate * 0.02, (step, over)     # five ticks of travel at v_max
    assert cpp_overshoot_warning(0.97 * bound, accel, rate) == ""


def test_cpp_book_gains_within_the_bound_and_high_gain_warned():
    """The book's CPP (ko 0.88, 90 % of 0.4 deg/s^2, 0.8 deg/s) is within the bound (0.892);
    ko 2, accepted by eq 11.6, is not: the warning names the bound and the limit cycling,
    and the CPP's own refusal of dt (ko + kv) >= 2 says it is the linear condition only."""
    assert cpp_no_overshoot_ko(0.9 * 0.4, 0.8) == pytest.approx(0.892, abs=5e-4)
    assert cpp_overshoot_warning(0.88, 0.36, 0.8) == ""
    cpp = CommandPreprocessor(0.02)
    assert cpp.validate({"ko": 2.0}) is None                    # allowed (eq 11.6 holds)
    w = cpp_overshoot_warning(2.0, 0.36, 0.8)
    assert "0.892" in w and "overshoot and limit-cycle" in w and "Fig. 11.4-11.5" in w
    over, _ = _cpp_step_overshoot(2.0, 0.36, 0.8, 10.0)
    assert over > 0.1                                           # the antenna profile passes
    for reason in (cpp.validate({"ko": 60.0, "kv": 50.0}),
                   PIAxisController(0.02).validate({"cpp_ko": 60.0, "cpp_kv": 50.0})):
        assert reason and "linearly stable" in reason and "a stable CPP" not in reason


def test_cpp_stop_distance_is_the_discrete_deceleration():
    """Review-B F3: the stop from u at the acceleration limit, one step of a dt a tick, is
    dt sum_{j<m} (u - j a dt), m = ceil(u / (a dt)) (u dt for u <= a dt): as a profile at
    the limit travels it, u^2 / (2 a) + u dt / 2 only at integer u / (a dt), short of it by
    up to a dt^2 / 8 between."""
    from antenna_pointing.core.controller import cpp_stop_distance_deg
    for u, a, dt in [(0.116, 0.83, 0.1), (0.8, 0.36, 0.02), (0.05, 0.83, 0.1), (3.0, 0.2, 0.001),
                     (0.166, 0.83, 0.1)]:
        travel, w = 0.0, u
        while w > 0.0:
            travel += w * dt
            w -= a * dt
        assert cpp_stop_distance_deg(u, a, dt) == pytest.approx(travel, rel=1e-9)
        cont = u * u / (2 * a) + u * dt / 2
        assert cont - 1e-12 <= travel <= cont + a * dt * dt / 8 + 1e-12
    assert cpp_stop_distance_deg(0.166, 0.83, 0.1) == pytest.approx(0.166 ** 2 / 1.66 + 0.0083)
    assert cpp_stop_distance_deg(0.05, INF, 0.1) == pytest.approx(0.005)


def test_cpp_bound_takes_the_discrete_stop():
    """Review-B F3: at v_max 0.116 deg/s, a 0.83 deg/s^2, dt 0.1 s (v_max / (a dt) = 1.4) the
    per-tick stop v^2 / 2a + v dt / 2 gave a bound of 8.34: ko 8.277 passed without a WARN
    and a 33.19-mdeg step overshot 0.41 mdeg. The discrete stop gives 7.79, the WARN fires,
    and just below it no step overshoots. At the book's limits (0.36 deg/s^2, 0.8 deg/s,
    0.02 s) the bound stays 0.892, above its 0.88 (Fig. 11.4-11.5)."""
    v, a, dt = 0.116, 0.83, 0.1
    bound = cpp_no_overshoot_ko(a, v, dt)
    assert bound == pytest.approx(v / (0.1 * (2 * v - a * dt)), rel=1e-12)    # m = 2 ticks
    assert bound == pytest.approx(7.785, abs=1e-3)
    w = cpp_overshoot_warning(8.277, a, v, kv=0.0, beta=1.1, dt_s=dt)
    assert "8.277 above" in w and "7.79" in w and "Fig. 11.4-11.5" in w, w
    over, _ = _cpp_step_overshoot(8.277, a, v, 0.03319, dt=dt, t_s=20.0, kv=0.0, beta=1.1)
    assert over > 4e-4, over
    assert cpp_overshoot_warning(0.99 * bound, a, v, dt_s=dt) == ""
    for step in np.geomspace(1e-3, 2.0, 60):
        over, _ = _cpp_step_overshoot(0.99 * bound, a, v, float(step), dt=dt,
                                      t_s=float(step) / v + 20.0, kv=0.0)
        assert over <= 1e-12, (step, over)
    assert 0.88 < cpp_no_overshoot_ko(0.36, 0.8, 0.02) == pytest.approx(0.892, abs=5e-4)


def test_cpp_small_error_gain_above_one_tick_is_warned():
    """Review-B F2: eq 11.6, e_i = alpha e_{i-1} with alpha = 1 - dt k: no overshoot only for
    0 < alpha < 1; for -1 < alpha < 0 the transient oscillates. The CPP accepts dt (ko + kv)
    < 2 (linear stability), so 1 < dt (ko + kv) < 2 overshot with no WARN: the 34-m's limits
    at a 10-Hz servo rate with ko 0.8, kv 12, beta 100 (dt (ko + kv) = 1.28) overshoot a
    5-mdeg step by 0.17 mdeg. Now WARNed, saying why; dt (ko + kv) <= 1 is not this WARN."""
    ko, kv, beta, v, a, dt = 0.8, 12.0, 100.0, 0.8, 0.36, 0.1
    assert CommandPreprocessor(dt, ko=ko, kv=kv, beta=beta).validate({"ko": ko}) is None
    w = cpp_overshoot_warning(ko, a, v, kv=kv, beta=beta, dt_s=dt)
    assert "dt (ko + kv) = 1.28 > 1" in w and "eq 11.6" in w and "alpha" in w, w
    over, _ = _cpp_step_overshoot(ko, a, v, 0.005, dt=dt, t_s=20.0, kv=kv, beta=beta)
    assert over > 1e-4, over
    w = cpp_overshoot_warning(ko, a, v, kv=9.2, beta=beta, dt_s=dt)      # dt k = 1.0
    assert "eq 11.6" not in w, w


# ------------------------------------------------------------------ anti-windup (eq 11.8)

def test_antiwindup_reduces_overshoot_10deg():
    res = {}
    for aw in (False, True):
        ctl = PIAxisController(0.02, kp=1.0, ki=0.2, kaw=2.0, antiwindup=aw)
        ys, us, uos, states = simulate_integrator(ctl, lambda k: 10.0, int(120 / 0.02))
        res[aw] = (ys.max() - 10.0, ys[-1])
        assert np.max(np.abs(us)) <= 0.8 + 1e-12
        assert np.max(np.abs(np.diff(us))) <= 0.4 * 0.02 + 1e-12
        assert any(s.rate_limited for s in states) and any(s.accel_limited for s in states)
    assert res[False][0] > 1.0          # wind-up: large overshoot (Fig. 11.12, dashed)
    assert res[True][0] < 0.01          # anti-windup: minimal overshoot (Fig. 11.12, solid)
    assert abs(res[True][1] - 10.0) < 1e-3


# ------------------------------------------------------------------ parameters / bumpless

def _run_and_change(changes, pre=None, n_before=150, n_after=5, r=0.5, rate=0.0, **kw):
    kw.setdefault("rate_limit_deg_s", INF)
    kw.setdefault("accel_limit_deg_s2", INF)
    ctl = PIAxisController(0.02, **kw)
    y = 0.0
    uos = []
    for k in range(n_before + n_after):
        if k == n_before:
            ctl.set_params(**changes)
        rk = r + rate * k * 0.02
        u, s = ctl.step(rk, rate, y)
        uos.append(s.velocity_command_unlimited_deg_s)
        y += 0.02 * u
    d = np.abs(np.diff(uos))
    return d[n_before - 1], d[n_before - 5:n_before - 1].max(), ctl


@pytest.mark.parametrize("changes", [
    {"kp": 2.0}, {"ki": 0.02}, {"kp": 0.8, "ki": 0.1}, {"feedforward": True},
    {"cpp": True}, {"antiwindup": False}, {"kaw": 5.0}])
def test_set_params_bumpless(changes):
    jump, natural, _ = _run_and_change(changes, kp=1.0, ki=0.2, rate=0.05)
    naive = abs(changes.get("kp", 1.0) - 1.0) * 0.05 + 0.05
    assert jump <= 3 * natural + 1e-9
    assert jump < 0.2 * naive


def test_a_gain_change_while_the_output_ramps_up_to_the_rate_limit_leaves_the_integral():
    """Audit (helper-59, medium): kp 0.6 -> 1.2 one second into a 10-deg step without CPP,
    the output still on its way up to the rate limit at the acceleration limit, was not
    counted as held: the integral was re-solved against the saturated output (ei -1.5 ->
    -99.5 deg s) and the antenna was 1.3 deg short at 30 s. Now as at the rate limit."""
    def run(tick):
        c = PIAxisController(0.02, kp=0.6, ki=0.06)
        y = 0.0
        for k in range(1500):
            if k == tick:
                ei0 = c.ei
                c.set_params(kp=1.2)
                assert c.ei == ei0, (tick, ei0, c.ei)
            u, _ = c.step(10.0, 0.0, y)
            y += 0.02 * u
        return y
    y50, y150 = run(50), run(150)
    assert y50 == pytest.approx(y150, abs=0.3) and y50 > 9.2, (y50, y150)


def test_cpp_switch_on_bumpless_with_limits():
    jump, natural, ctl = _run_and_change({"cpp": True}, kp=1.0, ki=0.2, rate=0.05,
                                         rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4)
    assert jump <= 3 * natural + 1e-9
    # the CPP took over at the antenna: its error is the servo error of the ramp (rate / kp
    # = 0.05 deg without feedforward), closing at the CPP's gain
    assert abs(ctl.preprocessor.e_deg) < 0.05


def test_cpp_switched_on_mid_step_profiles_the_step():
    """cpp on in the middle of a 10-deg step: the profile starts at the antenna at the output
    rate and brings it in at the CPP's limits (it started at the end of the step with zero
    error and did nothing: the step overshot as without the CPP)."""
    def run(switch_at):
        ctl = PIAxisController(0.02, kp=0.6, ki=0.06, feedforward=True, cpp=switch_at == 0)
        y, peak = 0.0, 0.0
        for k in range(3000):
            if k == switch_at and k:
                ctl.set_params(cpp=True)
            u, _ = ctl.step(10.0, 0.0, y)
            y += 0.02 * u
            peak = max(peak, y)
        return peak - 10.0, y
    over_off, _ = run(-1)
    over_mid, y_mid = run(250)                      # 5 s in, at the rate limit
    over_on, _ = run(0)
    assert over_off > 0.2                            # the PI alone overshoots a large step
    assert over_mid < 0.02 and over_on < 0.02, (over_off, over_mid, over_on)
    assert y_mid == pytest.approx(10.0, abs=1e-3)


def test_cpp_switch_off_bumpless():
    # during a 5 deg step the CPP error is large; switching the CPP off makes the reference
    # jump from rp to r. The output is at the rate limit (0.8 deg/s): it stays there, the
    # integral left alone (re-solved to hold uo it wound up against the raw step)
    ctl = PIAxisController(0.02, kp=1.0, ki=0.2, cpp=True)
    y, us, eis = 0.0, [], []
    for k in range(300):
        if k == 200:
            naive = ctl.kp * (5.0 - ctl.preprocessor.rp_deg)
            ei0 = ctl.ei
            ctl.set_params(cpp=False)
            assert ctl.ei == ei0
        u, s = ctl.step(5.0, 0.0, y)
        us.append(u)
        y += 0.02 * u
    assert naive > 1.0
    assert us[199] == us[200] == pytest.approx(0.8)
    # not saturated: the unlimited output goes on (the integral re-solved)
    jump, natural, _ = _run_and_change({"cpp": False}, kp=1.0, ki=0.2,
                                       rate=0.05, cpp=True)
    assert jump <= 3 * natural + 1e-9


def test_rejections_keep_old_values():
    ctl = PIAxisController(0.02, kp=1.0, ki=0.2)
    before = ctl.params()
    for bad in ({"kp": -1.0}, {"ki": float("nan")}, {"kaw": float("inf")}, {"ki": 0.3},
                {"kp": 0.5}, {"feedforward": 1}, {"rate_limit_deg_s": 0.0},
                {"cpp_accel_fraction": 1.5}, {"nope": 1.0}, {"kp": 2.0, "ki": -0.1}):
        reason = ctl.validate(bad)
        assert isinstance(reason, str) and reason
        with pytest.raises(ValueError):
            ctl.set_params(**bad)
        assert ctl.params() == before
    assert "0.25" in ctl.validate({"ki": 0.3}) and "7.10" in ctl.validate({"ki": 0.3})
    assert "kp" in ctl.validate({"kp": -1.0})
    ctl.set_params(ki_guard=False, ki=0.3)           # guard off -> accepted
    assert ctl.ki == 0.3


def test_runtime_limit_change_propagates_to_cpp():
    ctl = PIAxisController(0.02, cpp=True)
    ctl.set_params(rate_limit_deg_s=0.5, accel_limit_deg_s2=0.2, cpp_accel_fraction=0.8)
    assert ctl.preprocessor.rate_limit_deg_s == 0.5
    assert ctl.preprocessor.accel_limit_deg_s2 == pytest.approx(0.16)
    assert ctl.limiter.accel_limit_deg_s2 == 0.2


def test_reset_and_hold():
    ctl = PIAxisController(0.02, kp=1.0, ki=0.2, cpp=True)
    ys, *_ = simulate_integrator(ctl, lambda k: 1.0, 100)
    ctl.reset(0.37)
    assert ctl.ei == 0.0 and ctl.held_command_deg == 0.37
    u, s = ctl.step(ctl.held_command_deg, 0.0, 0.37)
    assert u == 0.0 and s.servo_error_mdeg == 0.0 and s.preprocessed_command_deg == 0.37
    assert isinstance(s, AxisServoState) and s.encoder_deg == 0.37


def test_state_fields():
    ctl = PIAxisController(0.02, kp=1.0, ki=0.2, cpp=True)
    u, s = ctl.step(0.01, 0.0, 0.0)
    d = s.as_dict()
    for f in ("command_deg", "preprocessed_command_deg", "encoder_deg", "servo_error_mdeg",
              "integral", "velocity_command_deg_s", "velocity_command_unlimited_deg_s",
              "rate_limited", "accel_limited", "cpp_limited", "cpp_gain"):
        assert f in d
    assert s.command_deg == 0.01 and s.velocity_command_deg_s == u
    assert s.cpp_gain == pytest.approx(5.88)


def test_position_controller_two_axes():
    pc = PositionController(0.02, az={"kp": 1.0, "ki": 0.2}, el={"kp": 0.6, "ki": 0.06},
                            az0_deg=10.0, el0_deg=45.0)
    u_az, u_el, (s_az, s_el) = pc.step(10.01, 45.0, 0.0, 0.0, 10.0, 45.0)
    assert u_az > 0 and u_el == 0.0 and s_az.command_deg == 10.01
    assert pc.validate({"kp": -1}, axis="el").startswith("el:")
    with pytest.raises(ValueError):
        pc.set_params(ki=0.2)        # el would violate eq 7.10 -> nothing changed
    assert pc.az.ki == 0.2 and pc.el.ki == 0.06
    pc.set_params(axis="az", kp=1.2)
    assert pc.az.kp == 1.2 and pc.el.kp == 0.6
    pc.reset(11.0, 40.0)
    assert pc.az.held_command_deg == 11.0 and pc.el.held_command_deg == 40.0


def test_a_rate_limit_cut_mid_slew_is_reached_at_the_acceleration_limit():
    """rate_limit_deg_s 0.8 -> 0.1 mid-slew: the CPP's rate comes down at its acceleration
    limit (cut in one tick, the profile fell behind the antenna, which ran past it and then
    reversed at -0.1 deg/s for 2.5 s with the target 27 deg ahead)."""
    ctl = PIAxisController(0.02, kp=0.6, ki=0.06, feedforward=True, cpp=True)
    y, us, rates = 0.0, [], []
    for k in range(1500):
        if k == 200:
            ctl.set_params(rate_limit_deg_s=0.1)
        u, s = ctl.step(30.0, 0.0, y)
        us.append(u)
        rates.append(ctl.preprocessor.u_deg_s)
        y += 0.02 * u
    du = np.abs(np.diff(rates))
    assert du.max() <= ctl.preprocessor.accel_limit_deg_s2 * 0.02 * (1 + 1e-9)
    assert min(us[200:]) > 0.0, min(us[200:])       # never backs away from the target
    assert rates[-1] == pytest.approx(0.1)


@pytest.mark.parametrize("cpp, at", [(True, 250), (False, 250), (False, 50)])
@pytest.mark.parametrize("start, to", [("lqg", "pi"), ("pi", "lqg"), ("pi", "pid")])
def test_a_type_switch_mid_slew_keeps_the_profile(start, to, cpp, at):
    """controller_type switched 5 s into a 10-deg slew: with the CPP the incoming controller
    takes the outgoing one's preprocessor state and its integral is solved against that
    profile; without it, at the rate limit, the integral is left at zero (the output stays
    held). Before, the CPP started at the end of the step with zero error and the integral
    was solved against the whole remaining step (or, without a CPP, against the held output):
    2 deg short 15 s later (lqg -> pi), creeping in. ``at`` 50: 1 s in, the output still
    on its way up to the rate limit at the acceleration limit, not yet counted as held
    (audit helper-59: pi -> pid 2.07 deg short at 15 s)."""
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.switching import ControllerBank
    from antenna_pointing.nodes.position_controller import ALL_PARAMS
    base = dict({p.name: p.default for p in ALL_PARAMS}, pid_kp=0.6, pid_ki=0.06, pid_kd=0.0,
                cpp=cpp)

    def error_mdeg_at(switch: bool, t_s=(15.0, 20.0), first=start):
        v = dict(base, controller_type=first)
        bank = ControllerBank(0.02, v, lambda a: design_model_builtin('dsn34m', a, 0.02))
        bank.reset(0.0, 45.0)
        y, out = 0.0, {}
        for i in range(int(max(t_s) / 0.02)):
            if switch and i == at:
                v2 = dict(v, controller_type=to)
                reason, staged = bank.validate(v2, {'controller_type': to})
                assert reason is None, reason
                bank.apply(v2, {'controller_type': to}, staged)
            u, _, _ = bank.step(10.0, 45.0, 0.0, 0.0, y, 45.0)
            y += u * 0.02
            if round((i + 1) * 0.02, 6) in t_s:
                out[round((i + 1) * 0.02, 6)] = 1e3 * (10.0 - y)
        return out
    ref, ref_to, got = error_mdeg_at(False), error_mdeg_at(False, first=to), error_mdeg_at(True)
    for t in (15.0, 20.0):     # within the settling of the two controllers' own responses
        own = max(abs(ref[t]), abs(ref_to[t]))
        assert abs(got[t]) < max(3.0 * own, 20.0), (t, ref, ref_to, got)


@pytest.mark.parametrize("kind", ["pi", "pid", "lqg"])
def test_bad_inputs_brake_and_leave_the_state_alone(kind):
    """Audit (helper-59, low): one NaN encoder or command sample poisoned the integral (and the
    CPP) for good; a 1e300 feed-forward rate wound the integral to -4e298 and the axis then ran
    away at the rate limit. The core now brakes to zero rate at the acceleration limit on such
    a tick and keeps its state (the node already dropped such messages)."""
    from antenna_pointing.core.controller import MAX_INPUT
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.switching import ControllerBank
    from antenna_pointing.nodes.position_controller import ALL_PARAMS
    v = dict({p.name: p.default for p in ALL_PARAMS}, controller_type=kind, cpp=True,
             pid_kp=0.6, pid_ki=0.06)
    bank = ControllerBank(0.02, v, lambda a: design_model_builtin('dsn34m', a, 0.02))
    bank.reset(0.0, 45.0)
    c = bank.axes['az']
    y = 0.0
    for k in range(200):                     # a 1-deg step under way
        u, _ = c.step(1.0, 0.0, y)
        y += 0.02 * u
    ei, u0 = c.ei, u
    for bad in ((math.nan, 0.0, y), (1.0, 0.0, math.nan), (1.0, 1e300, y), (1.0, math.inf, y),
                (2 * MAX_INPUT, 0.0, y)):
        u, s = c.step(*bad)
        assert math.isfinite(u) and abs(u) <= abs(u0) and c.ei == ei, (bad, u, c.ei)
        assert math.isnan(s.servo_error_mdeg)
        u0 = u
    assert c.bad_input_ticks == 5
    for k in range(3000):                    # and it goes on to the command
        u, _ = c.step(1.0, 0.0, y)
        y += 0.02 * u
    assert y == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("kv, beta, warned", [(5.0, 20.0, False), (5.0, 5.0, True),
                                              (20.0, 20.0, True), (5.0, 10.0, True),
                                              (0.0, 20.0, False)])
def test_cpp_kv_and_beta_that_overshoot_large_steps_are_warned(kv, beta, warned):
    """Review helper-175 F2: the ko bound alone let kv 20 (175 mdeg on a 10-deg step) and
    beta 5 (222 mdeg) through without a word. Warned exactly where a 10-deg step through the
    CPP overshoots (the book's ko 0.88, kv 5, beta 20: no overshoot; its beta 10: 9.5 mdeg)."""
    ko, accel, rate = 0.88, 0.36, 0.8
    w = cpp_overshoot_warning(ko, accel, rate, kv=kv, beta=beta)
    over, _ = _cpp_step_overshoot(ko, accel, rate, 10.0, kv=kv, beta=beta)
    assert bool(w) == warned and (over > 1e-3) == warned, (w, over)
    if warned:
        assert f"cpp_kv {kv:g}" in w and "overshoot" in w


@pytest.mark.parametrize("ko, kv, beta, accel, rate, warned", [
    (0.1, 0.3, 0.0, 0.36, 0.8, False),      # a constant 0.4: cruising, read as 1.8 x
    (0.2, 0.6, 0.05, 0.36, 0.8, False),
    (23.75, 0.0, 20.0, 10.0, 0.8, True),    # 0.95 x 2a/v: the per-tick travel (4.8 mdeg)
    (0.067, 20.0, 20.0, 2.0, 3.0, True)])
def test_cpp_warning_clamps_at_the_cruise_and_counts_the_tick(ko, kv, beta, accel, rate,
                                                               warned):
    """Review helper-177 F1/F2: the demand was k(e)^2 e / 2a also where the CPP cruises at
    v_max (false WARNs for small beta) and left out the tick (missed overshoots at a large
    a dt / v_max). Warned exactly where a 1-, 3- or 10-deg step overshoots (> 1 mdeg)."""
    w = cpp_overshoot_warning(ko, accel, rate, kv=kv, beta=beta)
    over = max(_cpp_step_overshoot(ko, accel, rate, s, kv=kv, beta=beta, t_s=s / rate + 60.0)[0]
               for s in (1.0, 3.0, 10.0))
    assert bool(w) == warned and (over > 1e-3) == warned, (w, over)


def test_cpp_warning_takes_a_tiny_ko():
    """Review helper-177 F1: ko 5e-324 (> 0, accepted) with kv 5, beta 0 (a constant 5: a
    10-deg step overshoots 736 mdeg) put the grid's top at inf: no WARN."""
    assert cpp_overshoot_warning(5e-324, 0.36, 0.8, kv=5.0, beta=0.0)
    assert _cpp_step_overshoot(5e-324, 0.36, 0.8, 10.0, kv=5.0, beta=0.0)[0] > 0.5
