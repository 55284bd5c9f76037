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
   that rms, deg/s), 0 <= t <= 100 s (analytic: the H2 norm of the discrete loop).  A
   SURROGATE of the book's item (the rms error in 24 km/h gusts, from the wind torque): an
   arbitrary scale, not comparable with the book's mdeg;
4. ``e_o``  overshoot (%) of the unit step response;
5. ``t_s``  settling time (s, 3 %) of the unit step response;
6. ``f_o``  bandwidth (Hz) -- the term is ``3 - f_o`` (maximize the bandwidth);
7. ``m_h``  max |T_ry(f)| for f >= 3.5 Hz;
8. ``m_dmax`` max |T_dy(f)| over f (disturbance -> encoder)
(7 and 8: a 600-point log grid, each of its top peaks refined by a scalar search).

Any term may be constrained instead of weighted: ``constraints={'t_s': 5.0}`` means
``t_s <= 5``, ``{'f_o': ('>=', 0.8)}`` means ``f_o >= 0.8``, ``{'t_s': [('>=', 1), ('<=', 5)]}``
both (handled with a capped quadratic penalty; the optimizer is ``scipy.optimize.minimize``
Nelder-Mead on the log of the weights, which stay in the node's parameter ranges,
:data:`NODE_PARAM_RANGES`).

:func:`write_lqg_params_yaml` writes the ROS parameters of ``/position_controller`` for the LQG
(names documented there).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Callable, Sequence

import control as ct
import numpy as np
from scipy.optimize import minimize

from .files import replace_atomically
from .lqg import DesignError, design_lqg, lqg_closed_loop
from .metrics import bandwidth_hz, overshoot_pct, ramp_steady_state_error, settling_time_s
from .model_prep import DesignModel

__all__ = ["TERMS", "performance_terms", "index_8_27", "fine_tune", "write_lqg_params_yaml",
           "NODE_PARAM_RANGES", "NODE_DESIGN_MODELS", "index_spec_reason", "constraint_list",
           "lqg_start_reason", "param_reason", "constraints_unmet", "SHARED_KEYS", "Q_MAX"]

TERMS = ("e_r", "e_dmax", "e_w", "e_o", "t_s", "f_o", "m_h", "m_dmax")
# audit helper-76, M2: a weight set with no design scored 1e6, less than a stable design that
# never settles (1e6 + ...) or misses a constraint by > 30 (1e3 (1 + viol)^2): Nelder-Mead was
# pulled toward failure.  Now: no design = inf, above every finite index; a non-finite term
# counts 1e9, a violation penalty is capped at 1e15.
_FAIL = math.inf
_NONFINITE_TERM = 1e9
_PENALTY_CAP = 1e15

#: ``[min, max]`` of the ``/position_controller`` parameters this module writes (the ParamSpec
#: ranges of ``nodes/position_controller.py``, MODEL_BASED_PARAMS / NODE_PARAMS), kept here
#: ROS-free (the node module imports rclpy); ``test_tune_cli`` asserts they equal the node's.
#: Audit helper-76, H1: ``tune lqg`` wrote ``lqg_v_u: 1e13`` and tuned ``q_p`` to 2.5e9, a file
#: the node refuses.
NODE_PARAM_RANGES = {
    "lqg_q_i": (0.0, 1e9), "lqg_q_p": (0.0, 1e9), "lqg_q_f": (0.0, 1e9),
    "lqg_el_q_i": (0.0, 1e9), "lqg_el_q_p": (0.0, 1e9), "lqg_el_q_f": (0.0, 1e9),
    "lqg_r": (1e-9, 1e9), "lqg_w": (1e-12, 1e9),
    "lqg_v_p": (0.0, 1e12), "lqg_v_f": (0.0, 1e12), "lqg_v_u": (0.0, 1e12),
    "servo_rate_hz": (1.0, 1000.0),
}
#: choices of the node's ``design_model`` parameter
NODE_DESIGN_MODELS = ("dsn34m", "lmt50m", "lmt50m_lqg", "rigid", "file")
#: the largest LQG state weight the node takes (``lqg_q_*``): the bound of :func:`fine_tune`
Q_MAX = NODE_PARAM_RANGES["lqg_q_p"][1]
_LIST_PARAMS = ("lqg_q_f", "lqg_el_q_f", "lqg_v_f")
#: the estimator / control weights both axes share (one value in the node)
SHARED_KEYS = ("lqg_r", "lqg_w", "lqg_v_equals_q", "lqg_v_u")


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and \
        not isinstance(x, (bool, np.bool_))


def param_reason(name: str, value) -> str | None:
    """Why ``value`` is not acceptable for the node parameter ``name`` of
    :data:`NODE_PARAM_RANGES` (None: it is, or ``name`` has no range here): a finite number in
    the range, for the ``*_q_f`` / ``lqg_v_f`` lists a non-empty list of them (an empty list is
    no parameter the node can type)."""
    if name not in NODE_PARAM_RANGES:
        return None
    lo, hi = NODE_PARAM_RANGES[name]
    if name in _LIST_PARAMS:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            return f"{name} must be a list of numbers (got {value!r})"
        vals = list(value)
        if not vals:
            return (f"{name} needs at least one value (an empty list is no parameter "
                    "position_controller can load; 0 for no weight)")
    else:
        vals = [value]
    for v in vals:
        if not _is_number(v) or not math.isfinite(v):
            return f"{name} must hold finite numbers (got {value!r})"
        if not lo <= v <= hi:
            return (f"{name} must be in [{lo:g}, {hi:g}] (the range of position_controller's "
                    f"parameter; got {value!r})")
    return None


def lqg_start_reason(q0: dict, n_modes: int | None = None) -> str | None:
    """Why the start weights ``q0`` of :func:`fine_tune` are not acceptable (None: they are):
    ``q_i``, ``q_p`` and each ``q_f`` (optional, per flexible mode) a finite number in
    ``[0, 1e9]`` (the node's range), at most ``n_modes`` entries of ``q_f``."""
    if not isinstance(q0, dict) or "q_i" not in q0 or "q_p" not in q0:
        return f"q0 must be a dict with q_i, q_p (and q_f) (got {q0!r})"
    unknown = set(q0) - {"q_i", "q_p", "q_f"}
    if unknown:
        return f"q0 has unknown keys {sorted(unknown)} (valid: q_i, q_p, q_f)"
    qf = q0.get("q_f", ())
    if isinstance(qf, (str, bytes)) or not hasattr(qf, "__iter__"):
        return f"q0['q_f'] must be a sequence of numbers (got {qf!r})"
    for k, v in (("q_i", q0["q_i"]), ("q_p", q0["q_p"])) + tuple(
            (f"q_f[{i}]", q) for i, q in enumerate(qf)):
        if not _is_number(v) or not (math.isfinite(v) and 0 <= v <= Q_MAX):
            return (f"start weight {k} must be a finite number in [0, {Q_MAX:g}] (the node's "
                    f"range; got {v!r})")
    if n_modes is not None and len(qf) > n_modes:
        return (f"q_f has {len(qf)} entries but the design model has {n_modes} flexible "
                f"mode(s): give at most {n_modes} (missing entries are 0)")
    return None


def performance_terms(gains, plant=None, t_end_s: float = 20.0,
                      wind_scale_deg_s: float = 1e-3) -> dict[str, float]:
    """The eight quantities of Ch. 8.4.3 (eq 8.27) for one controller (see the module doc;
    ``e_w`` is a surrogate of the book's item 3: a Davenport-shaped gust of
    ``wind_scale_deg_s`` rms at the velocity input, an arbitrary scale, not the mdeg in 24
    km/h gusts of the book)."""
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
    hi = f >= 3.5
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
        "m_h": _peak(cl["ry"], f[hi], mag_r[hi], dt) if np.any(hi) else 0.0,
        "m_dmax": _peak(cl["dy"], f, mag_d, dt),
    }


def constraint_list(c) -> list:
    """The constraints on one term as a list of ``(op, limit)``: ``limit`` (``<=``),
    ``(op, limit)``, or a list/tuple of those (a two-sided constraint,
    ``[('>=', 1.0), ('<=', 5.0)]``; audit helper-76, M3: one constraint per term only, the CLI
    kept the last of ``t_s<=5 t_s>=1``)."""
    if isinstance(c, list) or (isinstance(c, tuple) and c and all(isinstance(e, tuple)
                                                                   for e in c)):
        items = list(c)
    else:
        items = [c]
    return [(e if isinstance(e, tuple) and len(e) == 2 else ("<=", e)) for e in items]


def _peak(sys, f: np.ndarray, mag: np.ndarray, dt: float, n_peaks: int = 3) -> float:
    """max |sys(e^{j 2 pi f dt})| over ``f[0] <= f <= f[-1]``: the grid maximum, refined by a
    bounded scalar search between the neighbours of each of the ``n_peaks`` highest grid
    peaks (audit helper-76, L4: the 600-point grid alone read peaks up to 3 % low, EL m_dmax
    1.988 for 2.048)."""
    from scipy.optimize import minimize_scalar
    best = float(np.max(mag))
    if len(f) < 3:
        return best
    inner = np.flatnonzero((mag[1:-1] >= mag[:-2]) & (mag[1:-1] >= mag[2:])) + 1
    ends = [k for k in (0, len(f) - 1) if mag[k] == best]
    cand = sorted(list(inner) + ends, key=lambda k: -mag[k])[:n_peaks]

    def neg(x):
        return -abs(complex(np.asarray(sys(np.exp(2j * math.pi * x * dt))).ravel()[0]))
    for k in cand:
        lo, hi = f[max(k - 1, 0)], f[min(k + 1, len(f) - 1)]
        r = minimize_scalar(neg, bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-9 * hi})
        if math.isfinite(r.fun):
            best = max(best, -float(r.fun))
    return best


def index_spec_reason(weights: dict, constraints: dict | None = None) -> str | None:
    """Why eq 8.27 weights / constraints are not acceptable (None: they are): terms of
    :data:`TERMS`, weights finite and >= 0, constraints per term (:func:`constraint_list`)
    ``limit`` (``<=``), ``(op, limit)`` or a list of those, with ``op`` ``'<='`` or ``'>='``
    (any other op was read as ``'>='``: ``('<', 5)`` inverted the constraint, silently), a
    finite limit, and a lower bound not above an upper one."""
    if not isinstance(weights, dict) or not isinstance(constraints or {}, dict):
        return (f"weights and constraints must be dicts keyed by term (got {weights!r}, "
                f"{constraints!r})")
    for k in list(weights) + list(constraints or {}):
        if k not in TERMS:
            return f"unknown eq 8.27 term {k!r} (valid: {', '.join(TERMS)})"
    for k, w in weights.items():
        if not _is_number(w) or not math.isfinite(w) or w < 0:
            return f"the weight of {k} must be a finite number >= 0 (got {w!r})"
    for k, c in (constraints or {}).items():
        cl = constraint_list(c)
        if not cl:
            return f"constraint on {k}: no (op, limit) given (got {c!r})"
        for op, lim in cl:
            if op not in ("<=", ">="):
                return f"constraint on {k}: the operator must be '<=' or '>=' (got {op!r})"
            if not _is_number(lim) or not math.isfinite(lim):
                return f"constraint on {k}: the limit must be a finite number (got {lim!r})"
        lows = [lim for op, lim in cl if op == ">="]
        highs = [lim for op, lim in cl if op == "<="]
        if lows and highs and max(lows) > min(highs):
            return (f"constraints on {k} cannot all hold: {k} >= {max(lows):g} and "
                    f"{k} <= {min(highs):g}")
    return None


def index_8_27(terms: dict, weights: dict, constraints: dict | None = None) -> float:
    """Eq 8.27 with the ``3 - f_o`` bandwidth term, plus penalties for violated constraints
    (ValueError for weights or constraints :func:`index_spec_reason` refuses).

    A violated constraint adds ``min(1e3 (1 + violation)^2, 1e15)``; a non-finite term counts
    1e9 (weighted) or the capped penalty (constrained).  :func:`fine_tune` scores a weight set
    with no design ``inf``, above any finite value here (audit helper-76, M2)."""
    reason = index_spec_reason(weights, constraints)
    if reason:
        raise ValueError(reason)
    val = 0.0
    for k in TERMS:
        wk = float(weights.get(k, 0.0))
        if wk:
            x = terms[k]
            x = 3.0 - x if k == "f_o" else x
            val += wk * (x if math.isfinite(x) else _NONFINITE_TERM)
    for k, c in (constraints or {}).items():
        x = terms[k]
        for op, lim in constraint_list(c):
            viol = (x - lim) if op == "<=" else (lim - x)
            if not math.isfinite(x):
                viol = _NONFINITE_TERM
            if viol > 0:
                val += min(1e3 * (1.0 + viol) ** 2, _PENALTY_CAP)
    return val


def constraints_unmet(terms: dict, constraints: dict | None) -> list[str]:
    """The constraints ``terms`` miss, as ``'t_s <= 5 (best 8.2)'`` (every bound of a term)."""
    out = []
    for k, c in (constraints or {}).items():
        x = terms.get(k, math.nan)
        for op, lim in constraint_list(c):
            if not (x >= lim if op == ">=" else x <= lim):
                out.append(f"{k} {op} {lim:g} (best {x:.4g})")
    return out


def fine_tune(model: DesignModel, q0: dict, index_weights: dict,
              constraints: dict | None = None, plant=None, maxiter: int = 60,
              progress: Callable[[int, dict, float, dict], None] | None = None,
              r: float = 1.0, v_u: float = 0.0, wind_scale_deg_s: float = 1e-3) -> dict:
    """Minimize eq 8.27 over the LQG weights starting from ``q0`` (``q_i``, ``q_p``, ``q_f``).

    Nelder-Mead on the log of the weights, from a simplex that doubles each weight in turn (a
    fixed x2 step; audit helper-76, M4: scipy's default moved each log by 5 % of its value, 0.025
    % for a start of 1 and x0.5 for 1e-6).  A weight that starts at 0 is held at exactly 0 and
    not tuned (``q_i = 0``, the integral weight of eq 8.24: the design without integral action;
    ``q_f = 0``: no weight on that mode, eq 8.25; it was replaced by 1e-6 and tuned).  The weights are kept at most 1e9, the
    node's ``lqg_q_*`` range (audit helper-76, H1: a start of 9e8 evaluated and returned 2.5e9).
    ``r`` and the estimator's velocity-input noise ``v_u`` (:func:`design_lqg`) are held fixed;
    ``wind_scale_deg_s`` sets the (surrogate) gust of ``e_w`` (:func:`performance_terms`).

    ValueError (audit helper-76, L6: NaN / negative starts, too many ``q_f``, ``maxiter`` 0 ran
    or returned ``inf``) for start weights :func:`lqg_start_reason` refuses, ``r`` / ``v_u``
    outside the node's ``lqg_r`` / ``lqg_v_u`` range, a ``maxiter`` that is not an integer >= 1,
    a ``wind_scale_deg_s`` that is not finite and > 0, and index weights or constraints
    :func:`index_spec_reason` refuses.

    ``progress(iteration, weights, index, terms)`` is called after every evaluation that
    improved the best index.  Returns ``{'weights', 'index', 'terms', 'evaluations'}``
    (``index`` inf and ``terms`` empty when no evaluated weight set gave a design).
    """
    reason = index_spec_reason(index_weights, constraints)
    if not reason:
        n_modes = len(model.mode_sizes) if getattr(model, "mode_sizes", None) is not None \
            else None
        reason = (lqg_start_reason(q0, n_modes) or param_reason("lqg_r", r)
                  or param_reason("lqg_v_u", v_u))
    if not reason and (isinstance(maxiter, (bool, np.bool_))
                       or not isinstance(maxiter, (int, np.integer)) or maxiter < 1):
        reason = f"maxiter must be an integer >= 1 (got {maxiter!r})"
    if not reason and not (_is_number(wind_scale_deg_s) and math.isfinite(wind_scale_deg_s)
                           and wind_scale_deg_s > 0):
        reason = f"wind_scale_deg_s must be a finite number > 0 (got {wind_scale_deg_s!r})"
    if reason:
        raise ValueError(reason)
    start = [float(q0["q_i"]), float(q0["q_p"]), *(float(q) for q in q0.get("q_f", ()))]
    free = [k for k, v in enumerate(start) if v > 0]          # the weights tuned
    log_max = math.log(Q_MAX)

    def unpack(x):
        v = list(start)
        for j, k in enumerate(free):
            v[k] = Q_MAX if x[j] >= log_max else min(math.exp(float(x[j])), Q_MAX)
        return dict(q_i=v[0], q_p=v[1], q_f=tuple(v[2:]))

    x0 = np.log([start[k] for k in free])
    best = {"index": math.inf, "weights": dict(q_i=start[0], q_p=start[1],
                                               q_f=tuple(start[2:])), "terms": {}}
    count = [0]

    def fun(x):
        count[0] += 1
        w = unpack(x)
        try:
            g = design_lqg(model, **w, r=r, v_u=v_u)
            terms = performance_terms(g, plant, wind_scale_deg_s=wind_scale_deg_s)
        except (DesignError, ValueError, np.linalg.LinAlgError):
            return _FAIL
        val = index_8_27(terms, index_weights, constraints)
        if val < best["index"]:
            best.update(index=val, weights=w, terms=terms)
            if progress is not None:
                progress(count[0], dict(w), val, dict(terms))
        return val

    if not free:            # every weight held at 0: nothing to tune, the start evaluated
        fun(x0)
    else:
        simplex = np.vstack([x0, x0 + math.log(2.0) * np.eye(len(free))])
        with np.errstate(invalid="ignore"):     # (inf - inf in scipy's fatol test)
            minimize(fun, x0, method="Nelder-Mead",
                     options={"maxfev": int(maxiter), "xatol": 1e-3, "fatol": 1e-6,
                              "initial_simplex": simplex})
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


_YAML_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _yaml_value(key: str, v) -> str:
    """An ``extra`` value as YAML: bool ``true``/``false``, a number of a double parameter (or a
    float) as :func:`_yaml_double`, another int as it is, a string quoted, a list of numbers as
    a list of doubles; ValueError otherwise (audit helper-76, L1: written raw, ``1e-07`` became
    a YAML string and ``2`` an INTEGER)."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if _is_number(v):
        if not math.isfinite(v):
            raise ValueError(f"extra {key}: must be finite (got {v!r})")
        if isinstance(v, (int, np.integer)) and key not in NODE_PARAM_RANGES:
            return str(int(v))
        return _yaml_double(v)
    if isinstance(v, str):
        return json.dumps(v)            # a double-quoted YAML string
    if isinstance(v, (list, tuple)) and v and all(_is_number(x) and math.isfinite(x)
                                                   for x in v):
        return "[" + ", ".join(_yaml_double(x) for x in v) + "]"
    raise ValueError(f"extra {key}: a bool, a finite number, a string or a non-empty list of "
                     f"finite numbers is needed (got {v!r})")


def write_lqg_params_yaml(path, weights: dict, r: float = 1.0, w: float = 1.0,
                          axis: str | None = None, extra: dict | None = None,
                          v_u: float = 0.0, design_model: str | None = None,
                          servo_rate_hz: float | None = None,
                          comments: Sequence[str] = ()) -> Path:
    """Write a ROS params YAML for ``/position_controller`` (LQG, Ch. 8.4; weights of eq 8.26).

    Keys: ``controller_type: lqg``, ``lqg_q_i`` (integral weight), ``lqg_q_p``
    (position/servo-error weight), ``lqg_q_f`` (list, per flexible mode, ascending frequency),
    ``lqg_r`` (control weight), ``lqg_w`` (measurement-noise covariance),
    ``lqg_v_equals_q: true`` (Ch. 8.4.1), ``lqg_v_u`` (velocity-input process noise of the
    estimator, eq 8.1). ``axis='el'``: the weights of the EL axis alone, ``lqg_el_q_i``,
    ``lqg_el_q_p``, ``lqg_el_q_f`` with ``lqg_el_separate: true``; ``None`` or ``'az'``: the
    ``lqg_q_*`` (AZ, and EL too unless it has its own).  ``r``, ``w``, ``v_u`` (and
    ``lqg_v_equals_q``) are one value in the node for both axes: an EL file records them in its
    comment header only, they are written by the AZ file (audit helper-76, L7: an EL file loaded
    after an AZ one silently gave AZ the EL run's ``v_u``).
    ``design_model`` / ``servo_rate_hz``: the node parameters of the model the weights were tuned
    on, written when given (L7: the file did not say, and a node with ``design_model: lmt50m``
    applied them to another plant).  ``comments``: extra lines of the comment header.
    ``extra``: more parameters (formatted as :func:`_yaml_value`; a key already written is
    refused).

    ValueError, and nothing written (audit helper-76, L1 / H1), for a value outside the node's
    range (:data:`NODE_PARAM_RANGES`, :func:`param_reason`; NaN, inf, an empty ``q_f``), an
    unknown ``design_model``, a bad ``extra``.
    """
    if axis not in (None, "az", "el"):
        raise ValueError(f"axis must be None, 'az' or 'el' (got {axis!r})")
    if not isinstance(weights, dict) or not {"q_i", "q_p", "q_f"} <= set(weights):
        raise ValueError(f"weights must be a dict with q_i, q_p, q_f (got {weights!r})")
    pre = "lqg_el_" if axis == "el" else "lqg_"
    params = {f"{pre}q_i": weights["q_i"], f"{pre}q_p": weights["q_p"],
              f"{pre}q_f": weights["q_f"], "lqg_r": r, "lqg_w": w, "lqg_v_u": v_u}
    if servo_rate_hz is not None:
        params["servo_rate_hz"] = servo_rate_hz
    for k, v in params.items():
        reason = param_reason(k, v)
        if reason:
            raise ValueError(reason)
    if design_model is not None and design_model not in NODE_DESIGN_MODELS:
        raise ValueError(f"design_model must be one of {NODE_DESIGN_MODELS} (the node's "
                         f"choices; got {design_model!r})")
    f = _yaml_double
    lines = ["# LQG weights from core.tuning.fine_tune (Gawronski Ch. 8.4.3, eq 8.27)"]
    lines += [f"# {c}".replace("\n", " ") for c in comments]
    if axis == "el":
        lines += [f"# EL weights only; tuned with lqg_r {f(r)}, lqg_w {f(w)}, lqg_v_u {f(v_u)}, "
                  "lqg_v_equals_q true,", "# which the node shares between the axes: not "
                  "written here, the AZ file (or the node's defaults) must hold the same"]
    lines += ["/position_controller:", "  ros__parameters:", "    controller_type: lqg"]
    written = {"controller_type"}
    if design_model is not None:
        lines.append(f"    design_model: {design_model}")
        written.add("design_model")
    if servo_rate_hz is not None:
        lines.append(f"    servo_rate_hz: {f(servo_rate_hz)}")
        written.add("servo_rate_hz")
    if axis == "el":
        lines.append("    lqg_el_separate: true")
        written.add("lqg_el_separate")
    lines += [f"    {pre}q_i: {f(weights['q_i'])}",
              f"    {pre}q_p: {f(weights['q_p'])}",
              f"    {pre}q_f: [{', '.join(f(q) for q in weights['q_f'])}]"]
    written |= {f"{pre}q_i", f"{pre}q_p", f"{pre}q_f"}
    if axis != "el":
        lines += [f"    lqg_r: {f(r)}", f"    lqg_w: {f(w)}",
                  "    lqg_v_equals_q: true", f"    lqg_v_u: {f(v_u)}"]
        written |= set(SHARED_KEYS)
    for k, v in (extra or {}).items():
        if not isinstance(k, str) or not _YAML_KEY.match(k):
            raise ValueError(f"extra: {k!r} is not a parameter name")
        if k in written:
            raise ValueError(f"extra: {k} is written already (a YAML file with a duplicate "
                             "key)")
        reason = param_reason(k, v)
        if reason:
            raise ValueError(f"extra: {reason}")
        lines.append(f"    {k}: {_yaml_value(k, v)}")
        written.add(k)
    path = Path(path)
    # atomically, as a TLC table (core.files): written in place, a full disk or a kill during
    # the write left a truncated file where the good one had been, broken YAML or, worse, valid
    # YAML without some weights, which the node then took from its defaults (audit
    # helper-161, M3)
    with replace_atomically(path) as f:
        f.write("\n".join(lines) + "\n")
    return path
