"""Azimuth track unevenness, azimuth-axis tilt, alidade rotations and inclinometers (Ch. 13).

The whole antenna rotates in azimuth on a circular track (Fig. 13.1); track unevenness tilts
the alidade repeatably with azimuth and so causes repeatable pointing errors (Ch. 13.1).  This
module is the *simulated truth* used by the plant and by the TLC scenarios; the table creation
and the runtime compensation are in :mod:`antenna_pointing.core.tlc`.

Track profile
    :class:`TrackProfile`: track height ``h(theta)`` [mm] over 360 deg of track angle, either
    read from a CSV file (columns ``az_deg, height_mm``) or generated
    (:meth:`TrackProfile.generate`): track segments (``n_segments``) each with a random offset,
    slope and smooth unevenness, gaps (dips) at the segment joints, smoothed over a wheel
    footprint, then scaled to the requested peak-to-peak (book: 1.2 mm, Fig. 13.4).  The mean
    and the once-per-revolution (planar) component are removed: a *planar* track is a tilt of
    the azimuth bearing plane, i.e. the azimuth-axis tilt of Ch. 13.3, modelled separately by
    :class:`AxisTilt`.

Alidade geometry (documented model, not given by the book in this detail)
    Four wheel trucks at track angles ``az + 45, 135, 225, 315 deg`` (front-right, rear-right,
    rear-left, front-left; "front" is the azimuth direction the dish faces, x = elevation axis,
    y = fore-aft, z = up, Fig. 13.2).  A wheel raised by ``h`` rocks the alidade frame that
    carries it by ``K_MDEG_PER_MM * h`` -- the book's shim scaling: a 2.5-mm shim under a wheel
    gave 14.8 mdeg x-tilt of inclinometer 3 (Ch. 13.2), ``K = 5.92 mdeg/mm``.  With
    ``r_F = K (h_FL - h_FR)`` and ``r_R = K (h_RL - h_RR)`` the rolls (rotation about y) of the
    front and rear frames and ``p_L = K (h_FL - h_RL)``, ``p_R = K (h_FR - h_RR)`` the pitches
    (rotation about x) of the left and right sides:

    * ``X = (p_L + p_R) / 2``           rotation about the elevation axis (x), eq 13.10;
    * ``Y = (r_F + r_R) / 2 * y_gain``  tilt of the elevation axis (rotation about y), eq 13.11;
    * ``Z = (H/L) (r_F - r_R)``         twist of the alidade about z (Fig. 13.7, eq 13.12-13.14),
      the differential roll of the front and rear frames displacing the top (height ``H``)
      sideways at the inclinometers 3 and 4, a distance ``L`` apart.

    ``y_gain`` (default :data:`Y_STRUCTURAL_GAIN`) is the amplification of the elevation-axis
    tilt at the top of the alidade over the roll of the lower frames (the elevation bearings sit
    high on the towers, which bend sideways).  With the rigid value 1 a rigid 4-wheel alidade on
    a 90-deg-symmetric layout gives X and Y of the same size (~7 mdeg p-p for a 1.2-mm track),
    while Fig. 13.8 shows X "comparatively small" (~+-5 mdeg) and Y ~ +-10 mdeg: the default 3
    is a calibration to Fig. 13.8, not a book value.

Inclinometers (Fig. 13.2, Fig. 13.3: "x-tilt" = rotation about the inclinometer y-axis)
    All four are aligned with the alidade axes, so the azimuth-axis tilt appears in every one
    as ``a cos(e + phi)`` in x and ``a sin(e + phi)`` in y (eq 13.1).  1 and 2: at the top by the
    elevation bearings, ``alpha_1x = Y + s``, ``alpha_2x = Y - s`` (a local side bending ``s``
    that cancels in the average of eq 13.11), ``alpha_2y = X`` (eq 13.10), ``alpha_1y = X + s``;
    3 and 4: low on the front and rear frames, ``alpha_3x = r_F``, ``alpha_4x = r_R`` (so the
    2.5-mm shim under a front wheel gives exactly 14.8 mdeg at inclinometer 3, and eq 13.14
    returns Z), ``alpha_3y = alpha_4y = X``.  Each channel gets white Gaussian noise of
    ``inclinometer_noise_mdeg`` (1 sigma; the book's raw data are "extremely noisy", Fig. 13.5).

Pointing effect on the true RF beam (Ch. 13.5)
    ``dEL = X`` (eq 13.16) and ``dXEL = Z cos(EL) - Y sin(EL)`` (eq 13.17).  The Z part is an
    azimuth rotation of the alidade *above the azimuth encoder*: the encoder sees it, so it is
    modelled as adding ``Z`` to both the azimuth encoder reading and the beam azimuth
    (:meth:`TrackModel.apply_to_sample`).  The azimuth servo then drives the encoder back to
    the command and thereby removes Z from the beam (Fig. 13.11: sharp rise of the encoder
    reading on the shim, servo correction, return) -- Z does not remain in the beam because of
    the closed loop, not because it is dropped.  What remains is ``dXEL = -Y sin(EL)``
    (eq 13.18) and ``dEL = X``.  The azimuth-axis tilt is by default NOT added to the beam: it
    is removed from the TLC table (Ch. 13.3) because it belongs to the antenna's systematic
    pointing model; ``axis_tilt_in_beam=True`` adds its pointing effect.
"""

from __future__ import annotations

import copy
import csv
import math
import os
from dataclasses import dataclass, asdict, fields, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d

__all__ = [
    "SHIM_MM", "SHIM_TILT_MDEG", "K_MDEG_PER_MM", "H_M", "L_M", "H_OVER_L",
    "WHEEL_ANGLES_DEG", "Y_STRUCTURAL_GAIN", "PROFILE_STEP_DEG",
    "TrackProfile", "AxisTilt", "TrackConfig", "TrackModel", "validate_track_config",
    "pointing_error_mdeg", "beam_offsets_deg", "PeriodicInterp",
]

#: Shim experiment (Ch. 13.2): a 2.5-mm shim under a wheel gave 14.8 mdeg x-tilt (inclinometer 3).
SHIM_MM = 2.5
SHIM_TILT_MDEG = 14.8
K_MDEG_PER_MM = SHIM_TILT_MDEG / SHIM_MM
#: Fig. 13.2 / eq 13.13-13.14: inclinometer height and the distance between inclinometers.
H_M = 9.292
L_M = 12.396
H_OVER_L = H_M / L_M
#: Wheel trucks (front-right, rear-right, rear-left, front-left) re the azimuth angle (deg).
WHEEL_ANGLES_DEG = (45.0, 135.0, 225.0, 315.0)
_WHEEL_ANGLES = np.asarray(WHEEL_ANGLES_DEG)
#: Amplification of the elevation-axis tilt at the top of the alidade (calibrated so that
#: generated tables have Y of the size of Fig. 13.8, ~ +-10 mdeg for a 1.2-mm p-p track).
Y_STRUCTURAL_GAIN = 3.0
#: Local side bending of inclinometers 1/2 as a fraction of the frame differential roll.
_SIDE_BENDING = 0.2
#: Resolution of generated profiles (deg of track angle).
PROFILE_STEP_DEG = 0.05
_WHEEL_FOOTPRINT_DEG = 0.5       # Gaussian smoothing (1 sigma) of a generated profile (wheel/bogie)
_GAP_WIDTH_DEG = 1.0             # 1-sigma width of a joint dip as the bogie passes it
_MAX_PROFILE_GAP_DEG = 10.0


def _wrap360(az_deg):
    return np.mod(np.asarray(az_deg, dtype=float), 360.0)


class PeriodicInterp:
    """Linear interpolation of a 360-deg periodic table, continuous across the 360/0 seam.

    Equivalent to ``np.interp(x, xp, fp, period=360)`` but the wrap-around point is appended
    once (that call sorts the table at every evaluation, too slow at the servo rate).
    ``xp`` strictly increasing within ``[0, 360)``.
    """

    def __init__(self, xp, *fps):
        xp = np.asarray(xp, dtype=float)
        self._x0 = float(xp[0])
        self._xp = np.append(xp, xp[0] + 360.0)
        self._fps = [np.append(np.asarray(f, dtype=float), f[0]) for f in fps]

    def __call__(self, x):
        a = self._x0 + np.mod(np.asarray(x, dtype=float) - self._x0, 360.0)
        out = [np.interp(a, self._xp, f) for f in self._fps]
        return out[0] if len(out) == 1 else tuple(out)


# --------------------------------------------------------------------------------------------
# track profile
# --------------------------------------------------------------------------------------------

class TrackProfile:
    """Track height over 360 deg of track angle (periodic, linearly interpolated).

    ``az_deg``: strictly increasing in ``[0, 360)``; ``height_mm`` the track height there.
    """

    def __init__(self, az_deg, height_mm, source: str = ""):
        az = np.asarray(az_deg, dtype=float).ravel()
        h = np.asarray(height_mm, dtype=float).ravel()
        reason = _check_profile(az, h)
        if reason:
            raise ValueError(f"track profile{(' ' + source) if source else ''}: {reason}")
        if az[-1] == 360.0 and az[0] == 0.0:       # the 360 row duplicates 0
            az, h = az[:-1], h[:-1]
        elif az[-1] == 360.0:                       # the 360 row is azimuth 0 (was dropped)
            az, h = np.r_[0.0, az[:-1]], np.r_[h[-1], h[:-1]]
        self.az_deg = az
        self.height_mm = h
        self.source = source
        self._interp = PeriodicInterp(az, h)

    @classmethod
    def generate(cls, seed: int = 0, pp_mm: float = 1.2, n_segments: int = 16,
                 gap_depth_fraction: float = 0.15,
                 step_deg: float = PROFILE_STEP_DEG) -> "TrackProfile":
        """A seeded random track: segments with gaps and random unevenness, ``pp_mm`` p-p.

        Each of ``n_segments`` equal segments gets a random offset, slope and a smooth random
        bump (two half-sine harmonics over the segment); each joint a gap dip (Gaussian, 1 deg
        wide) of up to ``gap_depth_fraction`` of the unevenness.  The sum is smoothed over the
        wheel/bogie footprint (Gaussian, 0.5 deg), the mean and the once-per-revolution (planar)
        component are removed (that part is the azimuth-axis tilt, Ch. 13.3) and the result is
        scaled to ``pp_mm`` peak-to-peak (Fig. 13.4: 1.2 mm).
        """
        if not (pp_mm >= 0 and math.isfinite(pp_mm)):
            raise ValueError(f"pp_mm must be finite and >= 0 (got {pp_mm})")
        if n_segments < 1:
            raise ValueError(f"n_segments must be >= 1 (got {n_segments})")
        rng = np.random.default_rng(seed)
        n = int(round(360.0 / step_deg))
        az = np.arange(n) * (360.0 / n)
        seg_len = 360.0 / n_segments
        seg = np.minimum((az // seg_len).astype(int), n_segments - 1)
        u = (az - seg * seg_len) / seg_len            # 0..1 within the segment
        offs = rng.normal(0.0, 1.0, n_segments)
        slopes = rng.normal(0.0, 0.8, n_segments)
        b1 = rng.normal(0.0, 0.6, n_segments)
        b2 = rng.normal(0.0, 0.4, n_segments)
        h = offs[seg] + slopes[seg] * (u - 0.5) + b1[seg] * np.sin(np.pi * u) \
            + b2[seg] * np.sin(2 * np.pi * u)
        # long-wave foundation compliance: a few random low harmonics (2..6 per revolution)
        th = np.radians(az)
        for k in range(2, 7):
            h += rng.normal(0.0, 0.5 / k) * np.cos(k * th) + rng.normal(0.0, 0.5 / k) * np.sin(k * th)
        scale0 = np.ptp(h) if np.ptp(h) > 0 else 1.0
        depth = gap_depth_fraction * scale0 * rng.uniform(0.3, 1.0, n_segments)
        for j in range(n_segments):
            d = (az - j * seg_len + 180.0) % 360.0 - 180.0
            h -= depth[j] * np.exp(-0.5 * (d / _GAP_WIDTH_DEG) ** 2)
        h = gaussian_filter1d(h, _WHEEL_FOOTPRINT_DEG / (360.0 / n), mode="wrap")
        h = _remove_planar(h)
        pp = np.ptp(h)
        h = h * (pp_mm / pp) if pp > 0 else h * 0.0
        return cls(az, h, source=f"generated(seed={seed}, pp_mm={pp_mm:g})")

    @classmethod
    def from_file(cls, path: str) -> "TrackProfile":
        """Read a CSV with a header ``az_deg,height_mm`` ('#' comment lines allowed).

        The azimuth must be strictly increasing, cover 0-360 (largest gap, including the
        wrap-around, at most 10 deg) and all values must be finite; otherwise ValueError.
        """
        rows = _read_csv(path, ("az_deg", "height_mm"))
        return cls(rows["az_deg"], rows["height_mm"], source=os.path.basename(path))

    def to_file(self, path: str) -> None:
        """Write the profile as CSV (``az_deg,height_mm``, see :meth:`from_file`)."""
        with open(path, "w", newline="") as f:
            f.write(f"# azimuth track profile (Gawronski Ch. 13.2, Fig. 13.4), {self.source}\n")
            f.write("az_deg,height_mm\n")
            for a, h in zip(self.az_deg, self.height_mm):
                f.write(f"{a:.6f},{h:.9f}\n")

    def height(self, theta_deg) -> np.ndarray:
        """Track height [mm] at track angle(s) ``theta_deg`` (periodic linear interpolation)."""
        return self._interp(theta_deg)

    @property
    def pp_mm(self) -> float:
        return float(np.ptp(self.height_mm))


def _remove_planar(h: np.ndarray) -> np.ndarray:
    """Remove mean and once-per-revolution component of a uniformly sampled periodic signal."""
    c = np.fft.rfft(h)
    c[:2] = 0.0
    return np.fft.irfft(c, n=len(h))


#: how far the 0- and 360-deg rows of a track profile may disagree (mm)
_SEAM_TOL_MM = 1e-3


def _check_profile(az: np.ndarray, h: np.ndarray) -> str | None:
    if az.shape != h.shape:
        return "az_deg and height_mm differ in length"
    if len(az) < 4:
        return f"needs at least 4 points (got {len(az)})"
    if not (np.all(np.isfinite(az)) and np.all(np.isfinite(h))):
        return "contains NaN or infinite values"
    reason = _check_coverage(az)
    if reason is None and az[0] == 0.0 and az[-1] == 360.0 and abs(h[0] - h[-1]) > _SEAM_TOL_MM:
        # (the 360 row was dropped without a look, as TlcTable does not)
        reason = f"rows at az 0 and 360 deg disagree ({h[0]:g} vs {h[-1]:g} mm)"
    return reason


def _check_coverage(az: np.ndarray, max_gap_deg: float = _MAX_PROFILE_GAP_DEG) -> str | None:
    """Azimuth strictly increasing in [0, 360] with no gap (incl. across 360/0) > max_gap_deg."""
    if np.any(np.diff(az) <= 0):
        i = int(np.argmax(np.diff(az) <= 0))
        return f"az_deg must be strictly increasing (row {i + 2}: {az[i + 1]:g} after {az[i]:g})"
    if az[0] < 0 or az[-1] > 360:
        return f"az_deg must lie within 0..360 deg (got {az[0]:g}..{az[-1]:g})"
    wrap = az[0] + 360.0 - az[-1]
    gap = max(float(np.max(np.diff(az))), wrap)
    if gap > max_gap_deg:
        return (f"azimuth does not cover 0-360 deg: gap of {gap:g} deg > {max_gap_deg:g} deg "
                f"(data {az[0]:g}..{az[-1]:g} deg)")
    return None


def _read_csv(path: str, columns: tuple[str, ...],
              comments: list[str] | None = None) -> dict[str, np.ndarray]:
    """Read a numeric CSV with exactly ``columns`` (any order); '#' lines are comments
    (appended, without the '#', to ``comments`` if given)."""
    from .files import read_text_lines
    lines = []
    for ln in read_text_lines(path, "CSV file"):
        if ln.lstrip().startswith("#"):
            if comments is not None:
                comments.append(ln.lstrip()[1:].strip())
        elif ln.strip():
            lines.append(ln)
    if not lines:
        raise ValueError(f"{path}: empty file (expected header {','.join(columns)})")
    reader = csv.reader(lines)
    header = [c.strip() for c in next(reader)]
    if sorted(header) != sorted(columns):
        raise ValueError(f"{path}: columns must be {','.join(columns)} (got {','.join(header)})")
    data = {c: [] for c in header}
    for lineno, row in enumerate(reader, start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}: data row {lineno} has {len(row)} fields, "
                             f"expected {len(header)}")
        for c, v in zip(header, row):
            try:
                data[c].append(float(v))
            except ValueError:
                raise ValueError(f"{path}: data row {lineno}: {c}={v.strip()!r} is not a "
                                 "number") from None
    return {c: np.asarray(v, dtype=float) for c, v in data.items()}


# --------------------------------------------------------------------------------------------
# axis tilt, configuration, model
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AxisTilt:
    """Azimuth-axis tilt: amplitude ``a`` [mdeg] and phase ``phi`` [deg] (eq 13.1, Ch. 13.3)."""

    amplitude_mdeg: float = 4.2
    phase_deg: float = 274.5

    def harmonics(self, az_deg) -> tuple[np.ndarray, np.ndarray]:
        """Inclinometer tilts caused by the axis tilt: ``(a cos(e+phi), a sin(e+phi))`` (eq 13.1)."""
        arg = np.radians(np.asarray(az_deg, dtype=float) + self.phase_deg)
        return self.amplitude_mdeg * np.cos(arg), self.amplitude_mdeg * np.sin(arg)


@dataclass
class TrackConfig:
    """Track model parameters (the plant node's ``track_*`` / ``axis_tilt_*`` parameters).

    ``track_file``: CSV track profile (``az_deg,height_mm``); empty = generated from
    ``track_seed`` and ``track_unevenness_pp_mm``.  ``inclinometer_noise_mdeg``: 1-sigma noise
    of every inclinometer channel.  ``noise_seed``: seed of the inclinometer noise.
    """

    track_seed: int = 0
    track_unevenness_pp_mm: float = 1.2
    axis_tilt_mdeg: float = 4.2
    axis_tilt_phase_deg: float = 274.5
    track_file: str = ""
    inclinometer_noise_mdeg: float = 4.0
    noise_seed: int = 0
    y_gain: float = Y_STRUCTURAL_GAIN
    axis_tilt_in_beam: bool = False


_TRACK_FIELDS = {f.name for f in fields(TrackConfig)}
_PROFILE_KEYS = ("track_seed", "track_unevenness_pp_mm", "track_file")


def validate_track_config(cfg: TrackConfig) -> str | None:
    """None if ``cfg`` is valid, else a reason (the track file is read and checked)."""
    for name in ("track_unevenness_pp_mm", "axis_tilt_mdeg", "axis_tilt_phase_deg",
                 "inclinometer_noise_mdeg", "y_gain"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f"{name} must be a finite number (got {v!r})"
    for name in ("track_unevenness_pp_mm", "axis_tilt_mdeg", "inclinometer_noise_mdeg"):
        if getattr(cfg, name) < 0:
            return f"{name} must be >= 0 (got {getattr(cfg, name)})"
    if cfg.track_unevenness_pp_mm > 50:
        return f"track_unevenness_pp_mm must be <= 50 (got {cfg.track_unevenness_pp_mm})"
    for name in ("track_seed", "noise_seed"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            return f"{name} must be a non-negative integer (got {v!r})"
    if not isinstance(cfg.track_file, str):
        return f"track_file must be a string (got {cfg.track_file!r})"
    if cfg.track_file:
        try:
            _profile_from_file(cfg.track_file)
        except ValueError as exc:
            return str(exc)
    return None


#: the last track file read, by path, inode, mtime, ctime and size. The plant node checks a
#: new track_file in its parameter callback and applies it in its servo tick: the file was
#: parsed three times, twice in the tick (5 s without /encoder for a 21-MB file; audit
#: helper-66); a profile is never changed in place, so one read serves all three
_PROFILE_CACHE: dict = {}


def _profile_from_file(path: str) -> TrackProfile:
    try:
        st = os.stat(path)     # (the inode and ctime too: a rewrite that kept size and
        key = (os.path.abspath(path), st.st_dev, st.st_ino, st.st_mtime_ns, st.st_ctime_ns,
               st.st_size)     # mtime, cp -p or touch -r, served the old one; review helper-68)
    except OSError:
        key = None                   # (from_file says why)
    if key is not None and key in _PROFILE_CACHE:
        return _PROFILE_CACHE[key]
    prof = TrackProfile.from_file(path)
    if key is not None:
        _PROFILE_CACHE.clear()
        _PROFILE_CACHE[key] = prof
    return prof


def _make_profile(cfg: TrackConfig) -> TrackProfile:
    if cfg.track_file:
        return _profile_from_file(cfg.track_file)
    return TrackProfile.generate(seed=cfg.track_seed, pp_mm=cfg.track_unevenness_pp_mm)


class TrackModel:
    """Alidade rotations, inclinometer readings and beam/encoder effects of the azimuth track.

    See the module docstring for the geometry.  Rotations are in mdeg; azimuths in deg.
    """

    def __init__(self, config: TrackConfig | None = None, profile: TrackProfile | None = None):
        cfg = TrackConfig() if config is None else replace(config)
        reason = validate_track_config(cfg)
        if reason:
            raise ValueError(reason)
        self._cfg = cfg
        self.profile = profile if profile is not None else _make_profile(cfg)
        self._rng = np.random.default_rng(cfg.noise_seed)
        self._old = None            # the track before a faded change (a frozen copy)
        self._fade = (0.0, 0.0)     # (time faded, fade time) s

    @property
    def config(self) -> TrackConfig:
        return replace(self._cfg)

    @property
    def tilt(self) -> AxisTilt:
        return AxisTilt(self._cfg.axis_tilt_mdeg, self._cfg.axis_tilt_phase_deg)

    def validate(self, changes: dict) -> str | None:
        """None if the ``TrackConfig`` field changes are acceptable, else a reason."""
        unknown = set(changes) - _TRACK_FIELDS
        if unknown:
            return f"unknown track parameter(s): {sorted(unknown)}"
        return validate_track_config(replace(self._cfg, **changes))

    def set_params(self, fade_s: float = 0.0, **changes) -> None:
        """Apply changes (ValueError and no change if invalid).  A new seed / pp / file makes a
        new track, a new axis tilt a new tilt.  With ``fade_s`` 0 the alidade rotations change
        at once (a different antenna site); with ``fade_s`` > 0 the old geometry fades into
        the new one over that time, as :meth:`advance` is called (the plant node: a runtime
        change must not step the beam and encoder, as switching the track on and off does
        not).  ``y_gain`` and ``axis_tilt_in_beam`` change at once.  Noise parameters take
        effect at the next reading."""
        if isinstance(fade_s, bool) or not (isinstance(fade_s, (int, float))
                                            and math.isfinite(fade_s) and fade_s >= 0):
            raise ValueError(f"fade_s must be finite and >= 0 (got {fade_s!r})")
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        new = replace(self._cfg, **changes)
        geometry = any(getattr(new, k) != getattr(self._cfg, k)
                       for k in _PROFILE_KEYS + ("axis_tilt_mdeg", "axis_tilt_phase_deg"))
        if geometry and fade_s > 0:
            old = copy.copy(self)        # frozen: its profile and tilt are replaced, not changed
            self._old, self._fade = old, (0.0, float(fade_s))
        elif geometry:                   # at once, a fade under way included
            self._old, self._fade = None, (0.0, 0.0)
        if any(getattr(new, k) != getattr(self._cfg, k) for k in _PROFILE_KEYS):
            self.profile = _make_profile(new)
        if new.noise_seed != self._cfg.noise_seed:
            self._rng = np.random.default_rng(new.noise_seed)
        self._cfg = new

    @property
    def fading(self) -> bool:
        """True while a change made with ``fade_s`` is fading in."""
        return self._old is not None

    def advance(self, dt_s: float) -> None:
        """Move a faded change on by ``dt_s`` (see :meth:`set_params`)."""
        if self._old is not None:
            t, T = self._fade
            t += dt_s
            if t >= T:
                self._old, self._fade = None, (0.0, 0.0)
            else:
                self._fade = (t, T)

    def _mixed(self, new, old_value):
        """``m new + (1 - m) old`` during a fade (m = time faded / fade time)."""
        m = self._fade[0] / self._fade[1]
        return m * new + (1.0 - m) * old_value

    def _tilt_harmonics(self, az_deg):
        """The axis-tilt harmonics of eq 13.1 (faded during a change)."""
        tx, ty = self.tilt.harmonics(az_deg)
        if self._old is not None:
            ox, oy = self._old._tilt_harmonics(az_deg)
            tx, ty = self._mixed(tx, ox), self._mixed(ty, oy)
        return tx, ty

    # -- geometry ------------------------------------------------------------------------
    def _frames(self, az_deg):
        az = np.asarray(az_deg, dtype=float)
        h = self.profile.height(az[..., None] + _WHEEL_ANGLES)           # (..., 4)
        h_fr, h_rr, h_rl, h_fl = (h[..., i] for i in range(4))
        k = K_MDEG_PER_MM
        r_f = k * (h_fl - h_fr)           # roll of the front frame (about y)
        r_r = k * (h_rl - h_rr)           # roll of the rear frame
        p_l = k * (h_fl - h_rl)           # pitch of the left side (about x)
        p_r = k * (h_fr - h_rr)
        if self._old is not None:
            return tuple(self._mixed(a, b)
                         for a, b in zip((r_f, r_r, p_l, p_r), self._old._frames(az_deg)))
        return r_f, r_r, p_l, p_r

    def rotations(self, az_deg):
        """Alidade rotations ``(X, Y, Z)`` [mdeg] at azimuth(s) ``az_deg`` (Fig. 13.2, 13.8)."""
        r_f, r_r, p_l, p_r = self._frames(az_deg)
        g = self._cfg.y_gain
        x = 0.5 * (p_l + p_r)
        y = 0.5 * (r_f + r_r) * g
        z = H_OVER_L * (r_f - r_r)
        return x, y, z

    def inclinometers(self, az_deg, noise: bool = True):
        """Inclinometer tilts ``(x_mdeg, y_mdeg)``, each shaped ``(..., 4)`` (Fig. 13.2).

        Built so that eq 13.10, 13.11 and 13.14 return X, Y and Z exactly (noise-free, tilt
        removed); the azimuth-axis tilt harmonics of eq 13.1 are added to every inclinometer;
        ``noise``: add white Gaussian noise of ``inclinometer_noise_mdeg`` per channel.
        """
        az = np.asarray(az_deg, dtype=float)
        r_f, r_r, p_l, p_r = self._frames(az)
        x, y, z = self.rotations(az)
        s = _SIDE_BENDING * (r_f - r_r)              # local side bending, cancels in eq 13.11
        tx, ty = self._tilt_harmonics(az)
        xs = np.stack([y + s, y - s, r_f, r_r], axis=-1) + tx[..., None]
        ys = np.stack([x + s, x, x, x], axis=-1) + ty[..., None]
        sd = self._cfg.inclinometer_noise_mdeg
        if noise and sd > 0:
            xs = xs + sd * self._rng.standard_normal(xs.shape)
            ys = ys + sd * self._rng.standard_normal(ys.shape)
        return xs, ys

    def beam_effect_mdeg(self, az_deg, el_deg) -> dict:
        """Pointing effect of the track before the servo acts (Ch. 13.5).

        Returns ``el`` = X (eq 13.16), ``xel_y`` = -Y sin(EL) (the part that stays in the
        beam), ``z`` = Z (azimuth rotation seen by the azimuth encoder; its cross-elevation
        effect is Z cos(EL), eq 13.17) and ``xel_total`` = Z cos(EL) - Y sin(EL) (eq 13.17).
        With ``axis_tilt_in_beam`` the axis-tilt pointing effect (the y-harmonic in EL, the
        x-harmonic as an elevation-axis tilt, eq 13.10-13.11) is added to ``el`` and
        ``xel_y``.
        """
        x, y, z = self.rotations(az_deg)
        el = np.radians(np.asarray(el_deg, dtype=float))
        if self._cfg.axis_tilt_in_beam:
            tx, ty = self._tilt_harmonics(az_deg)
            x = x + ty
            y = y + tx
        xel_y = -y * np.sin(el)
        return {"el": x, "xel_y": xel_y, "z": z, "xel_total": z * np.cos(el) + xel_y}

    def apply_to_sample(self, sample, weight: float = 1.0, encoder_resolution_deg: float = 0.0):
        """Add the track effect to a :class:`~antenna_pointing.core.plant.PlantSample`.

        Azimuth encoder += Z (the encoder sees the alidade twist, Fig. 13.11); beam az += Z +
        (-Y sin EL)/cos EL; beam el += X.  The elevation encoder is unaffected.  The track is
        evaluated at the plant's azimuth (mod 360 deg) and the beam elevation.  ``weight``
        (0..1) scales the effect (the plant fades the track in and out when it is switched on
        or off: a physical antenna cannot jump); ``encoder_resolution_deg`` > 0 quantizes the
        azimuth encoder again, Z included (the encoder reads the twisted alidade).
        """
        e = self.beam_effect_mdeg(sample.az_deg, sample.beam_el_deg)
        off = beam_offsets_deg(e, sample.beam_el_deg)
        w = float(weight)
        az = sample.az_deg + w * off["encoder_az"]
        if encoder_resolution_deg > 0:
            az = encoder_resolution_deg * round(az / encoder_resolution_deg)
        return replace(sample, az_deg=az,
                       beam_az_deg=sample.beam_az_deg + w * off["beam_az"],
                       beam_el_deg=sample.beam_el_deg + w * off["beam_el"])

    def simulate_slew(self, rate_deg_s: float = 0.05, sample_rate_hz: float = 1.0,
                      az0_deg: float = 0.0, span_deg: float = 360.0,
                      noise: bool = True) -> dict:
        """Inclinometer record of a constant-rate azimuth slew (Ch. 13.2: 0.05 deg/s).

        Kinematic: the azimuth servo holds the *encoder* on the ramp ``e = az0 + rate t`` (the
        slew is slow; servo errors at 0.05 deg/s are far below the inclinometer noise), and
        since the encoder reads the drive azimuth plus the twist Z (Fig. 13.11) the wheels are
        at track angle ``e - Z``.  Returns arrays ``t_s``, ``az_deg`` (encoder), ``x_mdeg``,
        ``y_mdeg`` (``(n, 4)``) -- the recording format of :mod:`antenna_pointing.core.tlc`.
        """
        if not (rate_deg_s != 0 and math.isfinite(rate_deg_s)):
            raise ValueError(f"rate_deg_s must be finite and non-zero (got {rate_deg_s})")
        if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
            raise ValueError(f"sample_rate_hz must be > 0 (got {sample_rate_hz})")
        n = int(math.floor(abs(span_deg / rate_deg_s) * sample_rate_hz)) + 1
        t = np.arange(n) / sample_rate_hz
        e = az0_deg + rate_deg_s * t
        _, _, z = self.rotations(e)
        x, y = self.inclinometers(e - 1e-3 * z, noise=noise)
        return {"t_s": t, "az_deg": e, "x_mdeg": x, "y_mdeg": y}

    def as_dict(self) -> dict:
        return asdict(self._cfg)


def beam_offsets_deg(effect: dict, el_deg: float) -> dict:
    """Encoder/beam offsets [deg] from :meth:`TrackModel.beam_effect_mdeg` at elevation ``el``.

    The cross-elevation part becomes azimuth through 1/cos(EL), |cos| held at 1e-3 or more
    (0.06 deg from the zenith): every consumer reads the beam's cross-elevation back as
    d_az cos(EL), so the floor of 0.05 the position controller holds its corrections to lost
    the track's error above EL 87 deg (35 % of it kept at EL 89: audit helper-102).
    """
    c = math.cos(math.radians(float(el_deg)))
    cos_el = math.copysign(max(abs(c), 1e-3), c)
    z = float(effect["z"]) * 1e-3
    return {"encoder_az": z, "beam_az": z + float(effect["xel_y"]) * 1e-3 / cos_el,
            "beam_el": float(effect["el"]) * 1e-3}


def pointing_error_mdeg(beam_az_deg, beam_el_deg, cmd_az_deg, cmd_el_deg):
    """True beam pointing error re the command: ``(el, xel)`` [mdeg], xel = d_az cos(EL)."""
    d_az = (np.asarray(beam_az_deg) - np.asarray(cmd_az_deg) + 180.0) % 360.0 - 180.0
    el = np.radians(np.asarray(cmd_el_deg, dtype=float))
    return (1e3 * (np.asarray(beam_el_deg) - np.asarray(cmd_el_deg)),
            1e3 * d_az * np.cos(el))
