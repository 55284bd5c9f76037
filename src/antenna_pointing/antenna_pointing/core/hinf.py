"""Tracking H-infinity position controller (book Ch. 9, eq 9.1-9.16), discrete time.

Generalized plant (eq 9.2) on the integral-augmented discrete design model
``x_o = [y_i, y, x_f]`` (:mod:`model_prep`, eq 6.4-6.7):

* control input ``u`` (velocity command), ``B2 = B_o``; measured output the encoder,
  ``C2 = C_o`` with unit measurement noise (``D21 = [0 1]``, ``B1 D21^T = 0``);
* disturbance input ``w``: the velocity-input disturbance (wind model 3, Ch. 5.2.4) acting like
  ``u``, scaled per mode by the wind-filter gain at the mode's natural frequency (Ch. 9.4):
  ``B1 = diag(s) B_o`` with ``s_i = |H(e^{j w_i dt})| / |H(e^{j w_0 dt})|`` where ``H`` is the
  Davenport filter (``core.wind`` if present, else the book's discrete Davenport filter,
  eq 5.17) and ``w_0`` the position-state reference frequency ``f_ref_hz`` (default 0.1 Hz);
  multiplied by ``b1_gain``;
* performance output ``z = [Q^{1/2} x_o; r^{1/2} u]`` with the modal weights of the LQG
  (``q_i, q_p, q_f``; eq 8.23-8.26), so ``C1^T D12 = 0`` (eq 9.3).

Gains (:func:`design_hinf`): the discrete counterparts of eq 9.5-9.12 solved with
``scipy.linalg.solve_discrete_are`` (indefinite weight ``diag(-gamma^2 I, r)``):

* controller Riccati (HCARE, eq 9.5): ``X = DARE(A_o, [B1 B2], Q, diag(-g^2 I, r))``; the
  controller gain is the ``u`` row of ``(R~ + B~^T X B~)^-1 B~^T X A_o`` (eq 9.11, ->
  ``control.dlqr`` as ``g -> inf``); requires ``X >= 0`` and ``g^2 I - B1^T X B1 > 0``;
* estimator Riccati (HFARE, eq 9.6) on the plant part ``(A_p, C2)``:
  ``Y = DARE(A_p^T, [C1p^T C2^T], B1p B1p^T, diag(-g^2 I, w))``; ``Y >= 0``;
* coupling (eq 9.7): ``rho(X_pp Y) < g^2``; estimator gain with ``S_o = (I - g^-2 Y X_pp)^-1``
  (eq 9.12): ``Z = S_o Y``, current-estimator gain ``M = Z C2^T (C2 Z C2^T + w)^-1``.

``gamma`` is found by bisection on these conditions (smallest feasible ``gamma_min``) and the
controller is built at ``gamma = gamma_factor * gamma_min`` (default 1.5).  The controller is
the observer-based tracking structure of Fig. 9.3 with the integral upgrade -- the same runtime
as the LQG (:class:`~antenna_pointing.core.lqg.ModelBasedAxisController`) -- and, as the
central controller of eq 9.9-9.10, the estimate of the worst-case disturbance
``rho^-2 B1 B1^T S x_hat`` in the estimator: discrete, ``w* = -G_w x_o`` with ``G_w`` the
``w`` rows of the saddle-point gain ``(R~ + B~^T X B~)^-1 B~^T X A_o``, in the tracking form of
the control law ``w_hat = wi e_i + wp e - wx xc``, entering as ``x_hat+ = ... + B1p w_hat``
(``LQGGains.bw, wi, wp, wx``). ``worst_case=False`` drops it (an observer of the plant alone;
the separation principle then holds). At the default weights ``gamma`` is large (~50-260 on
the 34-m), so the term is small: at ``b1_gain`` 1 it moves nothing measurable; with
``b1_gain`` 1000 it moves a 10-mdeg step response by ~0.12 mdeg and the disturbance peak of
``d -> y`` by -1.2 % (measured by the audit of 2026-12-23; this said 0.01 mdeg and 4 %).
``gamma`` is not a certified bound of the discrete loop: at small ``b1_gain`` gamma_min is the
measurement-noise floor ``sqrt(q_p w)``, and at ``gamma_factor`` near 1 the achieved
``||T_wz||_inf`` can exceed gamma by ~7 %; at the default 1.5 it stays below (34 < 47.5).

Closed loop (eq 9.13-9.16): :func:`hinf_closed_loop` (the same discrete equations as
:func:`antenna_pointing.core.lqg.observer_closed_loop`).
"""

from __future__ import annotations

import math
from typing import Sequence

import control as ct
import numpy as np
from scipy.linalg import solve_discrete_are

from .controller import DEFAULT_DT_S, _check_gain
from .lqg import (DesignError, LQGGains, ModelBasedAxisController, _check_design_model,
                  _spectral_radius, check_weights, expand_mode_weights, lqg_closed_loop,
                  weights_tuple)
from .model_prep import DesignModel, augment_integral

__all__ = ["design_hinf", "hinf_closed_loop", "HinfAxisController", "wind_mode_scaling",
           "davenport_filter_d", "HINF_DEFAULT_WEIGHTS"]

#: Default (high-gain) H-infinity weights of the Fig. 9.4 comparison (see scenarios_control).
HINF_DEFAULT_WEIGHTS = dict(q_i=300.0, q_p=1000.0, q_f=(5.0,))


def davenport_filter_d(dt_s: float = 0.02):
    """Discrete Davenport wind-gust filter.

    Uses ``antenna_pointing.core.wind.DavenportFilter(dt_s)`` (normalized) if present; otherwise the book's discrete filter for ``dt = 0.02 s``, eq 5.17
    ``Hd = (0.1584 z^3 - 0.3765 z^2 + 0.2716 z - 0.0534) /
    (z^4 - 2.9951 z^3 + 3.0893 z^2 - 1.1930 z + 0.0988)``; for another ``dt`` the continuous
    eq 5.16 discretized with ZOH.  Returns a python-control TransferFunction.
    """
    try:  # the wind helper's filter (core.wind.DavenportFilter, unit-std normalized)
        from . import wind  # type: ignore
        if hasattr(wind, "DavenportFilter"):
            return wind.DavenportFilter(dt_s).discrete_tf(normalized=True)
    except ImportError:
        pass
    if math.isclose(dt_s, 0.02, rel_tol=1e-9):
        return ct.tf([0.1584, -0.3765, 0.2716, -0.0534],
                     [1.0, -2.9951, 3.0893, -1.1930, 0.0988], 0.02)
    Hc = ct.tf([3.9021, 230.1426, -686.3151, 3.4197],
               [0.331, 38.2997, 224.7118, 22.7788, 0.3538])
    return ct.sample_system(Hc, dt_s, method="zoh")


#: the upper bound of the gamma search, and the widened one tried when it fails (when the
#: caller gives no ``gamma_max``)
GAMMA_MAX = 1e6
GAMMA_MAX_WIDE = 1e12


def wind_mode_scaling(model: DesignModel, f_ref_hz: float = 0.1) -> np.ndarray:
    """Per-state scale of ``B1`` (Ch. 9.4): wind-filter gain at each mode's natural frequency
    relative to its gain at ``f_ref_hz`` (used for the position state)."""
    H = davenport_filter_d(model.dt_s)
    dt = model.dt_s

    def mag(f_hz):
        return float(abs(H(np.exp(1j * 2 * math.pi * f_hz * dt))))

    if not 0.0 < f_ref_hz < 0.49 / dt:
        # (above Nyquist the filter aliases: 50.1 Hz at 50 Hz was the design of 0.1 Hz)
        raise ValueError(f"f_ref_hz must be in (0, {0.49 / dt:g}) Hz, below the Nyquist "
                         f"frequency of dt {dt:g} s (got {f_ref_hz:g})")
    ref = mag(f_ref_hz)
    freqs = model.mode_freqs_hz
    if freqs is None or model.mode_sizes is None or len(freqs) != len(model.mode_sizes):
        # (a model read from a file lost its frequencies, and the scale [1] broadcast over B1:
        # the Ch. 9.4 wind shaping silently dropped, gamma 488 -> 3973 at b1_gain 1000)
        raise ValueError("the H-inf wind scaling needs the design model's mode frequencies "
                         "(mode_freqs_hz, one per modal block)")
    s = [1.0]
    for size, f in zip(model.mode_sizes, freqs):
        f_eval = min(f, 0.49 / dt)
        s += [mag(f_eval) / ref] * size
    if len(s) != model.nstates:
        raise ValueError(f"wind scaling of {len(s)} states for a {model.nstates}-state model")
    return np.asarray(s)


def _hinf_conditions(A, B1, B2, Q, r, Ap, C1p, C2, B1p, w, gamma):
    """Solve the two Riccati equations at ``gamma``; return (ok, data dict)."""
    n = A.shape[0]
    nw = B1.shape[1]
    g2 = gamma * gamma
    Bt = np.hstack([B1, B2])
    Rt = np.diag(np.concatenate([np.full(nw, -g2), [r]]))
    try:
        X = solve_discrete_are(A, Bt, Q, Rt)
    except (np.linalg.LinAlgError, ValueError):
        return False, {}
    X = 0.5 * (X + X.T)
    if np.min(np.linalg.eigvalsh(X)) < -1e-8 * max(1.0, np.max(np.abs(X))):
        return False, {}
    if np.min(np.linalg.eigvalsh(g2 * np.eye(nw) - B1.T @ X @ B1)) <= 0:
        return False, {}
    G = np.linalg.solve(Rt + Bt.T @ X @ Bt, Bt.T @ X @ A)
    K = G[-1:, :]
    if _spectral_radius(A - B2 @ K) >= 1.0 - 1e-9:
        return False, {}
    nz = C1p.shape[0]
    Ct = np.vstack([C1p, C2])
    Rf = np.diag(np.concatenate([np.full(nz, -g2), [w]]))
    try:
        Y = solve_discrete_are(Ap.T, Ct.T, B1p @ B1p.T, Rf)
    except (np.linalg.LinAlgError, ValueError):
        return False, {}
    Y = 0.5 * (Y + Y.T)
    if np.min(np.linalg.eigvalsh(Y)) < -1e-8 * max(1.0, np.max(np.abs(Y))):
        return False, {}
    Xpp = X[1:, 1:]
    rho = float(np.max(np.abs(np.linalg.eigvals(Xpp @ Y))))
    if rho >= g2:
        return False, {}
    np_ = Ap.shape[0]
    So = np.linalg.inv(np.eye(np_) - Y @ Xpp / g2)
    Z = So @ Y
    M = Z @ C2.T / float((C2 @ Z @ C2.T)[0, 0] + w)
    Aest = Ap - Ap @ M @ C2
    if _spectral_radius(Aest) >= 1.0 - 1e-9:
        return False, {}
    return True, dict(X=X, Y=Y, K=K.ravel(), M=M.ravel(), rho_xy=rho, Gw=G[:nw, :].ravel())


def design_hinf(model: DesignModel, q_i: float = 300.0, q_p: float = 1000.0,
                q_f: Sequence[float] = (5.0,), r: float = 1.0, w: float = 1.0,
                b1_gain: float = 1.0, f_ref_hz: float = 0.1, gamma_factor: float = 1.5,
                gamma_max: float | None = None, tol: float = 1e-3,
                worst_case: bool = True) -> LQGGains:
    """Pure tracking H-infinity design (module doc); :class:`DesignError` if infeasible."""
    _check_design_model(model)
    reason = check_weights(q_i, q_p, q_f, r, w)
    for name, v in (("b1_gain", b1_gain), ("f_ref_hz", f_ref_hz)):
        reason = reason or _check_gain(name, v)
    if reason is None and not (b1_gain > 0 and f_ref_hz > 0):
        reason = f"b1_gain and f_ref_hz must be > 0 (got {b1_gain}, {f_ref_hz})"
    if reason is None and not (isinstance(gamma_factor, (int, float)) and
                               math.isfinite(gamma_factor) and gamma_factor > 1.0):
        reason = f"gamma_factor must be > 1 (got {gamma_factor!r})"
    if reason is None and not isinstance(worst_case, (bool, np.bool_)):
        reason = f"worst_case must be a bool (got {worst_case!r})"
    if reason is None and (isinstance(tol, (bool, np.bool_))
                           or not isinstance(tol, (int, float, np.floating))
                           or not math.isfinite(tol) or tol < 1e-9):
        reason = f"tol must be a number >= 1e-9 (got {tol!r}; 0 never ends the bisection)"
    if reason is None and q_i <= 0:
        reason = "q_i must be > 0 for the tracking H-infinity controller (integral upgrade)"
    if reason is None and gamma_max is not None and (
            isinstance(gamma_max, (bool, np.bool_))
            or not isinstance(gamma_max, (int, float, np.integer, np.floating))
            or not math.isfinite(gamma_max) or gamma_max <= 1e-6):
        # (a negative bound passed the gamma^2 checks and skipped the bisection: gamma
        # -1.5e6 reported; a string was float()-ed: audit helper-77, L1)
        reason = f"gamma_max must be a finite number > 1e-6, or None (got {gamma_max!r})"
    if reason:
        raise DesignError(reason)
    try:
        qf = expand_mode_weights(model, q_f)
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    aug = augment_integral(model)
    A, B2 = aug.A, aug.B
    try:
        scale = wind_mode_scaling(model, f_ref_hz) * b1_gain
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    B1p = (scale * model.B.ravel()).reshape(-1, 1)
    B1 = np.vstack([np.zeros((1, 1)), B1p])
    qvec = np.concatenate([[q_i, q_p], qf])
    Q = np.diag(qvec)
    C1p = np.diag(np.sqrt(qvec[1:]))
    C1p = C1p[np.any(C1p != 0, axis=1)]
    Ap, C2 = model.A, model.C

    def feas(g):
        return _hinf_conditions(A, B1, B2, Q, r, Ap, C1p, C2, B1p, w, g)

    widen = gamma_max is None         # (an explicit gamma_max is a hard bound)
    gamma_max = GAMMA_MAX if widen else float(gamma_max)
    ok, _ = feas(gamma_max)
    if not ok and widen:
        # large weights in the README ranges (hinf_w or hinf_b1_gain 1e6, q_p 1e9) put the
        # noise floor sqrt(q_p w) above 1e6 and were always refused (audit helper-54): the
        # search widens; the usual bound is kept first so that no existing design moves
        gamma_max = GAMMA_MAX_WIDE
        ok, _ = feas(gamma_max)
    if not ok:
        raise DesignError(f"no H-infinity controller with gamma <= {gamma_max:g} for these "
                          "weights (Riccati conditions eq 9.5-9.8 fail)")
    lo, hi = 0.0, gamma_max
    # geometric bisection on the feasibility boundary
    lo = 1e-6
    while hi / lo > 1.0 + tol:
        mid = math.sqrt(lo * hi)
        if feas(mid)[0]:
            hi = mid
        else:
            lo = mid
    gamma_min = hi
    # capped only at an explicit gamma_max (a hard bound); the search's own bound capped a
    # gamma_factor of 1e6 at 1e6, silently
    gamma = gamma_factor * gamma_min if widen else min(gamma_factor * gamma_min, gamma_max)
    ok, d = feas(gamma)
    if not ok:  # feasibility is not always monotone numerically; fall back to gamma_min
        gamma = gamma_min
        ok, d = feas(gamma)
        if not ok:
            raise DesignError("H-infinity design failed at the bisection result")
    K = d["K"]
    kx = np.concatenate([[0.0], K[2:]])
    L = Ap @ d["M"].reshape(-1, 1)
    weights = dict(q_i=float(q_i), q_p=float(q_p), q_f=tuple(float(x) for x in q_f), r=float(r),
                   w=float(w), b1_gain=float(b1_gain), f_ref_hz=float(f_ref_hz),
                   gamma_factor=float(gamma_factor), worst_case=bool(worst_case))
    # eq 9.9: the worst-case disturbance w* = -G_w x_o of the discrete game (the w rows of the
    # saddle-point gain), on the estimate in the tracking form of the control law
    Gw = d["Gw"]
    wc = dict(bw=B1p.ravel(), wi=float(Gw[0]), wp=float(Gw[1]),
              wx=np.concatenate([[0.0], Gw[2:]])) if worst_case else {}
    g = LQGGains(ki=float(K[0]), kp=float(K[1]), kx=kx, M=d["M"], A_est=Ap, A=Ap,
                 B=model.B.ravel(), C=model.C.ravel(), K=K, L=L.ravel(), S=d["X"], P=d["Y"],
                 dt_s=model.dt_s, weights=weights, kind="hinf",
                 info={"gamma_min": gamma_min, "gamma": gamma, "rho_xy": d["rho_xy"],
                       "b1_scale": scale.tolist()}, **wc)
    cl = hinf_closed_loop(g)["full"]
    rho = _spectral_radius(np.asarray(cl.A))
    if rho >= 1.0 - 1e-9:
        raise DesignError(f"H-infinity closed loop unstable (spectral radius {rho:.6f})")
    # achieved H-inf norm of w -> z on the design model (w at the velocity input, scaled)
    g.info["closed_loop_spectral_radius"] = rho
    return g


def hinf_closed_loop(gains: LQGGains, plant=None) -> dict[str, ct.StateSpace]:
    """Closed-loop systems of eq 9.13-9.16 (discrete): r -> y, d -> y, r -> u, d -> u
    (``d``: disturbance at the velocity input).  Same equations as the LQG closed loop."""
    return lqg_closed_loop(gains, plant)


class HinfAxisController(ModelBasedAxisController):
    """Tracking H-infinity axis controller (Ch. 9.2, Fig. 9.3) with CPP, anti-windup, limiters.

    Design parameters: ``q_i``, ``q_p``, ``q_f`` (list per mode), ``r``, ``w``, ``b1_gain``,
    ``f_ref_hz``, ``gamma_factor``, ``worst_case`` (see :func:`design_hinf`); runtime parameters
    as the LQG (:class:`~antenna_pointing.core.lqg.LQGAxisController`).  Same interface as
    :class:`~antenna_pointing.core.controller.PIAxisController`.
    """

    KIND = "hinf"
    DESIGN_PARAMS = ("q_i", "q_p", "q_f", "r", "w", "b1_gain", "f_ref_hz", "gamma_factor",
                     "worst_case")
    PARAMS = DESIGN_PARAMS + ModelBasedAxisController.RUNTIME_PARAMS

    def __init__(self, dt_s: float = DEFAULT_DT_S, design_model: DesignModel | None = None,
                 q_i: float = HINF_DEFAULT_WEIGHTS["q_i"], q_p: float = HINF_DEFAULT_WEIGHTS["q_p"],
                 q_f: Sequence[float] = HINF_DEFAULT_WEIGHTS["q_f"], r: float = 1.0,
                 w: float = 1.0, b1_gain: float = 1.0, f_ref_hz: float = 0.1,
                 gamma_factor: float = 1.5, worst_case: bool = True, kaw: float = 2.0,
                 feedforward: bool = False,
                 antiwindup: bool = True, cpp: bool = False, cpp_ko: float = 0.88,
                 cpp_kv: float = 5.0, cpp_beta: float = 20.0, cpp_accel_fraction: float = 0.9,
                 rate_limit_deg_s: float = 0.8, accel_limit_deg_s2: float = 0.4,
                 y0_deg: float = 0.0, gains: LQGGains | None = None):
        design = dict(q_i=q_i, q_p=q_p, q_f=weights_tuple(q_f), r=r, w=w, b1_gain=b1_gain,
                      f_ref_hz=f_ref_hz, gamma_factor=gamma_factor, worst_case=worst_case)
        runtime = dict(kaw=kaw, feedforward=feedforward, antiwindup=antiwindup, cpp=cpp,
                       cpp_ko=cpp_ko, cpp_kv=cpp_kv, cpp_beta=cpp_beta,
                       cpp_accel_fraction=cpp_accel_fraction, rate_limit_deg_s=rate_limit_deg_s,
                       accel_limit_deg_s2=accel_limit_deg_s2)
        self._pre_gains = gains
        self._init_runtime(dt_s, design_model, design, runtime, y0_deg)

    def _design(self, p: dict) -> LQGGains:
        if getattr(self, "_pre_gains", None) is not None:   # (designed elsewhere)
            return self._given_gains(p)
        p = dict(p)
        if isinstance(p.get("q_f"), list):
            p["q_f"] = tuple(p["q_f"])
        return design_hinf(self.design_model, **p)
