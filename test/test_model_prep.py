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
    mc, _ = mp.position_first(mp.modal_form(red)[0])
    ac = mp.augment_integral(mc)
    assert ac.A[0, 0] == 0 and np.allclose(ac.A[0, 1:], mc.C)


def test_modal_reduction_keeps_rigid_and_ranks(full_az):
    m, _ = mp.modal_form(full_az)
    for norm in ("h2", "hinf", "hankel"):
        r = rd.modal_reduction(m, 3, norm)
        lam = np.linalg.eigvals(r.A)
        assert np.sum(np.abs(lam) < 1e-7) == 1
        assert len(r.mode_sizes) == 3
        n = rd.modal_norms(m)[norm]
        kept = rd.modal_norms(r)[norm]
        assert np.isclose(np.sort(kept)[::-1], np.sort(n)[::-1][:3]).all()
    n = rd.modal_norms(m)
    assert np.allclose(n["hinf"], 2 * n["hankel"])                  # eq 4.7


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
    p = tmp_path / "el30.npz"
    mp.save_design_model(mp.design_model_34m("el", 1 / 30), p)
    models, _ = switching.design_in_worker("lqg", None, ("file", str(p), str(p)), 0.02,
                                           models_only=True)
    assert models["el"].dt_s == 0.02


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
