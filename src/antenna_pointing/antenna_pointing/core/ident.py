"""Velocity-loop models from white-noise tests and system identification (book Ch. 3).

Pipeline (all ROS-free, deterministic):

1. **White-noise test** (Ch. 3.1, Fig. 3.1-3.3) -- :func:`white_noise_test` runs the core
   :class:`~antenna_pointing.core.plant.VelocityLoopPlant` at the test sampling rate (default
   30 Hz, eq 3.6-3.12: ``fs > 2 f_b``, the 34-m velocity-loop bandwidth is below 10 Hz):

   * open loop (Fig. 3.2, ``u = u_o``): Gaussian white noise of std ``amplitude_deg_s`` plus a
     constant velocity offset (default 1 % of the rate limit, the book's 0.14 V offset of
     Fig. 3.1 -- it keeps the antenna moving in one direction through the test) at the
     velocity input;
   * closed loop (Fig. 3.3, ``u = u_o + u_f``): the position loop is closed by the PI
     :class:`~antenna_pointing.core.controller.PositionController` (tracking a ramp at the
     offset rate), the noise ``u_o`` is added to the controller output and the total signal
     ``u`` is recorded.

   Optional wind gusts (:class:`~antenna_pointing.core.wind.GustGenerator`, model 2, drive
   torque).  The plant's Fig. 3.7 rate/acceleration limiters are disabled by default (the
   white noise at 30 Hz would drive the 0.4 deg/s^2 acceleration limiter and make the test
   nonlinear); pass ``plant_config`` to change that.  The result is a :class:`Recording`
   (``t, u, y, rate_hz, config``; ``.npz`` or CSV files).

2. **Spectral estimate** (Ch. 3.1.4, eq 3.1-3.5) -- :func:`spectral_estimate` with
   ``scipy.signal.csd / welch / coherence`` (Welch averaging of Hann-windowed segments with
   50 % overlap instead of the book's 10 disjoint segments).  The encoder angle contains the
   rigid-body integrator and the offset ramp, so the estimate is made on the *velocity*
   ``v[k] = (y[k+1] - y[k]) fs`` (forward difference of the encoder); the position FRF is then
   exactly ``G_pos = G_v dt / (z - 1)``, ``z = exp(j w dt)``.  ``G = P_uv / P_u`` (eq 3.4, the
   H1 estimate); the coherence is the magnitude-squared coherence
   ``|P_uv|^2 / (P_u P_v)`` of Bendat & Piersol (the book's reference [1]; eq 3.5 as printed
   lost the square/modulus), invariant to the LTI difference filter.

3. **State-space identification** (Ch. 3.2.2, eq 3.13, order ~40) -- the book uses SOCIT /
   ``n4sid``; no maintained Python package for it is available here, so
   :func:`identify_state_space` implements OKID + ERA (Juang 1994, the book's ref [3] -- the
   algorithm of SOCIT) over numpy/scipy.linalg:

   * OKID: observer Markov parameters by least squares on ``[u, v]`` histories, recovered
     system Markov parameters (impulse response) of the *velocity-output* system (stable:
     the rigid-body integrator is removed by the difference); alternatively
     ``markov='fft'``: the inverse FFT of the estimated velocity FRF;
   * ERA: SVD of the Hankel matrix of the Markov parameters, realization of order at most
     ``order``: the Hankel singular values below :data:`HANKEL_SV_TOL` of the largest (the
     numerical floor) are not realized, so a rigid antenna is not given 40 states of noise;
   * modes with no continuous-time equivalent (negative real ``z``), unstable spurious
     modes and real modes slower than the Hankel span are removed (documented in the
     result); lightly damped complex modes are kept whatever their decay time;
   * the integrator is put back exactly: ``y[k+1] = y[k] + dt v[k]``, giving the discrete
     position model with one pole at ``z = 1`` (rigid body), converted to continuous time
     with the matrix logarithm of the ZOH relation (``scipy.linalg.logm``).

4. **Reduction** (Ch. 4.4) -- :func:`~antenna_pointing.core.reduction.balanced_truncation`
   to ``<= reduce`` states (states with negligible Hankel singular values dropped),
   rigid-body mode kept; :func:`identify` warns when the model's response to the recorded
   input is more than :data:`MAX_FIT_ERROR_DB` from the data; then
   :func:`~antenna_pointing.core.model_prep.prepare_design_model` (modal, ZOH at the servo
   period 0.02 s, position first) and :func:`~antenna_pointing.core.model_prep.save_design_model`:
   the file loads into ``position_controller`` (``design_model:=file``) and
   :class:`~antenna_pointing.core.lqg.LQGAxisController`.

5. Checks -- :func:`fundamental_frequency_check` (eq 3.14, ``f = 20 d^-0.7``),
   :func:`identify_az_at_elevations` (Ch. 3.2.4, Fig. 3.10).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import control as ct
import numpy as np
import scipy.linalg as sla
import scipy.signal as sps

from .controller import PositionController
from .model_prep import (SERVO_DT_S, DesignModel, d2c_zoh, prepare_design_model,
                         real_poles_after_modes, save_design_model, siso_rate_to_encoder)
from .plant import PlantConfig, VelocityLoopPlant
from .reduction import balanced_truncation
from .wind import GustGenerator, kmh_to_m_s

__all__ = [
    "Recording", "validate_recording", "white_noise_test", "SpectralEstimate",
    "spectral_estimate", "okid_markov", "fft_markov", "era", "IdentifiedModel",
    "identify_state_space", "reduce_identified", "identify", "IdentResult",
    "fundamental_frequency_check", "fundamental_frequency_hz", "flexible_modes",
    "identify_az_at_elevations", "discrete_frf", "true_axis_model",
    "MIN_RATE_HZ", "MIN_SAMPLES", "min_samples_at", "okid_observer_order", "okid_lsq_bytes",
    "MAX_OKID_LSQ_BYTES", "HANKEL_SV_TOL", "MAX_FIT_ERROR_DB",
]

#: Closed-loop test (Fig. 3.3): a servo error beyond this means the position loop diverged
DIVERGED_ERROR_DEG = 10.0

#: Lowest accepted test sampling rate: ``fs > 2 f_b`` with the 34-m velocity-loop bandwidth
#: below 10 Hz (eq 3.12).
MIN_RATE_HZ = 20.0
#: Shortest accepted recording (samples).  The spectra (eq 3.1-3.3) are made on the N - 1
#: velocity samples with segments of the largest power of two <= (N - 1)/8: 2049 samples give
#: 8 segments of 256 (50 % overlap: 15 averages), lines every fs/256 (0.117 Hz at 30 Hz).
#: (audit helper-80, L3: it was 2048 "for 8 segments of 256", which made 128-sample segments.)
#: The OKID least squares needs more at high rates: :func:`min_samples_at` (4p + 3, p = 5 s).
MIN_SAMPLES = 2049
_AXES = ("az", "el")


# --------------------------------------------------------------------------------------------
# recordings
# --------------------------------------------------------------------------------------------
@dataclass
class Recording:
    """A white-noise test record (Ch. 3.1.3): time ``t`` [s], velocity input ``u`` [deg/s]
    (the total signal after the summing junction, Fig. 3.2-3.3), encoder ``y`` [deg],
    sampling rate ``rate_hz`` and a ``config`` dict describing the test.

    Files: ``.npz`` (arrays ``t, u, y``, scalar ``rate_hz``, JSON string ``config``) or
    ``.csv``: comment lines ``# rate_hz=<float>`` and ``# config=<json>``, then a header
    ``t_s,u_deg_s,y_deg`` and one row per sample.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    rate_hz: float
    config: dict = field(default_factory=dict)

    def save(self, path) -> Path:
        """Write ``.csv`` or ``.npz`` (another suffix: ``.npz``), atomically
        (:func:`core.files.replace_atomically`: written in place, a full disk left a truncated
        recording where a good one had been; audit helper-197, 3)."""
        from .files import replace_atomically
        path = Path(path)
        if path.suffix == ".csv":
            with replace_atomically(path) as fh:
                fh.write(f"# rate_hz={float(self.rate_hz)!r}\n")
                fh.write(f"# config={json.dumps(self.config)}\n")
                w = csv.writer(fh)
                w.writerow(["t_s", "u_deg_s", "y_deg"])
                for row in zip(self.t, self.u, self.y):
                    w.writerow([repr(float(v)) for v in row])
            return path
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        with replace_atomically(path, binary=True) as fh:
            np.savez(fh, t=np.asarray(self.t, float), u=np.asarray(self.u, float),
                     y=np.asarray(self.y, float), rate_hz=float(self.rate_hz),
                     config=json.dumps(self.config))
        return path

    @classmethod
    def load(cls, path) -> "Recording":
        """Read a ``.npz`` or ``.csv`` recording; ValueError with the reason if malformed."""
        path = Path(path)
        if not path.exists():
            raise ValueError(f"recording {path} does not exist")
        if path.suffix == ".csv":
            rate, cfg, rows, header = None, {}, [], None
            with path.open() as fh:
                for lineno, line in enumerate(fh, 1):
                    s = line.strip()
                    if not s:
                        continue
                    if s.startswith("#"):
                        key, _, val = s[1:].strip().partition("=")
                        if key.strip() == "rate_hz":
                            rate = float(val)
                        elif key.strip() == "config":
                            cfg = json.loads(val)
                        continue
                    if header is None:
                        header = [h.strip() for h in s.split(",")]
                        continue
                    fields = s.split(",")
                    if not line.endswith("\n") and (len(fields) < len(header)
                                                    or not fields[-1].strip()):
                        # audit helper-135, L6: a file cut while it was written (read while
                        # recorded) loaded, and its last sample made OKID diverge.  Only a
                        # last row short of fields is the cut: a complete file need not end
                        # in a newline ('\n'.join(rows): refused as truncated, review
                        # helper-143, F5); a number cut in half in a full last row is what
                        # identify's OKID divergence check catches
                        raise ValueError(f"{path}: the last line ({lineno}) has no newline "
                                         f"and {len(fields)} field(s) ({s!r}), the header "
                                         f"{len(header)}: a truncated file?")
                    if len(fields) != len(header):
                        # audit helper-135, L7: 3000 rows of 2 values under a 3-column
                        # header were reshaped into 2000 rows of scrambled channels
                        raise ValueError(f"{path}: line {lineno} has {len(fields)} field(s), "
                                         f"the header {len(header)} ({','.join(header)})")
                    rows.append([float(v) for v in fields])
            if header is None:
                raise ValueError(f"{path}: no header line (need t_s,u_deg_s,y_deg)")
            missing = [c for c in ("t_s", "u_deg_s", "y_deg") if c not in header]
            if missing:
                raise ValueError(f"{path}: missing channel(s) {missing} (columns {header})")
            arr = np.asarray(rows, float).reshape(-1, len(header))   # (rows checked above)
            col = {h: arr[:, i] for i, h in enumerate(header)}
            t, u, y = col["t_s"], col["u_deg_s"], col["y_deg"]
            if rate is None:
                if len(t) < 2:
                    raise ValueError(f"{path}: no '# rate_hz=' line and too few samples")
                step = float(np.median(np.diff(t)))
                if not step > 0:
                    raise ValueError(f"{path}: no '# rate_hz=' line, and t_s does not "
                                     f"increase (median step {step:g} s)")
                rate = 1.0 / step
            return cls(t, u, y, float(rate), _config_dict(cfg, path))
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("t", "u", "y", "rate_hz") if k not in z.files]
            if missing:
                raise ValueError(f"{path}: missing channel(s) {missing} (have {z.files})")
            cfg = json.loads(str(z["config"])) if "config" in z.files else {}
            rate = z["rate_hz"]
            if rate.size != 1:
                raise ValueError(f"{path}: rate_hz must be one number (got shape {rate.shape})")
            return cls(z["t"].astype(float), z["u"].astype(float), z["y"].astype(float),
                       float(rate.reshape(())), _config_dict(cfg, path))


def _config_dict(cfg, path) -> dict:
    """A recording's test configuration: a JSON object (a list or a number is refused)."""
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: config must be a JSON object (got {type(cfg).__name__})")
    return cfg


def okid_observer_order(rate_hz: float, order: int = 40) -> int:
    """The OKID observer order ``p`` used by :func:`identify_state_space` at ``rate_hz``: the
    :data:`MARKOV_HORIZON_S` (5 s) horizon in samples, at least ``order + 20``."""
    return max(int(order) + 20, int(round(MARKOV_HORIZON_S * rate_hz)))


def min_samples_at(rate_hz: float, okid_order: int | None = 40) -> int:
    """The shortest usable recording at ``rate_hz``: :data:`MIN_SAMPLES` (eq 3.1-3.3) and, for
    OKID (``okid_order`` not None), ``4p + 3`` samples (the N - 1 velocity samples give the
    least squares more than ``3p`` equations for its ``2p + 1`` unknowns, p from
    :func:`okid_observer_order`): 2049 up to 100 Hz, 4003 at 200 Hz.
    (audit helper-80, L3: a 2048-sample 200-Hz record passed the validator and was then
    refused by OKID with another reason.)"""
    n = MIN_SAMPLES
    if okid_order is not None and math.isfinite(rate_hz) and rate_hz > 0:
        n = max(n, 4 * okid_observer_order(rate_hz, okid_order) + 3)
    return n


def okid_lsq_bytes(n_rows: int, p: int) -> int:
    """Bytes of the OKID least-squares regressor: ``n_rows x (2p + 1)`` float64."""
    return 8 * int(n_rows) * (2 * int(p) + 1)


def validate_recording(rec: Recording, min_samples: int = MIN_SAMPLES,
                       min_rate_hz: float = MIN_RATE_HZ, okid_order: int | None = 40
                       ) -> str | None:
    """None if ``rec`` is usable for eq 3.1-3.5 and eq 3.13, else the reason.

    Checks: channels present and 1-D of equal length, finite values, at least ``min_samples``
    samples (and, with ``okid_order`` -- the OKID path of eq 3.13 -- the rate-aware
    :func:`min_samples_at`), ``rate_hz >= min_rate_hz`` (eq 3.12) and time stamps spaced by
    ``1/rate_hz`` (within 1 %), an input that actually varies, and (OKID) a rate whose 5-s
    observer horizon fits the least-squares memory budget :data:`MAX_OKID_LSQ_BYTES` (longer
    recordings are not refused: OKID then reduces its equations block by block,
    :func:`okid_markov`).
    """
    for name in ("t", "u", "y"):
        v = getattr(rec, name, None)
        if v is None:
            return f"recording has no '{name}' channel"
    t, u, y = (np.asarray(v, float) for v in (rec.t, rec.u, rec.y))
    if t.ndim != 1 or u.ndim != 1 or y.ndim != 1:
        return "channels t, u, y must be 1-D arrays"
    if not (len(t) == len(u) == len(y)):
        return f"channel lengths differ (t {len(t)}, u {len(u)}, y {len(y)})"
    if len(t) < min_samples:
        return (f"recording too short: {len(t)} samples, need >= {min_samples} "
                f"(eq 3.1-3.3 average over 8 segments of 256)")
    for name, v in (("t", t), ("u", u), ("y", y)):
        if not np.all(np.isfinite(v)):
            return f"channel '{name}' contains non-finite values"
    rate = rec.rate_hz
    if not (isinstance(rate, (int, float, np.floating)) and math.isfinite(rate) and rate > 0):
        return f"rate_hz must be a positive number (got {rate!r})"
    if rate < min_rate_hz:
        return (f"sampling rate {rate} Hz too low: need >= {min_rate_hz} Hz (fs > 2 f_b, "
                f"eq 3.12)")
    dt = np.diff(t)
    if np.any(np.abs(dt * rate - 1.0) > 0.01):
        return (f"time stamps are not spaced by 1/rate_hz = {1.0 / rate:.6g} s (median spacing "
                f"{float(np.median(dt)):.6g} s): wrong rate or dropped samples")
    if float(np.std(u)) <= 0.0:
        return "input channel 'u' is constant (no excitation)"
    if okid_order is not None:
        # audit helper-80, L3/M2: the OKID length and memory follow the rate (p = 5 s)
        p = okid_observer_order(rate, okid_order)
        b = okid_lsq_bytes(3 * p + 2, p)
        if b > MAX_OKID_LSQ_BYTES:
            return (f"sampling rate {rate:g} Hz too high for OKID: the 5-s observer order "
                    f"p = {p} needs a least-squares matrix of at least {b / 2**20:.0f} MiB "
                    f"(budget {MAX_OKID_LSQ_BYTES / 2**20:.0f} MiB); resample the recording "
                    f"below {_max_okid_rate_hz():.0f} Hz (fs > 2 f_b, eq 3.12, is met far "
                    "below) or use markov='fft'")
        need = 4 * p + 3
        if len(t) < need:
            return (f"recording too short for OKID at {rate:g} Hz: {len(t)} samples, need >= "
                    f"{need} (4p + 3 with the 5-s observer order p = {p}; eq 3.13)")
    return None


def _max_okid_rate_hz() -> float:
    """The highest rate whose 5-s OKID problem (3p + 2 equations) fits MAX_OKID_LSQ_BYTES."""
    p = int(math.sqrt(MAX_OKID_LSQ_BYTES / 48.0))
    while okid_lsq_bytes(3 * p + 2, p) > MAX_OKID_LSQ_BYTES:
        p -= 1
    return p / MARKOV_HORIZON_S


def _check(rec: Recording, okid_order: int | None = None) -> None:
    r = validate_recording(rec, okid_order=okid_order)
    if r is not None:
        raise ValueError(f"bad recording: {r}")


# --------------------------------------------------------------------------------------------
# white-noise test (Ch. 3.1)
# --------------------------------------------------------------------------------------------
#: the longest simulated white-noise test (a day: 1e12 s asked for terabytes of samples)
MAX_TEST_S = 86400.0


def white_noise_test(axis: str = "el", duration_s: float = 600.0, rate_hz: float = 30.0,
                     amplitude_deg_s: float = 0.01, offset_deg_s: float | None = None,
                     closed_loop: bool = False, wind_kmh: float = 0.0, wind_seed: int = 1,
                     seed: int = 0, plant_config: PlantConfig | None = None,
                     el_deg: float = 45.0, az_deg: float = 0.0,
                     pi_gains: dict | None = None) -> Recording:
    """Simulate the white-noise test of Ch. 3.1 on ``axis`` ('az' | 'el'); returns a Recording.

    ``offset_deg_s`` default: 1 % of the plant's rate limit (0.008 deg/s for the 34-m).
    ``closed_loop``: Fig. 3.3 with the PI ``PositionController`` (``pi_gains``, default
    ``kp=0.6, ki=0.06``, no limits) at the test rate; otherwise Fig. 3.2.
    ``wind_kmh``: mean speed of the model-2 wind gusts (0 = none).  The plant runs at an
    internal rate that is an integer multiple of ``rate_hz`` (>= 1 kHz).  The other axis is
    at rest.
    """
    if axis not in _AXES:
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    if not (rate_hz >= MIN_RATE_HZ and math.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be >= {MIN_RATE_HZ} (eq 3.12, got {rate_hz})")
    if not (0 < duration_s <= MAX_TEST_S):
        raise ValueError(f"duration_s must be in (0, {MAX_TEST_S:g}] s (a day; got {duration_s})")
    if not (amplitude_deg_s > 0 and math.isfinite(amplitude_deg_s)):
        raise ValueError(f"amplitude_deg_s must be > 0 (got {amplitude_deg_s})")
    if not (wind_kmh >= 0 and math.isfinite(wind_kmh)):      # (NaN ran without wind)
        raise ValueError(f"wind_kmh must be finite and >= 0 (got {wind_kmh})")
    if not (-90.0 <= el_deg <= 90.0):
        raise ValueError(f"el_deg must be in [-90, 90] (got {el_deg})")
    base = plant_config if plant_config is not None else PlantConfig(limits_enabled=False)
    k_int = int(math.ceil(1000.0 / rate_hz))
    cfg = replace(base, internal_rate_hz=k_int * rate_hz)
    if offset_deg_s is None:
        offset_deg_s = 0.01 * cfg.rate_limit_deg_s
    dt = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz))
    plant = VelocityLoopPlant(cfg, az_deg=az_deg, el_deg=el_deg)
    i = _AXES.index(axis)
    rng = np.random.default_rng(seed)
    noise = amplitude_deg_s * rng.standard_normal(n)
    gust = GustGenerator(model=2, mean_speed_m_s=kmh_to_m_s(wind_kmh), dt_s=dt,
                         seed=wind_seed) if wind_kmh > 0 else None
    ctl = None
    if closed_loop:
        g = dict(kp=0.6, ki=0.06, feedforward=False, antiwindup=False, cpp=False,
                 rate_limit_deg_s=math.inf, accel_limit_deg_s2=math.inf)
        g.update(pi_gains or {})
        ctl = PositionController(dt, az=g, el=g, az0_deg=az_deg, el0_deg=el_deg)
    y0 = (az_deg, el_deg)[i]
    t = np.arange(n) * dt
    u = np.empty(n)
    y = np.empty(n)
    s = plant.step(0.0, 0.0, 0.0)
    for k in range(n):
        enc = (s.az_deg, s.el_deg)
        y[k] = enc[i]
        if ctl is None:
            uk = offset_deg_s + noise[k]                      # Fig. 3.2: u = u_o
        else:
            r = [az_deg, el_deg]
            rr = [0.0, 0.0]
            r[i] = y0 + offset_deg_s * t[k]                   # slow ramp at the offset rate
            rr[i] = offset_deg_s
            if not abs(r[i] - enc[i]) <= DIVERGED_ERROR_DEG:       # (NaN too)
                raise ValueError(
                    f"the closed loop diverged: servo error {r[i] - enc[i]:.3g} deg at t = "
                    f"{t[k]:.2f} s; the PI gains (kp {g['kp']:g}, ki {g['ki']:g}) do not "
                    f"stabilize the {axis.upper()} position loop (Fig. 3.3 needs a stable "
                    "loop: lower kp)")
            u_az, u_el, _ = ctl.step(r[0], r[1], rr[0], rr[1], enc[0], enc[1])
            uk = (u_az, u_el)[i] + noise[k]                   # Fig. 3.3: u = u_o + u_f
        u[k] = uk
        cmd = [0.0, 0.0]
        cmd[i] = uk
        dist = GustGenerator.plant_disturbance(gust.step()) if gust is not None else None
        s = plant.step(cmd[0], cmd[1], dt, disturbance=dist)
    config = dict(axis=axis, duration_s=float(duration_s), rate_hz=float(rate_hz),
                  amplitude_deg_s=float(amplitude_deg_s), offset_deg_s=float(offset_deg_s),
                  closed_loop=bool(closed_loop), wind_kmh=float(wind_kmh),
                  wind_seed=int(wind_seed), seed=int(seed), el_deg=float(el_deg),
                  az_deg=float(az_deg), plant_model=cfg.model,
                  az_elevation_dependent=bool(cfg.az_elevation_dependent),
                  limits_enabled=bool(cfg.limits_enabled))
    return Recording(t, u, y, float(rate_hz), config)


# --------------------------------------------------------------------------------------------
# spectral estimates (eq 3.1-3.5)
# --------------------------------------------------------------------------------------------
@dataclass
class SpectralEstimate:
    """FRF estimates on ``f_hz``: ``G_velocity`` (rate command -> encoder rate, eq 3.4),
    ``G_position`` (-> encoder angle, ``G_v dt/(z-1)``), ``coherence`` (eq 3.5, magnitude
    squared), and the segment length ``nperseg``."""

    f_hz: np.ndarray
    G_velocity: np.ndarray
    G_position: np.ndarray
    coherence: np.ndarray
    nperseg: int
    rate_hz: float

    def band(self, f_lo: float = 0.06, f_hi: float = 6.0, min_coherence: float = 0.8
             ) -> np.ndarray:
        """Mask of the lines in ``[f_lo, f_hi]`` with coherence above ``min_coherence``."""
        return (self.f_hz >= f_lo) & (self.f_hz <= f_hi) & (self.coherence > min_coherence)


def _velocity(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """``(u[k], v[k] = (y[k+1]-y[k]) fs)``, k = 0..N-2 (forward difference of the encoder)."""
    y = np.asarray(rec.y, float)
    return np.asarray(rec.u, float)[:-1], np.diff(y) * rec.rate_hz


def spectral_estimate(rec: Recording, nperseg: int | None = None) -> SpectralEstimate:
    """Eq 3.1-3.5 with ``scipy.signal.csd / welch / coherence`` on the velocity (module doc).

    ``nperseg`` default: the largest power of two <= N/8 (Welch, Hann, 50 % overlap, mean
    removed per segment -- the velocity offset of the test).
    """
    _check(rec)
    u, v = _velocity(rec)
    fs = rec.rate_hz
    if nperseg is None:
        nperseg = 2 ** int(math.floor(math.log2(len(u) / 8)))
    nperseg = int(min(nperseg, len(u)))
    kw = dict(fs=fs, nperseg=nperseg, window="hann", detrend="constant")
    f, Puv = sps.csd(u, v, **kw)
    _, Pu = sps.welch(u, **kw)
    _, coh = sps.coherence(u, v, **kw)
    Gv = Puv / Pu
    z = np.exp(1j * 2 * np.pi * f / fs)
    with np.errstate(divide="ignore", invalid="ignore"):
        Gp = Gv * (1.0 / fs) / (z - 1.0)
    return SpectralEstimate(f, Gv, Gp, coh, nperseg, fs)


# --------------------------------------------------------------------------------------------
# Markov parameters (OKID / FFT) and ERA (eq 3.13)
# --------------------------------------------------------------------------------------------
def okid_markov(u, v, n_markov: int, p: int = 60,
                max_bytes: int | None = None) -> np.ndarray:
    """System Markov parameters ``h[0..n_markov-1]`` (``h[0] = D``) of the SISO system u -> v
    by OKID (Juang 1994, Ch. 6): least-squares observer Markov parameters of order ``p``
    (``v[k] = D u[k] + sum_i a_i u[k-i] + b_i v[k-i]``), then the recursion
    ``h_k = a_k + b_k D + sum_{i<k} b_i h_{k-i}`` (``h_k = sum_i b_i h_{k-i}`` for k > p).
    Means are removed first (the test's velocity offset).

    Memory: the regressor has one row per equation ``k = p..N-1`` and ``2p + 1`` columns.
    When it would exceed ``max_bytes`` (default :data:`MAX_OKID_LSQ_BYTES`, 128 MiB: 55 700
    equations at 30 Hz, 33 500 at 50 Hz -- the book records 20 000-40 000 samples) it is built
    and reduced block by block (a tall-skinny QR: the triangular factor ``R`` of
    ``[Phi | v]`` so far is stacked over the next block and factored again), so every equation
    is used and the solution is the full least squares' (to 4e-15 on a 60 000-sample test, with
    the full solve's singular-value cut-off also for a rank-deficient input; before, every
    m-th equation was used, and the error in ``h`` grew about as sqrt(m): 0.31 % at m = 4
    against 0.17 %).  A block is half the budget, LAPACK's QR works on a copy of it: the peak
    is about the budget (1.2 times it at 16 MiB; below ``32 (2p + 2)^2`` bytes a block has
    its minimum ``2 (2p + 2)`` rows and the peak is more); ValueError, before allocating, when even the
    ``3p + 2`` equations the fit needs do not fit (a rate far above eq 3.12's need).  (audit
    helper-80, M2: a 600 000-sample 50-Hz record asked for a 2.4-GB matrix and ended in a
    MemoryError.)"""
    u = np.asarray(u, float) - np.mean(u)
    v = np.asarray(v, float) - np.mean(v)
    N = len(u)
    if N <= 4 * p + 1:
        raise ValueError(f"too few samples ({N}) for OKID with p = {p}")
    budget = MAX_OKID_LSQ_BYTES if max_bytes is None else int(max_bytes)
    rows_max = budget // okid_lsq_bytes(1, p)
    if rows_max < 3 * p + 2:
        raise ValueError(
            f"OKID with observer order p = {p} needs a least-squares matrix of at least "
            f"{okid_lsq_bytes(3 * p + 2, p) / 2**20:.0f} MiB (3p + 2 equations x 2p + 1 "
            f"unknowns), over the {budget / 2**20:.0f} MiB budget: resample the recording to a "
            "lower rate (eq 3.12) or use markov='fft'")
    n_eq = N - p
    n_col = 2 * p + 1

    def fill(M: np.ndarray, k: np.ndarray) -> None:
        """The regressor rows of equations ``k`` into the first ``2p + 1`` columns of ``M``."""
        M[:, 0] = u[k]
        for i in range(1, p + 1):
            M[:, 2 * i - 1] = u[k - i]
            M[:, 2 * i] = v[k - i]

    if n_eq <= rows_max:
        k = np.arange(p, N)
        Phi = np.empty((n_eq, n_col))
        fill(Phi, k)
        theta, *_ = np.linalg.lstsq(Phi, v[k], rcond=None)
    else:
        # blocks [R; the next equations' rows of [Phi | v]] of at most half the budget's
        # bytes: LAPACK's QR works on a copy (a block of the whole budget peaked at 2.2 times
        # it: review helper-89)
        n_r = n_col + 1                                 # R: (2p + 2) x (2p + 2)
        block = max(budget // (2 * 8 * n_r) - n_r, n_r)
        R = None
        for k0 in range(p, N, block):
            k = np.arange(k0, min(N, k0 + block))
            top = 0 if R is None else n_r
            M = np.empty((top + len(k), n_r))
            if R is not None:
                M[:top] = R
            fill(M[top:], k)
            M[top:, n_col] = v[k]
            R = np.linalg.qr(M, mode="r")
            del M
        # the full solve's cut-off, eps max(rows, columns) of the largest singular value (the
        # default of the small R, eps n_col, let a rank-deficient regressor -- a few-tone input
        # -- give h 1e6 times too large: review helper-89)
        theta, *_ = np.linalg.lstsq(R[:n_col, :n_col], R[:n_col, n_col],
                                    rcond=np.finfo(float).eps * max(n_eq, n_col))
    D = theta[0]
    a = np.concatenate([[0.0], theta[1::2]])
    b = np.concatenate([[0.0], theta[2::2]])
    h = np.zeros(n_markov)
    h[0] = D
    with np.errstate(over="ignore", invalid="ignore"):     # (a divergence: refused below)
        for k in range(1, n_markov):
            acc = (a[k] + b[k] * D) if k <= p else 0.0
            for j in range(1, min(k, p + 1)):
                acc += b[j] * h[k - j]
            h[k] = acc
    # audit helper-135, L6: one inconsistent sample (a CSV row cut mid-number, 5.6e-9 deg off)
    # made the observer unstable; the recursion overflowed and ERA's SVD failed on NaN with
    # only "SVD did not converge".  A stable system's Markov parameters decay (the observer's
    # too, Juang 1994 Ch. 6): a tail 10 times the head's peak is a diverging recursion.
    q = max(1, n_markov // 4)
    with np.errstate(invalid="ignore", over="ignore"):
        head, tail = float(np.max(np.abs(h[:q]))), float(np.max(np.abs(h[-q:])))
    if not (np.all(np.isfinite(h)) and tail <= 10.0 * head):
        raise ValueError(
            "OKID diverged: the recovered Markov parameters grow instead of decaying "
            f"(peak |h| {head:.3g} in the first {q}, {tail:.3g} in the last {q}; the observer "
            "is unstable): a corrupted or truncated sample in the recording? Check it, or "
            "use markov='fft' (--markov fft)")
    return h


def fft_markov(est: SpectralEstimate, n_markov: int) -> np.ndarray:
    """Markov parameters of u -> v from the inverse FFT of the estimated velocity FRF (the
    one-sided ``G_velocity`` of :func:`spectral_estimate`, circular, ``n_markov <= nperseg``).

    The Welch (Hann-window) smoothing of the FRF leaves spurious lightly damped modes in a
    high-order ERA realization of these parameters; the balanced truncation of
    :func:`reduce_identified` removes them (OKID, the default, does not need that)."""
    g = np.fft.irfft(est.G_velocity, n=est.nperseg)
    return g[:n_markov]


def era(h: np.ndarray, order: int, dt_s: float, rows: int | None = None,
        sv_tol: float = 0.0
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eigensystem Realization Algorithm (Juang 1994, Ch. 5) of SISO Markov parameters ``h``
    (``h[0] = D``): ``H0 = [h_{1+i+j}]``, ``H1 = [h_{2+i+j}]`` (``rows x rows``), ``H0 = U S V^T``,
    ``A = S^-1/2 U^T H1 V S^-1/2``, ``B = S^1/2 V^T[:, 0]``, ``C = U[0] S^1/2``, ``D = h[0]``.
    The realization has ``order`` states, or fewer with ``sv_tol > 0``: only the singular
    values ``s_k > sv_tol s_1`` are kept (the system's order, Ch. 3.2.2: the rest is the
    numerical floor).  Returns ``(A, B, C, D, singular_values)`` (all of them)."""
    h = np.asarray(h, float)
    if rows is None:
        rows = (len(h) - 2) // 2
    if len(h) < 2 * rows + 2:
        raise ValueError(f"ERA needs {2 * rows + 2} Markov parameters (got {len(h)})")
    if order > rows:
        raise ValueError(f"order {order} exceeds the Hankel size {rows}")
    idx = np.arange(rows)[:, None] + np.arange(rows)[None, :]
    H0 = h[1 + idx]
    H1 = h[2 + idx]
    U, s, Vt = np.linalg.svd(H0)
    if sv_tol > 0 and s[0] > 0:
        # audit helper-80, M3: the order from the Hankel singular values, capped at order
        order = max(1, min(order, int(np.sum(s > sv_tol * s[0]))))
    Un, sn, Vn = U[:, :order], s[:order], Vt[:order].T
    si = 1.0 / np.sqrt(sn)
    A = (si[:, None] * (Un.T @ H1 @ Vn)) * si[None, :]
    B = (np.sqrt(sn)[:, None] * Vn.T[:, :1])
    C = Un[:1, :] * np.sqrt(sn)[None, :]
    D = np.array([[h[0]]])
    return A, B, C, D, s


#: _clean_modes(): a complex mode damped less than this (0.1 %) is an ERA noise mode, not a
#: structure's (the 34-m's are 0.5-3.6 %, Table 2.1; noise modes of windy records came out at
#: 0.02-0.04 %, with Hankel singular values large enough for the reduction to keep them in
#: place of real modes: review helper-82)
ZETA_MIN_COMPLEX = 1e-3


def _clean_modes(A, B, C, z_min: float = 1e-4, r_max: float = 0.99999,
                 r_max_real: float | None = None, zeta_min: float = ZETA_MIN_COMPLEX):
    """Real block-modal realization of the modes of ``(A, B, C)`` that have a continuous-time
    equivalent: ``|z| < r_max`` (stable), ``|z| > z_min`` and not on the negative real axis;
    real poles also ``z < r_max_real`` (default ``r_max``), complex pairs a damping of at
    least ``zeta_min`` (of ``s = ln z / dt``).  Returns ``(A, B, C, n_removed)``.
    """
    r_real = r_max if r_max_real is None else min(r_max, r_max_real)
    lam, V = np.linalg.eig(A)
    Vi = np.linalg.inv(V)
    b = Vi @ B[:, 0]
    c = C[0] @ V
    blocks, bs, cs, removed = [], [], [], 0
    used = np.zeros(len(lam), bool)
    for k, z in enumerate(lam):
        if used[k]:
            continue
        used[k] = True
        is_real = abs(z.imag) <= 1e-10 * max(1.0, abs(z))
        if not is_real:
            # its conjugate partner
            j = int(np.argmin(np.abs(lam - np.conj(z)) + used * 1e9))
            used[j] = True
            if z.imag < 0:
                z, kk = np.conj(z), j
            else:
                kk = k
        # audit helper-80, H1: the Hankel-span cut is for real poles only; a lightly damped
        # complex pair rings longer than the span (zeta wn < 0.2 rad/s: 2.9 Hz, zeta < 1.1 %)
        ok = z_min < abs(z) < (r_real if is_real else r_max) and not (is_real and z.real < 0)
        if ok and not is_real:
            s_dt = np.log(z)                      # s dt of the pair's upper pole
            ok = -s_dt.real / abs(s_dt) >= zeta_min
        if not ok:
            removed += 1 if is_real else 2
            continue
        if is_real:
            blocks.append(np.array([[z.real]]))
            bs.append([b[k].real])
            cs.append([c[k].real])
        else:
            lr, li = z.real, z.imag
            blocks.append(np.array([[lr, -li], [li, lr]]))
            bs.append([b[kk].real, b[kk].imag])
            cs.append([2 * c[kk].real, -2 * c[kk].imag])
    Ar = sla.block_diag(*blocks) if blocks else np.zeros((0, 0))
    Br = np.concatenate(bs).reshape(-1, 1) if bs else np.zeros((0, 1))
    Cr = np.concatenate(cs).reshape(1, -1) if cs else np.zeros((1, 0))
    return Ar, Br, Cr, removed


@dataclass
class IdentifiedModel:
    """Result of :func:`identify_state_space`: the discrete velocity system ``velocity_d``
    (u -> v, after mode cleaning), the discrete position system ``position_d`` (rigid-body pole
    at z = 1), its continuous equivalent ``position_c``, the Hankel singular values and the
    number of removed modes; ``era_order``: the order of the ERA realization (before
    the cleaning)."""

    velocity_d: ct.StateSpace
    position_d: ct.StateSpace
    position_c: ct.StateSpace
    hankel_sv: np.ndarray
    n_removed: int
    markov: np.ndarray
    method: str
    era_order: int = 0
    #: the ERA realization before cleaning (``identify_state_space(_era=...)`` reuses it)
    era_realization: tuple | None = None
    #: complex pairs slower than the Hankel span were removed (identify_state_space)
    slow_pairs_cut: bool = False


#: identify(): a reduced model further than this (dB) from the full one is warned about
MAX_REDUCTION_ERROR_DB = 1.0

#: the OKID observer order and the ERA Hankel rows, s (module doc)
MARKOV_HORIZON_S = 5.0

#: OKID least-squares budget (bytes of the regressor): longer recordings are reduced block
#: by block (a tall-skinny QR, every equation used), rates whose 5-s horizon alone exceeds it (above ~330 Hz) are refused
#: (:func:`okid_markov`; audit helper-80, M2)
MAX_OKID_LSQ_BYTES = 128 * 2**20

#: ERA order selection (eq 3.13): Hankel singular values below this fraction of the largest
#: are the numerical floor, not the system.  A noise-free test of the 34-m EL loop has 14
#: above 1e-8 (the 15th at 2e-10, the rest at 1e-12..1e-11), a rigid antenna one (audit
#: helper-80, M3: the order-40 realization of a rigid antenna was 36 states of numerical-noise
#: modes, "fundamental 1.47 Hz").  In wind the noise floor is at 1e-3..1e-2 and no value falls
#: below: the order stays ``order`` (40) as before.  0 = the fixed order.
HANKEL_SV_TOL = 1e-8

#: identify(): a model further than this (dB) from the data -- its own response to the
#: recorded input, estimated like the data (eq 3.1-3.4) -- is warned about (audit helper-80, H1)
MAX_FIT_ERROR_DB = 3.0


def identify_state_space(rec: Recording, order: int = 40, markov: str = "okid",
                         p: int | None = None, n_markov: int | None = None,
                         sv_tol: float = HANKEL_SV_TOL, cut_slow_pairs: bool = False,
                         _era: tuple | None = None) -> IdentifiedModel:
    """Eq 3.13 of order ``order`` from a recording (OKID/FFT Markov parameters + ERA, module
    doc); the rigid-body integrator is handled by identifying the velocity output and
    integrating exactly.

    ``order`` is the largest ERA order: with ``sv_tol > 0`` (default :data:`HANKEL_SV_TOL`)
    the realization keeps only the Hankel singular values above ``sv_tol`` times the largest
    (Ch. 3.2.2: the order is where the singular values drop); ``sv_tol = 0``: exactly
    ``order`` (the behaviour before audit helper-80, M3).  OKID's least squares is kept within
    :data:`MAX_OKID_LSQ_BYTES` (:func:`okid_markov`).

    ``cut_slow_pairs``: complex pairs decaying slower than the Hankel span (5 s) are removed
    too, as real poles are (before audit helper-80, H1, always: it removed lightly damped
    structural modes; on windy records it also removed spurious pairs that the reduction
    kept in place of real modes, review helper-82: :func:`identify` tries both and keeps the
    model that fits the data better). ``_era``: the realization of an earlier call on the same
    recording (``IdentifiedModel.era_realization``), not computed again."""
    if _era is not None:
        return _finish_identification(rec, *_era, cut_slow_pairs=cut_slow_pairs)
    if markov not in ("okid", "fft"):
        raise ValueError(f"markov must be 'okid' or 'fft' (got {markov!r})")
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= 200):
        raise ValueError(f"order must be an integer in 1..200 (got {order!r})")
    if not (isinstance(sv_tol, (int, float, np.floating)) and 0.0 <= sv_tol < 1.0):
        raise ValueError(f"sv_tol must be a number in [0, 1) (got {sv_tol!r})")
    _check(rec, okid_order=order if markov == "okid" and p is None else None)
    dt = 1.0 / rec.rate_hz
    u, v = _velocity(rec)
    # the horizons in time, not samples: the 34-m's 2.9-Hz mode (damping 0.015) rings for
    # ~3.6 s; 60 samples (2 s at 30 Hz, 0.6 s at 100 Hz) biased the OKID observer under wind
    # (3.9 dB off at 30 Hz, 10 dB at 100 Hz; 0.2-0.8 dB with 5 s)
    span = int(round(MARKOV_HORIZON_S * rec.rate_hz))
    rows = max(2 * order, span)
    n_markov = n_markov or 2 * rows + 2
    if markov == "okid":
        p = p or okid_observer_order(rec.rate_hz, order)
        h = okid_markov(u, v, n_markov, p)
    else:
        est = spectral_estimate(rec)
        n_markov = min(n_markov, est.nperseg)
        rows = min(rows, (n_markov - 2) // 2)
        h = fft_markov(est, n_markov)
    A, B, C, D, sv = era(h, order, dt, rows, sv_tol=sv_tol)
    return _finish_identification(rec, A, B, C, D, sv, h, rows, markov,
                                  cut_slow_pairs=cut_slow_pairs)


def _finish_identification(rec, A, B, C, D, sv, h, rows, markov, cut_slow_pairs=False):
    """The ERA realization ``(A, B, C, D)`` cleaned (:func:`_clean_modes`) and integrated to
    the position: the rest of :func:`identify_state_space`."""
    dt = 1.0 / rec.rate_hz
    era_realization = (A, B, C, D, sv, h, rows, markov)
    era_order = A.shape[0]
    # a real mode slower than the Hankel span is not resolved by it: the FFT Markov
    # parameters' window bias made one at z = 0.9999 that took over the rigid-body gain
    # (-0.36 for 1.0); such real modes are dropped with the unstable ones.  (audit
    # helper-80, H1: complex pairs keep the stability bound 0.99999 only -- the span cut
    # removed every structural mode with zeta wn < 0.2 rad/s)
    r_span = math.exp(-1.0 / rows)
    A, B, C, removed = _clean_modes(A, B, C, r_max=min(0.99999, r_span) if cut_slow_pairs
                                    else 0.99999, r_max_real=r_span)
    n = A.shape[0]
    vel = ct.ss(A, B, C, D, dt)
    # position: y[k+1] = y[k] + dt v[k] = y[k] + dt (C x + D u)
    Ap = np.block([[np.ones((1, 1)), dt * C], [np.zeros((n, 1)), A]])
    Bp = np.vstack([dt * D, B])
    Cp = np.hstack([np.ones((1, 1)), np.zeros((1, n))])
    pos_d = ct.ss(Ap, Bp, Cp, np.zeros((1, 1)), dt)
    Ac, Bc = d2c_zoh(Ap, Bp, dt)
    pos_c = ct.ss(Ac, Bc, Cp, np.zeros((1, 1)))
    return IdentifiedModel(vel, pos_d, pos_c, sv, removed, h, markov, era_order,
                           era_realization, cut_slow_pairs)


#: reduce_identified(): balanced (Hankel) singular values of the stable part below this
#: fraction of the largest are dropped even when ``reduce`` would keep them (audit
#: helper-80, M3).  The Gramians' numerical floor is ~1e-8 of the largest (sqrt of the
#: machine precision; a 40-state rigid-antenna model had one at 1.3e-8); dropping states below
#: 1e-6 changes the model by less than twice their sum (the balanced-truncation bound, Ch. 4.2)
REDUCE_HSV_TOL = 1e-6


def reduce_identified(model: IdentifiedModel | ct.StateSpace, reduce: int = 14,
                      hsv_tol: float = REDUCE_HSV_TOL) -> ct.StateSpace:
    """Balanced truncation (Ch. 4.4, eq 4.11-4.12: the rigid body kept) of the continuous
    identified position model to at most ``reduce`` states in total (the rigid-body state +
    up to ``reduce - 1`` stable states); stable states
    whose Hankel singular values are below ``hsv_tol`` times the largest carry nothing and
    are dropped (the book: "n <= 14").
    ``hsv_tol = 0``: exactly ``reduce`` states when the model has them.

    Modes are kept whole where ``reduce`` allows it (audit helper-135, M2), by the rule of
    audit helper-54 for the built-in design models
    (:func:`~antenna_pointing.core.reduction.balanced_truncation` ``keep_modes_whole``): an
    order that splits a lightly damped pair leaves half of it as a spurious real pole -- one
    the full model has no real pole within 20 % of -- and is raised by one when that stays
    within ``reduce``.  At the bound the order stays: one state more broke the book's
    ``n <= 14`` and gave the FFT path a spurious sixth mode, one less dropped structural modes
    (1.3 dB from the true plant on a 70-s windy record, against 0.2); :func:`identify` then
    puts such a pole after the flexible modes of the design model, and warns."""
    from .reduction import split_rigid
    sys = model.position_c if isinstance(model, IdentifiedModel) else model
    if not (isinstance(reduce, (int, np.integer)) and reduce >= 2):
        raise ValueError(f"reduce must be an integer >= 2 (got {reduce!r})")
    keep = keep_max = int(reduce) - 1
    rigid, stable = split_rigid(ct.ss(sys), 1e-6)
    if hsv_tol > 0 and stable.nstates:
        hsv = np.abs(np.asarray(ct.hsvd(stable)))    # (complex at the 1e-10 floor)
        keep = min(keep, int(np.sum(hsv > hsv_tol * float(np.max(hsv)))))
    red = balanced_truncation(sys, keep, zero_tol=1e-6, keep_modes_whole=True)
    if red.nstates - (0 if rigid is None else rigid.nstates) > keep_max:
        red = balanced_truncation(sys, keep, zero_tol=1e-6)
    return red


def _real_poles_after_modes(dm: DesignModel, f0: float | None
                            ) -> tuple[DesignModel, list[float]]:
    """``dm`` with its real-pole blocks below the identified fundamental ``f0`` moved after the
    flexible modes (:func:`~antenna_pointing.core.model_prep.real_poles_after_modes`, the rule
    the built-in models follow too), and their frequencies [Hz]; unchanged without ``f0``. The
    LQG's ``q_f[i]`` (Fig. 8.17b, eq 8.25-8.26) and the H-infinity wind scaling index the
    modal blocks: the first must be the fundamental mode, not a spurious slow pole of a windy
    test (audit helper-135, M2)."""
    if f0 is None:
        return dm, []
    return real_poles_after_modes(dm, f0)


# --------------------------------------------------------------------------------------------
# comparison helpers
# --------------------------------------------------------------------------------------------
def discrete_frf(sys: ct.StateSpace, f_hz, dt_s: float | None = None) -> np.ndarray:
    """Frequency response of ``sys`` at ``f_hz`` (continuous systems are ZOH-discretized at
    ``dt_s`` first, so that they compare with the sampled-data estimate)."""
    s = ct.ss(sys)
    if not s.isdtime(strict=True):
        if dt_s is None:
            return np.squeeze(s(1j * 2 * np.pi * np.asarray(f_hz)))
        s = ct.sample_system(s, dt_s, method="zoh")
    z = np.exp(1j * 2 * np.pi * np.asarray(f_hz) * s.dt)
    A, B, C, D = (np.asarray(M) for M in (s.A, s.B, s.C, s.D))
    n = A.shape[0]
    out = np.empty(len(z), complex)
    for k, zk in enumerate(z):
        try:
            out[k] = (C @ np.linalg.solve(zk * np.eye(n) - A, B))[0, 0] + D[0, 0]
        except np.linalg.LinAlgError:   # a pole on the unit circle (z = 1 at f = 0)
            out[k] = complex(np.inf)
    return out


def true_axis_model(axis: str = "el", el_deg: float = 45.0,
                    plant_config: PlantConfig | None = None) -> ct.StateSpace:
    """The plant's own continuous SISO model (rate command -> encoder) for comparison."""
    cfg = plant_config or PlantConfig(limits_enabled=False)
    p = VelocityLoopPlant(cfg, el_deg=el_deg)
    return siso_rate_to_encoder(p.axis_models(el_deg)[axis])


def flexible_modes(sys, max_zeta: float = 0.2) -> list[tuple[float, float]]:
    """``(freq_hz, zeta)`` of the lightly damped complex poles (``zeta < max_zeta``) of a
    continuous system, ascending frequency."""
    lam = np.linalg.eigvals(np.asarray(ct.ss(sys).A))
    out = []
    for x in lam:
        if x.imag > 0:
            wn = abs(x)
            z = -x.real / wn
            if z < max_zeta:
                out.append((wn / (2 * math.pi), z))
    return sorted(out)


def fundamental_frequency_hz(sys, max_zeta: float = 0.2) -> float:
    """Lowest lightly damped natural frequency (the fundamental frequency, Ch. 3.2.5)."""
    m = flexible_modes(sys, max_zeta)
    if not m:
        raise ValueError("no lightly damped mode found")
    return m[0][0]


def fundamental_frequency_check(freq_hz: float, diameter_m: float = 34.0) -> dict:
    """Eq 3.14: the average fundamental frequency ``f = 20 d^-0.7`` [Hz] of antennas of
    diameter ``d`` [m]; ``stiffer_than_average`` if the antenna's is higher."""
    if not (diameter_m > 0):
        raise ValueError(f"diameter_m must be > 0 (got {diameter_m})")
    f_avg = 20.0 * diameter_m ** -0.7
    return {"diameter_m": float(diameter_m), "fundamental_hz": float(freq_hz),
            "eq3_14_hz": float(f_avg), "ratio": float(freq_hz / f_avg),
            "stiffer_than_average": bool(freq_hz > f_avg)}


# --------------------------------------------------------------------------------------------
# one-call pipeline
# --------------------------------------------------------------------------------------------
@dataclass
class IdentResult:
    """All products of :func:`identify` for one recording."""

    estimate: SpectralEstimate
    identified: IdentifiedModel
    reduced: ct.StateSpace
    design_model: DesignModel
    metrics: dict


def _db_err(G_model, G_ref, mask) -> float:
    if not np.any(mask):
        return math.nan
    return float(np.max(np.abs(20 * np.log10(np.abs(G_model[mask]) / np.abs(G_ref[mask])))))


def _simulate_d(sys_d: ct.StateSpace, u: np.ndarray) -> np.ndarray:
    """Output of a discrete SISO system for input ``u`` from rest (modal: one first-order
    ``lfilter`` per eigenvalue; ``scipy.signal.dlsim`` where the eigenvectors are ill
    conditioned)."""
    A, B, C, D = (np.asarray(M, float) for M in (sys_d.A, sys_d.B, sys_d.C, sys_d.D))
    y = D[0, 0] * u
    if A.shape[0] == 0:
        return y
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > 1e8:
        _, yd, _ = sps.dlsim((A, B, C, D, 1.0), u)
        return yd[:, 0]
    g = (C[0] @ V) * np.linalg.solve(V, B[:, 0])
    out = np.zeros(len(u), complex)
    for lk, gk in zip(lam, g):       # x[k+1] = lam x[k] + u[k], y += g x
        out += gk * sps.lfilter([0.0, 1.0], [1.0, -lk], u.astype(complex))
    return y + out.real


def model_fit_error_db(model: ct.StateSpace, rec: Recording, est: SpectralEstimate,
                       mask: np.ndarray) -> float:
    """Max dB difference, over the lines ``mask``, between the data estimate ``est`` and the
    same estimate (eq 3.1-3.4, the same Welch segments) of ``model``'s response to the
    recorded input: the Hann-window smoothing of a lightly damped resonance is in both, so a
    correct model gives ~0 dB (the data noise aside) where the FRF against the data showed
    1.6 dB; a mode missing from a clean record's model showed 14 dB (audit helper-80, H1).
    In wind the data's own noise sets a floor (the true plant scores 2.3-2.6 dB at 24 km/h,
    3.4-3.6 dB at 30 km/h), and a model without the 2.94-Hz mode scored 2.7 dB on a 70-s record
    at 16 km/h (review helper-82): a small value is no proof that every mode is there."""
    if not np.any(mask):
        return math.nan
    dt = 1.0 / rec.rate_hz
    s = ct.ss(model)
    if not s.isdtime(strict=True):
        s = ct.sample_system(s, dt, method="zoh")
    u = np.asarray(rec.u, float)
    y = _simulate_d(s, u)
    sim = Recording(np.asarray(rec.t, float), u, y, rec.rate_hz, {})
    em = spectral_estimate(sim, nperseg=est.nperseg)
    return _db_err(em.G_position, est.G_position, mask)


def identify(rec: Recording, order: int = 40, reduce: int = 14, markov: str = "okid",
             dt_s: float = SERVO_DT_S, axis: str | None = None, out_path=None,
             diameter_m: float = 34.0, band_hz=(0.06, 6.0), min_coherence: float = 0.8,
             min_coherent_fraction: float = 0.25, sv_tol: float = HANKEL_SV_TOL
             ) -> IdentResult:
    """Recording -> spectral estimate, ERA model (order at most ``order``), ``reduce``-state
    model, design model (discrete at ``dt_s``, modal, position first; saved to ``out_path``
    if given).

    ``order`` / ``reduce`` are upper bounds: the ERA order is cut where the Hankel singular
    values fall below ``sv_tol`` of the largest (:func:`identify_state_space`; 0 = exactly
    ``order``, the behaviour before audit helper-80), and the balanced truncation drops
    states with negligible Hankel singular values (:func:`reduce_identified`) -- a rigid
    antenna gives a 2-state model, not 14 states of noise modes.

    ``axis``: the tested axis of the design model (default the recording's ``config`` axis);
    ValueError when the recording says it is a test of the other axis.

    ``metrics``: ``tf_error_db_max`` (reduced model vs data over ``band_hz`` where the
    coherence exceeds ``min_coherence``, Fig. 3.8), ``tf_error_db_max_full`` (the ERA model
    before the reduction), ``slow_pairs_cut`` (the realization kept: with the complex pairs
    slower than the Hankel span removed, or not; the one that fits the data better),
    ``fit_error_db_max`` (:func:`model_fit_error_db`: the reduced model's
    response to the recorded input, estimated like the data, against the data, same lines),
    ``coherence_mean`` (over ``band_hz``), ``fundamental_hz`` and the eq 3.14 check (None
    when the model has no lightly damped mode), ``n_states`` of the models, ``era_order``,
    ``reduction_error_db_max`` (the reduced model against the full one where the data are
    coherent) and ``warnings``: a reduction error above :data:`MAX_REDUCTION_ERROR_DB`, a fit
    error above :data:`MAX_FIT_ERROR_DB` (the model is not the data: a mode lost), no
    lightly damped mode, a design model whose first modal block is a real pole below the
    fundamental (half a mode the truncation cut, :func:`reduce_identified`; it is put after
    the flexible modes, so that ``q_f[0]`` weights the fundamental: audit helper-135, M2).

    ValueError when less than ``min_coherent_fraction`` of ``band_hz`` has a coherence
    (eq 3.5) above ``min_coherence``: the output there is not the response to the input (the
    test signal off, another axis recorded, noise only), and a model fitted to it is none. A
    simulated test gives 0.99-1.0; white noise against independent noise gave 0 and a
    "fundamental 6.19 Hz" design model written without a word.
    """
    _check(rec, okid_order=order if markov == "okid" else None)
    rec_axis = rec.config.get("axis", "") if isinstance(rec.config, dict) else ""
    rec_axis = str(rec_axis).strip().lower()       # ('EL' skipped the check: review helper-82)
    if axis and rec_axis and axis != rec_axis:
        # audit helper-80, L2: a test of one axis is not a design model of the other
        raise ValueError(f"axis {axis!r} asked for, but the recording is a test of "
                         f"{str(rec_axis).upper()} (config axis {rec_axis!r}); no model "
                         "identified")
    if axis and axis not in _AXES:
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    axis = axis or rec_axis
    est = spectral_estimate(rec)
    band = (est.f_hz >= band_hz[0]) & (est.f_hz <= band_hz[1])
    coherent = float(np.mean(est.coherence[band] > min_coherence)) if np.any(band) else 0.0
    coherence_mean = float(np.mean(est.coherence[band])) if np.any(band) else 0.0
    if coherent < min_coherent_fraction:
        raise ValueError(
            f"the recording's output does not follow its input: coherence above "
            f"{min_coherence:g} in {100 * coherent:.0f} % of {band_hz[0]:g}-{band_hz[1]:g} Hz "
            f"(mean {coherence_mean:.3f}; at "
            f"least {100 * min_coherent_fraction:.0f} % needed, eq 3.5): is the test signal on "
            "and the tested axis recorded? No model identified")
    ident = identify_state_space(rec, order=order, markov=markov, sv_tol=sv_tol)
    hsv_tol = REDUCE_HSV_TOL if sv_tol > 0 else 0.0
    red = reduce_identified(ident, reduce, hsv_tol=hsv_tol)
    mask = band & (est.coherence > min_coherence)
    fit = model_fit_error_db(red, rec, est, mask)
    # the realization cleaned of the complex pairs slower than the Hankel span too: on a windy
    # record the pairs kept are spurious as often as they are lightly damped modes (0.25 dB
    # from the true plant with the cut, 2.9 dB without: review helper-82), on a clean one the
    # cut drops real modes (13.8 dB: audit helper-80, H1). The model that fits the recorded
    # data better is kept.
    alt = identify_state_space(rec, _era=ident.era_realization, cut_slow_pairs=True)
    red_alt = reduce_identified(alt, reduce, hsv_tol=hsv_tol)
    fit_alt = model_fit_error_db(red_alt, rec, est, mask)
    if fit_alt < fit:
        ident, red, fit = alt, red_alt, fit_alt
    notes = (f"identified from a {len(rec.t)}-sample white-noise test at {rec.rate_hz} Hz "
             f"(OKID/ERA order {ident.era_order} of max {order}, {markov}), balanced "
             f"truncation to {red.nstates} "
             f"states (Ch. 3.2, 4.4); test config {json.dumps(rec.config)}")
    dm = prepare_design_model(red, dt_s=dt_s, order=None, axis=axis, notes=notes,
                              real_poles_last=False)    # (moved below, with f0, and said)
    f0 = fundamental_frequency_hz(red) if flexible_modes(red) else None
    dm, moved = _real_poles_after_modes(dm, f0)
    dt_rec = 1.0 / rec.rate_hz
    G_red = discrete_frf(red, est.f_hz, dt_rec)
    G_full = discrete_frf(ident.position_d, est.f_hz)
    metrics = {
        "tf_error_db_max": _db_err(G_red, est.G_position, mask),
        "tf_error_db_max_full": _db_err(G_full, est.G_position, mask),
        "fit_error_db_max": fit,
        "slow_pairs_cut": bool(ident.slow_pairs_cut),
        "coherence_mean": coherence_mean,
        "coherent_fraction": coherent,
        "n_states_identified": int(ident.position_d.nstates),
        "n_states_reduced": int(red.nstates),
        "n_modes_removed": int(ident.n_removed),
        "era_order": int(ident.era_order),
        "fundamental_hz": f0,
        "eq3_14": fundamental_frequency_check(f0, diameter_m) if f0 is not None else None,
        # the truncation against the model it truncates (not the data): a real mode the
        # balanced truncation dropped for noise modes shows here (3.5 dB, 50-Hz test in wind)
        "reduction_error_db_max": _db_err(G_red, G_full, mask),
    }
    warnings = []
    if metrics["reduction_error_db_max"] > MAX_REDUCTION_ERROR_DB:
        warnings.append(
            f"the {red.nstates}-state model is {metrics['reduction_error_db_max']:.2f} dB from "
            f"the order-{ident.era_order} model it was reduced from (more than "
            f"{MAX_REDUCTION_ERROR_DB:g} dB where the data are coherent): a mode may have been "
            "dropped; try a larger --reduce")
    if metrics["fit_error_db_max"] > MAX_FIT_ERROR_DB:
        # audit helper-80, H1: a lost structural mode went into the design model unsaid
        warnings.append(
            f"the identified model is {metrics['fit_error_db_max']:.2f} dB from the data (its "
            f"response to the recorded input, estimated like the data, eq 3.1-3.4; more than "
            f"{MAX_FIT_ERROR_DB:g} dB where the coherence is above {min_coherence:g}): a mode "
            "may be missing or wrong; check fig3_8_identified.png before using the design "
            "model")
    if f0 is None:
        warnings.append("no lightly damped mode identified (a rigid structure in the band?): "
                        "no fundamental frequency, no eq 3.14 check")
    if moved:
        # audit helper-135, M2: the first modal block is what the LQG's q_f[0] (Fig. 8.17b)
        # and the H-infinity wind scaling weight; a real pole there is not the fundamental
        warnings.append(
            f"the reduced model has a real pole at {', '.join(f'{f:.3g}' for f in moved)} Hz, "
            f"below the fundamental {f0:.3f} Hz (half a mode cut by the truncation, or the "
            "wind?): put after the flexible modes of the design model, so that lqg_q_f[0] "
            "(Fig. 8.17b) weights the fundamental; a larger --reduce may keep the mode whole")
    metrics["warnings"] = warnings
    if out_path is not None:
        metrics["design_model_path"] = str(save_design_model(dm, out_path))
    return IdentResult(est, ident, red, dm, metrics)


def identify_az_at_elevations(elevations_deg, duration_s: float = 300.0, order: int = 40,
                              reduce: int = 14, **test_kwargs) -> list[dict]:
    """Ch. 3.2.4 / Fig. 3.10: identify the AZ velocity loop at each elevation (plant with the
    elevation-dependent AZ model).  Returns per elevation ``el_deg``, ``flexible_modes``
    (identified, ``(f_hz, zeta)``), ``true_modes``, ``fundamental_hz``, ``metrics`` and the
    ``result`` (:class:`IdentResult`)."""
    cfg = test_kwargs.pop("plant_config", None) or PlantConfig(limits_enabled=False)
    cfg = replace(cfg, az_elevation_dependent=True)
    out = []
    for el in elevations_deg:
        rec = white_noise_test("az", duration_s, el_deg=float(el), plant_config=cfg,
                               **test_kwargs)
        res = identify(rec, order=order, reduce=reduce, axis="az")
        true = true_axis_model("az", float(el), cfg)
        out.append({"el_deg": float(el), "flexible_modes": flexible_modes(res.reduced),
                    "true_modes": flexible_modes(true),
                    "fundamental_hz": res.metrics["fundamental_hz"],
                    "true_fundamental_hz": fundamental_frequency_hz(true),
                    "metrics": res.metrics, "result": res})
    return out


# --------------------------------------------------------------------------------------------
# the white-noise test in the running loop (position_controller ident_* parameters)
# --------------------------------------------------------------------------------------------
IDENT_MODES = ("off", "open_loop", "closed_loop")


@dataclass
class WhiteNoiseParams:
    """Parameters of a white-noise test (Ch. 3.1.3) run by the position controller.

    ``mode``: ``open_loop`` (Fig. 3.2: position loop of the tested axis open, the velocity
    input is ``offset + noise``) or ``closed_loop`` (Fig. 3.3: the noise is added to the
    controller output while the axis follows a slow ramp at the offset rate).  ``offset_deg_s``
    keeps the drives away from zero speed (about 1 % of the maximum rate, Ch. 3.1.3);
    ``rate_hz``: the noise is drawn at this rate and held in between (default 30 Hz);
    ``el_deg``: the elevation of the test (the antenna is first brought there).
    ``amplitude_deg_s`` (the noise std) is below the book's "at least 5 % of maximal allowable
    amplitude" (Ch. 3.1.2; 0.04 deg/s for the 34-m's 0.8 deg/s): a typical step of that noise
    from one sample to the next needs 1.7-2.8 deg/s^2 at 30-50 Hz, beyond the 0.4 deg/s^2
    acceleration limit (Fig. 3.7), which would clip it into a nonlinear test; the defaults
    (here 0.01, the node's ``ident_amplitude_deg_s`` 0.005) stay near the one-tick step and
    still above the test wind (audit helper-135, L8).
    """

    mode: str = "open_loop"
    axis: str = "el"
    amplitude_deg_s: float = 0.01
    offset_deg_s: float = 0.008
    rate_hz: float = 30.0
    duration_s: float = 600.0
    el_deg: float = 45.0
    seed: int = 0
    settle_mdeg: float = 1.0
    settle_s: float = 2.0

    def validate(self) -> str | None:
        if self.mode not in IDENT_MODES[1:]:
            return f"ident mode must be one of {IDENT_MODES[1:]} (got {self.mode!r})"
        if self.axis not in _AXES:
            return f"ident axis must be 'az' or 'el' (got {self.axis!r})"
        for name in ("amplitude_deg_s", "rate_hz", "duration_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                return f"ident {name} must be > 0 (got {v})"
        if not math.isfinite(self.offset_deg_s):
            return f"ident offset_deg_s must be finite (got {self.offset_deg_s})"
        if not 0.0 <= self.el_deg <= 90.0:
            return f"ident el_deg must be in [0, 90] (got {self.el_deg})"
        return None


class WhiteNoiseTest:
    """Sequencer of one white-noise test in the running position loop (pure, no ROS).

    Phases: ``POSITIONING`` (both axes closed-loop to the start: azimuth where it was, the
    elevation of the test; until within ``settle_mdeg`` for ``settle_s``), ``RUNNING`` (for
    ``duration_s``), ``DONE`` (hold where the test ended; also when a soft limit is reached).
    :meth:`reference` gives the position-loop reference of both axes, :meth:`excitation` the
    signal added to the tested axis (open loop: it *is* the velocity input).
    """

    def __init__(self, params: WhiteNoiseParams, t_s: float, az_deg: float, el_deg: float):
        reason = params.validate()
        if reason:
            raise ValueError(reason)
        self.p = params
        self.i = _AXES.index(params.axis)
        self.phase = "POSITIONING"
        self.reason = "positioning to the test elevation"
        self.start = [az_deg, params.el_deg]
        self.hold = list(self.start)
        self.t_settled: float | None = None
        self.t_run: float | None = None
        self.y0 = 0.0
        self._rng = np.random.default_rng(params.seed)
        self._k = -1
        self._noise = 0.0
        self.samples = 0

    def update(self, t_s: float, az_deg: float, el_deg: float,
               limits: tuple[float, float, float, float] | None = None) -> str:
        """Advance the phase at time ``t_s`` with the encoder; returns the phase."""
        enc = (az_deg, el_deg)
        if self.phase == "POSITIONING":
            err = max(abs(enc[0] - self.start[0]), abs(enc[1] - self.start[1])) * 1e3
            if err <= self.p.settle_mdeg:
                self.t_settled = t_s if self.t_settled is None else self.t_settled
                if t_s - self.t_settled >= self.p.settle_s:
                    self.phase, self.t_run = "RUNNING", t_s
                    self.y0 = enc[self.i]
                    self.reason = f"running: {self.p.mode} {self.p.axis.upper()}"
            else:
                self.t_settled = None
        elif self.phase == "RUNNING":
            stop = None
            if t_s - self.t_run >= self.p.duration_s:
                stop = f"done after {self.p.duration_s:g} s"
            elif limits is not None:
                lo, hi = (limits[0], limits[1]) if self.i == 0 else (limits[2], limits[3])
                if not lo < enc[self.i] < hi:
                    stop = f"stopped at the {self.p.axis.upper()} soft limit"
            if stop:
                self.phase, self.reason = "DONE", stop
                self.hold = [az_deg, el_deg]
        return self.phase

    def reference(self, t_s: float, az_deg: float, el_deg: float):
        """(r_az, r_el, v_az, v_el) of the position loop in the current phase."""
        r = list(self.start if self.phase == "POSITIONING" else self.hold)
        v = [0.0, 0.0]
        if self.phase == "RUNNING":
            if self.p.mode == "closed_loop":      # Fig. 3.3: a slow ramp at the offset rate
                r[self.i] = self.y0 + self.p.offset_deg_s * (t_s - self.t_run)
                v[self.i] = self.p.offset_deg_s
            else:                                 # open loop: the controller sees no error
                r[self.i] = (az_deg, el_deg)[self.i]
        return r[0], r[1], v[0], v[1]

    def excitation(self, t_s: float) -> float:
        """The tested axis' input in RUNNING: open loop ``offset + noise`` (the whole velocity
        command), closed loop ``noise`` (added to the controller output); 0 otherwise.
        The noise, N(0, amplitude^2), is drawn at ``rate_hz`` and held."""
        if self.phase != "RUNNING":
            return 0.0
        k = int(math.floor((t_s - self.t_run) * self.p.rate_hz + 1e-9))
        while self._k < k:
            self._noise = self.p.amplitude_deg_s * float(self._rng.standard_normal())
            self._k += 1
        self.samples += 1
        if self.p.mode == "open_loop":
            return self.p.offset_deg_s + self._noise
        return self._noise
