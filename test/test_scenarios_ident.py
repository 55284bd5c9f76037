"""Scenario fig3_8_identification (Ch. 3.2, Fig. 3.8)."""
import pytest

from antenna_pointing.core.scenario_index import SCENARIOS, run_scenario

#: the suite's acceptance limits (not the book's): identified model within 3.5 dB of the
#: truth over the coherent band, an LQG on it within 1.2x the rms of one on the true model
ACCEPT_TF_ERROR_DB = 3.5
ACCEPT_LQG_RMS_RATIO = 1.2


def test_fig3_8_identification_metrics():
    assert "fig3_8_identification" in SCENARIOS
    r = run_scenario("fig3_8_identification")
    m, b = r["metrics"], r["book"]
    assert m["coherence_mean"] > 0.8                       # Fig. 3.5: > 0.8 in 0.06-6 Hz
    assert m["tf_error_db_max"] < ACCEPT_TF_ERROR_DB
    assert m["mode_freq_error_max_pct"] < 2.0
    assert m["n_states_design_model"] <= 14
    # an LQG designed on the identified model performs like one on the true model
    assert m["lqg_rms_ratio_identified_vs_true"] < ACCEPT_LQG_RMS_RATIO
    assert m["lqg_rms_ratio_identified_vs_true"] > 0.7
    assert m["fundamental_hz"] > m["eq3_14_hz"]
    # audit helper-80: in 12 km/h wind no Hankel singular value falls below the 1e-8 floor,
    # so the order is the old fixed 40 (M3); the model fits its data, no warning (H1)
    assert m["era_order"] == 40
    # audit helper-135, M2: the one warning is the truncation's slow real pole, put after the
    # flexible modes so that q_f[0] of Fig. 8.17b weights the fundamental (review helper-143:
    # that one, not any one warning)
    assert m["fit_error_db_max"] < 3.0
    assert m["n_warnings"] == 1 and m["n_warnings_slow_real_pole"] == 1
    assert m["design_model_first_mode_hz"] == pytest.approx(m["fundamental_hz"], rel=1e-6)
    assert len(r["series"]["f_hz"]) == len(r["series"]["coherence"]) > 50
