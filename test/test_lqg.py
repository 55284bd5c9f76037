"""Tracking LQG (Ch. 8): gains, closed loop, interface, bumpless transfer."""
import math

import control as ct
import numpy as np
import pytest

from antenna_pointing.core import lqg, model_prep as mp
from antenna_pointing.core.controller import PIAxisController

INF = math.inf


@pytest.fixture(scope="module")
def model():
    return mp.design_model_34m("az")


def test_gains_equal_dlqr_dlqe(model):
    g = lqg.design_lqg(model, q_i=3, q_p=10, q_f=[5])
    aug = mp.augment_integral(model)
    qf = lqg.expand_mode_weights(model, [5])
    Q = np.diag(np.concatenate([[3, 10], qf]))
    K, _, _ = ct.dlqr(aug.A, aug.B, Q, 1.0)
    assert np.allclose(g.K, np.asarray(K).ravel())
    assert g.ki == pytest.approx(K[0, 0]) and g.kp == pytest.approx(K[0, 1])
    L, P, _ = ct.dlqe(model.A, np.eye(model.nstates), model.C,
                      np.diag(np.concatenate([[10], qf])), 1.0)
    assert np.allclose(g.L, np.asarray(L).ravel())
    assert np.allclose(model.A @ g.M, g.L)                       # current vs predictor form


def test_velocity_input_noise_v_u_equals_dlqe(model):
    """v_u adds a white velocity-input disturbance to the process noise: V + v_u B B^T (eq 8.1),
    the same estimator as python-control's dlqe with that covariance."""
    g = lqg.design_lqg(model, q_i=3, q_p=10, q_f=[5], v_u=1e6)
    qf = lqg.expand_mode_weights(model, [5])
    B = model.B.reshape(-1, 1)
    V = np.diag(np.concatenate([[10], qf])) + 1e6 * B @ B.T
    L, P, _ = ct.dlqe(model.A, np.eye(model.nstates), model.C, (V + V.T) / 2, 1.0)
    assert np.allclose(g.L, np.asarray(L).ravel(), rtol=1e-6, atol=1e-9)
    assert np.allclose(model.A @ g.M, g.L, rtol=1e-6, atol=1e-9)
    assert g.weights["v_u"] == 1e6
    # the regulator does not depend on the estimator's noise model
    assert np.allclose(g.K, lqg.design_lqg(model, q_i=3, q_p=10, q_f=[5]).K)
    assert np.allclose(lqg.design_lqg(model, v_u=0.0).L, lqg.design_lqg(model).L)


def test_v_u_changes_disturbance_rejection_not_tracking(model):
    """Separation: the estimator's noise model leaves the command response (r -> y) of the
    design loop unchanged and changes only the disturbance path (d -> y)."""
    t = np.arange(400) * 0.02
    g0, g1 = lqg.design_lqg(model), lqg.design_lqg(model, v_u=1e6)
    ry0 = ct.step_response(lqg.lqg_closed_loop(g0)["ry"], t).y.ravel()
    ry1 = ct.step_response(lqg.lqg_closed_loop(g1)["ry"], t).y.ravel()
    assert np.allclose(ry0, ry1, atol=1e-9)
    dy0 = ct.step_response(lqg.lqg_closed_loop(g0)["dy"], t).y.ravel()
    dy1 = ct.step_response(lqg.lqg_closed_loop(g1)["dy"], t).y.ravel()
    assert np.max(np.abs(dy0 - dy1)) > 1e-3 * np.max(np.abs(dy0))


def test_weights_over_many_decades_still_design(model):
    """slycot's Riccati solver refuses q_p = 1e9 with q_i = 10 (eigenvalue
    reordering); the design falls back to scipy's and returns its stabilizing gains."""
    g = lqg.design_lqg(model, q_i=10.0, q_p=1e9, q_f=[1.0])
    aug = mp.augment_integral(model)
    K, _, E = ct.dlqr(aug.A, aug.B, np.diag(np.concatenate([[10.0, 1e9],
                                                             lqg.expand_mode_weights(model, [1])])),
                      1.0, method="scipy")
    assert np.allclose(g.K, np.asarray(K).ravel()) and np.max(np.abs(E)) < 1.0


def test_v_u_rejected_with_reason(model):
    ctl = lqg.LQGAxisController(0.02, model)
    K = ctl.gains.K.copy()
    for bad, word in ((-1.0, ">= 0"), (float("nan"), "finite"), (float("inf"), "finite")):
        reason = ctl.validate({"v_u": bad})
        assert reason is not None and word in reason, (bad, reason)
        assert np.array_equal(ctl.gains.K, K) and ctl.params()["v_u"] == 0.0
    assert ctl.validate({"v_u": 1e6}) is None


def _sim_controller_on(plant_d, ctl, r, d):
    ctl.reset(0.0)
    x = np.zeros(plant_d.nstates)
    ys, us = [], []
    A, B, C = np.asarray(plant_d.A), np.asarray(plant_d.B).ravel(), np.asarray(plant_d.C).ravel()
    for k in range(len(r)):
        y = float(C @ x)
        u, _ = ctl.step(r[k], 0.0, y)
        ys.append(y)
        us.append(u)
        x = A @ x + B * (u + d[k])
    return np.array(ys), np.array(us)


@pytest.mark.parametrize("which", ["design", "full"])
def test_closed_loop_matches_simulation(model, which):
    ctl = lqg.LQGAxisController(0.02, model, rate_limit_deg_s=INF, accel_limit_deg_s2=INF,
                                antiwindup=False)
    if which == "design":
        plant = model.to_ss()
    else:
        from antenna_pointing.core.plant import VelocityLoopPlant
        plant = ct.sample_system(mp.siso_rate_to_encoder(VelocityLoopPlant().axis_models()["az"]),
                                 0.02, "zoh")
    n = 300
    r = np.where(np.arange(n) >= 5, 0.01, 0.0)
    d = np.where(np.arange(n) >= 100, 0.005, 0.0)
    ys, us = _sim_controller_on(plant, ctl, r, d)
    cl = lqg.lqg_closed_loop(ctl.gains, plant)["full"]
    resp = ct.forced_response(cl, np.arange(n) * 0.02, np.vstack([r, d]))
    assert np.allclose(resp.y[0], ys, atol=1e-10)
    assert np.allclose(resp.y[1], us, atol=1e-9)


def test_rejected_weights_leave_controller_untouched(model):
    ctl = lqg.LQGAxisController(0.02, model)
    before = ctl.params()
    K = ctl.gains.K.copy()
    for bad, word in (({"q_p": -1.0}, ">= 0"), ({"q_i": float("nan")}, "finite"),
                      ({"q_f": [1, 2, 3, 4, 5, 6, 7]}, "modes"), ({"r": 0.0}, "> 0"),
                      ({"q_p": 0.0, "q_f": []}, "stabiliz"), ({"bogus": 1}, "unknown")):
        reason = ctl.validate(bad)
        assert reason is not None and word in reason, (bad, reason)
        with pytest.raises(ValueError):
            ctl.set_params(**bad)
        assert ctl.params() == before and np.array_equal(ctl.gains.K, K)
    assert ctl.validate({"q_p": 12.0, "kaw": 1.0}) is None


def test_q_i_zero_gives_no_integral(model):
    g = lqg.design_lqg(model, q_i=0.0, q_p=4.0, q_f=[])
    assert g.ki == 0.0 and g.kp > 0


def _track(ctl, n, rate=0.1, y_func=None):
    """Closed loop around the design model, constant-rate command; returns us."""
    A, B = ctl.gains.A, ctl.gains.B
    x = np.zeros(ctl.gains.n)
    us = []
    for k in range(n):
        r = rate * k * 0.02
        y = float(x[0])
        u, _ = ctl.step(r, rate, y)
        us.append(u)
        x = A @ x + B * u
    return np.array(us), x


def test_swap_gains_bumpless(model):
    acc_tick = 0.4 * 0.02
    ref = lqg.LQGAxisController(0.02, model, rate_limit_deg_s=INF, accel_limit_deg_s2=INF)
    sw = lqg.LQGAxisController(0.02, model, rate_limit_deg_s=INF, accel_limit_deg_s2=INF)
    new = lqg.design_lqg(model, q_i=30, q_p=100, q_f=[5, 1])        # "worker thread" design
    A, B = ref.gains.A, ref.gains.B
    x = np.zeros(model.nstates)
    u_prev = None
    for k in range(600):
        r = 0.1 * k * 0.02
        y = float(x[0])
        if k == 400:
            sw.swap_gains(new)
        u, _ = sw.step(r, 0.1, y)
        if k == 400:
            assert abs(u - u_prev) <= acc_tick
        u_prev = u
        x = A @ x + B * u
    assert sw.gains is new


def test_set_params_bumpless_and_runtime(model):
    ctl = lqg.LQGAxisController(0.02, model, rate_limit_deg_s=INF, accel_limit_deg_s2=INF)
    A, B = ctl.gains.A, ctl.gains.B
    x = np.zeros(model.nstates)
    u_prev = 0.0
    for k in range(500):
        r = 0.05 * k * 0.02
        if k == 300:
            ctl.set_params(q_p=20.0, q_i=5.0)
        u, st = ctl.step(r, 0.05, float(x[0]))
        if k == 300:
            assert abs(u - u_prev) <= 0.4 * 0.02
        u_prev = u
        x = A @ x + B * u
    assert ctl.params()["q_p"] == 20.0 and isinstance(ctl.params()["q_f"], list)


@pytest.mark.parametrize('kind, e_max_mdeg', [('lqg', 0.005), ('hinf', 0.1)])
def test_bumpless_init_from_pi(kind, e_max_mdeg):
    """PI -> LQG / H-inf mid-ramp at 0.5 deg/s through switching.handover, as the node hands
    over, with no limits to hide a jump: the unlimited output goes on and the servo error
    stays small. The estimate was put at the last encoder reading while it is the prediction
    for the next tick: the first tick's innovation of u dt gave 0.76 mdeg (LQG) and 6.4 mdeg
    (H-inf, b1_gain 1000) of transient, first output jumps of 8e-3 deg/s (audit helper-77, H2;
    this test fed bumpless_init the next tick's encoder and bounded the jump by the
    acceleration limit, which held for any hand-over)."""
    from antenna_pointing.core import hinf
    from antenna_pointing.core.switching import handover
    dt, rate = 0.02, 0.5
    m = mp.design_model_34m("el", dt)
    A, B, C = m.A, m.B.ravel(), m.C.ravel()
    lim = dict(rate_limit_deg_s=INF, accel_limit_deg_s2=INF)
    ctl = PIAxisController(dt, kp=0.6, ki=0.06, feedforward=True, **lim)
    x, errs, jumps = np.zeros(m.nstates), [], []
    for k in range(4000):
        if k == 3000:
            new = (lqg.LQGAxisController(dt, m, feedforward=True, **lim) if kind == 'lqg'
                   else hinf.HinfAxisController(dt, m, feedforward=True, b1_gain=1000.0, **lim))
            u_last = ctl.last_output_deg_s
            handover(ctl, new)
            ctl = new
        y, r = float(C @ x), rate * k * dt
        u, st = ctl.step(r, rate, y)
        if k == 3000:
            jumps.append(st.velocity_command_unlimited_deg_s - u_last)
        if k >= 3000:
            errs.append(1000.0 * (r - y))
        x = A @ x + B * u
    assert abs(jumps[0]) < 1e-6, jumps
    assert max(map(abs, errs)) < e_max_mdeg, max(map(abs, errs))


def test_limits_cpp_and_state_fields(model):
    ctl = lqg.LQGAxisController(0.02, model, cpp=True, feedforward=True)
    u, st = ctl.step(1.0, 0.0, 0.0)
    assert abs(u) <= 0.4 * 0.02 + 1e-12
    assert st.cpp_gain > 0 and st.command_deg == 1.0


def test_hinf_el_axis_weights_of_its_own():
    """hinf_el_separate: the H-inf EL axis is designed with hinf_el_q_*, AZ with hinf_q_*."""
    from antenna_pointing.core import hinf
    from antenna_pointing.core.switching import ControllerBank, gain_report
    from antenna_pointing.nodes import position_controller as pc
    values = {s.name: s.default for s in pc.ALL_PARAMS}
    values.update(controller_type="hinf", hinf_el_separate=True, hinf_el_q_p=2000.0)
    models = {a: mp.design_model_34m(a, 0.02) for a in ("az", "el")}
    bank = ControllerBank(0.02, values, lambda axis: models[axis])
    w = dict(hinf.HINF_DEFAULT_WEIGHTS)
    assert np.allclose(bank.axes["az"].gains.K, hinf.design_hinf(models["az"], **w).K)
    assert np.allclose(bank.axes["el"].gains.K,
                       hinf.design_hinf(models["el"], **dict(w, q_p=2000.0)).K)
    got = dict(zip(*gain_report(bank.axes["az"], bank.axes["el"])))
    assert got["el_q_p"] == 2000.0 and got["q_p"] == w["q_p"]


def test_el_axis_weights_of_its_own():
    """lqg_el_separate: the EL axis is designed with lqg_el_q_i / _q_p / _q_f, AZ with lqg_q_*;
    /servo_state's gains then carry the EL weights too; a change of an EL weight at runtime
    (validate in the parameter thread, apply at a tick) redesigns EL and leaves AZ's gains."""
    from antenna_pointing.core.switching import ControllerBank, gain_report
    from antenna_pointing.nodes import position_controller as pc
    values = {s.name: s.default for s in pc.ALL_PARAMS}
    values.update(controller_type="lqg", lqg_el_separate=True, lqg_el_q_i=1.0,
                  lqg_el_q_p=30.0, lqg_el_q_f=[2.0])
    models = {a: mp.design_model_34m(a, 0.02) for a in ("az", "el")}
    bank = ControllerBank(0.02, values, lambda axis: models[axis])
    az, el = bank.axes["az"].gains, bank.axes["el"].gains
    ref_az = lqg.design_lqg(models["az"], q_i=3.0, q_p=10.0, q_f=(5.0,))
    ref_el = lqg.design_lqg(models["el"], q_i=1.0, q_p=30.0, q_f=(2.0,))
    assert np.allclose(az.K, ref_az.K) and np.allclose(el.K, ref_el.K)
    names, vals = gain_report(bank.axes["az"], bank.axes["el"])
    got = dict(zip(names, vals))
    assert got["q_p"] == 10.0 and got["el_q_p"] == 30.0 and got["el_q_f1"] == 2.0
    new = dict(values, lqg_el_q_p=50.0)
    reason, staged = bank.validate(new, {"lqg_el_q_p": 50.0})
    assert reason is None, reason
    bank.apply(new, {"lqg_el_q_p": 50.0}, staged)
    assert np.allclose(bank.axes["az"].gains.K, ref_az.K)
    assert np.allclose(bank.axes["el"].gains.K,
                       lqg.design_lqg(models["el"], q_i=1.0, q_p=50.0, q_f=(2.0,)).K)
    assert bank.axes["el"].params()["q_p"] == 50.0
    bad = dict(new, lqg_el_q_p=float("nan"))
    reason, _ = bank.validate(bad, {"lqg_el_q_p": float("nan")})
    assert reason and "q_p" in reason
    # off: EL takes the AZ weights again, and the report has no el_q_*
    same = dict(new, lqg_el_separate=False)
    reason, staged = bank.validate(same, {"lqg_el_separate": False})
    assert reason is None, reason
    bank.apply(same, {"lqg_el_separate": False}, staged)
    assert np.allclose(bank.axes["el"].gains.K,
                       lqg.design_lqg(models["el"], q_i=3.0, q_p=10.0, q_f=(5.0,)).K)
    assert "el_q_p" not in gain_report(bank.axes["az"], bank.axes["el"])[0]


@pytest.mark.parametrize("q_f, rate, limit_mdeg", [((50.0,), 0.1, 0.1), ((500.0,), 0.5, 0.1)])
def test_a_q_f_swap_on_a_ramp_is_bumpless_in_the_servo_error(model, q_f, rate, limit_mdeg):
    """A q_f change moves the estimator gain M (V = Q): the swap re-solved the integral against
    an innovation no tick sees and the servo error jumped (q_f 5 -> 50 at 0.1 deg/s: 6.3 mdeg,
    5 -> 500 at 0.5 deg/s: 126 mdeg; steady error 0.03 mdeg). Default limits."""
    ctl = lqg.LQGAxisController(0.02, model)
    new = lqg.design_lqg(model, q_f=q_f)
    A, B, C = model.A, model.B.ravel(), model.C.ravel()
    x = np.zeros(model.nstates)
    e = []
    for k in range(1500):
        r = rate * k * 0.02
        y = float(C @ x)
        if k == 700:
            ctl.swap_gains(new)
        u, _ = ctl.step(r, rate, y)
        x = A @ x + B * u
        e.append(r - y)
    e = 1000 * np.abs(np.array(e))
    before = np.max(e[650:700])                     # 0.03 / 0.54 mdeg, still settling at 0.5
    assert np.max(e[700:]) < before + limit_mdeg, (np.max(e[700:]), before)


def test_lqr_gains_do_not_depend_on_a_common_weight_scale(model):
    """K is invariant to scaling Q and R together. Through slycot unscaled, weights x1e6 moved
    k_i by 3.7 % and a flexible gain 2.3x (Riccati residual 1e-3, accepted)."""
    w = dict(q_i=1.0, q_p=1e-3, q_f=[1.0] * 6, r=1.0)
    base = lqg.design_lqg(model, **w)
    for s in (1e3, 1e6):
        g = lqg.design_lqg(model, **{k: (np.multiply(v, s).tolist() if isinstance(v, list)
                                          else v * s) for k, v in w.items()})
        assert g.ki == pytest.approx(base.ki, rel=1e-6)
        assert g.kp == pytest.approx(base.kp, rel=1e-6)
        np.testing.assert_allclose(g.kx, base.kx, rtol=1e-5, atol=1e-9 * np.max(np.abs(base.kx)))


def test_the_model_based_classes_check_the_antiwindup_loop(model):
    """Eq 11.8 (dt kaw k_i < 2) was checked only by the ROS ControllerBank: the classes took
    q_i = q_p = 1e4 (k_i 57.6, dt kaw k_i 2.3) and a saturated step ran the integral to 1e12
    in 2 s; validate(kaw=100) said yes and the step diverged in 22 ticks."""
    from antenna_pointing.core.hinf import HinfAxisController
    with pytest.raises(ValueError, match="anti-windup loop is unstable"):
        lqg.LQGAxisController(0.02, model, q_i=1e4, q_p=1e4)
    ok = lqg.LQGAxisController(0.02, model, q_i=1e4, q_p=1e4, antiwindup=False)
    assert ok.gains.ki > 50
    ctl = lqg.LQGAxisController(0.02, model)
    assert "anti-windup" in ctl.validate({"kaw": 100.0})
    assert "anti-windup" in ctl.validate({"q_i": 1e4, "q_p": 1e4})
    with pytest.raises(ValueError, match="anti-windup"):
        ctl.set_params(kaw=100.0)
    assert ctl.kaw != 100.0
    with pytest.raises(ValueError, match="anti-windup"):
        ctl.swap_gains(ok.gains)
    h = HinfAxisController(0.02, model)
    assert "anti-windup" in h.validate({"kaw": 1000.0})


def test_gains_given_at_construction_bring_their_weights(model):
    """params() reported the constructor's default weights, and a later q_f change redesigned
    from them (k_p 23.6 -> 3.6)."""
    g = lqg.design_lqg(model, q_i=30.0, q_p=1000.0)
    ctl = lqg.LQGAxisController(0.02, model, gains=g)
    assert ctl.params()["q_i"] == 30.0 and ctl.params()["q_p"] == 1000.0
    ctl.set_params(q_f=[6.0])
    assert ctl.gains.kp == pytest.approx(lqg.design_lqg(model, q_i=30.0, q_p=1000.0,
                                                        q_f=[6.0]).kp)


def test_swap_gains_refuses_gains_of_another_model(model):
    from antenna_pointing.core.model_prep import design_model_34m
    ctl = lqg.LQGAxisController(0.02, model)
    other = design_model_34m("el" if model.axis == "az" else "az")
    assert other.nstates == model.nstates
    with pytest.raises(ValueError, match="another design model"):
        ctl.swap_gains(lqg.design_lqg(other))
    ctl.swap_gains(lqg.design_lqg(model, q_p=20.0))


def test_the_spectral_radius_over_elevations_shows_the_one_elevation_design():
    """Designs are made and checked on the 45-deg model (README). On the elevation-dependent
    34-m AZ (Ch. 3.2.4) the default H-inf and a high-gain LQG exceed rho 1 above 75 deg EL;
    the Fig. 8.17b LQG stays below 1 everywhere (0.9942-0.9944). H-inf: 0.9978 at 45 deg,
    1.0010 at 75, 1.0027 at 90."""
    from antenna_pointing.core.hinf import design_hinf
    from antenna_pointing.core.model_prep import design_model_34m
    m = design_model_34m("az")
    book = lqg.spectral_radius_over_elevations(lqg.design_lqg(m, **lqg.BOOK_FIG8_17_WEIGHTS))
    assert max(book.values()) < 1.0
    high = lqg.spectral_radius_over_elevations(design_hinf(m), el_deg=[45.0, 80.0, 90.0])
    assert high[45.0] < 1.0 < high[80.0] and high[90.0] > 1.0, high
