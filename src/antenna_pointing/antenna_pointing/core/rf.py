"""RF beam sensing and control (book Ch. 12): received power, scans, monopulse, RF controller.

ROS-free core of the ``rf_sensor`` node and of :mod:`core.scenarios_rf`.  Angles are in mdeg
(the book's unit for beam errors), times in s.  Coordinates are the elevation / cross-elevation
frame of Fig. 12.13, centred on the antenna command (``xel = daz cos(el)``).  Errors are
``target - antenna`` (eq 12.14).

Contents
--------
* :func:`beam_power` -- Gaussian carrier power, eq 12.18, ``p = p0 exp(-mu eps^2/h^2)``,
  ``mu = 4 ln 2``, half-power beamwidth ``h`` (17 mdeg, Ka band).
* :class:`RfReceiver` -- eq 12.18 plus the disturbances of Ch. 12.3.5: receiver (power) noise
  from the SNR, harmonic power variation (spacecraft spin), random antenna-position noise.
* :class:`ScanPattern` -- conscan (eq 12.11), Lissajous (eq 12.29), rosette (eq 12.36).
* :class:`ScanEstimator` -- least-squares target estimate (eq 12.22-12.28, 12.34-12.35,
  12.38-12.39) at the end of each scan period, or every ``update_s`` over the last full period
  (sliding window, Ch. 12.3.2, Fig. 12.18).
* :class:`MonopulseDetector` -- the linear monopulse sensor (Ch. 12.2.1-12.2.4) and the nonlinear
  pointing-error detector of Fig. 12.9b (sum/difference patterns with finite null depth,
  calibration phase error, BVR noises, receiver demodulation noise), with a 0.1-s delay.
* :class:`RfBeamController` -- the RF controller ``F(s) = k/s`` (eq 12.8; k = 0.75 over the PI
  position loop, 1.0 over the LQG, Ch. 12.1) producing EL/XEL command corrections.  The
  conversion XEL -> AZ by ``1/cos(el)`` (Fig. 12.9a) is done by the position controller.
* :func:`monopulse_loop_parameters` -- eq 12.9 (``omega_o = sqrt(k/T)``,
  ``zeta = 1/(2 sqrt(kT))``) from the closed-loop poles of eq 12.2-12.3.

Estimators
----------
``estimator='log'`` (default) is the book's least-squares estimate applied to the exponential form
of the power, eq 12.31 (``p = pm exp(2 mu a.s / h^2)``): with ``y = ln p + mu |a|^2/h^2`` the model
``y = ln p0 - mu |s|^2/h^2 + (2 mu/h^2) a.s`` is *linear* in ``[1, a]``, so without noise the
estimate is exact for any offset inside the beam.  ``estimator='linear'`` is eq 12.22-12.28
verbatim: ``dp = p - mean(p)`` regressed on ``g k_i`` with ``g = 2 p0 mu r/h^2`` (eq 12.23), the
offset from the window's mean position; it has the small bias of the first-order expansion
eq 12.19 (-0.15 mdeg for a (2, -1.5) mdeg offset on the book's conscan).  Under power noise they
differ: at 20 dB SNR and above both scatter alike (the log estimator weights ``dp/p ~ dp/pm``),
below it the logarithm of noisy powers biases the log estimate (one 60-s conscan, (2, -1.5) mdeg
off: bias +0.03 / +0.22 / +0.77 mdeg at 20 / 12 / 6 dB, std 0.10 / 0.29 / 0.73; linear -0.15 and
0.09 / 0.23 / 0.46), so use ``linear`` at low SNR.  Powers below ``power_floor`` x ``p0`` (0.05)
enter the log estimator at that floor (a noise sample near zero or negative was taken at 1e-6,
ln = -13.8, and threw the estimate 5 mdeg at 0 dB).

The regressor is the scan pattern (``a_i`` of eq 12.11 etc.) unless the caller passes the
*measured* antenna offsets (encoder minus command) with each sample: then the position loop's
lag and attenuation of the scan motion and any moving correction inside the window do not bias
the estimate, and the estimate is the target's offset from the commanded trajectory.

Every class: ``validate(changes) -> str | None`` and ``set_params(**changes)`` (invalid values
never change state).  Randomness only through ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

__all__ = [
    "MU",
    "LimitCycleMonitor",
    "KA_BEAMWIDTH_MDEG",
    "beam_power",
    "RfReceiver",
    "ScanPattern",
    "ScanEstimator",
    "MonopulseDetector",
    "RfBeamController",
    "monopulse_loop_parameters",
    "SCAN_KINDS",
    "BOOK_SCANS",
    "book_scan",
]

#: mu = 4 ln 2 of eq 12.18.
MU = 4.0 * math.log(2.0)
#: Sum-channel voltage below which a nonlinear monopulse detector has no signal at all
#: (-120 dB; only reached first with an infinite null depth): MonopulseDetector out of lock.
SUM_FLOOR = 1e-6
#: Machine epsilon of a float: the rounding of the scan estimator's uncentred sums.
EPS = float(np.finfo(float).eps)
#: Ka-band half-power beamwidth (Ch. 12.3.1), mdeg.
KA_BEAMWIDTH_MDEG = 17.0
SCAN_KINDS = ("conscan", "lissajous", "rosette")
#: Book scan parameters: conscan r = 1.55 (Ch. 12.3.1), Lissajous n = 3, m = 4, r = 1.55
#: (Fig. 12.20), rosette n = 1, m = 3, r = 1.10 (Fig. 12.23); period 60 s, 50-Hz sampling.
BOOK_SCANS = {
    "conscan": dict(kind="conscan", radius_mdeg=1.55, period_s=60.0, n=1, m=1),
    "lissajous": dict(kind="lissajous", radius_mdeg=1.55, period_s=60.0, n=3, m=4),
    "rosette": dict(kind="rosette", radius_mdeg=1.10, period_s=60.0, n=1, m=3),
}


#: the farthest a scan of radius r goes from its centre, in r: |k(t)| at most 1 (conscan,
#: eq 12.11), sqrt 2 (Lissajous, eq 12.29), 2 (rosette, eq 12.36)
SCAN_REACH = {"conscan": 1.0, "lissajous": math.sqrt(2.0), "rosette": 2.0}


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _real(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _finite(name: str, x: Any) -> str | None:
    if not _real(x):
        return f"{name} must be a real number (got {x!r})"
    if not math.isfinite(x):
        return f"{name} must be finite (got {x!r})"
    return None


def _positive(name: str, x: Any) -> str | None:
    r = _finite(name, x)
    if r:
        return r
    return None if x > 0 else f"{name} must be > 0 (got {x!r})"


def _nonneg(name: str, x: Any) -> str | None:
    r = _finite(name, x)
    if r:
        return r
    return None if x >= 0 else f"{name} must be >= 0 (got {x!r})"


def _positive_or_inf(name: str, x: Any) -> str | None:
    """> 0, +inf allowed (never), NaN rejected."""
    if _real(x) and x == math.inf:
        return None
    return _positive(name, x)


#: the lowest SNR (dB) taken: a noise 1e5 times the signal (audit helper-86: below about
#: -6170 dB, 10^(-snr/20) overflowed at the first sample)
MIN_SNR_DB = -100.0


def _snr(name: str, x: Any) -> str | None:
    """SNR in dB: a real number >= :data:`MIN_SNR_DB`, +inf allowed (no noise), NaN rejected."""
    if not _real(x):
        return f"{name} must be a real number in dB (got {x!r})"
    if math.isnan(x) or x < MIN_SNR_DB:
        return f"{name} must be a number of dB >= {MIN_SNR_DB:g}, or +inf (got {x!r})"
    return None


def _bool(name: str, x: Any) -> str | None:
    return None if isinstance(x, (bool, np.bool_)) else f"{name} must be a bool (got {x!r})"


def _posint(name: str, x: Any) -> str | None:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1:
        return f"{name} must be a positive integer (got {x!r})"
    return None


def _seed(x: Any) -> str | None:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 0:
        return f"seed must be a non-negative integer (got {x!r})"
    return None


class _Params:
    """Small base: ``params()``, ``validate()``, ``set_params()`` over a ``_p`` dict."""

    PARAMS: tuple[str, ...] = ()

    def _check(self, p: dict) -> str | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def params(self) -> dict:
        return dict(self._p)

    def validate(self, changes: dict) -> str | None:
        """None if ``changes`` merged with the current values are acceptable, else the reason."""
        for k in changes:
            if k not in self.PARAMS:
                return (f"unknown parameter {k!r} for {type(self).__name__} "
                        f"(valid: {', '.join(self.PARAMS)})")
        return self._check({**self._p, **changes})

    def set_params(self, **changes) -> None:
        """Apply ``changes`` (ValueError and no change if invalid)."""
        r = self.validate(changes)
        if r:
            raise ValueError(r)
        old = dict(self._p)
        self._p.update(changes)
        self._applied(old, changes)

    def _applied(self, old: dict, changes: dict) -> None:
        pass

    def __getattr__(self, name):
        p = self.__dict__.get("_p")
        if p is not None and name in p:
            return p[name]
        raise AttributeError(name)


# --------------------------------------------------------------------------------------------
# received power, eq 12.18
# --------------------------------------------------------------------------------------------
def beam_power(el_error_mdeg, xel_error_mdeg, p0: float = 1.0,
               beamwidth_mdeg: float = KA_BEAMWIDTH_MDEG):
    """Noise-free carrier power of eq 12.18, ``p0 exp(-mu (e_el^2 + e_xel^2)/h^2)``.

    Works on scalars and numpy arrays.  At ``eps = h/2`` the power is ``p0/2`` (half-power beamwidth).
    """
    e2 = np.square(el_error_mdeg) + np.square(xel_error_mdeg)
    out = p0 * np.exp(-MU * e2 / beamwidth_mdeg ** 2)
    return float(out) if np.ndim(out) == 0 else out


class RfReceiver(_Params):
    """Received carrier power with the disturbances of Ch. 12.3.5.

    ``p_i = p0 (1 + spin_amplitude sin(2 pi spin_frequency_hz t)) exp(-mu eps_i^2/h^2) + v_i``
    (eq 12.18) where ``eps_i`` is the error between the target and the *disturbed* antenna
    position (random position noise ``position_noise_el_mdeg``/``_xel_mdeg``, 1 sigma per sample,
    the "1-mdeg noise" of Tables 12.3-12.4) and ``v_i`` white receiver noise of standard
    deviation ``p0 10^(-snr_db/20)`` (``snr_db = 20`` is the "10 % of peak power" of Table 12.5;
    ``snr_db = inf``: no noise).  The spin term is the "harmonic power variation" (Fig. 12.25).
    """

    PARAMS = ("beamwidth_mdeg", "p0", "snr_db", "spin_amplitude", "spin_frequency_hz",
              "position_noise_el_mdeg", "position_noise_xel_mdeg", "seed")

    def __init__(self, beamwidth_mdeg: float = KA_BEAMWIDTH_MDEG, p0: float = 1.0,
                 snr_db: float = math.inf, spin_amplitude: float = 0.0,
                 spin_frequency_hz: float = 0.0, position_noise_el_mdeg: float = 0.0,
                 position_noise_xel_mdeg: float = 0.0, seed: int = 0):
        p = dict(beamwidth_mdeg=beamwidth_mdeg, p0=p0, snr_db=snr_db,
                 spin_amplitude=spin_amplitude, spin_frequency_hz=spin_frequency_hz,
                 position_noise_el_mdeg=position_noise_el_mdeg,
                 position_noise_xel_mdeg=position_noise_xel_mdeg, seed=seed)
        r = self._check(p)
        if r:
            raise ValueError(r)
        self._p = p
        self._rng = np.random.default_rng(seed)

    def _check(self, p: dict) -> str | None:
        r = (_positive("beamwidth_mdeg", p["beamwidth_mdeg"]) or _positive("p0", p["p0"])
             or _snr("snr_db", p["snr_db"]) or _nonneg("spin_amplitude", p["spin_amplitude"])
             or _nonneg("spin_frequency_hz", p["spin_frequency_hz"])
             or _nonneg("position_noise_el_mdeg", p["position_noise_el_mdeg"])
             or _nonneg("position_noise_xel_mdeg", p["position_noise_xel_mdeg"])
             or _seed(p["seed"]))
        if r:
            return r
        if p["spin_amplitude"] >= 1.0:
            return f"spin_amplitude must be < 1 (fraction of p0; got {p['spin_amplitude']})"
        return None

    def _applied(self, old: dict, changes: dict) -> None:
        if "seed" in changes:
            self._rng = np.random.default_rng(self._p["seed"])

    @property
    def noise_std(self) -> float:
        """Receiver power-noise standard deviation ``p0 10^(-snr/20)``."""
        s = self._p["snr_db"]
        return 0.0 if s == math.inf else self._p["p0"] * 10.0 ** (-s / 20.0)

    def power(self, el_error_mdeg, xel_error_mdeg, t_s=0.0):
        """Received power for error(s) ``target - antenna`` (scalars or arrays of samples)."""
        p = self._p
        el = np.asarray(el_error_mdeg, dtype=float)
        xel = np.asarray(xel_error_mdeg, dtype=float)
        shape = np.broadcast(el, xel, np.asarray(t_s, dtype=float)).shape
        if p["position_noise_el_mdeg"] > 0:
            el = el - p["position_noise_el_mdeg"] * self._rng.standard_normal(shape)
        if p["position_noise_xel_mdeg"] > 0:
            xel = xel - p["position_noise_xel_mdeg"] * self._rng.standard_normal(shape)
        p0 = p["p0"]
        if p["spin_amplitude"] > 0:
            p0 = p0 * (1.0 + p["spin_amplitude"]
                       * np.sin(2 * math.pi * p["spin_frequency_hz"] * np.asarray(t_s, float)))
        out = beam_power(el, xel, p0, p["beamwidth_mdeg"]) * np.ones(shape)
        sd = self.noise_std
        if sd > 0:
            out = out + sd * self._rng.standard_normal(shape)
        return float(out) if out.ndim == 0 else out


# --------------------------------------------------------------------------------------------
# scan patterns, eq 12.11, 12.29, 12.36
# --------------------------------------------------------------------------------------------
class ScanPattern(_Params):
    """Scan offset added to the antenna command, ``a(t) = r k(t)``.

    * ``conscan``: ``k = [cos wt, sin wt]`` (eq 12.11, 12.24),
    * ``lissajous``: ``k = [sin n wt, sin m wt]`` (eq 12.29, 12.35),
    * ``rosette``: ``k = [cos n wt + cos m wt, sin n wt - sin m wt]`` (eq 12.36, 12.39),

    ``w = 2 pi/period_s``.  Offsets in mdeg, ``[el, xel]``.  Changing a parameter takes effect at
    the next sample (the caller restarts the estimator window).
    """

    PARAMS = ("kind", "radius_mdeg", "period_s", "n", "m")

    def __init__(self, kind: str = "conscan", radius_mdeg: float = 1.55, period_s: float = 60.0,
                 n: int | None = None, m: int | None = None):
        book = BOOK_SCANS.get(kind, BOOK_SCANS["conscan"])
        p = dict(kind=kind, radius_mdeg=radius_mdeg, period_s=period_s,
                 n=book["n"] if n is None else n, m=book["m"] if m is None else m)
        r = self._check(p)
        if r:
            raise ValueError(r)
        self._p = p

    def _check(self, p: dict) -> str | None:
        if p["kind"] not in SCAN_KINDS:
            return f"kind must be one of {SCAN_KINDS} (got {p['kind']!r})"
        r = (_positive("radius_mdeg", p["radius_mdeg"]) or _positive("period_s", p["period_s"])
             or _posint("n", p["n"]) or _posint("m", p["m"]))
        if r:
            return r
        if p["kind"] != "conscan" and p["n"] == p["m"]:
            return (f"{p['kind']} needs n != m (got n = m = {p['n']}): the EL and XEL "
                    "regressors would be dependent (eq 12.35/12.39)")
        return None

    @property
    def omega(self) -> float:
        return 2.0 * math.pi / self._p["period_s"]

    def basis(self, t_s):
        """Regressor ``k(t)`` without ``g`` (eq 12.24, 12.35, 12.39): arrays ``(k_el, k_xel)``."""
        w = self.omega
        t = np.asarray(t_s, dtype=float)
        kind, n, m = self._p["kind"], self._p["n"], self._p["m"]
        if kind == "conscan":
            return np.cos(w * t), np.sin(w * t)
        if kind == "lissajous":
            return np.sin(n * w * t), np.sin(m * w * t)
        return np.cos(n * w * t) + np.cos(m * w * t), np.sin(n * w * t) - np.sin(m * w * t)

    def offset(self, t_s):
        """Scan offset ``(el_mdeg, xel_mdeg)`` at ``t_s`` (scalars or arrays)."""
        ke, kx = self.basis(t_s)
        r = self._p["radius_mdeg"]
        if np.ndim(ke) == 0:
            return float(r * ke), float(r * kx)
        return r * ke, r * kx

    def mean_power_loss(self, beamwidth_mdeg: float = KA_BEAMWIDTH_MDEG, t=None) -> float:
        """Mean relative power loss over a period for an on-target antenna (eq 12.21, 12.33)."""
        if t is None:
            t = np.arange(0, self._p["period_s"], self._p["period_s"] / 3000.0)
        ae, ax = self.offset(t)
        return float(1.0 - np.mean(beam_power(ae, ax, 1.0, beamwidth_mdeg)))


def book_scan(kind: str, **overrides) -> ScanPattern:
    """The book's scan of ``kind`` (:data:`BOOK_SCANS`) with optional overrides."""
    return ScanPattern(**{**BOOK_SCANS[kind], **overrides})


# --------------------------------------------------------------------------------------------
# least-squares scan estimator, eq 12.22-12.28
# --------------------------------------------------------------------------------------------
class ScanEstimator(_Params):
    """Target-offset estimate from the received power during a scan.

    ``push(t_s, power, a_el=None, a_xel=None)`` adds one sample (50 Hz in the book); it returns the
    new estimate ``(s_el_mdeg, s_xel_mdeg)`` when one is made, else None:

    * regular scan (``sliding=False``): at the end of each full period, from that period's
      samples (eq 12.28);
    * sliding window (``sliding=True``, Ch. 12.3.2): the first estimate after one full period,
      then every ``update_s`` over the last full period (Fig. 12.18b).

    ``a_el, a_xel``: measured antenna offsets from the scan centre (optional; default the pattern
    offset ``r k(t)``).  ``estimator``: ``'log'`` (exact for the Gaussian beam, eq 12.31) or
    ``'linear'`` (eq 12.22-12.28 verbatim, ``g`` of eq 12.23 with ``p0``).  ``dt_s``: sampling
    period, fixed.  Parameter changes clear the window (a new scan starts).
    ``max_frequency_hz``: the highest scan harmonic, ``max(n, m) / period_s``, allowed (1 Hz:
    below the structure's first modes, so the beam follows the encoder).

    Windows that give no estimate (:attr:`rejected` counts them, :attr:`last_reject_reason`
    says why): the target out of the beam (mean power below :attr:`MIN_POWER_FRACTION` of
    ``p0``: the power is noise, and in real time, where the scan started while the antenna was
    still acquiring the target, that first estimate drove the correction to its clamp, from
    where the beam never found the target again); the antenna not following the scan (its
    measured offsets spread less than :attr:`MIN_FOLLOW_FRACTION` of the radius, or a singular
    fit); an estimate more than a beamwidth from the scan centre (noise); an estimate whose
    1-sigma uncertainty exceeds ``max_sigma_mdeg`` (noise: a low SNR or a small radius). The
    uncertainty is eq 12.28's covariance ``sigma^2 (K^T K)^-1`` with ``sigma^2`` the window's
    residual variance (:attr:`last_sigma_mdeg`, per axis): the beamwidth bound alone let a
    0.1-mdeg conscan at 20 dB SNR step the correction by up to 3.3 mdeg on noise every period.
    The residuals see white noise only: an error correlated with the scan (a power variation at
    the scan frequency, Fig. 12.25) biases the estimate without raising its sigma.

    A sample with a non-finite power or offset is not entered (:attr:`dropped_nonfinite`
    counts it): one NaN in the running sums rejected every estimate for about two windows, as
    "noise".

    Cost: :meth:`push` keeps the window's normal-equation sums (the 3 x 3 ``K^T K`` and ``K^T y``
    of eq 12.28 with an intercept, which gives the linear estimator's centred regression the
    same slopes) and slides them by one sample, so an estimate costs O(1) whatever the window:
    a 3600-s sliding scan updated every 20-ms tick used to rebuild and solve a 180 000-row
    least-squares problem per tick. The sums are recomputed from the window once per window
    length, so rounding does not accumulate; the estimates equal :meth:`estimate` on the
    window's samples (to about 1e-12).
    """

    PARAMS = ("beamwidth_mdeg", "p0", "sliding", "update_s", "estimator", "power_floor",
              "max_frequency_hz", "max_sigma_mdeg")
    #: no estimate from a window whose mean received power is below this share of ``p0``:
    #: the target is more than ~0.9 beamwidths off (outside the beam, eq 12.18)
    MIN_POWER_FRACTION = 0.1
    #: no estimate from a window in which the antenna moved less than this share of the scan
    #: radius (the measured offsets' spread, :meth:`_followed_reason`)
    MIN_FOLLOW_FRACTION = 0.25
    #: a sample whose power leaves the window above this multiple of ``p0`` makes the sums be
    #: recomputed exactly at once (its rounding had absorbed the other samples' power)
    HUGE_POWER_FACTOR = 1e6

    def __init__(self, pattern: ScanPattern, dt_s: float = 0.02,
                 beamwidth_mdeg: float = KA_BEAMWIDTH_MDEG, p0: float = 1.0,
                 sliding: bool = False, update_s: float = 5.0, estimator: str = "log",
                 power_floor: float = 0.05, max_frequency_hz: float = 1.0,
                 max_sigma_mdeg: float = 1.0):
        if _positive("dt_s", dt_s):
            raise ValueError(_positive("dt_s", dt_s))
        self.dt_s = float(dt_s)
        self.pattern = pattern
        p = dict(beamwidth_mdeg=beamwidth_mdeg, p0=p0, sliding=sliding, update_s=update_s,
                 estimator=estimator, power_floor=power_floor, max_frequency_hz=max_frequency_hz,
                 max_sigma_mdeg=max_sigma_mdeg)
        r = self._check(p)
        if r:
            raise ValueError(r)
        self._p = p
        self.estimates = 0
        self.rejected = 0               # windows that gave no estimate (last_reject_reason)
        self.last_mean_power: float | None = None
        #: why the last window gave no estimate (None: it gave one, or no window yet)
        self.last_reject_reason: str | None = None
        self.last_estimate: tuple[float, float] | None = None
        #: 1-sigma uncertainty (EL, XEL mdeg) of the last window's estimate (eq 12.28)
        self.last_sigma_mdeg: tuple[float, float] | None = None
        self.dropped_nonfinite = 0      # samples with a non-finite power or offset, not used
        self._pattern_reason: str | None = None     # why the current pattern is unusable
        self._pattern_seen = pattern.params()       # the pattern as last checked
        self.reset()

    def _check(self, p: dict, pattern: ScanPattern | None = None) -> str | None:
        pattern = pattern or self.pattern
        r = (_positive("beamwidth_mdeg", p["beamwidth_mdeg"]) or _positive("p0", p["p0"])
             or _bool("sliding", p["sliding"]) or _positive("update_s", p["update_s"])
             or _positive("power_floor", p["power_floor"])
             or _positive("max_frequency_hz", p["max_frequency_hz"])
             or _positive("max_sigma_mdeg", p["max_sigma_mdeg"]))
        if r:
            return r
        if p["estimator"] not in ("log", "linear"):
            return f"estimator must be 'log' or 'linear' (got {p['estimator']!r})"
        return self.check_pattern(pattern.params(), p)

    def check_pattern(self, pat: dict, p: dict | None = None) -> str | None:
        """Reason why scan pattern parameters ``pat`` cannot be used with this estimator."""
        p = p or self._p
        h = p["beamwidth_mdeg"]
        reach = pat["radius_mdeg"] * SCAN_REACH.get(pat["kind"], 1.0)
        if reach >= h:
            return (f"scan radius {pat['radius_mdeg']:g} mdeg: the {pat['kind']} reaches "
                    f"{reach:.3g} mdeg from the centre, which must be below the beamwidth "
                    f"{h:g} mdeg (the scan would leave the beam; the weak samples bias the "
                    f"estimate)")
        try:
            on_target = 1.0 - ScanPattern(**pat).mean_power_loss(h)
        except ValueError as exc:
            return str(exc)
        if on_target < self.MIN_POWER_FRACTION:
            # audit helper-162: a conscan beyond 0.911 h (15.5 mdeg at Ka band) was accepted,
            # then every window, on the target too, was rejected as "target outside the beam"
            return (f"scan radius {pat['radius_mdeg']:g} mdeg: the {pat['kind']} itself leaves "
                    f"the beam: on the target its mean power is {on_target:.3g} of p0 (eq "
                    f"12.21/12.33, beamwidth {h:g} mdeg), below the estimator's power gate "
                    f"{self.MIN_POWER_FRACTION:g}: every window would be rejected")
        n = pat["period_s"] / self.dt_s
        if n < 8 * max(pat["n"], pat["m"]):
            return (f"scan period {pat['period_s']:g} s is too short for dt = {self.dt_s:g} s "
                    f"(need at least {8 * max(pat['n'], pat['m'])} samples per period)")
        f = max(pat["n"], pat["m"]) / pat["period_s"]
        if f > p["max_frequency_hz"]:
            # the antenna must follow the scan as a rigid body: a faster scan rings the
            # structure (34-m: 2-3 Hz modes), the beam then differs from the encoder the
            # estimate uses, and the scan loop diverged (0.5-s conscan: 18 mdeg, 0.2 s: 32 mdeg)
            return (f"scan period {pat['period_s']:g} s gives a {f:.3g}-Hz scan "
                    f"(harmonic {max(pat['n'], pat['m'])}), above max_frequency_hz "
                    f"{p['max_frequency_hz']:g} Hz: the antenna would not follow it as a rigid "
                    f"body (at least {max(pat['n'], pat['m']) / p['max_frequency_hz']:.3g} s)")
        if p["sliding"] and p["update_s"] > pat["period_s"]:
            return (f"update_s = {p['update_s']:g} s must not exceed the scan period "
                    f"{pat['period_s']:g} s (sliding window, Ch. 12.3.2)")
        return None

    def _applied(self, old: dict, changes: dict) -> None:
        # the change passed _check, which checked the current pattern too (audit helper-162:
        # a reason found before, for a pattern a wider beam now admits, stuck)
        # a pattern changed behind the estimator since the last push restarts the window here
        # too: marked seen below, push no longer saw the change and indexed past the old ring
        # (review helper-171 F2, the helper-86 IndexError back)
        pattern_changed = self.pattern._p != self._pattern_seen
        self._set_pattern_reason(None)
        if pattern_changed or set(changes) - {"max_sigma_mdeg"}:   # (the gate alone keeps it)
            self.reset()

    def _set_pattern_reason(self, reason: str | None) -> None:
        """Record the check of the current pattern; a pattern reason shown as the last
        rejection is cleared when the pattern is valid again (audit helper-162)."""
        if reason is None and self._pattern_reason is not None \
                and self.last_reject_reason == self._pattern_reason:
            self.last_reject_reason = None
        self._pattern_reason = reason
        self._pattern_seen = self.pattern.params()

    def set_pattern(self, **changes) -> None:
        """Change the scan pattern (validated against the beamwidth; restarts the window)."""
        r = self.pattern.validate(changes) or self.check_pattern({**self.pattern.params(),
                                                                   **changes})
        if r:
            raise ValueError(r)
        self.pattern.set_params(**changes)
        self._set_pattern_reason(None)
        self.reset()

    @property
    def samples_per_period(self) -> int:
        return max(1, int(round(self.pattern.period_s / self.dt_s)))

    def reset(self) -> None:
        """Start a new scan window (keeps the estimate count)."""
        n = self.samples_per_period
        self._ring = np.zeros((n, 4))       # the window's (a_el, a_xel, y, power) rows
        self._count = 0                     # samples pushed into this window
        self._sums = [0.0] * 11             # sums of _terms() over the window
        self._since = 0
        self._first_done = False

    def _y(self, power: float, a_el: float, a_xel: float) -> float:
        """The regression target of a sample: ``ln p + mu |a|^2 / h^2`` (log) or ``p``."""
        p = self._p
        if p["estimator"] == "log":
            return (math.log(max(power, p["power_floor"] * p["p0"]))
                    + MU * (a_el * a_el + a_xel * a_xel) / p["beamwidth_mdeg"] ** 2)
        return power

    @staticmethod
    def _terms(ae: float, ax: float, y: float, p: float) -> tuple:
        """``[1, ae, ax, ae^2, ae ax, ax^2, y, ae y, ax y, p, y^2]`` of one sample (plain floats:
        a sample costs microseconds, not numpy's per-call overhead)."""
        return (1.0, ae, ax, ae * ae, ae * ax, ax * ax, y, ae * y, ax * y, p, y * y)

    def _followed_reason(self) -> str | None:
        """Why the window's antenna offsets cannot carry an estimate, else None: the antenna
        did not make the scan (a stopped position loop, a braked plant, a constant /encoder).
        The centred covariance of the measured offsets must have both eigenvalues at least
        that of a scan of :attr:`MIN_FOLLOW_FRACTION` of the radius (``(f r)^2 / 2``): with no
        motion eq 12.28 is singular (the node crashed) and nearly no motion made the estimates
        run to the correction's clamp, where the beam never found the target again."""
        n, se, sx, see, sex, sxx = self._sums[:6]
        me, mx = se / n, sx / n
        cov = np.array([[see / n - me * me, sex / n - me * mx],
                        [sex / n - me * mx, sxx / n - mx * mx]])
        need = (self.MIN_FOLLOW_FRACTION * self.pattern.radius_mdeg) ** 2 / 2.0
        low = float(np.linalg.eigvalsh(cov)[0])
        if not low >= need:
            return (f"the antenna did not follow the scan (measured scan motion "
                    f"{math.sqrt(max(low, 0.0) * 2.0):.3g} mdeg, below "
                    f"{self.MIN_FOLLOW_FRACTION:g} of the {self.pattern.radius_mdeg:g}-mdeg radius)")
        return None

    def _solve(self) -> tuple[float, float, float, float]:
        """eq 12.28 from the sums: regressor ``[1, c a_el, c a_xel]`` (``c = 2 mu / h^2``,
        times ``p0`` for the linear estimator), so the slopes are ``(S^-1 b)[1:] / c``.
        Returns ``(s_el, s_xel, sigma_el, sigma_xel)``: the estimate and its 1-sigma
        uncertainty, ``sqrt(sigma^2 (S^-1)_ii) / c`` with ``sigma^2 = (y^T y - theta^T b) /
        (n - 3)``, the residual variance of the fit.

        The log estimate is the target offset itself (the frame of ``a``); the linear one
        (eq 12.22-12.28, a first-order expansion about the scan centre) is the offset from
        the window's mean position, which is added: fed as it was to the RF loop's
        ``c += g (s - c)`` the correction was subtracted twice (half the offset at g 0.5, a
        limit cycle at 1.5). ``numpy.linalg.LinAlgError`` if singular."""
        n, se, sx, see, sex, sxx, sy, sey, sxy, _, syy = self._sums
        S = np.array([[n, se, sx], [se, see, sex], [sx, sex, sxx]])
        b = np.array([sy, sey, sxy])
        th = np.linalg.solve(S, b)
        c = 2 * MU / self._p["beamwidth_mdeg"] ** 2
        # the residual sum ``y^T y - theta^T b`` is a difference of uncentred sums, known only to
        # their rounding (about n eps y^T y): below that it is reported as that bound, not as
        # the difference (audit helper-162: rounding made it negative at a 1e-9-mdeg radius
        # and the clamp to 0 reported sigma 0, so a wrong estimate passed the sigma gate).
        # A floor, not a refusal: a noiseless window (the node's default 200 dB SNR) has a
        # true residual below the rounding and its estimate is exact.
        with np.errstate(over="ignore", invalid="ignore"):  # (a huge sample: inf, rejected)
            var = max(syy - float(th @ b), n * EPS * abs(syy)) / max(n - 3.0, 1.0)
        Si = np.diag(np.linalg.inv(S))
        sig = (math.sqrt(var * max(Si[1], 0.0)), math.sqrt(var * max(Si[2], 0.0)))
        if self._p["estimator"] == "linear":
            c *= self._p["p0"]
            return (float(se / n + th[1] / c), float(sx / n + th[2] / c),
                    sig[0] / c, sig[1] / c)
        return float(th[1] / c), float(th[2] / c), sig[0] / c, sig[1] / c

    def push(self, t_s: float, power: float, a_el: float | None = None,
             a_xel: float | None = None):
        if a_el is None or a_xel is None:
            a_el, a_xel = self.pattern.offset(t_s)
        a_el, a_xel, power = float(a_el), float(a_xel), float(power)
        if not (math.isfinite(power) and math.isfinite(a_el) and math.isfinite(a_xel)):
            self.dropped_nonfinite += 1
            return None
        n = self.samples_per_period
        if self.pattern._p != self._pattern_seen:
            # the pattern changed on it (``est.pattern.set_params``, not :meth:`set_pattern`):
            # a new window (of the new length: audit helper-86, the old ring gave an
            # IndexError), and the pattern checked as set_pattern does (review helper-88: a
            # 0.06-s period the constructor refuses gave estimates). Audit helper-162: on any
            # change, not only of the sample count (a radius leaving the beam was used, and a
            # reason stuck after the pattern was fixed at the same period)
            self.reset()
            n = self.samples_per_period
            self._set_pattern_reason(self.check_pattern(self.pattern.params()))
        if self._pattern_reason:
            if self._count == 0:                # (once per window's worth of samples)
                self.rejected += 1
                self.last_reject_reason = self._pattern_reason
            self._count = (self._count + 1) % n
            return None
        i = self._count % n
        row = (a_el, a_xel, self._y(power, a_el, a_xel), power)
        sums = self._sums
        huge = False
        if self._count >= n:
            old = self._ring[i].tolist()
            # a leaving power far above any received one (1e200) had absorbed the rest of the
            # window in the power sums: the window read "target outside the beam" until the
            # next exact recompute (audit helper-162: 19 lost updates); recompute now
            huge = not abs(old[3]) <= self.HUGE_POWER_FACTOR * self._p["p0"]
            sums[:] = [a - b for a, b in zip(sums, self._terms(*old))]
        self._ring[i] = row
        sums[:] = [a + b for a, b in zip(sums, self._terms(*row))]
        self._count += 1
        if i == n - 1 or huge:  # once per window length: the exact sums again (no drift)
            ring = self._ring
            ae, ax, y = ring[:, 0], ring[:, 1], ring[:, 2]
            with np.errstate(over="ignore", invalid="ignore"):  # (a huge sample: inf, rejected)
                self._sums = [float(n), float(ae.sum()), float(ax.sum()),
                              float(ae @ ae), float(ae @ ax), float(ax @ ax), float(y.sum()),
                              float(ae @ y), float(ax @ y), float(ring[:, 3].sum()),
                              float(y @ y)]
        self._since += 1
        if self._count < n:
            return None
        if self._p["sliding"] and self._first_done:
            step = max(1, int(round(self._p["update_s"] / self.dt_s)))
        else:
            step = n
        if self._since < step:
            return None
        self._since = 0
        self._first_done = True
        mean_power = self._sums[9] / self._sums[0]
        self.last_mean_power = mean_power
        if mean_power < self.MIN_POWER_FRACTION * self._p["p0"]:
            # the target is outside the beam (the antenna still acquiring, a slew): the
            # received power is noise and the fit of eq 12.28 meaningless; it drove the
            # correction to its clamp in real time, from where the beam never found the target
            return self._reject(
                f"target outside the beam (mean power {mean_power:.3g} of the last scan, "
                f"below {self.MIN_POWER_FRACTION:g})")
        reason = self._followed_reason()
        if reason:
            return self._reject(reason)
        try:
            *est, sig_el, sig_xel = self._solve()
        except np.linalg.LinAlgError:
            return self._reject("the scan regressors are singular (no scan motion)")
        est = (est[0], est[1])
        self.last_sigma_mdeg = (sig_el, sig_xel)
        n, se, sx = self._sums[:3]
        off = math.hypot(est[0] - se / n, est[1] - sx / n)
        if not off <= self._p["beamwidth_mdeg"]:
            # inside the beam (the power check) the estimate cannot be a beamwidth from the
            # scan centre: noise (a low SNR), not a measurement
            return self._reject(f"estimate {off:.3g} mdeg from the scan centre, beyond the "
                                f"{self._p['beamwidth_mdeg']:g}-mdeg beam (noise)")
        sig = max(sig_el, sig_xel)
        if not sig <= self._p["max_sigma_mdeg"]:
            return self._reject(
                f"estimate uncertainty {sig:.3g} mdeg (1 sigma, eq 12.28 residuals) above "
                f"{self._p['max_sigma_mdeg']:g} mdeg (noise: a low SNR or a small scan radius)")
        self.estimates += 1
        self.last_estimate = est
        self.last_reject_reason = None
        return est

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.last_reject_reason = reason
        return None

    def estimate(self, power, a_el, a_xel) -> tuple[float, float]:
        """Least-squares estimate (eq 12.28) from one window of samples."""
        p = self._p
        h2 = p["beamwidth_mdeg"] ** 2
        power = np.asarray(power, float)
        a_el = np.asarray(a_el, float)
        a_xel = np.asarray(a_xel, float)
        if p["estimator"] == "log":
            y = (np.log(np.maximum(power, p["power_floor"] * p["p0"]))
                 + MU * (a_el ** 2 + a_xel ** 2) / h2)
            K = np.column_stack([np.ones_like(y), 2 * MU / h2 * a_el, 2 * MU / h2 * a_xel])
            sol = np.linalg.lstsq(K, y, rcond=None)[0]
            return float(sol[1]), float(sol[2])
        # eq 12.22-12.28: dp = p - pm regressed on g k_i = (2 p0 mu / h^2) a_i
        dp = power - power.mean()
        K = 2 * p["p0"] * MU / h2 * np.column_stack([a_el - a_el.mean(), a_xel - a_xel.mean()])
        sol = np.linalg.lstsq(K, dp, rcond=None)[0]
        return float(a_el.mean() + sol[0]), float(a_xel.mean() + sol[1])


# --------------------------------------------------------------------------------------------
# monopulse, Ch. 12.2
# --------------------------------------------------------------------------------------------
def _difference_lnslope(theta: float, h: float, s: float) -> float:
    """``d/dtheta ln(g tanh(theta/s))`` with ``g = exp(-mu theta^2/(2 h^2))``: decreasing in
    ``theta`` (both terms are), so the difference pattern has one peak."""
    x = 2.0 * theta / s
    return -MU * theta / (h * h) + (2.0 / (s * math.sinh(x)) if x < 700.0 else 0.0)


def _difference_peak(h: float, s: float) -> tuple[float, float]:
    """``(theta, g tanh(theta/s))`` at the peak of the nonlinear detector's difference pattern
    (beamwidth ``h``, slope range ``s``, mdeg): bisection on :func:`_difference_lnslope`."""
    lo, hi = 0.0, max(h, s)
    while _difference_lnslope(hi, h, s) > 0.0:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if _difference_lnslope(mid, h, s) > 0.0 else (lo, mid)
    theta = 0.5 * (lo + hi)
    return theta, math.exp(-MU * theta * theta / (2.0 * h * h)) * math.tanh(theta / s)


def _difference_root(h: float, s: float, leak: float) -> float:
    """The inner root ``theta`` (mdeg) of ``g tanh(theta/s) = leak`` (below the peak, where the
    pattern rises), the detector's boresight shift; ``leak`` below the peak
    (:meth:`MonopulseDetector._check`)."""
    lo, hi = 0.0, _difference_peak(h, s)[0]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        f = math.exp(-MU * mid * mid / (2.0 * h * h)) * math.tanh(mid / s)
        lo, hi = (mid, hi) if f < leak else (lo, mid)
    return 0.5 * (lo + hi)


class MonopulseDetector(_Params):
    """Monopulse pointing-error detector with a measurement delay (Ch. 12.2, Fig. 12.9).

    ``step(el_error_mdeg, xel_error_mdeg) -> (el_meas, xel_meas, power)`` once per sample
    ``dt_s``; the measurement is delayed by ``delay_s`` (0.1 s, Ch. 12.2.5; rounded to samples).
    A new or reset delay line holds no measurement: NaN (:attr:`filling`) until the first one
    comes through.

    * ``detector='linear'``: ``e_meas = e + eta``, ``eta`` white, ``noise_mdeg`` 1 sigma per axis
      (the 1-mdeg "monopulse receiver noise" of Ch. 12.2.4).
    * ``detector='nonlinear'`` (Fig. 12.9b): ``(el, xel) -> (theta, phi)``; sum pattern
      ``g = exp(-mu theta^2/(2 h^2))`` (voltage of eq 12.18); difference pattern of two squinted
      Gaussian beams ``h = g tanh(kappa theta) e^{j phi} + 10^(-null_depth_db/20)`` (the finite
      null depth modelled "by adding a coherent signal to the difference pattern", Ch. 12.2.5),
      ``kappa = 1/slope_range_mdeg``; BVR: ratio ``h/g`` plus complex noise of standard deviation
      ``1/sqrt(2 SNR g^2)`` per component (``SNR = 10^(snr_db/10) T_update``: ``snr_db`` is the
      carrier-to-noise density Pc/N0 in dB-Hz, the ``pc_n0`` block of Fig. 12.9a, and
      ``T_update = dt_s``), rotated by the calibration phase error ``calib_phase_deg`` plus the
      demodulation noise ``eta_phi`` (``demod_noise_deg`` 1 sigma); output
      ``(el, xel) = (Re, Im)(ratio)/kappa`` (the detector slope calibrated at boresight) plus the
      BVR noises ``eta_el, eta_xel`` (``noise_mdeg``).  The detector saturates at
      ``slope_range_mdeg`` and couples EL and XEL through ``calib_phase_deg``.

      The book's coherent leak is real (in phase with the EL channel), so besides limiting the
      lock range it moves the detector's zero, its boresight: on the target the EL output is
      ``leak/kappa`` (0.39 mdeg at 30 dB and the default slope range ``2h/mu`` = 12.3 mdeg at
      Ka band), and the closed loop settles with the beam that far above the target in EL
      (:attr:`boresight_offset_mdeg`, about ``-leak/kappa``), where the measured error it
      reads is zero: no monitor of the measured error sees it (audit helper-162). A null depth
      whose leak is not below the difference pattern's peak (``max g tanh(kappa theta)``,
      0.4245 with the default slope range: 7.44 dB) leaves the detector with no zero in its
      lock range and is refused.

    ``power``: the sum-channel power ``g^2`` (eq 12.18 with ``p0 = 1``), undelayed.

    Out of lock (both detectors): while the sum channel ``g`` is below the null leakage
    ``10^(-null_depth_db/20)`` (and below :data:`SUM_FLOOR` with an infinite null depth) the
    ratio ``h/g`` points along the leak, not at the target, and grows without bound as the beam
    leaves the target (``g`` underflows to 0 at ~23 beamwidths): the measurement is NaN (no
    measurement, delayed as any other), which :meth:`RfBeamController.step` does not integrate.
    At the default 30 dB null this is ``theta > 1.58 beamwidth`` (27 mdeg at Ka band). The
    linear detector is the nonlinear one's small-error model (Ch. 12.2) and has the same lock
    range: ungated, it measured a 300-mdeg slew lag as it stood and ran the RF integrator to
    its clamp in a slew (5.7 s to unwind, pointed off the target), and slews in alternating
    directions tripped the loop as unstable.
    """

    PARAMS = ("detector", "noise_mdeg", "delay_s", "beamwidth_mdeg", "snr_db", "null_depth_db",
              "calib_phase_deg", "demod_noise_deg", "slope_range_mdeg", "seed")

    def __init__(self, dt_s: float = 0.02, detector: str = "linear", noise_mdeg: float = 1.0,
                 delay_s: float = 0.1, beamwidth_mdeg: float = KA_BEAMWIDTH_MDEG,
                 snr_db: float = 40.0, null_depth_db: float = 30.0, calib_phase_deg: float = 0.0,
                 demod_noise_deg: float = 0.0, slope_range_mdeg: float | None = None,
                 seed: int = 0):
        if _positive("dt_s", dt_s):
            raise ValueError(_positive("dt_s", dt_s))
        self.dt_s = float(dt_s)
        if slope_range_mdeg is None:
            slope_range_mdeg = self.slope_range_for(beamwidth_mdeg)
        p = dict(detector=detector, noise_mdeg=noise_mdeg, delay_s=delay_s,
                 beamwidth_mdeg=beamwidth_mdeg, snr_db=snr_db, null_depth_db=null_depth_db,
                 calib_phase_deg=calib_phase_deg, demod_noise_deg=demod_noise_deg,
                 slope_range_mdeg=slope_range_mdeg, seed=seed)
        r = self._check(p)
        if r:
            raise ValueError(r)
        self._p = p
        self._rng = np.random.default_rng(seed)
        #: the output of the last :meth:`step` was a fill of the delay line, no measurement
        #: (the line restarted less than ``delay_s`` ago)
        self.filling = False
        self.reset()

    @staticmethod
    def slope_range_for(beamwidth_mdeg: float) -> float:
        """The default ``slope_range_mdeg`` of a beamwidth, ``kappa = mu/(2h)``: the slope at
        boresight of two voltage beams ``exp(-mu theta^2/(2 h^2))`` squinted by ``+-h/2``, which
        cross at their half-power points (audit helper-162: the docstring said ``h/4``, which
        holds for power patterns). A caller that changes ``beamwidth_mdeg`` passes it too
        (:meth:`set_params`)."""
        return 2.0 * beamwidth_mdeg / MU

    def _check(self, p: dict) -> str | None:
        if p["detector"] not in ("linear", "nonlinear"):
            return f"detector must be 'linear' or 'nonlinear' (got {p['detector']!r})"
        r = (_nonneg("noise_mdeg", p["noise_mdeg"]) or _nonneg("delay_s", p["delay_s"])
             or _positive("beamwidth_mdeg", p["beamwidth_mdeg"]) or _snr("snr_db", p["snr_db"])
             or _snr("null_depth_db", p["null_depth_db"])
             or _finite("calib_phase_deg", p["calib_phase_deg"])
             or _nonneg("demod_noise_deg", p["demod_noise_deg"])
             or _positive("slope_range_mdeg", p["slope_range_mdeg"]) or _seed(p["seed"]))
        if r:
            return r
        if p["delay_s"] > 10.0:
            return f"delay_s must be <= 10 s (got {p['delay_s']})"
        if not p["null_depth_db"] > 0.0:
            return (f"null_depth_db must be > 0 (got {p['null_depth_db']}): at 0 dB the "
                    "difference channel's leak equals the sum channel, never in lock")
        if p["detector"] == "nonlinear" and p["null_depth_db"] != math.inf:
            # audit helper-162: the leak is at least the difference pattern's peak, so the EL
            # output is positive over the whole lock range and has no zero (no boresight): the
            # loop pushed the beam out of lock, the lock reset brought it back, for good
            leak = 10.0 ** (-p["null_depth_db"] / 20.0)
            theta, peak = _difference_peak(p["beamwidth_mdeg"], p["slope_range_mdeg"])
            if not leak < peak:
                return (f"null_depth_db {p['null_depth_db']:g} dB: the nonlinear detector has "
                        f"no zero (no boresight) inside its lock range: the null leak "
                        f"{leak:.3g} is not below the difference pattern's peak "
                        f"g tanh(kappa theta) = {peak:.4g} (at theta {theta:.3g} mdeg, "
                        f"slope_range_mdeg {p['slope_range_mdeg']:.4g}, beamwidth_mdeg "
                        f"{p['beamwidth_mdeg']:g}), so the loop would push the beam out of "
                        f"lock; need null_depth_db above {-20.0 * math.log10(peak):.3g} dB")
        if abs(p["calib_phase_deg"]) >= 90.0:
            return (f"|calib_phase_deg| must be < 90 (got {p['calib_phase_deg']}): the loop "
                    "would push the antenna away from the target")
        return None

    def _applied(self, old: dict, changes: dict) -> None:
        if "seed" in changes:
            self._rng = np.random.default_rng(self._p["seed"])
        if "delay_s" in changes:
            self.reset(keep=True)

    @property
    def delay_samples(self) -> int:
        return int(round(self._p["delay_s"] / self.dt_s))

    @property
    def lock_radius_mdeg(self) -> float:
        """The beam error (mdeg) beyond which the detector is out of lock: the sum channel
        ``exp(-mu theta^2 / (2 h^2))`` at the null leakage (or :data:`SUM_FLOOR`)."""
        p = self._p
        leak = 0.0 if p["null_depth_db"] == math.inf else 10.0 ** (-p["null_depth_db"] / 20.0)
        return p["beamwidth_mdeg"] * math.sqrt(-2.0 * math.log(max(leak, SUM_FLOOR)) / MU)

    @property
    def boresight_offset_mdeg(self) -> float:
        """The EL beam error (mdeg, ``target - beam``, negative: the beam above the target) at
        which the nonlinear detector reads zero: the null leak is real, so it adds
        ``leak/(g kappa)`` to the EL output and moves the detector's zero to the root of
        ``g tanh(kappa theta) = leak`` on the EL axis, about ``-leak/kappa =
        -10^(-null_depth_db/20) slope_range_mdeg`` for a small leak (the root, at the default
        slope range at Ka band: -0.388 mdeg at 30 dB, -1.24 at 20 dB, -4.45 at 10 dB, where
        ``leak/kappa`` is 3.88). 0 for the linear detector and an infinite null depth (audit
        helper-162)."""
        p = self._p
        if p["detector"] != "nonlinear" or p["null_depth_db"] == math.inf:
            return 0.0
        return -_difference_root(p["beamwidth_mdeg"], p["slope_range_mdeg"],
                                 10.0 ** (-p["null_depth_db"] / 20.0))

    def reset(self, keep: bool = False) -> None:
        """Clear the delay line: until the first measurement comes through it (``delay_s``) the
        output is NaN, no measurement (:attr:`filling`), which :meth:`RfBeamController.step`
        does not integrate and does not take for lock. ``keep`` (a new ``delay_s``): refill it
        with the latest measurement, if there is one. (The line was filled with a zero error:
        for 0.1 s a restarted detector reported a valid measurement, on the target, even out
        of lock, and the RF controller took it for lock: audit helper-122.)"""
        last = self._last if keep else None
        d = self.delay_samples
        self._last = last
        self._fill = 0 if last is not None else d       # fill samples still in the line
        self._line = deque([last or (math.nan, math.nan)] * d, maxlen=d + 1)

    def measure(self, el_error_mdeg: float, xel_error_mdeg: float) -> tuple[float, float]:
        """Undelayed detector output for a true error ``target - beam`` (mdeg)."""
        p = self._p
        rng = self._rng
        h = p["beamwidth_mdeg"]
        theta = math.hypot(el_error_mdeg, xel_error_mdeg)
        g = math.exp(-MU * theta ** 2 / (2.0 * h * h))
        leak = 0.0 if p["null_depth_db"] == math.inf else 10.0 ** (-p["null_depth_db"] / 20.0)
        if g < max(leak, SUM_FLOOR):
            # out of lock: the sum channel is below the difference channel's null leakage (the
            # ratio would be the leak's own direction, leak/g, not the target's) or gone
            return math.nan, math.nan
        if p["detector"] == "linear":
            sd = p["noise_mdeg"]
            if sd > 0:
                return (el_error_mdeg + sd * rng.standard_normal(),
                        xel_error_mdeg + sd * rng.standard_normal())
            return el_error_mdeg, xel_error_mdeg
        kappa = 1.0 / p["slope_range_mdeg"]
        phi = math.atan2(xel_error_mdeg, el_error_mdeg)
        diff = g * math.tanh(kappa * theta) * complex(math.cos(phi), math.sin(phi)) + leak
        ratio = diff / g
        if p["snr_db"] != math.inf:
            snr = 10.0 ** (p["snr_db"] / 10.0) * self.dt_s * g * g
            sd = 1.0 / math.sqrt(2.0 * max(snr, 1e-12))
            ratio += complex(sd * rng.standard_normal(), sd * rng.standard_normal())
        dphi = math.radians(p["calib_phase_deg"])
        if p["demod_noise_deg"] > 0:
            dphi += math.radians(p["demod_noise_deg"]) * rng.standard_normal()
        ratio *= complex(math.cos(dphi), math.sin(dphi))
        el, xel = ratio.real / kappa, ratio.imag / kappa
        sd = p["noise_mdeg"]
        if sd > 0:
            el += sd * rng.standard_normal()
            xel += sd * rng.standard_normal()
        return el, xel

    def step(self, el_error_mdeg: float, xel_error_mdeg: float) -> tuple[float, float, float]:
        """The delayed measurement ``(el, xel)`` (NaN out of lock, and while the line fills:
        :attr:`filling`) and the undelayed sum-channel power."""
        m = self.measure(el_error_mdeg, xel_error_mdeg)
        self._last = m
        self._line.append(m)
        el, xel = self._line.popleft() if len(self._line) > self.delay_samples else m
        self.filling = self._fill > 0
        self._fill = max(self._fill - 1, 0)
        return el, xel, beam_power(el_error_mdeg, xel_error_mdeg, 1.0, self._p["beamwidth_mdeg"])


# --------------------------------------------------------------------------------------------
# RF controller, Ch. 12.1
# --------------------------------------------------------------------------------------------
class RfBeamController(_Params):
    """The RF beam controller ``F(s) = k/s`` (eq 12.8) on the EL and XEL beam errors.

    Monopulse (continuous measurement): ``c += k dt e`` per sample (forward-Euler integrator at
    ``dt_s``).  Scans (one estimate per update): :meth:`update_scan` ``c += scan_gain (s_hat - c)``
    -- the discrete integrator of the estimated error ``e = s_hat - c`` (``scan_gain = 1``: apply
    the whole estimated error at once).  ``c`` (mdeg, ``[el, xel]``) is the accumulated command
    correction, clamped to ``+-max_correction_mdeg`` (anti-windup).  ``enabled=False`` freezes it.
    Book gains: ``k = 0.75`` over the PI position loop, ``k = 1.0`` over the LQG (Ch. 12.1).
    Parameter changes are bumpless (the integrator state is kept).

    Instability trip (a safety addition): an unstable RF loop (a gain above the critical gain of
    Table 12.2, a long measurement delay) swings the beam about the target with a growing
    amplitude. The controller opens the loop (the correction returns to 0, the uncorrected
    command, and is held there; :attr:`tripped` gives the reason, until :meth:`rearm`) when

    * one axis hits opposite clamps ``+-max_correction_mdeg`` :attr:`TRIP_ALTERNATIONS` times
      in a row, each within :attr:`TRIP_WINDOW_S` of the last (a target that legitimately
      moves from one clamp to the other does it once); or, monopulse,
    * the beam falls out of the detector's lock range from the target
      :attr:`TRIP_FAST_LOSSES` times within :attr:`TRIP_FAST_WINDOW_S`: each time it had been
      within half a beamwidth of the target (the sum power ``power`` given to :meth:`step`
      at least :attr:`TRIP_POWER`) in the :attr:`TRIP_DRIVE_S` before. With the detector out
      of lock beyond 27 mdeg an unstable loop's swings never reached the 100-mdeg clamps,
      and the held correction kept the beam out of the lock range; over the node's PI (the
      CPP on) rf_gain 12 loses lock six times in its first 5 s. A slew, a target step
      beyond the lock range or a ramp the loop chases also leave lock from the target, once
      each (3 a minute at steps every 20 s); a caller that knows the command moved (a nod, a
      slew: the position loop's lag takes the beam out of lock) calls
      :meth:`forget_target`, and such a loss does not count. (Two earlier rules, growing
      swings of the correction and losses after the measured error swung through the
      target, tripped stable loops on detector noise, at 12 dB-Hz 15 mdeg a sample on the
      target and 490 at the lock range's edge.)

    Not tripped on: an oscillation that stays inside the lock range (a limit cycle below the
    lock radius; the book PI with a 40-deg calibration phase error sits in one, 7-17 mdeg
    rms), and one that grows so slowly that it loses lock less often (the book PI at rf_gain
    8: each loss ends in a lock reset, below, and the growth starts over). Both are seen by
    :class:`LimitCycleMonitor` (rf_sensor: a WARN, the loop left closed).

    Lock loss (monopulse): a measurement that stays non-finite (the detector out of lock) for
    ``lock_timeout_s`` with a correction held (in-lock stretches shorter than
    :attr:`LOCK_CONFIRM_S` do not restart the time: a beam flickering at the lock range's
    edge held it off) returns the correction to 0, the blind pointing on the predicts, from
    where the detector can lock again (:attr:`lock_resets`); a held correction that had put
    the beam out of the lock range, or one held through a slew onto another target, kept it
    out for good.  A trip or a lock reset leaves the correction it dropped in
    :attr:`released` (``(el, xel)``, None when read), for the caller to fade out.

    Anti-windup (monopulse, a safety addition; audit helper-86, review helper-88): the clamp
    was the only one.  An antenna that does not carry out the correction (at a soft limit, a
    position controller in HOLD or in its identification test, a stopped drive) with the beam
    still in lock left the measured error constant, and the integrator ran to the 100-mdeg
    clamp: when the antenna followed again the beam was 95 mdeg off the target and out of lock
    for ``lock_timeout_s``.  Given ``achieved`` (the antenna's measured offset from the command,
    the part of the correction carried out), two rules, per axis:

    * hold (:attr:`not_following`): the correction moved by more than
      :attr:`FOLLOW_MARGIN_MDEG` over the last :attr:`FOLLOW_WINDOW_S` while the antenna's
      offset, in means over :attr:`FOLLOW_MEAN_S` (the buffeting of 25 km/h wind averaged
      out: on the raw offsets the rule failed there, review helper-88), moved less than
      :attr:`FOLLOW_FRACTION` of that, and it lags by more than the margin: no step that
      widens the lag, until the antenna is back within the margin;
    * a backstop whatever the antenna does: no step puts the correction further than
      ``follow_limit_mdeg`` from the antenna (a step is cut at the limit; a correction beyond
      it already, after a slew, is never pulled towards the antenna), so that followed again
      the beam lands in the detector's lock range.  Default 1.25 Ka-band beamwidths, 21 mdeg
      (rf_sensor: 1.25 of its ``beamwidth_mdeg``; the lock range is 1.6).  Closer, 0.75
      beamwidths, it bounded an unstable loop (rf_gain 8-10 over the PI) to a limit cycle of
      3 mdeg, under the :class:`LimitCycleMonitor`'s warning.  Its cuts are rails of the
      trip (:meth:`_clamp`) when the correction itself is over three quarters of the limit
      out on that side of its own 30-s mean: an unstable loop's correction swings past it both ways and opens the loop as at
      the clamps; the antenna blown past a small correction in 19 m/s wind does not count.

    For 3 s after an axis's command jumped (:meth:`command_jumped`: a nod, a step) that
    axis is not held and its backstop's cuts are no rails; the backstop still limits it.
    """

    PARAMS = ("k", "scan_gain", "max_correction_mdeg", "enabled", "lock_timeout_s",
              "follow_limit_mdeg")
    #: clamp-to-opposite-clamp swings that open the loop, and their time window (s)
    TRIP_ALTERNATIONS = 3
    TRIP_WINDOW_S = 120.0
    #: lock losses from the target that open the loop, and their time window (s)
    TRIP_FAST_LOSSES = 5
    TRIP_FAST_WINDOW_S = 60.0
    #: "from the target": within this time before the loss (s) the sum power (of the
    #: boresight's) was at least TRIP_POWER (within half a beamwidth)
    TRIP_DRIVE_S = 2.0
    TRIP_POWER = 0.5
    #: in lock this long, the out-of-lock time starts over (s)
    LOCK_CONFIRM_S = 1.0
    #: anti-windup hold: the window (s, about twice the PI position loop's 1.5-s time
    #: constant), the lag and correction move that count (mdeg), the share of the move the
    #: antenna made, the means the antenna's offset is judged in (s)
    FOLLOW_WINDOW_S = 3.0
    FOLLOW_MARGIN_MDEG = 2.0
    FOLLOW_FRACTION = 0.1
    FOLLOW_MEAN_S = 0.5

    def __init__(self, dt_s: float = 0.02, k: float = 0.75, scan_gain: float = 1.0,
                 max_correction_mdeg: float = 100.0, enabled: bool = True,
                 lock_timeout_s: float = 10.0,
                 follow_limit_mdeg: float = 1.25 * KA_BEAMWIDTH_MDEG):
        if _positive("dt_s", dt_s):
            raise ValueError(_positive("dt_s", dt_s))
        self.dt_s = float(dt_s)
        p = dict(k=k, scan_gain=scan_gain, max_correction_mdeg=max_correction_mdeg,
                 enabled=enabled, lock_timeout_s=lock_timeout_s,
                 follow_limit_mdeg=follow_limit_mdeg)
        r = self._check(p)
        if r:
            raise ValueError(r)
        self._p = p
        self.reset()

    def _check(self, p: dict) -> str | None:
        r = (_nonneg("k", p["k"]) or _nonneg("scan_gain", p["scan_gain"])
             or _positive("max_correction_mdeg", p["max_correction_mdeg"])
             or _bool("enabled", p["enabled"])
             or _positive_or_inf("lock_timeout_s", p["lock_timeout_s"])
             or _positive_or_inf("follow_limit_mdeg", p["follow_limit_mdeg"]))
        if r:
            return r
        if p["k"] * self.dt_s >= 1.0:
            return f"k*dt must be < 1 (got k = {p['k']} at dt = {self.dt_s})"
        if p["scan_gain"] > 1.5:
            return f"scan_gain must be <= 1.5 (got {p['scan_gain']}; > 2 is unstable)"
        return None

    def reset(self, el_mdeg: float = 0.0, xel_mdeg: float = 0.0) -> None:
        self.el_mdeg, self.xel_mdeg = float(el_mdeg), float(xel_mdeg)
        self.lock_resets = getattr(self, "lock_resets", 0)
        self._released: tuple[float, float] | None = None
        self.rearm()

    def _reset_follow(self) -> None:
        n = max(2, int(round(self.FOLLOW_WINDOW_S / self.dt_s)) + 1)
        self._follow = [deque(maxlen=n), deque(maxlen=n)]   # per axis: (c, a) per sample
        self._held = [False, False]
        self._jump_t: list = [None, None]       # per axis: the last command_jumped
        self._c_mean: list = [None, None]       # per axis: the correction's 30-s mean

    @property
    def not_following(self) -> bool:
        """An axis's integrator is held: the antenna does not carry out the correction."""
        return any(self._held)

    def _jumped(self, i: int) -> bool:
        """Axis ``i``'s command jumped within FOLLOW_WINDOW_S (:meth:`command_jumped`)."""
        jt = self._jump_t[i]
        return jt is not None and self._t - jt < self.FOLLOW_WINDOW_S

    def _follow_gate(self, achieved) -> tuple[bool, bool]:
        """Per axis (EL, XEL): may a step that widens the lag ``c - a`` be taken?  Each axis
        has its own history, kept empty while its command's jump window runs (review
        helper-94: a shared one refilled right as the window ended, and the position loop's
        transient after a nod was judged as an antenna not following)."""
        a = (float(achieved[0]), float(achieved[1]))
        c = (self.el_mdeg, self.xel_mdeg)
        m = self.FOLLOW_MARGIN_MDEG
        nb = max(1, int(round(self.FOLLOW_MEAN_S / self.dt_s)))
        for i in (0, 1):
            h = self._follow[i]
            if self._jumped(i):
                h.clear()
                self._held[i] = False
                continue
            h.append((c[i], a[i]))
            lag = c[i] - a[i]
            if self._held[i]:
                self._held[i] = abs(lag) >= m
            elif len(h) == h.maxlen and abs(lag) > m:
                w = np.asarray(h)
                k = (len(w) // nb) * nb
                means = w[len(w) - k:].reshape(-1, nb, 2).mean(axis=1)
                # the spans over the window (not the end points: an oscillating loop's
                # antenna can be back where it was 3 s ago while it follows)
                dc, da = np.ptp(w[:, 0]), np.ptp(means[:, 1])
                self._held[i] = dc > m and da < self.FOLLOW_FRACTION * dc
        return (not self._held[0]), (not self._held[1])

    #: the time constant of the correction's running mean the rails are judged from (s)
    C_MEAN_S = 30.0

    def _lag_limited(self, c: float, d: float, a: float, allowed: bool,
                     i: int = 0) -> tuple[float, int]:
        """One axis's correction after the step ``d`` from ``c`` with the antenna at ``a``: no
        step that widens the lag if not ``allowed`` (the hold), and none beyond
        ``a +- follow_limit_mdeg`` (the backstop; beyond it already: held where it is); and the
        side of the limit that cut the step (+1, -1; 0: none)."""
        m = self._c_mean[i]                 # (updated also while held: review helper-94)
        self._c_mean[i] = c if m is None else m + (c - m) * min(1.0, self.dt_s / self.C_MEAN_S)
        if not allowed and d * (c - a) > 0:
            return c, 0
        L = self._p["follow_limit_mdeg"]
        lim = max(L, abs(c - a))
        out = min(max(c + d, a - lim), a + lim)
        # a cut at the limit is a rail of the trip (_clamp): an unstable loop's correction
        # swings from one side of the antenna to the other past it (with only the clamps as
        # rails the limit made it a bounded oscillation, 5-9 mdeg rms, and the loop stayed
        # closed); but only with the correction itself out on that side: in 19 m/s wind it is
        # the antenna that is blown past a small correction, and such cuts tripped a stable
        # loop (review helper-91)
        side = (1 if out < c + d else -1) if (out != c + d and lim == L) else 0
        # (out from the correction's own 30-s mean, not from 0: an unstable loop about a
        # target 12-20 mdeg off swung past the limit on one side of 0 only, and did not trip:
        # review helper-93)
        # (three quarters of the limit: at half, 100-mdeg nods of the book PI, whose
        # correction swings +15 / -5 mdeg about a mean of +5, counted on both sides and
        # tripped the stable loop: review helper-94)
        if side and side * (out - self._c_mean[i]) < 0.75 * L:
            side = 0
        return out, side

    @property
    def released(self) -> tuple[float, float] | None:
        """The correction a trip or a lock reset dropped (once; None after it is read)."""
        r, self._released = self._released, None
        return r

    def _release(self) -> None:
        if math.hypot(self.el_mdeg, self.xel_mdeg) > 1e-9:
            self._released = (self.el_mdeg, self.xel_mdeg)
        self.el_mdeg = self.xel_mdeg = 0.0
        self._reset_follow()
        self.reset_lock_timer()

    def _applied(self, old: dict, changes: dict) -> None:
        # a lower clamp holds from the next sample, not from the next estimate (a 60-s scan
        # kept the old correction for up to a minute; off or open, never): clamped at once,
        # not counted as a swing towards the trip
        c = self._p["max_correction_mdeg"]
        self.el_mdeg = min(max(self.el_mdeg, -c), c)
        self.xel_mdeg = min(max(self.xel_mdeg, -c), c)

    def rearm(self) -> None:
        """Close a tripped loop again (the correction starts from where it is: 0 after a trip)."""
        #: why the loop was opened (None: not tripped)
        self.tripped: str | None = None
        self._t = 0.0
        self._rails = {"el": [], "xel": []}     # (side, time) of the alternating clamp hits
        self._lag_sides: dict = {}              # the step's cut at the lag limit, per axis
        self._losses: list[float] = []          # times of lock losses from the target
        self._reset_follow()
        self.reset_lock_timer()

    def forget_target(self) -> None:
        """The command moved (a nod, a step, a slew): a lock loss in the next
        TRIP_DRIVE_S is the position loop's lag, not the RF loop's; it does not count."""
        self._on_target_t = None

    def command_jumped(self, el: bool = True, xel: bool = True) -> None:
        """The command of these axes jumped (a nod, a step, a new target): the antenna's
        offset from it is then the position loop's transient, no measure of whether the
        antenna follows the correction; that axis's anti-windup is off for FOLLOW_WINDOW_S
        (review helper-91: nods of 30-100 mdeg over a PI without the CPP tripped the loop
        through the lag limit, and the ringing after a nod was taken for an antenna not
        following).  Only for a jump, per axis: switched off while the command merely moved
        fast, the windup came back for a whole LEO pass with the other axis stuck (review
        helper-93)."""
        for i, f in enumerate((el, xel)):
            if f:
                self._jump_t[i] = self._t
                self._held[i] = False
                self._follow[i].clear()

    def reset_lock_timer(self) -> None:
        """Start the lock bookkeeping over (a new mode, a new delay line, commands back, the
        correction moved by other means): the out-of-lock time and the error history."""
        self._unlocked_s = 0.0
        self._locked_s = 0.0                    # in lock since (s)
        self._locked = False
        self._on_target_t: float | None = None  # the last in-lock time within half a beam
        self._c_mean = [None, None]             # (a scan update, a new mode: review 94)

    def _lock_lost(self) -> None:
        """Lock lost: one from the target (within half a beamwidth of it in the last
        TRIP_DRIVE_S) counts towards the trip."""
        on = self._on_target_t
        unlocked = self._unlocked_s
        mean = self._c_mean                     # (a lock loss is no new start of the mean)
        self.reset_lock_timer()
        self._c_mean = mean
        self._unlocked_s = unlocked + self.dt_s
        if on is None or self._t - on > self.TRIP_DRIVE_S:
            return
        losses = [t for t in self._losses if self._t - t <= self.TRIP_FAST_WINDOW_S]
        losses.append(self._t)
        self._losses = losses
        if len(losses) >= self.TRIP_FAST_LOSSES:
            self.tripped = (f"RF loop unstable: the beam fell out of the detector's lock range "
                            f"from the target {len(losses)} times within "
                            f"{self.TRIP_FAST_WINDOW_S:g} s (a gain above the critical one, "
                            "Table 12.2, or a long measurement delay); loop opened, "
                            "correction 0")
            self._release()

    def _clamp(self, dt_s: float) -> None:
        c = self._p["max_correction_mdeg"]
        self._t += dt_s
        lag_sides, self._lag_sides = self._lag_sides, {}      # (this step's only)
        for axis in ("el", "xel"):
            name = axis + "_mdeg"
            x = getattr(self, name)
            side = 1 if x >= c else -1 if x <= -c else 0
            side = side or lag_sides.get(axis, 0)
            setattr(self, name, min(max(x, -c), c))
            hits = self._rails[axis]
            if not side or (hits and hits[-1][0] == side):
                continue
            if hits and self._t - hits[-1][1] > self.TRIP_WINDOW_S:
                hits.clear()
            hits.append((side, self._t))
            if len(hits) > self.TRIP_ALTERNATIONS:
                self.tripped = (f"RF loop unstable: the {axis.upper()} correction swung between "
                                f"its limits (the +-{c:g} mdeg clamps, or "
                                f"{self._p['follow_limit_mdeg']:g} mdeg either side of the "
                                f"antenna) {self.TRIP_ALTERNATIONS} times (a gain above the "
                                "critical one, Table 12.2, or a long measurement delay); loop "
                                "opened, correction 0")
                self._release()
                return

    def step(self, el_error_mdeg: float, xel_error_mdeg: float,
             power: float = 1.0, achieved=None,
             no_measurement: bool = False) -> tuple[float, float]:
        """Monopulse integrator step; returns the correction ``(el, xel)`` mdeg.  A non-finite
        measurement (a detector out of lock) is not integrated: the correction holds.
        ``power``: the sum-channel power, of the boresight's (:meth:`MonopulseDetector.step`),
        for the trip.  ``achieved``: ``(el, xel)`` mdeg, the antenna's measured offset from
        the command (encoder - command - other corrections), for the anti-windup (class
        doc); None: not checked. ``no_measurement``: the detector's delay line is filling
        (:attr:`MonopulseDetector.filling`): no measurement at all, neither in lock nor out of
        it; the time goes on, the correction and the lock timers hold (the fill counted
        towards ``lock_timeout_s``: a correction handed over from a scan was released at
        monopulse_delay_s >= lock_timeout_s, review helper-124)."""
        if not (self._p["enabled"] and self.tripped is None):
            return self.el_mdeg, self.xel_mdeg
        if no_measurement:
            self._t += self.dt_s
            return self.el_mdeg, self.xel_mdeg
        if achieved is not None and not (math.isfinite(achieved[0])
                                         and math.isfinite(achieved[1])):
            achieved = None
        if math.isfinite(el_error_mdeg) and math.isfinite(xel_error_mdeg):
            self._locked = True
            self._locked_s += self.dt_s
            if self._locked_s >= self.LOCK_CONFIRM_S:
                self._unlocked_s = 0.0
            if power >= self.TRIP_POWER:        # (NaN: not)
                self._on_target_t = self._t
            kd = self._p["k"] * self.dt_s
            d_el, d_xel = kd * el_error_mdeg, kd * xel_error_mdeg
            if achieved is None:
                self.el_mdeg += d_el
                self.xel_mdeg += d_xel
            else:                               # the anti-windup (class doc)
                gate = self._follow_gate(achieved)
                c, sides = [self.el_mdeg, self.xel_mdeg], [0, 0]
                for i, d in enumerate((d_el, d_xel)):
                    if self._jumped(i):
                        # the axis's command jumped: no hold, and the backstop's cuts are no
                        # rails; the backstop itself stays (off, a stuck axis nodded every
                        # 10 s wound up 10-35 mdeg a nod, to 72-91 mdeg: review helper-95)
                        c[i], _ = self._lag_limited(c[i], d, float(achieved[i]), True, i)
                        self._held[i] = False
                    else:
                        c[i], sides[i] = self._lag_limited(c[i], d, float(achieved[i]),
                                                           gate[i], i)
                self.el_mdeg, self.xel_mdeg = c
                self._lag_sides = {"el": sides[0], "xel": sides[1]}
            self._clamp(self.dt_s)
        else:
            self._t += self.dt_s
            if self._locked:                    # lock lost
                self._lock_lost()
                if self.tripped is not None:
                    return self.el_mdeg, self.xel_mdeg
            elif self.el_mdeg or self.xel_mdeg:
                self._unlocked_s += self.dt_s
            else:
                self._unlocked_s = 0.0          # (nothing held: nothing to time out)
            if self._unlocked_s >= self._p["lock_timeout_s"] and (self.el_mdeg or self.xel_mdeg):
                self.lock_resets += 1
                self._release()
        return self.el_mdeg, self.xel_mdeg

    def update_scan(self, s_el_mdeg: float, s_xel_mdeg: float,
                    period_s: float = 0.0) -> tuple[float, float]:
        """Scan update with the estimated target offset ``s_hat`` (same frame as ``c``);
        ``period_s``: the time since the last update (for the trip window).  A non-finite
        estimate is not taken (audit helper-86: it made the correction NaN for good)."""
        if not (math.isfinite(s_el_mdeg) and math.isfinite(s_xel_mdeg)):
            return self.el_mdeg, self.xel_mdeg
        if self._p["enabled"] and self.tripped is None:
            g = self._p["scan_gain"]
            self.el_mdeg += g * (s_el_mdeg - self.el_mdeg)
            self.xel_mdeg += g * (s_xel_mdeg - self.xel_mdeg)
            self._clamp(period_s)
            self.reset_lock_timer()
        return self.el_mdeg, self.xel_mdeg


class LimitCycleMonitor:
    """Watch a closed monopulse loop for an oscillation that stays in lock (a safety addition:
    :class:`RfBeamController`'s trip does not see one, its docstring).

    The measured error (EL, XEL mdeg, at ``dt_s``) is cut into blocks of ``block_s`` and those
    into sub-blocks of ``sub_s``. The slow part of the error in a block is its variance less
    the detector noise's, per axis: ``var_j(mean_j) - mean_j(var_j) / n_j`` over the
    sub-blocks ``j`` (the noise, white at the sample rate, averages down in a sub-block; the
    loop's own oscillation, 0.1-1 Hz, does not), summed over the two axes: ``slow_rms_mdeg``
    of the last block. A locked loop near its target shows the residual of the disturbances
    only (the book PI at k 0.75 with 1-mdeg noise: 0.1-0.3 mdeg; 25 km/h gusts: 0.5-0.75;
    k 6, below the critical 7.86, rings at 0.3-2); an unstable loop grows (the book PI at
    k 8: 4-7 mdeg), a 40-deg calibration phase error holds a limit cycle (4-6 mdeg). The
    measure is of a slow error, not of an oscillation only: in 19 m/s wind, just below the
    stow speed, the nominal loop's slow error is 4-5 mdeg (a review, helper-56), flagged too.
    :meth:`oscillating` is true when the last two blocks are both above the threshold
    (an acquisition fills one block, not two). Samples out of lock (NaN) are left out; a
    block mostly out of lock gives no value and clears the flag (the out-of-lock report
    covers it).
    """

    def __init__(self, dt_s: float = 0.02, block_s: float = 10.0, sub_s: float = 0.5):
        self.n_sub = max(2, int(round(sub_s / dt_s)))
        self.subs_per_block = max(5, int(round(block_s / sub_s)))
        self.reset()

    def reset(self) -> None:
        """Start over (a new mode, the loop opened or closed, a lock reset, a trip)."""
        self._sub = ([], [])                    # samples of the running sub-block per axis
        self._means = ([], [])                  # sub-block means and noise variances ...
        self._noise = ([], [])                  # ... of the running block
        self._count = 0                         # samples in the running sub-block
        self._subs = 0                          # sub-blocks in the running block
        self._blocks: list[float | None] = []   # slow rms of the last two blocks
        self.slow_rms_mdeg: float | None = None

    def push(self, el_mdeg: float, xel_mdeg: float) -> float | None:
        """One measurement (NaN: out of lock); the block's slow rms when a block ends."""
        for a, x in enumerate((el_mdeg, xel_mdeg)):
            if math.isfinite(x):
                self._sub[a].append(float(x))
        self._count += 1
        if self._count < self.n_sub:
            return None
        self._count = 0
        for a in (0, 1):
            xs = self._sub[a]
            if len(xs) >= max(2, self.n_sub // 2):
                m = sum(xs) / len(xs)
                self._means[a].append(m)
                self._noise[a].append(sum((x - m) ** 2 for x in xs) / (len(xs) - 1) / len(xs))
            xs.clear()
        self._subs += 1
        if self._subs < self.subs_per_block:
            return None
        self._subs = 0
        total: float | None = 0.0
        for a in (0, 1):
            ms, ws = self._means[a], self._noise[a]
            if len(ms) < self.subs_per_block // 2:
                total = None
            elif total is not None:
                mean = sum(ms) / len(ms)
                var = sum((m - mean) ** 2 for m in ms) / (len(ms) - 1)
                total += var - sum(ws) / len(ws)
            ms.clear()
            ws.clear()
        rms = None if total is None else math.sqrt(max(total, 0.0))
        self._blocks = (self._blocks + [rms])[-2:]
        self.slow_rms_mdeg = rms
        return rms

    def oscillating(self, threshold_mdeg: float) -> bool:
        """The last two blocks' slow rms both above ``threshold_mdeg`` (0 or less: never)."""
        return (threshold_mdeg > 0.0 and len(self._blocks) == 2
                and all(b is not None and b > threshold_mdeg for b in self._blocks))


def monopulse_gain_reason(k: float, delay_s: float) -> str | None:
    """Why the RF gain ``k`` (1/s) with the monopulse measurement delay ``delay_s`` cannot close
    a stable RF loop, else None. The simplified loop of eq 12.1-12.8 with the delay,
    ``k e^(-s tau) / (s (1 + T s))``, has its critical gain between ``1/tau`` (slow position
    loop, T >> tau) and ``pi / (2 tau)`` (T = 0): at ``k tau >= pi/2`` no position loop makes
    it stable. (The full-model critical gains are lower: Table 12.2, 6.3-7.9 here at 0.1 s,
    5.6-6.7 with the real-time nodes' one tick more; the trip of :class:`RfBeamController` covers those.)"""
    if delay_s > 0 and k * delay_s >= math.pi / 2:
        return (f"rf_gain {k:g} with monopulse_delay_s {delay_s:g} makes the RF loop unstable: "
                f"k x delay = {k * delay_s:.3g} >= pi/2 (the integrator k/s with the delay has "
                f"no phase margin left for any position loop, eq 12.1-12.8); keep rf_gain below "
                f"{math.pi / (2 * delay_s):.3g} (and below the critical gain of Table 12.2)")
    return None


def monopulse_loop_parameters(k: float, T_s: float) -> dict:
    """Closed-loop parameters of eq 12.9 from the poles of ``H = GF/(1 + GF)`` (eq 12.2),
    ``G = 1/(1 + T s)`` (eq 12.1), ``F = k/s`` (eq 12.8).

    Returns ``omega0_rad_s``, ``f0_hz = omega0/(2 pi)``, ``zeta`` (python-control ``damp``) and
    the closed forms ``omega0_formula = sqrt(k/T)``, ``zeta_formula = 1/(2 sqrt(kT))``.
    """
    if _positive("k", k) or _positive("T_s", T_s):
        raise ValueError(_positive("k", k) or _positive("T_s", T_s))
    import control as ct     # here only: rf_sensor never needs it (1.3 s of its start-up)
    G = ct.tf([1.0], [T_s, 1.0])
    F = ct.tf([k], [1.0, 0.0])
    H = ct.feedback(G * F, 1)
    wn, z, _ = ct.damp(H, doprint=False)
    i = int(np.argmin(wn))
    # overdamped: two real poles; the second-order "omega_o" is the geometric mean
    w0 = float(math.sqrt(np.prod(np.abs(ct.poles(H)))))
    zeta = float(-np.sum(np.real(ct.poles(H))) / (2 * w0))
    return {"omega0_rad_s": w0, "f0_hz": w0 / (2 * math.pi), "zeta": zeta,
            "omega0_formula": math.sqrt(k / T_s), "zeta_formula": 1 / (2 * math.sqrt(k * T_s)),
            "poles": [complex(p) for p in ct.poles(H)], "slowest_pole_wn": float(wn[i]),
            "slowest_pole_zeta": float(z[i])}
