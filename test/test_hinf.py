"""Tracking H-infinity (Ch. 9): gains, gamma, closed loop, interface."""
import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from antenna_pointing.core import hinf, lqg, model_prep as mp

INF = math.inf


@pytest.fixture(scope="module")
def model():
    return mp.design_model_34m("el")


@pytest.fixture(scope="module")
def gains(model):
    return hinf.design_hinf(model, q_i=300, q_p=1000, q_f=[5])


def test_gamma_bisection_and_riccati(model, gains):
    gi = gains.info
    assert gi["gamma"] == pytest.approx(1.5 * gi["gamma_min"], rel=1e-9)
    assert gi["rho_xy"] < gi["gamma"] ** 2                      # eq 9.7
    assert np.min(np.linalg.eigvalsh(gains.S)) > -1e-8          # X >= 0 (eq 9.5)
    assert np.min(np.linalg.eigvalsh(gains.P)) > -1e-8          # Y >= 0 (eq 9.6)
    # below gamma_min the conditions fail
    with pytest.raises(lqg.DesignError):
        hinf.design_hinf(model, q_i=300, q_p=1000, q_f=[5], gamma_max=0.5 * gi["gamma_min"])
    # the controller gain is the u-row of the indefinite DARE solution (scipy)
    aug = mp.augment_integral(model)
    B1 = np.vstack([[0.0], (np.array(gi["b1_scale"]) * model.B.ravel()).reshape(-1, 1)])
    Bt = np.hstack([B1, aug.B])
    Q = np.diag(np.concatenate([[300, 1000], lqg.expand_mode_weights(model, [5])]))
    Rt = np.diag([-gi["gamma"] ** 2, 1.0])
    X = solve_discrete_are(aug.A, Bt, Q, Rt)
    G = np.linalg.solve(Rt + Bt.T @ X @ Bt, Bt.T @ X @ aug.A)
    assert np.allclose(G[-1], gains.K, rtol=1e-6, atol=1e-9)


def test_large_gamma_tends_to_lqg(model):
    g = hinf.design_hinf(model, q_i=3, q_p=10, q_f=[5], gamma_factor=1e4, gamma_max=1e9)
    l = lqg.design_lqg(model, q_i=3, q_p=10, q_f=[5])
    assert np.allclose(g.K, l.K, rtol=1e-3)


def test_closed_loop_matches_controller(model, gains):
    ctl = hinf.HinfAxisController(0.02, model, gains=gains, rate_limit_deg_s=INF,
                                  accel_limit_deg_s2=INF, antiwindup=False)
    A, B, C = model.A, model.B.ravel(), model.C.ravel()
    n = 200
    r = np.where(np.arange(n) >= 3, 0.01, 0.0)
    d = np.where(np.arange(n) >= 80, 0.01, 0.0)
    x = np.zeros(model.nstates)
    ys = []
    for k in range(n):
        y = float(C @ x)
        u, _ = ctl.step(r[k], 0.0, y)
        ys.append(y)
        x = A @ x + B * (u + d[k])
    cl = hinf.hinf_closed_loop(gains)["full"]
    resp = ct.forced_response(cl, np.arange(n) * 0.02, np.vstack([r, d]))
    assert np.allclose(resp.y[0], ys, atol=1e-10)


def test_validate_and_swap(model, gains):
    ctl = hinf.HinfAxisController(0.02, model, gains=gains)
    assert "must be > 1" in ctl.validate({"gamma_factor": 0.5})
    assert ">= 0" in ctl.validate({"q_p": -2.0})
    assert ctl.validate({"q_i": 0.0}) is not None
    before = ctl.params()
    with pytest.raises(ValueError):
        ctl.set_params(q_p=float("nan"))
    assert ctl.params() == before
    ctl.swap_gains(hinf.design_hinf(model, q_i=100, q_p=300, q_f=[5]))
    u, st = ctl.step(0.0, 0.0, 0.0)
    assert math.isfinite(u)


def test_hinf_faster_than_lqg(model, gains):
    from antenna_pointing.core.metrics import bandwidth_hz
    l = lqg.design_lqg(model, q_i=10, q_p=30, q_f=[5])
    assert bandwidth_hz(hinf.hinf_closed_loop(gains)["ry"]) > bandwidth_hz(lqg.lqg_closed_loop(l)["ry"])


def test_gain_report_gives_both_axes_and_gamma():
    """/servo_state's gains of a model-based type: AZ kp/ki, EL el_kp/el_ki and the H-inf
    attenuation level gamma of each axis (core.switching.gain_report)."""
    from antenna_pointing.core.switching import ControllerBank, gain_report
    from antenna_pointing.nodes import position_controller as pc
    values = {s.name: s.default for s in pc.CONTROLLER_PARAMS + pc.NODE_PARAMS
              + pc.MODEL_BASED_PARAMS}
    bank = ControllerBank(0.02, values, lambda axis: mp.design_model_34m(axis, 0.02))
    new = dict(values, controller_type="hinf")
    reason, staged = bank.validate(new, {"controller_type": "hinf"})
    assert reason is None, reason
    bank.apply(new, {"controller_type": "hinf"}, staged)
    names, vals = gain_report(bank.axes["az"], bank.axes["el"])
    got = dict(zip(names, vals))
    az, el = bank.axes["az"].gains, bank.axes["el"].gains
    assert got["kp"] == pytest.approx(az.kp) and got["el_kp"] == pytest.approx(el.kp)
    assert got["ki"] == pytest.approx(az.ki) and got["el_ki"] == pytest.approx(el.ki)
    assert got["gamma"] == pytest.approx(az.info["gamma"])
    assert got["el_gamma"] == pytest.approx(el.info["gamma"])
    assert got["gamma"] > az.info["gamma_min"]
    # PI: the shared gains only
    pi_bank = ControllerBank(0.02, values, lambda axis: None)       # default type: pi
    names, _ = gain_report(pi_bank.axes["az"], pi_bank.axes["el"])
    assert "kp" in names and "el_kp" not in names and "gamma" not in names


def test_worst_case_term_of_eq_9_9(model):
    """The central controller's estimator carries the worst-case disturbance (eq 9.9,
    ``rho^-2 B1 B1^T S x_hat``; discrete: the w rows of the saddle-point gain of the DARE):
    its gains are those rows in the tracking form, it enters through B1, and the closed loop
    of eq 9.13-9.16 (and lmt.controller_ss) matches the stepped controller with it. With a
    large B1 (b1_gain 1000) it changes the response measurably; worst_case=False drops it."""
    from antenna_pointing.core import lmt
    g = hinf.design_hinf(model, b1_gain=1000.0)
    g0 = hinf.design_hinf(model, b1_gain=1000.0, worst_case=False)
    assert g.worst_case and not g0.worst_case and g0.weights["worst_case"] is False
    aug = mp.augment_integral(model)
    scale = np.array(g.info["b1_scale"])
    B1p = (scale * model.B.ravel()).reshape(-1, 1)
    Bt = np.hstack([np.vstack([[0.0], B1p]), aug.B])
    Q = np.diag(np.concatenate([[hinf.HINF_DEFAULT_WEIGHTS["q_i"],
                                 hinf.HINF_DEFAULT_WEIGHTS["q_p"]],
                                lqg.expand_mode_weights(model, hinf.HINF_DEFAULT_WEIGHTS["q_f"])]))
    Rt = np.diag([-g.info["gamma"] ** 2, 1.0])
    X = solve_discrete_are(aug.A, Bt, Q, Rt)
    G = np.linalg.solve(Rt + Bt.T @ X @ Bt, Bt.T @ X @ aug.A)
    assert np.allclose([g.wi, g.wp], G[0, :2], rtol=1e-6, atol=1e-12)
    assert np.allclose(g.wx[1:], G[0, 2:], rtol=1e-6, atol=1e-12) and g.wx[0] == 0.0
    assert np.allclose(g.bw, B1p.ravel())
    A, B, C = model.A, model.B.ravel(), model.C.ravel()
    n = 300
    r = np.where(np.arange(n) >= 3, 0.01, 0.0)
    d = np.where(np.arange(n) >= 120, 0.01, 0.0)

    def run(gains):
        ctl = hinf.HinfAxisController(0.02, model, gains=gains, rate_limit_deg_s=INF,
                                      accel_limit_deg_s2=INF, antiwindup=False)
        x = np.zeros(model.nstates)
        ys, us = [], []
        for k in range(n):
            y = float(C @ x)
            u, _ = ctl.step(r[k], 0.0, y)
            ys.append(y)
            us.append(u)
            x = A @ x + B * (u + d[k])
        return np.array(ys), np.array(us), ctl
    ys, us, ctl = run(g)
    ys0, _, _ = run(g0)
    t = np.arange(n) * 0.02
    resp = ct.forced_response(hinf.hinf_closed_loop(g)["full"], t, np.vstack([r, d]))
    assert np.allclose(resp.y[0], ys, atol=1e-10)
    assert np.max(np.abs(ys - ys0)) > 1e-6                 # the term acts
    k = lmt.controller_ss(ctl)                             # inputs [r, y] -> u (linear form)
    uk = ct.forced_response(k, t, np.vstack([r, ys])).y[0]
    assert np.allclose(uk, us, atol=1e-9)


def test_large_weights_widen_the_gamma_search_and_f_ref_stays_below_nyquist(model):
    """Audit (helper-54, low): hinf_w or hinf_b1_gain 1e9 (README maxima) put the noise floor
    above the hard-coded gamma_max 1e6 and were always refused; a gamma_factor of 1e6 was
    capped at 1e6, silently; f_ref_hz above Nyquist aliased (50.1 Hz at 50 Hz was the design
    of 0.1 Hz)."""
    from antenna_pointing.core.hinf import DesignError, design_hinf
    base = design_hinf(model)
    g = design_hinf(model, w=1e9)
    assert g.info['gamma_min'] > 1e6 and g.info['gamma'] == pytest.approx(
        1.5 * g.info['gamma_min'])
    g = design_hinf(model, gamma_factor=1e6)
    assert g.info['gamma'] == pytest.approx(1e6 * base.info['gamma_min'])
    with pytest.raises(DesignError, match='Nyquist'):
        design_hinf(model, f_ref_hz=50.1)
    assert design_hinf(model, f_ref_hz=24.4).info['gamma_min'] > 0


def test_gains_given_to_a_controller_are_checked():
    """Audit helper-77, M1: gains given to the constructor ran unchecked: EL gains in an AZ
    controller, 0.05-s gains at 0.02 s, LQG gains as an H-inf (whose weights it then
    reported); swap_gains refused the first two only."""
    m_el, m_az = mp.design_model_34m("el", 0.02), mp.design_model_34m("az", 0.02)
    g_el = hinf.design_hinf(m_el)
    cases = ((m_az, g_el, "another design model"),
             (m_el, hinf.design_hinf(mp.design_model_34m("el", 0.05)), "dt"),
             (m_el, lqg.design_lqg(m_el), "lqg design for a hinf"))
    for model, gains, why in cases:
        with pytest.raises(ValueError, match=why):
            hinf.HinfAxisController(0.02, m_el if model is m_el else model, gains=gains)
        c = hinf.HinfAxisController(0.02, model)
        with pytest.raises(ValueError, match=why):
            c.swap_gains(gains)
    with pytest.raises(ValueError, match="hinf design for a lqg"):
        lqg.LQGAxisController(0.02, m_el, gains=g_el)
    ok = hinf.HinfAxisController(0.02, m_el, gains=g_el)       # its own: taken, as before
    assert ok.gains is g_el


@pytest.mark.parametrize("gamma_max", [-1e6, 0.0, math.nan, math.inf, "1e6", True])
def test_gamma_max_is_checked(model, gamma_max):
    """Audit helper-77, L1: a negative gamma_max passed the gamma^2 conditions, skipped the
    bisection and reported gamma -1.5e6; a string was float()-ed."""
    with pytest.raises(lqg.DesignError, match="gamma_max"):
        hinf.design_hinf(model, gamma_max=gamma_max)


def test_scalar_mode_weights_are_refused_with_a_reason():
    """Audit helper-77, L4: q_f=5.0 raised a bare TypeError in the constructors."""
    for cls in (hinf.HinfAxisController, lqg.LQGAxisController):
        with pytest.raises(ValueError, match="q_f must be a list"):
            cls(0.02, q_f=5.0)
