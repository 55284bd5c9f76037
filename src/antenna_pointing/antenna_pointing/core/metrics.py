"""Performance criteria of the closed-loop antenna, Ch. 6.1 (Fig. 6.1-6.3).

* settling time of a small step: the time after which the encoder stays within +-3 % of
  the step (Fig. 6.1, 5.1 s for a 0.02 deg step);
* overshoot of a small step in percent, of a large step in degrees (Fig. 6.1);
* steady-state (mean) servo error in velocity offsets (Fig. 6.2);
* bandwidth: frequency where the closed-loop magnitude drops 3 dB (to 70.7 %) below its
  low-frequency level (Fig. 6.3, 0.37 Hz);
* rms / peak of servo errors;
* disturbance-step peak and settling (:func:`disturbance_step`), the peak of a (disturbance)
  transfer function (:func:`transfer_peak`);
* gain and phase margins of a loop transfer function at its first crossovers, every crossing
  and the closed-loop stability (:func:`stability_margins`), e.g. of the PI loop
  :func:`pi_open_loop`.

Also closed-loop builders of the PI (+feedforward) controller around a velocity-loop plant:
eq 7.12-7.14 (continuous) and its discrete-time analogue that matches
:class:`antenna_pointing.core.controller.PIAxisController` tick for tick, so bandwidths can
be computed analytically (Fig. 7.11, with and without feedforward).
"""

from __future__ import annotations

import math
from typing import Sequence

import control
import numpy as np
from scipy.optimize import brentq

__all__ = [
    "settling_time_s",
    "overshoot_pct",
    "overshoot_abs",
    "ramp_steady_state_error",
    "rms",
    "peak",
    "bandwidth_hz",
    "disturbance_step",
    "transfer_peak",
    "stability_margins",
    "pi_open_loop",
    "pi_closed_loop",
    "pi_closed_loop_continuous",
    "DB3",
]

#: The "3 dB" drop: 20*log10(sqrt(2)) = 3.0103 dB, i.e. to 70.7 % (Ch. 6.1).
DB3 = 20.0 * math.log10(math.sqrt(2.0))


def _arrays(*xs):
    out = [np.asarray(x, dtype=float).ravel() for x in xs]
    n = len(out[0])
    if n == 0:
        raise ValueError("empty signal")
    if any(len(a) != n for a in out):
        raise ValueError("signals must have equal length")
    for a in out:
        if not np.all(np.isfinite(a)):
            # NaN compared as "inside the band": a response that went NaN got the settling
            # time of a clean one, an all-NaN one 0 s and 0 % overshoot
            raise ValueError(f"signal has {int(np.sum(~np.isfinite(a)))} non-finite samples")
    return out


def _amplitude(y: np.ndarray, target: float, initial: float | None) -> tuple[float, float]:
    y0 = float(y[0]) if initial is None else float(initial)
    amp = float(target) - y0
    if amp == 0.0:
        raise ValueError("step amplitude (target - initial) is zero")
    return y0, amp


def settling_time_s(t: Sequence[float], y: Sequence[float], target: float, band: float = 0.03,
                    initial: float | None = None, t0: float | None = None,
                    min_settled_fraction: float = 0.05) -> float:
    """Settling time (Ch. 6.1, Fig. 6.1): time after which ``y`` stays within
    ``+-band*|target - initial|`` of ``target``.

    ``initial`` is the pre-step value (default ``y[0]``), ``t0`` the step time (default
    ``t[0]``); the result is measured from ``t0``.  The exit from the band is linearly
    interpolated between samples.  Never negative: a response that settled before ``t0`` gives 0.
    Returns ``max(0, t[0] - t0)`` (0 with the default ``t0``) if ``y`` never leaves the band
    and ``math.inf``
    if the last sample is still outside it, or if ``y`` has been inside it for less than
    ``min_settled_fraction`` of the record at its end (an oscillation whose last sample
    happened to be inside the band read as settled: unverified, not settled).
    """
    t, y = _arrays(t, y)
    _, amp = _amplitude(y, target, initial)
    if not (math.isfinite(band) and band > 0):
        raise ValueError(f"band must be a finite number > 0 (got {band!r})")
    t0 = float(t[0]) if t0 is None else float(t0)
    # a non-finite step time, or one after the record's last exit from the band, gave nan or a
    # negative settling time without a word (audit helper-164)
    if not math.isfinite(t0):
        raise ValueError(f"t0 must be finite (got {t0!r})")
    tol = band * abs(amp)
    dev = np.abs(y - target)
    outside = np.flatnonzero(dev > tol)
    if outside.size == 0:
        # inside from the record's first sample: settled by then (0 when the record starts at
        # the step, t[0] - t0 as the bound the record gives when it starts after it)
        return max(0.0, float(t[0]) - t0)
    k = int(outside[-1])
    if k == len(y) - 1 or t[-1] - t[k] < min_settled_fraction * (t[-1] - t[0]):
        return math.inf
    d0, d1 = dev[k], dev[k + 1]
    frac = (d0 - tol) / (d0 - d1) if d0 != d1 else 1.0
    return max(0.0, float(t[k] + frac * (t[k + 1] - t[k]) - t0))


def overshoot_abs(y: Sequence[float], target: float, initial: float | None = None) -> float:
    """Overshoot of a (large) step in the units of ``y`` (deg), Ch. 6.1; >= 0."""
    (y,) = _arrays(y)
    _, amp = _amplitude(y, target, initial)
    if amp > 0:
        return max(0.0, float(np.max(y)) - target)
    return max(0.0, target - float(np.min(y)))


def overshoot_pct(y: Sequence[float], target: float, initial: float | None = None) -> float:
    """Overshoot of a small step in percent of the step (Ch. 6.1, Fig. 6.1); >= 0."""
    (y,) = _arrays(y)
    _, amp = _amplitude(y, target, initial)
    return 100.0 * overshoot_abs(y, target, initial) / abs(amp)


def ramp_steady_state_error(t: Sequence[float], command: Sequence[float], y: Sequence[float],
                            t_from_s: float | None = None, tail_fraction: float = 0.25) -> float:
    """Steady-state (mean) servo error ``command - y`` in a velocity offset (Fig. 6.2).

    Averaged over ``t >= t_from_s`` or, by default, over the last ``tail_fraction`` of the
    record.  Units of the inputs (deg).
    """
    t, r, y = _arrays(t, command, y)
    if t_from_s is None:
        if not 0.0 < tail_fraction <= 1.0:
            raise ValueError(f"tail_fraction must be in (0, 1] (got {tail_fraction})")
        t_from_s = t[-1] - tail_fraction * (t[-1] - t[0])
    mask = t >= t_from_s
    if not mask.any():
        raise ValueError(f"no samples at t >= {t_from_s}")
    return float(np.mean(r[mask] - y[mask]))


def rms(x: Sequence[float], remove_mean: bool = False) -> float:
    """Root mean square (optionally of the zero-mean part, i.e. the standard deviation)."""
    (x,) = _arrays(x)
    if remove_mean:
        x = x - x.mean()
    return float(np.sqrt(np.mean(x * x)))


def peak(x: Sequence[float]) -> float:
    """Maximum absolute value."""
    (x,) = _arrays(x)
    return float(np.max(np.abs(x)))


# --------------------------------------------------------------------------------------------
# frequency domain
# --------------------------------------------------------------------------------------------

def _siso(sys) -> control.LTI:
    if isinstance(sys, control.TransferFunction) or isinstance(sys, control.StateSpace):
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ValueError("bandwidth_hz needs a SISO system")
        return sys
    raise TypeError(f"expected a python-control TransferFunction or StateSpace (got {type(sys)})")


def _stable(sys) -> bool:
    """No pole outside the unit circle (discrete) or in the right half plane. Poles on the
    boundary are allowed: a realization may carry an integrator the output does not see (the
    position state of a rate loop)."""
    p = np.asarray(sys.poles())
    if p.size == 0:
        return True
    if sys.isdtime(strict=True):
        return bool(np.all(np.abs(p) <= 1.0 + 1e-9))
    return bool(np.all(p.real <= 1e-9))


def _magnitude(sys, f_hz: np.ndarray) -> np.ndarray:
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)
    if sys.isdtime(strict=True):
        x = np.exp(1j * w * sys.dt)
    else:
        x = 1j * w
    return np.abs(np.asarray(sys(x, squeeze=True), dtype=complex)).reshape(-1)


def bandwidth_hz(sys, f_min_hz: float = 1e-4, f_max_hz: float | None = None,
                 n_points: int = 4000, drop_db: float = DB3) -> float:
    """Closed-loop bandwidth (Ch. 6.1, Fig. 6.3) of a SISO python-control system.

    The reference level is ``|T|`` at ``f_min_hz`` (the low-frequency, "zero dB" level);
    the bandwidth is the first frequency, scanning upward from ``f_min_hz``, at which
    ``|T|`` falls below ``reference - drop_db`` (default 3.01 dB = 70.7 %).  Resonance
    peaks before the roll-off therefore do not matter, and later resonances that climb back
    above the level are ignored.  The crossing is refined with ``brentq``.

    Works for continuous and discrete systems (discrete: up to the Nyquist frequency).
    Returns ``math.inf`` if ``|T|`` never drops below the level up to ``f_max_hz``
    (default 1 kHz continuous, Nyquist discrete), and ``math.nan`` for an unstable system,
    which has no frequency response to read, and for one whose magnitude still rises
    towards DC at ``f_min_hz`` (by more than 10 % over the decade below: an integrator the
    output sees, e.g. an open loop passed by mistake; it read exactly sqrt(2) f_min, audit
    helper-92).  The reference is relative, ``|T(f_min)|``, not 1 (every position loop of the
    suite has DC gain 1).

    A narrow dip below the level before the roll-off (a lightly damped zero pair) counts as
    the bandwidth: the grid is joined by the natural frequencies of the poles and zeros, and
    each local minimum refined, so that the answer does not depend on whether the grid
    happens to land in the dip (it jumped 0.30 / 1.0 Hz with the grid: audit helper-92).
    """
    sys = _siso(sys)
    if not _stable(sys):
        return math.nan
    if sys.isdtime(strict=True):
        nyq = 0.5 / sys.dt
        f_max_hz = nyq if f_max_hz is None else min(f_max_hz, nyq)
    elif f_max_hz is None:
        f_max_hz = 1e3
    if not 0 < f_min_hz < f_max_hz:
        raise ValueError(f"need 0 < f_min_hz < f_max_hz (got {f_min_hz}, {f_max_hz})")
    f = np.logspace(math.log10(f_min_hz), math.log10(f_max_hz), int(n_points))
    f = np.unique(np.concatenate([f, _natural_frequencies_hz(sys, f_min_hz, f_max_hz)]))
    mag = _magnitude(sys, f)
    ref = mag[0]
    if not np.isfinite(ref) or ref <= 0:
        raise ValueError(f"low-frequency magnitude {ref!r} at {f_min_hz} Hz is not usable")
    if float(_magnitude(sys, np.array([0.1 * f_min_hz]))[0]) > 1.1 * ref:
        return math.nan                 # no low-frequency level: |T| rises towards DC
    level = ref * 10.0 ** (-drop_db / 20.0)

    def g(logf: float) -> float:
        return float(_magnitude(sys, np.array([10.0 ** logf]))[0]) - level

    below = np.flatnonzero(mag < level)
    first = int(below[0]) if below.size else len(f)
    # a local minimum above the level before the first point below it: a dip between grid
    # points may reach below (refined by a bounded search)
    from scipy.optimize import minimize_scalar
    inner = np.flatnonzero((mag[1:-1] <= mag[:-2]) & (mag[1:-1] <= mag[2:])) + 1
    for k in inner[inner < first]:
        lo, hi = math.log10(f[k - 1]), math.log10(f[k + 1])
        r = minimize_scalar(g, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
        if np.isfinite(r.fun) and r.fun < 0:
            return float(10.0 ** brentq(g, lo, float(r.x), xtol=1e-12))
    if below.size == 0:
        return math.inf
    k = first
    if k == 0:  # pragma: no cover - ref is mag[0] so this cannot happen
        return float(f[0])
    lo, hi = math.log10(f[k - 1]), math.log10(f[k])
    return float(10.0 ** brentq(g, lo, hi, xtol=1e-12))


def _natural_frequencies_hz(sys, f_min_hz: float, f_max_hz: float) -> np.ndarray:
    """The natural frequencies (Hz) of the poles and zeros of ``sys`` inside the range."""
    roots = [np.asarray(sys.poles(), dtype=complex)]
    try:
        roots.append(np.asarray(sys.zeros(), dtype=complex))
    except Exception:       # noqa: BLE001 -- (a zero computation that fails: poles only)
        pass
    r = np.concatenate(roots)
    if sys.isdtime(strict=True):
        r = r[r != 0]
        r = np.log(r) / sys.dt
    fr = np.abs(r) / (2.0 * math.pi)
    return fr[np.isfinite(fr) & (fr > f_min_hz) & (fr < f_max_hz)]


# --------------------------------------------------------------------------------------------
# closed loops of the PI (+FF) controller
# --------------------------------------------------------------------------------------------

def _as_ss(plant) -> control.StateSpace:
    ss = control.ss(plant)
    if ss.ninputs != 1 or ss.noutputs != 1:
        raise ValueError("plant must be SISO (velocity command -> encoder position)")
    if np.any(np.asarray(ss.D) != 0):
        raise ValueError("plant must be strictly proper (D = 0), as the velocity-loop models are")
    return ss


def pi_closed_loop_continuous(plant, kp: float, ki: float) -> control.StateSpace:
    """Continuous closed loop of eq 7.12-7.14 (PI controller, Fig. 7.1), input r, output y.

    ``x_cl = [ei; x]``, ``A_cl = [[0, -C], [B ki, A - B kp C]]``, ``B_cl = [1; B kp]``,
    ``C_cl = [0, C]``.  For ``plant = 1/s`` this is eq 7.4.
    """
    p = _as_ss(plant)
    if p.isdtime(strict=True):
        raise ValueError("plant must be continuous; use pi_closed_loop for discrete time")
    A, B, C = np.asarray(p.A), np.asarray(p.B), np.asarray(p.C)
    Acl = np.block([[np.zeros((1, 1)), -C], [B * ki, A - kp * B @ C]])
    Bcl = np.vstack([np.ones((1, 1)), B * kp])
    Ccl = np.hstack([np.zeros((1, 1)), C])
    return control.ss(Acl, Bcl, Ccl, np.zeros((1, 1)))


def pi_closed_loop(plant, kp: float, ki: float, dt_s: float | None = None,
                   feedforward: bool = False) -> control.StateSpace:
    """Discrete closed loop (command r -> encoder y) of the PI (+FF) controller, the
    discrete-time analogue of eq 7.12-7.14 with the feedforward of Fig. 7.8.

    Matches :meth:`PIAxisController.step` with limits and CPP off: at tick k,
    ``e = r - C x``, ``u = kp e + ki ei + ff (r_k - r_{k-1})/dt``, ``ei += dt e``,
    ``x+ = A x + B u`` (plant held over the tick, ZOH).  The feedforward uses the backward
    difference of the command, which is what the CPP delivers in its linear regime
    (eq 11.2, 11.5); a trajectory-supplied analytic rate differs by O(dt).

    ``plant``: python-control LTI velocity-loop model (input rate command, output position).
    A continuous plant is discretised with ZOH at ``dt_s`` (``control.sample_system``); a
    discrete plant must have ``dt == dt_s`` if ``dt_s`` is given.
    State ordering: ``[ei, x, r_prev (only with feedforward)]``.
    """
    p = _as_ss(plant)
    if p.isdtime(strict=True):
        if dt_s is not None and not math.isclose(p.dt, dt_s, rel_tol=1e-9):
            raise ValueError(f"plant dt = {p.dt} differs from dt_s = {dt_s}")
        dt = float(p.dt)
    else:
        if dt_s is None:
            raise ValueError("dt_s is required for a continuous plant")
        dt = float(dt_s)
        p = control.sample_system(p, dt, method="zoh")
    A, B, C = np.asarray(p.A), np.asarray(p.B), np.asarray(p.C)
    n = A.shape[0]
    f = 1.0 if feedforward else 0.0
    rows = [
        [np.ones((1, 1)), -dt * C],
        [ki * B, A - kp * B @ C],
    ]
    Bcl = [np.array([[dt]]), B * (kp + f / dt)]
    if feedforward:
        rows[0].append(np.zeros((1, 1)))
        rows[1].append(-B / dt)
        rows.append([np.zeros((1, 1)), np.zeros((1, n)), np.zeros((1, 1))])
        Bcl.append(np.ones((1, 1)))
    Acl = np.block(rows)
    Bcl = np.vstack(Bcl)
    Ccl = np.hstack([np.zeros((1, 1)), C] + ([np.zeros((1, 1))] if feedforward else []))
    return control.ss(Acl, Bcl, Ccl, np.zeros((1, 1)), dt)


def disturbance_step(t: Sequence[float], y: Sequence[float], band: float = 0.03,
                     t0: float | None = None) -> dict:
    """Response ``y`` (e.g. the servo error) to a disturbance step at ``t0`` (default ``t[0]``),
    Ch. 6.1 / Fig. 9.5: ``peak`` (max |y|), ``peak_time_s`` (from ``t0``) and ``settling_time_s``:
    the time after which |y| stays within ``band * peak`` of zero (``math.inf`` if the last
    sample is outside; 0 for an identically zero response)."""
    t, y = _arrays(t, y)
    t0 = float(t[0]) if t0 is None else float(t0)
    a = np.abs(y)
    k = int(np.argmax(a))
    pk = float(a[k])
    if pk == 0.0:
        return {"peak": 0.0, "peak_time_s": 0.0, "settling_time_s": 0.0}
    # the settling as settling_time_s measures it (the exit interpolated; an oscillation whose
    # last sample happened to be near zero read as settled at the record's end: audit
    # helper-92)
    ts = settling_time_s(t, a, 0.0, band=band, initial=pk, t0=t0)
    return {"peak": pk, "peak_time_s": float(t[k]) - t0, "settling_time_s": ts}


def transfer_peak(sys, f_min_hz: float = 1e-3, f_max_hz: float | None = None,
                  n: int = 4000) -> tuple[float, float]:
    """Peak magnitude of a SISO transfer function over ``[f_min_hz, f_max_hz]`` (log grid;
    default top: 20 Hz, or Nyquist for a discrete system) and the frequency of the peak, Hz.
    Used for the disturbance transfer function (wind torque -> servo error, Ch. 6.1).

    The grid is joined by the poles' (and zeros') natural frequencies in the range (a mode
    damped 0.002 is 0.4 % wide at half power, about the grid's spacing), and the largest point is refined by a
    bounded search between its neighbours: the grid maximum alone read a 0.002-damped peak
    6 % low."""
    from scipy.optimize import minimize_scalar
    g = _siso(sys)
    if not _stable(g):          # (no frequency response to read, as bandwidth_hz: helper-92)
        return math.nan, math.nan
    discrete = g.isdtime(strict=True)
    if f_max_hz is None:
        f_max_hz = 0.5 / g.dt if discrete else 20.0
    f = np.logspace(math.log10(f_min_hz), math.log10(f_max_hz), n)
    f = np.unique(np.concatenate([f, _natural_frequencies_hz(g, f_min_hz, f_max_hz)]))
    mag = _magnitude(g, f)
    k = int(np.argmax(mag))
    lo, hi = math.log10(f[max(k - 1, 0)]), math.log10(f[min(k + 1, len(f) - 1)])
    if hi > lo and np.isfinite(mag[k]):
        res = minimize_scalar(lambda x: -float(_magnitude(g, np.array([10.0 ** x]))[0]),
                              bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-9 * max(1.0, abs(lo))})
        if np.isfinite(res.fun) and -res.fun > mag[k]:
            return float(-res.fun), float(10.0 ** res.x)
    return float(mag[k]), float(f[k])


def _response(sys, f_hz: np.ndarray) -> np.ndarray:
    """Complex frequency response of a SISO system at ``f_hz`` (z = exp(j w dt) if discrete)."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)
    x = np.exp(1j * w * sys.dt) if sys.isdtime(strict=True) else 1j * w
    return np.asarray(sys(x, squeeze=True), dtype=complex).reshape(-1)


def _crossings(f: np.ndarray, x: np.ndarray) -> list[tuple[float, int]]:
    """``(f, k)`` where ``x`` changes sign between samples k and k+1 (log-linear interpolation
    of the frequency)."""
    out = []
    for k in np.flatnonzero(np.signbit(x[:-1]) != np.signbit(x[1:])):
        a, b = x[k], x[k + 1]
        frac = a / (a - b) if a != b else 0.0
        out.append((float(10 ** (math.log10(f[k]) + frac * math.log10(f[k + 1] / f[k]))),
                    int(k)))
    return out


def closed_loop_stable(loop) -> bool:
    """Whether the negative-feedback loop around ``loop`` is stable (closed-loop poles: left
    half plane, or inside the unit circle for a discrete loop)."""
    g = _siso(loop)
    poles = control.feedback(g, 1).poles()
    if g.isdtime(strict=True):
        return bool(np.all(np.abs(poles) < 1.0 - 1e-12))
    return bool(np.all(poles.real < -1e-12))


def stability_margins(loop, f_min_hz: float = 1e-5, f_max_hz: float | None = None,
                      n: int = 40_000) -> dict:
    """Gain and phase margins of the loop transfer function ``loop`` (negative feedback,
    continuous or discrete), read as Ch. 6.1 defines them: the phase margin ``180 + arg L`` at
    the first (lowest) gain crossover |L| = 1, the gain margin ``1/|L|`` at the first phase
    crossover arg L = -180 deg (mod 360), from the frequency response on a log grid of ``n``
    points over ``[f_min_hz, f_max_hz]`` (default: to Nyquist, or 1 kHz for a continuous loop)
    with the crossings interpolated.

    Returns ``gain_margin`` (factor; inf when the phase never crosses -180 deg),
    ``gain_margin_db``, ``phase_margin_deg`` (inf when |L| never crosses 1, in (-180, 180]),
    ``phase_crossover_hz``, ``gain_crossover_hz``; every crossing as ``gain_margins`` /
    ``phase_margins_deg`` (with their frequencies ``phase_crossovers_hz`` /
    ``gain_crossovers_hz``), the worst of them as ``worst_gain_margin`` (the one nearest
    1, i.e. 0 dB, from above or below) / ``worst_phase_margin_deg`` (the smallest), and ``closed_loop_stable`` (the closed-loop poles: with several
    crossings a margin alone does not tell).

    python-control's ``stability_margins`` picked the gain margin nearest 1 and the smallest
    phase margin over all crossings (an unstable 34-m P loop read GM 1.85, +5.3 dB) and, for a
    discrete loop whose crossover lay below its fallback grid, returned PM inf.
    """
    g = _siso(loop)
    discrete = g.isdtime(strict=True)
    if f_max_hz is None:
        f_max_hz = 0.5 / g.dt * (1.0 - 1e-9) if discrete else 1e3
    f = np.logspace(math.log10(f_min_hz), math.log10(f_max_hz), int(n))
    f = np.unique(np.concatenate([f, _natural_frequencies_hz(g, f_min_hz, f_max_hz)]))
    h = _response(g, f)
    mag = np.abs(h)
    phase = np.degrees(np.unwrap(np.angle(h)))

    def at(lf: float) -> complex:
        return complex(_response(g, np.array([10.0 ** lf]))[0])

    def refine(fun, lo: float, hi: float, guess: float) -> float:
        """The root of ``fun`` (log10 f) between two grid points (brentq), else the
        interpolated guess (audit helper-92: |L| interpolated at a crossover on a resonance
        narrower than the grid step was 2.6-5.4 times off)."""
        try:
            if fun(lo) * fun(hi) < 0:
                return float(brentq(fun, lo, hi, xtol=1e-13))
        except (ValueError, RuntimeError):
            pass
        return guess
    gc = _crossings(f, np.log(np.maximum(mag, 1e-300)))
    pm, f_gc = [], []
    for fc, k in gc:                    # 180 + arg L, wrapped to (-180, 180]
        lo, hi = math.log10(f[k]), math.log10(f[k + 1])
        lf = refine(lambda x: math.log(max(abs(at(x)), 1e-300)), lo, hi, math.log10(fc))
        ph = math.degrees(np.angle(at(lf)))
        x = float((ph + 360.0) % 360.0 - 180.0)
        pm.append(180.0 if x == -180.0 else x)
        f_gc.append(float(10 ** lf))
    # phase crossovers: arg L = -180 deg + 360 m, where (phase + 180)/360 passes an integer
    turns = (phase + 180.0) / 360.0
    fl = np.floor(turns)
    gm, f_pc = [], []
    for k in np.flatnonzero(fl[:-1] != fl[1:]):
        m_int = max(fl[k], fl[k + 1])
        frac = (m_int - turns[k]) / (turns[k + 1] - turns[k])
        lo, hi = math.log10(f[k]), math.log10(f[k + 1])
        guess = lo + frac * (hi - lo)
        # arg(-L) = arg L + 180 deg (wrapped): 0 at the crossover, continuous near it
        lf = refine(lambda x: float(np.angle(-at(x))), lo, hi, guess)
        m = abs(at(lf))
        gm.append(float(1.0 / m) if m > 0 else math.inf)
        f_pc.append(float(10 ** lf))
    if discrete:
        # at Nyquist L(-1) is real: negative, arg L = -180 deg exactly there, a crossover the
        # grid (it stops short of Nyquist) never passed (audit helper-92: a P loop 11 % from
        # instability read GM inf)
        hn = complex(np.asarray(g(-1.0), dtype=complex).reshape(-1)[0])
        f_nyq = 0.5 / g.dt
        if (hn.real < 0 and abs(hn.imag) <= 1e-9 * abs(hn) and f_max_hz >= f_nyq * (1 - 1e-6)
                and not any(fp > f[-2] for fp in f_pc)):
            gm.append(float(1.0 / abs(hn)))
            f_pc.append(float(f_nyq))
    g_first = gm[0] if gm else math.inf
    p_first = pm[0] if pm else math.inf
    return {"gain_margin": g_first,
            "gain_margin_db": 20.0 * math.log10(g_first) if g_first > 0 else -math.inf,
            "phase_margin_deg": p_first,
            "phase_crossover_hz": f_pc[0] if f_pc else math.nan,
            "gain_crossover_hz": f_gc[0] if f_gc else math.nan,
            "gain_margins": gm, "phase_crossovers_hz": f_pc,
            "phase_margins_deg": pm, "gain_crossovers_hz": f_gc,
            "worst_gain_margin": min(gm, key=lambda x: abs(math.log(x)) if x > 0 else math.inf)
            if gm else math.inf,
            "worst_phase_margin_deg": min(pm) if pm else math.inf,
            "closed_loop_stable": closed_loop_stable(g)}


def pi_open_loop(plant, kp: float, ki: float, dt_s: float) -> control.StateSpace:
    """Discrete loop transfer ``L(z) = (kp + ki dt/(z - 1)) G(z)`` of the PI controller of
    :meth:`PIAxisController.step` (``u = kp e + ki ei``, ``ei += dt e``) around the plant ``G``
    (rate command -> encoder, ZOH at ``dt_s``), for :func:`stability_margins`. Kept in state
    space: converted to a polynomial transfer function (``ss2tf``, ``minreal``) the 18-state
    34-m loop was up to 96 % off in magnitude below 0.01 Hz (a low-gain PI read PM 7.6 deg for
    76.8)."""
    p = _as_ss(plant)
    if not p.isdtime(strict=True):
        if dt_s is None:
            raise ValueError("dt_s is required for a continuous plant")
        p = control.sample_system(p, dt_s, method="zoh")
    elif dt_s is None:
        dt_s = float(p.dt)                  # (a discrete plant: its own rate; helper-92)
    elif abs(float(dt_s) - float(p.dt)) > 1e-12 * float(p.dt):
        raise ValueError(f"dt_s {dt_s} differs from the discrete plant's dt {p.dt}")
    if ki:
        c = control.ss([[1.0]], [[1.0]], [[ki * dt_s]], [[kp]], dt_s)   # kp + ki dt/(z - 1)
    else:
        c = control.ss([], [], [], [[kp]], dt_s)
    return control.series(c, p)
