"""core.tuning: the eq 8.27 index and the Ch. 8.4.3 fine tuning (without ROS)."""
import math

import pytest

from antenna_pointing.core import tuning
from antenna_pointing.core.model_prep import design_model_34m

TERMS = dict(e_r=0.1, e_dmax=0.2, e_w=0.3, e_o=4.0, t_s=5.0, f_o=0.8, m_h=0.6, m_dmax=0.4)
Q0 = dict(q_i=3.0, q_p=10.0, q_f=(5.0,))          # Fig. 8.17b weights


def test_index_8_27_terms_and_penalties():
    # weighted sum of the terms, the bandwidth entering as 3 - f_o (eq 8.27)
    assert tuning.index_8_27(TERMS, {"t_s": 2.0, "f_o": 1.0}) == pytest.approx(
        2.0 * 5.0 + (3.0 - 0.8))
    assert tuning.index_8_27(TERMS, {}) == 0.0
    # a term held as a constraint: nothing while met, 1e3 (1 + violation)^2 when violated
    assert tuning.index_8_27(TERMS, {"e_w": 1.0}, {"t_s": ("<=", 6.0)}) == pytest.approx(0.3)
    assert tuning.index_8_27(TERMS, {"e_w": 1.0}, {"t_s": ("<=", 4.5)}) == pytest.approx(
        0.3 + 1e3 * 1.5 ** 2)
    assert tuning.index_8_27(TERMS, {"e_w": 1.0}, {"f_o": (">=", 1.0)}) == pytest.approx(
        0.3 + 1e3 * 1.2 ** 2)
    bad = dict(TERMS, t_s=math.inf)                   # never settles: a large finite index
    assert math.isfinite(tuning.index_8_27(bad, {"t_s": 1.0}))
    assert tuning.index_8_27(bad, {"t_s": 1.0}) >= 1e6


def test_fine_tune_meets_a_violated_constraint_and_lowers_the_index():
    """From the Fig. 8.17b weights (EL bandwidth 0.76 Hz), minimize the wind error e_w with the
    bandwidth held at >= 1 Hz: the result meets the constraint, and every reported step
    improves on the one before."""
    model = design_model_34m("el")
    seen = []
    res = tuning.fine_tune(model, Q0, {"e_w": 1.0}, {"f_o": (">=", 1.0)}, maxiter=20,
                           v_u=1e6, progress=lambda i, w, v, t: seen.append((i, v, t)))
    start = seen[0]
    assert start[0] == 1 and start[2]["f_o"] < 1.0          # the start violates it
    assert start[1] > 1e3                                    # so its index carries the penalty
    assert res["terms"]["f_o"] >= 1.0
    assert res["index"] == pytest.approx(res["terms"]["e_w"])   # no penalty left
    assert res["terms"]["e_w"] < start[2]["e_w"]
    assert all(b[1] < a[1] for a, b in zip(seen, seen[1:]))
    assert res["evaluations"] <= 20


def test_fine_tune_refuses_unknown_terms():
    with pytest.raises(ValueError, match="unknown eq 8.27 term"):
        tuning.fine_tune(design_model_34m("el"), Q0, {"bogus": 1.0})


def test_index_spec_is_checked():
    """Audit (helper-59, low): a constraint ('<', 5) was read as '>=', silently; negative
    weights were accepted (through the Python API; the CLI checked its own)."""
    with pytest.raises(ValueError, match="operator must be"):
        tuning.index_8_27(TERMS, {"t_s": 1.0}, {"t_s": ("<", 5.0)})
    with pytest.raises(ValueError, match=">= 0"):
        tuning.index_8_27(TERMS, {"t_s": -10.0})
    with pytest.raises(ValueError, match="finite"):
        tuning.index_8_27(TERMS, {"t_s": 1.0}, {"t_s": ("<=", math.nan)})
    assert tuning.index_spec_reason({"t_s": 1.0}, {"t_s": 5.0, "f_o": (">=", 1.0)}) is None
