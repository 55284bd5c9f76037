"""Scenario fig3_8_identification (Ch. 3.2, Fig. 3.8)."""
import time

from antenna_pointing.core.scenario_index import SCENARIOS, run_scenario


def test_fig3_8_identification_metrics():
    assert "fig3_8_identification" in SCENARIOS
    t0 = time.time()
    r = run_scenario("fig3_8_identification")
    assert time.time() - t0 < 30.0
    m, b = r["metrics"], r["book"]
    assert m["coherence_mean"] > 0.8                       # Fig. 3.5: > 0.8 in 0.06-6 Hz
    assert m["tf_error_db_max"] < b["tf_error_db_max_target"]
    assert m["mode_freq_error_max_pct"] < 2.0
    assert m["n_states_design_model"] <= 14
    # an LQG designed on the identified model performs like one on the true model
    assert m["lqg_rms_ratio_identified_vs_true"] < b["lqg_rms_ratio_identified_vs_true_max"]
    assert m["lqg_rms_ratio_identified_vs_true"] > 0.7
    assert m["fundamental_hz"] > m["eq3_14_hz"]
    assert len(r["series"]["f_hz"]) == len(r["series"]["coherence"]) > 50
