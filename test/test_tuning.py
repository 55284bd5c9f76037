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


# --- audit helper-76 ------------------------------------------------------------------------

def _spy_designs(monkeypatch, fail=True):
    """Record the weights fine_tune designs with; ``fail``: every design raises DesignError
    (fast: no closed loop is evaluated)."""
    from antenna_pointing.core.lqg import DesignError
    seen = []
    orig = tuning.design_lqg

    def spy(model, **w):
        seen.append((w["q_i"], w["q_p"], tuple(w["q_f"])))
        if fail:
            raise DesignError("spy: no design")
        return orig(model, **w)
    monkeypatch.setattr(tuning, "design_lqg", spy)
    return seen


def test_no_design_scores_worse_than_every_stable_design(monkeypatch):
    """Audit helper-76, M2: a weight set with no design scored 1e6, less than a stable design
    that never settles (1e6 + ...) or misses a constraint by > 30 (1e15 with t_s constrained):
    the optimizer was pulled toward the non-stabilizing region."""
    _spy_designs(monkeypatch)
    got = []

    def one_eval(fun, x0, **kw):
        got.append(fun(x0))
    monkeypatch.setattr(tuning, "minimize", one_eval)
    res = tuning.fine_tune(design_model_34m("el"), Q0, {"e_w": 1.0}, maxiter=1)
    assert res["index"] == math.inf and res["terms"] == {}
    failed = got[0]
    never = dict(TERMS, t_s=math.inf)
    worst_stable = [tuning.index_8_27(never, {"t_s": 1.0, "e_w": 1.0}),
                    tuning.index_8_27(never, {"e_w": 1.0}, {"t_s": 5.0}),
                    tuning.index_8_27(dict(TERMS, e_o=40.0), {"e_w": 1.0}, {"e_o": 5.0}),
                    tuning.index_8_27(dict(never, f_o=math.inf), {"t_s": 1e3, "f_o": 1e3},
                                      {"t_s": 5.0, "f_o": (">=", 1.0), "e_o": -1e9})]
    assert all(math.isfinite(v) and v < failed for v in worst_stable), (failed, worst_stable)
    # the caps: a non-finite weighted term counts 1e9, a violation at most 1e15
    assert tuning.index_8_27(never, {"t_s": 1.0}) == pytest.approx(1e9)
    assert tuning.index_8_27(never, {}, {"t_s": 5.0}) == pytest.approx(1e15)


def test_two_sided_constraints_are_both_kept():
    """Audit helper-76, M3: one constraint per term (the CLI kept the last of t_s<=5 t_s>=1)."""
    both = {"t_s": [(">=", 1.0), ("<=", 4.0)]}
    assert tuning.index_spec_reason({"e_w": 1.0}, both) is None
    # t_s = 5: the upper bound is violated by 1, the lower bound is met
    assert tuning.index_8_27(TERMS, {"e_w": 1.0}, both) == pytest.approx(0.3 + 1e3 * 2.0 ** 2)
    assert tuning.index_8_27(TERMS, {}, {"t_s": [(">=", 6.0), ("<=", 7.0)]}) == pytest.approx(
        1e3 * 2.0 ** 2)
    assert tuning.constraints_unmet(TERMS, both) == ["t_s <= 4 (best 5)"]
    assert tuning.constraints_unmet(TERMS, {"t_s": [(">=", 1.0), ("<=", 6.0)]}) == []
    with pytest.raises(ValueError, match="cannot all hold"):
        tuning.index_8_27(TERMS, {}, {"t_s": [(">=", 5.0), ("<=", 1.0)]})


def test_simplex_doubles_each_weight_and_zero_weights_stay_zero(monkeypatch):
    """Audit helper-76, M4: scipy's default simplex moved log q by 5 % (q = 1: x1.00025, q =
    1e-6: x0.5), and a start weight of 0 was replaced by 1e-6 and tuned (q_i = 0, the design
    without integral action, was never reached)."""
    seen = _spy_designs(monkeypatch)
    res = tuning.fine_tune(design_model_34m("el"), dict(q_i=1.0, q_p=10.0, q_f=(0.0, 5.0)),
                           {"e_w": 1.0}, maxiter=4)
    assert len(seen) == 4
    start, *steps = [(a, b, *f) for a, b, f in seen]
    assert start == pytest.approx((1.0, 10.0, 0.0, 5.0))
    assert steps[0] == pytest.approx((2.0, 10.0, 0.0, 5.0))     # a x2 step in each weight
    assert steps[1] == pytest.approx((1.0, 20.0, 0.0, 5.0))
    assert steps[2] == pytest.approx((1.0, 10.0, 0.0, 10.0))
    assert all(s[2][0] == 0.0 for s in seen) and res["weights"]["q_f"][0] == 0.0
    seen.clear()
    tuning.fine_tune(design_model_34m("el"), dict(q_i=0.0, q_p=10.0, q_f=(5.0,)),
                     {"e_w": 1.0}, maxiter=6)
    assert len(seen) == 6 and all(s[0] == 0.0 for s in seen)
    seen.clear()                # every weight 0: nothing to tune, the start evaluated once
    r = tuning.fine_tune(design_model_34m("el"), dict(q_i=0.0, q_p=0.0, q_f=(0.0,)),
                         {"e_w": 1.0}, maxiter=5)
    assert seen == [(0.0, 0.0, (0.0,))] and r["evaluations"] == 1


def test_fine_tune_keeps_the_weights_in_the_node_range(monkeypatch):
    """Audit helper-76, H1: a start of q_p = 9e8 (inside the node's [0, 1e9]) evaluated q_p =
    2.5e9 in the first simplex step and returned it as the best."""
    seen = _spy_designs(monkeypatch)
    tuning.fine_tune(design_model_34m("el"), dict(q_i=3.0, q_p=9e8, q_f=(8e8,)), {"e_w": 1.0},
                     maxiter=12)
    assert len(seen) == 12
    assert max(max(s[0], s[1], *s[2]) for s in seen) <= tuning.Q_MAX
    assert any(s[1] == tuning.Q_MAX for s in seen)                 # clipped, not skipped
    # a real design at the bound: the best weights are inside the range
    monkeypatch.undo()
    res = tuning.fine_tune(design_model_34m("el"), dict(q_i=3.0, q_p=9e8, q_f=(5.0,)),
                           {"e_w": 1.0}, maxiter=3)
    assert math.isfinite(res["index"]) and res["weights"]["q_p"] <= tuning.Q_MAX


@pytest.mark.parametrize("q0, kw, match", [
    (dict(q_i=math.nan, q_p=10.0, q_f=(5.0,)), {}, "q_i must be a finite number"),
    (dict(q_i=3.0, q_p=-5.0, q_f=(5.0,)), {}, r"q_p must be a finite number in \[0, 1e\+09\]"),
    (dict(q_i=3.0, q_p=2e9, q_f=(5.0,)), {}, "got 2000000000.0"),
    (dict(q_i=3.0, q_p=10.0, q_f=(5.0,) * 7), {}, "q_f has 7 entries .* 6 flexible mode"),
    (dict(q_i=3.0, q_f=(5.0,)), {}, "q0 must be a dict with q_i, q_p"),
    (Q0, dict(maxiter=0), "maxiter must be an integer >= 1"),
    (Q0, dict(maxiter=-1), "maxiter must be an integer >= 1"),
    (Q0, dict(maxiter=2.5), "maxiter must be an integer >= 1"),
    (Q0, dict(r=0.0), "lqg_r must be in"),
    (Q0, dict(v_u=1e13), "lqg_v_u must be in"),
    (Q0, dict(wind_scale_deg_s=0.0), "wind_scale_deg_s must be"),
])
def test_fine_tune_checks_its_arguments(q0, kw, match, monkeypatch):
    """Audit helper-76, L6: the Python API checked nothing (NaN ran every evaluation and
    returned inf, q_p = -5 was clipped to 1e-6, 7 q_f on 6 modes gave "no design", maxiter 0
    gave 0 evaluations)."""
    seen = _spy_designs(monkeypatch)
    with pytest.raises(ValueError, match=match):
        tuning.fine_tune(design_model_34m("el"), q0, {"e_w": 1.0}, **kw)
    assert seen == []


def test_wind_scale_sets_the_surrogate_e_w():
    """Audit helper-76, L2: e_w is a surrogate with a fixed scale that fine_tune could not set;
    it is linear in wind_scale_deg_s."""
    m = design_model_34m("el")
    a, b = (tuning.fine_tune(m, Q0, {"e_w": 1.0}, maxiter=1, wind_scale_deg_s=s)["terms"]["e_w"]
            for s in (1e-3, 2e-3))
    assert b == pytest.approx(2.0 * a, rel=1e-9)


def _params(path):
    import yaml
    return yaml.safe_load(path.read_text())["/position_controller"]["ros__parameters"]


@pytest.mark.parametrize("kw, match", [
    (dict(weights=dict(q_i=math.nan, q_p=10.0, q_f=(5.0,))), "lqg_q_i must hold finite"),
    (dict(weights=dict(q_i=3.0, q_p=-1.0, q_f=(5.0,))), "lqg_q_p must be in"),
    (dict(weights=dict(q_i=3.0, q_p=2e9, q_f=(5.0,))), "lqg_q_p must be in"),
    (dict(weights=dict(q_i=3.0, q_p=10.0, q_f=(math.inf,))), "lqg_q_f must hold finite"),
    (dict(weights=dict(q_i=3.0, q_p=10.0, q_f=())), "lqg_q_f needs at least one value"),
    (dict(weights=dict(q_i=3.0, q_p=2e9, q_f=(5.0,)), axis="el"), "lqg_el_q_p must be in"),
    (dict(r=0.0), "lqg_r must be in"), (dict(w=-1.0), "lqg_w must be in"),
    (dict(v_u=1e13), "lqg_v_u must be in"), (dict(servo_rate_hz=0.5), "servo_rate_hz must be"),
    (dict(design_model="gbt100m"), "design_model must be one of"),
    (dict(extra={"lqg_r": 2.0}), "lqg_r is written already"),
    (dict(extra={"design_model": "lmt50m"}, design_model="dsn34m"), "written already"),
    (dict(extra={"lqg_el_q_i": -1.0}), "extra: lqg_el_q_i must be in"),
    (dict(extra={"cpp_ko": math.nan}), "cpp_ko: must be finite"),
    (dict(extra={"cpp_ko": {"a": 1}}), "cpp_ko: a bool, a finite number"),
    (dict(extra={"bad key": 1.0}), "not a parameter name"),
])
def test_write_lqg_params_yaml_refuses_what_the_node_refuses(kw, match, tmp_path):
    """Audit helper-76, L1 / H1: NaN and inf were written as the strings 'nan.0' / 'inf.0',
    negative weights, r = 0, w = -1, 2e9 and v_u 1e13 as they were, an empty q_f as [], an
    extra key that repeats a written one as a duplicate key. Nothing is written now."""
    out = tmp_path / "w.yaml"
    kw = dict(dict(weights=dict(Q0)), **kw)
    with pytest.raises(ValueError, match=match):
        tuning.write_lqg_params_yaml(out, **kw)
    assert not out.exists()


def test_write_lqg_params_yaml_formats_extra_values(tmp_path):
    """Audit helper-76, L1: extra values were written raw (1e-07 a YAML string, 2 an INTEGER
    that a double parameter refuses)."""
    p = _params(tuning.write_lqg_params_yaml(
        tmp_path / "w.yaml", dict(Q0), extra={"cpp_ko": 1e-7, "lqg_el_q_i": 2, "ident_seed": 3,
                                              "cpp": False, "ident_mode": "off",
                                              "lqg_v_f": [1, 2.5]}))
    assert p["cpp_ko"] == 1e-7 and isinstance(p["cpp_ko"], float)
    assert p["lqg_el_q_i"] == 2.0 and isinstance(p["lqg_el_q_i"], float)
    assert p["ident_seed"] == 3 and isinstance(p["ident_seed"], int)
    assert p["cpp"] is False and p["ident_mode"] == "off" and p["lqg_v_f"] == [1.0, 2.5]


def test_params_yaml_records_the_model_and_keeps_shared_keys_to_az(tmp_path):
    """Audit helper-76, L7: the file named neither design_model nor servo_rate_hz (a node
    with design_model lmt50m applied the weights to another plant), and an EL file rewrote the
    shared lqg_r / lqg_w / lqg_v_u / lqg_v_equals_q: loaded after an AZ file it gave AZ the
    EL run's v_u."""
    az = tuning.write_lqg_params_yaml(tmp_path / "az.yaml", dict(Q0), v_u=0.0, axis="az",
                                      design_model="dsn34m", servo_rate_hz=50.0)
    el = tuning.write_lqg_params_yaml(tmp_path / "el.yaml", dict(q_i=1.0, q_p=30.0, q_f=(2.0,)),
                                      v_u=1e6, axis="el", design_model="dsn34m",
                                      servo_rate_hz=50.0, comments=["tuned on x"])
    pa, pe = _params(az), _params(el)
    assert pa["design_model"] == pe["design_model"] == "dsn34m"
    assert pa["servo_rate_hz"] == pe["servo_rate_hz"] == 50.0
    assert isinstance(pe["servo_rate_hz"], float)
    assert pa["lqg_v_u"] == 0.0 and not set(tuning.SHARED_KEYS) & set(pe)
    merged = dict(pa, **pe)
    assert merged["lqg_v_u"] == 0.0 and merged["lqg_q_p"] == 10.0 and merged["lqg_el_q_p"] == 30.0
    text = el.read_text()
    assert "# tuned on x" in text and "lqg_v_u 1.0e+06" in text and "not written here" in text
    # without the model: nothing pinned (the Python API's default)
    assert "design_model" not in _params(tuning.write_lqg_params_yaml(tmp_path / "n.yaml",
                                                                        dict(Q0)))


def test_frequency_peaks_are_refined():
    """Audit helper-76, L4: m_h and m_dmax were read on a 600-point log grid, up to 3 % low
    (EL, Fig. 8.17b weights: m_dmax 1.988, dense grid 2.048)."""
    import numpy as np
    from antenna_pointing.core.lqg import design_lqg, lqg_closed_loop
    m = design_model_34m("el")
    g = design_lqg(m, **Q0)
    cl = lqg_closed_loop(g)
    t = tuning.performance_terms(g)
    def dense_peak(sys, f_lo):
        # a 20 000-point grid, then 20 001 points over two of its steps around its maximum
        f = np.linspace(f_lo, 0.49 / m.dt_s, 20000)
        k = int(np.argmax(np.abs(sys(np.exp(2j * np.pi * f * m.dt_s)))))
        f = np.linspace(f[max(k - 1, 0)], f[min(k + 1, len(f) - 1)], 20001)
        return float(np.max(np.abs(sys(np.exp(2j * np.pi * f * m.dt_s)))))
    dense_d, dense_h = dense_peak(cl["dy"], 1e-3), dense_peak(cl["ry"], 3.5)
    assert t["m_dmax"] == pytest.approx(dense_d, rel=1e-4) and t["m_dmax"] >= dense_d * (1 - 1e-9)
    assert t["m_h"] == pytest.approx(dense_h, rel=1e-4)


def test_a_params_yaml_write_that_fails_part_way_leaves_the_old_file_whole(tmp_path,
                                                                           monkeypatch):
    """Audit helper-161, M3: `tune lqg --out` truncated the old file and wrote it in place; a
    full disk part-way (ENOSPC / EFBIG) left broken YAML, or valid YAML without some weights
    that the node then took from its defaults. It is replaced atomically now."""
    import errno
    import io
    out = tmp_path / "lqg_az.yaml"
    tuning.write_lqg_params_yaml(out, dict(Q0), v_u=0.0, axis="az", design_model="dsn34m",
                                 servo_rate_hz=50.0)
    good = out.read_bytes()
    real_open = io.open

    class DiskFull:
        """A file whose write stores the first 100 characters and then fails."""

        def __init__(self, f):
            self._f = f

        def write(self, text):
            self._f.write(text[:100])
            self._f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._f.close()

        def __getattr__(self, name):
            return getattr(self._f, name)

    def failing_open(file, mode="r", *a, **k):
        f = real_open(file, mode, *a, **k)
        return DiskFull(f) if "w" in mode else f
    monkeypatch.setattr(io, "open", failing_open)
    with pytest.raises(OSError, match="No space left"):
        tuning.write_lqg_params_yaml(out, dict(q_i=1.0, q_p=30.0, q_f=(2.0,)), v_u=1e6,
                                     axis="az", design_model="dsn34m", servo_rate_hz=50.0)
    monkeypatch.undo()
    assert out.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["lqg_az.yaml"]    # no temporary left
