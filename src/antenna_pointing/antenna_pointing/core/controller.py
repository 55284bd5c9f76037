"""Position-loop controllers: PI + feedforward, command preprocessor, anti-windup, limiters.

References (W. Gawronski, *Modeling and Control of Antennas and Telescopes*, 2008):

* Fig. 3.7  -- the antenna control system: controller output ``uo`` passes a rate limiter and
  an acceleration limiter before it reaches the velocity loop as ``u``.
* eq 7.1    -- PI position controller ``K = kp + ki/s`` around the velocity loop ``G ~ 1/s``.
* eq 7.10   -- critical integral gain ``kic = 0.25 kp**2`` (non-oscillatory closed loop, eq 7.9).
* Ch. 7.5   -- feedforward: the command derivative is forwarded to the velocity-loop input
  (Fig. 7.8).
* eq 11.1-11.7 -- command preprocessor (CPP, Fig. 11.1-11.2) with the error-dependent gain
  ``k_i = ko + kv exp(-beta |e|)``; book values ``ko = 0.88, kv = 5, beta = 20``, acceleration
  limit 90 % of the drive limit (Fig. 11.5), rate limit equal to the drive limit, ``dt = 0.02 s``.
* eq 11.8 / Fig. 11.11 -- "classical" anti-windup: ``(uo - u)`` is fed back to the integrator
  through ``Gaw = kaw/s`` (book value ``kaw = 2``, Fig. 11.12).

Everything here is discrete time with an explicit ``dt_s`` and uses plain Python floats in
``step()`` (it runs every servo tick in a ROS node and in batch loops).

Limits: ``rate_limit_deg_s`` / ``accel_limit_deg_s2`` must be > 0; ``math.inf`` is accepted
and means "no limit" (useful for linear analysis).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, asdict
from typing import Any

__all__ = [
    "RateAccelLimiter",
    "CommandPreprocessor",
    "PIAxisController",
    "PositionController",
    "AxisServoState",
    "DEFAULT_DT_S",
]

#: Servo sampling period used in the book (Ch. 11.1.1).
DEFAULT_DT_S = 0.02


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------

def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_gain(name: str, x: Any) -> str | None:
    """Finite, non-negative real number."""
    if not _is_real(x):
        return f"{name} must be a real number (got {x!r})"
    if math.isnan(x) or math.isinf(x):
        return f"{name} must be finite (got {x!r})"
    if x < 0:
        return f"{name} must be >= 0 (got {x!r})"
    return None


def _check_limit(name: str, x: Any) -> str | None:
    """Strictly positive real number; math.inf allowed (= no limit), NaN rejected."""
    if not _is_real(x):
        return f"{name} must be a real number (got {x!r})"
    if math.isnan(x):
        return f"{name} must not be NaN"
    if x <= 0:
        return f"{name} must be > 0 (got {x!r}); use math.inf for no limit"
    return None


def _check_bool(name: str, x: Any) -> str | None:
    if not isinstance(x, bool):
        return f"{name} must be a bool (got {x!r})"
    return None


def _check_dt(dt_s: Any) -> float:
    if not _is_real(dt_s) or not math.isfinite(dt_s) or dt_s <= 0:
        raise ValueError(f"dt_s must be a finite number > 0 (got {dt_s!r})")
    return float(dt_s)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


# --------------------------------------------------------------------------------------------
# Fig. 3.7 limiters
# --------------------------------------------------------------------------------------------

#: why ``cpp_ko`` must be positive (CommandPreprocessor, every controller's CPP)
CPP_KO_STALL = ("must be > 0: the CPP gain ko + kv exp(-beta |e|) tends to ko for large errors, "
                "and with ko = 0 the preprocessed command stalls short of a large step "
                "(alpha = 1 - dt k -> 1, eq 11.6)")

# dt (ko + kv) < 2 is only the linear stability of eq 11.6 (|1 - dt k| < 1): gains that pass it
# still overshoot large steps and limit-cycle (Ch. 11.1.1, Fig. 11.4-11.5; audit helper-160)
CPP_LINEAR_ONLY = "for a linearly stable CPP (eq 11.6, |1 - dt k| < 1; not the large-step bound)"


def cpp_stop_distance_deg(u_deg_s: float, accel_limit_deg_s2: float,
                          dt_s: float = DEFAULT_DT_S) -> float:
    """The least travel (deg) of a CPP profile that moves at ``u`` this tick and then slows
    at its acceleration limit ``a`` (its output steps by at most ``a dt`` a tick, eq 11.1):
    ``dt sum_{j<m} (u - j a dt)``, ``m = ceil(u / (a dt))`` ticks, i.e. ``u dt`` for
    ``u <= a dt``. It equals ``u^2 / (2 a) + u dt / 2`` only when ``u / (a dt)`` is an
    integer and exceeds it by up to ``a dt^2 / 8`` between (review-B F3: that formula missed
    a 0.41-mdeg overshoot at u / (a dt) = 1.4). ``a = inf``: ``u dt``."""
    u, dt = float(u_deg_s), float(dt_s)
    if u <= 0.0:
        return 0.0
    du = float(accel_limit_deg_s2) * dt
    if not math.isfinite(du) or u <= du:
        return u * dt
    m = math.ceil(u / du)
    return dt * (m * u - du * m * (m - 1) / 2.0)


def cpp_no_overshoot_ko(accel_limit_deg_s2: float, rate_limit_deg_s: float,
                        dt_s: float = DEFAULT_DT_S) -> float:
    """The largest CPP constant gain ``ko`` at which a large step decelerates without overshoot:
    ``v_max / D(v_max)``, with ``D`` the discrete stop of :func:`cpp_stop_distance_deg` (the
    CPP's own acceleration and rate limits, its tick).

    Why (audit helper-160): for a large error the CPP gain is ``ko`` (eq 11.7) and the profile
    cruises at ``v_max`` until ``ko e < v_max``; from there the linear law ``u = ko e`` (eq
    11.4) asks to stop within ``e = v_max / ko``, and the acceleration limit can stop it only
    in ``D(v_max)``; below the cruise ``D(u) / u`` only falls, so ``ko D(v_max) <= v_max`` is
    the whole condition (and the profile, at or ahead of that law, then never passes the
    step). Relation to ``2 a / (v_max + a dt)`` (``v_max^2 / (2 a) + v_max dt / 2``, the
    continuous stop plus half a tick: review helper-177 F2): the same when ``x = v_max /
    (a dt)`` is an integer, else below it by the factor ``1 / (1 + (a dt)^2 f (1 - f) /
    (v_max (v_max + a dt)))``, ``f = ceil(x) - x``, and for ``v_max < a dt`` it is ``1 / dt``
    (eq 11.6's alpha = 1 - dt ko >= 0), where the old formula was above ``1 / dt`` (review-B
    F3: 8.28 passed at 0.116 deg/s, 0.83 deg/s^2, 0.1 s where the bound is 7.79). Above the
    bound the profile passes the step and comes back, and large steps overshoot and
    limit-cycle: the book's "constant gain ki = 6 ... for large steps the CPP exhibits limit
    cycling" (Ch. 11.1.1) and its Fig. 11.4-11.5 ("alpha = 0.9 was chosen. For this
    acceleration the gain ko = 0.88 produces no overshoot"). At the book's 0.9 * 0.4 = 0.36
    deg/s^2, 0.8 deg/s and 0.02 s the bound is 0.892 (x = 111.1: 2 a / (v_max + a dt) to
    2e-5). Only eq 11.6's ``dt (ko + kv) < 2`` is enforced: a gain above this bound is allowed
    (the book shows the high-gain case) and warned about (position_controller /diagnostics).
    ``v_max = inf``: 0; ``a = inf``: ``1 / dt``."""
    a, v, dt = float(accel_limit_deg_s2), float(rate_limit_deg_s), float(dt_s)
    if not math.isfinite(v):
        return 0.0
    return v / cpp_stop_distance_deg(v, a, dt)


#: the largest error (deg) :func:`cpp_deceleration_excess` looks at: beyond any step an
#: antenna makes (a tiny ko put the grid's top at 1e323 deg: review helper-177 F1)
CPP_EXCESS_MAX_ERROR_DEG = 1000.0


@functools.lru_cache(maxsize=64)
def cpp_deceleration_excess(ko: float, kv: float, beta: float, accel_limit_deg_s2: float,
                            rate_limit_deg_s: float,
                            dt_s: float = DEFAULT_DT_S) -> tuple[float, float]:
    """The worst ``D(u) / e`` over the errors ``e`` of a decelerating profile, ``u = min(k(e)
    e, v_max)`` with the eq 11.7 gain ``k(e) = ko + kv exp(-beta e)``, and the error ``e``
    (deg) where it is; ``D`` is the discrete stop of :func:`cpp_stop_distance_deg` (review-B
    F3: ``u^2 / (2 a) + u dt / 2`` is exact only at integer ``u / (a dt)``). Above 1 the
    profile asks a deceleration the limit cannot give there: the law's ``u`` at ``e`` needs
    ``D(u) <= e`` (:func:`cpp_no_overshoot_ko`'s argument at every error, not only where the
    cruise ends); at all errors it is enough for no overshoot, as a profile held back by the
    limit is ahead of the law. With ``kv = 0`` it is ``ko / cpp_no_overshoot_ko``; at small
    errors (``u <= a dt``) it is ``dt k(e)``, eq 11.6's ``1 - alpha``. Review helper-175 F2:
    the ko bound alone missed kv 20 (175 mdeg on a 10-deg step) and beta 5 (222 mdeg); review
    helper-177 F1: ``u`` is clamped at ``v_max`` (where the CPP cruises: a constant 0.4 read as
    1.8 x), the grid stops at :data:`CPP_EXCESS_MAX_ERROR_DEG`; the worst grid point is
    refined between its neighbours (the kinks of ``D`` at ``u = j a dt``)."""
    a, v, dt = float(accel_limit_deg_s2), float(rate_limit_deg_s), float(dt_s)
    top = min(v / ko, CPP_EXCESS_MAX_ERROR_DEG) if ko > 0.0 else CPP_EXCESS_MAX_ERROR_DEG
    lo, hi, n = -7.0, math.log10(max(top, 1e-6)), 4000     # log grid, 1e-7 deg to the top

    def ratio(e: float) -> tuple[float, float]:
        u = min((ko + kv * math.exp(-beta * e)) * e, v)
        return cpp_stop_distance_deg(u, a, dt) / e, e

    best, i_best = (0.0, 0.0), 0
    for i in range(n + 1):
        r = ratio(10.0 ** (lo + (hi - lo) * i / n))
        if r > best:
            best, i_best = r, i
    for j in range(1, 200):           # between the best point's neighbours
        best = max(best, ratio(10.0 ** (lo + (hi - lo) * (i_best - 1 + j / 100.0) / n)))
    return best


def cpp_overshoot_warning(ko: float, accel_limit_deg_s2: float, rate_limit_deg_s: float,
                          name: str = "cpp_ko", kv: float = 0.0, beta: float = 0.0,
                          dt_s: float = DEFAULT_DT_S) -> str:
    """'' if the CPP of gain ``ko + kv exp(-beta |e|)`` (eq 11.7) settles steps without
    overshoot, else why not: ``dt (ko + kv) > 1`` (eq 11.6: the small-error ``alpha = 1 -
    dt k`` is negative, an oscillatory transient; review-B F2, validation only holds ``dt (ko +
    kv) < 2``), ``ko`` above :func:`cpp_no_overshoot_ko`, or :func:`cpp_deceleration_excess`
    above 1."""
    dt = float(dt_s)
    k_small = ko + kv
    if dt * k_small > 1.0 + 1e-9:
        return (f"CPP small-error gain {name} + cpp_kv = {k_small:g} has dt (ko + kv) = "
                f"{dt * k_small:.3g} > 1 (dt {dt:g} s): alpha = 1 - dt k < 0, the CPP error "
                "changes sign each tick and steps overshoot (eq 11.6: no overshoot only for "
                "0 < alpha < 1)")
    bound = cpp_no_overshoot_ko(accel_limit_deg_s2, rate_limit_deg_s, dt)
    if ko > bound * (1.0 + 1e-9):
        return (f"{name} {ko:g} above the CPP's no-overshoot bound v_max/D(v_max) = "
                f"{bound:.3g} (the discrete stop from v_max, ~2 a/(v_max + a dt); a "
                f"{accel_limit_deg_s2:g} deg/s^2, v_max {rate_limit_deg_s:g} deg/s, dt {dt:g} s): "
                "large steps overshoot and limit-cycle (Fig. 11.4-11.5)")
    if kv <= 0.0:
        return ""
    excess, e = cpp_deceleration_excess(float(ko), float(kv), float(beta),
                                        float(accel_limit_deg_s2), float(rate_limit_deg_s),
                                        dt)
    if excess <= 1.0 + 1e-9:
        return ""
    k = ko + kv * math.exp(-beta * e)
    return (f"CPP gain ko + kv exp(-beta e) (cpp_ko {ko:g}, cpp_kv {kv:g}, cpp_beta {beta:g}) "
            f"= {k:.3g} at e = {1e3 * e:.3g} mdeg needs {excess:.2g} x that error to stop at "
            f"the acceleration limit {accel_limit_deg_s2:g} deg/s^2: steps overshoot "
            "(Fig. 11.4-11.5)")


class RateAccelLimiter:
    """Rate limiter followed by an acceleration limiter (Fig. 3.7), one call per tick.

    ``u = accel_limit(rate_limit(uo))``: the rate limiter clamps ``|uo|`` to
    ``rate_limit_deg_s``; the acceleration limiter then clamps the change of the output
    relative to the previous output to ``accel_limit_deg_s2 * dt_s``.  Because the previous
    output is already within the rate limit, the result is within both limits (a cut of the
    rate limit below the present rate is therefore reached at the acceleration limit, not in
    one tick).

    Soft-limit braking (:meth:`set_position_limits`, a safety addition; the book's Fig. 3.7 has
    none): with the encoder ``y`` passed to :meth:`step` and position limits ``[lo, hi]``, the
    rate toward a limit is further clamped to the largest ``v`` whose stopping distance
    ``v t_r + v^2 / (2 a)`` fits in the distance ``d`` left to that limit,
    ``v = -a t_r + sqrt((a t_r)^2 + 2 a d)``, with ``a = approach_fraction *
    accel_limit_deg_s2`` and the reaction time ``t_r = reaction_s`` (a late answer, a stalled
    controller or the velocity loop's lag keep the antenna moving for about that long), so that
    the command decelerates the antenna to rest at the limit instead of letting the position
    loop overshoot past it; at or beyond a limit only motion away from it is commanded.  Because the
    clamp is part of the limiter, anti-windup (eq 11.8) sees it like any other limit.  The
    envelope also bounds the output after the acceleration limiter (safety first): a rate that
    can no longer stop in the distance left at the acceleration limit (that limit cut mid-slew,
    a soft limit moved in front of the moving antenna) steps down to the envelope.

    ``drive_command = True`` (single-loop control, Ch. 10: the output is the drive torque
    command, not a rate): the output is clipped to ``+-accel_limit_deg_s2`` (the torque of the
    rated acceleration for the unit-inertia models of Ch. 10, as the plant clips it), with no
    slew limit (a torque slewing at 0.4 per second lags the loop into a growing limit cycle) and
    no envelope as a rate (a rate bound on a torque brakes nothing): the torque is bounded by
    :meth:`drive_bounds` from the axis's estimated rate, and the controller applies
    :meth:`envelope_bounds` to its preprocessed command as well
    (:class:`~antenna_pointing.core.pid.PIDAxisController`), and :meth:`position_bounds` then
    gives the final limit switches only.
    """

    PARAMS = ("rate_limit_deg_s", "accel_limit_deg_s2")

    def __init__(self, rate_limit_deg_s: float = 0.8, accel_limit_deg_s2: float = 0.4,
                 dt_s: float = DEFAULT_DT_S):
        self.dt_s = _check_dt(dt_s)
        reason = self.validate({"rate_limit_deg_s": rate_limit_deg_s,
                                "accel_limit_deg_s2": accel_limit_deg_s2})
        if reason:
            raise ValueError(reason)
        self.rate_limit_deg_s = float(rate_limit_deg_s)
        self.accel_limit_deg_s2 = float(accel_limit_deg_s2)
        self._dv_max = self.accel_limit_deg_s2 * self.dt_s
        self.u_deg_s = 0.0  # previous (limited) output
        self.pos_min_deg = -math.inf
        self.pos_max_deg = math.inf
        self.approach_fraction = 0.5
        self.reaction_s = 0.1
        #: the velocity loop's lag (s), added to the reaction time of the braking envelope
        #: (:func:`~antenna_pointing.core.switching.velocity_loop_lag_s`, set by the bank from
        #: the design model for a PID and a PI without CPP only,
        #: :func:`~antenna_pointing.core.switching.braking_lag_applies`: review helper-173, F1;
        #: 0: none known or not needed)
        self.lag_s = 0.0
        self._pos_active = False        # finite limits and braking on (set_position_limits)
        self.position_limited = False   # the soft-limit envelope clamped the last output
        #: the last output was held at a bound (rate limit, envelope, switch, torque clip),
        #: not merely slewed by the acceleration limit
        self.clipped = False
        #: the drive's final limit switch in this direction (+1 upper, -1 lower, 0 none, from
        #: the plant's encoder message): no rate into it, a clamp anti-windup sees like the
        #: soft limits' (the integrators do not wind up while the plant brakes the axis)
        self.blocked = 0
        #: the output is a drive torque command (single-loop control: see the class doc)
        self.drive_command = False
        self._drive_env_active = False   # (drive_bounds: the envelope is below the rate limit)

    def validate(self, changes: dict) -> str | None:
        """Return None if ``changes`` are acceptable, else a reason string."""
        for k, v in changes.items():
            if k not in self.PARAMS:
                return f"unknown parameter {k!r} for RateAccelLimiter (valid: {', '.join(self.PARAMS)})"
            reason = _check_limit(k, v)
            if reason:
                return reason
        return None

    def set_params(self, **changes) -> None:
        """Apply new limits; the output state is kept (no jump, bounded by the accel limit)."""
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        for k, v in changes.items():
            setattr(self, k, float(v))
        self._dv_max = self.accel_limit_deg_s2 * self.dt_s

    def reset(self, u_deg_s: float = 0.0) -> None:
        """Set the previous output (e.g. 0 at rest)."""
        self.u_deg_s = float(u_deg_s)
        self.clipped = False

    @staticmethod
    def check_position_limits(lo: Any, hi: Any, approach_fraction: Any = 0.5,
                              reaction_s: Any = 0.1) -> str | None:
        """Reason why soft limits ``[lo, hi]`` / ``approach_fraction`` / ``reaction_s`` are
        not acceptable."""
        for name, x in (("pos_min_deg", lo), ("pos_max_deg", hi)):
            if not _is_real(x) or math.isnan(x):
                return f"{name} must be a real number (got {x!r}); +-math.inf for none"
        if not lo < hi:
            return f"pos_min_deg must be below pos_max_deg (got {lo!r}, {hi!r})"
        if (not _is_real(approach_fraction) or not math.isfinite(approach_fraction)
                or not 0.0 <= approach_fraction <= 1.0):
            return f"approach_fraction must be in [0, 1] (got {approach_fraction!r}); 0: off"
        if not _is_real(reaction_s) or not math.isfinite(reaction_s) or not 0 <= reaction_s <= 10:
            return f"reaction_s must be in [0, 10] s (got {reaction_s!r})"
        return None

    def set_position_limits(self, lo: float = -math.inf, hi: float = math.inf,
                            approach_fraction: float = 0.5, reaction_s: float = 0.1) -> None:
        """Soft limits of the axis (deg), the share of the acceleration limit the braking
        envelope uses (``0``: no braking envelope; ``+-inf``: no limit) and its reaction
        time (s)."""
        reason = self.check_position_limits(lo, hi, approach_fraction, reaction_s)
        if reason:
            raise ValueError(reason)
        self.pos_min_deg, self.pos_max_deg = float(lo), float(hi)
        self.approach_fraction = float(approach_fraction)
        self.reaction_s = float(reaction_s)
        self._pos_active = self.approach_fraction > 0.0 and (
            math.isfinite(self.pos_min_deg) or math.isfinite(self.pos_max_deg))

    def _envelope(self, d_deg: float) -> float:
        """Largest rate toward a limit ``d_deg`` away that can still stop at it: ``v t + v^2 /
        (2 a) = d`` with ``t`` the reaction time plus 1.5 ticks, the discrete stopping distance
        (half a tick of the staircase deceleration, and the tick the rate is held after the
        encoder sample it was computed from). The continuous formula alone braked at up to
        0.6 deg/s^2 against a 0.4 limit in the last ticks and stopped 0.06 mdeg past the soft
        limit with braking 1 and reaction 0 (audit helper-59)."""
        if d_deg <= 0.0:
            return 0.0
        a = self.approach_fraction * self.accel_limit_deg_s2
        # (+ the velocity loop's lag: the command rode the envelope into the 34-m's
        # fundamental mode, 2-4.8 mdeg past the limit; audit helper-160, F2)
        t_r = self.reaction_s + self.lag_s + 1.5 * self.dt_s
        if not math.isfinite(a):
            return d_deg / t_r
        at = a * t_r
        return math.sqrt(at * at + 2.0 * a * d_deg) - at

    def position_bounds(self, y_deg: float | None,
                        switches: bool = True) -> tuple[float, float]:
        """``(v_min, v_max)``: the rates the soft-limit envelope and (``switches``) a tripped
        final limit switch allow at encoder ``y_deg`` (``(-inf, inf)`` without limits). Also
        for what is added after the limiter (dither, the open-loop test signal)."""
        pmin, pmax = (self.envelope_bounds(y_deg) if not self.drive_command
                      else (-math.inf, math.inf))
        return self._with_switches(pmin, pmax) if switches else (pmin, pmax)

    def envelope_bounds(self, x_deg: float | None) -> tuple[float, float]:
        """``(v_min, v_max)``: the rates with which an axis at ``x_deg`` can still stop at the
        soft limits (the braking envelope alone; ``(-inf, inf)`` without limits)."""
        pmax, pmin = math.inf, -math.inf
        if self._pos_active and x_deg is not None:
            if self.pos_max_deg < math.inf:
                pmax = self._envelope(self.pos_max_deg - x_deg)
            if self.pos_min_deg > -math.inf:
                pmin = -self._envelope(x_deg - self.pos_min_deg)
        return pmin, pmax

    def drive_bounds(self, y_deg: float | None,
                     rate_deg_s: float | None) -> tuple[float, float]:
        """``(u_min, u_max)``: the drive torques (deg/s^2 at unit inertia, Ch. 10) allowed to a
        single-loop axis at encoder ``y_deg`` moving at the estimated rate ``rate_deg_s``
        (:func:`observe_rate`; None: not known, the torque clip alone).

        Without the velocity loop nothing in the drive holds the antenna's rate, and a PID that
        lags the preprocessed command (whose rate and envelope bound only ``rp``: Ch. 10,
        eq 11.1-11.7) ran up to 19 % over the rate limit and 0.18 deg past a soft limit with
        gains the stability guard accepts (audit helper-160, F1). So the torque is bounded from
        the axis's own state as well: at unit inertia one tick of torque ``u`` changes the rate
        by ``u dt`` (ZOH, ``v+ = v + u dt``), and the rate after it must stay inside the rate
        limit and the soft-limit braking envelope of the position (Ch. 11.1: the drive's rate
        limit; :meth:`envelope_bounds`, whose 1.5-tick term covers the tick the torque acts)::

            v_hi = min(rate_limit, envelope_max(y)),   v_lo = max(-rate_limit, envelope_min(y))
            (v_lo - v) / dt  <=  u  <=  (v_hi - v) / dt,   both inside +-accel_limit

        (a rate already beyond a bound is braked at the full torque; the envelope brakes at
        ``approach_fraction`` of it, so there is torque to spare to follow it)."""
        a = self.accel_limit_deg_s2
        self._drive_env_active = False
        if rate_deg_s is None or not math.isfinite(rate_deg_s):
            return -a, a
        emin, emax = self.envelope_bounds(y_deg)
        v_hi = min(self.rate_limit_deg_s, emax)
        v_lo = max(-self.rate_limit_deg_s, emin)
        dt = self.dt_s
        u_max = max(-a, min(a, (v_hi - rate_deg_s) / dt))
        u_min = min(a, max(-a, (v_lo - rate_deg_s) / dt))
        self._drive_env_active = emax < self.rate_limit_deg_s or emin > -self.rate_limit_deg_s
        return min(u_min, u_max), u_max

    def _with_switches(self, pmin: float, pmax: float) -> tuple[float, float]:
        """Bounds ``(pmin, pmax)`` with nothing into a tripped final limit switch."""
        if self.blocked > 0:
            pmax = min(pmax, 0.0)
        elif self.blocked < 0:
            pmin = max(pmin, 0.0)
        return pmin, pmax

    def step(self, uo_deg_s: float, y_deg: float | None = None,
             rate_deg_s: float | None = None) -> tuple[float, bool, bool]:
        """Limit one sample; ``y_deg`` (the encoder) engages the soft-limit envelope.
        Returns ``(u_deg_s, rate_limited, accel_limited)`` (``rate_limited`` also when the
        envelope clamped; :attr:`position_limited` tells which). ``rate_deg_s``: the axis's
        estimated rate (:func:`observe_rate`), for a drive command only (:meth:`drive_bounds`)."""
        self.position_limited = False
        if self.drive_command:      # a torque: clipped, not slewed (class doc)
            tmin, tmax = self.drive_bounds(y_deg, rate_deg_s)
            pmin, pmax = self._with_switches(tmin, tmax)
            v = min(max(uo_deg_s, pmin), pmax)
            self.u_deg_s = v
            self.clipped = v != uo_deg_s
            self.position_limited = self.clipped and self._drive_env_active
            return v, v != uo_deg_s, False
        emin, emax = self.position_bounds(y_deg, switches=False)    # the envelope alone
        pmin, pmax = self._with_switches(emin, emax)
        vmax = min(self.rate_limit_deg_s, pmax)
        vmin = max(-self.rate_limit_deg_s, pmin)
        v = uo_deg_s
        rate_limited = False
        if v > vmax:
            v, rate_limited = vmax, True
            self.position_limited = vmax < self.rate_limit_deg_s
        elif v < vmin:
            v, rate_limited = vmin, True
            self.position_limited = vmin > -self.rate_limit_deg_s
        prev = self.u_deg_s
        dv = v - prev
        accel_limited = False
        if dv > self._dv_max:
            v, accel_limited = prev + self._dv_max, True
        elif dv < -self._dv_max:
            v, accel_limited = prev - self._dv_max, True
        # safety first: the soft-limit envelope also wins over the acceleration limit (an
        # accel limit cut mid-slew, to 1e-6 deg/s^2 say, or a limit moved in front of a moving
        # antenna must not carry it past the soft limit: the command steps down to what can
        # still stop there and the drives brake at their own limit)
        if v > emax:
            v, rate_limited, accel_limited, self.position_limited = emax, True, False, True
        elif v < emin:
            v, rate_limited, accel_limited, self.position_limited = emin, True, False, True
        # and nothing into a tripped final limit switch, at once: the plant has braked the
        # axis and refuses such a rate (an accel-limited ramp down sent it for a few ticks)
        if v > pmax:
            v, rate_limited, accel_limited = pmax, True, False
        elif v < pmin:
            v, rate_limited, accel_limited = pmin, True, False
        self.u_deg_s = v
        # held: a bound clamped the unlimited output, also while the acceleration limiter
        # still slews toward it (audit helper-59: a gain change or a switch in the first 2 s
        # of a slew without CPP re-solved the integral against the saturated output,
        # ei -1.5 -> -99.5 deg s, and the antenna stopped 1.3-2 deg short)
        self.clipped = rate_limited
        return v, rate_limited, accel_limited


def stopping_point_deg(y_deg: float, rate_deg_s: float, accel_deg_s2: float) -> float:
    """Where an axis at ``y_deg`` moving at ``rate_deg_s`` comes to rest decelerating at
    ``accel_deg_s2``: ``y + v |v| / (2 a)`` (``y`` for a non-finite rate or acceleration). The
    position controller's hold point when the command stream stops (a safety choice; the book
    has none): holding the encoder position of that moment made a 0.8-deg/s slew run 0.89 deg
    past it and drive back."""
    if not (math.isfinite(rate_deg_s) and math.isfinite(accel_deg_s2) and accel_deg_s2 > 0):
        return float(y_deg)
    return float(y_deg + rate_deg_s * abs(rate_deg_s) / (2.0 * accel_deg_s2))


def braking_reference(y_deg: float, rate_deg_s: float, accel_deg_s2: float, t_s: float
                      ) -> tuple[float, float]:
    """Position and rate, ``t_s`` after the start, of an axis that decelerates from
    ``y_deg`` at ``rate_deg_s`` at ``accel_deg_s2`` to rest at :func:`stopping_point_deg`, and
    stays there. The position controller's HOLD reference without the command preprocessor (a
    step to the stopping point, taken by the PI with the integral of a saturated slew, reversed
    the antenna by 1.06 deg: audit helper-114); with it the CPP shapes the step."""
    stop = stopping_point_deg(y_deg, rate_deg_s, accel_deg_s2)
    if not (math.isfinite(rate_deg_s) and math.isfinite(accel_deg_s2) and accel_deg_s2 > 0):
        return stop, 0.0
    t_stop = abs(rate_deg_s) / accel_deg_s2
    if t_s >= t_stop:
        return stop, 0.0
    t = max(t_s, 0.0)
    a = math.copysign(accel_deg_s2, rate_deg_s)
    return float(y_deg + rate_deg_s * t - 0.5 * a * t * t), float(rate_deg_s - a * t)


def antiwindup_reason(dt_s: float, kaw: float, ki: float, antiwindup: bool = True) -> str | None:
    """Why the anti-windup loop of eq 11.8 is unstable, else None.

    While the limiter holds ``u`` the integrator runs ``e_i+ = e_i + dt (e - kaw (uo - u))``
    with ``uo = ki e_i + ...``: ``e_i+ = (1 - dt kaw ki) e_i + ...``, stable only for
    ``dt kaw ki < 2`` (beyond, ``e_i`` alternates and grows to inf / NaN within seconds of a
    saturated slew). ``ki``: the integral gain in use (the PI's, the PID's, or the LQG / H-inf
    design's ``k_i``)."""
    if antiwindup and dt_s * kaw * ki >= 2.0:
        return (f"the anti-windup loop is unstable: dt*kaw*ki = {dt_s * kaw * ki:.4g} >= 2 "
                f"(eq 11.8: kaw {kaw:g}, integral gain ki {ki:.4g}, dt {dt_s:g} s); lower kaw "
                "(or the integral gain / weight)")
    return None


def note_offset(ctrl, offset_deg: float | None) -> None:
    """Keep a controller's last feedback correction (``_last_off``) and its rate
    (``_last_off_rate``: 0 across a jump, faster than the CPP's rate limit, or when not known),
    what a preprocessor taking over carries on (:func:`cpp_take_over`, core.switching)."""
    prev = getattr(ctrl, '_last_off', None)
    rate = 0.0
    if offset_deg is not None and prev is not None:
        rate = (offset_deg - prev) / ctrl.dt_s
        if abs(rate) > ctrl.preprocessor.rate_limit_deg_s:
            rate = 0.0
    ctrl._last_off, ctrl._last_off_rate = offset_deg, rate


def cpp_switched_on(ctrl) -> None:
    """``cpp`` switched on at runtime in controller ``ctrl`` (:func:`cpp_take_over` from its
    last inputs and output, the feedback correction's rate left out of the profile's rate)."""
    cpp_take_over(ctrl.preprocessor, ctrl._last_r, ctrl._last_y, ctrl._last_u,
                  ctrl._last_u - getattr(ctrl, '_last_off_rate', 0.0),
                  getattr(ctrl, '_last_off', None))


def cpp_take_over(pre: "CommandPreprocessor", r_deg: float, y_deg: float,
                  u_deg_s: float, rate_deg_s: float | None = None,
                  offset_deg: float | None = None) -> None:
    """Switch command preprocessor ``pre`` on under way: its profile starts at the antenna
    (``rp = y``) at the present output rate ``u`` and runs to the command ``r`` at the CPP's
    limits. Started at the command with zero error, as before, it did nothing for a step
    under way (a 10-deg step overshot 0.36 deg with the CPP switched on mid-step, as without
    it; 0.004 deg with it from the start). ``rate_deg_s``, ``offset_deg``: the rate to
    feed forward (default ``u``; ``u`` less the feedback correction's rate, which the next
    tick's feed-forward leaves out) and the last feedback correction, carried on."""
    pre.restore((r_deg, y_deg, u_deg_s if rate_deg_s is None else rate_deg_s,
                 offset_deg, 0.0 if offset_deg is None else offset_deg))


def bumpless_target(ctrl, uo_before: float, uo_after: float) -> float | None:
    """The unlimited output a re-solved integral must give for the last inputs after a
    change (``uo_before`` before it, ``uo_after`` after it with the integral as it is), or
    None: leave the integral alone.

    Not held at a bound: ``uo_before`` (the output goes on; an acceleration-limited output
    follows it at the limiter's pace). Held (a slew at the rate limit, the single loop's torque
    clip, the soft-limit envelope: :func:`held_output`): if ``uo_after`` is still beyond ``u`` on the same side the output stays held and the
    integral is left alone; else the output sent, ``u``. Re-solving against a saturated
    ``uo`` wound the integral up (-69 deg s after kp 0.6 -> 1.2 mid-slew; a switch mid-slew
    left the antenna 2 deg short 15 s later, creeping in)."""
    uo = held_output(ctrl)
    if uo is None:
        return uo_before
    u = ctrl._last_u
    if (uo_before - u) * (uo_after - u) > 0.0:
        return None
    return u


def held_output(ctrl) -> float | None:
    """The unlimited output of controller ``ctrl``'s last tick when its limiter held the
    output at a bound below it (rate limit, soft-limit envelope, switch, single-loop torque
    clip: :attr:`RateAccelLimiter.clipped`), else None."""
    limiter = getattr(ctrl, 'limiter', None)
    if limiter is None or not getattr(limiter, 'clipped', False):
        return None
    u, uo = ctrl._last_u, ctrl._last_uo
    # (the bound has uo's sign, or is 0; the output sent may still be on its way to it, from
    # the other side of zero)
    return uo if uo != u else None


def solve_handover_integral(ctrl, u_deg_s: float, ki: float,
                            uo_held: float | None = None) -> None:
    """The integral of a controller taking over with output ``u_deg_s``: solved so that its
    unlimited output for the last inputs is ``u`` (the output goes on), unless the outgoing
    controller was held at a bound (``uo_held``, :func:`held_output`) and the incoming one
    is beyond it on the same side with a zero integral: then zero, and the output stays held.
    Solved against the output of a saturated slew without a CPP, the integral wound up to
    -55 deg s (lqg -> pi mid-slew: 2 deg short 15 s later)."""
    ctrl.ei = 0.0
    after = ctrl._uo_at_last_inputs()
    if uo_held is not None and (uo_held - u_deg_s) * (after - u_deg_s) > 0.0:
        ctrl._last_uo = after
        ctrl.limiter.clipped = True
        return
    if ki > 0:
        ctrl.ei = (u_deg_s - after) / ki


#: a command, rate, encoder value or correction beyond this is not one (deg, deg/s)
MAX_INPUT = 1e6


def bad_inputs(r_deg: float, r_rate_deg_s: float, y_deg: float,
               offset_deg: float | None = None) -> bool:
    """Whether a tick's inputs are not finite numbers below :data:`MAX_INPUT`: a NaN went
    through the limiter (every comparison false) and poisoned the integral and the CPP for
    good; a 1e300 feed-forward rate wound the integral to -4e298 and the axis ran away at the
    rate limit (audit helper-59). The node drops such messages; the core's batch users did
    not."""
    m = MAX_INPUT        # (comparisons are false for NaN: it fails them, as +-inf does)
    try:
        return not (-m < r_deg < m and -m < r_rate_deg_s < m and -m < y_deg < m
                    and (offset_deg is None or -m < offset_deg < m))
    except Exception:    # (a string, an array, Decimal('NaN'): not a number)
        return True


#: the single-loop bad-input brake: the gain of its rate estimate's correction per tick, and
#: its braking time constant in ticks
RATE_FILTER_GAIN = 0.2
BRAKE_TAU_TICKS = 10


def observe_rate(ctrl, y_deg: float | None) -> float:
    """The rate estimate ``ctrl._v_est`` of a single-loop axis (its output a torque at unit
    inertia), updated for this tick and returned: predicted with the last tick's torque
    (``ctrl._last_u``), corrected by ``RATE_FILTER_GAIN`` toward the encoder's one-tick
    difference when this tick's and the last tick's encoders are finite (``y_deg`` None: not
    finite), bounded by the plant's overspeed trip, 1.25 x the rate limit. ``ctrl._y_tick``:
    the last tick's encoder (None after a reset, a start or a NaN tick: a start position is
    no reading)."""
    dt = ctrl.dt_s
    vmax = 1.25 * ctrl.limiter.rate_limit_deg_s
    v = getattr(ctrl, '_v_est', 0.0) + getattr(ctrl, '_last_u', 0.0) * dt
    yt = getattr(ctrl, '_y_tick', None)
    if y_deg is not None and yt is not None:
        v += RATE_FILTER_GAIN * ((y_deg - yt) / dt - v)
    v = max(-vmax, min(vmax, v))
    ctrl._v_est, ctrl._y_tick = v, y_deg
    return v


def brake_on_bad_inputs(ctrl, r_deg: float, y_deg: float) -> tuple[float, "AxisServoState"]:
    """The tick of an axis controller whose inputs are bad (:func:`bad_inputs`): its state
    is left as it was, and the output goes to zero rate at the acceleration limit (a safe
    stop; the envelope still applies at a finite encoder). A single-loop output is a torque:
    it brakes the axis's estimated rate (:func:`observe_rate`) over :data:`BRAKE_TAU_TICKS`.
    The state reports a NaN servo error; ``ctrl.bad_input_ticks`` counts such ticks."""
    ctrl.bad_input_ticks = getattr(ctrl, 'bad_input_ticks', 0) + 1
    if not getattr(ctrl, 'braked', False):
        # the last good tick's output and whether it was held at a bound, which its state and
        # readings (_last_r, _last_y, _last_uo: left as they were) give: a hand-over right
        # after bad ticks solves for them, not for the braked output (that lost the tracking
        # integral: 52 mdeg on a 0.1-deg/s ramp after 5 NaN ticks, audit helper-96; and
        # wound it up on a rate-limited slew, review helper-101)
        ctrl.u_before_brake = ctrl._last_u
        ctrl.held_before_brake = held_output(ctrl)
    ctrl.braked = True
    y = y_deg if isinstance(y_deg, (int, float)) and math.isfinite(y_deg) else None
    lim = ctrl.limiter
    if lim.drive_command:
        # (zero torque let the axis coast through a soft limit, review helper-62; a stale
        # one-tick rate drove it at 5.8 deg/s, helper-64; braking a one-tick rate at once
        # turned 1e-3 deg of encoder noise into full torque on 91 % of the ticks, helper-65)
        v = observe_rate(ctrl, y)
        a = -v / (BRAKE_TAU_TICKS * ctrl.dt_s)
        a = max(-lim.accel_limit_deg_s2, min(lim.accel_limit_deg_s2, a))
        u, rate_lim, acc_lim = lim.step(a, y)
    else:
        u, rate_lim, acc_lim = lim.step(0.0, y)
    ctrl._last_u = u
    nan = math.nan
    return u, AxisServoState(r_deg, nan, y_deg, nan, ctrl.ei, u, 0.0, rate_lim, acc_lim,
                             False, 0.0)


def held_at_final_limit(ctrl, e_deg: float, r_deg: float, y_deg: float,
                        uo_deg_s: float = 0.0) -> bool:
    """True when the plant's final limit switch (``ctrl.limiter.blocked``) holds the axis short
    of the command (servo error ``e_deg`` toward the switch): the axis controller then does
    not integrate the error the switch holds, and its CPP (if on) waits at the encoder instead
    of running on beyond the switch, from where it would have to run all the way back before
    the antenna could move. Every controller type (PI, PID, LQG, H-inf) calls it before
    integrating.

    With anti-windup on, the integrator then relaxes the unlimited output ``uo_deg_s`` toward
    the zero rate the switch allows (eq 11.8 with the error term dropped:
    ``e_i -= dt kaw uo``; stable as :func:`antiwindup_reason` checks). A frozen integrator
    kept the output the slew had left it (an H-inf held -0.056 deg/s): the antenna backed out
    of the switch, the switch cleared, the controller drove it back in, and it hunted in and
    out of the switch every ~10 s."""
    if not ctrl.limiter.blocked * e_deg > 0.0:       # (a NaN error is not held)
        return False
    if ctrl.cpp:
        ctrl.preprocessor.reset(r_deg, y_deg, 0.0)
    if ctrl.antiwindup:
        ctrl.ei -= ctrl.dt_s * ctrl.kaw * uo_deg_s
    return True


# --------------------------------------------------------------------------------------------
# Ch. 11.1.1 command preprocessor
# --------------------------------------------------------------------------------------------

class CommandPreprocessor:
    """Command preprocessor (CPP), eq 11.1-11.7, Fig. 11.2.

    Per tick ``i`` (``dt = dt_s``)::

        v_i  = (r_i - r_{i-1}) / dt                      (11.2)
        k_i  = ko + kv * exp(-beta * |e_{i-1}|)          (11.7)
        u_i  = k_i * e_{i-1} + v_i                       (11.4)
        u_i  <- acceleration limit  |u_i - u_{i-1}| <= a_max * dt
        u_i  <- velocity limit      |u_i| <= v_max
        rp_i = rp_{i-1} + dt * u_i                       (11.1)
        e_i  = r_i - rp_i                                (11.3)

    In the linear regime this gives the error dynamics ``e_i = (1 - dt k_i) e_{i-1}``
    (eq 11.6).  The gain uses the previous error ``e_{i-1}`` (the only causal choice,
    consistent with eq 11.4/11.5).  Book defaults: ``ko = 0.88``, ``kv = 5``, ``beta = 20``,
    ``a_max = 0.9 * 0.4 deg/s^2``, ``v_max = 0.8 deg/s`` (Ch. 11.1.1, Fig. 11.5).

    **Feedback corrections** (``offset_deg`` of :meth:`step`: the part ``c`` of ``r`` that is
    the output of a loop closed around the position loop at the servo rate, the monopulse
    loop of Ch. 12.2; a scan's correction steps once per estimate and is shaped as a command
    step) are passed by: the preprocessor runs on ``r - c`` and adds ``c`` to its output, so the
    controller sees ``c`` as it does without the CPP, and the rate it feeds forward
    (``u``, the second value of :meth:`step`) is that of the rest. Fed forward
    through the CPP, the RF loop's correction rate passed the 34-m velocity loop's 1.7-Hz
    resonance and made the monopulse loop unstable from ``k`` = 1.4; subtracting its rate from
    the feed-forward instead left it in on the ticks at the acceleration limit (a tick in six
    with 1-mdeg detector noise: a trip from ``k`` = 4.5), and a scan update's few-mdeg step came
    out as a rate spike. A jump of ``c`` (not known before or now: a source appearing or
    expiring; more than the rate limit in one tick) moves into the preprocessor's frame and is
    shaped like a command step. The price: a small step of ``c`` settles on the PI loop's own
    dynamics (15 s at kp 0.6), as without the CPP, not in the CPP's 0.5 s. Open-loop
    corrections (a TLC table, Ch. 13) are fed forward with the command: their rate is the
    track's bumps passing at the tracking rate, which the feed-forward follows (without it
    Table 13.1's EL reduction fell from 5.5 to 3.7).
    """

    PARAMS = ("ko", "kv", "beta", "rate_limit_deg_s", "accel_limit_deg_s2")

    def __init__(self, dt_s: float = DEFAULT_DT_S, ko: float = 0.88, kv: float = 5.0,
                 beta: float = 20.0, rate_limit_deg_s: float = 0.8,
                 accel_limit_deg_s2: float = 0.4 * 0.9):
        self.dt_s = _check_dt(dt_s)
        init = dict(ko=ko, kv=kv, beta=beta, rate_limit_deg_s=rate_limit_deg_s,
                    accel_limit_deg_s2=accel_limit_deg_s2)
        self.ko = self.kv = self.beta = 0.0
        self.rate_limit_deg_s = self.accel_limit_deg_s2 = math.inf
        reason = self.validate(init)
        if reason:
            raise ValueError(reason)
        for k, v in init.items():
            setattr(self, k, float(v))
        self.reset(0.0)

    # -- parameters ---------------------------------------------------------------------
    def params(self) -> dict:
        return {k: getattr(self, k) for k in self.PARAMS}

    def validate(self, changes: dict) -> str | None:
        """Return None if ``changes`` are acceptable, else a reason string."""
        for k, v in changes.items():
            if k not in self.PARAMS:
                return (f"unknown parameter {k!r} for CommandPreprocessor "
                        f"(valid: {', '.join(self.PARAMS)})")
            reason = _check_limit(k, v) if k.endswith(("_deg_s", "_deg_s2")) else _check_gain(k, v)
            if reason:
                return reason
        merged = self.params()
        merged.update(changes)
        if merged["ko"] <= 0:                   # (kv >= 0: then ko + kv > 0 too)
            return "ko " + CPP_KO_STALL
        kmax = merged["ko"] + merged["kv"]
        if self.dt_s * kmax >= 2.0:
            return f"dt*(ko + kv) must be < 2 {CPP_LINEAR_ONLY}; got {self.dt_s * kmax:.4g}"
        return None

    def set_params(self, **changes) -> None:
        """Apply new CPP parameters; the CPP state (rp, u, e) is kept, so rp does not jump."""
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        for k, v in changes.items():
            setattr(self, k, float(v))

    # -- state --------------------------------------------------------------------------
    def reset(self, r0_deg: float, rp0_deg: float | None = None, rate0_deg_s: float = 0.0) -> None:
        """Initialise at command ``r0_deg``.

        ``rp0_deg`` (default ``r0_deg``) is the initial preprocessed command (so an initial
        CPP error ``r0 - rp0`` can be imposed) and ``rate0_deg_s`` the initial integrator
        input ``u`` (use the current command rate to switch the CPP on while tracking).
        """
        self.r_prev_deg = float(r0_deg)
        self.rp_deg = float(r0_deg if rp0_deg is None else rp0_deg)
        v = float(rate0_deg_s)
        self.u_deg_s = _clamp(v, -self.rate_limit_deg_s, self.rate_limit_deg_s)
        self.offset_prev_deg: float | None = None     # the last feedback correction (None: not
        self.bypass_deg = 0.0                         # known); the part of it passed by
        self.e_deg = self.r_prev_deg - self.rp_deg
        self.gain = self.ko + self.kv * math.exp(-self.beta * abs(self.e_deg))

    def step(self, r_deg: float, rate_min_deg_s: float = -math.inf,
             rate_max_deg_s: float = math.inf, offset_deg: float | None = None
             ) -> tuple[float, float, bool, float]:
        """One CPP tick. Returns ``(rp_deg, rp_rate_deg_s, limited, gain)``: the preprocessed
        command (the feedback correction ``offset_deg`` in ``r_deg`` passed by it, class doc)
        and the rate to feed forward, the preprocessed rate ``u`` of the rest.

        ``rate_min_deg_s`` / ``rate_max_deg_s``: a further bound on the preprocessed rate
        ``u`` after its own limits, winning over the acceleration limit (the soft-limit
        braking envelope of single-loop control, :class:`~antenna_pointing.core.pid.
        PIDAxisController`; ``limited`` is then set)."""
        dt = self.dt_s
        c = 0.0 if offset_deg is None else float(offset_deg)
        b = self.bypass_deg
        # the preprocessor runs on the command less the correction c; a jump of c (not known
        # before or now, or faster than the rate limit) moves into its frame: shaped
        jump = (offset_deg is None or self.offset_prev_deg is None
                or abs(c - b) > self.rate_limit_deg_s * dt)
        base = b + (c - b if jump else 0.0)
        r_prev = self.r_prev_deg - base
        rp_prev = self.rp_deg - base
        self.offset_prev_deg = offset_deg
        e_prev = self.e_deg
        v = (r_deg - c - r_prev) / dt                                        # eq 11.2
        k = self.ko + self.kv * math.exp(-self.beta * abs(e_prev))           # eq 11.7
        u = k * e_prev + v                                                   # eq 11.4
        limited = False
        du_max = self.accel_limit_deg_s2 * dt
        u_prev = self.u_deg_s
        if u - u_prev > du_max:                                              # accel limit
            u, limited = u_prev + du_max, True
        elif u - u_prev < -du_max:
            u, limited = u_prev - du_max, True
        # a rate limit lowered below the present rate is reached at the acceleration limit
        # (cut in one tick, 0.8 -> 0.1 deg/s, the profile fell behind the antenna, which ran
        # past it and reversed for 2.5 s with the target 27 deg ahead)
        vmax = max(self.rate_limit_deg_s, abs(u_prev) - du_max)
        if u > vmax:                                                         # velocity limit
            u, limited = vmax, True
        elif u < -vmax:
            u, limited = -vmax, True
        if u > rate_max_deg_s:                                               # soft limits
            u, limited = rate_max_deg_s, True
        elif u < rate_min_deg_s:
            u, limited = rate_min_deg_s, True
        rp = rp_prev + dt * u                                                # eq 11.1
        self.rp_deg = rp + c                    # (the whole preprocessed command)
        self.u_deg_s = u
        self.r_prev_deg = r_deg
        self.bypass_deg = c
        self.e_deg = r_deg - c - rp                                          # eq 11.3
        self.gain = k
        return self.rp_deg, u, limited, k

    def state(self) -> tuple:
        """The state a controller taking over continues from (:meth:`restore`)."""
        return (self.r_prev_deg, self.rp_deg, self.u_deg_s, self.offset_prev_deg,
                self.bypass_deg)

    def restore(self, state: tuple) -> None:
        """:meth:`reset` to ``(r_prev, rp, rate[, offset_prev, bypass])``: a controller
        taking over (core.switching.handover) goes on with the outgoing one's profile and,
        given, its last feedback correction and the part of it passed by (without them the
        integral was solved against a feed-forward holding the correction's rate, which the
        next tick took out: a 10-mdeg/s step in the velocity command, 2.5 mdeg/s 2 s later).
        The carried rate is kept, above a lowered rate limit too: :meth:`step` ramps it down
        at the acceleration limit (clamped here, a hand-over in the 2 s after a cut from 0.8
        to 0.1 deg/s took the profile's rate down in one tick, and the antenna backed away
        0.17 deg with the target 30 deg ahead: audit helper-96)."""
        self.reset(state[0], rp0_deg=state[1])
        self.u_deg_s = float(state[2])
        if len(state) > 3:
            self.offset_prev_deg = state[3]
            self.bypass_deg = float(state[4])


# --------------------------------------------------------------------------------------------
# PI (+FF, +CPP, +anti-windup) single axis
# --------------------------------------------------------------------------------------------

@dataclass(slots=True)
class AxisServoState:
    """Per-tick servo telemetry of one axis.

    ``servo_error_mdeg`` is the PI error ``(preprocessed_command - encoder)`` in mdeg
    (equal to ``command - encoder`` when the CPP is off or in its linear regime).
    ``integral`` is the PI integrator state ``ei`` (deg*s, Fig. 7.1b) after this tick's update.
    """
    command_deg: float
    preprocessed_command_deg: float
    encoder_deg: float
    servo_error_mdeg: float
    integral: float
    velocity_command_deg_s: float
    velocity_command_unlimited_deg_s: float
    rate_limited: bool
    accel_limited: bool
    cpp_limited: bool
    cpp_gain: float

    def as_dict(self) -> dict:
        return asdict(self)


class PIAxisController:
    """Discrete PI position controller with feedforward, CPP, anti-windup and limiters.

    Per tick (``dt = dt_s``; Fig. 3.7, Fig. 7.1b, Fig. 7.8, Fig. 11.1, Fig. 11.11)::

        rp, rp_rate = CPP(r)            if cpp else  (r, r_rate)      eq 11.1-11.7
        e  = rp - y
        uo = kp*e + ki*ei + (rp_rate if feedforward else 0)          eq 7.1, Ch. 7.5
        u  = accel_limit(rate_limit(uo))                              Fig. 3.7
        ei += dt*(e - kaw*(uo - u))     if antiwindup else  dt*e      eq 11.8, Fig. 11.11

    The feedforward rate is the command derivative: the CPP output rate when the CPP is on,
    otherwise the command rate ``r_rate`` supplied by the trajectory.

    Parameters (all runtime-changeable through :meth:`set_params`, checked by
    :meth:`validate`): ``kp``, ``ki``, ``kaw``, ``feedforward``, ``antiwindup``, ``cpp``,
    ``cpp_ko``, ``cpp_kv``, ``cpp_beta``, ``cpp_accel_fraction`` (CPP acceleration limit =
    fraction * ``accel_limit_deg_s2``; CPP rate limit = ``rate_limit_deg_s``),
    ``rate_limit_deg_s``, ``accel_limit_deg_s2``, ``ki_guard`` (reject ``ki > 0.25 kp**2``,
    eq 7.10).  ``dt_s`` is fixed at construction.

    Default gains ``kp = 0.6`` (the low-gain 34-m PI of Fig. 7.7) and ``ki = 0.06``
    (below the critical ``0.25*0.6**2 = 0.09``, eq 7.10).
    """

    PARAMS = ("kp", "ki", "kaw", "feedforward", "antiwindup", "cpp", "cpp_ko", "cpp_kv",
              "cpp_beta", "cpp_accel_fraction", "rate_limit_deg_s", "accel_limit_deg_s2",
              "ki_guard")
    _BOOLS = ("feedforward", "antiwindup", "cpp", "ki_guard")
    _GAINS = ("kp", "ki", "kaw", "cpp_ko", "cpp_kv", "cpp_beta")
    _LIMITS = ("rate_limit_deg_s", "accel_limit_deg_s2")

    def __init__(self, dt_s: float = DEFAULT_DT_S, kp: float = 0.6, ki: float = 0.06,
                 kaw: float = 2.0, feedforward: bool = False, antiwindup: bool = True,
                 cpp: bool = False, cpp_ko: float = 0.88, cpp_kv: float = 5.0,
                 cpp_beta: float = 20.0, cpp_accel_fraction: float = 0.9,
                 rate_limit_deg_s: float = 0.8, accel_limit_deg_s2: float = 0.4,
                 ki_guard: bool = True, y0_deg: float = 0.0):
        self.dt_s = _check_dt(dt_s)
        init = dict(kp=kp, ki=ki, kaw=kaw, feedforward=feedforward, antiwindup=antiwindup,
                    cpp=cpp, cpp_ko=cpp_ko, cpp_kv=cpp_kv, cpp_beta=cpp_beta,
                    cpp_accel_fraction=cpp_accel_fraction, rate_limit_deg_s=rate_limit_deg_s,
                    accel_limit_deg_s2=accel_limit_deg_s2, ki_guard=ki_guard)
        reason = self._validate_full(init)
        if reason:
            raise ValueError(reason)
        for k, v in init.items():
            setattr(self, k, v if k in self._BOOLS else float(v))
        self.limiter = RateAccelLimiter(self.rate_limit_deg_s, self.accel_limit_deg_s2, self.dt_s)
        self.preprocessor = CommandPreprocessor(self.dt_s, **self._cpp_kwargs(self.params()))
        self.reset(y0_deg)

    # -- parameters ---------------------------------------------------------------------
    def params(self) -> dict:
        """Current parameter values (a copy)."""
        return {k: getattr(self, k) for k in self.PARAMS}

    @staticmethod
    def _cpp_kwargs(p: dict) -> dict:
        return dict(ko=p["cpp_ko"], kv=p["cpp_kv"], beta=p["cpp_beta"],
                    rate_limit_deg_s=p["rate_limit_deg_s"],
                    accel_limit_deg_s2=p["accel_limit_deg_s2"] * p["cpp_accel_fraction"])

    def _validate_full(self, p: dict) -> str | None:
        for k, v in p.items():
            if k in self._BOOLS:
                reason = _check_bool(k, v)
            elif k in self._GAINS:
                reason = _check_gain(k, v)
            elif k in self._LIMITS:
                reason = _check_limit(k, v)
            elif k == "cpp_accel_fraction":
                if not _is_real(v) or not math.isfinite(v) or not 0.0 < v <= 1.0:
                    reason = f"cpp_accel_fraction must be in (0, 1] (got {v!r})"
                else:
                    reason = None
            else:
                reason = f"unknown parameter {k!r} (valid: {', '.join(self.PARAMS)})"
            if reason:
                return reason
        if p["ki_guard"] and p["ki"] > 0.25 * p["kp"] ** 2:
            return (f"ki = {p['ki']:.6g} exceeds the critical integral gain 0.25*kp^2 = "
                    f"{0.25 * p['kp'] ** 2:.6g} (eq 7.10); lower ki, raise kp or set ki_guard=False")
        reason = antiwindup_reason(self.dt_s, p["kaw"], p["ki"], p["antiwindup"])
        if reason:
            return reason
        if p["cpp_ko"] <= 0:                    # (kv >= 0: then ko + kv > 0 too)
            return "cpp_ko " + CPP_KO_STALL
        kmax = p["cpp_ko"] + p["cpp_kv"]
        if self.dt_s * kmax >= 2.0:
            return (f"dt*(cpp_ko + cpp_kv) must be < 2 {CPP_LINEAR_ONLY}; "
                    f"got {self.dt_s * kmax:.4g}")
        return None

    def validate(self, changes: dict) -> str | None:
        """Return None if ``changes`` (merged with the current values) are valid, else why not."""
        for k in changes:
            if k not in self.PARAMS:
                return f"unknown parameter {k!r} (valid: {', '.join(self.PARAMS)})"
        merged = self.params()
        merged.update(changes)
        return self._validate_full(merged)

    def _uo_at_last_inputs(self) -> float:
        """Unlimited output the controller would produce now for the last (r, r_rate, y)."""
        if self.cpp:
            ref, ref_rate = self.preprocessor.rp_deg, self.preprocessor.u_deg_s
        else:
            ref, ref_rate = self._last_r, self._last_r_rate
        uo = self.kp * (ref - self._last_y) + self.ki * self.ei
        if self.feedforward:
            uo += ref_rate
        return uo

    def set_params(self, **changes) -> None:
        """Apply parameter changes bumplessly; raise ValueError (state untouched) if invalid.

        Bumpless transfer: when the CPP is switched on it takes over at the antenna
        (:func:`cpp_take_over`: its profile starts at the encoder at the output rate, so a
        step under way is profiled); then, if ``kp``, ``ki``, ``feedforward`` or ``cpp``
        changed and the new ``ki > 0``, the integrator state ``ei`` is re-solved so that the
        output continues (:func:`bumpless_target`: the unlimited output, or the limited one
        when the limiter held it: re-solved against the unlimited output of a saturated slew
        the integral wound up to -69 deg s and the slew crept in for a minute).  Limit changes keep the limiter state (the output can move at
        most ``accel_limit*dt`` per tick).  With ``ki = 0`` there is no integrator to absorb
        a gain change; the output limiter then bounds the transient.
        """
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        changes = {k: (v if k in self._BOOLS else float(v)) for k, v in changes.items()}
        uo_before = self._uo_at_last_inputs()
        cpp_was_on = self.cpp
        for k, v in changes.items():
            setattr(self, k, v)
        p = self.params()
        self.limiter.set_params(rate_limit_deg_s=p["rate_limit_deg_s"],
                                accel_limit_deg_s2=p["accel_limit_deg_s2"])
        self.preprocessor.set_params(**self._cpp_kwargs(p))
        if self.cpp and not cpp_was_on:
            cpp_switched_on(self)
        if any(k in changes for k in ("kp", "ki", "feedforward", "cpp")) and self.ki > 0:
            after = self._uo_at_last_inputs()
            target = bumpless_target(self, uo_before, after)
            if target is not None:
                self.ei += (target - after) / self.ki

    # -- state --------------------------------------------------------------------------
    def reset(self, y_deg: float, r_deg: float | None = None) -> None:
        """Hold at encoder position ``y_deg``: command = ``y_deg`` (unless ``r_deg`` given),
        integral zero, limiter output zero, CPP at the command with zero error."""
        y = float(y_deg)
        r = y if r_deg is None else float(r_deg)
        self.ei = 0.0
        self.braked = False             # (a reset starts after any bad-input ticks)
        self.limiter.reset(0.0)
        self.preprocessor.reset(r)
        self._last_r = r
        self._last_r_rate = 0.0
        self._last_y = y
        self._last_uo = 0.0
        self._last_u = 0.0

    @property
    def held_command_deg(self) -> float:
        """The last raw command (after :meth:`reset` the held encoder position)."""
        return self._last_r

    @property
    def last_output_deg_s(self) -> float:
        return self._last_u

    def step(self, r_deg: float, r_rate_deg_s: float, y_deg: float,
             offset_deg: float | None = None) -> tuple[float, AxisServoState]:
        """One servo tick: command ``r_deg`` (rate ``r_rate_deg_s``), encoder ``y_deg``;
        ``offset_deg``: the pointing correction included in ``r_deg`` (its rate is not fed
        forward, :class:`CommandPreprocessor`; ``r_rate_deg_s`` is the rate without it).

        Returns ``(u_deg_s, state)``; ``u_deg_s`` is the limited velocity command.
        To hold position, pass ``r_deg = held encoder position`` and ``r_rate_deg_s = 0``.
        Bad inputs (:func:`bad_inputs`): :func:`brake_on_bad_inputs`.
        """
        if bad_inputs(r_deg, r_rate_deg_s, y_deg, offset_deg):
            return brake_on_bad_inputs(self, r_deg, y_deg)
        if self.cpp:
            ref, ref_rate, cpp_limited, gain = self.preprocessor.step(r_deg,
                                                                      offset_deg=offset_deg)
        else:
            ref, ref_rate, cpp_limited, gain = r_deg, r_rate_deg_s, False, 0.0
        note_offset(self, offset_deg)
        e = ref - y_deg
        uo = self.kp * e + self.ki * self.ei
        if self.feedforward:
            uo += ref_rate
        u, rate_lim, acc_lim = self.limiter.step(uo, y_deg)
        if held_at_final_limit(self, e, r_deg, y_deg, uo):
            pass
        elif self.antiwindup:
            self.ei += self.dt_s * (e - self.kaw * (uo - u))          # eq 11.8, Fig. 11.11
        else:
            self.ei += self.dt_s * e
        self._last_r = r_deg
        self._last_r_rate = r_rate_deg_s
        self._last_y = y_deg
        self._last_uo = uo
        self._last_u = u
        self.braked = False             # (brake_on_bad_inputs)
        return u, AxisServoState(r_deg, ref, y_deg, 1000.0 * e, self.ei, u, uo,
                                 rate_lim, acc_lim, cpp_limited, gain)


# --------------------------------------------------------------------------------------------
# two axes
# --------------------------------------------------------------------------------------------

AXES = ("az", "el")


class PositionController:
    """Two independent SISO PI axis controllers (az, el), Ch. 1.2.

    ``common`` keyword arguments go to both axes; ``az`` / ``el`` dicts override per axis.
    """

    def __init__(self, dt_s: float = DEFAULT_DT_S, az: dict | None = None,
                 el: dict | None = None, az0_deg: float = 0.0, el0_deg: float = 45.0,
                 **common):
        self.dt_s = _check_dt(dt_s)
        self.az = PIAxisController(self.dt_s, y0_deg=az0_deg, **{**common, **(az or {})})
        self.el = PIAxisController(self.dt_s, y0_deg=el0_deg, **{**common, **(el or {})})

    def _axes(self, axis: str | None) -> tuple[PIAxisController, ...]:
        if axis is None:
            return (self.az, self.el)
        if axis not in AXES:
            raise ValueError(f"axis must be 'az', 'el' or None (got {axis!r})")
        return (getattr(self, axis),)

    def validate(self, changes: dict, axis: str | None = None) -> str | None:
        if axis is not None and axis not in AXES:
            return f"axis must be 'az', 'el' or None (got {axis!r})"
        for name, ctl in zip(AXES, (self.az, self.el)):
            if axis in (None, name):
                reason = ctl.validate(changes)
                if reason:
                    return f"{name}: {reason}"
        return None

    def set_params(self, axis: str | None = None, **changes) -> None:
        """Apply ``changes`` to one axis (``'az'``/``'el'``) or both (None), bumplessly.
        Validated for all target axes first; raises ValueError without changing anything."""
        reason = self.validate(changes, axis)
        if reason:
            raise ValueError(reason)
        for ctl in self._axes(axis):
            ctl.set_params(**changes)

    def reset(self, az_deg: float, el_deg: float) -> None:
        """Hold both axes at the given encoder positions."""
        self.az.reset(az_deg)
        self.el.reset(el_deg)

    def step(self, az_cmd_deg: float, el_cmd_deg: float, az_rate_cmd_deg_s: float,
             el_rate_cmd_deg_s: float, az_enc_deg: float, el_enc_deg: float
             ) -> tuple[float, float, tuple[AxisServoState, AxisServoState]]:
        """One tick for both axes. Returns ``(u_az_deg_s, u_el_deg_s, (state_az, state_el))``."""
        u_az, s_az = self.az.step(az_cmd_deg, az_rate_cmd_deg_s, az_enc_deg)
        u_el, s_el = self.el.step(el_cmd_deg, el_rate_cmd_deg_s, el_enc_deg)
        return u_az, u_el, (s_az, s_el)

    def step_sample(self, sample, az_enc_deg: float, el_enc_deg: float):
        """Like :meth:`step` with a ``TrajectorySample`` (core.trajectory) as the command."""
        return self.step(sample.az_deg, sample.el_deg, sample.az_rate_deg_s,
                         sample.el_rate_deg_s, az_enc_deg, el_enc_deg)
