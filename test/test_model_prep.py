"""Design-model preparation (eq 6.1-6.7) and reduction (Ch. 4)."""
import numpy as np
import control as ct
import pytest

from antenna_pointing.core import model_prep as mp, reduction as rd
from antenna_pointing.core.plant import VelocityLoopPlant


@pytest.fixture(scope="module")
def full_az():
    return mp.siso_rate_to_encoder(VelocityLoopPlant().axis_models()["az"])


def _freq(sys, f):
    return np.asarray(sys(np.exp(2j * np.pi * f * sys.dt) if sys.isdtime(True) else 2j * np.pi * f))


def test_balanced_truncation_keeps_rigid_body_pole(full_az):
    red = rd.balanced_truncation(full_az, 12)
    assert red.nstates == 13
    lam = np.linalg.eigvals(red.A)
    assert np.sum(np.abs(lam) < 1e-7) == 1                     # the rigid-body pole survives
    assert np.all(lam[np.abs(lam) >= 1e-7].real < 0)
    f = np.logspace(-2, 0.9, 40)
    e = np.abs(_freq(full_az, f) - _freq(red, f)) / np.abs(_freq(full_az, f))
    assert np.max(e) < 0.1


def test_hsv_infinite_for_rigid(full_az):
    h = rd.hankel_singular_values(full_az)
    assert np.isinf(h[0]) and np.all(np.isfinite(h[1:])) and np.all(np.diff(h[1:]) <= 1e-12)


def test_modal_form_block_diagonal_and_equivalent(full_az):
    red = rd.balanced_truncation(full_az, 12)
    m, T = mp.modal_form(red)
    assert m.n_rigid == 1 and sum(m.mode_sizes) == 12
    k = 1
    for s, sl in zip(m.mode_sizes, m.mode_slices()):
        blk = m.A[sl, sl]
        if s == 2:
            assert blk[0, 0] == pytest.approx(0, abs=1e-9)        # eq 2.25 block
            assert blk[0, 1] == pytest.approx(-blk[1, 0])
            assert m.B[sl.start, 0] == pytest.approx(0, abs=1e-9)
            assert np.linalg.norm(m.B[sl, 0]) == pytest.approx(np.linalg.norm(m.C[0, sl]))
        off = np.delete(m.A[sl], range(sl.start, sl.stop), axis=1)
        assert np.allclose(off, 0)
        k += s
    assert list(m.mode_freqs_hz) == sorted(m.mode_freqs_hz)
    f = np.logspace(-2, 0.9, 30)
    assert np.allclose(_freq(red, f), _freq(m.to_ss(), f), rtol=1e-6)


def test_position_first_and_augmentation():
    d = mp.design_model_34m("el")
    assert d.is_discrete and d.dt_s == 0.02 and d.position_first and d.nstates == 13
    assert np.allclose(d.C, np.eye(1, d.nstates))
    aug = mp.augment_integral(d)
    assert aug.nstates == 14
    assert aug.A[0, 0] == 1.0 and np.allclose(aug.A[0, 1:], 0.02 * d.C)
    assert np.allclose(aug.A[1:, 0], 0) and aug.B[0, 0] == 0
    # continuous augmentation is eq 6.6
    red = rd.balanced_truncation(mp.siso_rate_to_encoder(VelocityLoopPlant().axis_models()["el"]), 12)
    mm = mp.modal_form(red)[0]
    mc, _ = mp.position_first(mm)
    ac = mp.augment_integral(mc)
    assert ac.A[0, 0] == 0 and np.allclose(ac.A[0, 1:], mc.C)
    # audit helper-76, L9: position first (eq 6.1-6.3) is a similarity: the same transfer
    # function, continuous and discrete (the design model = ZOH of the modal model, position
    # first)
    f = np.logspace(-2, 1.3, 40)
    assert np.allclose(_freq(mc.to_ss(), f), _freq(red, f), rtol=1e-8)
    assert np.allclose(_freq(mc.to_ss(), f), _freq(mm.to_ss(), f), rtol=1e-8)
    dm = mp.prepare_design_model(mp.siso_rate_to_encoder(VelocityLoopPlant().axis_models()["el"]),
                                 0.02, 12)
    zoh = ct.sample_system(red, 0.02, method="zoh")
    fd = np.logspace(-2, np.log10(20), 40)
    assert np.allclose(_freq(dm.to_ss(), fd), _freq(zoh, fd), rtol=1e-6)


def _exact_block_norms(m):
    """Reference norms of each modal block from python-control: H2 from the Gramian, H-inf
    on a dense grid refined around its peak, Hankel from hsvd."""
    from scipy.optimize import minimize_scalar
    out = {"h2": [], "hinf": [], "hankel": []}
    for sl in m.mode_slices():
        s = ct.ss(m.A[sl, sl], m.B[sl], m.C[:, sl], 0)
        P = ct.lyap(s.A, s.B @ s.B.T)
        out["h2"].append(float(np.sqrt((s.C @ P @ s.C.T)[0, 0])))
        w = np.logspace(-3, 4, 40000)
        g = np.abs(s(1j * w)).ravel()
        k = int(np.argmax(g))
        lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
        best = minimize_scalar(lambda x: -abs(complex(s(1j * x).item())), bounds=(lo, hi),
                               method="bounded", options={"xatol": 1e-10 * hi})
        out["hinf"].append(max(float(g[k]), -best.fun, abs(complex(s(0).item()))))
        out["hankel"].append(float(np.max(ct.hsvd(s))))
    return {k: np.asarray(v) for k, v in out.items()}


def test_modal_reduction_keeps_rigid_and_ranks(full_az):
    """The modes kept are the ones of the largest norms; audit helper-76, L3 / L9: the ranking
    was checked only against the code's own closed forms (eq 4.4-4.6), and ``hinf == 2 hankel``
    ("eq 4.7") held by construction. The norms are now the exact per-block ones, compared with
    python-control's; the light-damping closed forms differ at the zeta = 0.71 block."""
    m, _ = mp.modal_form(full_az)
    exact = _exact_block_norms(m)
    n = rd.modal_norms(m)
    for norm in ("h2", "hinf", "hankel"):
        np.testing.assert_allclose(n[norm], exact[norm], rtol=1e-6)
        for k in (3, 5):
            r = rd.modal_reduction(m, k, norm)
            lam = np.linalg.eigvals(r.A)
            assert np.sum(np.abs(lam) < 1e-7) == 1
            assert len(r.mode_sizes) == k
            want = sorted(np.argsort(-exact[norm])[:k])
            assert np.allclose(r.mode_freqs_hz, np.asarray(m.mode_freqs_hz)[want])
    # the closed forms (closed_form=True): eq 4.7 by construction, good for light damping only
    c = rd.modal_norms(m, closed_form=True)
    assert np.allclose(c["hinf"], 2 * c["hankel"])
    np.testing.assert_allclose(c["h2"], exact["h2"], rtol=1e-6)     # exact for this block form
    light = n["zeta"] < 0.05
    np.testing.assert_allclose(c["hinf"][light], exact["hinf"][light], rtol=0.01)
    heavy = int(np.argmax(np.where(np.asarray(m.mode_sizes) == 2, n["zeta"], 0)))
    assert n["zeta"][heavy] > 0.5 and c["hinf"][heavy] < 0.8 * exact["hinf"][heavy]
    # with the closed forms the top 5 by H-inf was another set (the 2.90 Hz block for 2.94 Hz)
    assert set(np.argsort(-c["hinf"])[:5]) != set(np.argsort(-exact["hinf"])[:5])
    assert set(np.argsort(-n["hinf"])[:5]) == set(np.argsort(-exact["hinf"])[:5])


def test_modal_reduction_refuses_position_first_and_bad_counts(full_az):
    """Audit helper-76, M1: a position-first model (eq 6.1-6.3, C = [1, 0 ... 0]) has every
    modal norm 0: the first blocks were kept and the row-0 couplings of eq 6.2 cut (30 % low
    at 0.1 Hz), position_first reset to False. L6: n_modes 2.0 raised a TypeError, -3 kept
    no mode."""
    pf = mp.prepare_design_model(full_az, dt_s=0.0, order=None)
    assert pf.position_first and not pf.is_discrete
    for f in (lambda: rd.modal_reduction(pf, 4, "hinf"), lambda: rd.modal_norms(pf)):
        with pytest.raises(ValueError, match="position-first"):
            f()
    with pytest.raises(ValueError, match="not in modal coordinates"):
        rd.modal_reduction(mp.augment_integral(mp.modal_form(full_az)[0]), 2)
    m, _ = mp.modal_form(full_az)
    for bad in (2.0, -3, True, "2"):
        with pytest.raises(ValueError, match="n_modes must be an integer >= 0"):
            rd.modal_reduction(m, bad)
    with pytest.raises(ValueError, match="n_modes 11 > the 10 modal blocks"):
        rd.modal_reduction(m, 11)
    assert rd.modal_reduction(m, 0).mode_sizes == ()
    assert rd.modal_reduction(m, np.int64(2)).mode_sizes == (2, 2)


@pytest.mark.parametrize("dt", [-0.02, float("nan"), float("inf"), None, True, "0.02"])
def test_a_bad_servo_period_is_refused(full_az, dt):
    """Audit helper-76, L5: dt_s -0.02 or NaN silently gave a continuous model whose notes read
    "ZOH dt = -0.02 s"."""
    with pytest.raises(ValueError, match="dt_s .* must be a finite number >= 0"):
        mp.prepare_design_model(full_az, dt, 12)
    with pytest.raises(ValueError, match="dt_s .* must be a finite number >= 0"):
        mp.design_model_34m("el", dt_s=dt)


def test_design_model_checks_its_modal_layout():
    """Audit helper-76, L5: n_rigid / mode_sizes were not checked against the state count;
    design_lqg then reported "no stabilizing controller" (dlqr: incompatible dimensions)."""
    d = mp.design_model_34m("el")
    args = (d.A, d.B, d.C, d.D, d.dt_s, "el", "")
    for n_rigid, sizes, match in ((1, (2, 2), r"n_rigid 1 \+ mode_sizes \[2, 2\] = 5 states"),
                                  (1, (4, 4, 4), "must be 1 .* or 2"),
                                  (-1, None, "n_rigid must be an integer in 0..13"),
                                  (14, None, "n_rigid must be an integer in 0..13"),
                                  (1.0, None, "n_rigid must be an integer")):
        with pytest.raises(ValueError, match=match):
            mp.DesignModel(*args, n_rigid, sizes, True)
    assert mp.DesignModel(*args, d.n_rigid, d.mode_sizes, True).mode_sizes == d.mode_sizes
    # a file with a wrong layout: the reason names the file
    import json
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as td:
        p = Path(td) / "bad.json"
        p.write_text(json.dumps({"A": d.A.tolist(), "B": d.B.ravel().tolist(),
                                 "C": d.C.ravel().tolist(), "n_rigid": 20}))
        with pytest.raises(ValueError, match="bad.json: n_rigid must be"):
            mp.load_design_model(p)


def test_modal_form_records_float_frequencies(full_az):
    """Audit helper-76, L8: mode_freqs_hz held np.float64, not the documented float tuple."""
    m, _ = mp.modal_form(full_az)
    assert isinstance(m.mode_freqs_hz, tuple)
    assert all(type(f) is float for f in m.mode_freqs_hz)


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_load_roundtrip(tmp_path, suffix):
    d = mp.design_model_34m("az")
    p = mp.save_design_model(d, tmp_path / f"m{suffix}")
    e = mp.load_design_model(p)
    assert np.allclose(e.A, d.A) and np.allclose(e.B, d.B) and e.dt_s == d.dt_s
    assert e.axis == "az" and e.mode_sizes == d.mode_sizes and e.position_first


def test_load_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        mp.load_design_model(tmp_path / "nope.npz")
    p = tmp_path / "bad.json"
    p.write_text('{"A": [[1]]}')
    with pytest.raises(ValueError, match="missing"):
        mp.load_design_model(p)


@pytest.mark.parametrize("name, states, dt", [("lmt50m", 11, 0.001), ("lmt50m_lqg", 13, 0.001),
                                              ("rigid", 2, 0.02)])
def test_builtin_design_models_match_their_plant(name, states, dt):
    """design_model lmt50m / lmt50m_lqg / rigid: the velocity loop of that plant (lmt50m_lqg:
    the LMT with velocity_controller lqg, Ch. 8.5.5), so an LQG designed on it closes a stable
    loop around that plant's own full model (the 34-m design model would be the wrong
    plant)."""
    import control as ct
    from antenna_pointing.core.lqg import design_lqg, lqg_closed_loop
    from antenna_pointing.core.model_prep import design_model_builtin, siso_rate_to_encoder
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    m = design_model_builtin(name, "el", dt)
    assert m.A.shape == (states, states) and m.dt_s == dt
    g = design_lqg(m, q_i=3.0, q_p=10.0, q_f=(), r=1.0)
    full = siso_rate_to_encoder(VelocityLoopPlant(PlantConfig(**mp._BUILTIN_PLANTS[name]))
                                .axis_models()["el"])
    cl = lqg_closed_loop(g, ct.sample_system(full, dt, method="zoh"))["ry"]
    assert max(abs(np.linalg.eigvals(np.asarray(cl.A)))) < 1.0
    assert abs(float(np.real(cl(1.0))) - 1.0) < 1e-6               # unit DC gain (integral)
    with pytest.raises(ValueError, match="design model"):
        design_model_builtin("gbt100m", "el")


def test_design_model_is_resampled_to_the_servo_period(tmp_path):
    """A design model written at one period serves a controller at another (the controller
    refused a 30-Hz identification model at its 50 Hz): ZOH back to continuous time and
    again, the state coordinates kept.  The 34-m EL model made at 0.02 s, resampled to
    0.01 s, has the frequency response of the one made at 0.01 s."""
    from antenna_pointing.core import switching
    m20 = mp.design_model_34m("el", 0.02)
    m10 = mp.design_model_34m("el", 0.01)
    r = mp.resample_design_model(m20, 0.01)
    assert r.dt_s == 0.01 and r.position_first and r.n_rigid == m20.n_rigid
    assert mp.resample_design_model(m20, 0.02) is m20
    w = 2 * np.pi * np.logspace(-2, np.log10(20), 60)
    a = ct.frequency_response(r.to_ss(), w).complex.ravel()
    b = ct.frequency_response(m10.to_ss(), w).complex.ravel()
    assert np.max(np.abs(a - b) / np.abs(b)) < 1e-6
    cont = mp.DesignModel(*ct.ssdata(m10.to_ss())[:3], np.zeros((1, 1)), 0.0)
    assert mp.resample_design_model(cont, 0.02).dt_s == 0.02
    # a pole on the negative real axis has no continuous original: refused with the reason
    neg = mp.DesignModel(np.array([[1.0, 0.0], [0.0, -0.5]]), np.ones((2, 1)),
                         np.ones((1, 2)), np.zeros((1, 1)), 0.02)
    with pytest.raises(ValueError, match="no continuous ZOH original"):
        mp.resample_design_model(neg, 0.01)
    # the design worker (the node's lqg/hinf designs) reads a file model the same way
    p, p_az = tmp_path / "el30.npz", tmp_path / "az30.npz"
    mp.save_design_model(mp.design_model_34m("el", 1 / 30), p)
    mp.save_design_model(mp.design_model_34m("az", 1 / 30), p_az)
    models, _ = switching.design_in_worker("lqg", None, ("file", str(p_az), str(p)), 0.02,
                                           models_only=True)
    assert models["el"].dt_s == 0.02 and models["az"].dt_s == 0.02


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_a_saved_design_model_keeps_its_mode_frequencies(tmp_path, suffix):
    """save/load dropped mode_freqs_hz, and the H-inf wind scaling of B1 (Ch. 9.4) then became
    [1] broadcast over B1: the same model designed another controller from a file (gamma 488
    -> 3973 at b1_gain 1000). Saved now; from an older file recomputed from the blocks."""
    import json as _json
    from antenna_pointing.core.hinf import design_hinf, wind_mode_scaling
    m = mp.design_model_34m("az")
    back = mp.load_design_model(mp.save_design_model(m, tmp_path / f"m{suffix}"))
    assert back.mode_freqs_hz == pytest.approx(m.mode_freqs_hz, rel=1e-12)
    np.testing.assert_allclose(wind_mode_scaling(back), wind_mode_scaling(m))
    assert mp.block_frequencies_hz(m) == pytest.approx(m.mode_freqs_hz, rel=1e-9)
    g0 = design_hinf(m, b1_gain=1e3).info["gamma"]
    assert design_hinf(back, b1_gain=1e3).info["gamma"] == pytest.approx(g0, rel=1e-9)
    # a file of before (no mode_freqs_hz): the frequencies from the modal blocks
    old = tmp_path / "old.json"
    d = _json.loads((tmp_path / "m.json").read_text()) if suffix == ".json" else None
    if d is not None:
        d.pop("mode_freqs_hz")
        old.write_text(_json.dumps(d))
        assert mp.load_design_model(old).mode_freqs_hz == pytest.approx(m.mode_freqs_hz,
                                                                          rel=1e-9)
    bare = mp.DesignModel(m.A, m.B, m.C, m.D, m.dt_s, "az", "", m.n_rigid, m.mode_sizes, True)
    with pytest.raises(ValueError, match="mode frequencies"):
        design_hinf(bare)


def test_an_odd_order_keeps_the_modes_whole():
    """Audit (helper-54): order 11 cut a lightly damped mode in half, a spurious real pole at
    0.95 Hz below the first mode, where q_f[0] and the H-inf wind scaling went. The order is
    raised by one instead."""
    from antenna_pointing.core import model_prep as mp
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    full = mp.siso_rate_to_encoder(
        VelocityLoopPlant(PlantConfig(), el_deg=45.0).axis_models(45.0)["az"])
    m11, m12 = (mp.prepare_design_model(full, 0.02, k) for k in (11, 12))
    assert m11.mode_sizes == m12.mode_sizes == (2,) * 6
    assert np.allclose(m11.mode_freqs_hz, m12.mode_freqs_hz)


def test_malformed_design_model_files_are_refused_with_a_value_error(tmp_path):
    import json
    from antenna_pointing.core import model_prep as mp
    m = mp.design_model_builtin('dsn34m', 'az', 0.02)
    good = {'A': m.A.tolist(), 'B': m.B.ravel().tolist(), 'C': m.C.ravel().tolist(),
            'dt': 0.02, 'n_rigid': 1, 'mode_sizes': list(m.mode_sizes),
            'position_first': True}
    cases = {'list': [1, 2], 'pf': {**good, 'position_first': 'false'},
             'dt': {**good, 'dt': [0.02]}, 'sizes': {**good, 'mode_sizes': [4, 0, 2, 2, 2, 2]},
             'D': {**good, 'D': 0.5}}
    for name, raw in cases.items():
        p = tmp_path / f'{name}.json'
        p.write_text(json.dumps(raw))
        with pytest.raises(ValueError):
            mp.load_design_model(p)
    p = tmp_path / 'bad.npz'
    p.write_bytes(b'not a zip')
    with pytest.raises(ValueError, match='not a design model file'):
        mp.load_design_model(p)
    p = tmp_path / 'good.json'
    p.write_text(json.dumps(good))
    assert mp.load_design_model(p).mode_sizes == m.mode_sizes


def test_a_design_model_file_of_the_other_axis_is_refused(tmp_path):
    """Audit helper-80, L2 (rest): the node loaded a model file for either axis without
    comparing its axis label: an identified EL model given as design_model_file_az was
    designed on without a word. A file without a label is taken for either axis."""
    from antenna_pointing.core.model_prep import load_design_model, save_design_model
    el = mp.design_model_34m("el")
    path = save_design_model(el, tmp_path / "el.npz")
    assert load_design_model(path, "el").axis == "el"
    with pytest.raises(ValueError, match="EL axis' design model"):
        load_design_model(path, "az")
    import dataclasses
    bare = save_design_model(dataclasses.replace(el, axis=""), tmp_path / "bare.npz")
    assert load_design_model(bare, "az").axis == ""


def test_one_design_model_file_for_both_axes_is_taken(tmp_path):
    """Review helper-83: the axis-label check stopped the node when one identified model was
    given for both axes (identify always labels it). The same file for both is meant: taken."""
    from antenna_pointing.core import switching
    p = mp.save_design_model(mp.design_model_34m("el", 0.02), tmp_path / "el.npz")
    models, _ = switching.design_in_worker("lqg", None, ("file", str(p), str(p)), 0.02,
                                           models_only=True)
    assert models["az"].axis == "el" and models["el"].axis == "el"
    import os                       # the same file by another path (review helper-84)
    models, _ = switching.design_in_worker("lqg", None, ("file", str(p), os.path.relpath(p)),
                                           0.02, models_only=True)
    assert models["az"].axis == "el"
    other = mp.save_design_model(mp.design_model_34m("az", 0.02), tmp_path / "az.npz")
    with pytest.raises(ValueError, match="given for AZ"):
        switching.design_in_worker("lqg", None, ("file", str(p), str(other)), 0.02,
                                   models_only=True)


def _gains_by_block(model, g):
    """LQG gains keyed by (modal block frequency, state in the block): equal under a reorder."""
    keys = ["pos"] + [f"{f:.9f}/{j}" for f, s in zip(model.mode_freqs_hz, model.mode_sizes)
                      for j in range(s)]
    out = {"ki": float(g.ki), "kp": float(g.kp)}
    for k, a, m in zip(keys, np.ravel(g.kx), np.ravel(g.M)):
        out["kx " + k], out["M " + k] = float(a), float(m)
    return out


@pytest.mark.parametrize("axis", ["az", "el"])
def test_builtin_lmt_model_puts_its_real_poles_after_the_modes(axis):
    """Audit helper-160, F4: modal_form sorts real poles and modes together by |lambda|, so the
    built-in lmt50m model began with its 0.18-Hz AZ / 0.26-Hz EL real pole and lqg_q_f[0]
    (the descriptor: the fundamental's, Fig. 8.17) weighted that pole; identified models had
    them after the modes (helper-135, M2). The built-in models follow the same rule: q_f[0] is
    the lowest flexible mode. The PL designs (core.lmt, params/lmt50m.yaml) keep their weight
    on the same block, now the 5th: the gains are the old ones, block for block."""
    import yaml
    from pathlib import Path
    from antenna_pointing.core import lmt, models
    from antenna_pointing.core.lqg import design_lqg, expand_mode_weights
    m = mp.design_model_builtin("lmt50m", axis, lmt.DT_S)
    sizes, freqs = list(m.mode_sizes), list(m.mode_freqs_hz)
    assert 1 in sizes and sizes.index(1) > sizes.index(2)
    assert sizes[0] == 2 and freqs[0] == min(f for s, f in zip(sizes, freqs) if s == 2)
    assert all(s == 1 for s in sizes[sizes.index(1):])              # the real poles last
    assert all(f < freqs[0] for s, f in zip(sizes, freqs) if s == 1)
    w = expand_mode_weights(m, [1.0])
    assert list(w[:2]) == [1.0, 1.0] and not w[2:].any()            # q_f[0]: the fundamental
    # the order modal_form gave (real poles first) and the weight as it was tuned on it
    old = mp.prepare_design_model(mp.siso_rate_to_encoder(models.lmt50m_velocity_loop(axis)),
                                  lmt.DT_S, 12, axis, real_poles_last=False)
    assert old.mode_sizes[0] == 1
    i_pole = freqs.index(old.mode_freqs_hz[0])
    ctl = yaml.safe_load((Path(__file__).resolve().parents[1] / "params" / "lmt50m.yaml")
                         .read_text())["/position_controller"]["ros__parameters"]
    for weights in (lmt.POSITION_LQG_WEIGHTS[("pl", axis)],
                    dict(q_i=ctl["lqg_q_i"], q_p=ctl["lqg_q_p"], q_f=ctl["lqg_q_f"])):
        q_f = list(weights["q_f"])
        assert q_f.index(1.0) == i_pole and sum(q_f) == 1.0
        now = _gains_by_block(m, design_lqg(m, **weights))
        was = _gains_by_block(old, design_lqg(old, **dict(weights, q_f=(1.0,))))
        assert now.keys() == was.keys()
        big = max(abs(v) for v in was.values())
        assert max(abs(now[k] - was[k]) for k in was) < 1e-8 * big
