"""Target scenarios (core.scenarios_targets): expected properties from their notes."""
import json
import warnings

import erfa
import pytest

from antenna_pointing.core import scenario_index
from antenna_pointing.core.scenarios_targets import SCENARIOS

warnings.filterwarnings("ignore", category=erfa.ErfaWarning)


@pytest.fixture(scope="module")
def results():
    return {}


def _run(results, name):
    if name not in results:
        results[name] = SCENARIOS[name].run()
    return results[name]


def test_registered_in_index():
    for name in ("leo_pass", "sidereal_track", "wrap_selection"):
        assert name in scenario_index.SCENARIOS


def test_leo_pass(results):
    r = _run(results, "leo_pass")
    json.dumps(r)
    m = r["metrics"]
    assert 84.0 < m["target_max_el_deg"] < 86.0
    assert m["target_max_az_rate_deg_s"] > m["rate_limit_deg_s"]       # keyhole needed
    assert m["max_rate_deg_s"] <= 0.9 * 0.8 + 1e-9
    assert m["max_accel_deg_s2"] <= 0.9 * 0.4 + 1e-9
    assert m["planned_axes"] == ["az"]
    for ctl in ("pi_ff", "lqg"):
        planned = m[f"peak_error_mdeg_{ctl}_planned"]
        unplanned = m[f"peak_error_mdeg_{ctl}_unplanned"]
        assert planned < 100.0                    # servo follows the planned command
        assert unplanned > 100 * planned          # the raw target saturates the drives
        # pointing error vs the true target: ~ the plan's unavoidable error, below unplanned
        pp = m[f"peak_pointing_error_mdeg_{ctl}_planned"]
        assert abs(pp - m["plan_max_error_mdeg"]) < 0.01 * m["plan_max_error_mdeg"] + 100
        assert pp < m[f"peak_pointing_error_mdeg_{ctl}_unplanned"]
        assert m[f"wrap_violations_{ctl}_planned"] == 0
    assert m["antenna_max_az_rate_deg_s_planned"] <= 0.8 + 1e-9


def test_sidereal_track(results):
    m = _run(results, "sidereal_track")["metrics"]
    assert m["mean_rate_deg_s"] == pytest.approx(m["expected_sidereal_sky_rate_deg_s"], rel=0.01)
    # with the analytic feedforward of the source rate the servo error is micro-degrees
    # (0.24 udeg rms, 15 udeg peak); without it 0.11 mdeg rms, 3.2 mdeg peak, which the
    # former bound (rms < 1 mdeg) let pass (review helper-191, A1)
    assert m["rms_error_mdeg"] < 0.01
    assert m["peak_error_mdeg"] < 0.1
    assert 20.0 < m["el_start_deg"] < 90.0
    assert m["tabulation_max_error_mdeg"] < 1e-3
    assert m["wrap_violations"] == 0


def test_wrap_selection(results):
    m = _run(results, "wrap_selection")["metrics"]
    assert m["crosses_north"]
    assert m["wrap_violations"] == 0
    assert m["naive_0_360_wrap_violations"] > 0
    assert -270.0 <= m["az_start_deg"] and m["az_end_deg"] <= 270.0
