"""Tracking LQG position controller (book Ch. 8.1, Fig. 8.3-8.4, eq 8.1-8.27), discrete time.

Design model: the discrete velocity loop at the servo period in the coordinates of Ch. 6.2
(:mod:`antenna_pointing.core.model_prep`): modal, position first, ``x_p = [y, x_f]``; augmented
with the integral of the position, ``x_o = [y_i, y, x_f]`` (eq 6.4-6.7, discrete integrator
``y_i[k+1] = y_i[k] + dt y[k]``).

Gains (:func:`design_lqg`, pure, may run in a worker thread):

* controller: ``K = [k_i, k_p, K_f] = control.dlqr(A_o, B_o, Q, R)`` with the diagonal modal
  weight ``Q = diag(q_i, q_p, q_f1, q_f1, q_f2, q_f2, ...)`` (eq 8.23-8.26: one weight per mode,
  applied to both states of the 2-state mode) and ``R = r``;
* estimator: ``L = control.dlqe(A_p, I, C_p, V, W)`` on the plant part ``(A_p, B_p, C_p)`` (the
  integral state is not estimated: the controller integrates the measured servo error,
  eq 8.12, 8.17), ``W = w`` (book: 1) and, with ``v_equals_q=True`` (Ch. 8.4.1, "Q = V"),
  ``V = diag(q_p, q_f...)`` -- the plant part of ``Q``; otherwise ``V = diag(v_p, v_f...)``.
  ``v_u > 0`` adds a white disturbance at the velocity input to the process noise,
  ``V + v_u B B^T`` (eq 8.1: ``v = B d``; the velocity-input disturbance of wind model 3,
  eq 5.39-5.40): the estimator then follows the flexible modes a disturbance excites, which
  ``V = Q`` with ``q_f = 0`` on a mode assumes never happens (passed to ``dlqe`` as
  ``G = [I, B]``, ``QN = diag(V, v_u)``, scaled together with ``W``).
  python-control's ``dlqe`` is the predictor gain ``L = A P C^T (C P C^T + W)^-1``; the
  controller uses the current (filtered) estimate with ``M = P C^T (C P C^T + W)^-1`` (same
  Riccati solution ``P``, ``L = A M``).

``q_i = 0`` designs without the integral (``k_i = 0``; the integral state is then neither fed
back nor weighted, Fig. 8.6 "integral gain zero").

Control law per tick (the tracking LQG of eq 8.15, Fig. 8.4b: PI part on the measured servo
error, flexible-mode part on the estimate)::

    rp, rp_rate = CPP(r)  if cpp else (r, r_rate)                  eq 11.1-11.7
    e   = rp - y                                                    servo error
    xc  = x_hat + M (y - C x_hat)                                   current estimate
    uo  = k_i e_i + k_p e - K_f xc_f  (+ rp_rate if feedforward)    eq 8.15
    u   = accel_limit(rate_limit(uo))                               Fig. 3.7
    e_i += dt (e - kaw (uo - u))   (anti-windup, eq 11.8)  else  dt e
    x_hat = A_p xc + B_p u                                          estimator (eq 8.13)

Closed loop (:func:`lqg_closed_loop`): the discrete analogue of eq 8.16-8.18 with states
``[e_i, x, x_hat]`` and inputs ``[r, d]`` (``d`` = disturbance at the velocity input), outputs
``[y, u]``; it matches :meth:`LQGAxisController.step` tick for tick (limits and CPP off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import control as ct
import numpy as np

from .controller import (CPP_KO_STALL, CPP_LINEAR_ONLY, AxisServoState, CommandPreprocessor,
                         DEFAULT_DT_S, PIAxisController, bad_inputs, brake_on_bad_inputs,
                         bumpless_target, cpp_switched_on, held_at_final_limit, note_offset,
                         solve_handover_integral, antiwindup_reason,
                         RateAccelLimiter, _check_bool, _check_gain, _check_limit, _is_real)
from .model_prep import DesignModel, augment_integral, design_model_34m

__all__ = ["LQGGains", "design_lqg", "expand_mode_weights", "LQGAxisController",
           "spectral_radius_over_elevations",
           "ModelBasedAxisController", "observer_closed_loop", "lqg_closed_loop",
           "DesignError", "BOOK_FIG8_17_WEIGHTS"]

#: The weights of the GUI tuning example, Fig. 8.17b / Ch. 8.4.2 step 4 (34-m AZ).
BOOK_FIG8_17_WEIGHTS = dict(q_i=3.0, q_p=10.0, q_f=(5.0,))

_STAB_MARGIN = 1e-9


class DesignError(ValueError):
    """The weights do not give a stabilizing controller/estimator (reason in the message)."""


def expand_mode_weights(model: DesignModel, q_f: Sequence[float]) -> np.ndarray:
    """Per-state weights of the flexible part from per-mode weights (eq 8.25-8.26).

    ``q_f[i]`` applies to both states of mode ``i`` (ascending frequency; real poles below
    the fundamental come last, after the modes, in identified and built-in models alike:
    :func:`~.model_prep.real_poles_after_modes`, audit helper-135 M2, helper-160 F4); missing
    entries are 0.  Raises ValueError if more weights than modes are given.
    """
    if model.mode_sizes is None:
        raise ValueError("design model has no modal structure (mode_sizes); use model_prep")
    q_f = list(q_f)
    if len(q_f) > len(model.mode_sizes):
        raise ValueError(f"{len(q_f)} flexible weights given but the model has "
                         f"{len(model.mode_sizes)} modes")
    q_f += [0.0] * (len(model.mode_sizes) - len(q_f))
    return np.concatenate([np.full(s, float(q)) for s, q in zip(model.mode_sizes, q_f)]
                          ) if q_f else np.zeros(0)


def _check_design_model(model: DesignModel) -> None:
    if not isinstance(model, DesignModel):
        raise TypeError(f"design_model must be a model_prep.DesignModel (got {type(model)})")
    if not model.is_discrete:
        raise ValueError("design model must be discrete (dt_s > 0)")
    if not model.position_first or abs(model.C[0, 0] - 1.0) > 1e-9 or \
            np.any(np.abs(model.C[0, 1:]) > 1e-9):
        raise ValueError("design model must have the position as its first state (eq 6.1-6.3)")
    if model.n_rigid != 1:
        raise ValueError("design model must have exactly one rigid-body state")


def _riccati(fn, *args):
    """``control.dlqr`` / ``control.dlqe`` with slycot, and with scipy's solver when slycot
    refuses (its eigenvalue reordering fails for weights spread over many decades, e.g.
    ``q_p = 1e9`` with ``q_i = 10``, where scipy still finds the stabilizing solution)."""
    try:
        return fn(*args)
    except Exception:  # noqa: BLE001  (slycot raises various types)
        return fn(*args, method="scipy")


def _dare_residual(A, B, Q, R, S) -> float:
    """Relative residual of the discrete Riccati equation A'SA - S - A'SB (R + B'SB)^-1 B'SA
    + Q = 0."""
    BS = B.T @ S
    res = A.T @ S @ A - S - (A.T @ S @ B) @ np.linalg.solve(R + BS @ B, BS @ A) + Q
    return float(np.linalg.norm(res) / max(np.linalg.norm(Q), np.linalg.norm(S), 1e-300))


def _dlqr(A, B, Q, R):
    """``control.dlqr`` on weights normalised by their largest entry (the gain is invariant
    to a common scale; slycot's solution is not: weights x1e6 moved k_i by 3.7 % and a
    flexible gain 2.3x, residual 1e-3), and scipy's solver when the residual stays above
    1e-9.  Returns ``(K, S, E)`` for the weights as given."""
    scale = float(max(np.max(np.abs(Q)), np.max(np.abs(R))))
    Qs, Rs = Q / scale, R / scale
    K, S, E = _riccati(ct.dlqr, A, B, Qs, Rs)
    res = _dare_residual(A, B, Qs, Rs, np.asarray(S))
    if res > 1e-9:
        K2, S2, E2 = ct.dlqr(A, B, Qs, Rs, method="scipy")
        if _dare_residual(A, B, Qs, Rs, np.asarray(S2)) < res:
            K, S, E = K2, S2, E2
    return K, np.asarray(S) * scale, E


def _spectral_radius(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0


@dataclass(frozen=True, eq=False)
class LQGGains:
    """Immutable gains of an observer-based tracking controller (LQG or H-infinity).

    ``ki, kp`` PI part, ``kx`` state-feedback row on the estimate ``xc`` (``kx[0] = 0``: the
    position part uses the measured error; ``kx[1:] = K_f``), ``M`` current-estimator gain,
    ``A_est`` estimator transition (``A_p`` for LQG), ``A, B, C`` the plant part of the design
    model, ``K`` the full regulator gain ``[k_i, k_p, K_f]``, ``L`` the predictor gain
    (``control.dlqe``), ``S`` / ``P`` the controller / estimator Riccati solutions,
    ``weights`` the design inputs, ``kind`` 'lqg' | 'hinf', ``info`` extra design data.

    ``bw, wi, wp, wx``: the estimate of the worst-case disturbance of the central H-infinity
    controller (eq 9.9: ``rho^-2 B1 B1^T S x_hat``), ``w_hat = wi e_i + wp e - wx xc`` entering
    the estimator through ``bw`` (``x_hat+ = A_est xc + B u + bw w_hat``); zero for the LQG.
    """

    ki: float
    kp: float
    kx: np.ndarray
    M: np.ndarray
    A_est: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    L: np.ndarray
    S: np.ndarray
    P: np.ndarray
    dt_s: float
    weights: dict
    kind: str = "lqg"
    info: dict = field(default_factory=dict)
    bw: np.ndarray | None = None
    wi: float = 0.0
    wp: float = 0.0
    wx: np.ndarray | None = None

    def __post_init__(self):
        n = np.asarray(self.A).shape[0]
        for name in ("bw", "wx"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(n))
        object.__setattr__(self, "wi", float(self.wi))
        object.__setattr__(self, "wp", float(self.wp))
        for name in ("kx", "M", "A_est", "A", "B", "C", "K", "L", "S", "P", "bw", "wx"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "weights", dict(self.weights))

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def worst_case(self) -> bool:
        """True when the estimator carries the worst-case disturbance term (eq 9.9)."""
        return bool(np.any(self.bw != 0.0))


def _weights_from(q_i, q_p, q_f, r, w, v_equals_q, v_p, v_f, v_u=0.0) -> dict:
    return dict(q_i=float(q_i), q_p=float(q_p), q_f=tuple(float(x) for x in q_f), r=float(r),
                w=float(w), v_equals_q=bool(v_equals_q),
                v_p=None if v_p is None else float(v_p),
                v_f=None if v_f is None else tuple(float(x) for x in v_f), v_u=float(v_u))


def check_weights(q_i, q_p, q_f, r=1.0, w=1.0, v_equals_q=True, v_p=None, v_f=None,
                  v_u=0.0) -> str | None:
    """Scalar checks of the LQG weights (finite, >= 0; r, w > 0)."""
    for name, v in (("q_i", q_i), ("q_p", q_p), ("r", r), ("w", w), ("v_u", v_u)):
        reason = _check_gain(name, v)
        if reason:
            return reason
    for name, v in (("r", r), ("w", w)):
        if v <= 0:
            return f"{name} must be > 0 (got {v!r})"
    if isinstance(q_f, (str, bytes)) or not hasattr(q_f, "__iter__"):
        return f"q_f must be a list of per-mode weights (got {q_f!r})"
    for i, v in enumerate(q_f):
        reason = _check_gain(f"q_f[{i}]", v)
        if reason:
            return reason
    reason = _check_bool("v_equals_q", v_equals_q)
    if reason:
        return reason
    if not v_equals_q:
        if v_p is None or v_f is None:
            return "v_p and v_f are required when v_equals_q is False"
        reason = _check_gain("v_p", v_p)
        if reason:
            return reason
        for i, v in enumerate(v_f):
            reason = _check_gain(f"v_f[{i}]", v)
            if reason:
                return reason
    return None


def design_lqg(model: DesignModel, q_i: float = 3.0, q_p: float = 10.0,
               q_f: Sequence[float] = (5.0,), r: float = 1.0, w: float = 1.0,
               v_equals_q: bool = True, v_p: float | None = None,
               v_f: Sequence[float] | None = None, v_u: float = 0.0) -> LQGGains:
    """Pure LQG design (no side effects; safe in a worker thread). See the module doc.

    Raises :class:`DesignError` (a ValueError) with the reason when the weights are invalid
    or give no stabilizing controller / estimator (e.g. ``q_p = 0`` and every ``q_f = 0`` with
    ``V = Q`` and ``v_u = 0``: no process noise reaches the rigid-body mode of the estimator;
    with ``q_f > 0`` it does, through the position-first coordinates).
    """
    _check_design_model(model)
    reason = check_weights(q_i, q_p, q_f, r, w, v_equals_q, v_p, v_f, v_u)
    if reason:
        raise DesignError(reason)
    try:
        qf = expand_mode_weights(model, q_f)
        vf = qf if v_equals_q else expand_mode_weights(model, v_f)
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    A, B, C = model.A, model.B, model.C
    n = A.shape[0]
    R = np.array([[float(r)]])
    try:
        if q_i > 0:
            aug = augment_integral(model)
            Q = np.diag(np.concatenate([[q_i, q_p], qf]))
            K, S, _ = _dlqr(aug.A, aug.B, Q, R)
            K = np.asarray(K).ravel()
            ki, kp, Kf = float(K[0]), float(K[1]), K[2:]
            Acl = aug.A - aug.B @ K.reshape(1, -1)
        else:
            Q = np.diag(np.concatenate([[q_p], qf]))
            K, S, _ = _dlqr(A, B, Q, R)
            K = np.concatenate([[0.0], np.asarray(K).ravel()])
            ki, kp, Kf = 0.0, float(K[1]), K[2:]
            Acl = A - B @ K[1:].reshape(1, -1)
    except Exception as exc:  # slycot / python-control raise various types
        raise DesignError(f"no stabilizing controller for these weights (dlqr: {exc})") from None
    if _spectral_radius(Acl) >= 1.0 - _STAB_MARGIN:
        raise DesignError("no stabilizing controller for these weights (closed-loop regulator "
                          f"spectral radius {_spectral_radius(Acl):.6f} >= 1)")
    # process noise: diag(V) on the states, v_u at the velocity input (G = [I, B]); QN and W
    # scaled by one factor (same gains, better conditioned Riccati equation)
    qn = np.concatenate([[q_p if v_equals_q else v_p], vf, [float(v_u)]])
    scale = max(1.0, float(np.max(qn)), float(w))
    G = np.hstack([np.eye(n), B.reshape(n, 1)])
    try:
        L, P, _ = _riccati(ct.dlqe, A, G, C, np.diag(qn / scale),
                           np.array([[float(w) / scale]]))
    except Exception as exc:
        raise DesignError(f"no stabilizing estimator for these weights (dlqe: {exc}); "
                          "the estimator needs some process noise on the rigid body: q_p, q_f or v_u > 0 "
                          "(V = Q, Ch. 8.4.1)") from None
    L = np.asarray(L).reshape(n, 1)
    P = np.asarray(P) * scale
    Wn = np.array([[float(w)]])
    M = P @ C.T / float((C @ P @ C.T + Wn)[0, 0])
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(L)) and np.all(np.isfinite(M))):
        raise DesignError("these weights give non-finite gains (ill-conditioned Riccati "
                          "equation); bring the weights closer to each other")
    if _spectral_radius(A - L @ C) >= 1.0 - _STAB_MARGIN:
        raise DesignError("no stabilizing estimator for these weights (estimator spectral "
                          f"radius {_spectral_radius(A - L @ C):.6f} >= 1); raise q_p / v_p")
    kx = np.concatenate([[0.0], Kf])
    g = LQGGains(ki=ki, kp=kp, kx=kx, M=M.ravel(), A_est=A, A=A, B=B.ravel(), C=C.ravel(),
                 K=K, L=L.ravel(), S=S, P=P, dt_s=model.dt_s,
                 weights=_weights_from(q_i, q_p, q_f, r, w, v_equals_q, v_p, v_f, v_u),
                 kind="lqg",
                 info={"regulator_spectral_radius": _spectral_radius(Acl),
                       "estimator_spectral_radius": _spectral_radius(A - L @ C)})
    Acl_full = np.asarray(observer_closed_loop(g, None).A)
    if ki == 0.0:  # the integral state is then decoupled (eigenvalue 1, not fed back)
        Acl_full = Acl_full[1:, 1:]
    rho = _spectral_radius(Acl_full)
    if rho >= 1.0 - _STAB_MARGIN:
        raise DesignError(f"closed loop with the design model is unstable (spectral radius "
                          f"{rho:.6f})")
    return g


# --------------------------------------------------------------------------------------------
# closed loop (eq 8.16-8.18, discrete)
# --------------------------------------------------------------------------------------------

def observer_closed_loop(gains: LQGGains, plant=None, outputs: str = "yu") -> ct.StateSpace:
    """Discrete closed loop of the observer-based tracking controller (eq 8.16-8.18 / 9.13-9.16).

    States ``[e_i, x_g, x_hat]`` (``x_g`` the plant state, ``x_hat`` the predicted estimate),
    inputs ``[r, d]`` (command deg; velocity-input disturbance deg/s, added to ``u`` at the
    plant input), outputs ``[y, u]`` (encoder deg, velocity command deg/s) or only ``[y]``
    with ``outputs='y'``.  ``plant``: discrete SISO system (velocity command -> encoder) with
    ``dt = gains.dt_s``; default the design model itself.  Limits, CPP and feedforward off.
    """
    if plant is None:
        Ag, Bg, Cg = gains.A, gains.B.reshape(-1, 1), gains.C.reshape(1, -1)
    else:
        p = ct.ss(plant)
        if not p.isdtime(strict=True) or not math.isclose(p.dt, gains.dt_s, rel_tol=1e-9):
            raise ValueError(f"plant must be discrete with dt = {gains.dt_s}")
        if p.ninputs != 1 or p.noutputs != 1 or np.any(np.asarray(p.D) != 0):
            raise ValueError("plant must be SISO and strictly proper")
        Ag, Bg, Cg = np.asarray(p.A), np.asarray(p.B), np.asarray(p.C)
    dt = gains.dt_s
    n = gains.n
    ng = Ag.shape[0]
    M = gains.M.reshape(n, 1)
    C = gains.C.reshape(1, n)
    B = gains.B.reshape(n, 1)
    kx = gains.kx.reshape(1, n)
    IMC = np.eye(n) - M @ C
    # u = ki ei + kp r - kp Cg xg - kx (I - M C) xh - kx M Cg xg
    Ku_e = np.array([[gains.ki]])
    Ku_g = -gains.kp * Cg - kx @ M @ Cg
    Ku_h = -kx @ IMC
    Ku_r = np.array([[gains.kp]])
    # worst-case disturbance estimate (H-inf, eq 9.9): w_hat = wi ei + wp (r - y) - wx xc
    bw = gains.bw.reshape(n, 1)
    wx = gains.wx.reshape(1, n)
    Kw_e = np.array([[gains.wi]])
    Kw_g = -gains.wp * Cg - wx @ M @ Cg
    Kw_h = -wx @ IMC
    A = np.block([
        [np.ones((1, 1)), -dt * Cg, np.zeros((1, n))],
        [Bg @ Ku_e, Ag + Bg @ Ku_g, Bg @ Ku_h],
        [B @ Ku_e + bw @ Kw_e, gains.A_est @ M @ Cg + B @ Ku_g + bw @ Kw_g,
         gains.A_est @ IMC + B @ Ku_h + bw @ Kw_h],
    ])
    Bm = np.block([
        [np.array([[dt]]), np.zeros((1, 1))],
        [Bg @ Ku_r, Bg],
        [B @ Ku_r + bw * gains.wp, np.zeros((n, 1))],
    ])
    Cy = np.hstack([np.zeros((1, 1)), Cg, np.zeros((1, n))])
    Cu = np.hstack([Ku_e, Ku_g, Ku_h])
    if outputs == "y":
        return ct.ss(A, Bm, Cy, np.zeros((1, 2)), dt)
    return ct.ss(A, Bm, np.vstack([Cy, Cu]), np.array([[0.0, 0.0], [gains.kp, 0.0]]), dt)


def lqg_closed_loop(gains: LQGGains, plant=None) -> dict[str, ct.StateSpace]:
    """Closed-loop SISO systems of eq 8.16-8.18 (discrete): ``{'ry': r -> y, 'dy': d -> y,
    'ru': r -> u, 'du': d -> u, 'full': the 2x2 system}`` (see :func:`observer_closed_loop`)."""
    full = observer_closed_loop(gains, plant)
    return {"full": full, "ry": full[0, 0], "dy": full[0, 1], "ru": full[1, 0],
            "du": full[1, 1]}


def spectral_radius_over_elevations(gains: LQGGains, axis: str = "az", el_deg=None,
                                    plant_config=None, cache: dict | None = None
                                    ) -> dict[float, float]:
    """Closed-loop spectral radius of ``gains`` (LQG or H-inf, designed on one model) on the
    full velocity loop at each elevation of ``el_deg`` (default 0-90 deg in 5-deg steps): the
    check the design itself does not make.  ``plant_config`` default: the 34-m with its
    elevation-dependent azimuth (Ch. 3.2.4, ``az_elevation_dependent``).  The default H-inf
    and a high-gain LQG (300 / 1000 / 5), designed at 45 deg, exceed 1 above 75 deg EL on AZ;
    the Fig. 8.17b LQG does not.  ``cache``: a dict that keeps the discretized loops (of one
    ``plant_config``) for later calls.  Returns ``{el_deg: rho}``."""
    from .model_prep import siso_rate_to_encoder
    from .plant import PlantConfig, VelocityLoopPlant
    cfg = plant_config if plant_config is not None else PlantConfig(az_elevation_dependent=True)
    els = np.arange(0.0, 90.1, 5.0) if el_deg is None else np.atleast_1d(el_deg)
    cache = {} if cache is None else cache
    plant = None
    out = {}
    for el in els:
        key = (axis, round(float(el), 6), gains.dt_s)
        if key not in cache:
            plant = plant or VelocityLoopPlant(cfg)
            g = siso_rate_to_encoder(plant.axis_models(float(el))[axis])
            cache[key] = ct.sample_system(g, gains.dt_s, method="zoh")
        cl = observer_closed_loop(gains, cache[key])
        out[float(el)] = _spectral_radius(np.asarray(cl.A))
    return out


# --------------------------------------------------------------------------------------------
# the axis controller
# --------------------------------------------------------------------------------------------

def weights_tuple(q):
    """Per-mode weights ``q`` as a tuple where they are a sequence; anything else as given,
    for the design's check to refuse with its reason (``tuple(5.0)`` raised a bare TypeError
    in the constructors: audit helper-77, L4)."""
    return tuple(q) if isinstance(q, (list, tuple, np.ndarray)) else q


class ModelBasedAxisController:
    """Common runtime of the observer-based controllers (LQG, H-infinity); see the module doc.

    Same interface as :class:`~antenna_pointing.core.controller.PIAxisController`:
    ``step(r_deg, r_rate_deg_s, y_deg) -> (u_deg_s, AxisServoState)``, ``reset(y_deg)``,
    ``validate(changes)``, ``set_params(**changes)`` (bumpless), ``params()``; plus
    :meth:`swap_gains` (install gains designed elsewhere, bumplessly) and :meth:`bumpless_init`
    (switch in from another controller mid-track).  Subclasses define ``DESIGN_PARAMS`` and
    ``_design(params) -> LQGGains``.
    """

    #: the design kind this controller runs (LQGGains.kind)
    KIND = ""

    DESIGN_PARAMS: tuple[str, ...] = ()
    RUNTIME_PARAMS = ("kaw", "feedforward", "antiwindup", "cpp", "cpp_ko", "cpp_kv", "cpp_beta",
                      "cpp_accel_fraction", "rate_limit_deg_s", "accel_limit_deg_s2")
    PARAMS: tuple[str, ...] = RUNTIME_PARAMS
    _BOOLS = ("feedforward", "antiwindup", "cpp")
    _LIMITS = ("rate_limit_deg_s", "accel_limit_deg_s2")

    def _init_runtime(self, dt_s, design_model, design_params: dict, runtime: dict,
                      y0_deg: float):
        if not _is_real(dt_s) or not math.isfinite(dt_s) or dt_s <= 0:
            raise ValueError(f"dt_s must be a finite number > 0 (got {dt_s!r})")
        self.dt_s = float(dt_s)
        if design_model is None:
            design_model = design_model_34m("az", self.dt_s)
        _check_design_model(design_model)
        if not math.isclose(design_model.dt_s, self.dt_s, rel_tol=1e-9):
            raise ValueError(f"design model dt {design_model.dt_s} != controller dt_s {dt_s}")
        self.design_model = design_model
        reason = self._validate_runtime(runtime)
        if reason:
            raise ValueError(reason)
        for k, v in runtime.items():
            setattr(self, k, v if k in self._BOOLS else float(v))
        self._design_params = dict(design_params)
        self.gains = self._design(self._design_params)  # raises DesignError if not stabilizing
        reason = self._antiwindup_reason(self.gains.ki, {})
        if reason:
            raise ValueError(reason)
        self.limiter = RateAccelLimiter(self.rate_limit_deg_s, self.accel_limit_deg_s2, self.dt_s)
        self.preprocessor = CommandPreprocessor(self.dt_s, **self._cpp_kwargs(self.params()))
        self._unpack()
        self.reset(y0_deg)

    def _antiwindup_reason(self, ki: float, runtime: dict) -> str | None:
        """Eq 11.8 for the designed k_i with the (changed) kaw / antiwindup: the classes were
        left to the ROS ControllerBank, and q_i = q_p = 1e4 (k_i 57.6) ran the integral to
        1e12 in 2 s of a saturated step."""
        return antiwindup_reason(self.dt_s, float(runtime.get("kaw", self.kaw)), ki,
                                 bool(runtime.get("antiwindup", self.antiwindup)))

    # -- subclass hooks -------------------------------------------------------------------
    def _design(self, p: dict) -> LQGGains:  # pragma: no cover - abstract
        raise NotImplementedError

    def _validate_design_scalars(self, p: dict) -> str | None:  # pragma: no cover
        return None

    # -- parameters -----------------------------------------------------------------------
    def params(self) -> dict:
        """Current parameter values (a copy; list-valued weights as lists)."""
        out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self._design_params.items()}
        for k in self.RUNTIME_PARAMS:
            out[k] = getattr(self, k)
        return out

    # the same CPP keywords as the PI (eq 11.7; acceleration at cpp_accel_fraction of the limit)
    _cpp_kwargs = staticmethod(PIAxisController._cpp_kwargs)

    def _validate_runtime(self, p: dict) -> str | None:
        for k, v in p.items():
            if k in self._BOOLS:
                reason = _check_bool(k, v)
            elif k in self._LIMITS:
                reason = _check_limit(k, v)
            elif k == "cpp_accel_fraction":
                reason = None if (_is_real(v) and math.isfinite(v) and 0.0 < v <= 1.0) else \
                    f"cpp_accel_fraction must be in (0, 1] (got {v!r})"
            elif k in self.RUNTIME_PARAMS:
                reason = _check_gain(k, v)
            else:
                reason = f"unknown parameter {k!r}"
            if reason:
                return reason
        if "cpp_ko" in p or "cpp_kv" in p:
            ko = p.get("cpp_ko", getattr(self, "cpp_ko", 0.88))
            kv = p.get("cpp_kv", getattr(self, "cpp_kv", 5.0))
            if ko <= 0:                   # (kv >= 0: then ko + kv > 0 too)
                return "cpp_ko " + CPP_KO_STALL
            if self.dt_s * (ko + kv) >= 2.0:
                return (f"dt*(cpp_ko + cpp_kv) must be < 2 {CPP_LINEAR_ONLY}; got "
                        f"{self.dt_s * (ko + kv):.4g}")
        return None

    def validate(self, changes: dict) -> str | None:
        """None if ``changes`` are acceptable, else the reason (unknown name, negative, NaN, or
        weights with no stabilizing controller/estimator).  Runs the design for weight changes
        (a few ms)."""
        for k in changes:
            if k not in self.PARAMS:
                return f"unknown parameter {k!r} (valid: {', '.join(self.PARAMS)})"
        runtime = {k: v for k, v in changes.items() if k in self.RUNTIME_PARAMS}
        reason = self._validate_runtime(runtime)
        if reason:
            return reason
        design = {k: v for k, v in changes.items() if k in self.DESIGN_PARAMS}
        ki = self.gains.ki
        if design:
            merged = dict(self._design_params)
            merged.update(design)
            reason = self._validate_design_scalars(merged)
            if reason:
                return reason
            try:
                ki = self._design(merged).ki
            except (DesignError, ValueError, TypeError) as exc:
                return str(exc)
        return self._antiwindup_reason(ki, runtime)

    def set_params(self, **changes) -> None:
        """Apply changes bumplessly (weights: redesign + :meth:`swap_gains`); ValueError and
        nothing changed if invalid."""
        for k in changes:
            if k not in self.PARAMS:
                raise ValueError(f"unknown parameter {k!r} (valid: {', '.join(self.PARAMS)})")
        runtime = {k: v for k, v in changes.items() if k in self.RUNTIME_PARAMS}
        reason = self._validate_runtime(runtime)
        if reason:
            raise ValueError(reason)
        design = {k: v for k, v in changes.items() if k in self.DESIGN_PARAMS}
        new_gains = None
        if design:
            merged = dict(self._design_params)
            merged.update(design)
            reason = self._validate_design_scalars(merged)
            if reason:
                raise ValueError(reason)
            new_gains = self._design(merged)  # raises DesignError (ValueError): state untouched
        reason = self._antiwindup_reason(self.gains.ki if new_gains is None else new_gains.ki,
                                         runtime)
        if reason:
            raise ValueError(reason)
        uo_before = self._uo_at_last_inputs()
        cpp_was_on = self.cpp
        for k, v in runtime.items():
            setattr(self, k, v if k in self._BOOLS else float(v))
        p = self.params()
        self.limiter.set_params(rate_limit_deg_s=p["rate_limit_deg_s"],
                                accel_limit_deg_s2=p["accel_limit_deg_s2"])
        self.preprocessor.set_params(**self._cpp_kwargs(p))
        if self.cpp and not cpp_was_on:
            cpp_switched_on(self)
        if new_gains is not None:
            self._design_params = merged
            self._install(new_gains, uo_before)
        elif any(k in runtime for k in ("feedforward", "cpp")):
            self._resolve_integral(uo_before)

    # -- gains ------------------------------------------------------------------------------
    def _unpack(self) -> None:
        g = self.gains
        self._ki, self._kp = g.ki, g.kp
        self._kx, self._M = np.array(g.kx), np.array(g.M)
        self._Aest, self._B = np.array(g.A_est), np.array(g.B)
        self._C0 = float(g.C[0])
        self._worst = g.worst_case
        self._bw, self._wi, self._wp, self._wx = np.array(g.bw), g.wi, g.wp, np.array(g.wx)

    def swap_gains(self, gains: LQGGains, design_params: dict | None = None,
                   runtime: dict | None = None) -> None:
        """Install gains computed off the control path (e.g. :func:`design_lqg` in a worker
        thread) bumplessly: the integral state is re-solved so that the unlimited output for
        the last inputs is unchanged (needs ``ki > 0``; with ``ki = 0`` the limiter bounds the
        transient).  The estimate is kept (same design model) or re-initialised at the last
        encoder reading at rest (different state dimension).  ``design_params``: the weights
        the gains were designed with (recorded for :meth:`params`). ``runtime``: the ``kaw``
        / ``antiwindup`` that go in with them (set by the caller next, as the ControllerBank
        does), for the eq 11.8 check: checked against the old kaw, a request that lowered
        kaw to suit the new k_i was refused after the EL axis had its gains (audit
        helper-96)."""
        if not isinstance(gains, LQGGains):
            raise TypeError(f"gains must be LQGGains (got {type(gains)})")
        reason = self._gains_reason(gains, self.gains.A if gains.n == self.gains.n else None)
        if reason:
            raise ValueError(reason)
        reason = self._antiwindup_reason(gains.ki, runtime or {})
        if reason:
            raise ValueError(reason)
        if design_params is not None:
            unknown = set(design_params) - set(self.DESIGN_PARAMS)
            if unknown:
                raise ValueError(f"unknown design parameters {sorted(unknown)}")
            self._design_params = {**self._design_params, **design_params}
        self._install(gains, self._uo_at_last_inputs())

    def _gains_reason(self, gains: LQGGains, A=None) -> str | None:
        """Why ``gains`` cannot run in this controller, else None: another kind of design
        (``KIND``), another servo period, or (``A``: the plant part they must have) another
        design model. Gains given to the constructor were not checked at all: EL gains ran
        in an AZ controller, 0.05-s gains at 0.02 s, LQG gains as an H-inf (audit helper-77,
        M1); a swap compared dt and the order only (EL gains into an AZ controller)."""
        if gains.kind != self.KIND:
            return f"gains of a {gains.kind} design for a {self.KIND} controller"
        if not math.isclose(gains.dt_s, self.dt_s, rel_tol=1e-9):
            return f"gains dt {gains.dt_s} != controller dt_s {self.dt_s}"
        if A is not None and (np.shape(gains.A) != np.shape(A)
                              or not np.allclose(gains.A, A, rtol=1e-8, atol=1e-12)):
            return "gains designed on another design model (A differs)"
        return None

    def _given_gains(self, p: dict) -> LQGGains:
        """The gains given to the constructor, checked (:meth:`_gains_reason` against the
        design model); the weights they were designed with become the controller's (it
        reported the defaults, and the next weight change redesigned from them: k_p 23.6 ->
        3.6)."""
        pre, self._pre_gains = self._pre_gains, None
        if not isinstance(pre, LQGGains):
            raise ValueError(f"gains must be LQGGains (got {type(pre).__name__})")
        reason = self._gains_reason(pre, self.design_model.A)
        if reason:
            raise ValueError(reason)
        p.update({k: v for k, v in pre.weights.items() if k in p})
        return pre

    def _install(self, gains: LQGGains, uo_before: float) -> None:
        same_dim = gains.n == self.gains.n
        self.gains = gains
        self._unpack()
        if not same_dim:
            self.x_hat = np.zeros(gains.n)
            self.x_hat[0] = self._last_y
        self._resolve_integral(uo_before)

    def _resolve_integral(self, uo_before: float) -> None:
        if self._ki > 0:
            after = self._uo_at_last_inputs()
            target = bumpless_target(self, uo_before, after)   # left alone while saturated
            if target is not None:
                self.ei += (target - after) / self._ki

    def _uo_at_last_inputs(self) -> float:
        """Unlimited output the controller would produce at the next tick for the last
        (r, r_rate, y), its estimate x_hat (already the prediction for that tick) taken at
        zero innovation.  With the innovation of the last reading against that prediction
        (about -rate dt, an innovation no tick sees) a gain swap that changed M (V = Q: every
        q_f change) re-solved the integral against it: q_f 5 -> 50 on a 0.1-deg/s ramp gave a
        6.3-mdeg transient, 5 -> 500 at 0.5 deg/s 126 mdeg (audit of 2026-12-23)."""
        if self.cpp:
            ref, ref_rate = self.preprocessor.rp_deg, self.preprocessor.u_deg_s
        else:
            ref, ref_rate = self._last_r, self._last_r_rate
        y = self._last_y
        uo = self._ki * self.ei + self._kp * (ref - y) - float(self._kx @ self.x_hat)
        if self.feedforward:
            uo += ref_rate
        return uo

    # -- state ------------------------------------------------------------------------------
    def reset(self, y_deg: float, r_deg: float | None = None) -> None:
        """Hold at encoder ``y_deg``: estimate at rest there, integral zero, limiter output
        zero, CPP at the command with zero error."""
        y = float(y_deg)
        r = y if r_deg is None else float(r_deg)
        self.ei = 0.0
        self.braked = False             # (a reset starts after any bad-input ticks)
        self.x_hat = np.zeros(self.gains.n)
        self.x_hat[0] = y
        self.limiter.reset(0.0)
        self.preprocessor.reset(r)
        self._last_r, self._last_r_rate, self._last_y = r, 0.0, y
        self._last_uo = self._last_u = 0.0

    def bumpless_init(self, y_deg: float, u_deg_s: float, r_deg: float,
                      r_rate_deg_s: float | None = None, cpp_state: tuple | None = None,
                      uo_held: float | None = None) -> None:
        """Take over mid-track from another controller (e.g. the PI) without a jump in ``u``.

        The estimate is put at the steady state of the design model for the constant
        velocity command ``u_deg_s`` at position ``y_deg`` (flexible part
        ``x_f = (I - A_f)^-1 B_f u``), the limiter output at ``u_deg_s``, the CPP at
        ``cpp_state`` ``(r_prev, rp, rate)`` (the outgoing controller's, default a profile
        from the antenna at ``u_deg_s``: :func:`core.switching.cpp_state_of`), and the
        integral is solved so that the unlimited output equals ``u_deg_s`` (needs
        ``ki > 0``).
        """
        y, u, r = float(y_deg), float(u_deg_s), float(r_deg)
        rate = u if r_rate_deg_s is None else float(r_rate_deg_s)
        self.braked = False             # (core.switching.handover carries a brake over)
        A, B = self.gains.A, self.gains.B
        n = self.gains.n
        xh = np.zeros(n)
        xh[0] = y
        Af, Bf = A[1:, 1:], B[1:]
        xh[1:] = np.linalg.solve(np.eye(n - 1) - Af, Bf * u)
        # x_hat is the prediction for the next tick, as step() leaves it (eq 8.13): the
        # estimate at y moved on one tick with u. Left at y, the first tick met an innovation
        # of u dt that M spread into the flexible states: 0.76 mdeg for the LQG and 6.4 mdeg
        # for an H-inf at b1_gain 1000 taking over at 0.5 deg/s (audit helper-77, H2). (The
        # H-inf worst-case term of the prediction is left out: it is zero at rest and small
        # in steady tracking.)
        self.x_hat = self._Aest @ xh + self._B * u
        self.limiter.reset(u)
        c = cpp_state or (r, y, u)
        self.preprocessor.restore(c)
        self._last_r, self._last_r_rate, self._last_y = r, rate, y
        self._last_uo = self._last_u = u
        # the output sent (held at a bound by the outgoing controller: left held)
        solve_handover_integral(self, u, self._ki, uo_held)

    @property
    def held_command_deg(self) -> float:
        return self._last_r

    @property
    def last_output_deg_s(self) -> float:
        return self._last_u

    def step(self, r_deg: float, r_rate_deg_s: float, y_deg: float,
             offset_deg: float | None = None) -> tuple[float, AxisServoState]:
        """One servo tick (module doc). Returns ``(u_deg_s, AxisServoState)``.
        ``offset_deg``: the pointing correction in ``r_deg``, not fed forward
        (:class:`~antenna_pointing.core.controller.CommandPreprocessor`)."""
        if bad_inputs(r_deg, r_rate_deg_s, y_deg, offset_deg):
            return brake_on_bad_inputs(self, r_deg, y_deg)
        if self.cpp:
            ref, ref_rate, cpp_limited, gain = self.preprocessor.step(r_deg,
                                                                      offset_deg=offset_deg)
        else:
            ref, ref_rate, cpp_limited, gain = r_deg, r_rate_deg_s, False, 0.0
        note_offset(self, offset_deg)
        e = ref - y_deg
        xh = self.x_hat
        xc = xh + self._M * (y_deg - self._C0 * xh[0])
        uo = self._ki * self.ei + self._kp * e - float(self._kx @ xc)
        if self.feedforward:
            uo += ref_rate
        u, rate_lim, acc_lim = self.limiter.step(uo, y_deg)
        if self._worst:   # H-inf central controller: worst-case disturbance estimate (eq 9.9)
            w_hat = self._wi * self.ei + self._wp * e - float(self._wx @ xc)
        if held_at_final_limit(self, e, r_deg, y_deg, uo):
            pass
        elif self.antiwindup:
            self.ei += self.dt_s * (e - self.kaw * (uo - u))          # eq 11.8
        else:
            self.ei += self.dt_s * e
        self.x_hat = self._Aest @ xc + self._B * u                      # eq 8.13
        if self._worst:
            self.x_hat = self.x_hat + self._bw * w_hat
        self._last_r, self._last_r_rate, self._last_y = r_deg, r_rate_deg_s, y_deg
        self._last_uo, self._last_u = uo, u
        self.braked = False             # (brake_on_bad_inputs)
        return u, AxisServoState(r_deg, ref, y_deg, 1000.0 * e, self.ei, u, uo, rate_lim,
                                 acc_lim, cpp_limited, gain)


class LQGAxisController(ModelBasedAxisController):
    """Tracking LQG axis controller (Ch. 8.1, Fig. 8.4) with CPP, anti-windup and limiters.

    Parameters (runtime-changeable via :meth:`set_params`; weights trigger a redesign):

    * weights: ``q_i`` (integral of the servo error), ``q_p`` (servo error / position),
      ``q_f`` (list, one weight per flexible mode of the design model in ascending frequency,
      slow real poles last, identified or built-in; missing = 0), ``r`` (control weight), ``w`` (measurement-noise covariance),
      ``v_equals_q`` (Ch. 8.4.1 "Q = V"; else ``v_p``, ``v_f`` give the process-noise
      covariance), ``v_u`` (velocity-input disturbance added to the process noise,
      ``V + v_u B B^T``, eq 8.1; 0 = the book's ``V = Q``);
    * runtime: ``kaw``, ``feedforward``, ``antiwindup``, ``cpp``, ``cpp_ko``, ``cpp_kv``,
      ``cpp_beta``, ``cpp_accel_fraction``, ``rate_limit_deg_s``, ``accel_limit_deg_s2`` (as in
      :class:`~antenna_pointing.core.controller.PIAxisController`).

    ``design_model``: discrete :class:`~antenna_pointing.core.model_prep.DesignModel` at
    ``dt_s`` (default :func:`~antenna_pointing.core.model_prep.design_model_34m` 'az').
    Defaults: the Fig. 8.17b weights ``q_i = 3, q_p = 10, q_f = [5]``.
    """

    KIND = "lqg"
    DESIGN_PARAMS = ("q_i", "q_p", "q_f", "r", "w", "v_equals_q", "v_p", "v_f", "v_u")
    PARAMS = DESIGN_PARAMS + ModelBasedAxisController.RUNTIME_PARAMS

    def __init__(self, dt_s: float = DEFAULT_DT_S, design_model: DesignModel | None = None,
                 q_i: float = 3.0, q_p: float = 10.0, q_f: Sequence[float] = (5.0,),
                 r: float = 1.0, w: float = 1.0, v_equals_q: bool = True,
                 v_p: float | None = None, v_f: Sequence[float] | None = None,
                 v_u: float = 0.0, kaw: float = 2.0, feedforward: bool = False,
                 antiwindup: bool = True,
                 cpp: bool = False, cpp_ko: float = 0.88, cpp_kv: float = 5.0,
                 cpp_beta: float = 20.0, cpp_accel_fraction: float = 0.9,
                 rate_limit_deg_s: float = 0.8, accel_limit_deg_s2: float = 0.4,
                 y0_deg: float = 0.0, gains: LQGGains | None = None):
        design = dict(q_i=q_i, q_p=q_p, q_f=weights_tuple(q_f), r=r, w=w,
                      v_equals_q=v_equals_q, v_p=v_p,
                      v_f=None if v_f is None else weights_tuple(v_f), v_u=v_u)
        runtime = dict(kaw=kaw, feedforward=feedforward, antiwindup=antiwindup, cpp=cpp,
                       cpp_ko=cpp_ko, cpp_kv=cpp_kv, cpp_beta=cpp_beta,
                       cpp_accel_fraction=cpp_accel_fraction, rate_limit_deg_s=rate_limit_deg_s,
                       accel_limit_deg_s2=accel_limit_deg_s2)
        self._pre_gains = gains
        self._init_runtime(dt_s, design_model, design, runtime, y0_deg)

    def _validate_design_scalars(self, p: dict) -> str | None:
        qf = p["q_f"]
        if isinstance(qf, (list, tuple)):
            p["q_f"] = tuple(qf)
        if isinstance(p.get("v_f"), list):
            p["v_f"] = tuple(p["v_f"])
        return check_weights(p["q_i"], p["q_p"], p["q_f"], p["r"], p["w"], p["v_equals_q"],
                             p["v_p"], p["v_f"], p.get("v_u", 0.0))

    def _design(self, p: dict) -> LQGGains:
        if getattr(self, "_pre_gains", None) is not None:   # (designed elsewhere)
            return self._given_gains(p)
        reason = self._validate_design_scalars(p)
        if reason:
            raise DesignError(reason)
        return design_lqg(self.design_model, **p)
