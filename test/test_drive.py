"""Nonlinear drive effects (core.drive, Ch. 11.2-11.3) and their plant integration."""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from antenna_pointing.core import drive, models
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant

TC, TS, VT = 100.0, 125.0, 0.00067


# ---------------------------------------------------------------- friction eq 11.9-11.14
def test_coulomb_and_stiction_torques():
    assert drive.coulomb_torque_nm(0.0015, 9.0, 3.95e6) == pytest.approx(53325.0)   # eq 11.10
    assert drive.stiction_torque_nm(100.0, 1.25) == pytest.approx(125.0)            # eq 11.11


def test_friction_moving_regime_is_coulomb_against_velocity():
    assert drive.friction_torque_nm(2 * VT, 1e6, TC, TS, VT) == -TC
    assert drive.friction_torque_nm(-2 * VT, -1e6, TC, TS, VT) == TC


def test_friction_stuck_below_stiction_cancels_applied_torque():
    assert drive.friction_torque_nm(0.0, 80.0, TC, TS, VT) == -80.0
    assert drive.friction_torque_nm(0.0, -80.0, TC, TS, VT) == 80.0


def test_friction_breakaway_is_limited_to_stiction():
    assert drive.friction_torque_nm(0.0, 300.0, TC, TS, VT) == -TS
    assert drive.friction_torque_nm(0.0, -300.0, TC, TS, VT) == TS


def test_friction_threshold_band_uses_the_stuck_law():
    # |v| <= v_t (even nonzero): opposes the applied torque, not the velocity
    assert drive.friction_torque_nm(0.5 * VT, -80.0, TC, TS, VT) == 80.0
    assert drive.friction_torque_nm(VT, 80.0, TC, TS, VT) == -80.0
    assert drive.friction_torque_nm(1.01 * VT, -80.0, TC, TS, VT) == -TC


def test_stuck_torque_eq_11_14_stops_the_wheel_in_the_discrete_model():
    ax = drive.NonlinearAxis(drive.two_motor_axis_model(), 1e-3)
    ax.reset(0.0, 0.001)                            # moving at 1 mdeg/s
    uo = np.array([0.001, 0, 0, 0, 0, 0])
    v_free = ax.c_w @ (ax.A @ ax.x + ax.B_other @ uo)
    T = drive.stuck_torque_nm(v_free, ax.c_bf)
    x1 = ax.A @ ax.x + ax.B_other @ uo + ax.b_fric * T
    assert abs(ax.c_w @ x1) < 1e-12 * abs(v_free)


def test_stuck_axis_stays_at_rest_below_stiction_and_breaks_away_above():
    cfg = PlantConfig(friction_enabled=True)             # Tc = 5.33e4 N m
    p = VelocityLoopPlant(cfg)
    tc = 53325.0
    s = p.step(0.0, 0.0, 0.5, disturbance={"az_torque_nm": 0.9 * tc})
    assert abs(s.az_deg) < 1e-9 and p.drive_state()["az"]["friction_regime"] == "stuck"
    s = p.step(0.0, 0.0, 0.5, disturbance={"az_torque_nm": 2.0 * tc})
    assert s.az_deg > 1e-6


# ---------------------------------------------------------------- friction on the motor shafts
def test_motor_friction_stuck_motors_held_jointly_and_breakaway_limited():
    """Fig. 11.21d: eq 11.14 solved jointly for the two coupled motor shafts."""
    ax = drive.NonlinearAxis(drive.two_motor_axis_model(), 1e-3)
    ax.reset(0.0, 0.0)
    uo = np.array([0.01, 0, 0, 0, 0, 0])
    w_free = ax.cwm_A @ ax.x + ax.cwm_B @ uo
    T, regime = drive._motor_friction(np.zeros(2), w_free, ax.m_bf, 1e3, 1.25e3, 1e-3)
    x1 = ax.A @ ax.x + ax.B_other @ uo + ax.b_fric_m @ T
    assert regime == "stuck"
    assert np.max(np.abs(ax.c_wm @ x1)) < 1e-9 * np.max(np.abs(w_free))     # both held
    # a stiction below the needed torque: limited to Ts, regime breakaway
    ts = 0.5 * float(np.max(np.abs(T)))
    T2, regime2 = drive._motor_friction(np.zeros(2), w_free, ax.m_bf, 0.8 * ts, ts, 1e-3)
    assert regime2 == "breakaway" and np.max(np.abs(T2)) == pytest.approx(ts)
    # moving motors: Coulomb against their own rate
    w = np.array([1.0, -1.0])
    T3, regime3 = drive._motor_friction(w, w, ax.m_bf, 7.0, 9.0, 1e-3)
    assert regime3 == "moving" and tuple(T3) == (-7.0, 7.0)
    # ... unless it would reverse a shaft within the step: that one is stopped (eq 11.14)
    big = 1.5 * float(np.max(np.abs(w / np.diag(ax.m_bf))))
    T4, regime4 = drive._motor_friction(w, w, ax.m_bf, big, 2 * big, 1e-3)
    assert regime4 == "stuck" and np.max(np.abs(w + ax.m_bf @ T4)) < 1e-9


def test_coulomb_friction_never_reverses_the_wheel():
    """Audit (helper-52): outside the band the Coulomb torque was held over the whole internal
    step; where it changes the rate by more than 2 v_t in a step (50 Hz internal, or v_t 1e-5
    deg/s at 1 kHz) it threw a wheel at +1.2 v_t to -15.7 v_t and back, every step, for good:
    friction doing work. Now the wheel stops (and sticks) where the torque would reverse it."""
    sysc = drive.two_motor_axis_model()
    for rate_hz, vt in ((1000.0, 1e-5), (50.0, 0.00067)):
        for location in ("drive_point", "motors"):
            e = drive.DriveEffects(friction_enabled=True, friction_velocity_threshold_deg_s=vt,
                                   friction_location=location)
            ax = drive.NonlinearAxis(sysc, 1.0 / rate_hz, e)
            ax.reset(0.0, 1.2 * vt)
            v = [ax.drive_state()["drive_rate_deg_s"]]
            for _ in range(40):
                ax.run([1.2 * vt])
                v.append(ax.drive_state()["drive_rate_deg_s"])
            v = np.array(v) / vt
            assert v.min() > -1.0, (rate_hz, location, v[:6])   # never thrown back past -v_t


def test_motor_friction_same_constant_velocity_current_as_drive_point_friction():
    """Steady motion: each motor carries Tc / (2 N Np), the book's +-1 A of Fig. 11.22."""
    cur = {}
    for loc in ("drive_point", "motors"):
        p = VelocityLoopPlant(PlantConfig(friction_enabled=True, friction_location=loc))
        p.step(0.013, 0.0, 3.0)
        io = [p.drive_state()["az"]["motor_current_a"]]
        for _ in range(50):
            p.step(0.013, 0.0, 0.02)
            io.append(p.drive_state()["az"]["motor_current_a"])
        cur[loc] = np.mean(io, axis=0)
    np.testing.assert_allclose(cur["motors"], cur["drive_point"], rtol=0.05)
    assert np.all(np.abs(cur["motors"] - 1.0) < 0.1)


def test_motor_friction_holds_the_motors_below_stiction():
    """Friction in the gearboxes holds the motors; the structure only deflects elastically
    over the gearbox springs (it is not held at its drive point, unlike drive_point).  The
    step load rings the structure, so the gear torque peaks near twice the load: 0.5 Tc
    stays below the stiction Ts = 1.25 Tc."""
    p = VelocityLoopPlant(PlantConfig(friction_enabled=True, friction_location="motors"))
    tc = 53325.0
    regimes, az = set(), []
    for _ in range(150):
        s = p.step(0.0, 0.0, 0.02, disturbance={"az_torque_nm": 0.5 * tc})
        regimes.add(p.drive_state()["az"]["friction_regime"])
        az.append(s.az_deg)
    assert regimes == {"stuck"}
    assert 1e-5 < np.max(np.abs(az)) < 1e-3              # elastic deflection only, < 1 mdeg
    for _ in range(25):
        p.step(0.0, 0.0, 0.02, disturbance={"az_torque_nm": 3.0 * tc})
        regimes.add(p.drive_state()["az"]["friction_regime"])
    assert regimes & {"breakaway", "moving"}


# ---------------------------------------------------------------- backlash eq 11.21
def test_backlash_zero_inside_gap_linear_outside():
    b, k = 1.0, 20.0                                          # Fig. 11.19
    d = np.linspace(-1.0, 1.0, 11)
    assert np.all(drive.backlash_torque_nm(d, b, k) == 0.0)
    assert drive.backlash_torque_nm(5.0, b, k) == pytest.approx(80.0)
    assert drive.backlash_torque_nm(-5.0, b, k) == pytest.approx(-80.0)
    assert drive.backlash_torque_nm(10.0, b, k) == pytest.approx(180.0)   # Fig. 11.19 ends


# ---------------------------------------------------------------- torque bias Fig. 11.20
@pytest.mark.parametrize("bias", [0.1, 0.2, 0.3])
def test_torque_bias_profile_fig_11_20(bias):
    a = np.linspace(-1, 1, 201)
    m1, m2 = drive.torque_bias_profile(a, bias, 0.5)
    assert drive.torque_bias_profile(0.0, bias, 0.5) == pytest.approx((bias, -bias))
    np.testing.assert_allclose(m1 + m2, 2 * a)                      # shares the load
    assert np.all(m1 >= m2)                                          # drive 1 upper line
    assert np.all(np.diff(m1) >= 0) and np.all(np.diff(m2) >= 0)     # monotone in the load
    hi = np.abs(a) >= 0.5
    np.testing.assert_allclose(m1[hi], m2[hi])                       # faded out at high load
    np.testing.assert_allclose(m1[[0, -1]], [-1, 1])


# ---------------------------------------------------------------- dither eq 11.15
def test_dither_step_and_validation():
    d = drive.Dither(0.18, 30.0, enabled=True)
    assert d.step(1.0 / 120.0) == pytest.approx(0.18)
    d.set_params(enabled=False)
    assert d.step(1.0 / 120.0) == 0.0
    assert "amplitude" in drive.Dither().validate({"amplitude_deg_s": -1.0})
    assert "frequency" in drive.Dither().validate({"frequency_hz": 0.0})
    assert "Nyquist" in drive.Dither(frequency_hz=10.0, sample_rate_hz=50.0).validate(
        {"frequency_hz": 30.0})
    with pytest.raises(ValueError):
        drive.Dither(frequency_hz=float("nan"))


# ---------------------------------------------------------------- model and plant
def test_two_motor_model_equals_linear_model_without_effects():
    w = 2 * np.pi * np.logspace(-2, 1.5, 25)
    for axis, st in (("az", models.AZ_STRUCTURE), ("el", models.EL_STRUCTURE)):
        h2 = ct.frequency_response(drive.two_motor_axis_model(structure=st)[9, 0], w)
        h1 = ct.frequency_response(models.dsn34m_velocity_loop(axis)[0, 0], w)
        np.testing.assert_allclose(h2.complex.ravel(), h1.complex.ravel(), rtol=1e-8)


def test_nonlinear_path_without_active_effect_matches_linear_path():
    # dither enabled with zero amplitude: the nonlinear path runs, but is linear
    lin = VelocityLoopPlant(PlantConfig())
    nl = VelocityLoopPlant(PlantConfig(dither_enabled=True, dither_amplitude_deg_s=0.0))
    assert nl.drive_state()["az"] is not None and lin.drive_state()["az"] is None
    for k in range(100):
        u = 0.1 * math.sin(0.3 * k)
        a, b = lin.step(u, 0.0, 0.02), nl.step(u, 0.0, 0.02)
        assert b.az_deg == pytest.approx(a.az_deg, abs=1e-9)
        assert b.beam_az_deg == pytest.approx(a.beam_az_deg, abs=1e-9)


def test_drive_state_per_motor_currents_and_bias():
    p = VelocityLoopPlant(PlantConfig(torque_bias_pct=15.0, backlash_enabled=True))
    p.step(0.0, 0.0, 2.0)
    ds = p.drive_state()["az"]
    i1, i2 = ds["motor_current_a"]
    i_bias = 0.15 * drive.DEFAULT_MAX_MOTOR_TORQUE_NM / models.DSN34M_DRIVE.km
    assert i1 == pytest.approx(i_bias, rel=0.05) and i2 == pytest.approx(-i_bias, rel=0.05)
    assert ds["motor_torque_nm"][0] == pytest.approx(models.DSN34M_DRIVE.km * i1)
    assert ds["in_gap"] == (False, False)     # the counter-torque keeps both gears engaged


def test_runtime_switch_is_bumpless_at_constant_rate():
    p = VelocityLoopPlant(PlantConfig())
    for _ in range(500):
        s = p.step(0.05, 0.0, 0.02)
    p.set_params(dither_enabled=True, dither_amplitude_deg_s=0.0)
    s1 = p.step(0.05, 0.0, 0.02)
    assert s1.az_rate_deg_s == pytest.approx(s.az_rate_deg_s, abs=5e-4)
    assert s1.az_deg - s.az_deg == pytest.approx(0.05 * 0.02, rel=0.02)
    p.set_params(dither_enabled=False)
    s2 = p.step(0.05, 0.0, 0.02)
    assert s2.az_deg - s1.az_deg == pytest.approx(0.05 * 0.02, rel=0.02)


@pytest.mark.parametrize("changes, word", [
    ({"backlash_gap_deg": -0.001}, "backlash_gap_deg"),
    ({"friction_alpha": 0.9}, "friction_alpha"),
    ({"friction_mu": -0.1}, "friction_mu"),
    ({"friction_velocity_threshold_deg_s": 0.0}, "threshold"),
    ({"torque_bias_pct": 60.0}, "torque_bias"),
    ({"torque_bias_pct": -1.0}, "torque_bias_pct"),
    ({"drive_axes": "x"}, "drive_axes"),
    ({"friction_location": "wheel"}, "friction_location"),
    ({"dither_enabled": True, "dither_frequency_hz": 600.0}, "dither_frequency_hz"),
    ({"friction_enabled": True, "model": "rigid"}, "dsn34m"),
])
def test_validation_rejects_with_reasons(changes, word):
    p = VelocityLoopPlant(PlantConfig())
    reason = p.validate(changes)
    assert reason and word in reason
    with pytest.raises(ValueError, match=word):
        p.set_params(**changes)
    assert p.config == PlantConfig()


def test_backlash_bias_rule_of_ch_11_3_1():
    """"The torque bias should be greater than 2kb" (Ch. 11.3.1), k the gearbox stiffness (the
    spring whose dead zone is eq 11.21): 0.003 deg gives 2kb = 178 N m; the bias is the two
    motors' torque difference, 2 beta T_max N at the gearbox outputs (each motor +-beta,
    Fig. 11.20), so beta 2.8 % meets it: 15 % does, 2 % does not."""
    from antenna_pointing.core.models import DSN34M_DRIVE
    rule = drive.backlash_bias_rule(0.003, 15.0, drive.DEFAULT_MAX_MOTOR_TORQUE_NM)
    assert rule["stiffness_nm_rad"] == DSN34M_DRIVE.kg
    assert rule["two_kb_nm"] == pytest.approx(178.0, abs=0.1)
    assert rule["bias_torque_nm"] == pytest.approx(2 * 0.15 * 9.02 * 354, rel=1e-3)
    assert rule["bias_needed_pct"] == pytest.approx(2.79, abs=0.01) and rule["bias_ok"]
    assert not drive.backlash_bias_rule(0.003, 2.0, drive.DEFAULT_MAX_MOTOR_TORQUE_NM)["bias_ok"]
    # the same k is the slope of the eq 11.21 dead zone outside the gap
    b = np.radians(0.003)
    t = drive.backlash_torque_nm(np.array([2 * b, 3 * b]), b, rule["stiffness_nm_rad"])
    assert (t[1] - t[0]) / b == pytest.approx(rule["stiffness_nm_rad"])


def test_dither_fades_symmetrically_near_a_soft_limit():
    """Dither.step with the velocity command and the rates the soft-limit envelope allows:
    the amplitude shrinks to the room left (u +- amplitude inside the bounds, a clipped dither
    would be rectified into a drift), zero at the limit, the full amplitude far from it."""
    import math
    from antenna_pointing.core.drive import Dither
    d = Dither(0.18, 10.0, enabled=True, sample_rate_hz=50.0)
    t = [k * 0.02 + 0.005 for k in range(50)]
    free = [d.step(x) for x in t]
    near = [d.step(x, 0.01, -math.inf, 0.1) for x in t]     # 0.09 deg/s of room
    assert max(map(abs, free)) == pytest.approx(0.18, rel=0.01)
    assert max(abs(0.01 + x) for x in near) <= 0.1 + 1e-12
    assert all(n == pytest.approx(f * 0.09 / 0.18) for n, f in zip(near, free))   # scaled
    assert all(d.step(x, 0.1, -math.inf, 0.1) == 0.0 for x in t)


def test_core_drive_checks_refuse_infinite_friction_and_an_aliased_dither():
    """Audit (helper-52): mu r F overflowing to inf was accepted (a moving wheel got T = -inf,
    then NaN), and NonlinearAxis took a 30-Hz dither at its own 50-Hz step (aliased to
    20 Hz); an empty run reset the reported friction regime to 'off'."""
    sysc = drive.two_motor_axis_model()
    with pytest.raises(ValueError, match="finite"):
        drive.NonlinearAxis(sysc, 1e-3, drive.DriveEffects(friction_mu=1e200,
                                                            friction_radius_m=1e200))
    e = drive.DriveEffects(dither_enabled=True, dither_amplitude_deg_s=0.01,
                           dither_frequency_hz=30.0)
    with pytest.raises(ValueError, match="half the internal rate"):
        drive.NonlinearAxis(sysc, 1.0 / 50.0, e)
    ax = drive.NonlinearAxis(sysc, 1e-3, e)
    with pytest.raises(ValueError, match="half the internal rate"):
        ax.set_dt(1.0 / 50.0)
    assert ax.dt_s == 1e-3
    ax = drive.NonlinearAxis(sysc, 1e-3, drive.DriveEffects(friction_enabled=True))
    ax.reset(0.0, 0.0)
    ax.run([0.0] * 10)
    before = dict(ax._last)
    ax.run([])
    assert ax._last == before and before["regime"] == "stuck"


def test_backlash_with_gearbox_damping_is_refused():
    """Audit (helper-52): a gearbox damping cg passed 267 N m with the teeth apart (eq 11.21:
    no torque inside the gap) while drive_state reported 0."""
    from dataclasses import replace
    from antenna_pointing.core.models import DSN34M_DRIVE
    d = replace(DSN34M_DRIVE, cg=2e4)
    e = drive.DriveEffects(backlash_enabled=True, backlash_gap_deg=0.05)
    with pytest.raises(ValueError, match='gearbox damping'):
        drive.NonlinearAxis(drive.two_motor_axis_model(d), 1e-3, e, drive=d)
    ax = drive.NonlinearAxis(drive.two_motor_axis_model(d), 1e-3, drive=d)   # no backlash: ok
    with pytest.raises(ValueError, match='gearbox damping'):
        ax.set_effects(e)


def test_without_friction_torque_a_moving_wheel_reads_moving():
    """Review (helper-56): friction_mu 0 gave T = -0.0, falsy, and every step read breakaway."""
    e = drive.DriveEffects(friction_enabled=True, friction_mu=0.0)
    ax = drive.NonlinearAxis(drive.two_motor_axis_model(), 1e-3, e)
    ax.reset(0.0, 0.1)
    ax.run([0.1] * 20)
    assert ax._last["regime"] == "moving"


# ---------------------------------------------------------------- audit helper-132 (F2-F4)
@pytest.mark.parametrize("zero", ["friction_mu", "friction_radius_m", "friction_normal_force_n"])
def test_motor_friction_without_torque_is_zero_and_reads_the_rates(zero):
    """Audit helper-132, F3: friction at the motors with no friction torque (mu, r or F 0,
    all in range) divided 0/0 and read "breakaway" at rest every step."""
    import warnings
    e = drive.DriveEffects(friction_enabled=True, friction_location="motors", **{zero: 0.0})
    assert e.stiction_torque_nm == 0.0
    ax = drive.NonlinearAxis(drive.two_motor_axis_model(), 1e-3, e)
    ax.reset(0.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # no "invalid value encountered in divide"
        ax.run([0.0] * 20)
        assert ax._last["regime"] == "stuck"
        assert ax._last["motor_friction_torque_nm"] == (0.0, 0.0)
        assert ax._last["friction_torque_nm"] == 0.0
        ax.reset(0.0, 0.1)
        ax.run([0.1] * 20)
        assert ax._last["regime"] == "moving"
        assert ax._last["motor_friction_torque_nm"] == (0.0, 0.0)


def test_backlash_bias_rule_with_no_gap_needs_no_bias():
    """Audit helper-132, F4: a zero gap (in range: no backlash) with no bias read 0 > 0, not
    ok, and the plant warned of gears floating in a gap that is not there."""
    rule = drive.backlash_bias_rule(0.0, 0.0, drive.DEFAULT_MAX_MOTOR_TORQUE_NM)
    assert rule["two_kb_nm"] == 0.0 and rule["bias_needed_pct"] == 0.0
    assert rule["bias_ok"]
    # a gap, however small, still needs a bias above 2kb
    assert not drive.backlash_bias_rule(1e-6, 0.0, drive.DEFAULT_MAX_MOTOR_TORQUE_NM)["bias_ok"]


def test_friction_above_the_motors_axis_torque_is_reported():
    """Audit helper-132, F2: the stiction Ts against the two motors' 2 T_max N Np."""
    d = models.DSN34M_DRIVE
    t_max = drive.max_axis_torque_nm(drive.DEFAULT_MAX_MOTOR_TORQUE_NM, d)
    assert t_max == pytest.approx(2 * 9.0229 * d.N * d.n_pinion, rel=1e-4)
    assert drive.friction_overload_reason(drive.DriveEffects(friction_enabled=True)) is None
    # Ts just above / just below the motors' maximum
    f_edge = t_max / (0.0015 * 9.0 * 1.25)
    over = drive.DriveEffects(friction_enabled=True, friction_normal_force_n=1.01 * f_edge)
    under = drive.DriveEffects(friction_enabled=True, friction_normal_force_n=0.99 * f_edge)
    assert drive.friction_overload_reason(under) is None
    reason = drive.friction_overload_reason(over)
    assert reason is not None and "101 %" in reason and "2 T_max N Np" in reason
    assert drive.friction_overload_reason(replace_effects(over, friction_enabled=False)) is None


def replace_effects(e, **kw):
    from dataclasses import replace
    return replace(e, **kw)


def test_drive_state_flags_a_motor_current_above_its_maximum():
    """Audit helper-132, F2: the currents are not limited; a motor above i_max is flagged
    (the peak over the last run), one below it is not."""
    ax = drive.NonlinearAxis(drive.two_motor_axis_model(), 1e-3, drive.DriveEffects())
    ax.reset(0.0, 0.0)
    i_max = ax.max_motor_current_a
    assert i_max == pytest.approx(308.0 / 61.0)
    ax.run([0.0] * 3000, torque_nm=0.5 * drive.max_axis_torque_nm(ax.effects.max_motor_torque_nm))
    ds = ax.drive_state()
    assert 0.3 * i_max < max(ds["peak_motor_current_a"]) < i_max
    assert not ds["current_over_max"]
    # a torque 1.5x what the motors give at most: the loops carry ~1.5 i_max, flagged
    ax.run([0.0] * 2000, torque_nm=1.5 * drive.max_axis_torque_nm(ax.effects.max_motor_torque_nm))
    ds = ax.drive_state()
    assert ds["max_motor_current_a"] == i_max
    assert max(ds["peak_motor_current_a"]) > i_max
    assert max(abs(c) for c in ds["motor_current_a"]) > i_max
    assert ds["current_over_max"] and ax.current_over_max
