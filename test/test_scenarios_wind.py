"""Ch. 5 scenarios (core.scenarios_wind) against the book; +-30 % where the model allows.

Misses are kept as strict xfails with the measured value and the reason (see the module doc of
core.scenarios_wind and the report): they fail loudly if the model changes so that they pass.
"""
from __future__ import annotations

import json

import pytest

from antenna_pointing.core import scenario_index
from antenna_pointing.core.scenarios_wind import SCENARIOS

TOL = 0.30


@pytest.fixture(scope="module")
def results():
    return {name: sc.run() for name, sc in SCENARIOS.items()}


def within(m, b, tol=TOL):
    return abs(m - b) <= tol * abs(b)


def test_registered_and_json(results):
    for name in SCENARIOS:
        assert name in scenario_index.SCENARIOS
        json.dumps(results[name])
        assert results[name]["notes"]


def test_fig5_9(results):
    m = results["fig5_9_davenport_filter"]["metrics"]
    assert m["max_log10_error"] < 0.1              # the fitted filter follows sqrt(Davenport)
    assert m["max_log10_error_discrete_dt0.02_below_5hz"] < 0.1
    for k in ("raw_std_book_filter_dt0.02", "output_std_dt0.02", "output_std_dt0.001"):
        assert m[k] == pytest.approx(1.0, rel=0.06)
    # a regression check of the fit (9.2 m/s), not a book value: the book gives no fit speed
    assert m["fit_speed_m_s"] == pytest.approx(9.2, rel=0.05)


def test_formula_and_construction_rows_are_marked(results):
    """Audit helper-167, F1: rows that are eq 5.37 arithmetic (the pinion gain), the Lyapunov
    std of the book's filter, or equal to the book's value by construction (the unit-std
    normalization of DavenportFilter, the v^2 law of the gust gain) carry their kind, so the
    README table does not show them as simulated reproductions."""
    import numpy as np
    import scipy.linalg as sla
    from antenna_pointing.core import wind
    assert results["fig5_9_davenport_filter"]["kinds"] == {
        "raw_std_book_filter_dt0.02": "formula", "output_std_dt0.02": "by construction",
        "output_std_dt0.001": "by construction"}
    for dt in (0.02, 0.001):          # why: the exact output std of the filter is 1 at any dt
        f = wind.DavenportFilter(dt)
        P = sla.solve_discrete_lyapunov(f.A, np.outer(f.B, f.B))
        assert np.sqrt(f.C @ P @ f.C + f.D ** 2) == pytest.approx(1.0, rel=1e-9)
    k = results["table5_2_wind_servo_errors"]["kinds"]
    assert k == {"kt_pinion_az_per_v2": "formula", "speed_squared_ratio_az": "by construction",
                 "speed_squared_ratio_el": "by construction",
                 "std_mdeg_side_az_model2": "derived", "std_mdeg_side_el_model2": "derived",
                 "std_mdeg_side_az_model3": "derived", "std_mdeg_side_el_model3": "derived",
                 "std_mdeg_side_el_model1": "derived",
                 "std_mdeg_front_az_model1": "by construction"}
    assert wind.pinion_torque_gain("az", 1.0) == pytest.approx(
        2.0 * wind.K_T_34M * 0.2 / wind.NP_AZ, rel=1e-12)
    assert wind.axis_torque_gain(2.0) == pytest.approx(4.0 * wind.axis_torque_gain(1.0))


def test_rows_that_are_other_rows_are_marked(results):
    """Audit helper-185, 2-3: rows equal to other rows of their table by construction carry
    their kind (and the notes say why), not shown as independent reproductions. Table 5.2:
    the side-wind rows of models 2 and 3 are the front runs again (no direction dependence);
    model 1's side EL is model 2's side EL (yaw 90: no EL dish moment, the same stream and
    gain); model 1's front AZ is the model-2 AZ path on another stream. Fig. 5.12: the
    model-kd rows are the book-kd rows scaled by kd (a linear loop)."""
    from antenna_pointing.core import wind
    r = results["table5_2_wind_servo_errors"]
    m, k = r["metrics"], r["kinds"]
    for axis in ("az", "el"):
        for mod in (2, 3):
            key = f"std_mdeg_side_{axis}_model{mod}"
            assert m[key] == m[f"std_mdeg_front_{axis}_model{mod}"] and k[key] == "derived"
    assert m["std_mdeg_side_el_model1"] == pytest.approx(m["std_mdeg_side_el_model2"],
                                                         rel=1e-6)
    assert k["std_mdeg_side_el_model1"] == "derived"
    assert m["std_mdeg_front_az_model1"] == pytest.approx(m["std_mdeg_front_az_model2"],
                                                          rel=0.05)
    assert m["std_mdeg_front_az_model1"] != m["std_mdeg_front_az_model2"]   # another draw
    assert k["std_mdeg_front_az_model1"] == "by construction"
    assert "reported again" in r["notes"] and "noise draw" in r["notes"]
    f = results["fig5_12_wind_model_equivalence"]
    fm, fk = f["metrics"], f["kinds"]
    assert fm["correlation_model_kd"] == pytest.approx(fm["correlation"], rel=1e-9)
    assert fm["rms_ratio_model_kd"] == pytest.approx(
        fm["rms_ratio"] * wind.KD_34M / fm["kd_model_nms_deg"], rel=1e-7)   # (rounding)
    assert fk["correlation_model_kd"] == fk["rms_ratio_model_kd"] == "derived"
    assert fk["correlation"] == fk["rms_ratio"] == "qualitative"
    assert "derived" in f["notes"]


def test_fig5_9_notes_give_the_measured_fit_speed(results):
    """Audit helper-185, 4: the notes said the filter fits best at ~8.9 m/s; the scenario's own
    fit (fit_speed_m_s, minimax on a 0.1-m/s grid) gives 9.2 (least squares 9.6)."""
    r = results["fig5_9_davenport_filter"]
    notes = " ".join(r["notes"].split())
    assert f"best at v_m = {r['metrics']['fit_speed_m_s']:.1f} m/s" in notes, notes
    assert "v_m ~ 8.9" not in notes


def test_fig5_5(results):
    r = results["fig5_5_steady_torque"]
    m, b = r["metrics"], r["book"]
    from antenna_pointing.core.scenarios_wind import _table_direct
    # a self-check: eq 5.10 at elevation 10 / 60 deg is the Table 5.1 series itself
    for y in (30.0, 90.0, 120.0, 150.0):
        for key in ("az_el10", "az_el60"):
            assert m[f"{key}_yaw{y:g}"] == pytest.approx(_table_direct(key, y), abs=1e-9)
    for e in (10.0, 30.0, 60.0, 90.0):
        assert m[f"el_el{e:g}"] == pytest.approx(_table_direct("el", e), abs=1e-9)
    assert m["alpha_t"] == pytest.approx(b["alpha_t"], rel=0.01)
    assert b["el_fig_range"][0] <= m["el_min"] and m["el_max"] <= b["el_fig_range"][1]
    assert m["az_min"] >= b["az_fig_range"][0] and m["az_el10_max"] <= 0.25   # eq 5.29: <= 0.25
    assert m["az_el60_max"] < m["az_el10_max"]


def test_fig5_12(results):
    m = results["fig5_12_wind_model_equivalence"]["metrics"]
    assert m["correlation"] > 0.9 and m["correlation_model_kd"] > 0.9       # "very close"
    assert within(m["rms_ratio"], 1.0)                                       # book kd 1.1e8
    assert within(m["rms_ratio_model_kd"], 1.0, 0.1)                         # our drive's kd
    assert within(m["kd_model_nms_deg"], 1.1e8)


def test_fig5_12_peak_spread_over_seeds(results):
    """The book's 3-mdeg span is one draw; ours spread over 20 seeds and include it."""
    m = results["fig5_12_wind_model_equivalence"]["metrics"]
    assert m["el_encoder_peak_mdeg_model2_40s_min_20_seeds"] < 3.0 * 1.3
    assert (m["el_encoder_peak_mdeg_model2_40s_min_20_seeds"]
            <= m["el_encoder_peak_mdeg_model2_40s_median_20_seeds"]
            <= m["el_encoder_peak_mdeg_model2_40s_max_20_seeds"])
    assert m["el_encoder_peak_mdeg_model2_40s"] <= m["el_encoder_peak_mdeg_model2_40s_max_20_seeds"]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="Fig. 5.12 spans ~+-3 mdeg; our 40-s peak is 6.6 mdeg "
                   "with the scenario's seed and 5.2 mdeg in the median of 20 seeds (range "
                   "3.1-6.6; the wind speed of Fig. 5.12 is not stated; we use 32 km/h)")
@pytest.mark.parametrize("key", ["el_encoder_peak_mdeg_model2_40s",
                                 "el_encoder_peak_mdeg_model2_40s_median_20_seeds"])
def test_fig5_12_amplitude(results, key):
    m = results["fig5_12_wind_model_equivalence"]["metrics"]
    assert within(m[key], 3.0)


OK_KEYS = ["std_mdeg_front_el_model2", "std_mdeg_side_el_model2", "std_mdeg_front_el_model3",
           "std_mdeg_side_el_model3", "std_mdeg_side_el_model1"]
MISS_KEYS = ["std_mdeg_front_az_model1", "std_mdeg_front_az_model2", "std_mdeg_front_az_model3",
             "std_mdeg_side_az_model1", "std_mdeg_side_az_model2", "std_mdeg_side_az_model3",
             "std_mdeg_front_el_model1", "std_mdeg_front_az_model2_lqg",
             "std_mdeg_front_el_model2_lqg"]


@pytest.mark.parametrize("key", OK_KEYS)
def test_table5_2_within_30pct(results, key):
    r = results["table5_2_wind_servo_errors"]
    assert within(r["metrics"][key], r["book"][key]), (r["metrics"][key], r["book"][key])


@pytest.mark.parametrize("key", MISS_KEYS)
@pytest.mark.xfail(strict=True, raises=AssertionError, reason="AZ: our AZ velocity loop has the same drive and nearly "
                   "the same torque sensitivity as EL, so AZ errors ~ EL errors (2.7-14x the "
                   "book); model 1 front EL / side AZ: the dish participation of the chosen "
                   "modal model (phi_beam) over-excites the 2.1-Hz dish mode (~3x); *_lqg: "
                   "the suite's LQG is 2.8x the book's Table 8.1 LQG in AZ (AZ 0.77, EL 0.80 "
                   "vs 0.32, 1.2)")
def test_table5_2_misses(results, key):
    r = results["table5_2_wind_servo_errors"]
    assert within(r["metrics"][key], r["book"][key]), (r["metrics"][key], r["book"][key])


def test_table5_2_speed_squared_and_field(results):
    r = results["table5_2_wind_servo_errors"]
    m = r["metrics"]
    assert m["speed_squared_ratio_az"] == pytest.approx(4.0, rel=0.01)
    assert m["speed_squared_ratio_el"] == pytest.approx(4.0, rel=0.01)
    assert m["kt_pinion_az_per_v2"] == pytest.approx(44.4, rel=0.01)
    # the PI integrator removes the steady torque: steady wind adds (almost) nothing to the std
    assert m["std_mdeg_front_el_model2_with_steady"] == pytest.approx(
        m["std_mdeg_front_el_model2"], rel=0.05)
    # rigid-body equivalent of model 1 is model 2 by construction
    assert m["std_mdeg_front_el_model1_rigid_equivalent"] == pytest.approx(
        m["std_mdeg_front_el_model2"], rel=1e-6)


def test_table5_2_side_el_within_the_field_data(results):
    r = results["table5_2_wind_servo_errors"]
    lo, hi = r["book"]["field_mdeg_side_el"]
    assert lo <= r["metrics"]["std_mdeg_side_el_model2"] <= hi


@pytest.mark.parametrize("side,axis", [("front", "el"), ("front", "az"), ("side", "az")])
@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss (README, known "
                   "misses): the field ranges of Table 5.2 other than side EL are not met by "
                   "model 2 (front EL 1.30 against 0.6-1.2; AZ 2.7-3.9x the book: our AZ axis "
                   "responds to torque as EL does); audit helper-106: only side EL was checked")
def test_table5_2_within_the_other_field_data(results, side, axis):
    r = results["table5_2_wind_servo_errors"]
    lo, hi = r["book"][f"field_mdeg_{side}_{axis}"]
    assert lo <= r["metrics"][f"std_mdeg_{side}_{axis}_model2"] <= hi


def test_table5_2_lqg_in_service_lowers_both_axes(results):
    """The book's Table 5.2 simulations match its LQG (Table 8.1 x the v^2 law); the suite's LQG
    (velocity-input process noise) lowers the model-2 error of both axes below the PI's."""
    m = results["table5_2_wind_servo_errors"]["metrics"]
    for axis in ("az", "el"):
        assert m[f"std_mdeg_front_{axis}_model2_lqg"] < 0.75 * m[f"std_mdeg_front_{axis}_model2"]


def test_table5_2_wind_tuned_lqg_limit_cycles_in_strong_wind(results):
    """Ch. 9.5: a high-gain controller that beats the PI in moderate wind (the Table 8.1
    wind-tuned LQG, 3.2x at 16 km/h) reaches the acceleration limit in 32 km/h gusts and
    limit-cycles: its error is far above the PI's."""
    m = results["table5_2_wind_servo_errors"]["metrics"]
    for axis in ("az", "el"):
        assert m[f"std_mdeg_front_{axis}_model2_lqg_wind"] > 5 * m[f"std_mdeg_front_{axis}_model2"]


def test_model1_through_the_plant_equals_an_independent_dish_loop(results):
    """Table 5.2 model 1 runs through VelocityLoopPlant's dish input (as velocity_loop_plant
    gets it from wind_disturbance); a loop written apart (the 4-input model zoh-sampled at the
    servo rate, scenarios_wind.model1_dish_servo_errors) gives the same errors."""
    from antenna_pointing.core.scenarios_wind import YAW_DEG, model1_dish_servo_errors
    m = results["table5_2_wind_servo_errors"]["metrics"]
    for side in ("front", "side"):
        ref = model1_dish_servo_errors(YAW_DEG[side])
        for axis in ("az", "el"):
            assert m[f"std_mdeg_{side}_{axis}_model1"] == pytest.approx(ref[axis], rel=0.01)
    # front wind rocks the dish about EL, side wind about AZ: those axes see the dish modes
    assert m["std_mdeg_front_el_model1"] > 2 * m["std_mdeg_front_el_model1_rigid_equivalent"]
    assert m["std_mdeg_side_az_model1"] > 2 * m["std_mdeg_side_az_model1_rigid_equivalent"]
