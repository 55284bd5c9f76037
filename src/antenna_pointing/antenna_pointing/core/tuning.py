"""Fine tuning of the LQG weights (book Ch. 8.4.3, eq 8.27) with scipy.optimize.

Index (eq 8.27)::

    f = w1 e_r + w2 e_dmax + w3 e_w + w4 e_o + w5 t_s + w6 (3 - f_o) + w7 m_h + w8 m_dmax

with the eight terms of Ch. 8.4.3, evaluated on the discrete closed loop
(:func:`antenna_pointing.core.lqg.lqg_closed_loop`, optionally around a different evaluation
plant, e.g. the full-order model):

1. ``e_r``  steady-state servo error (mdeg) in a 0.1 deg/s velocity offset (ramp command);
2. ``e_dmax`` max |servo error| (deg) for a unit step disturbance at the velocity input;
3. ``e_w``  rms servo error (mdeg) in wind gusts: the Davenport filter (eq 5.17) driving the
   velocity input, scaled by ``wind_scale_deg_s`` (a Davenport-shaped velocity-input gust of
   that rms, deg/s), 0 <= t <= 100 s (analytic: the H2 norm of the discrete loop);
4. ``e_o``  overshoot (%) of the unit step response;
5. ``t_s``  settling time (s, 3 %) of the unit step response;
6. ``f_o``  bandwidth (Hz) -- the term is ``3 - f_o`` (maximize the bandwidth);
7. ``m_h``  max |T_ry(f)| for f >= 3.5 Hz;
8. ``m_dmax`` max |T_dy(f)| over f (disturbance -> encoder).

Any term may be constrained instead of weighted: ``constraints={'t_s': 5.0}`` means
``t_s <= 5``, ``{'f_o': ('>=', 0.8)}`` means ``f_o >= 0.8`` (handled with a quadratic penalty;
the optimizer is ``scipy.optimize.minimize`` Nelder-Mead on the log of the weights).

:func:`write_lqg_params_yaml` writes the ROS parameters of ``/position_controller`` for the LQG
(names documented there).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Sequence

import control as ct
import numpy as np
from scipy.optimize import minimize

from .lqg import DesignError, design_lqg, lqg_closed_loop
from .metrics import bandwidth_hz, overshoot_pct, ramp_steady_state_error, settling_time_s
from .model_prep import DesignModel

__all__ = ["TERMS", "performance_terms", "index_8_27", "fine_tune", "write_lqg_params_yaml"]

TERMS = ("e_r", "e_dmax", "e_w", "e_o", "t_s", "f_o", "m_h", "m_dmax")
_BIG = 1e6


def performance_terms(gains, plant=None, t_end_s: float = 20.0,
                      wind_scale_deg_s: float = 1e-3) -> dict[str, float]:
    """The eight quantities of Ch. 8.4.3 for one controller (see the module doc)."""
    cl = lqg_closed_loop(gains, plant)
    dt = gains.dt_s
    t = np.arange(0.0, t_end_s, dt)
    y = ct.forced_response(cl["ry"], t, np.ones_like(t)).y[0]
    ramp = 0.1 * t
    yr = ct.forced_response(cl["ry"], t, ramp).y[0]
    yd = ct.forced_response(cl["dy"], t, np.ones_like(t)).y[0]
    f = np.logspace(-3, math.log10(0.49 / dt), 600)
    z = np.exp(2j * math.pi * f * dt)
    mag_r = np.abs(cl["ry"](z))
    mag_d = np.abs(cl["dy"](z))
    from .hinf import davenport_filter_d
    H = davenport_filter_d(dt)
    try:
        sysw = ct.series(ct.ss(H), cl["dy"])
        # rms of the output to unit white noise through H, normalized to a unit-rms gust
        sH = float(np.sqrt(np.sum(ct.impulse_response(ct.ss(H), np.arange(0, 200, dt)).y ** 2)))
        sW = float(np.sqrt(np.sum(ct.impulse_response(sysw, np.arange(0, 100, dt)).y ** 2)))
        e_w = 1000.0 * wind_scale_deg_s * sW / sH
    except Exception:  # pragma: no cover
        e_w = math.inf
    return {
        # a magnitude, as the book's servo error (signed, a lead lowered the index)
        "e_r": 1000.0 * abs(ramp_steady_state_error(t, ramp, yr, t_from_s=t[-int(2.0 / dt)])),
        "e_dmax": float(np.max(np.abs(yd))),
        "e_w": e_w,
        "e_o": overshoot_pct(y, 1.0, initial=0.0),
        "t_s": settling_time_s(t, y, 1.0, initial=0.0),
        "f_o": bandwidth_hz(cl["ry"]),
        "m_h": float(np.max(mag_r[f >= 3.5])) if np.any(f >= 3.5) else 0.0,
        "m_dmax": float(np.max(mag_d)),
    }


def index_spec_reason(weights: dict, constraints: dict | None = None) -> str | None:
    """Why eq 8.27 weights / constraints are not acceptable (None: they are): terms of
    :data:`TERMS`, weights finite and >= 0, constraints ``limit`` (``<=``) or ``(op, limit)``
    with ``op`` ``'<='`` or ``'>='`` and a finite limit (any other op was read as ``'>='``:
    ``('<', 5)`` inverted the constraint, silently)."""
    for k in list(weights) + list(constraints or {}):
        if k not in TERMS:
            return f"unknown eq 8.27 term {k!r} (valid: {', '.join(TERMS)})"
    for k, w in weights.items():
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) \
                or w < 0:
            return f"the weight of {k} must be a finite number >= 0 (got {w!r})"
    for k, c in (constraints or {}).items():
        op, lim = (c if isinstance(c, tuple) and len(c) == 2 else ("<=", c))
        if op not in ("<=", ">="):
            return f"constraint on {k}: the operator must be '<=' or '>=' (got {op!r})"
        if isinstance(lim, bool) or not isinstance(lim, (int, float)) or not math.isfinite(lim):
            return f"constraint on {k}: the limit must be a finite number (got {lim!r})"
    return None


def index_8_27(terms: dict, weights: dict, constraints: dict | None = None) -> float:
    """Eq 8.27 with the ``3 - f_o`` bandwidth term, plus penalties for violated constraints
    (ValueError for weights or constraints :func:`index_spec_reason` refuses)."""
    reason = index_spec_reason(weights, constraints)
    if reason:
        raise ValueError(reason)
    val = 0.0
    for k in TERMS:
        wk = float(weights.get(k, 0.0))
        if wk:
            x = terms[k]
            x = 3.0 - x if k == "f_o" else x
            val += wk * (x if math.isfinite(x) else _BIG)
    for k, c in (constraints or {}).items():
        op, lim = (c if isinstance(c, tuple) else ("<=", c))
        x = terms[k]
        viol = (x - lim) if op == "<=" else (lim - x)
        if not math.isfinite(x):
            viol = _BIG
        if viol > 0:
            val += 1e3 * (1.0 + viol) ** 2
    return val


def fine_tune(model: DesignModel, q0: dict, index_weights: dict,
              constraints: dict | None = None, plant=None, maxiter: int = 60,
              progress: Callable[[int, dict, float, dict], None] | None = None,
              r: float = 1.0, v_u: float = 0.0) -> dict:
    """Minimize eq 8.27 over the LQG weights starting from ``q0`` (``q_i``, ``q_p``, ``q_f``).

    ``r`` and the estimator's velocity-input noise ``v_u`` (:func:`design_lqg`) are held fixed.

    ``progress(iteration, weights, index, terms)`` is called after every evaluation that
    improved the best index.  Returns ``{'weights', 'index', 'terms', 'evaluations'}``.
    """
    reason = index_spec_reason(index_weights, constraints)
    if reason:
        raise ValueError(reason)
    nf = len(q0.get("q_f", ()))

    def unpack(x):
        v = np.exp(x)
        return dict(q_i=float(v[0]), q_p=float(v[1]), q_f=tuple(float(q) for q in v[2:2 + nf]))

    x0 = np.log(np.maximum([q0["q_i"], q0["q_p"], *q0.get("q_f", ())], 1e-6))
    best = {"index": math.inf, "weights": unpack(x0), "terms": {}}
    count = [0]

    def fun(x):
        count[0] += 1
        w = unpack(x)
        try:
            g = design_lqg(model, **w, r=r, v_u=v_u)
            terms = performance_terms(g, plant)
        except (DesignError, ValueError, np.linalg.LinAlgError):
            return _BIG
        val = index_8_27(terms, index_weights, constraints)
        if val < best["index"]:
            best.update(index=val, weights=w, terms=terms)
            if progress is not None:
                progress(count[0], dict(w), val, dict(terms))
        return val

    minimize(fun, x0, method="Nelder-Mead", options={"maxfev": maxiter, "xatol": 1e-3,
                                                     "fatol": 1e-6})
    return {"weights": best["weights"], "index": best["index"], "terms": best["terms"],
            "evaluations": count[0]}


def _yaml_double(x) -> str:
    """A float as a YAML double with 6 significant digits that ROS reads as DOUBLE: always
    with a '.' (``3`` would be an INTEGER, which a double parameter refuses; ``1e+06`` is not a
    YAML 1.1 float), e.g. ``3.0``, ``12.3457``, ``1.0e+06``."""
    t = f"{float(x):.6g}"
    mant, _, exp = t.partition("e")
    if "." not in mant:
        mant += ".0"
    return mant + ("e" + exp if exp else "")


def write_lqg_params_yaml(path, weights: dict, r: float = 1.0, w: float = 1.0,
                          axis: str | None = None, extra: dict | None = None,
                          v_u: float = 0.0) -> Path:
    """Write a ROS params YAML for ``/position_controller`` (LQG).

    Keys: ``controller_type: lqg``, ``lqg_q_i`` (integral weight), ``lqg_q_p``
    (position/servo-error weight), ``lqg_q_f`` (list, per flexible mode, ascending frequency),
    ``lqg_r`` (control weight), ``lqg_w`` (measurement-noise covariance),
    ``lqg_v_equals_q: true`` (Ch. 8.4.1), ``lqg_v_u`` (velocity-input process noise of the
    estimator, eq 8.1). ``axis='el'``: the weights of the EL axis alone, ``lqg_el_q_i``,
    ``lqg_el_q_p``, ``lqg_el_q_f`` with ``lqg_el_separate: true`` (r, w and the estimator
    noise are shared by the axes); ``None`` or ``'az'``: the ``lqg_q_*`` (AZ, and EL too unless
    it has its own).
    """
    if axis not in (None, "az", "el"):
        raise ValueError(f"axis must be None, 'az' or 'el' (got {axis!r})")
    pre = "lqg_el_" if axis == "el" else "lqg_"
    f = _yaml_double
    lines = ["# LQG weights from core.tuning.fine_tune (Gawronski Ch. 8.4.3, eq 8.27)",
             "/position_controller:", "  ros__parameters:", "    controller_type: lqg"]
    if axis == "el":
        lines.append("    lqg_el_separate: true")
    lines += [f"    {pre}q_i: {f(weights['q_i'])}",
              f"    {pre}q_p: {f(weights['q_p'])}",
              f"    {pre}q_f: [{', '.join(f(q) for q in weights.get('q_f', ()))}]",
              f"    lqg_r: {f(r)}", f"    lqg_w: {f(w)}",
              "    lqg_v_equals_q: true", f"    lqg_v_u: {f(v_u)}"]
    for k, v in (extra or {}).items():
        lines.append(f"    {k}: {str(v).lower() if isinstance(v, bool) else v}")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
