"""Track-level compensation (TLC) look-up table: creation and runtime compensation (Ch. 13).

Table creation (:func:`build_table`, :func:`build_table_from_recording`) from the inclinometer
record of a constant-rate azimuth slew (0.05 deg/s, Ch. 13.2):

1. the samples are put on a uniform periodic azimuth grid (one revolution; the recorded azimuth
   is the encoder, ``e(i)`` of eq 13.1) and smoothed with a zero-phase Butterworth low-pass
   (``scipy.signal.filtfilt``, Fig. 13.5) applied to the periodically extended data, so there is
   neither filter delay nor an edge transient at 0/360 deg;
2. the azimuth-axis tilt is estimated by least squares from inclinometer 1 (eq 13.1-13.9:
   ``P A = alpha_1`` with ``P = [[c, -s], [s, c]]``, ``A = (P^T P)^-1 P^T alpha_1``,
   ``a = sqrt(ac^2 + as^2)``, ``phi = atan2(as, ac)``) and its harmonics ``a cos(e + phi)``,
   ``a sin(e + phi)`` are removed from the x and y tilts of every inclinometer (Fig. 13.6);
3. the alidade rotations ``X = alpha_2y`` (eq 13.10), ``Y = (alpha_1x + alpha_2x)/2``
   (eq 13.11), ``Z = (H/L)(alpha_3x - alpha_4x)`` (eq 13.14, H = 9.292 m, L = 12.396 m).

Recording format (what the ``tlc_lookup`` node records, :func:`write_recording`)
    CSV, '#' comment lines allowed, header
    ``t_s,az_deg,x1_mdeg,x2_mdeg,x3_mdeg,x4_mdeg,y1_mdeg,y2_mdeg,y3_mdeg,y4_mdeg``: one row per
    antenna_interfaces/Inclinometers message (``t_s`` header stamp, ``az_deg`` the azimuth
    encoder, ``x_mdeg[4]``, ``y_mdeg[4]`` the x and y tilts of inclinometers 1-4).  Or ``.npz``
    with arrays ``az_deg`` (n,), ``x_mdeg`` (n, 4), ``y_mdeg`` (n, 4) and optionally ``t_s``.
    The azimuth must be monotonic (one slew direction) and span at least
    ``360 - MAX_RECORDING_GAP_DEG`` deg.  At most :data:`MAX_RECORDING_FILE_BYTES` (32 MiB): the
    book's 0.05 deg/s slew recorded at 10 Hz is 72 000 rows, about 8 MB.
    :class:`RecordingWriter` writes it row by row (the node's ``record_file``).

Table file format (:meth:`TlcTable.to_file`, :meth:`TlcTable.from_file`)
    CSV, '#' comment lines (provenance, tilt estimate), header ``az_deg,x_mdeg,y_mdeg,z_mdeg``
    (Fig. 13.8), azimuth strictly increasing within 0..360 deg with no gap (including the
    wrap-around 360 -> 0) larger than :data:`MAX_TABLE_GAP_DEG`; if both 0 and 360 are given
    their rows must agree.  At most :data:`MAX_TABLE_FILE_BYTES` (8 MiB, ~180 000 rows: a
    0.1-deg table is 3600 rows, 160 kB).  Malformed tables raise ValueError with the reason.

Runtime compensation (:meth:`TlcTable.pointing_error_mdeg`, :meth:`TlcTable.correction_mdeg`)
    predicted beam error ``dEL = X`` (eq 13.16), ``dXEL = -Y sin(EL)`` (eq 13.18: the Z part of
    eq 13.17 is removed by the azimuth servo, Fig. 13.11), interpolated periodically (linear,
    ``np.interp(period=360)``) so that the seam 360/0 is continuous.  The *correction* added to
    the command is its negative: ``el_offset = -X``, ``xel_offset = +Y sin(EL)``.
"""

from __future__ import annotations

import math
import os
import zipfile
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, filtfilt

from .files import replace_atomically
from .track import H_OVER_L, PeriodicInterp, _check_coverage, _read_csv

__all__ = [
    "TlcTable", "TiltEstimate", "TableBuild", "estimate_axis_tilt", "remove_axis_tilt",
    "smooth_periodic", "build_table", "build_table_from_recording", "read_recording",
    "write_recording", "RECORDING_COLUMNS", "TABLE_COLUMNS", "MAX_TABLE_GAP_DEG", "XEL_TAPER_DEG",
    "MAX_RECORDING_GAP_DEG", "DEFAULT_CUTOFF_CYCLES_PER_DEG", "MAX_TABLE_FILE_BYTES",
    "MAX_RECORDING_FILE_BYTES", "RecordingWriter",
]

TABLE_COLUMNS = ("az_deg", "x_mdeg", "y_mdeg", "z_mdeg")
RECORDING_COLUMNS = ("t_s", "az_deg") + tuple(f"x{i}_mdeg" for i in range(1, 5)) \
    + tuple(f"y{i}_mdeg" for i in range(1, 5))
#: Largest azimuth spacing allowed in a table (deg), including the wrap-around gap.
MAX_TABLE_GAP_DEG = 10.0
#: A recording must span at least 360 deg minus this (deg), with no larger hole between samples.
MAX_RECORDING_GAP_DEG = 2.0
#: The cross-elevation correction fades to zero over this band below max_el_deg (deg).
XEL_TAPER_DEG = 2.0
#: Table values beyond this are not alidade rotations (mdeg).
MAX_TABLE_VALUE_MDEG = 1000.0
#: Zero-phase smoothing cut-off (cycles per deg of azimuth): passes features of ~2 deg and
#: longer (track segment shapes, gaps smoothed by the wheels), removes the inclinometer noise.
DEFAULT_CUTOFF_CYCLES_PER_DEG = 0.5
#: the lowest smoothing cut-off of a table build: 3 cycles per revolution. Lower, the filter
#: eats the axis tilt (1 cycle per revolution: 4.19 mdeg came out 0.09 at 1e-3 cycles/deg) and
#: its transient outlasts the three-revolution periodic extension (a table mean of -7.9 mdeg
#: at 1e-4, "Singular matrix" at 1e-9)
MIN_CUTOFF_CYCLES_PER_DEG = 3.0 / 360.0
#: the azimuth grid the recording is binned and smoothed on (deg); a table step below it adds
#: nothing
GRID_STEP_DEG = 0.05
_SEAM_TOL_MDEG = 0.01
#: Largest TLC table file read (bytes): ~180 000 rows, 50 times a 0.1-deg table (3600 rows,
#: 160 kB).  A bigger file is not a table; reading it would only take seconds and memory.
MAX_TABLE_FILE_BYTES = 8 * 1024 * 1024
#: Largest slew recording read (bytes): 4 times the book's 0.05 deg/s slew at 10 Hz (72 000
#: rows, ~8 MB); parsed in about 2.5 s.
MAX_RECORDING_FILE_BYTES = 32 * 1024 * 1024


#: the most an .npz recording may unpack to (bytes): a 292-kB archive of zeros unpacked to
#: 300 MB, and one of the 32-MiB file limit would be about 34 GB (audit helper-67)
MAX_RECORDING_UNPACKED_BYTES = 128 * 1024 * 1024


def _check_npz_unpacked(path, limit: int) -> None:
    """ValueError unless the arrays of the .npz archive ``path`` unpack to at most ``limit``
    bytes, by the members' declared sizes and their .npy headers' shapes (what np.load
    allocates), read without unpacking the data."""
    try:
        z = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise ValueError(f"cannot read {path}: {exc}") from None
    with z:
        if sum(info.file_size for info in z.infolist()) > limit:
            raise ValueError(f"cannot read {path}: its arrays unpack to more than "
                             f"{limit / 2**20:g} MiB")
        for info in z.infolist():
            if not info.filename.endswith(".npy"):
                continue
            try:
                with z.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read(f)
            except (OSError, EOFError, zipfile.BadZipFile, ValueError, TypeError) as exc:
                raise ValueError(f"cannot read {path}: {info.filename}: {exc}") from None
            n = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if n > info.file_size:
                raise ValueError(f"cannot read {path}: {info.filename} claims {n} bytes of "
                                 f"data in a {info.file_size}-byte member")


def _check_file_size(path, limit: int, what: str) -> str:
    """`path` if it names a readable regular file of at most `limit` bytes; else ValueError."""
    from .files import check_input_file
    path = check_input_file(path, what)
    size = os.path.getsize(path)
    if size > limit:
        raise ValueError(f"cannot read {what} {path!r}: {size} bytes, more than the limit "
                         f"for a {what} ({limit / 2**20:g} MiB)")
    return path


# --------------------------------------------------------------------------------------------
# table
# --------------------------------------------------------------------------------------------

@dataclass
class TlcTable:
    """TLC look-up table: alidade rotations X, Y, Z [mdeg] vs azimuth [deg] (Fig. 13.8)."""

    az_deg: np.ndarray
    x_mdeg: np.ndarray
    y_mdeg: np.ndarray
    z_mdeg: np.ndarray
    comments: list = field(default_factory=list)
    source: str = ""

    def __post_init__(self):
        self.az_deg = np.asarray(self.az_deg, dtype=float).ravel()
        self.x_mdeg = np.asarray(self.x_mdeg, dtype=float).ravel()
        self.y_mdeg = np.asarray(self.y_mdeg, dtype=float).ravel()
        self.z_mdeg = np.asarray(self.z_mdeg, dtype=float).ravel()
        reason = _check_table(self.az_deg, self.x_mdeg, self.y_mdeg, self.z_mdeg)
        if reason:
            raise ValueError(f"TLC table{(' ' + self.source) if self.source else ''}: {reason}")
        if self.az_deg[-1] == 360.0 and self.az_deg[0] == 0.0:   # seam row duplicates 0
            for name in ("az_deg", "x_mdeg", "y_mdeg", "z_mdeg"):
                setattr(self, name, getattr(self, name)[:-1])
        elif self.az_deg[-1] == 360.0:                            # 360 is azimuth 0
            order = np.roll(np.arange(len(self.az_deg)), 1)
            for name in ("az_deg", "x_mdeg", "y_mdeg", "z_mdeg"):
                setattr(self, name, getattr(self, name)[order])
            self.az_deg[0] = 0.0
        self._interp = PeriodicInterp(self.az_deg, self.x_mdeg, self.y_mdeg, self.z_mdeg)

    # -- files ---------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str) -> "TlcTable":
        """Read a table CSV (format in the module docstring); ValueError with the reason."""
        if not path:
            raise ValueError("no TLC table file given")
        _check_file_size(path, MAX_TABLE_FILE_BYTES, "TLC table")
        comments: list[str] = []
        rows = _read_csv(path, TABLE_COLUMNS, comments)      # (one read: bounded, as all)
        try:
            tab = cls(rows["az_deg"], rows["x_mdeg"], rows["y_mdeg"], rows["z_mdeg"],
                      comments=comments)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        tab.source = os.path.basename(path)
        return tab

    def to_file(self, path: str) -> str | None:
        """Write the table CSV (header comment lines, then ``az_deg,x_mdeg,y_mdeg,z_mdeg``).

        Atomically (:func:`core.files.replace_atomically`): the old file stays, whole, until the
        new one is complete on disk; a failed write (a full disk) leaves it as it was (written
        in place, the partial table made tlc_lookup's next start fail: audit helper-133).
        Returns None, or a note when the complete table had to be copied in place instead (a
        bind-mounted file, a writable file in a read-only directory, a file with hard links:
        review helper-146, F1), for the caller to log."""
        notes: list[str] = []
        with replace_atomically(path, notes=notes) as f:
            f.write("# TLC look-up table (Gawronski Ch. 13.4, Fig. 13.8): alidade rotations vs "
                    "azimuth\n")
            f.write("# X = alpha2y (eq 13.10), Y = (alpha1x + alpha2x)/2 (eq 13.11), "
                    "Z = (H/L)(alpha3x - alpha4x) (eq 13.14); mdeg\n")
            f.write("# pointing error dEL = X (eq 13.16), dXEL = -Y sin(EL) (eq 13.18)\n")
            for c in self.comments:
                f.write(f"# {c}\n")
            f.write(",".join(TABLE_COLUMNS) + "\n")
            for row in zip(self.az_deg, self.x_mdeg, self.y_mdeg, self.z_mdeg):
                f.write(f"{row[0]:.6f},{row[1]:.6f},{row[2]:.6f},{row[3]:.6f}\n")
        return '; '.join(notes) or None

    # -- lookup --------------------------------------------------------------------------
    def rotations(self, az_deg):
        """Interpolated ``(X, Y, Z)`` [mdeg] at azimuth(s) (periodic: continuous across 360/0)."""
        return self._interp(az_deg)

    def pointing_error_mdeg(self, az_deg, el_deg):
        """Predicted beam error ``(dEL, dXEL)`` [mdeg]: X (eq 13.16), -Y sin(EL) (eq 13.18)."""
        x, y, _ = self.rotations(az_deg)
        return x, -y * np.sin(np.radians(np.asarray(el_deg, dtype=float)))

    def correction_mdeg(self, az_deg, el_deg, max_el_deg: float | None = None):
        """Command correction ``(el_offset, xel_offset)`` [mdeg] that cancels the predicted
        error: ``(-X, +Y sin EL)`` (added to the command by the position controller).

        ``max_el_deg``: no cross-elevation correction within ``90 - max_el_deg`` of the zenith
        (the controller turns xel into ``xel / cos EL`` of azimuth, unbounded there), on either
        side of it (over the top too); it fades linearly to zero over :data:`XEL_TAPER_DEG`
        before, so the azimuth command does not step (switched off at once,
        it stepped by 0.19 deg at EL 89). The EL correction holds at every elevation."""
        d_el, d_xel = self.pointing_error_mdeg(az_deg, el_deg)
        if max_el_deg is not None:
            # by the distance from the zenith: over the top (EL above 90) the correction
            # comes back as it went (it was 0 at every EL above max_el_deg: audit helper-87)
            off = np.abs(90.0 - np.asarray(el_deg, dtype=float))
            fade = np.clip((off - (90.0 - max_el_deg)) / XEL_TAPER_DEG, 0.0, 1.0)
            d_xel = d_xel * fade
        return -d_el, -d_xel


def _check_table(az, x, y, z) -> str | None:
    n = len(az)
    if not (len(x) == len(y) == len(z) == n):
        return "columns differ in length"
    if n < 4:
        return f"needs at least 4 rows (got {n})"
    for name, v in (("az_deg", az), ("x_mdeg", x), ("y_mdeg", y), ("z_mdeg", z)):
        bad = ~np.isfinite(v)
        if np.any(bad):
            return f"{name} is NaN or infinite in data row {int(np.argmax(bad)) + 1}"
    reason = _check_coverage(az, MAX_TABLE_GAP_DEG)
    if reason:
        return reason
    for name, v in (("x_mdeg", x), ("y_mdeg", y), ("z_mdeg", z)):
        if np.max(np.abs(v)) > MAX_TABLE_VALUE_MDEG:
            return (f"{name} reaches {np.max(np.abs(v)):g} mdeg: beyond "
                    f"{MAX_TABLE_VALUE_MDEG:g} mdeg, not a track table")
    if az[0] == 0.0 and az[-1] == 360.0:
        for name, v in (("x_mdeg", x), ("y_mdeg", y), ("z_mdeg", z)):
            if abs(v[0] - v[-1]) > _SEAM_TOL_MDEG:
                return (f"rows at az 0 and 360 deg disagree in {name} "
                        f"({v[0]:g} vs {v[-1]:g} mdeg)")
    return None


# --------------------------------------------------------------------------------------------
# axis tilt (Ch. 13.3)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TiltEstimate:
    """Azimuth-axis tilt ``a`` [mdeg], ``phi`` [deg in 0..360) (eq 13.9) and ``(ac, as)``."""

    amplitude_mdeg: float
    phase_deg: float
    ac_mdeg: float
    as_mdeg: float


def estimate_axis_tilt(az_deg, alpha_x_mdeg, alpha_y_mdeg) -> TiltEstimate:
    """Least-squares azimuth-axis tilt from one inclinometer's x and y tilts (eq 13.1-13.9).

    ``alpha_x(i) = ac c_i - as s_i``, ``alpha_y(i) = ac s_i + as c_i`` (eq 13.2 with
    ``c_i = cos e(i)``, ``s_i = sin e(i)``), i.e. ``P A = alpha`` (eq 13.6) with ``P`` of eq 13.4;
    ``A = (P^T P)^-1 P^T alpha`` (eq 13.7, solved with ``numpy.linalg.lstsq``);
    ``a = sqrt(ac^2 + as^2)``, ``phi = atan2(as, ac)`` (eq 13.9).
    """
    e = np.radians(np.asarray(az_deg, dtype=float).ravel())
    ax = np.asarray(alpha_x_mdeg, dtype=float).ravel()
    ay = np.asarray(alpha_y_mdeg, dtype=float).ravel()
    if not (len(e) == len(ax) == len(ay)) or len(e) < 2:
        raise ValueError("tilt estimate needs equally long az, x and y samples (>= 2)")
    c, s = np.cos(e), np.sin(e)
    P = np.block([[c[:, None], -s[:, None]], [s[:, None], c[:, None]]])
    alpha = np.concatenate([ax, ay])
    (ac, as_), *_ = np.linalg.lstsq(P, alpha, rcond=None)
    return TiltEstimate(float(math.hypot(ac, as_)), float(math.degrees(math.atan2(as_, ac)) % 360.0),
                        float(ac), float(as_))


def remove_axis_tilt(az_deg, x_mdeg, y_mdeg, tilt: TiltEstimate):
    """Subtract ``a cos(e + phi)`` from x tilts and ``a sin(e + phi)`` from y tilts (Fig. 13.6);
    ``x_mdeg``, ``y_mdeg`` shaped ``(n,)`` or ``(n, k)``."""
    arg = np.radians(np.asarray(az_deg, dtype=float)) + math.radians(tilt.phase_deg)
    hx = tilt.amplitude_mdeg * np.cos(arg)
    hy = tilt.amplitude_mdeg * np.sin(arg)
    x = np.asarray(x_mdeg, dtype=float)
    y = np.asarray(y_mdeg, dtype=float)
    if x.ndim == 2:
        hx, hy = hx[:, None], hy[:, None]
    return x - hx, y - hy


# --------------------------------------------------------------------------------------------
# smoothing and table creation
# --------------------------------------------------------------------------------------------

def smooth_periodic(values, step_deg: float, cutoff_cycles_per_deg: float, order: int = 2):
    """Zero-phase Butterworth low-pass (``scipy.signal.filtfilt``) of periodic data on a uniform
    azimuth grid (Fig. 13.5); ``values`` shaped ``(n,)`` or ``(n, k)`` over one revolution.

    The data are extended periodically (three revolutions) so the filter has no edge transient
    at 0/360 deg; ``cutoff_cycles_per_deg <= 0`` returns the data unfiltered.
    """
    v = np.asarray(values, dtype=float)
    if cutoff_cycles_per_deg <= 0:
        return v.copy()
    nyq = 0.5 / step_deg
    wn = cutoff_cycles_per_deg / nyq
    if not 0 < wn < 1:
        raise ValueError(f"cut-off {cutoff_cycles_per_deg} cycles/deg must be below the grid "
                         f"Nyquist {nyq:g} cycles/deg")
    b, a = butter(order, wn)
    n = v.shape[0]
    ext = np.concatenate([v, v, v], axis=0)
    return filtfilt(b, a, ext, axis=0)[n:2 * n]


@dataclass
class TableBuild:
    """Result of :func:`build_table`: the table, the tilt estimate and the processed data."""

    table: TlcTable
    tilt: TiltEstimate
    grid_az_deg: np.ndarray
    x_smoothed_mdeg: np.ndarray      # (m, 4) smoothed, tilt included
    y_smoothed_mdeg: np.ndarray
    x_detilted_mdeg: np.ndarray      # (m, 4) after tilt removal
    y_detilted_mdeg: np.ndarray
    #: the revolution means of X, Y, Z taken out of the table (mdeg): inclinometer zero
    #: offsets and the alidade's constant lean, the pointing model's (audit helper-87)
    removed_mean_mdeg: tuple = (0.0, 0.0, 0.0)
    #: predicted 1-sigma noise of the table's X and Y (mdeg): the inclinometer noise (from
    #: the residual of the smoothing) over the samples each table value averages
    sigma_mdeg: tuple = (math.nan, math.nan)
    #: the samples behind a table value in the worst-covered 10-deg sector
    samples_per_value_min: float = math.nan
    #: what makes the table doubtful (also in the table's comments, as ``WARNING: ...``)
    warnings: list = field(default_factory=list)


#: a slew record's azimuth may step back by this much (servo jitter, deg)
RECORDING_JITTER_DEG = 0.02


#: the fewest samples a table value must average for the inclinometer noise to average out
#: (fewer: a warning, :func:`build_table`)
MIN_SAMPLES_PER_VALUE = 4.0
#: a table whose predicted noise is above this share of its own rms is warned about
MAX_NOISE_TO_SIGNAL = 0.5
#: a constant taken out of X, Y or Z above this (mdeg) is warned about (an offset to fix in
#: the inclinometers or to put into the pointing model)
MAX_REMOVED_MEAN_MDEG = 5.0
#: the sector over which the coverage of a recording is judged (deg)
_COVERAGE_SECTOR_DEG = 10.0


def _check_recording(az, x, y) -> str | None:
    if az.ndim != 1 or x.shape != (len(az), 4) or y.shape != (len(az), 4):
        return (f"recording must have az_deg (n,) and x_mdeg, y_mdeg (n, 4) "
                f"(got {az.shape}, {x.shape}, {y.shape})")
    # (one sample per MAX_RECORDING_GAP_DEG over a revolution at least: fewer fail that check)
    need = int(math.ceil((360.0 - MAX_RECORDING_GAP_DEG) / MAX_RECORDING_GAP_DEG)) + 1
    if len(az) < need:
        return (f"recording too short: {len(az)} samples (need >= {need} over 360 deg, one "
                f"every {MAX_RECORDING_GAP_DEG:g} deg at least)")
    for name, v in (("az_deg", az), ("x_mdeg", x), ("y_mdeg", y)):
        if not np.all(np.isfinite(v)):
            return f"recording {name} contains NaN or infinite values"
    d = np.diff(az)
    a = az * np.sign(az[-1] - az[0])
    if not a[-1] > a[0] or np.max(np.maximum.accumulate(a) - a) > RECORDING_JITTER_DEG:
        # one slew: samples that repeat (a coarse encoder) or step back by the servo jitter
        # are taken (the grid bins them); a slew that turns back is not (a strictly monotonic
        # azimuth refused a valid 10-Hz slew with 3 mdeg of jitter: audit, helper-57)
        return ("recording azimuth must be one slew in one direction (backing up by at most "
                f"{RECORDING_JITTER_DEG:g} deg, the servo jitter)")
    span = abs(az[-1] - az[0])
    if span < 360.0 - MAX_RECORDING_GAP_DEG:
        return (f"recording spans {span:.2f} deg of azimuth; a table needs a full revolution "
                f"(>= {360.0 - MAX_RECORDING_GAP_DEG:g} deg)")
    gap = float(np.max(np.abs(d)))
    if gap > MAX_RECORDING_GAP_DEG:
        # a recording pause, or /inclinometers messages lost: the grid would bridge the hole
        # with a straight line, and the tilt fit of the whole table would go wrong with it
        i = int(np.argmax(np.abs(d)))
        return (f"recording has a hole of {gap:.3g} deg of azimuth ({az[i]:g} -> {az[i + 1]:g} "
                f"deg; at most {MAX_RECORDING_GAP_DEG:g} deg between samples)")
    return None


#: the most a slew's start or stop may back up (deg) to be trimmed off instead of refused
TRIM_MAX_DEG = 1.0


def _prepare_slew(az, x, y):
    """``(az, x, y, notes)``: an azimuth reported modulo 360 unwrapped (a slew of one
    revolution from such an encoder wrapped once and was refused as "not one slew"), and the
    back-up of the slew's start and stop (the servo settling, up to :data:`TRIM_MAX_DEG`)
    trimmed off (a 47-mdeg overshoot at the stop refused 365 deg of good data: audit
    helper-87).  What was done is said in ``notes``."""
    notes = []
    if len(az) > 1 and np.all(np.isfinite(az)) and np.max(np.abs(np.diff(az))) > 180.0:
        az = np.unwrap(az, period=360.0)
        notes.append("azimuth unwrapped (reported modulo 360)")
    if len(az) < 2 or not np.all(np.isfinite(az)) or az[-1] == az[0]:
        return az, x, y, notes
    a = az * np.sign(az[-1] - az[0])
    i1 = int(np.argmax(a))
    if i1 < len(a) - 1 and a[i1] - a[-1] <= TRIM_MAX_DEG:
        notes.append(f"{len(a) - 1 - i1} samples after the slew's end trimmed (backing up "
                     f"{a[i1] - a[-1]:.3g} deg)")
        az, x, y, a = az[:i1 + 1], x[:i1 + 1], y[:i1 + 1], a[:i1 + 1]
    i0 = int(np.argmin(a))
    if i0 > 0 and a[0] - a[i0] <= TRIM_MAX_DEG:
        notes.append(f"{i0} samples before the slew's start trimmed (backing up "
                     f"{a[0] - a[i0]:.3g} deg)")
        az, x, y = az[i0:], x[i0:], y[i0:]
    return az, x, y, notes


def _to_grid(wrapped_az, x, y, step_deg: float):
    """Samples -> uniform periodic grid: bin means (all samples count, so oversampling lowers
    the noise instead of aliasing it), empty bins filled by periodic linear interpolation."""
    m = int(round(360.0 / step_deg))
    grid = np.arange(m) * (360.0 / m)
    idx = np.rint(wrapped_az / (360.0 / m)).astype(int) % m
    counts = np.bincount(idx, minlength=m)
    full = counts > 0
    out = []
    for v in (x, y):
        g = np.empty((m, v.shape[1]))
        for k in range(v.shape[1]):
            mean = np.bincount(idx, weights=v[:, k], minlength=m)[full] / counts[full]
            g[:, k] = np.interp(grid, grid[full], mean, period=360.0)
        out.append(g)
    return grid, out[0], out[1]


def build_table(az_deg, x_mdeg, y_mdeg, cutoff_cycles_per_deg: float = DEFAULT_CUTOFF_CYCLES_PER_DEG,
                table_step_deg: float = 0.25, filter_order: int = 2,
                source: str = "") -> TableBuild:
    """TLC table from a constant-rate slew record (module docstring, steps 1-3).

    ``az_deg`` (n,) azimuth encoder, ``x_mdeg``, ``y_mdeg`` (n, 4) inclinometer tilts.  One
    revolution is used, from the lowest azimuth of the record up (the first in time of an
    ascending slew, the last of a descending one); an azimuth reported modulo 360 is
    unwrapped and the settling of the slew's start and stop trimmed (:func:`_prepare_slew`).
    The revolution means of X, Y, Z are removed and the table's noise predicted
    (:func:`_table_quality`); what makes it doubtful is in ``warnings``.  ValueError with the
    reason for a bad record.
    """
    az = np.asarray(az_deg, dtype=float).ravel()
    x = np.asarray(x_mdeg, dtype=float)
    y = np.asarray(y_mdeg, dtype=float)
    notes = []
    if x.shape == (len(az), 4) and y.shape == (len(az), 4):
        az, x, y, notes = _prepare_slew(az, x, y)
    reason = _check_recording(az, x, y)
    if reason:
        raise ValueError(reason)
    if not (0 < table_step_deg <= MAX_TABLE_GAP_DEG):
        raise ValueError(f"table_step_deg must be in (0, {MAX_TABLE_GAP_DEG:g}] "
                         f"(got {table_step_deg})")
    # (<= 0: unfiltered; the bound rounded as documented, 0.00833, is taken: it was refused
    # with a message giving the same 0.00833 as the bound, audit helper-61)
    if 0 < cutoff_cycles_per_deg < MIN_CUTOFF_CYCLES_PER_DEG * (1.0 - 1e-3):
        raise ValueError(f"cut-off {cutoff_cycles_per_deg:g} cycles/deg is below 3 cycles per "
                         f"revolution (3/360 = {MIN_CUTOFF_CYCLES_PER_DEG:.6f} cycles/deg): it "
                         "would filter out the axis tilt (1 cycle per revolution)")
    # one revolution, ascending in azimuth
    if az[-1] < az[0]:
        az, x, y = az[::-1], x[::-1], y[::-1]
    x, y, closure_notes, closure_warnings = _remove_drift(az, x, y)
    notes += closure_notes
    keep = az < az[0] + 360.0
    az, x, y = az[keep], x[keep], y[keep]
    grid, gx, gy = _to_grid(np.mod(az, 360.0), x, y, GRID_STEP_DEG)
    sx = smooth_periodic(gx, GRID_STEP_DEG, cutoff_cycles_per_deg, filter_order)
    sy = smooth_periodic(gy, GRID_STEP_DEG, cutoff_cycles_per_deg, filter_order)
    tilt = estimate_axis_tilt(grid, sx[:, 0], sy[:, 0])
    dx, dy = remove_axis_tilt(grid, sx, sy, tilt)
    X = dy[:, 1]                                   # eq 13.10
    Y = 0.5 * (dx[:, 0] + dx[:, 1])                # eq 13.11
    Z = H_OVER_L * (dx[:, 2] - dx[:, 3])           # eq 13.14
    # the revolution means: like the once-per-revolution axis tilt, a constant is no
    # azimuth-repeatable track effect but an inclinometer zero offset or the alidade's lean,
    # the pointing model's (audit helper-87: a 25-mdeg offset of inclinometer 2 y became a
    # permanent -25-mdeg EL correction); the simulated truth (core.track) is zero-mean
    means = tuple(float(np.mean(v)) for v in (X, Y, Z))
    X, Y, Z = X - means[0], Y - means[1], Z - means[2]
    sigma, n_min, warnings = _table_quality(np.mod(az, 360.0), x, y, grid, sx, sy, X, Y,
                                            cutoff_cycles_per_deg, filter_order)
    warnings = closure_warnings + warnings
    for name, m in zip("XYZ", means):
        if abs(m) > MAX_REMOVED_MEAN_MDEG:
            warnings.append(f"a constant {name} of {m:.3g} mdeg was taken out (an inclinometer "
                            "zero offset or a lean of the alidade): zero the inclinometers, or "
                            "put it into the pointing model")
    taz = np.arange(0.0, 360.0, table_step_deg)
    tab = TlcTable(taz, *(np.interp(taz, grid, v, period=360.0) for v in (X, Y, Z)),
                   comments=[f"built from {source or 'slew record'}: {len(az)} samples, "
                             f"zero-phase Butterworth order {filter_order}, cut-off "
                             f"{cutoff_cycles_per_deg:g} cycles/deg (filtfilt)",
                             f"azimuth axis tilt removed (eq 13.9): a = "
                             f"{tilt.amplitude_mdeg:.4f} mdeg, phi = {tilt.phase_deg:.3f} deg",
                             f"revolution means removed: X {means[0]:.4f}, Y {means[1]:.4f}, "
                             f"Z {means[2]:.4f} mdeg",
                             f"predicted noise: X {'at least ' if n_min < MIN_SAMPLES_PER_VALUE else ''}"
                             f"{sigma[0]:.3g}, Y {sigma[1]:.3g} mdeg "
                             f"(1 sigma; {n_min:.3g} samples per table value in the "
                             f"worst-covered {_COVERAGE_SECTOR_DEG:g} deg)"]
                   + [f"recording: {n}" for n in notes]
                   + [f"WARNING: {w}" for w in warnings],
                   source=source)
    return TableBuild(tab, tilt, grid, sx, sy, dx, dy, means, sigma, n_min, warnings)


#: the overlap of a recording with itself (deg beyond one revolution) that gives a closure
CLOSURE_MIN_DEG = 2.0
#: a closure (drift over the revolution) above this is warned about (mdeg)
MAX_CLOSURE_MDEG = 0.5


def _remove_drift(az, x, y):
    """``(x, y, notes, warnings)``: an ascending recording that overlaps itself by at least
    :data:`CLOSURE_MIN_DEG` shows the inclinometers' drift over the slew (the same azimuths a
    revolution apart: the track and the axis tilt repeat, the zero drift of two hours does
    not).  Each channel's closure, significant at 3 sigma of its noise, is taken out as a drift
    linear in azimuth (in time, at the slew's constant rate) from the start; a 1-mdeg drift
    had biased the tilt fit and put 1.2 mdeg into X, the book's whole TLC-on residual (audit
    helper-87).  Said in ``notes``; above :data:`MAX_CLOSURE_MDEG`, a warning."""
    end = az[0] + 360.0
    over = az >= end
    span = float(az[-1] - end) if np.any(over) else 0.0
    if span < CLOSURE_MIN_DEG or np.count_nonzero(over) < 20:
        return x, y, ["no closure check (the recording does not overlap itself by "
                      f"{CLOSURE_MIN_DEG:g} deg)"], []
    first = az <= az[0] + span
    d = []
    for v in (x, y):
        for k in range(4):
            # each overlap sample against the first revolution at its azimuth: the track
            # cancels, the noise of the two stays (the closure's sigma from its spread)
            diff = v[over, k] - np.interp(az[over] - 360.0, az[first], v[first, k])
            c = float(np.mean(diff))
            sig = float(np.std(diff)) / math.sqrt(len(diff))
            d.append(c if abs(c) > 3.0 * sig else 0.0)
    d = np.array(d)
    ramp = ((az - az[0]) / 360.0)[:, None]
    x = x - ramp * d[None, :4]
    y = y - ramp * d[None, 4:]
    worst = float(np.max(np.abs(d)))
    notes = [f"closure over {span:.3g} deg of overlap: x {np.round(d[:4], 3).tolist()}, y "
             f"{np.round(d[4:], 3).tolist()} mdeg, removed as a drift linear in time"]
    warnings = [f"the inclinometers drifted by up to {worst:.3g} mdeg over the revolution (the "
                "closure; removed as a linear drift, but check the sensors' temperature)"] \
        if worst > MAX_CLOSURE_MDEG else []
    return x, y, notes, warnings


def _table_quality(wrapped_az, x, y, grid, sx, sy, X, Y, cutoff: float, order: int):
    """``((sigma_X, sigma_Y), samples_per_value_min, warnings)`` of a table build.

    A table value averages the samples under the smoothing's impulse response ``h`` (on the
    grid): ``n = rho step / sum(h^2)`` of them at ``rho`` samples per degree, and its noise
    is the inclinometer noise ``sigma_raw / sqrt(n)``.  ``rho`` is taken in the worst-covered
    10-deg sector; ``sigma_raw`` is the rms residual of the samples about the smoothed curve
    (corrected for the part of the noise the curve follows).  A sparse recording (a sample
    every 1.9 deg: one per smoothing width) has no averaging, and its table carried the raw
    noise, twice the track's own X (audit helper-87) without a word: warned about, as is a
    table whose noise is above half of its own rms.  For so sparse a recording the figure is
    a lower bound (the interpolated empty bins are not independent, the smoothing follows the
    noise: 1.4 predicted for 3.0 mdeg at a sample every 1.9 deg, review helper-88)."""
    step = float(grid[1] - grid[0])
    m = len(grid)
    imp = np.zeros(m)
    imp[0] = 1.0
    energy = float(np.sum(smooth_periodic(imp, step, cutoff, order) ** 2))
    counts = np.histogram(wrapped_az, bins=int(round(360.0 / _COVERAGE_SECTOR_DEG)),
                          range=(0.0, 360.0))[0]
    rho_min = counts.min() / _COVERAGE_SECTOR_DEG
    n_min = rho_min * step / energy
    n_mean = len(wrapped_az) / 360.0 * step / energy
    follow = max(1.0 - 1.0 / n_mean, 0.25) if n_mean > 0 else 0.25

    def raw_sigma(v, s):
        r = v - np.interp(wrapped_az, grid, s, period=360.0)
        return float(np.std(r)) / math.sqrt(follow)
    s_x = [raw_sigma(x[:, k], sx[:, k]) for k in (0, 1)]
    s_y2 = raw_sigma(y[:, 1], sy[:, 1])
    scale = 1.0 / math.sqrt(n_min) if n_min > 0 else math.inf
    sigma = (s_y2 * scale, 0.5 * math.hypot(*s_x) * scale)
    warnings = []
    if n_min < MIN_SAMPLES_PER_VALUE:
        warnings.append(
            f"too few samples for the smoothing: {rho_min:.3g} per degree in the worst-covered "
            f"{_COVERAGE_SECTOR_DEG:g} deg, {n_min:.2g} behind each table value (at least "
            f"{MIN_SAMPLES_PER_VALUE:g} are needed to average the inclinometer noise out): "
            "the table carries the raw noise; record faster or slew slower")
    else:
        for name, sg, v in (("X", sigma[0], X), ("Y", sigma[1], Y)):
            rms = float(np.std(v))
            if sg > MAX_NOISE_TO_SIGNAL * rms:
                warnings.append(f"the table's {name} is mostly noise: {sg:.3g} mdeg predicted "
                                f"noise against {rms:.3g} mdeg rms; record faster, slew slower "
                                "or use a lower cut-off")
    return sigma, float(n_min), warnings


# --------------------------------------------------------------------------------------------
# recordings
# --------------------------------------------------------------------------------------------

def write_recording(path: str, rec: dict) -> None:
    """Write a slew record (``t_s``, ``az_deg``, ``x_mdeg``, ``y_mdeg`` (n, 4)) as CSV or .npz.

    Atomically (:func:`core.files.replace_atomically`): written in place, a Ctrl-C or a full
    disk during `tlc simulate-slew` left half a CSV where the recording had been (audit
    helper-161, L4)."""
    az = np.asarray(rec["az_deg"], dtype=float)
    t = np.asarray(rec.get("t_s", np.arange(len(az))), dtype=float)
    x = np.asarray(rec["x_mdeg"], dtype=float)
    y = np.asarray(rec["y_mdeg"], dtype=float)
    if str(path).endswith(".npz"):
        with replace_atomically(path, binary=True) as f:
            np.savez(f, t_s=t, az_deg=az, x_mdeg=x, y_mdeg=y)
        return
    data = np.column_stack([t, az, x, y])
    with replace_atomically(path) as f:
        f.write("# inclinometer slew recording (Gawronski Ch. 13.2): one row per "
                "antenna_interfaces/Inclinometers message; tilts in mdeg\n")
        f.write(",".join(RECORDING_COLUMNS) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.6f")


def _data_bytes(path: str) -> int:
    """Bytes of ``path`` past its comment lines and a column-header line (0: no such file, an
    empty one, or one with no data rows: safe to write over)."""
    try:
        with open(path, "rb") as f:
            head = f.read(65536)
            size = os.fstat(f.fileno()).st_size
    except OSError:
        return 0
    pos = 0
    header = ",".join(RECORDING_COLUMNS).encode()
    for line in head.splitlines(keepends=True):
        s = line.strip()
        if pos == 0 and s.startswith(b"\xef\xbb\xbf"):      # a UTF-8 BOM (review helper-88)
            s = s[3:].strip()
        if s and not s.startswith(b"#") and s.replace(b" ", b"").replace(b"\t", b"") != header:
            return size - pos
        pos += len(line)
    return 0 if size <= len(head) else size - pos


class RecordingWriter:
    """A slew recording written row by row as the inclinometer messages come (CSV format of
    the module docstring; line-buffered, so each row is on disk as it comes and a recording
    survives a crash of the writer).

    ``RecordingWriter(path)`` refuses, with a ValueError that says why, a path that is a
    directory or another non-regular file (a device, a FIFO), whose directory does not exist,
    or that cannot be opened for writing (permissions, read-only file system), and a file that
    holds data already (anything past the comment and column-header lines: reopened for
    writing, a finished two-hour slew recording was wiped when tlc_lookup restarted with its
    params file, audit helper-87): before anything is recorded.  A write that fails later (disk full, I/O error) closes the file and leaves the
    reason in :attr:`error` (the rows up to there stay on disk).
    """

    def __init__(self, path: str, comment: str = "inclinometer slew recording (Gawronski "
                 "Ch. 13.2): one row per antenna_interfaces/Inclinometers message; mdeg"):
        path = os.fspath(path)
        if not path:
            raise ValueError("no recording file given")
        if os.path.isdir(path):
            raise ValueError(f"record_file {path!r} is a directory")
        if os.path.exists(path) and not os.path.isfile(path):
            raise ValueError(f"record_file {path!r} is not a regular file")
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent):
            raise ValueError(f"record_file {path!r}: directory {parent} does not exist")
        held = _data_bytes(path)
        if held:
            raise ValueError(f"record_file {path!r} exists and holds a recording ({held} "
                             "bytes of data): recording to it would erase it; choose a new "
                             "name, or move the file away")
        try:
            self._f = open(path, "w", newline="", buffering=1)
        except OSError as exc:
            raise ValueError(f"cannot open record_file {path!r}: {exc.strerror or exc}") \
                from None
        self.path = path
        self.rows = 0
        self.bytes = 0                  # written (ASCII: characters are bytes)
        self.error = ""
        self._write(f"# {comment}\n" + ",".join(RECORDING_COLUMNS) + "\n")

    @property
    def open(self) -> bool:
        return self._f is not None

    def is_file(self, path) -> bool:
        """Whether ``path`` names the very file this writer writes (the same device and inode:
        a path of a file renamed or deleted since names another one, or none)."""
        if self._f is None:
            return False
        try:
            a, b = os.fstat(self._f.fileno()), os.stat(path)
        except (OSError, ValueError):
            return False
        return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)

    def _write(self, text: str) -> bool:
        if self._f is None:
            return False
        try:
            self._f.write(text)
            self.bytes += len(text)
        except (OSError, ValueError) as exc:      # ValueError: the file was closed under us
            self.error = (f"recording to {self.path} failed after {self.rows} rows: "
                          f"{getattr(exc, 'strerror', None) or exc}")
            self.close()
            return False
        return True

    @property
    def too_big_to_build(self) -> bool:
        """Past :data:`MAX_RECORDING_FILE_BYTES`: :func:`read_recording` will refuse it (the
        book's 2-h slew passes it at about 42 Hz: audit helper-87)."""
        return self.bytes > MAX_RECORDING_FILE_BYTES

    def write_row(self, t_s: float, az_deg: float, x_mdeg, y_mdeg) -> bool:
        """Append one sample (t_s, az_deg, x1..x4, y1..y4); False if not written."""
        ok = self._write(",".join(f"{v:.6f}" for v in (t_s, az_deg, *x_mdeg, *y_mdeg)) + "\n")
        self.rows += ok
        return ok

    def close(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            try:
                f.close()
            except OSError as exc:
                self.error = self.error or f"closing {self.path} failed: {exc.strerror or exc}"


def read_recording(path: str) -> dict:
    """Read a recording (CSV or .npz, format in the module docstring); ValueError if bad."""
    if not os.fspath(path):
        raise ValueError("no recording file given")
    _check_file_size(path, MAX_RECORDING_FILE_BYTES, "recording")
    if str(path).endswith(".npz"):
        if not zipfile.is_zipfile(path):     # (np.load called other bytes "pickled data")
            raise ValueError(f"cannot read {path}: not an .npz archive, or a truncated one "
                             "(numpy savez: a zip of arrays az_deg, x_mdeg, y_mdeg)")
        _check_npz_unpacked(path, MAX_RECORDING_UNPACKED_BYTES)
        try:
            with np.load(path, allow_pickle=False) as d:
                missing = [k for k in ("az_deg", "x_mdeg", "y_mdeg") if k not in d]
                if missing:
                    raise ValueError(f"{path}: missing array(s) {missing}")
                rec = {k: np.asarray(d[k], dtype=float) for k in d.files}
        except (OSError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"cannot read {path}: {exc}") from None
        return rec
    rows = _read_csv(path, RECORDING_COLUMNS)
    return {"t_s": rows["t_s"], "az_deg": rows["az_deg"],
            "x_mdeg": np.column_stack([rows[f"x{i}_mdeg"] for i in range(1, 5)]),
            "y_mdeg": np.column_stack([rows[f"y{i}_mdeg"] for i in range(1, 5)])}


def build_table_from_recording(path: str, **kwargs) -> TlcTable:
    """``tlc build RECORDING``: read a recording and build its TLC table (:func:`build_table`)."""
    rec = read_recording(path)
    try:
        return build_table(rec["az_deg"], rec["x_mdeg"], rec["y_mdeg"],
                           source=os.path.basename(str(path)), **kwargs).table
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
