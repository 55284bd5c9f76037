"""Command trajectories (position commands with analytic rates and accelerations).

Every profile has ``sample(t_s) -> TrajectorySample``.  Profiles used in the book:

* step commands for settling time / overshoot (Ch. 6.1, Fig. 6.1; small 0.01-0.02 deg,
  large 10 deg, Ch. 11.1.1),
* constant-rate (ramp) commands for the steady-state error in velocity offsets (Fig. 6.2),
* sine commands for tracking,
* target acquisition and tracking (Fig. 11.7: antenna at 10 deg, target at 24 deg moving
  slowly),
* predicts tables (time-tagged az/el pointing predicts), interpolated with a cubic spline.

Step commands report zero rate (the ideal derivative is an impulse); the command
preprocessor (eq 11.2) computes its own finite-difference rate.
"""

from __future__ import annotations

import csv
import math
import re
import os
from dataclasses import dataclass, asdict
from typing import Iterable, Sequence

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = [
    "TrajectorySample",
    "Profile",
    "Fixed",
    "Step",
    "Ramp",
    "Sine",
    "AcquireAndTrack",
    "PredictsTable",
    "make_profile",
    "PROFILE_NAMES",
]

#: Accepted ranges of predicts (deg).  Elevation slightly below the horizon / beyond zenith.
AZ_RANGE_DEG = (-360.0, 360.0)
EL_RANGE_DEG = (-5.0, 95.0)


@dataclass(slots=True)
class TrajectorySample:
    """A command sample. ``out_of_coverage`` is True when a table was clamped at its ends."""
    az_deg: float
    el_deg: float
    az_rate_deg_s: float = 0.0
    el_rate_deg_s: float = 0.0
    az_accel_deg_s2: float = 0.0
    el_accel_deg_s2: float = 0.0
    out_of_coverage: bool = False

    def as_dict(self) -> dict:
        return asdict(self)


def _num(name: str, x, positive: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number (got {x!r})")
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite (got {x!r})")
    if positive and x <= 0:
        raise ValueError(f"{name} must be > 0 (got {x!r})")
    return x


def _is_float(text: str) -> bool:
    try:
        _plain_float(text)
    except ValueError:
        return False
    return True


_PLAIN_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?"
                           r"|[+-]?(nan|inf|infinity)", re.IGNORECASE)


def _plain_float(text: str) -> float:
    """``float(text)`` of a plain decimal number only (NaN and inf too: refused later with
    their row): Python's float() also read '1_0.5' as 10.5 and Arabic-Indic digits."""
    if not _PLAIN_NUMBER.fullmatch(text):
        raise ValueError(f"not a plain number: {text!r}")
    return float(text)


class Profile:
    """Base class: ``sample(t_s)`` returns a :class:`TrajectorySample`."""

    name = "profile"

    def sample(self, t_s: float) -> TrajectorySample:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, t_s: float) -> TrajectorySample:
        return self.sample(t_s)


class Continued(Profile):
    """``profile`` from ``offset_s`` of its own time on: ``sample(t)`` is
    ``profile.sample(t + offset_s)``. trajectory_predict re-bases a running test profile or
    predicts table to the instant a parameter change that goes on with it is taken (a new
    start there, so that the acquisition and the Sun checks run from now). Other attributes
    are the profile's own."""

    def __init__(self, profile: Profile, offset_s: float):
        self.profile, self.offset_s = profile, float(offset_s)
        self.name = getattr(profile, "name", "profile")

    def sample(self, t_s: float) -> TrajectorySample:
        return self.profile.sample(t_s + self.offset_s)

    def target_sample(self, t_s: float) -> TrajectorySample:
        f = getattr(self.profile, "target_sample", self.profile.sample)
        return f(t_s + self.offset_s)

    def __getattr__(self, name):
        if name in ("profile", "offset_s"):     # (not set yet: copy, pickle)
            raise AttributeError(name)
        return getattr(self.profile, name)


class Fixed(Profile):
    """Constant command (hold a position)."""

    name = "fixed"

    def __init__(self, az_deg: float = 0.0, el_deg: float = 45.0):
        self.az_deg = _num("az_deg", az_deg)
        self.el_deg = _num("el_deg", el_deg)

    def sample(self, t_s: float) -> TrajectorySample:
        return TrajectorySample(self.az_deg, self.el_deg)


class Step(Profile):
    """Step of ``az_amplitude_deg`` / ``el_amplitude_deg`` at ``t0_s`` from the base position
    (Fig. 6.1: settling time and overshoot of a small step; Fig. 11.6: 10 deg large step)."""

    name = "step"

    def __init__(self, t0_s: float = 0.0, az_amplitude_deg: float = 0.0,
                 el_amplitude_deg: float = 0.0, az_base_deg: float = 0.0,
                 el_base_deg: float = 45.0):
        self.t0_s = _num("t0_s", t0_s)
        self.az_amplitude_deg = _num("az_amplitude_deg", az_amplitude_deg)
        self.el_amplitude_deg = _num("el_amplitude_deg", el_amplitude_deg)
        self.az_base_deg = _num("az_base_deg", az_base_deg)
        self.el_base_deg = _num("el_base_deg", el_base_deg)

    def sample(self, t_s: float) -> TrajectorySample:
        if t_s >= self.t0_s:
            return TrajectorySample(self.az_base_deg + self.az_amplitude_deg,
                                    self.el_base_deg + self.el_amplitude_deg)
        return TrajectorySample(self.az_base_deg, self.el_base_deg)


class Ramp(Profile):
    """Constant-rate command starting at ``t0_s`` from the base position (Fig. 6.2)."""

    name = "ramp"

    def __init__(self, az_rate_deg_s: float = 0.0, el_rate_deg_s: float = 0.0,
                 t0_s: float = 0.0, az_base_deg: float = 0.0, el_base_deg: float = 45.0):
        self.az_rate_deg_s = _num("az_rate_deg_s", az_rate_deg_s)
        self.el_rate_deg_s = _num("el_rate_deg_s", el_rate_deg_s)
        self.t0_s = _num("t0_s", t0_s)
        self.az_base_deg = _num("az_base_deg", az_base_deg)
        self.el_base_deg = _num("el_base_deg", el_base_deg)

    def sample(self, t_s: float) -> TrajectorySample:
        if t_s < self.t0_s:
            return TrajectorySample(self.az_base_deg, self.el_base_deg)
        dt = t_s - self.t0_s
        return TrajectorySample(self.az_base_deg + self.az_rate_deg_s * dt,
                                self.el_base_deg + self.el_rate_deg_s * dt,
                                self.az_rate_deg_s, self.el_rate_deg_s)


class Sine(Profile):
    """``base + amplitude*sin(2*pi*(t - t0)/period)`` on each axis, analytic derivatives."""

    name = "sine"

    def __init__(self, az_amplitude_deg: float = 0.0, el_amplitude_deg: float = 0.0,
                 period_s: float = 60.0, az_base_deg: float = 0.0, el_base_deg: float = 45.0,
                 t0_s: float = 0.0):
        self.az_amplitude_deg = _num("az_amplitude_deg", az_amplitude_deg)
        self.el_amplitude_deg = _num("el_amplitude_deg", el_amplitude_deg)
        self.period_s = _num("period_s", period_s, positive=True)
        self.az_base_deg = _num("az_base_deg", az_base_deg)
        self.el_base_deg = _num("el_base_deg", el_base_deg)
        self.t0_s = _num("t0_s", t0_s)
        self._w = 2.0 * math.pi / self.period_s

    def sample(self, t_s: float) -> TrajectorySample:
        w = self._w
        ph = w * (t_s - self.t0_s)
        s, c = math.sin(ph), math.cos(ph)
        aa, ae = self.az_amplitude_deg, self.el_amplitude_deg
        return TrajectorySample(self.az_base_deg + aa * s, self.el_base_deg + ae * s,
                                aa * w * c, ae * w * c, -aa * w * w * s, -ae * w * w * s)


class AcquireAndTrack(Profile):
    """Target acquisition and tracking, Fig. 11.7.

    Before ``t0_s`` the command holds the antenna's initial position (book: az 10 deg);
    at ``t0_s`` it jumps to the target (book: 24 deg), which then moves slowly at a
    constant rate (default 0.005 deg/s, i.e. < 1 deg over the 160 s of Fig. 11.7).
    The jump is meant to be shaped by the command preprocessor (Ch. 11.1.1).
    """

    name = "acquire_track"

    def __init__(self, az_start_deg: float = 10.0, az_target_deg: float = 24.0,
                 az_target_rate_deg_s: float = 0.005, el_start_deg: float = 45.0,
                 el_target_deg: float = 45.0, el_target_rate_deg_s: float = 0.0,
                 t0_s: float = 0.0):
        self.az_start_deg = _num("az_start_deg", az_start_deg)
        self.az_target_deg = _num("az_target_deg", az_target_deg)
        self.az_target_rate_deg_s = _num("az_target_rate_deg_s", az_target_rate_deg_s)
        self.el_start_deg = _num("el_start_deg", el_start_deg)
        self.el_target_deg = _num("el_target_deg", el_target_deg)
        self.el_target_rate_deg_s = _num("el_target_rate_deg_s", el_target_rate_deg_s)
        self.t0_s = _num("t0_s", t0_s)

    def sample(self, t_s: float) -> TrajectorySample:
        if t_s < self.t0_s:
            return TrajectorySample(self.az_start_deg, self.el_start_deg)
        dt = t_s - self.t0_s
        return TrajectorySample(self.az_target_deg + self.az_target_rate_deg_s * dt,
                                self.el_target_deg + self.el_target_rate_deg_s * dt,
                                self.az_target_rate_deg_s, self.el_target_rate_deg_s)


#: times are read to a microsecond: a 1-kHz table's steps came out as 0.000999999 s and were
#: refused as "0.001 s apart (less than 0.001 s)" (audit helper-144 R6)
ROW_TIME_TOL_S = 1e-6


def _chord_rate_inconsistent(i: int, rates: tuple[np.ndarray, ...]) -> bool:
    """Whether the rate across the short step ``i`` (rows i, i+1) differs from its
    neighbours' (the mean of both, or the one an end step has) by more than a fifth of the
    larger of them and 1 mdeg/s; ``rates``: per axis, the rate of every step (deg/s)."""
    nb = [j for j in (i - 1, i + 1) if 0 <= j < len(rates[0])]
    if not nb:
        return False
    for r in rates:
        ref = float(np.mean([r[j] for j in nb]))
        if abs(r[i] - ref) > 0.2 * max(abs(r[j]) for j in nb) + 1e-3:
            return True
    return False


def _off_path_step(i: int, t_s: np.ndarray, axes: tuple[np.ndarray, ...]) -> bool:
    """Whether the rate across the short step ``i`` (rows i, i+1 of the times ``t_s``) is off
    the path of its neighbours: it differs from the rate of the cubic through rows i-2, i-1,
    i+2, i+3 (those there are) at the step's middle by more than a fifth of that cubic's
    largest rate over rows i-1..i+2, plus the change of that rate over them, plus 1 mdeg/s.
    The rate was compared with the mean of the neighbouring steps' rates to 20 %: near the
    culmination of a high pass the az rate changes more than that in one 10-s step (and
    peaks between them), and an exact culmination row was refused (audit helper-144 R3);
    on a straight path the cubic's rate is the path's, and the seam row 1 mdeg off over 2 ms
    (0.5 deg/s off) is refused. ``axes``: the unwrapped az and the el of every row (deg)."""
    far = [j for j in (i - 2, i - 1, i + 2, i + 3) if 0 <= j < len(t_s)]
    if len(far) < 2:
        return False
    tc = 0.5 * (t_s[i] + t_s[i + 1])
    scale = max(float(np.ptp(t_s[far])), 1e-9)             # (centred, scaled: conditioned)
    x = (t_s[far] - tc) / scale
    lo, hi = t_s[max(i - 1, 0)], t_s[min(i + 2, len(t_s) - 1)]
    xs = (np.linspace(lo, hi, 9) - tc) / scale
    for y in axes:
        c = np.polyder(np.polyfit(x, y[far] - y[i], len(far) - 1)) / scale
        ref, rates = float(np.polyval(c, 0.0)), np.polyval(c, xs)
        chord = float(y[i + 1] - y[i]) / float(t_s[i + 1] - t_s[i])
        tol = 0.2 * float(np.max(np.abs(rates))) + float(np.ptp(rates)) + 1e-3
        if abs(chord - ref) > tol:
            return True
    return False


def check_row_spacing(d_s: np.ndarray, az_deg: np.ndarray, el_deg: np.ndarray, source: str,
                      rn, min_step_s: float = 1e-3, min_fraction: float = 0.1) -> None:
    """ValueError with the reason when a table's rows are too close: a step ``d_s`` (the
    time differences, increasing times) under ``min_step_s`` (no rate can be taken; to
    :data:`ROW_TIME_TOL_S`), or under ``min_fraction`` of the median step with a rate off
    the path of its neighbours (a duplicated row: the spline rings between them;
    :func:`_chord_rate_inconsistent`, :func:`_off_path_step`: either on the path is
    enough). ``az_deg`` unwrapped; ``rn(i)`` names row ``i``. One check
    for the ``predicts`` table and ``dsn_predicts`` (the DSN source took rows 2 ms apart
    that the table refused: audit helper-134)."""
    bad = np.flatnonzero(d_s < min_step_s - ROW_TIME_TOL_S)
    if bad.size:
        i = bad[0]
        raise ValueError(f"{source}: {rn(i)} and {rn(i + 1)} are {d_s[i]:.3g} s apart (less "
                         f"than {min_step_s:g} s: no rate can be taken between them)")
    med = float(np.median(d_s))
    short = np.flatnonzero(d_s < min_fraction * med)
    if not short.size:
        return
    t = np.concatenate([[0.0], np.cumsum(d_s)])
    axes = (np.asarray(az_deg, dtype=float), np.asarray(el_deg, dtype=float))
    rates = tuple(np.diff(y) / d_s for y in axes)
    for i in short:
        # (either test on the path: an end step's AOS row is judged by its one neighbour's
        # rate, a culmination row by the cubic's)
        if _chord_rate_inconsistent(i, rates) and _off_path_step(i, t, axes):
            raise ValueError(f"{source}: {rn(i)} and {rn(i + 1)} are {d_s[i]:.3g} s apart "
                             f"(less than {min_fraction:g} x the median step "
                             f"{med:g} s) with a rate off the path of their neighbours: a "
                             "duplicated row? (the spline rings between them)")


class PredictsTable(Profile):
    """Time-tagged az/el predicts interpolated with a cubic spline (scipy ``CubicSpline``).

    Rates and accelerations are the analytic first and second derivatives of the spline.
    Outside ``[t_start_s, t_end_s]`` the command is clamped to the end point with zero
    rate/acceleration and ``out_of_coverage = True``.

    Use :meth:`from_csv` for files with columns ``time_s, az_deg, el_deg`` (optional header
    line, blank lines and whole-line ``#`` comments ignored).  The times are seconds from the
    profile start: a table that starts more than :attr:`MAX_START_S` from 0 (Unix time, say)
    is refused, as the node would hold its first row out of coverage for good.

    The azimuths are unwrapped (consecutive rows less than 180 deg apart: a table crossing
    north, 359 -> 0, is not a 359-deg swing through the south), and a table is refused with
    the reason when its rows are closer than :attr:`MIN_STEP_S` (1e-9 s apart the spline's
    rates reached 7e19 deg/s) or a gap exceeds 2.5 times the median step (the spline bends
    through a gap: el 45 -> 10 over 600 s overshot to 49.6), as ``dsn_predicts`` does.
    """

    name = "predicts"
    MIN_ROWS = 4
    MIN_STEP_S = 1e-3
    #: a step shorter than this fraction of the median step whose rate is unlike its
    #: neighbours' is a duplicated row (two files joined at a seam: a row 2 ms after another
    #: in a 1-s table, 1 mdeg off, swung the spline 85 mdeg off the path at 6x the rate); a
    #: short end step on the path (an AOS/LOS row off the grid), or an extra row on the path
    #: (a culmination, whose rate is judged against a cubic through its neighbours: audit
    #: helper-144 R3), is not
    MIN_STEP_FRACTION = 0.1
    #: times are seconds: beyond this a table is not one (times of 1e300 overflowed the
    #: spline's slopes, and scipy's reason named no file)
    MAX_ABS_TIME_S = 1e11
    #: the first row's time: below this (a table in Unix seconds, 1.8e9, was loaded and its
    #: first row held, out of coverage, for 57 years; a start days ahead is a table)
    MAX_START_S = 1e8

    def __init__(self, time_s: Sequence[float], az_deg: Sequence[float],
                 el_deg: Sequence[float], source: str = "<arrays>",
                 az_range_deg: tuple[float, float] = AZ_RANGE_DEG,
                 el_range_deg: tuple[float, float] = EL_RANGE_DEG,
                 row_lines: Sequence[int] | None = None):
        # ``row_lines``: the file line of each row (from_csv), named in the errors beside the
        # row number (a file with comments and a header had its rows counted, not its lines)
        def rn(i: int) -> str:
            i = int(i)
            if row_lines is not None and 0 <= i < len(row_lines):
                return f"row {i + 1} (line {row_lines[i]})"
            return f"row {i + 1}"
        t = np.asarray(time_s, dtype=float)
        az = np.asarray(az_deg, dtype=float)
        el = np.asarray(el_deg, dtype=float)
        if not (t.ndim == az.ndim == el.ndim == 1) or not (len(t) == len(az) == len(el)):
            raise ValueError(f"{source}: time_s, az_deg, el_deg must be 1-D and of equal length")
        if len(t) < self.MIN_ROWS:
            raise ValueError(f"{source}: need at least {self.MIN_ROWS} rows for a cubic spline "
                             f"(got {len(t)})")
        for name, arr in (("time_s", t), ("az_deg", az), ("el_deg", el)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f"{source}: {name} is not finite (NaN/inf) at {rn(bad[0])}")
        bad = np.flatnonzero(np.abs(t) > self.MAX_ABS_TIME_S)
        if bad.size:
            raise ValueError(f"{source}: time_s = {float(t[bad[0]]):g} at {rn(bad[0])} is "
                             f"beyond +-{self.MAX_ABS_TIME_S:g} s (seconds from the profile "
                             "start expected)")
        if abs(t[0]) > self.MAX_START_S:
            raise ValueError(f"{source}: the first row's time_s is {float(t[0]):.10g} s; the "
                             "times are seconds from the profile start (Unix time? subtract "
                             f"the start; below {self.MAX_START_S:g} s expected)")
        d = np.diff(t)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = bad[0]
            raise ValueError(f"{source}: time_s must be strictly increasing; {rn(i + 1)} "
                             f"(t = {float(t[i + 1]):g}) follows {rn(i)} "
                             f"(t = {float(t[i]):g})")
        med = float(np.median(d))
        az_u = np.degrees(np.unwrap(np.radians(az)))   # the north crossing (class doc)
        check_row_spacing(d, az_u, el, source, rn, self.MIN_STEP_S,
                          self.MIN_STEP_FRACTION)
        gap = 2.5 * med
        bad = np.flatnonzero(d > gap)
        if bad.size:
            i = bad[0]
            raise ValueError(f"{source}: a gap of {d[i]:g} s after {rn(i)} "
                             f"(t = {float(t[i]):g}), more than 2.5 x the median step "
                             f"{med:g} s: split the table or fill the gap")
        for name, arr, (lo, hi) in (("az_deg", az, az_range_deg), ("el_deg", el, el_range_deg)):
            bad = np.flatnonzero((arr < lo) | (arr > hi))
            if bad.size:
                raise ValueError(f"{source}: {name} = {float(arr[bad[0]]):g} at "
                                 f"{rn(bad[0])} is outside [{lo}, {hi}] deg")
        self._build(source, t, az_u, el)

    def shifted(self, az_offset_deg: float) -> "PredictsTable":
        """The same table moved by ``az_offset_deg`` (a cable-wrap branch, +-360 or +-720 deg:
        not checked against the raw files' azimuth range again, which refused a table put on
        a branch beyond 360 deg of a 540-deg wrap)."""
        new = object.__new__(type(self))
        new._build(self.source, self.time_s, self.az_deg + float(az_offset_deg), self.el_deg)
        return new

    def _build(self, source: str, t: np.ndarray, az: np.ndarray, el: np.ndarray) -> None:
        self.source = source
        self.time_s, self.az_deg, self.el_deg = t, az, el
        self.t_start_s = float(t[0])
        self.t_end_s = float(t[-1])
        try:
            self._spline = CubicSpline(t, np.column_stack([az, el]), axis=0)
        except ValueError as exc:       # scipy's reason names no file
            raise ValueError(f"{source}: no cubic spline through the rows: {exc}") from exc
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._first = TrajectorySample(float(az[0]), float(el[0]), out_of_coverage=True)
        self._last = TrajectorySample(float(az[-1]), float(el[-1]), out_of_coverage=True)

    # -- construction from a file ---------------------------------------------------------
    @classmethod
    def from_csv(cls, path: str | os.PathLike, **kwargs) -> "PredictsTable":
        """Read a CSV predicts file (columns ``time_s, az_deg, el_deg``)."""
        from .files import read_text_lines
        path = os.fspath(path)
        lines = read_text_lines(path, "predicts file")
        row_lines: list[int] = []
        t, az, el = cls.parse_rows(lines, source=path, row_lines=row_lines)
        return cls(t, az, el, source=path, row_lines=row_lines, **kwargs)

    @staticmethod
    def parse_rows(lines: Iterable[str], source: str = "<text>",
                   row_lines: list[int] | None = None
                   ) -> tuple[list[float], list[float], list[float]]:
        """Parse CSV lines into ``(time_s, az_deg, el_deg)`` lists; ValueError on bad rows.
        ``row_lines``, if given, gets each row's line number."""
        t: list[float] = []
        az: list[float] = []
        el: list[float] = []
        seen_data = False
        header_ok = ("time_s", "az_deg", "el_deg")
        for lineno, line in enumerate(lines, start=1):
            # line by line, comments before any CSV parsing: one csv.reader over the file let
            # a quote in a comment ('#site,"DSS-14') join the data rows after it into one
            # record, dropped as the comment (and counted records, not lines)
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            if len(line) > 1000:
                raise ValueError(f"{source}:{lineno}: a line of {len(line)} characters is not a "
                                 "row of time_s, az_deg, el_deg")
            try:
                row = next(csv.reader([line]))
            except csv.Error as exc:
                raise ValueError(f"{source}:{lineno}: {exc}") from None
            fields = [c.strip() for c in row]
            if all(c == "" for c in fields):
                continue
            if len(fields) != 3:
                raise ValueError(f"{source}:{lineno}: expected 3 columns (time_s, az_deg, el_deg), "
                                 f"got {len(fields)}: {','.join(fields)!r}")
            try:
                vals = [_plain_float(c) for c in fields]
            except ValueError:
                if not seen_data and all(not _is_float(c) for c in fields):
                    # optional header, only as the first non-comment line
                    if tuple(c.lower() for c in fields) != header_ok:
                        raise ValueError(f"{source}:{lineno}: header must be "
                                         f"'time_s,az_deg,el_deg' (got {','.join(fields)!r})") from None
                    seen_data = True
                    continue
                raise ValueError(f"{source}:{lineno}: malformed row (non-numeric value; "
                                 f"expected time_s, az_deg, el_deg): {','.join(fields)!r}") from None
            seen_data = True
            if row_lines is not None:
                row_lines.append(lineno)
            t.append(vals[0])
            az.append(vals[1])
            el.append(vals[2])
        return t, az, el

    # -- sampling -------------------------------------------------------------------------
    def covers(self, t_s: float) -> bool:
        return self.t_start_s <= t_s <= self.t_end_s

    def sample(self, t_s: float) -> TrajectorySample:
        if t_s < self.t_start_s:
            s = self._first
        elif t_s > self.t_end_s:
            s = self._last
        else:
            p = self._spline(t_s)
            v = self._d1(t_s)
            a = self._d2(t_s)
            return TrajectorySample(float(p[0]), float(p[1]), float(v[0]), float(v[1]),
                                    float(a[0]), float(a[1]))
        return TrajectorySample(s.az_deg, s.el_deg, out_of_coverage=True)


_PROFILES: dict[str, type] = {
    "fixed": Fixed,
    "step": Step,
    "ramp": Ramp,
    "sine": Sine,
    "acquire_track": AcquireAndTrack,
    "predicts": PredictsTable,
}

#: Names accepted by :func:`make_profile`.
PROFILE_NAMES = tuple(_PROFILES)


def make_profile(name: str, **params) -> Profile:
    """Build a profile by name: ``'fixed'``, ``'step'``, ``'ramp'``, ``'sine'``,
    ``'acquire_track'`` or ``'predicts'``.

    ``params`` are the constructor keywords of the class; for ``'predicts'`` pass
    ``path=...`` (CSV file) or ``time_s=..., az_deg=..., el_deg=...`` arrays.
    Raises ValueError for unknown names, unknown parameters or invalid values.
    """
    key = str(name).strip().lower()
    if key not in _PROFILES:
        raise ValueError(f"unknown profile {name!r} (valid: {', '.join(PROFILE_NAMES)})")
    cls = _PROFILES[key]
    try:
        if key == "predicts" and "path" in params:
            path = params.pop("path")
            return PredictsTable.from_csv(path, **params)
        if key == "predicts" and not {"time_s", "az_deg", "el_deg"} <= params.keys():
            raise ValueError("profile 'predicts' needs path=... or time_s/az_deg/el_deg arrays")
        return cls(**params)
    except TypeError as exc:
        raise ValueError(f"bad parameters for profile {key!r}: {exc}") from exc
