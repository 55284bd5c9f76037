"""Tests of core/scenarios.py: the batch scenarios reproduce the book's figures.

Calibrated absolute values must lie within +-30 % (``REL_TOL``) of the book's value stored in
the scenario's ``book`` dict; qualitative results (stable or not, overshoot or none) must match
exactly.  No metric values are hard-coded here: every assertion compares a scenario metric with
the book value of the same key, or checks a property the scenario names.
"""

import json
import math
import time

import pytest

from antenna_pointing.core.scenarios import (
    NO_OVERSHOOT_FRACTION, REL_TOL, SCENARIOS, SMALL_OVERSHOOT_FRACTION, list_scenarios,
    run_scenario)

EXPECTED = ("fig7_7_pi_flexible", "fig7_10_feedforward", "fig11_6_cpp_large_step",
            "fig11_8_cpp_small_step", "fig11_12_anti_windup", "fig7_5_rigid_pi")

_CACHE: dict = {}


def result(name: str) -> dict:
    """Run each scenario once per test session (and record its wall time)."""
    if name not in _CACHE:
        t0 = time.perf_counter()
        r = run_scenario(name)
        _CACHE[name] = (r, time.perf_counter() - t0)
    return _CACHE[name][0]


def assert_within_book(r: dict, key: str, rel: float = REL_TOL) -> None:
    m, b = r["metrics"][key], r["book"][key]
    assert math.isfinite(m), f"{r['scenario']}: {key} = {m} is not finite"
    assert abs(m - b) <= rel * abs(b), (
        f"{r['scenario']}: {key} = {m:.4g}, book {b:.4g} (off by {100 * (m - b) / b:+.0f} %, "
        f"tolerance +-{100 * rel:.0f} %)")


def assert_no_overshoot(r: dict, key: str, step: float, pct: bool) -> None:
    """Book value 0: overshoot below NO_OVERSHOOT_FRACTION of the step ("none")."""
    assert r["book"][key] == 0.0
    limit = 100.0 * NO_OVERSHOOT_FRACTION if pct else NO_OVERSHOOT_FRACTION * abs(step)
    assert 0.0 <= r["metrics"][key] < limit, f"{key} = {r['metrics'][key]} (limit {limit})"


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------

def test_registry_lists_all_scenarios():
    assert set(EXPECTED) <= set(list_scenarios())
    assert list_scenarios() == list(SCENARIOS)
    for name, sc in SCENARIOS.items():
        assert sc.name == name
        assert isinstance(sc.description, str) and sc.description
        assert "\n" not in sc.description
        assert "Fig." in sc.description


def test_unknown_scenario_raises_keyerror_with_names():
    with pytest.raises(KeyError) as exc:
        run_scenario("no_such_scenario")
    msg = str(exc.value)
    for name in EXPECTED:
        assert name in msg


@pytest.mark.parametrize("name", EXPECTED)
def test_result_structure_and_json(name):
    r = result(name)
    assert set(r) == {"scenario", "metrics", "book", "kinds", "notes", "series"}
    assert r["scenario"] == name
    from antenna_pointing.core.scenarios import KINDS
    assert set(r["kinds"]) <= set(r["book"]) and set(r["kinds"].values()) <= set(KINDS)
    assert isinstance(r["notes"], str) and r["notes"]
    # book keys are metric keys; metrics and book are plain JSON
    assert set(r["book"]) <= set(r["metrics"])
    json.dumps({"metrics": r["metrics"], "book": r["book"]}, allow_nan=True)
    json.dumps(r["series"])
    assert r["series"]
    for s in r["series"].values():
        assert set(s) == {"t", "y"}
        assert len(s["t"]) == len(s["y"]) > 10
        assert all(isinstance(v, float) for v in s["y"])


def test_deterministic():
    a = run_scenario("fig11_6_cpp_large_step")
    assert a["metrics"] == result("fig11_6_cpp_large_step")["metrics"]


# --------------------------------------------------------------------------------------------
# Fig. 7.7: P(I) with ki = 0 on the flexible antenna
# --------------------------------------------------------------------------------------------

def test_fig7_7_low_gain_settles_without_overshoot():
    r = result("fig7_7_pi_flexible")
    assert_within_book(r, "settling_time_s_kp0_6")
    assert_no_overshoot(r, "overshoot_pct_kp0_6", r["metrics"]["step_deg"], pct=True)
    assert r["metrics"]["stable_kp0_6"] is True


def test_fig7_7_high_gain_unstable():
    r = result("fig7_7_pi_flexible")
    m = r["metrics"]
    assert m["stable_kp1_6"] is r["book"]["stable_kp1_6"]
    # the eigenvalue and the simulated verdicts agree
    assert (m["spectral_radius_kp1_6"] >= 1.0) is (not r["book"]["stable_kp1_6"])
    assert m["spectral_radius_kp0_6"] < 1.0
    assert 0.6 < m["critical_kp"] < 1.6
    # margins (core.metrics.stability_margins) agree with the eigenvalues: the gain margin of
    # the kp 0.6 loop is critical_kp / 0.6, the kp 1.6 loop has none (gain margin < 1)
    assert m["gain_margin_kp0_6"] == pytest.approx(m["critical_kp"] / 0.6, rel=0.01)
    assert m["gain_margin_kp1_6"] < 1.0 and m["phase_margin_deg_kp0_6"] > 45.0
    assert m["margins_closed_loop_stable_kp0_6"] and not m["margins_closed_loop_stable_kp1_6"]


# --------------------------------------------------------------------------------------------
# Fig. 7.10 / 7.11: feedforward
# --------------------------------------------------------------------------------------------

def test_fig7_10_pi_gains_respect_eq_7_10():
    m = result("fig7_10_feedforward")["metrics"]
    assert 0.0 < m["ki"] <= 0.25 * m["kp"] ** 2


@pytest.mark.parametrize("key", ["settling_time_s_pi", "bandwidth_hz_pi"])
def test_fig7_10_pi_without_feedforward(key):
    assert_within_book(result("fig7_10_feedforward"), key)


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): the feedforward step "
                   "is the velocity loop's own step response; the resonance that makes kp = 1.6 "
                   "unstable (Fig. 7.7) rings it: 10.6 s vs 4 s, 2.8 Hz vs 1.4 Hz")
@pytest.mark.parametrize("key", ["settling_time_s_pi_ff", "bandwidth_hz_pi_ff"])
def test_fig7_10_pi_with_feedforward(key):
    assert_within_book(result("fig7_10_feedforward"), key)


def test_fig7_10_feedforward_widens_bandwidth():
    m = result("fig7_10_feedforward")["metrics"]
    assert m["bandwidth_hz_pi_ff"] > 5.0 * m["bandwidth_hz_pi"]
    assert m["settling_time_s_pi_ff"] < m["settling_time_s_pi"]


# --------------------------------------------------------------------------------------------
# Fig. 11.6: CPP, large step
# --------------------------------------------------------------------------------------------

def test_fig11_6_cpp_large_step_no_overshoot():
    r = result("fig11_6_cpp_large_step")
    assert_no_overshoot(r, "overshoot_deg", r["metrics"]["step_deg"], pct=False)
    assert abs(r["metrics"]["final_cpp_error_deg"]) < 1e-6


@pytest.mark.parametrize("key", ["max_rate_deg_s", "max_accel_deg_s2"])
def test_fig11_6_cpp_large_step_limits(key):
    r = result("fig11_6_cpp_large_step")
    assert_within_book(r, key)
    # the CPP never exceeds its own limits (book values are the limits)
    assert r["metrics"][key] <= r["book"][key] * (1 + 1e-9)


# --------------------------------------------------------------------------------------------
# Fig. 11.8: CPP, small step, closed loop
# --------------------------------------------------------------------------------------------

def test_fig11_8_cpp_settles_fast():
    r = result("fig11_8_cpp_small_step")
    # book: "less than 1 s" (upper bound)
    assert 0.0 < r["metrics"]["cpp_settling_time_s"] < r["book"]["cpp_settling_time_s"]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): the antenna reaches "
                   "the CPP command in 0.3 s, then rings at 2.3 Hz (the Fig. 7.7 resonance): "
                   "7 s vs 1.25 s")
def test_fig11_8_antenna_settling():
    assert_within_book(result("fig11_8_cpp_small_step"), "antenna_settling_time_s")


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): 24 % overshoot of "
                   "the ringing vs 'very little'")
def test_fig11_8_antenna_small_overshoot():
    r = result("fig11_8_cpp_small_step")
    m = r["metrics"]
    assert m["antenna_overshoot_small"] is r["book"]["antenna_overshoot_small"]
    assert m["antenna_overshoot_small"] is (
        m["antenna_overshoot_pct"] < 100.0 * SMALL_OVERSHOOT_FRACTION)


# --------------------------------------------------------------------------------------------
# Fig. 11.12: anti-windup
# --------------------------------------------------------------------------------------------

def test_fig11_12_with_antiwindup_stable_minimal_overshoot():
    r = result("fig11_12_anti_windup")
    m = r["metrics"]
    assert m["settled_with_aw"] is r["book"]["settled_with_aw"]
    assert m["overshoot_deg_with_aw"] < SMALL_OVERSHOOT_FRACTION * m["step_deg"]
    assert 0.0 < m["ki"] <= 0.25 * m["kp"] ** 2


def test_fig11_12_without_antiwindup_large_oscillation():
    m = result("fig11_12_anti_windup")["metrics"]
    assert m["overshoot_deg_without_aw"] > SMALL_OVERSHOOT_FRACTION * m["step_deg"]
    assert m["overshoot_deg_without_aw"] > 5.0 * m["overshoot_deg_with_aw"]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): without anti-windup "
                   "the 10-deg offset overshoots 69 % and rings for 33 s but decays; a sustained "
                   "limit cycle needs kp >= 1.3, above this plant's critical gain")
def test_fig11_12_without_antiwindup_unstable():
    r = result("fig11_12_anti_windup")
    assert r["metrics"]["settled_without_aw"] is r["book"]["settled_without_aw"]


# --------------------------------------------------------------------------------------------
# Fig. 7.5: rigid antenna, PI gain grid
# --------------------------------------------------------------------------------------------

def test_fig7_5_grid_shape_and_guard():
    m = result("fig7_5_rigid_pi")["metrics"]
    assert m["kp_values"] == [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    assert m["ki_ratios"] == [0.2, 0.4, 0.6, 0.8]
    for key in ("settling_time_s", "bandwidth_hz"):
        grid = m[key]
        assert len(grid) == len(m["ki_ratios"])
        assert all(len(row) == len(m["kp_values"]) for row in grid)
        assert all(math.isfinite(v) and v > 0 for row in grid for v in row)
    # every pair run with ki_guard off really exceeds eq 7.10, and ki = 0.8 kp (kp < 3.2) does
    assert all(ki > 0.25 * kp ** 2 for kp, ki in m["ki_guard_off_for"])
    assert all([kp, pytest.approx(0.8 * kp)] in m["ki_guard_off_for"] for kp in m["kp_values"])
    # the book's 0.9 kp is not on the grid (above eq 7.10's 0.25 kp^2 for every kp < 3.6, so
    # for the whole grid: audit helper-167); the grid's ratios stop at 0.8 (review helper-191)
    assert max(m["kp_values"]) < 3.6
    assert max(m["ki_ratios"]) == pytest.approx(0.8) and 0.9 not in m["ki_ratios"]
    assert "0.9 kp" in result("fig7_5_rigid_pi")["notes"]


@pytest.mark.parametrize("key", ["settling_decreases_with_kp", "bandwidth_increases_with_kp"])
def test_fig7_5_trends(key):
    r = result("fig7_5_rigid_pi")
    assert r["metrics"][key] is r["book"][key]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known misses): the settling time "
                   "does not fall steadily with ki on the rigid antenna (kp 0.5: 14.84, 14.83, "
                   "13.29, 14.65 s over ki = 0.2-0.8 kp; kp 1: 10.75, 7.34, 5.82, 7.46 s): a "
                   "large ki adds overshoot that leaves the 3 % band later")
def test_fig7_5_settling_decreases_with_ki():
    r = result("fig7_5_rigid_pi")
    assert r["metrics"]["settling_decreases_with_ki"] is True


@pytest.mark.parametrize("key", ["settling_time_s_max_kp0_5", "settling_time_s_min_kp3",
                                 "bandwidth_hz_min_kp0_5", "bandwidth_hz_max_kp3"])
def test_fig7_5_extremes(key):
    assert_within_book(result("fig7_5_rigid_pi"), key)
