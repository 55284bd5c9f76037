"""Ch. 8/9 scenarios against the book (honest assertions; misses reported in the final report)."""
import math

import numpy as np

import pytest

from antenna_pointing.core.scenarios_control import SCENARIOS
from antenna_pointing.core.scenarios import REL_TOL

_cache = {}


def run(name):
    if name not in _cache:
        _cache[name] = SCENARIOS[name].run()
    return _cache[name]


def close(m, b, key, tol=REL_TOL):
    assert math.isfinite(m[key]), key
    assert abs(m[key] - b[key]) <= tol * abs(b[key]), f"{key}: {m[key]:.4g} vs book {b[key]:.4g}"


def test_registry_and_json():
    import json
    for name in SCENARIOS:
        r = run(name)
        json.dumps({k: r[k] for k in ("metrics", "book", "notes")})
        assert set(r["book"]) <= set(r["metrics"])


def test_fig8_17():
    r = run("fig8_17_lqg_gui_tuning")
    m, b = r["metrics"], r["book"]
    for k in ("settling_time_s", "bandwidth_hz", "settling_time_s_step2", "overshoot_pct_step2",
              "bandwidth_hz_step2"):
        close(m, b, k)
    # tuning the proportional weight speeds up the loop (Ch. 8.4.2 step 4)
    assert m["settling_time_s"] < m["settling_time_s_step2"]
    assert m["bandwidth_hz"] > m["bandwidth_hz_step2"]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): overshoot 18.8 % vs "
                   "13 %; the design model's own closed loop overshoots as much (not a reduction "
                   "or plant mismatch); the same weights on the rigid antenna give 10.3 %, so the "
                   "34-m velocity loop's dynamics add the rest, which q_f1 (5 vs 0) moves by "
                   "1.3 points only")
def test_fig8_17_overshoot():
    r = run("fig8_17_lqg_gui_tuning")
    close(r["metrics"], r["book"], "overshoot_pct")


def test_fig9_4_orderings():
    m = run("fig9_4_pi_lqg_hinf")["metrics"]
    assert m["settling_time_s_pi"] > m["settling_time_s_lqg"] > m["settling_time_s_hinf"]
    assert m["bandwidth_hz_pi"] < m["bandwidth_hz_lqg"] < m["bandwidth_hz_hinf"]
    assert (m["disturbance_step_iae_pi"] > m["disturbance_step_iae_lqg"]
            > m["disturbance_step_iae_hinf"])
    # Ch. 6.1 steady-state error in a 0.1 deg/s velocity offset: the slow PI integrator still
    # lags by mdeg after 20 s; the model-based loops (integral upgrade) have caught up
    assert m["velocity_offset_error_mdeg_pi"] > 1.0
    assert abs(m["velocity_offset_error_mdeg_lqg"]) < 0.01
    assert abs(m["velocity_offset_error_mdeg_hinf"]) < 0.01


def test_fig9_4_values_within_tolerance():
    r = run("fig9_4_pi_lqg_hinf")
    m, b = r["metrics"], r["book"]
    for k in ("settling_time_s_pi", "bandwidth_hz_lqg", "bandwidth_hz_hinf",
              "disturbance_step_iae_pi", "settling_time_s_lqg", "settling_time_s_hinf",
              "disturbance_step_iae_lqg", "disturbance_step_iae_hinf"):
        close(m, b, k)


def test_fig9_4_book_pi_figures_are_inconsistent_under_eq_7_10():
    """IAE >= d/ki and ki <= kp^2/4 (eq 7.10): a PI with the book's IAE 98 has a bandwidth of
    at least 0.128 Hz, beyond the 30 % tolerance of the book's 0.09 Hz.

    That argument rests on the disturbance size d = 0.01 deg/s, which is the suite's choice:
    the book gives no size for the Fig. 9.5 step, and every IAE is linear in d (audit
    helper-167, F4). The argument that does not depend on d: the PI with the book's 0.09 Hz
    bandwidth at eq 7.10's limit ki = kp^2/4 (kp 0.45) settles in ~21 s, not the book's 15 s
    (half that ki: ~26 s, later still), and its IAE is the book's 98 for a step of ~0.005 deg/s,
    which the book does not rule out."""
    r = run("fig9_4_pi_lqg_hinf")
    m = r["metrics"]
    assert m["pi_min_bandwidth_hz_for_book_iae"] > 1.3 * 0.09
    # that PI does give the book's IAE over the scenario's 20-s window
    assert m["pi_disturbance_step_iae_at_min_bandwidth"] == pytest.approx(98.0, rel=0.05)
    # independent of d: the book's bandwidth and settling time do not fit one PI
    assert m["pi_bandwidth_hz_at_book_bandwidth"] == pytest.approx(0.09, rel=1e-3)
    assert m["pi_ki_at_book_bandwidth"] == pytest.approx(0.25 * m["pi_kp_at_book_bandwidth"] ** 2)
    assert m["pi_settling_time_s_at_book_bandwidth"] > 1.3 * r["book"]["settling_time_s_pi"]
    assert m["pi_settling_time_s_at_book_bandwidth_half_ki_limit"] > \
        m["pi_settling_time_s_at_book_bandwidth"]
    # ... while its IAE matches the book's for some (unstated) disturbance size
    assert 0.0 < m["pi_disturbance_step_deg_s_for_book_iae_at_book_bandwidth"] < 0.01
    # the PI IAE row is the calibration of that size
    assert r["kinds"]["disturbance_step_iae_pi"] == "calibrated"
    assert "no size" in r["notes"]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): the Fig. 7.10 PI "
                   "loop's bandwidth is 0.12 Hz (book 0.09; a PI with the book's IAE 98 has at "
                   "least 0.128 Hz under eq 7.10); the H-inf that meets Fig. 9.4's "
                   "settling, bandwidth and IAE asks 65 deg/s^2 in the step (Fig. 9.8: 40)")
@pytest.mark.parametrize("key", ["bandwidth_hz_pi", "max_accel_deg_s2_hinf"])
def test_fig9_4_values_missing(key):
    r = run("fig9_4_pi_lqg_hinf")
    close(r["metrics"], r["book"], key)


def test_fig8_15():
    m = run("fig8_15_high_gain_accel_limit")["metrics"]
    assert m["settled_without_cpp"] is False
    assert m["settled_with_cpp"] is True
    assert m["max_accel_deg_s2"] > 10 * 0.4          # far beyond the 0.4 deg/s^2 limit


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): the high-gain LQG asks "
                   "15.0 deg/s^2 in the step (book: 'up to 10 deg/s2', +50 %)")
def test_fig8_15_peak_acceleration():
    r = run("fig8_15_high_gain_accel_limit")
    close(r["metrics"], r["book"], "max_accel_deg_s2")


def test_table8_1_orderings_az():
    m = run("table8_1_pi_vs_lqg_wind")["metrics"]
    assert m["rms_mdeg_lqg_az"] < m["rms_mdeg_pi_az"]
    assert m["ratio_az"] > 1
    assert m["rms_mdeg_lqg_el"] > m["rms_mdeg_lqg_az"]


def test_table8_1_velocity_input_noise_lqg_beats_pi_both_axes():
    """With v_u (the estimator follows the wind-excited modes) the LQG beats the PI on both
    axes, by about 1.6-1.7x (book 4.9 / 6.5: still a miss, see the xfails)."""
    m = run("table8_1_pi_vs_lqg_wind")["metrics"]
    for axis in ("az", "el"):
        assert m[f"rms_mdeg_lqg_vu_{axis}"] < m[f"rms_mdeg_lqg_{axis}"]
        assert m[f"ratio_vu_{axis}"] > 1.5, (axis, m[f"ratio_vu_{axis}"])


def test_table8_1_wind_tuned_lqg_beats_both_within_the_limits():
    """The wind-tuned LQG (no V = Q, velocity-input process noise) beats the other two LQGs
    on both axes (about 3x the PI) while the limiter stays (almost) idle."""
    m = run("table8_1_pi_vs_lqg_wind")["metrics"]
    for axis in ("az", "el"):
        assert m[f"rms_mdeg_lqg_wind_{axis}"] < m[f"rms_mdeg_lqg_vu_{axis}"]
        assert m[f"ratio_wind_{axis}"] > 2.4, (axis, m[f"ratio_wind_{axis}"])
        assert m[f"limited_fraction_lqg_wind_{axis}"] < 0.05
        assert m[f"limited_fraction_pi_{axis}"] == 0.0


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): in EL the wind "
                   "servo error is dominated by the lightly damped 2-4 Hz modes; with V = Q "
                   "(q_f = 0 above mode 1) the estimator does not follow them, so this LQG is "
                   "not better than PI in EL (with v_u it is: 1.6x, test above)")
def test_table8_1_orderings_el():
    m = run("table8_1_pi_vs_lqg_wind")["metrics"]
    assert m["rms_mdeg_lqg_el"] < m["rms_mdeg_pi_el"]
    assert m["ratio_el"] > 1
    assert m["rms_mdeg_pi_el"] > m["rms_mdeg_pi_az"]


@pytest.mark.parametrize("key", ["rms_mdeg_pi_az", "rms_mdeg_lqg_el"])
def test_table8_1_values(key):
    """rms_mdeg_lqg_el (0.385 vs the book's 0.42) lands within 30 % only because two misses
    cancel (audit helper-167, F3): this model's PI EL is 0.32 against the book's 2.69, and this
    LQG is worse than the PI on EL (ratio 0.83 against 6.5; strict xfails). The better LQGs of
    the same scenario (v_u 0.19, wind-tuned 0.12) move away from 0.42. The assertion is what the
    simulation gives, not a reproduction of the book's LQG EL."""
    r = run("table8_1_pi_vs_lqg_wind")
    close(r["metrics"], r["book"], key)
    if key == "rms_mdeg_lqg_el":       # the two misses the docstring names (when one goes, revisit)
        m, b = r["metrics"], r["book"]
        assert m["rms_mdeg_lqg_el"] > m["rms_mdeg_pi_el"]
        assert m["rms_mdeg_pi_el"] < (1.0 - REL_TOL) * b["rms_mdeg_pi_el"]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): PI EL 0.32 vs 2.69 "
                   "mdeg (Table 8.1 field PI vs the v^2-consistent Table 5.2), LQG AZ 4x the "
                   "book (2.8x with v_u, 1.5x wind-tuned): the ratios 4.9 / 6.5 are not "
                   "reproduced (1.1 / 0.83; with v_u 1.7 / 1.6; wind-tuned 3.2 / 2.6); LQG EL "
                   "with v_u 0.19 and wind-tuned 0.12 mdeg, below the book's 0.42 (-54 / -71 %)")
@pytest.mark.parametrize("key", ["rms_mdeg_pi_el", "rms_mdeg_lqg_az", "ratio_az", "ratio_el",
                                 "rms_mdeg_lqg_vu_az", "ratio_vu_az", "ratio_vu_el",
                                 "rms_mdeg_lqg_wind_az", "ratio_wind_az", "ratio_wind_el",
                                 "rms_mdeg_lqg_vu_el", "rms_mdeg_lqg_wind_el"])
def test_table8_1_values_missing(key):
    r = run("table8_1_pi_vs_lqg_wind")
    close(r["metrics"], r["book"], key)


def test_limits_of_performance_bound_matches_simulation_and_trades_effort():
    """Ch. 8.3.5: the full-state bound's Lyapunov rms equals a simulation of the same loop, and
    a smaller error costs more acceleration."""
    from antenna_pointing.core.scenarios_control import wind_state_feedback_loop
    r = wind_state_feedback_loop("az", 16.1 / 3.6, 1e-3)
    Acl = r["A"] - r["Bu"] @ r["K"]
    rng = np.random.default_rng(0)
    x = np.zeros(len(Acl))
    ys = np.empty(30000)
    for k in range(len(ys)):
        x = Acl @ x + r["Bw"][:, 0] * rng.standard_normal()
        ys[k] = (r["C"] @ x)[0]
    assert 1e3 * np.std(ys[5000:]) == pytest.approx(r["rms_mdeg"], rel=0.12)
    m = run("sec8_3_5_limits_of_performance")["metrics"]
    for axis in ("az", "el"):
        rms = [m[f"rms_mdeg_{axis}_rho{rho:g}"] for rho in (1e-2, 1e-3, 1e-4)]
        acc = [m[f"accel_rms_deg_s2_{axis}_rho{rho:g}"] for rho in (1e-2, 1e-3, 1e-4)]
        assert rms[0] > rms[1] > rms[2] and acc[0] < acc[1] < acc[2]
        # the book's LQG 0.066 mdeg AZ needs more than 0.02 deg/s^2 rms even with every state
        if axis == "az":
            assert rms[0] > 0.066
