"""Ch. 8/9 scenarios against the book (honest assertions; misses reported in the final report)."""
import math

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


@pytest.mark.xfail(strict=True, reason="book miss (README, known misses): overshoot 18.8 % vs "
                   "13 %; the lightly damped first mode rings on the LQG step")
def test_fig8_17_overshoot():
    r = run("fig8_17_lqg_gui_tuning")
    close(r["metrics"], r["book"], "overshoot_pct")


def test_fig9_4_orderings():
    m = run("fig9_4_pi_lqg_hinf")["metrics"]
    assert m["settling_time_s_pi"] > m["settling_time_s_lqg"] > m["settling_time_s_hinf"]
    assert m["bandwidth_hz_pi"] < m["bandwidth_hz_lqg"] < m["bandwidth_hz_hinf"]
    assert (m["disturbance_step_iae_pi"] > m["disturbance_step_iae_lqg"]
            > m["disturbance_step_iae_hinf"])


def test_fig9_4_values_within_tolerance():
    r = run("fig9_4_pi_lqg_hinf")
    m, b = r["metrics"], r["book"]
    for k in ("settling_time_s_pi", "bandwidth_hz_lqg", "bandwidth_hz_hinf",
              "disturbance_step_iae_pi"):
        close(m, b, k)


@pytest.mark.xfail(strict=True, reason="book miss (README, known misses): every loop rings "
                   "15-20 % on the plant's 2-3 Hz modes, so settling and disturbance IAE stay "
                   "above Fig. 9.4 (LQG +68 %, H-inf +65 % settling)")
@pytest.mark.parametrize("key", ["settling_time_s_lqg", "settling_time_s_hinf", "bandwidth_hz_pi",
                                 "disturbance_step_iae_lqg", "disturbance_step_iae_hinf"])
def test_fig9_4_values_missing(key):
    r = run("fig9_4_pi_lqg_hinf")
    close(r["metrics"], r["book"], key)


def test_fig8_15():
    m = run("fig8_15_high_gain_accel_limit")["metrics"]
    assert m["settled_without_cpp"] is False
    assert m["settled_with_cpp"] is True
    assert m["max_accel_deg_s2"] > 10 * 0.4          # far beyond the 0.4 deg/s^2 limit


def test_table8_1_orderings_az():
    m = run("table8_1_pi_vs_lqg_wind")["metrics"]
    assert m["rms_mdeg_lqg_az"] < m["rms_mdeg_pi_az"]
    assert m["ratio_az"] > 1
    assert m["rms_mdeg_lqg_el"] > m["rms_mdeg_lqg_az"]


@pytest.mark.xfail(strict=True, reason="book miss (README, known misses): in EL the wind "
                   "servo error is dominated by the lightly damped 2-4 Hz modes, which no "
                   "50 Hz position loop removes, so LQG is not better than PI in EL")
def test_table8_1_orderings_el():
    m = run("table8_1_pi_vs_lqg_wind")["metrics"]
    assert m["rms_mdeg_lqg_el"] < m["rms_mdeg_pi_el"]
    assert m["ratio_el"] > 1
    assert m["rms_mdeg_pi_el"] > m["rms_mdeg_pi_az"]


@pytest.mark.parametrize("key", ["rms_mdeg_pi_az", "rms_mdeg_lqg_el"])
def test_table8_1_values(key):
    r = run("table8_1_pi_vs_lqg_wind")
    close(r["metrics"], r["book"], key)


@pytest.mark.xfail(strict=True, reason="book miss (README, known misses): PI EL 0.32 vs 2.69 "
                   "mdeg (Table 8.1 field PI vs the v^2-consistent Table 5.2), LQG AZ 4x the "
                   "book: the ratios 4.9 / 6.5 are not reproduced")
@pytest.mark.parametrize("key", ["rms_mdeg_pi_el", "rms_mdeg_lqg_az", "ratio_az", "ratio_el"])
def test_table8_1_values_missing(key):
    r = run("table8_1_pi_vs_lqg_wind")
    close(r["metrics"], r["book"], key)
