"""Geometry and drive limits of a track: azimuth cable wrap, elevation limits, zenith keyhole.

The drive limits are those of the book's 34-m antenna (rate 0.8 deg/s, acceleration 0.4 deg/s^2,
Fig. 3.7 / Ch. 11.1); they act on the velocity command in the plant, so a command that exceeds
them makes the servo saturate (windup, Ch. 11.1.2) and lose the target.  This module turns a
source (:mod:`antenna_pointing.core.targets`) and a requested window into a command Profile that
respects all limits:

1. **Visibility** (:func:`visible_intervals`): samples with ``el_min_deg <= el <= el_max_deg``;
   a target outside the limits for the WHOLE window is refused (:class:`TrackRefused` with the
   reason and the maximum elevation reached).  The first visible interval is tracked; before it
   the command holds the acquisition (rise) point, after it the set point (pre-positioning).
2. **Cable wrap** (:func:`choose_wrap`): the source azimuth (0..360) is unwrapped continuously over
   the visible interval and shifted by the multiple of 360 deg for which the WHOLE pass lies inside
   ``[az_min_deg + margin, az_max_deg - margin]`` (e.g. -270..+270).  Among several valid branches
   the one closest to the current antenna azimuth (shortest slew to acquisition) wins, ties by the
   larger limit margin.  No branch -> refused (azimuth span too large for the wrap).  A source
   still up at the window's end is followed past it (:func:`_rest_of_pass_az`) and the branch
   must hold the rest of its pass too (else the window's part alone is used).
3. **Zenith keyhole** (:func:`plan_axis`): if the target needs more than ``plan_margin`` times the
   rate or acceleration limit of an axis (high passes: ``az_rate ~ w / cos(el)``), that axis is
   re-planned as the trajectory within the limits that minimizes the maximum pointing error, by
   linear programming (``scipy.optimize.linprog``, HiGHS) on a grid of step ``dt_s`` with
   piecewise-constant acceleration (exact double integrator)::

       x[k+1] = x[k] + h v[k] + h^2/2 a[k],  v[k+1] = v[k] + h a[k]
       |v| <= plan_margin*rate_limit, |a| <= plan_margin*accel_limit, x inside the wrap / el limits
       stage 1: minimize s   s.t.  w[k] |x[k] - r[k]| <= s      (w = cos(el) for az, 1 for el)
       stage 2: s <= s*(1 + 1e-6) + 1e-9,
                minimize sum w[k] (|x[k] - r[k]| + 0.1 s |v[k] - r_rate[k]|)

   and the plan is trimmed to the nodes where it leaves the target (position or rate): there
   the exact source is commanded (between the nodes the plan's quadratic pieces would miss a
   trackable target by up to 30 mdeg at the 0.9-s grid of an hour's window).

   ``w[k] |x - r|`` is the small-angle cross-elevation (az) or elevation pointing error; the true
   great-circle error (``erfa.seps``) between target and plan is reported as ``max_error_mdeg``
   and ``rms_error_mdeg`` (the unavoidable error of the keyhole).  The LP window is the interval
   where the limits are exceeded, padded by ``keyhole_pad_s`` (and clipped to the pass); interior
   window ends match the target's position and rate, so the plan joins the exact source smoothly.
   A rise or set inside the window is entered and left at rest (the command holds the rise /
   set point before / after it): the same LP from rest at the rise point onto the target's
   state (over 4 v/a + 10 s), and from the target's state to rest at the set point, or the
   keyhole plan itself where it reaches that end (a rate step there made the servo overshoot
   the set point by v^2/2a, past ``el_max_deg`` when that limit ended the interval).
   The axes are planned separately (elevation is usually within its limits and tracked exactly);
   a joint az/el plan (raising el towards the zenith during the az swing) could reduce the error
   further and is not done.

:func:`plan_track` does all of this and returns a :class:`TrackPlan` whose ``profile`` is the
command Profile (``sample(t_s)``, exact source outside the keyhole, planned piecewise-quadratic
trajectory with its own rate/acceleration inside).

Node use (trajectory_predict, see :mod:`antenna_pointing.core.targets` for the parameters):
``plan_track(source, 0, window_s, TrackLimits(...), current_az_deg=encoder_az)`` on TRACK;
``TrackRefused`` -> ``SetMode`` response ``accepted=False, reason=str(exc)``, old target kept;
``slew_time_s`` gives the "time to target" feedback, :func:`great_circle_deg` the on-target test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import erfa
import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from .trajectory import Profile, TrajectorySample

#: a plan node this close to the target (weighted, deg) is on it (see plan_axis)
TRIM_TOL_DEG = 1e-6
TRIM_TOL_DEG_S = 1e-5
#: a re-plan's start command this far off the target (deg, deg/s; unweighted) is planned from
#: (plan_track ``start_state``), and a rise / set rate above START_TOL_DEG_S is planned from /
#: to rest: 1 mdeg, 1 mdeg/s (a sidereal re-plan's command is on the target)
START_TOL_DEG = 1e-3
START_TOL_DEG_S = 1e-3
#: the step (s) at which a plan's error against the target is evaluated between the nodes
ERROR_STEP_S = 0.1
#: plan_axis stage 2: weight of the rate error against the position error (s)
RATE_PENALTY_S = 0.1

__all__ = ["TrackLimits", "TrackRefused", "WrapChoice", "AxisPlan", "TrackPlan", "PlannedTrack",
           "unwrap_az_deg", "choose_wrap", "visible_intervals", "plan_axis", "plan_track",
           "great_circle_deg", "slew_time_s", "wrap_violations", "SlewRoute", "SlewPlan",
           "AcquisitionRoute", "plan_slew"]

_D2R = math.pi / 180.0


class TrackRefused(ValueError):
    """A track request that cannot be honoured; ``str(exc)`` is the reason."""


@dataclass
class TrackLimits:
    """Wrap range, elevation limits and drive limits (34-m values, Fig. 3.7)."""

    az_min_deg: float = -270.0
    az_max_deg: float = 270.0
    el_min_deg: float = 6.0
    el_max_deg: float = 90.0
    az_rate_limit_deg_s: float = 0.8
    el_rate_limit_deg_s: float = 0.8
    az_accel_limit_deg_s2: float = 0.4
    el_accel_limit_deg_s2: float = 0.4
    plan_margin: float = 0.9
    wrap_margin_deg: float = 0.0

    def __post_init__(self):
        reason = self._check(self._values())
        if reason:
            raise ValueError(reason)

    def _values(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @staticmethod
    def _check(v: dict) -> str | None:
        for k, x in v.items():
            if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(x):
                return f"{k} must be a finite number (got {x!r})"
        if not v["az_min_deg"] < v["az_max_deg"]:
            return f"az_min_deg must be < az_max_deg (got {v['az_min_deg']}, {v['az_max_deg']})"
        if v["az_max_deg"] - v["az_min_deg"] > 720.0:
            return "cable wrap range must not exceed 720 deg"
        if not -5.0 <= v["el_min_deg"] < v["el_max_deg"] <= 95.0:
            return (f"need -5 <= el_min_deg < el_max_deg <= 95 (got {v['el_min_deg']}, "
                    f"{v['el_max_deg']})")
        for k in ("az_rate_limit_deg_s", "el_rate_limit_deg_s", "az_accel_limit_deg_s2",
                  "el_accel_limit_deg_s2"):
            if v[k] <= 0:
                return f"{k} must be > 0 (got {v[k]})"
        if not 0.1 <= v["plan_margin"] <= 1.0:
            return f"plan_margin must be in [0.1, 1] (got {v['plan_margin']})"
        if not 0.0 <= v["wrap_margin_deg"] < 0.5 * (v["az_max_deg"] - v["az_min_deg"]):
            return f"wrap_margin_deg must be >= 0 and < half the wrap range"
        return None

    def validate(self, changes: dict) -> str | None:
        unknown = set(changes) - set(self._values())
        if unknown:
            return f"unknown limit(s): {', '.join(sorted(unknown))}"
        return self._check({**self._values(), **changes})

    def set_params(self, **changes) -> None:
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        for k, v in changes.items():
            setattr(self, k, float(v))


def clamped_cos_el(el_deg: float) -> float:
    """cos(el) held at least 0.05 in magnitude, with its sign: xel / cos(el) does not blow up
    near the zenith, and beyond it (over the top) XEL keeps its sign."""
    c = math.cos(math.radians(el_deg))
    return math.copysign(max(abs(c), 0.05), c)


def great_circle_deg(az1_deg, el1_deg, az2_deg, el2_deg):
    """Angle between two az/el directions (deg), ``erfa.seps``."""
    return np.degrees(erfa.seps(np.asarray(az1_deg) * _D2R, np.asarray(el1_deg) * _D2R,
                                np.asarray(az2_deg) * _D2R, np.asarray(el2_deg) * _D2R))


def unwrap_az_deg(az_deg) -> np.ndarray:
    """Continuous azimuth (no 360-deg jumps), starting on the branch of the first sample."""
    return np.unwrap(np.asarray(az_deg, dtype=float), period=360.0)


@dataclass
class WrapChoice:
    offset_deg: float          # added to the continuous source azimuth
    az_start_deg: float        # the window's first and last az on the chosen branch
    az_end_deg: float
    az_lo_deg: float           # extremes of the pass on the chosen branch (in plan_track: the
    az_hi_deg: float           # window and the rest of the pass looked ahead)
    margin_deg: float          # smallest distance to a wrap limit (of those extremes)
    n_candidates: int


def choose_wrap(az_unwrapped_deg, limits: TrackLimits, current_az_deg: float | None = None,
                n_window: int | None = None) -> WrapChoice:
    """Choose the 360-deg branch keeping the whole pass inside the wrap (see module doc);
    ``n_window``: the first samples that are the window (``az_end_deg`` is its last)."""
    az = np.asarray(az_unwrapped_deg, dtype=float)
    lo, hi = float(np.min(az)), float(np.max(az))
    m = limits.wrap_margin_deg
    wlo, whi = limits.az_min_deg + m, limits.az_max_deg - m
    cands = []
    for k in range(-3, 4):
        off = 360.0 * k
        if lo + off >= wlo - 1e-9 and hi + off <= whi + 1e-9:
            margin = min(lo + off - limits.az_min_deg, limits.az_max_deg - (hi + off))
            slew = abs(az[0] + off - current_az_deg) if current_az_deg is not None else 0.0
            cands.append((slew, -margin, off, margin))
    if not cands:
        raise TrackRefused(f"azimuth span {hi - lo:.1f} deg of the track does not fit the cable "
                           f"wrap [{limits.az_min_deg:g}, {limits.az_max_deg:g}] deg "
                           f"(margin {m:g} deg)")
    cands.sort()
    _, _, off, margin = cands[0]
    end = az[-1] if n_window is None else az[n_window - 1]
    return WrapChoice(off, float(az[0] + off), float(end + off), lo + off, hi + off,
                      float(margin), len(cands))


def wrap_violations(az_deg, limits: TrackLimits) -> int:
    """Number of samples outside the cable-wrap range."""
    az = np.asarray(az_deg, dtype=float)
    return int(np.count_nonzero((az < limits.az_min_deg) | (az > limits.az_max_deg)))


def visible_intervals(t_s, el_deg, el_min_deg: float, el_max_deg: float = 90.0
                      ) -> list[tuple[int, int]]:
    """Index ranges ``[i0, i1]`` (inclusive) of consecutive samples inside the el limits."""
    ok = (np.asarray(el_deg) >= el_min_deg) & (np.asarray(el_deg) <= el_max_deg)
    out, i, n = [], 0, len(ok)
    while i < n:
        if ok[i]:
            j = i
            while j + 1 < n and ok[j + 1]:
                j += 1
            out.append((i, j))
            i = j + 1
        else:
            i += 1
    return out


def slew_time_s(az_from_deg: float, el_from_deg: float, az_to_deg: float, el_to_deg: float,
                limits: TrackLimits) -> float:
    """Time of a rest-to-rest time-optimal slew (trapezoidal rate profile per axis; the slower
    axis counts)."""
    def axis(d, v, a):
        d = abs(d)
        return d / v + v / a if d >= v * v / a else 2.0 * math.sqrt(d / a)
    return max(axis(az_to_deg - az_from_deg, limits.az_rate_limit_deg_s,
                    limits.az_accel_limit_deg_s2),
               axis(el_to_deg - el_from_deg, limits.el_rate_limit_deg_s,
                    limits.el_accel_limit_deg_s2))


def _trapezoid(d: float, v: float, a: float):
    """A rest-to-rest time-optimal move of ``d`` at rate limit ``v`` and acceleration limit
    ``a``: ``(duration, f)``, ``f(t) -> (x, rate, accel)`` for ``t`` in ``[0, duration]``
    (held at ``d`` after it)."""
    s = 1.0 if d >= 0.0 else -1.0
    d = abs(d)
    if d == 0.0:
        return 0.0, lambda t: (0.0, 0.0, 0.0)
    if d >= v * v / a:
        t1, vp = v / a, v
        T = d / v + v / a
    else:
        t1 = math.sqrt(d / a)
        vp, T = a * t1, 2.0 * t1

    def f(t: float):
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= T:
            return s * d, 0.0, 0.0
        if t < t1:
            return s * 0.5 * a * t * t, s * a * t, s * a
        if t <= T - t1:
            return s * (0.5 * a * t1 * t1 + vp * (t - t1)), s * vp, 0.0
        r = T - t
        return s * (d - 0.5 * a * r * r), s * a * r, -s * a
    return T, f


class SlewRoute(Profile):
    """A rest-to-rest slew through waypoints (:func:`plan_slew`, the Sun avoidance): leg by
    leg from ``start`` through each ``(az, el)`` of ``waypoints``, both axes of a leg starting
    together, each on its own trapezoidal rate profile within ``margin`` of the drive limits
    (the controller follows it with the feed-forward of its rates and accelerations); the last
    point is held after the last leg. ``delay_s``: the start point is held that long first
    (the braking of a moving antenna onto it, :func:`plan_slew`'s caller); ``duration_s``
    includes it, :meth:`path` does not (the route's own legs)."""

    name = "slew_route"

    def __init__(self, start: tuple[float, float], waypoints, limits: TrackLimits,
                 margin: float = 1.0):
        self.start = (float(start[0]), float(start[1]))
        self.waypoints = [(float(a), float(e)) for a, e in waypoints]
        if not self.waypoints:
            raise ValueError("a slew route needs at least one waypoint")
        va, aa = margin * limits.az_rate_limit_deg_s, margin * limits.az_accel_limit_deg_s2
        ve, ae = margin * limits.el_rate_limit_deg_s, margin * limits.el_accel_limit_deg_s2
        self.legs = []                  # (t0, (az0, el0), f_az, f_el)
        t, here = 0.0, self.start
        for p in self.waypoints:
            Ta, fa = _trapezoid(p[0] - here[0], va, aa)
            Te, fe = _trapezoid(p[1] - here[1], ve, ae)
            self.legs.append((t, here, fa, fe))
            t += max(Ta, Te)
            here = p
        self.legs_s = t
        self.delay_s = 0.0

    @property
    def duration_s(self) -> float:
        return self.delay_s + self.legs_s

    def sample(self, t_s: float) -> TrajectorySample:
        return self._legs_sample(t_s - self.delay_s)

    def _legs_sample(self, t_s: float) -> TrajectorySample:
        if t_s >= self.legs_s:
            return TrajectorySample(*self.waypoints[-1])
        if t_s <= 0.0:
            return TrajectorySample(*self.start)
        leg = self.legs[0]
        for lg in self.legs:
            if lg[0] <= t_s:
                leg = lg
        t0, (az0, el0), fa, fe = leg
        xa, va, aa = fa(t_s - t0)
        xe, ve, ae = fe(t_s - t0)
        return TrajectorySample(az0 + xa, el0 + xe, va, ve, aa, ae)

    def path(self, step_s: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, az, el)`` of the route's legs (from their start, without ``delay_s``) every
        ``step_s`` and at their end."""
        t = np.append(np.arange(0.0, self.legs_s, step_s), self.legs_s)
        pts = [self._legs_sample(float(x)) for x in t]
        return t, np.array([p.az_deg for p in pts]), np.array([p.el_deg for p in pts])


class AcquisitionRoute(Profile):
    """A track (or a held point) entered along a :class:`SlewRoute`: the route while
    ``t_s < acquisition_s`` (its duration), the profile itself from then on. The Sun avoidance
    of trajectory_predict uses it when the direct acquisition slew from the antenna onto a
    target would cross the zone. Everything else (``t_los_s``, ``grid_step_s``,
    ``target_sample`` ...) is the profile's own."""

    def __init__(self, route: SlewRoute, profile: Profile, name: str = ""):
        self.route, self.profile = route, profile
        self.name = getattr(profile, "name", "track")
        #: where the route goes (``plan_slew``'s name of it)
        self.route_name = name
        self.acquisition_s = float(route.duration_s)

    def sample(self, t_s: float) -> TrajectorySample:
        if t_s < self.acquisition_s:
            return self.route.sample(t_s)
        return self.profile.sample(t_s)

    def target_sample(self, t_s: float) -> TrajectorySample:
        f = getattr(self.profile, "target_sample", self.profile.sample)
        return f(t_s)

    def __getattr__(self, name):
        if name in ("route", "profile"):        # (not set yet: copy, pickle)
            raise AttributeError(name)
        return getattr(self.profile, name)


@dataclass
class SlewPlan:
    """:func:`plan_slew`'s answer: the route taken (``waypoints`` ``[]``: the direct slew),
    its name, its duration, and why each route tried before it was refused; ``fallback``:
    no route passed ``clear``, this one is ``fallback``'s best, its ``score``."""
    name: str
    waypoints: list
    route: SlewRoute
    refused: dict = field(default_factory=dict)
    fallback: bool = False
    score: float | None = None


def plan_slew(start: tuple[float, float], end: tuple[float, float], limits: TrackLimits,
              clear, via_el_deg=(), via_az_deg=(), step_s: float = 1.0,
              fallback=None) -> SlewPlan:
    """The first slew from ``start`` to ``end`` (az, el deg) whose path ``clear(t, az, el)``
    passes (None; else the reason): the direct slew (both axes at once at the full drive
    limits, as the position controller slews to a held point), then, commanded as a
    :class:`SlewRoute` within ``limits.plan_margin`` of the limits, elevation first, azimuth
    first, over or under at each of ``via_el_deg`` (EL there, AZ, EL to the end) and beside
    at each of ``via_az_deg`` (AZ there, EL, AZ to the end; inside the wrap); of those that
    pass, the shortest. ``fallback(t, az, el)``, if given, is called on each path ``clear``
    refused, right after it (it may reuse what ``clear`` computed): its score, None if not
    even a fallback; when no route passes ``clear``, the highest-scored one (the shorter on a
    tie) is returned, ``fallback`` True (the Sun move-off from inside the zone: the route
    keeping farthest from the Sun, not the first, review helper-163 F1). ``TrackRefused``
    with every route's reason if none passes either."""
    (az0, el0), (az1, el1) = start, end
    routes = [("direct", [], 1.0), ("elevation first", [(az0, el1), (az1, el1)],
                                    limits.plan_margin),
              ("azimuth first", [(az1, el0), (az1, el1)], limits.plan_margin)]
    for e in via_el_deg:
        if limits.el_min_deg <= e <= limits.el_max_deg:
            routes.append((f"via elevation {e:.1f} deg",
                           [(az0, e), (az1, e), (az1, el1)], limits.plan_margin))
    for a in via_az_deg:
        if limits.az_min_deg <= a <= limits.az_max_deg:
            routes.append((f"via azimuth {a:.1f} deg",
                           [(a, el0), (a, el1), (az1, el1)], limits.plan_margin))
    refused, ok, fall = {}, [], []
    for name, pts, margin in routes:
        route = SlewRoute(start, pts or [end], limits, margin)
        path = route.path(step_s)
        reason = clear(*path)
        if reason is None:
            if name == "direct":
                return SlewPlan(name, [], route, refused)
            ok.append((route.duration_s, name, pts, route))
        else:
            refused[name] = reason
            score = None if fallback is None or ok else fallback(*path)
            if score is not None:
                fall.append((-score, route.duration_s, name, pts, route))
    if not ok and fall:
        neg, _, name, pts, route = min(fall, key=lambda x: x[:2])
        return SlewPlan(name, pts, route, refused, fallback=True, score=-neg)
    if not ok:
        raise TrackRefused("no slew path stays clear: " + "; ".join(
            f"{k}: {r}" for k, r in refused.items()))
    _, name, pts, route = min(ok, key=lambda x: x[0])
    return SlewPlan(name, pts, route, refused)


# ------------------------------------------------------------------------------------------
# keyhole planning
# ------------------------------------------------------------------------------------------

@dataclass
class AxisPlan:
    """Piecewise-constant-acceleration trajectory on ``t0_s + k*h`` (nodes x, v; a per step)."""
    t0_s: float
    h_s: float
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    max_weighted_error_deg: float

    @property
    def t_end_s(self) -> float:
        return self.t0_s + self.h_s * (len(self.x) - 1)

    def at(self, t_s: float) -> tuple[float, float, float]:
        k = int(math.floor((t_s - self.t0_s) / self.h_s))
        k = min(max(k, 0), len(self.a) - 1)
        tau = t_s - (self.t0_s + k * self.h_s)
        a = self.a[k]
        return (float(self.x[k] + self.v[k] * tau + 0.5 * a * tau * tau),
                float(self.v[k] + a * tau), float(a))

    def at_array(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t_s, dtype=float)
        k = np.clip(np.floor((t - self.t0_s) / self.h_s).astype(int), 0, len(self.a) - 1)
        tau = t - (self.t0_s + k * self.h_s)
        a = self.a[k]
        return self.x[k] + self.v[k] * tau + 0.5 * a * tau * tau, self.v[k] + a * tau, a


def plan_axis(t0_s: float, h_s: float, r, r_rate0: float, weight, rate_limit: float,
              accel_limit: float, x_min: float, x_max: float, end_state=None,
              r_rate=None, start_state=None) -> AxisPlan:
    """Minimax-error trajectory within rate/accel/position limits (two-stage LP, module doc).

    ``r``: target on the grid; the plan starts at ``r[0]`` with rate ``clip(r_rate0)``;
    ``end_state = (x, v)`` fixes the last node (None = free; ``(None, v)``: its rate only);
    ``r_rate``: the target's rate at the nodes (stage 2 then also keeps the plan's rate on it
    where it can); ``start_state = (x, v)`` starts the plan there instead (the command of a
    plan being replaced, off the target in its keyhole; or at rest at a rise point).  Raises
    TrackRefused if infeasible.  The plan is trimmed to where it leaves the target (below).
    """
    r = np.asarray(r, dtype=float)
    w = np.maximum(np.asarray(weight, dtype=float), 1e-6)
    n = len(r)
    if n < 3:
        raise ValueError("plan_axis needs at least 3 grid points")
    h = float(h_s)
    nx, nv, na = n, n, n - 1
    ix, iv, ia, i_s = 0, n, 2 * n, 3 * n - 1
    nvar = 3 * n           # x, v, a, s
    # equalities: dynamics (2(n-1) rows) + initial (2) + optional end (2)
    k = np.arange(n - 1)
    rows = np.concatenate([k, k, k, k, (n - 1) + k, (n - 1) + k, (n - 1) + k])
    cols = np.concatenate([ix + k + 1, ix + k, iv + k, ia + k, iv + k + 1, iv + k, ia + k])
    vals = np.concatenate([np.ones(n - 1), -np.ones(n - 1), -h * np.ones(n - 1),
                           -0.5 * h * h * np.ones(n - 1), np.ones(n - 1), -np.ones(n - 1),
                           -h * np.ones(n - 1)])
    m0 = 2 * (n - 1)
    rows = np.concatenate([rows, [m0, m0 + 1]])
    cols = np.concatenate([cols, [ix, iv]])
    vals = np.concatenate([vals, [1.0, 1.0]])
    x0, v0 = (r[0], r_rate0) if start_state is None else start_state
    beq = [np.zeros(2 * (n - 1)), [float(x0), float(np.clip(v0, -rate_limit, rate_limit))]]
    neq = m0 + 2
    if end_state is not None and end_state[0] is None:       # the end's rate only
        rows = np.concatenate([rows, [neq]])
        cols = np.concatenate([cols, [iv + n - 1]])
        vals = np.concatenate([vals, [1.0]])
        beq.append([float(np.clip(end_state[1], -rate_limit, rate_limit))])
        neq += 1
    elif end_state is not None:
        rows = np.concatenate([rows, [neq, neq + 1]])
        cols = np.concatenate([cols, [ix + n - 1, iv + n - 1]])
        vals = np.concatenate([vals, [1.0, 1.0]])
        beq.append([end_state[0], float(np.clip(end_state[1], -rate_limit, rate_limit))])
        neq += 2
    beq = np.concatenate(beq)
    bounds = ([(x_min, x_max)] * nx + [(-rate_limit, rate_limit)] * nv
              + [(-accel_limit, accel_limit)] * na)

    def solve(c, A_eq, b_eq, A_ub, b_ub, bnds):
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bnds, method="highs")
        if res.status != 0:
            raise TrackRefused(f"keyhole planning failed: {res.message}")
        return res.x

    # stage 1: variables [x, v, a, s]
    A_eq1 = sparse.csr_matrix((vals, (rows, cols)), shape=(neq, nvar))
    kk = np.arange(n)
    A_ub1 = sparse.csr_matrix((np.concatenate([w, -np.ones(n), -w, -np.ones(n)]),
                               (np.concatenate([kk, kk, n + kk, n + kk]),
                                np.concatenate([ix + kk, np.full(n, i_s), ix + kk,
                                                np.full(n, i_s)]))), shape=(2 * n, nvar))
    b_ub1 = np.concatenate([w * r, -w * r])
    c1 = np.zeros(nvar)
    c1[i_s] = 1.0
    z = solve(c1, A_eq1, beq, A_ub1, b_ub1, bounds + [(0.0, None)])
    s_opt = float(z[i_s])
    # stage 2: variables [x, v, a, s, d, dv]; d >= |x - r|, s <= s_opt(1+1e-6)+1e-9, and with
    # the target rates dv >= |v - r_rate| at a small cost (RATE_PENALTY_S): matching the
    # positions at the nodes alone left the node velocities free, and the plan zigzagged
    # between the nodes on the target (v off by +-0.14 deg/s, 30 mdeg between the nodes)
    rr = None if r_rate is None else np.asarray(r_rate, dtype=float)
    nd = n if rr is not None else 0
    nvar2 = nvar + n + nd
    id_, idv = nvar, nvar + n
    A_eq2 = sparse.hstack([A_eq1, sparse.csr_matrix((neq, n + nd))]).tocsr()

    def abs_rows(i_var: int, i_bound: int):
        """Rows of var - bound <= ref and -var - bound <= -ref (bound >= |var - ref|)."""
        return sparse.csr_matrix(
            (np.concatenate([np.ones(n), -np.ones(n), -np.ones(n), -np.ones(n)]),
             (np.concatenate([kk, kk, n + kk, n + kk]),
              np.concatenate([i_var + kk, i_bound + kk, i_var + kk, i_bound + kk]))),
            shape=(2 * n, nvar2))
    blocks = [sparse.hstack([A_ub1, sparse.csr_matrix((2 * n, n + nd))]), abs_rows(ix, id_)]
    b_ub2 = [b_ub1, r, -r]
    if rr is not None:
        blocks.append(abs_rows(iv, idv))
        b_ub2 += [rr, -rr]
    A_ub2 = sparse.vstack(blocks).tocsr()
    b_ub2 = np.concatenate(b_ub2)
    c2 = np.zeros(nvar2)
    c2[id_:id_ + n] = w * h
    if rr is not None:
        c2[idv:] = w * h * RATE_PENALTY_S
    z = solve(c2, A_eq2, beq, A_ub2, b_ub2,
              bounds + [(0.0, s_opt * (1 + 1e-6) + 1e-9)] + [(0.0, None)] * (n + nd))
    x, v, a = z[ix:ix + n], z[iv:iv + n], z[ia:ia + n - 1]
    # where the plan lies on the target at its nodes (the padding of the LP window, often the
    # whole pass), the exact source is commanded: between the nodes the piecewise-constant
    # acceleration missed it by up to 30 mdeg at h = 0.9 s (more than the X-band beam).  The
    # plan keeps the span from the node before the first one off the target to the node after
    # the last one.
    miss = w * np.abs(x - r) > TRIM_TOL_DEG
    if rr is not None:
        miss |= np.abs(v - rr) > TRIM_TOL_DEG_S
    off = np.flatnonzero(miss)
    k0, k1 = (0, n - 1) if not off.size else (max(int(off[0]) - 1, 0),
                                                min(int(off[-1]) + 1, n - 1))
    if k1 - k0 < 1:
        k0, k1 = 0, n - 1
    x, v, a = x[k0:k1 + 1], v[k0:k1 + 1], a[k0:k1]
    # the LP solution is feasible to ~1e-9; clip tiny excursions so the limits hold exactly
    return AxisPlan(float(t0_s) + k0 * h, h, x, np.clip(v, -rate_limit, rate_limit),
                    np.clip(a, -accel_limit, accel_limit), s_opt)


# ------------------------------------------------------------------------------------------
# the track
# ------------------------------------------------------------------------------------------

#: a plan covers the instants this close (s) to its first and last node (the set point is
#: a plan's last node: the float sum of the nodes missed it by an ulp, review helper-74)
SEGMENT_TOL_S = 1e-9


class PlannedTrack(Profile):
    """Command Profile of a :class:`TrackPlan`: the source on the chosen wrap branch, the
    keyhole plan where planned, holding the rise/set point outside the visible interval
    (``out_of_coverage = True`` there)."""

    name = "track"

    def __init__(self, source, t_grid, az_ref_deg, t_aos_s: float, t_los_s: float,
                 az_plan=None, el_plan=None):
        self.source = source
        self.name = getattr(source, "name", "track")
        self._t = np.asarray(t_grid, dtype=float)
        self._az_ref = np.asarray(az_ref_deg, dtype=float)
        self.t_aos_s, self.t_los_s = float(t_aos_s), float(t_los_s)
        #: spacing of the planning grid (s): the true rise and set lie up to a step outside
        self.grid_step_s = float(self._t[1] - self._t[0]) if len(self._t) > 1 else 0.0
        # each axis: its plans (an AxisPlan, a list of them, or None), in time order; az_plan
        # / el_plan: the longest (the keyhole's; the others join the rise / set point)
        self.segments: list[tuple[str, AxisPlan]] = []
        for ax, plans in (("az", az_plan), ("el", el_plan)):
            plans = [] if plans is None else [plans] if isinstance(plans, AxisPlan) else plans
            self.segments += [(ax, q) for q in plans]
            setattr(self, f"{ax}_plan", max(plans, key=lambda q: q.t_end_s - q.t0_s)
                    if plans else None)
        self._aos = self._inside(self.t_aos_s)
        self._los = self._inside(self.t_los_s)

    def _inside(self, t: float) -> TrajectorySample:
        s = self.source.sample(t)
        ref = float(np.interp(t, self._t, self._az_ref))
        s.az_deg += 360.0 * round((ref - s.az_deg) / 360.0)
        for ax, plan in self.segments:
            if plan.t0_s - SEGMENT_TOL_S <= t <= plan.t_end_s + SEGMENT_TOL_S:
                x, v, a = plan.at(t)
                setattr(s, f"{ax}_deg", x)
                setattr(s, f"{ax}_rate_deg_s", v)
                setattr(s, f"{ax}_accel_deg_s2", a)
        return s

    def sample(self, t_s: float) -> TrajectorySample:
        if t_s < self.t_aos_s:
            return TrajectorySample(self._aos.az_deg, self._aos.el_deg, out_of_coverage=True)
        if t_s > self.t_los_s:
            return TrajectorySample(self._los.az_deg, self._los.el_deg, out_of_coverage=True)
        return self._inside(t_s)

    def sample_array(self, t_s) -> np.ndarray:
        """:meth:`sample` at many times at once, as an (n, 6) array (az, el, az_rate, el_rate,
        az_accel, el_accel): the same arithmetic in one vectorized source evaluation, for batch
        runs over a whole pass (a test holds it equal to :meth:`sample`)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        out = np.zeros((len(t), 6))
        before, after = t < self.t_aos_s, t > self.t_los_s
        out[before, 0], out[before, 1] = self._aos.az_deg, self._aos.el_deg
        out[after, 0], out[after, 1] = self._los.az_deg, self._los.el_deg
        inside = ~(before | after)
        ti = t[inside]
        if ti.size:
            s = self.source.evaluate(ti)
            ref = np.interp(ti, self._t, self._az_ref)
            cols = [s.az_deg + 360.0 * np.round((ref - s.az_deg) / 360.0), s.el_deg,
                    s.az_rate_deg_s, s.el_rate_deg_s, s.az_accel_deg_s2, s.el_accel_deg_s2]
            for ax, plan in self.segments:
                i = 0 if ax == "az" else 1
                m = (plan.t0_s - SEGMENT_TOL_S <= ti) & (ti <= plan.t_end_s + SEGMENT_TOL_S)
                if m.any():
                    x, v, a = plan.at_array(ti[m])
                    for j, val in zip((i, 2 + i, 4 + i), (x, v, a)):
                        cols[j] = np.array(cols[j], dtype=float)
                        cols[j][m] = val
            out[inside] = np.column_stack(cols)
        return out

    def target_array(self, t_s) -> np.ndarray:
        """:meth:`target_sample` at many times: an (n, 2) array of az (on the branch), el."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        s = self.source.evaluate(t)
        ref = np.interp(t, self._t, self._az_ref)
        return np.column_stack([s.az_deg + 360.0 * np.round((ref - s.az_deg) / 360.0),
                                s.el_deg])

    def target_sample(self, t_s: float) -> TrajectorySample:
        """The exact source on the chosen branch (no keyhole plan), for error evaluation."""
        s = self.source.sample(t_s)
        ref = float(np.interp(t_s, self._t, self._az_ref))
        s.az_deg += 360.0 * round((ref - s.az_deg) / 360.0)
        return s


@dataclass
class TrackPlan:
    profile: PlannedTrack
    wrap: WrapChoice
    t_aos_s: float
    t_los_s: float
    max_el_deg: float
    keyhole: bool                       # an axis was re-planned
    planned_axes: tuple[str, ...]
    required_max_rate_deg_s: dict       # target's peak |rate| per axis over the pass
    required_max_accel_deg_s2: dict
    max_error_mdeg: float               # great-circle plan vs target (unavoidable), max (grid
    #                                     nodes, and each plan at ERROR_STEP_S between them)
    rms_error_mdeg: float               # (at the grid nodes)
    notes: str = ""
    t_grid_s: np.ndarray = field(default=None, repr=False)


#: the coarsest planning grid (s) for a window whose target rises above
#: KEYHOLE_CHECK_EL_DEG: fine enough to see the shortest zenith keyhole (a LEO pass 0.2 deg
#: from the zenith exceeds the 34-m rate limit for about 8 s)
KEYHOLE_GRID_S = 2.0
#: elevation (deg) above which a long window is planned on the KEYHOLE_GRID_S grid ...
KEYHOLE_CHECK_EL_DEG = 80.0
#: ... when the target is fast (a peak elevation rate above this, deg/s: a satellite; the
#: sidereal rate is 0.0042 deg/s)
KEYHOLE_FAST_EL_RATE_DEG_S = 0.05


def _edge_nodes(rate_deg_s: float, vmax: float, amax: float, dt_s: float) -> int:
    """Grid steps of a rise / set plan onto / off the target's rate from rest: 4 v/a + 10 s,
    at least 2 (plan_axis needs 3 nodes: a day's window has a 21.6-s grid)."""
    return max(2, int(math.ceil((4.0 * min(abs(rate_deg_s), vmax) / amax + 10.0) / dt_s)))


def _plan_range(tv, dt_s: float, r, rate, wgt, vmax: float, amax: float, lo: float,
                hi: float, j0: int, j1: int, start_state, end_at_rest: bool):
    """:func:`plan_axis` over the nodes ``j0..j1`` of a pass's grid: from ``start_state``
    (None: the target's state at ``j0``), onto the target's state at ``j1`` (the pass's last
    node: free, or at rest with ``end_at_rest``, where the plan stops). Too short to get there
    within the limits: widened (later ``j1``; an earlier ``j0`` for an end at rest) until it
    is, else TrackRefused. Returns ``(plan, j0, j1)``."""
    L = len(tv)
    if L < 3:
        raise TrackRefused("a pass of fewer than 3 planning steps cannot be planned")
    j1 = max(j1, min(L - 1, j0 + 2))
    j0 = min(j0, j1 - 2)
    while True:
        if j1 < L - 1:
            end = (r[j1], rate[j1])
        else:
            # at rest where the plan stops (the set point is held from there): pinned to the
            # target's set point as well, a keyhole plan reaching the set had 5x its error
            # (review helper-74)
            end = (None, 0.0) if end_at_rest else None
        try:
            return plan_axis(tv[j0], dt_s, r[j0:j1 + 1], rate[j0], wgt[j0:j1 + 1], vmax, amax,
                             lo, hi, end, r_rate=rate[j0:j1 + 1], start_state=start_state
                             ), j0, j1
        except TrackRefused:
            grow = max(j1 - j0, 10)
            if j1 < L - 1:
                j1 = min(L - 1, j1 + grow)
            elif end is not None and j0 > 0 and start_state is None:
                j0 = max(0, j0 - grow)
            else:
                raise


#: the rest of a pass still up at the window's end is looked at (for the cable-wrap branch)
#: up to this long after the window, on this grid, for a fast target (a satellite: it sets
#: within minutes; its az moves ~4 deg per step at the zenith-keyhole's edge) ...
PASS_LOOKAHEAD_FAST_S, PASS_LOOKAHEAD_FAST_STEP_S = 3 * 3600.0, 2.0
#: ... and for a slow one (sidereal: a day; 0.25 deg of hour angle per step)
PASS_LOOKAHEAD_SLOW_S, PASS_LOOKAHEAD_SLOW_STEP_S = 24 * 3600.0, 60.0
#: a look-ahead the source refuses (a TLE near its age limit) is halved down to this (s)
PASS_LOOKAHEAD_MIN_S = 600.0


def _reversed_swing(az_unwrapped_deg, az_rate_deg_s, rate_limit_deg_s: float):
    """The same pass with its zenith-keyhole swing the other way round: the az after the
    fastest sample shifted by -360 deg times the swing's sign (a pass that culminates a few
    hundredths of a degree from the zenith swings ~180 deg either way at nearly the same
    pointing error; the keyhole plan re-plans the swing anyway). None without a keyhole."""
    rate = np.asarray(az_rate_deg_s, dtype=float)
    if not rate.size or np.max(np.abs(rate)) <= rate_limit_deg_s:
        return None
    k = int(np.argmax(np.abs(rate)))
    out = np.array(az_unwrapped_deg, dtype=float)
    out[k + 1:] -= math.copysign(360.0, rate[k])
    return out


def _rest_of_pass_az(source, t1_s: float, az_last_deg: float, st, limits: TrackLimits):
    """The source's continuous az after ``t1_s`` until it leaves the elevation limits (or
    the look-ahead ends), continuing from ``az_last_deg``; None where the source does not
    cover that time. The window's branch chosen for the window alone did not always hold
    the rest of the pass: the re-plan at the window's end then took another branch, and the
    antenna unwound 360 deg mid-pass (audit helper-70)."""
    fast = (np.max(np.abs(st.el_rate_deg_s)) > KEYHOLE_FAST_EL_RATE_DEG_S
            or np.max(np.abs(st.az_rate_deg_s)) > 10 * KEYHOLE_FAST_EL_RATE_DEG_S)
    span, step = ((PASS_LOOKAHEAD_FAST_S, PASS_LOOKAHEAD_FAST_STEP_S) if fast
                  else (PASS_LOOKAHEAD_SLOW_S, PASS_LOOKAHEAD_SLOW_STEP_S))
    check = getattr(source, "check_window", None)
    while check is not None and check(t1_s, t1_s + span):
        span *= 0.5                 # (a TLE near its age limit: as far as it is valid)
        if span < PASS_LOOKAHEAD_MIN_S:
            return None
    t_all = t1_s + step * np.arange(1, max(int(span / step), 1) + 1)
    az_up = []
    for t in np.array_split(t_all, min(6, len(t_all))):     # (most passes set in the first)
        try:
            try:
                az, el = source.position(t)         # (positions only: 5x cheaper)
            except (AttributeError, NotImplementedError):
                la = source.evaluate(t)
                az, el = la.az_deg, la.el_deg
        except ValueError:
            return None
        out = np.flatnonzero((el < limits.el_min_deg) | (el > limits.el_max_deg))
        az_up.append(az[:int(out[0]) if out.size else len(t)])
        if out.size:
            break
    if not az_up[0].size:
        return None
    # (np.unwrap keeps the first sample's branch: the window's last az)
    return unwrap_az_deg(np.concatenate([[az_last_deg], *az_up]))[1:]


def plan_track(source, t0_s: float, t1_s: float, limits: TrackLimits | None = None,
               current_az_deg: float | None = None, dt_s: float | None = None,
               keyhole: bool = True, keyhole_pad_s: float = 300.0, avoid=None,
               start_state: dict | None = None) -> TrackPlan:
    """Plan the track of ``source`` over ``[t0_s, t1_s]`` (see the module doc); raises
    :class:`TrackRefused` (a ValueError) with the reason. ``avoid(t_s, az_deg, el_deg)``:
    the reason why the planned commands (arrays on the planning grid) must not be used, or
    None (e.g. :func:`~antenna_pointing.core.targets.sun_avoidance_reason`).

    ``start_state``: ``{"az": (deg, deg/s), "el": (deg, deg/s)}``, the command at ``t0_s`` of
    the plan this one replaces (a re-plan of the same target before its window ends). Where
    the source is up at ``t0_s`` and an axis's command is off the target (inside a keyhole
    plan: 8-25 deg behind a LEO near the zenith), that axis is planned from it (the
    :func:`plan_axis` LP, from the command instead of the target) until it rejoins the
    target: a re-plan started on the target made the command step by the keyhole's lag
    (audit helper-70). The az of ``start_state`` is on the cable-wrap branch of the command."""
    limits = limits or TrackLimits()
    if not (math.isfinite(t0_s) and math.isfinite(t1_s) and t1_s > t0_s):
        raise TrackRefused(f"track window must have t1 > t0 (got {t0_s}, {t1_s})")
    check = getattr(source, "check_window", None)
    reason = check(t0_s, t1_s) if check else None
    if reason:
        raise TrackRefused(reason)
    clip = getattr(source, "clip_window", None)
    t_from, t_to = t0_s, t1_s           # (the window asked for)
    if clip is not None:
        # a table planned over the part of the window it covers: the plan holds its first
        # row (the rise point) before, its last after (audit helper-134)
        t0_s, t1_s = clip(t0_s, t1_s)
        if t0_s > t_from:
            start_state = None          # (the command at the window's start, not the table's)
    # a table clipped at the window's start starts there from rest (its first row a rise),
    # at its end stops there (its last a set): it stepped from rest to the table's rate and
    # from it to rest (audit helper-144 R2); and the holds before / after it are commanded
    # too (the Sun check, below)
    clipped_start, clipped_end = t0_s > t_from, t1_s < t_to
    default_grid = dt_s is None
    if default_grid:
        dt_s = max(0.5, (t1_s - t0_s) / 4000.0)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"plan_track: dt_s must be > 0 (got {dt_s})")
    if not (math.isfinite(keyhole_pad_s) and keyhole_pad_s >= 2.0 * dt_s):
        raise ValueError(f"plan_track: keyhole_pad_s must be at least two grid steps "
                         f"({2.0 * dt_s:g} s; got {keyhole_pad_s})")
    if t1_s - t0_s < 2.0 * dt_s:
        raise TrackRefused(f"track window {t1_s - t0_s:g} s is shorter than two planning "
                           f"steps ({2.0 * dt_s:g} s)")
    n = int(math.floor((t1_s - t0_s) / dt_s + 1e-9)) + 1
    t = t0_s + dt_s * np.arange(n)
    try:
        st = source.evaluate(t)
    except ValueError as exc:
        raise TrackRefused(str(exc)) from None
    el = st.el_deg
    if (default_grid and dt_s > KEYHOLE_GRID_S and keyhole
            and np.any((el > KEYHOLE_CHECK_EL_DEG) & (el <= limits.el_max_deg))
            and np.max(np.abs(st.el_rate_deg_s)) > KEYHOLE_FAST_EL_RATE_DEG_S):
        # the limits are checked on the grid: on a long window's grid (10.8 s at 12 h, 21.6 s
        # at 24 h) the 8-19 s keyhole of a LEO pass near the zenith fell between two samples,
        # and the raw source was commanded through it at 370 deg/s (audit helper-70). A fast
        # target's window that gets that high is planned on a grid that sees it (a sidereal
        # source's keyhole lasts minutes: its grid sees it, and a 2-s grid over a day of it
        # cost 4 s of CPU)
        return plan_track(source, t_from, t_to, limits, current_az_deg, KEYHOLE_GRID_S,
                          keyhole, keyhole_pad_s, avoid, start_state)
    iv = visible_intervals(t, el, limits.el_min_deg, limits.el_max_deg)
    if not iv:
        i = int(np.argmax(el))
        where = "below" if el[i] < limits.el_min_deg else "outside"
        culmination = getattr(source, "culmination_el_deg", None)
        never = ""
        if culmination is not None and culmination() < limits.el_min_deg:
            never = (f"; it never rises above {culmination():.1f} deg at this site "
                     f"(culmination 90 - |latitude - dec|)")
        raise TrackRefused(f"target {where} the elevation limits [{limits.el_min_deg:g}, "
                           f"{limits.el_max_deg:g}] deg for the whole window {t0_s:g}..{t1_s:g} s "
                           f"(max el {el[i]:.2f} deg at t = {t[i]:g} s){never}")
    # the first interval of at least three samples (a pass ending in the first grid step,
    # as when a set source is re-planned from just before its true set, is no pass)
    long_enough = [(a, b) for a, b in iv if b - a >= 2]
    if not long_enough:
        i0, i1 = iv[0]
        raise TrackRefused(f"target inside the elevation limits for only {t[i1] - t[i0]:g} s")
    i0, i1 = long_enough[0]
    sl = slice(i0, i1 + 1)
    tv = t[sl]
    azu = unwrap_az_deg(st.az_deg[sl])
    rest = (_rest_of_pass_az(source, t1_s, azu[-1], st, limits)
            if i1 == n - 1 and not clipped_end else None)
    # the command of the plan replaced, where the source is up from t0 (else the antenna
    # slews onto the rise point and waits there, as on any acquisition); its az picks the
    # branch (the re-plan stays on the branch the command is on)
    starts = start_state if (start_state and i0 == 0) else {}
    near_az = starts["az"][0] if "az" in starts else current_az_deg
    # the branch that holds the rest of the pass too, else the window's part alone; each
    # also with a zenith swing the other way round (finding 4 of audit helper-70)
    rev = (_reversed_swing(azu, st.az_rate_deg_s[sl],
                           limits.plan_margin * limits.az_rate_limit_deg_s) if keyhole else None)
    tries = []
    for a, turned in ((azu, False), (rev, True)):
        if a is not None and rest is not None:
            tries.append((np.concatenate([a, rest + (a[-1] - azu[-1])]), turned))
    tries += [(a, turned) for a, turned in ((azu, False), (rev, True)) if a is not None]
    wrap, refused, turned_swing = None, None, False
    for a, turned in tries:
        try:
            wrap = choose_wrap(a, limits, near_az, n_window=len(azu))
        except TrackRefused as exc:
            refused = refused or exc
            continue
        if turned:
            turned_swing, azu = True, a[:len(azu)].copy()
        break
    if wrap is None:
        raise refused
    az_ref = azu + wrap.offset_deg
    req_rate = {"az": float(np.max(np.abs(st.az_rate_deg_s[sl]))),
                "el": float(np.max(np.abs(st.el_rate_deg_s[sl])))}
    req_acc = {"az": float(np.max(np.abs(st.az_accel_deg_s2[sl]))),
               "el": float(np.max(np.abs(st.el_accel_deg_s2[sl])))}
    notes = (["the zenith swing is planned the other way round than the target's (the "
              "target's way does not fit the cable wrap)"] if turned_swing else [])
    pm = limits.plan_margin
    main_axes = []                  # axes re-planned for a keyhole or from a start command
    segs: dict[str, list[AxisPlan]] = {"az": [], "el": []}
    L = len(tv)
    if keyhole or starts:
        for ax in ("az", "el"):
            vmax = pm * getattr(limits, f"{ax}_rate_limit_deg_s")
            amax = pm * getattr(limits, f"{ax}_accel_limit_deg_s2")
            rate = getattr(st, f"{ax}_rate_deg_s")[sl]
            acc = getattr(st, f"{ax}_accel_deg_s2")[sl]
            bad = (np.flatnonzero((np.abs(rate) > vmax) | (np.abs(acc) > amax)) if keyhole
                   else np.zeros(0, dtype=int))
            r_all = az_ref if ax == "az" else el[sl]
            x_start = None
            if ax in starts:            # (unweighted: near the zenith a weighted 1 mdeg was
                xs, vs = (float(q) for q in starts[ax])         # a 1-deg az step)
                if abs(xs - r_all[0]) > START_TOL_DEG or abs(vs - rate[0]) > START_TOL_DEG_S:
                    x_start = (xs, vs)
            pad = int(round(keyhole_pad_s / dt_s))
            lo, hi = ((limits.az_min_deg, limits.az_max_deg) if ax == "az"
                      else (limits.el_min_deg, limits.el_max_deg))
            wgt_all = np.cos(el[sl] * _D2R) if ax == "az" else np.ones(L)

            def plan(j0, j1, first, at_rest):
                return _plan_range(tv, dt_s, r_all, rate, wgt_all, vmax, amax, lo, hi, j0, j1,
                                   first, at_rest)

            def node(t_s):
                return int(round((t_s - tv[0]) / dt_s))
            # 1. the keyhole, or the catch-up from a replaced plan's command (free at the
            # pass's end, trimmed to where it leaves the target: plan_axis)
            main, span = None, None
            if bad.size or x_start is not None:
                j0 = 0 if x_start is not None else max(0, bad[0] - pad)
                j1 = bad[-1] + pad if bad.size else 0
                if x_start is not None:     # long enough to catch up: a rest-to-rest slew
                    d = abs(x_start[0] - r_all[0])      # of the offset, against the rate
                    catch_s = (d / vmax + vmax / amax + abs(x_start[1]) / amax) * (
                        1.0 + float(np.max(np.abs(rate[:pad + 1]))) / vmax) * 2.0
                    j1 = max(j1, int(math.ceil(catch_s / dt_s)) + pad)
                span = [j0, min(L - 1, j1)]
                try:
                    main, j0, j1 = plan(span[0], span[1], x_start, False)
                except TrackRefused:
                    if x_start is None:
                        raise
                    # no plan from the command within the limits (it lies outside them, or
                    # cannot reach the target in the window): planned from the target, as
                    # an acquisition (the position controller slews onto it)
                    notes.append(f"{ax}: no plan from the replaced plan's command "
                                 f"({x_start[0]:.3f} deg, {x_start[1]:.3f} deg/s) within the "
                                 f"limits; planned from the target")
                    x_start = None
                    if bad.size:
                        span = [max(0, bad[0] - pad), min(L - 1, bad[-1] + pad)]
                        main, j0, j1 = plan(span[0], span[1], None, False)
                if main is not None:
                    span = [j0, j1]
                    what = "re-planned" if bad.size else "planned from the replaced plan's command"
                    notes.append(f"{ax} {what} over {tv[j0]:g}..{tv[j1]:g} s (target needs "
                                 f"{req_rate[ax]:.3f} deg/s, {req_acc[ax]:.3f} deg/s^2; plan "
                                 f"within {vmax:.3f} deg/s, {amax:.3f} deg/s^2)")
                    main_axes.append(ax)
            # 2. a rise / set inside the window: the command holds the rise / set point at
            # rest before / after it, and stepped to / from the target's rate there (audit
            # helper-70, finding 5: the servo overshot the set point by v^2/2a, past
            # el_max_deg when that limit ended the interval): planned from / to rest there,
            # by the main plan where it reaches that end
            entry = keyhole and (i0 > 0 or clipped_start) and abs(rate[0]) > START_TOL_DEG_S
            leave = keyhole and (i1 < n - 1 or clipped_end) and abs(rate[-1]) > START_TOL_DEG_S
            edges = []
            if main is not None:
                k0, k1 = node(main.t0_s), node(main.t_end_s)
                e_in = entry and k0 <= _edge_nodes(rate[0], vmax, amax, dt_s) + 1
                e_out = leave and k1 >= L - 2 - _edge_nodes(rate[-1], vmax, amax, dt_s)
                if e_in or e_out:
                    try:
                        main, _, _ = plan(0 if e_in else span[0], L - 1 if e_out else span[1],
                                          (float(r_all[0]), 0.0) if e_in else
                                          (x_start if span[0] == 0 else None), e_out)
                    except TrackRefused:        # (kept: the position controller's ramps)
                        notes.append(f"{ax}: no plan from / to rest at the rise / set point")
                entry, leave = entry and not e_in, leave and not e_out
            ranges = []
            if entry:
                ranges.append((0, min(L - 1, _edge_nodes(rate[0], vmax, amax, dt_s))))
            if leave:
                ranges.append((max(0, L - 1 - _edge_nodes(rate[-1], vmax, amax, dt_s)), L - 1))
            for j0, j1 in ranges:
                try:
                    edges.append(plan(j0, j1, (float(r_all[0]), 0.0) if j0 == 0 else None,
                                      j1 == L - 1 and leave)[0])
                except TrackRefused:
                    notes.append(f"{ax}: no plan from / to rest at the rise / set point")
            if len(edges) == 2 and edges[0].t_end_s >= edges[1].t0_s - 0.5 * dt_s:
                # (widened into each other: a short pass) one plan, from rest to rest
                try:
                    edges = [plan(0, L - 1, (float(r_all[0]), 0.0), True)[0]]
                except TrackRefused:
                    edges = edges[:1]
                    notes.append(f"{ax}: no plan to rest at the set point")
            if edges:
                notes.append(f"{ax} planned from / to rest at the rise / set point")
            segs[ax] = sorted(([main] if main is not None else []) + edges,
                              key=lambda q: q.t0_s)
    prof = PlannedTrack(source, tv, az_ref, tv[0], tv[-1], segs["az"], segs["el"])
    # unavoidable pointing error: plan vs exact target on the grid
    az_c, el_c = az_ref.copy(), el[sl].copy()
    for ax, cmd in (("az", az_c), ("el", el_c)):
        for p in segs[ax]:
            m = (tv >= p.t0_s - SEGMENT_TOL_S) & (tv <= p.t_end_s + SEGMENT_TOL_S)
            cmd[m] = p.at_array(tv[m])[0]
    err = 1000.0 * great_circle_deg(az_c, el_c, az_ref, el[sl])
    # ... and between the nodes where a plan is commanded (at the nodes alone a rise / set
    # plan's 9 mdeg read 0.4: review helper-74)
    err_max = float(np.max(err))
    fine = [np.arange(q.t0_s, q.t_end_s, min(ERROR_STEP_S, dt_s)) for _, q in prof.segments]
    if fine:
        tf = np.concatenate(fine)
        cf, gf = prof.sample_array(tf), prof.target_array(tf)
        err_max = max(err_max, float(np.max(1000.0 * great_circle_deg(
            cf[:, 0], cf[:, 1], gf[:, 0], gf[:, 1]))))
    if avoid is not None:           # every command of the window: the holds at the rise and
        before, after = t[:i0], t[i1 + 1:]      # set points too (the antenna waits there)
        # ... and a clipped table's: its first row held from the window's start, its last to
        # the window's end (out of the grid: the antenna sat on the Sun at a table's first
        # row for 33 minutes, unchecked: audit helper-144 R1); on a grid of the window's
        # (the Sun check widens each sample by the Sun's motion over its step)
        hold_dt_s = max(dt_s, (t_to - t_from) / 4000.0)
        if clipped_start:
            before = np.concatenate([np.arange(t_from, t0_s, hold_dt_s), before])
        if clipped_end:
            after = np.concatenate([after, np.arange(t1_s, t_to, hold_dt_s)[1:], [t_to]])
        reason = avoid(np.concatenate([before, tv, after]),
                       np.concatenate([np.full(len(before), az_c[0]), az_c,
                                       np.full(len(after), az_c[-1])]),
                       np.concatenate([np.full(len(before), el_c[0]), el_c,
                                       np.full(len(after), el_c[-1])]))
        if reason:
            raise TrackRefused(reason)
    return TrackPlan(prof, wrap, float(tv[0]), float(tv[-1]), float(np.max(el[sl])),
                     bool(main_axes), tuple(a for a in ("az", "el") if a in main_axes),
                     req_rate, req_acc,
                     err_max, float(np.sqrt(np.mean(err ** 2))), "; ".join(notes), t)
