"""Pointing targets: Earth satellites (TLE/SGP4), celestial sources (ICRS, ERFA), fixed az/el and
DSN-style predicts files, all with the :class:`~antenna_pointing.core.trajectory.Profile`
interface (``sample(t_s) -> TrajectorySample`` with az/el, rates and accelerations).

The book (Gawronski) is about the servo, not about targets; this module provides what an antenna
engineer expects in front of the servo: a command computed from the source model at the servo rate,
with the rate and acceleration of the command (feedforward, Ch. 7.5; CPP limits, Ch. 11.1) taken
from the source itself, never from differencing noisy samples.

Time
    Every source has an *epoch* (UTC) given at construction as a ``datetime`` (naive = UTC), an
    ISO-8601 / DSN day-of-year string (``2024-03-20T04:00:00Z``, ``2024-080T04:00:00.000``), a
    Julian date (float) or a two-part JD ``(jd1, jd2)`` (ERFA's quasi-JD UTC, whose day has
    86 401 s when it ends with a leap second).  ``sample(t_s)`` takes SI seconds after the
    epoch.  The epoch's calendar time as a uniform JD (86 400-s days) plus ``t_s`` goes to
    SGP4 (its TLE epoch is such a JD, sgp4's ``jday``) and makes UT1 = UTC + ``Site.dut1_s``
    (``SkySource.jd_uniform``); the TAI of the epoch plus ``t_s`` (``SkySource.tai``) gives TT
    and the quasi-JD UTC that ERFA's UTC functions take (``SkySource.jd``).  A source whose
    epoch lies on a day that ends with a leap second is right (audit helper-85: the quasi-JD,
    whose day has 86 401 s, plus ``t_s/86400`` was used as a uniform JD: a satellite planned at
    16:00 UTC on 2016-12-31 was 0.67 s, 330 mdeg, off, a celestial source 3 mdeg).  A track
    across a leap second is continuous; after it, its UTC is 1 s ahead of the calendar (and
    ``dut1_s``, constant, 1 s off) for ``t_s`` in SI seconds, or right for the POSIX seconds
    of the ROS clock, which has no leap second.

Azimuth convention: degrees from North through East, in ``[0, 360)`` as produced by the sources;
the cable-wrap branch (e.g. -270..+270) is chosen by :mod:`antenna_pointing.core.wrap` at
acquisition, which wraps a source into a Profile on that branch (the raw sources are not meant to
be commanded directly: their azimuth jumps by 360 deg when crossing North).

Sources
    :class:`TleSource`
        ``sgp4.api.Satrec.twoline2rv`` (WGS-72 constants, as SGP4 requires), after our own format
        and checksum check.  ``Satrec.sgp4(jd, fr)`` gives position r and velocity v in TEME
        (km, km/s).  TEME -> ITRS exactly as in Vallado et al. 2006 (AIAA 2006-6753, "Revisiting
        Spacetrack Report #3", Appendix C; the convention of SGP4 itself)::

            r_PEF = R3(GMST82(UT1)) r_TEME                 erfa.gmst82, erfa.rz
            v_PEF = R3(GMST82(UT1)) v_TEME - w_E x r_PEF   w_E = 7.292115146706979e-5 rad/s
            r_ITRS = W r_PEF,  v_ITRS = W v_PEF           W = erfa.pom00(xp, yp, 0)

        Site position ``erfa.gd2gc(WGS84, lon, lat, h)``; topocentric vector rho = r_ITRS - r_site
        with the light time (the satellite at t - range/c in the Earth's frame of t) and the
        site's diurnal aberration (:meth:`TleSource.topocentric`), rotated into local
        East-North-Up with the geodetic latitude/longitude.  az = atan2(E, N),
        el = atan2(U, hypot(E, N)).  Rates are ANALYTIC from rho_dot = v_ITRS (the site is fixed
        in ITRS); accelerations are central differences (h = 0.25 s) of these analytic rates,
        i.e. of the exact SGP4 model, never of sampled commands.  Optional refraction
        (``refraction=True``): the site's ray-traced refraction (:meth:`Site.observed_el_rad`,
        PAL ``refro``); its rate by the chain rule.
    :class:`CelestialSource`
        RA/Dec (ICRS, J2000.0 catalogue epoch), optional proper motion (mu_alpha* = mu_alpha cos
        dec, mu_delta in mas/yr, as in Hipparcos/Gaia), parallax, radial velocity ->
        ``erfa.atco13`` observed az/zenith distance with the site's UT1-UTC and polar motion,
        unrefracted, then the site's ray-traced refraction for its pressure, temperature,
        humidity and wavelength (:meth:`Site.observed_el_rad`; ERFA's own A tan z + B tan^3 z
        is 2.6 mdeg short at 6 deg, 430 at the horizon).  Rates
        and accelerations: 5-point central differences of these positions at h = 1 s
        (truncation ~ h^4 f^(5), negligible for sidereal motion).  The positions are atco13's in
        ERFA's split form (``apco13`` per 2 s, then ``aper13``/``atciq``/``atioq`` per time;
        within 5e-6 mdeg of ``atco13``), so that a plan over an hour's window takes 0.2 s, not
        2 s.  For batch runs use :func:`tabulate`.
    :class:`FixedSource`
        constant az/el (zero rate).
    :class:`PredictsSource`
        DSN-style predicts file: ``time, az_deg, el_deg [, az_rate_deg_s, el_rate_deg_s]``; time as
        ISO-8601/DOY UTC or seconds after the epoch; comma or whitespace separated, ``#`` comments,
        optional header line.  Azimuth is unwrapped (359 -> 1 deg), interpolated with
        ``scipy.interpolate.CubicHermiteSpline`` when rates are given, else ``CubicSpline``;
        rates/accels are the spline's analytic derivatives.  Refused with a reason: malformed
        rows, non-increasing times, rows too close (the ``predicts`` table's checks), out-of-range
        values, fewer than 4 rows, and GAPS (a time step larger than ``max_gap_s``, default 2.5 x
        the median step).  :meth:`PredictsSource.check_coverage` tells whether a requested window
        is covered; :meth:`~SampledSource.check_window` refuses only a window outside the table,
        which is planned over the overlap (:meth:`~SampledSource.clip_window`).

    The built-in test profiles (step, ramp, sine, acquire_track, fixed) stay in
    :mod:`antenna_pointing.core.trajectory`; :func:`make_source` builds any of them by name.

Bad input raises ``ValueError`` with a human reason (bad TLE checksum/format, coordinates out of
range, site out of range, gappy predicts); the node keeps its last valid target.

Design note for ``trajectory_predict`` (the lead wires the node)
----------------------------------------------------------------
Parameters (suggested): ``source_type`` (fixed | tle | celestial | predicts | step | ramp | sine |
acquire_track), ``tle_line1``, ``tle_line2``, ``ra_deg``, ``dec_deg``, ``pm_ra_cosdec_mas_yr``,
``pm_dec_mas_yr``, ``predicts_file``, ``site_lat_deg``, ``site_lon_deg``, ``site_height_m``,
``pressure_hpa`` (negative = standard atmosphere for the height), ``temperature_c``,
``relative_humidity``, ``wavelength_um``, ``dut1_s``, ``az_wrap_min_deg`` (-270),
``az_wrap_max_deg`` (+270), ``el_min_deg``, ``el_max_deg``, ``on_target_threshold_mdeg``,
``stow_az_deg``, ``stow_el_deg``, ``keyhole_planning`` (bool).

1. Build the site with :meth:`Site.from_params` and the source with :func:`make_source`
   (``epoch`` = the node clock's UTC at the request); on ValueError refuse, keep the old target.
2. On TRACK: ``plan = wrap.plan_track(source, 0, window_s, limits, current_az_deg=encoder_az)``;
   a :class:`wrap.TrackRefused` carries the reason (below the el limit for the whole window,
   no wrap branch fits, stale TLE).  Publish ``plan.profile.sample(t)`` at the servo rate with
   ``mode='TRACK'`` and ``source=<source.name>``; ``plan.max_error_mdeg`` is the unavoidable
   keyhole pointing error to report.
3. SLEW az/el: ``FixedSource`` after checking el limits and choosing the az branch with
   :func:`wrap.choose_wrap` (``mode='SLEW'``); STOW: fixed stow position (``mode='STOW'``);
   STOP: hold the current encoder position (``mode='STOP'``).
4. Feedback: on-target = great-circle servo error (:func:`wrap.great_circle_deg`) below the
   threshold; time to target: :func:`wrap.slew_time_s` from the current position and the drive
   limits.
"""

from __future__ import annotations

import csv
import datetime as _dt
import functools
import math
import os
import re
import warnings
from dataclasses import dataclass, fields
from typing import Iterable, Sequence

import erfa
import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator
from sgp4.api import Satrec, SGP4_ERRORS

from .trajectory import PROFILE_NAMES as TEST_PROFILE_NAMES
from .trajectory import (PredictsTable, Profile, TrajectorySample, check_row_spacing,
                         make_profile)

__all__ = [
    "Site", "AzElState", "SkySource", "TleSource", "CelestialSource", "FixedSource",
    "PredictsSource", "SampledSource", "BodySource", "BODIES", "sun_avoidance_reason",
    "sun_separation_deg", "tabulate", "make_source",
    "SOURCE_TYPES", "epoch_to_jd",
    "parse_time_utc", "format_tle", "check_tle", "check_tle_line", "tle_checksum",
    "refract_el_rad",
    "EARTH_ROTATION_RAD_S", "DSS14",
]

#: Earth rotation rate used with GMST82 for TEME -> PEF (Vallado 2006).
EARTH_ROTATION_RAD_S = 7.292115146706979e-5
SPEED_OF_LIGHT_KM_S = 299792.458
_D2R = math.pi / 180.0
_R2D = 180.0 / math.pi
_MAS2RAD = _D2R / 3.6e6
_ARCSEC2RAD = _D2R / 3600.0
_DAY_S = 86400.0


def _real(name: str, x, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number (got {x!r})")
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite (got {x!r})")
    if lo is not None and x < lo or hi is not None and x > hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}] (got {x!r})")
    return x


# ------------------------------------------------------------------------------------------
# time
# ------------------------------------------------------------------------------------------

_DOY_RE = re.compile(r"^(\d{4})-(\d{3})T(\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)Z?$")
_ISO_RE = re.compile(r"^(\d{4})-(\d{2})-(\d{2})[T ](\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)(Z|[+-]00:?00)?$")


def parse_time_utc(text: str) -> tuple[float, float]:
    """UTC two-part JD of an ISO-8601 (``2024-03-20T04:00:00.5Z``) or DSN day-of-year
    (``2024-080T04:00:00.500``) time string (``erfa.dtf2d``, leap-second aware)."""
    s = str(text).strip()
    m = _DOY_RE.match(s)
    if m:
        y, doy = int(m.group(1)), int(m.group(2))
        ndays = 366 if (y % 4 == 0 and (y % 100 != 0 or y % 400 == 0)) else 365
        if not 1 <= doy <= ndays:
            raise ValueError(f"day of year {doy} out of range in time {s!r}")
        try:
            d = _dt.date(y, 1, 1) + _dt.timedelta(days=doy - 1)
        except (OverflowError, ValueError) as exc:
            raise ValueError(f"invalid UTC time {s!r}: {exc}") from None
        mo, da = d.month, d.day
        hh, mi, sec = int(m.group(3)), int(m.group(4)), float(m.group(5))
    else:
        m = _ISO_RE.match(s)
        if not m:
            raise ValueError(f"unrecognised UTC time {s!r} (expected YYYY-MM-DDTHH:MM:SS[.s][Z] "
                             "or YYYY-DDDTHH:MM:SS[.s])")
        y, mo, da = int(m.group(1)), int(m.group(2)), int(m.group(3))
        hh, mi, sec = int(m.group(4)), int(m.group(5)), float(m.group(6))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", erfa.ErfaWarning)
            d1, d2 = erfa.dtf2d("UTC", y, mo, da, hh, mi, sec)
    except (erfa.ErfaError, ValueError) as exc:
        raise ValueError(f"invalid UTC time {s!r}: {exc}") from None
    try:
        leap = sec >= 60.0 and hh == 23 and mi == 59 and _leap_second_at_end_of(y, mo, da)
    except (OverflowError, ValueError) as exc:      # (9999-12-31: no next day)
        raise ValueError(f"invalid UTC time {s!r}: {exc}") from None
    if sec >= 60.0 and not (leap and sec < 61.0):
        # (read from the message, ERFA's "end of day" warning was missed in the years it
        # also calls dubious: 2030-03-05T12:00:75 became 12:01:15)
        raise ValueError(f"invalid UTC time {s!r}: second {sec:g} is past the end of its "
                         "minute (only 23:59:60 of a leap-second day has a 61st second)")
    for w in caught:
        if "end of day" not in str(w.message):
            warnings.warn(w.message, w.category, stacklevel=2)   # (dubious year: passed on)
    return float(d1), float(d2)


def _leap_second_at_end_of(y: int, mo: int, da: int) -> bool:
    """True if UTC day y-mo-da ends with a leap second (TAI - UTC one more the next day)."""
    nxt = _dt.date(y, mo, da) + _dt.timedelta(days=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        return erfa.dat(nxt.year, nxt.month, nxt.day, 0.0) - erfa.dat(y, mo, da, 0.0) > 0.5


def _utc_uniform(q1, q2):
    """The uniform JD (86 400-s days: sgp4's ``jday`` of the calendar date and time; UT1 is it
    plus DUT1) of the ERFA quasi-JD UTC ``(q1, q2)``, as ``(day, fraction)``: they differ on a
    day that ends with a leap second, by up to 1 s at its end."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)      # (dubious years: passed on)
        iy, im, iday, hmsf = erfa.d2dtf("UTC", 9, q1, q2)
        m0, m = erfa.cal2jd(iy, im, iday)
    frac = (hmsf["h"] * 3600.0 + hmsf["m"] * 60.0 + hmsf["s"] + hmsf["f"] * 1e-9) / _DAY_S
    return np.asarray(m0 + m, dtype=float), np.asarray(frac, dtype=float)


def _uniform_to_quasi(j1: float, j2: float) -> tuple[float, float]:
    """ERFA's quasi-JD UTC of the uniform JD ``(j1, j2)`` (a TLE epoch, sgp4's ``jday``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        y, mo, d, fd = erfa.jd2cal(j1, j2)
        sec = float(fd) * _DAY_S
        h, rest = divmod(sec, 3600.0)
        mi, s = divmod(rest, 60.0)
        q1, q2 = erfa.dtf2d("UTC", int(y), int(mo), int(d), int(h), int(mi), s)
    return float(q1), float(q2)


def _utc_to_tai(q1: float, q2: float) -> tuple[float, float]:
    """TAI two-part JD of the ERFA quasi-JD UTC ``(q1, q2)`` (uniform: SI seconds)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)      # (dubious years: passed on)
        a1, a2 = erfa.utctai(q1, q2)
    return float(a1), float(a2)


def epoch_to_jd(epoch) -> tuple[float, float]:
    """UTC two-part Julian date of ``epoch`` (datetime, ISO/DOY string, JD float or (jd1, jd2))."""
    if isinstance(epoch, _dt.datetime):
        if epoch.tzinfo is not None:
            epoch = epoch.astimezone(_dt.timezone.utc).replace(tzinfo=None)
        sec = epoch.second + epoch.microsecond * 1e-6
        d1, d2 = erfa.dtf2d("UTC", epoch.year, epoch.month, epoch.day, epoch.hour,
                            epoch.minute, sec)
        return float(d1), float(d2)
    if isinstance(epoch, str):
        return parse_time_utc(epoch)
    if isinstance(epoch, (tuple, list)) and len(epoch) == 2:
        j1 = _real("epoch jd1", epoch[0])
        j2 = _real("epoch jd2", epoch[1])
        jd = j1 + j2
    else:
        j1 = _real("epoch (Julian date)", epoch)
        j2 = 0.0
        jd = j1
    if not 2_400_000.5 <= jd <= 2_600_000.5:
        raise ValueError(f"epoch Julian date {jd!r} is outside 1858..2406")
    return j1, j2


# ------------------------------------------------------------------------------------------
# site
# ------------------------------------------------------------------------------------------

@dataclass
class Site:
    """Observing site (geodetic WGS84) and the atmosphere/Earth-orientation parameters.

    ``pressure_hpa = None`` (or < 0 via :meth:`from_params`): standard atmosphere for the
    height, ``1013.25 exp(-h / (29.3 * 288.15))`` hPa (the approximation of the ERFA
    ``eraAtco13`` documentation).  ``pressure_hpa = 0`` switches refraction off.
    ``wavelength_um``: observing wavelength (> 100 um = radio formula of ``eraRefco``; default
    35 700 um, X band 8.4 GHz).  ``dut1_s`` = UT1 - UTC (|.| <= 0.9 s), polar motion
    ``xp_arcsec``, ``yp_arcsec``.
    """

    lat_deg: float
    lon_deg: float
    height_m: float = 0.0
    pressure_hpa: float | None = None
    temperature_c: float = 10.0
    relative_humidity: float = 0.5
    wavelength_um: float = 35700.0
    dut1_s: float = 0.0
    xp_arcsec: float = 0.0
    yp_arcsec: float = 0.0
    name: str = "site"

    _RANGES = {"lat_deg": (-90.0, 90.0), "lon_deg": (-180.0, 360.0), "height_m": (-500.0, 9000.0),
               "temperature_c": (-80.0, 60.0), "relative_humidity": (0.0, 1.0),
               "wavelength_um": (0.2, 1e9), "dut1_s": (-0.9, 0.9), "xp_arcsec": (-1.0, 1.0),
               "yp_arcsec": (-1.0, 1.0)}

    def __post_init__(self):
        reason = self._check(self._values())
        if reason:
            raise ValueError(reason)
        for k in self._RANGES:
            setattr(self, k, float(getattr(self, k)))
        if self.pressure_hpa is not None:
            self.pressure_hpa = float(self.pressure_hpa)
        self._cache()

    def _values(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def _check(cls, v: dict) -> str | None:
        for k, (lo, hi) in cls._RANGES.items():
            try:
                _real(f"site {k}", v[k], lo, hi)
            except ValueError as exc:
                return str(exc)
        p = v["pressure_hpa"]
        if p is not None:
            try:
                _real("site pressure_hpa", p, 0.0, 1200.0)
            except ValueError as exc:
                return str(exc)
        return None

    def validate(self, changes: dict) -> str | None:
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            return f"unknown site parameter(s): {', '.join(sorted(unknown))}"
        return self._check({**self._values(), **changes})

    def set_params(self, **changes) -> None:
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        for k, v in changes.items():
            setattr(self, k, v)
        self.__post_init__()

    @classmethod
    def from_params(cls, lat_deg, lon_deg, height_m=0.0, pressure_hpa=-1.0, **kw) -> "Site":
        """Like the constructor, but ``pressure_hpa < 0`` means standard atmosphere (ROS params
        cannot be None)."""
        p = None if (isinstance(pressure_hpa, (int, float)) and pressure_hpa < 0) else pressure_hpa
        return cls(lat_deg, lon_deg, height_m, p, **kw)

    def _cache(self) -> None:
        #: counts the site's changes: a source's cached astrometry of an older version is
        #: dropped (audit helper-85: after set_params a source kept the old site, 92 deg off)
        self.version = getattr(self, "version", -1) + 1
        self.lat_rad = self.lat_deg * _D2R
        self.lon_rad = self.lon_deg * _D2R
        self.itrs_m = np.asarray(erfa.gd2gc(1, self.lon_rad, self.lat_rad, self.height_m))
        sl, cl = math.sin(self.lon_rad), math.cos(self.lon_rad)
        sp, cp = math.sin(self.lat_rad), math.cos(self.lat_rad)
        #: rows = East, North, Up unit vectors in ITRS
        self.enu = np.array([[-sl, cl, 0.0], [-sp * cl, -sp * sl, cp], [cp * cl, cp * sl, sp]])
        self.pom = np.asarray(erfa.pom00(self.xp_arcsec * _ARCSEC2RAD,
                                         self.yp_arcsec * _ARCSEC2RAD, 0.0))
        refa, refb = erfa.refco(self.effective_pressure_hpa, self.temperature_c,
                                self.relative_humidity, self.wavelength_um)
        self.refa, self.refb = float(refa), float(refb)
        self._refraction = _NOT_MADE        # the ray-traced table, made on first use

    def _refraction_table(self):
        if self._refraction is _NOT_MADE:   # (None: no table for this atmosphere, ERFA's)
            self._refraction = _refraction_spline(
                self.height_m, self.temperature_c, self.effective_pressure_hpa,
                self.relative_humidity, self.wavelength_um, self.lat_rad)
        return self._refraction

    def observed_el_rad(self, el_rad, rate=None):
        """Observed (refracted) elevation of a geometric elevation, rad, and with ``rate`` (the
        geometric elevation rate) the observed rate too: ``(el, el_rate)``.  The refraction is
        PAL's ray trace through the site's atmosphere (:func:`_refraction_spline`), valid to
        the horizon.  ERFA's A tan z + B tan^3 z (``eraRefco`` / ``eraAtioq``, what ``atco13``
        uses) agrees with it to 0.01 mdeg above 20 deg but reads the refraction too small
        below 10 deg: 2.8 mdeg at 6 deg (the default el_min), 51 mdeg at 3 deg, and a
        constant 0.19 deg below 2.9 deg (0.62 deg at the horizon).  Below the table (observed
        -1 deg) the refraction is held at its last value; pressure 0: no refraction."""
        el = np.asarray(el_rad, dtype=float)
        if self.effective_pressure_hpa <= 0.0:
            return el if rate is None else (el, np.asarray(rate, dtype=float))
        table = self._refraction_table()
        if table is None:                   # the ray trace failed for this atmosphere
            obs = refract_el_rad(el, self.refa, self.refb)
            if rate is None:
                return obs
            d = 1e-6
            df = (refract_el_rad(el + d, self.refa, self.refb)
                  - refract_el_rad(el - d, self.refa, self.refb)) / (2 * d)
            return obs, np.asarray(rate, dtype=float) * df
        spline, lo, hi = table
        e = np.clip(el, lo, hi)
        obs = el + spline(e)
        if rate is None:
            return obs
        inside = (el > lo) & (el < hi)
        return obs, np.asarray(rate, dtype=float) * (1.0 + np.where(inside, spline(e, 1), 0.0))

    @property
    def effective_pressure_hpa(self) -> float:
        if self.pressure_hpa is None:
            return 1013.25 * math.exp(-self.height_m / (29.3 * 288.15))
        return self.pressure_hpa


#: NASA DSN Goldstone DSS-14 (approximate geodetic coordinates).
DSS14 = dict(lat_deg=35.4259, lon_deg=-116.8895, height_m=1002.0, name="DSS-14")


_NOT_MADE = object()


@functools.lru_cache(maxsize=16)
def _refraction_spline(height_m: float, temperature_c: float, pressure_hpa: float,
                       relative_humidity: float, wavelength_um: float, lat_rad: float):
    """Refraction R (rad) as a monotone cubic of the GEOMETRIC elevation, from ``palpy.refro``
    (PAL/SLALIB ``refro``: Hohenkerk & Sinclair's ray trace through a model troposphere and
    stratosphere, the radio refractivity of Rueger 2002 above 100 um; lapse rate 6.5 K/km)
    at observed elevations -1 .. 90 deg, 0.05-deg steps below 15 deg.  Returns ``(spline,
    el_geo_min, el_geo_max)``, or None when the ray trace fails for this atmosphere (below);
    cached per atmosphere (440 ray traces, ~40 ms)."""
    import palpy
    el_o = np.concatenate([np.arange(-1.0, 15.0, 0.05), np.arange(15.0, 30.0, 0.25),
                           np.arange(30.0, 90.0, 1.0), [90.0]])
    z = np.radians(90.0 - el_o)
    R = np.asarray(palpy.refroVector(z, height_m, 273.15 + temperature_c, pressure_hpa,
                                     relative_humidity, wavelength_um, lat_rad, 0.0065,
                                     1e-10), dtype=float)
    el_g = np.radians(el_o) - R
    # warm, humid air (radio: from 25 C at 100 % humidity, 35 C at 80 %) makes the ray trace
    # erratic near the horizon (-15.6, +2.9, +12 deg within 0.15 deg at 30 C, 100 %): the
    # table keeps the nodes above the highest bad one -- a finite refraction in [0, 3) deg,
    # falling with elevation, the geometric elevation rising -- and holds its lowest value
    # below; if that leaves nothing below 5 deg, ERFA's A tan z + B tan^3 z serves instead
    good = np.isfinite(R) & (R >= 0.0) & (R < math.radians(3.0))
    good[:-1] &= (np.diff(el_g) > 0.0) & (np.diff(R) <= 1e-12)
    bad = np.flatnonzero(~good)
    start = int(bad[-1]) + 1 if bad.size else 0
    if start >= len(el_o) - 3 or el_o[start] > 5.0:
        return None
    # monotone (PCHIP): a cubic spline overshot below the horizon in hot air (48 C, 60 %: the
    # observed elevation fell with the geometric); 0.001 mdeg from refro between the nodes
    return (PchipInterpolator(el_g[start:], R[start:]), float(el_g[start]), float(el_g[-1]))


def refract_el_rad(el_rad, refa: float, refb: float):
    """Observed elevation from geometric elevation, A tan z + B tan^3 z model with the
    precautions and Newton-Raphson correction of ERFA ``eraAtioq`` (CELMIN 1e-6, SELMIN 0.05).
    Used for targets only where PAL's ray trace fails (hot, humid air: from ~47 C at 70 %
    humidity, :func:`_refraction_spline`); otherwise :meth:`Site.observed_el_rad`'s ray trace
    (this model is wrong below 10 deg)."""
    el = np.asarray(el_rad, dtype=float)
    r = np.maximum(np.cos(el), 1e-6)
    z = np.maximum(np.sin(el), 0.05)
    tz = r / z
    w = refb * tz * tz
    dl = (refa + w) * tz / (1.0 + (refa + 3.0 * w) / (z * z))
    cosd = 1.0 - dl * dl / 2.0
    f = cosd - dl * z / r
    zz = cosd * np.sin(el) + dl * np.cos(el)
    return np.arctan2(zz, f * np.cos(el))


# ------------------------------------------------------------------------------------------
# sources
# ------------------------------------------------------------------------------------------

@dataclass
class AzElState:
    """Vectorized source evaluation: az in [0, 360) deg, el deg, rates deg/s, accels deg/s^2."""
    t_s: np.ndarray
    az_deg: np.ndarray
    el_deg: np.ndarray
    az_rate_deg_s: np.ndarray
    el_rate_deg_s: np.ndarray
    az_accel_deg_s2: np.ndarray
    el_accel_deg_s2: np.ndarray

    def sample(self, i: int) -> TrajectorySample:
        return TrajectorySample(float(self.az_deg[i]), float(self.el_deg[i]),
                                float(self.az_rate_deg_s[i]), float(self.el_rate_deg_s[i]),
                                float(self.az_accel_deg_s2[i]), float(self.el_accel_deg_s2[i]))


def _wrap_diff_deg(d):
    return (np.asarray(d) + 180.0) % 360.0 - 180.0


class SkySource(Profile):
    """Base class of the az/el sources: ``evaluate(t_array) -> AzElState`` (exact, vectorized),
    ``sample(t_s) -> TrajectorySample`` (az in [0, 360)).  Subclasses implement
    ``_azel_rad(t_s_array) -> (az_rad, el_rad)``; rates/accels default to 5-point central
    differences of those exact positions at ``_H_S``."""

    name = "sky"
    _H_S = 1.0

    def __init__(self, epoch, site: Site | None, uniform_epoch=None):
        self.epoch_jd = epoch_to_jd(epoch)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", erfa.ErfaWarning)
            self._tai0 = tuple(float(v) for v in erfa.utctai(*self.epoch_jd))
        # the epoch's uniform JD (its calendar time), once: ``uniform_epoch`` when the epoch
        # is one already (a TLE's, no round trip through the quasi-JD: review helper-89)
        u = _utc_uniform(*self.epoch_jd) if uniform_epoch is None else uniform_epoch
        self._uni0 = (float(u[0]), float(u[1]))
        self.site = site

    def tai(self, t_s) -> tuple[float, np.ndarray]:
        """TAI two-part JD of ``t_s`` (SI seconds after the epoch): uniform."""
        return self._tai0[0], self._tai0[1] + np.asarray(t_s, dtype=float) / _DAY_S

    def jd(self, t_s):
        """UTC two-part JD of ``t_s`` in ERFA's quasi-JD convention (for ERFA's UTC
        functions: apco13, utcut1, utctai), from :meth:`tai`."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", erfa.ErfaWarning)
            u1, u2 = erfa.taiutc(*self.tai(t_s))
        return u1, u2

    def jd_uniform(self, t_s):
        """UTC two-part JD of ``t_s`` with uniform 86 400-s days, for SGP4 and for UT1 = UTC +
        DUT1 (GMST82, aper13, the bodies): the epoch's calendar time plus ``t_s``, continuous
        (review helper-89: mapped instant by instant to the calendar, it ran 1 s ahead through
        a leap second's 23:59:60 and then stepped back, 1.2 deg on a LEO pass).  The same as
        :meth:`jd` except on a day that ends with a leap second: after a leap second it is
        1 s ahead of the calendar (for ``t_s`` in SI seconds; with the POSIX seconds of the
        ROS clock, which has no leap second, it is the calendar)."""
        t = np.asarray(t_s, dtype=float)
        return np.full(t.shape, self._uni0[0]), self._uni0[1] + t / _DAY_S

    def _azel_rad(self, t_s: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError

    def _stencil_azel_rad(self, t: np.ndarray, offs: np.ndarray):
        """Positions at ``t[i] + offs[j]`` (raveled row by row) for the difference stencils."""
        return self._azel_rad((t[:, None] + offs[None, :]).ravel())

    def evaluate(self, t_s) -> AzElState:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        h = self._H_S
        offs = np.array([-2.0, -1.0, 0.0, 1.0, 2.0]) * h
        az, el = self._stencil_azel_rad(t, offs)
        az = np.degrees(az).reshape(-1, 5)
        el = np.degrees(el).reshape(-1, 5)
        az_c = az[:, 2] % 360.0
        daz = _wrap_diff_deg(az - az[:, 2:3])  # continuous around the centre sample
        c1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / (12.0 * h)
        c2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / (12.0 * h * h)
        return AzElState(t, az_c, el[:, 2], daz @ c1, el @ c1, daz @ c2, el @ c2)

    def sample(self, t_s: float) -> TrajectorySample:
        return self.evaluate([t_s]).sample(0)

    def position(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Exact az [0, 360), el (deg) only (cheaper than :meth:`evaluate`)."""
        az, el = self._azel_rad(np.atleast_1d(np.asarray(t_s, dtype=float)))
        return np.degrees(az) % 360.0, np.degrees(el)

    def check_window(self, t0_s: float, t1_s: float) -> str | None:
        """Source-specific refusal reason for the window (None = ok)."""
        return None


# --- TLE -----------------------------------------------------------------------------------

def tle_checksum(line: str) -> int:
    """TLE checksum: sum of the digits plus 1 per minus sign of columns 1-68, modulo 10."""
    s = 0
    for ch in line[:68]:
        if ch.isdigit():
            s += int(ch)
        elif ch == "-":
            s += 1
    return s % 10


def _tle_exp(x: float) -> str:
    """TLE 'assumed decimal point' exponent field, e.g. 0.00012345 -> ' 12345-3'."""
    if x == 0.0:
        return " 00000-0"
    e = int(math.floor(math.log10(abs(x)))) + 1
    m = int(round(abs(x) / 10.0 ** e * 1e5))
    if m >= 100000:
        m //= 10
        e += 1
    sign = "-" if x < 0 else " "
    return f"{sign}{m:05d}{'-' if e < 0 else '+'}{abs(e):d}"


def format_tle(satnum: int, epoch, inclination_deg: float, raan_deg: float,
               eccentricity: float, argp_deg: float, mean_anomaly_deg: float,
               mean_motion_rev_day: float, bstar: float = 0.0, ndot: float = 0.0,
               intl_desig: str = "00001A", elset: int = 999, revnum: int = 1
               ) -> tuple[str, str]:
    """Two TLE lines (with checksums) from mean elements at ``epoch`` (UTC)."""
    j1, j2 = epoch_to_jd(epoch)
    y, mo, d, _ = erfa.jd2cal(j1, j2)
    # the day fraction of the calendar time (a TLE epoch is uniform, sgp4's jday): jd2cal's of
    # ERFA's quasi-JD is compressed on a leap-second day (0.49 s early at noon: audit helper-85)
    # (inside a leap second, 23:59:60.x: the day's last instant, not day 367)
    fd = min(float(_utc_uniform(j1, j2)[1]), 1.0 - 1e-8)
    doy = (_dt.date(int(y), int(mo), int(d)) - _dt.date(int(y), 1, 1)).days + 1 + fd
    nd = f"{abs(ndot):.8f}"[1:]
    l1 = (f"1 {satnum:05d}U {intl_desig:<8s} {int(y) % 100:02d}{doy:012.8f} "
          f"{'-' if ndot < 0 else ' '}{nd}  00000-0 {_tle_exp(bstar)} 0 {elset:4d}")
    ecc = f"{eccentricity:.7f}"[2:]
    l2 = (f"2 {satnum:05d} {inclination_deg:8.4f} {raan_deg % 360.0:8.4f} {ecc} "
          f"{argp_deg % 360.0:8.4f} {mean_anomaly_deg % 360.0:8.4f} {mean_motion_rev_day:11.8f}"
          f"{revnum % 100000:5d}")
    return l1 + str(tle_checksum(l1)), l2 + str(tle_checksum(l2))


def check_tle_line(i: int, line: str, fields: bool = True) -> str | None:
    """Reason why ``line`` is a malformed TLE line ``i`` (1 or 2) on its own, or None
    (format, checksum, the fields' numbers and ranges): a node checks a line when it is set
    (a garbled one was taken while another profile ran, refused only at ``profile:=tle``:
    audit helper-134), the pair (:func:`check_tle`) when the TLE is planned. ``fields``
    False: the format and checksum only."""
    if not isinstance(line, str):
        return f"TLE line {i} must be a string (got {type(line).__name__})"
    line = line.rstrip()
    if len(line) != 69:
        return f"TLE line {i} must have 69 characters (got {len(line)})"
    if line[0] != str(i) or line[1] != " ":
        return f"TLE line {i} must start with '{i} ' (got {line[:2]!r})"
    if not line[68].isdigit():
        return f"TLE line {i} checksum column 69 is not a digit ({line[68]!r})"
    cs = tle_checksum(line)
    if cs != int(line[68]):
        return f"TLE line {i} checksum mismatch (column 69 = {line[68]}, computed {cs})"
    if not fields:
        return None
    try:
        if i == 1:
            float(line[18:32])
            day = float(line[20:32])
        else:
            inc = float(line[8:16])
            ecc = float("0." + line[26:33].strip())
            n = float(line[52:63])
            angles = {"right ascension of the node": float(line[17:25]),
                      "argument of perigee": float(line[34:42]),
                      "mean anomaly": float(line[43:51])}
    except ValueError:
        return "TLE has a non-numeric orbital element field"
    if i == 1:
        if not 1.0 <= day < 367.0:      # (day 400 was read as February of the next year)
            return f"TLE epoch day of year {day} outside [1, 367)"
        return None
    for what, x in angles.items():
        if not 0.0 <= x < 360.0:
            return f"TLE {what} {x} deg outside [0, 360)"
    if not 0.0 <= inc <= 180.0:
        return f"TLE inclination {inc} deg outside [0, 180]"
    if not 0.0 <= ecc < 1.0:
        return f"TLE eccentricity {ecc} outside [0, 1)"
    if not 0.0 < n < 20.0:
        return f"TLE mean motion {n} rev/day outside (0, 20)"
    return None


def check_tle(line1: str, line2: str) -> str | None:
    """Reason why the two TLE lines are malformed, or None (format, checksum, satnum, ranges)."""
    for i, line in ((1, line1), (2, line2)):
        if not isinstance(line, str):
            return f"TLE line {i} must be a string (got {type(line).__name__})"
    # (the format of both lines, their satellite numbers, then their fields)
    for i, line in ((1, line1), (2, line2)):
        reason = check_tle_line(i, line, fields=False)
        if reason:
            return reason
    l1, l2 = line1.rstrip(), line2.rstrip()
    if l1[2:7] != l2[2:7]:
        return f"TLE satellite numbers differ between lines ({l1[2:7]!r} vs {l2[2:7]!r})"
    return check_tle_line(1, line1) or check_tle_line(2, line2)


class TleSource(SkySource):
    """Earth satellite from a TLE (SGP4), see the module docstring for the exact transforms.

    ``epoch`` defaults to the TLE epoch.  ``max_tle_age_days``: :meth:`check_window` refuses a
    window farther than this from the TLE epoch (SGP4 accuracy degrades by ~1-3 km/day for LEO).
    """

    name = "tle"
    _H_ACC_S = 0.25

    def __init__(self, line1: str, line2: str, site: Site, epoch=None, refraction: bool = True,
                 max_tle_age_days: float = 3.0, name: str | None = None):
        reason = check_tle(line1, line2)
        if reason:
            raise ValueError(reason)
        if not isinstance(site, Site):
            raise ValueError("TleSource needs a Site")
        try:
            sat = Satrec.twoline2rv(line1.rstrip(), line2.rstrip())
        except Exception as exc:  # sgp4 raises ValueError on bad fields
            raise ValueError(f"sgp4 cannot parse the TLE: {exc}") from None
        if sat.error:
            raise ValueError(f"sgp4 rejects the TLE: {SGP4_ERRORS.get(sat.error, sat.error)}")
        self.sat = sat
        self.line1, self.line2 = line1.rstrip(), line2.rstrip()
        self.tle_epoch_jd = (float(sat.jdsatepoch), float(sat.jdsatepochF))
        if epoch is None:
            super().__init__(_uniform_to_quasi(*self.tle_epoch_jd), site,
                             uniform_epoch=self.tle_epoch_jd)
        else:
            super().__init__(epoch, site)
        e, r0, v0 = sat.sgp4(*self.tle_epoch_jd)
        if e:
            raise ValueError(f"sgp4 cannot propagate the TLE at its epoch: "
                             f"{SGP4_ERRORS.get(e, e)}")
        drag = {"ndot": sat.ndot, "nddot": sat.nddot, "bstar": sat.bstar}
        bad = [k for k, x in drag.items() if not math.isfinite(x)]
        if bad or not all(math.isfinite(x) for x in (*r0, *v0)):
            # sgp4 reads a garbled line-1 field as NaN without an error; planning then said
            # "outside the elevation limits (max el nan)"
            raise ValueError(f"TLE line 1: field(s) {', '.join(bad) or 'of the orbit'} not a "
                             "number (sgp4 reads them as NaN)")
        self.refraction = bool(refraction)
        self.max_tle_age_days = _real("max_tle_age_days", max_tle_age_days, 0.0)
        if name:
            self.name = name

    def tle_age_days(self, t_s: float) -> float:
        j1, j2 = self.jd_uniform(t_s)
        return float((j1 - self.tle_epoch_jd[0]) + (j2 - self.tle_epoch_jd[1]))

    def check_window(self, t0_s: float, t1_s: float) -> str | None:
        for t in (t0_s, t1_s):
            age = self.tle_age_days(t)
            if abs(age) > self.max_tle_age_days:
                # (two decimals: "+3.0 days ... (max 3 days)" read as a contradiction for
                # 3.03 days: audit helper-134)
                return (f"TLE is {age:+.2f} days from its epoch at t = {t:g} s (max "
                        f"{self.max_tle_age_days:g} days); get a fresh TLE")
        return None

    def _sgp4(self, t, jd, j2):
        e, r, v = self.sat.sgp4_array(jd, j2)
        bad = np.flatnonzero(e)
        if bad.size:
            raise ValueError(f"sgp4 propagation failed at t = {t[bad[0]]:g} s: "
                             f"{SGP4_ERRORS.get(int(e[bad[0]]), e[bad[0]])}")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(v))):
            raise ValueError("sgp4 gave a non-finite satellite state (a malformed TLE field)")
        return r, v

    def topocentric(self, t_s):
        """(rho_enu_km, rhodot_enu_km_s) arrays (n, 3) in the site's East-North-Up frame: the
        direction the signal received at t comes from.  Light time: the satellite where it was
        at t - tau (tau = range / c, one iteration: 1e-7 s), in the Earth's frame of the
        reception time t (the site moved with the Earth while the signal travelled); then the
        diurnal aberration of the site's velocity w x r_site (first order).  Together 1.4 mdeg
        on a LEO pass, 0.75 on a GPS-like orbit (audit of 2026-12-23); geometric before."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        j1, j2 = self.jd_uniform(t)
        jd = np.broadcast_to(j1, t.shape).astype(float)
        site = self.site
        # the Earth's orientation at the reception time t: UT1 for GMST82, split so that the
        # large part stays exact; R3(gst): x' = c x + s y, y' = -s x + c y
        gst = erfa.gmst82(jd, j2 + site.dut1_s / _DAY_S)
        c, sn = np.cos(gst), np.sin(gst)

        def r3(x):
            return np.column_stack([c * x[:, 0] + sn * x[:, 1], -sn * x[:, 0] + c * x[:, 1],
                                    x[:, 2]])
        site_km = site.itrs_m[None, :] / 1000.0
        r, _ = self._sgp4(t, jd, j2)
        tau = np.linalg.norm(r3(r) @ site.pom.T - site_km, axis=1) / SPEED_OF_LIGHT_KM_S
        r, v = self._sgp4(t - tau, jd, j2 - tau / _DAY_S)
        rp, vp = r3(r), r3(v)
        rho = rp @ site.pom.T - site_km
        w = EARTH_ROTATION_RAD_S
        spin = np.column_stack([w * rp[:, 1], -w * rp[:, 0], np.zeros(len(t))])   # - w x r
        vi = vp @ site.pom.T
        # d/dt r(t - tau(t)) = v (1 - tau_dot), tau_dot = range rate / c (2e-5 on a LEO)
        rd = vi + spin @ site.pom.T
        tau_dot = np.sum(rho * rd, axis=1) / (np.linalg.norm(rho, axis=1) * SPEED_OF_LIGHT_KM_S)
        rd = rd - tau_dot[:, None] * vi
        # aberration: the site moves at w x r_site (km/s, ITRS ~ the Earth's frame)
        vs = w * np.array([-site_km[0, 1], site_km[0, 0], 0.0])
        rho = rho + np.linalg.norm(rho, axis=1, keepdims=True) * (vs / SPEED_OF_LIGHT_KM_S)
        return rho @ site.enu.T, rd @ site.enu.T

    def _angles(self, t):
        rho, rd = self.topocentric(t)
        e, n, u = rho[:, 0], rho[:, 1], rho[:, 2]
        ed, nd, ud = rd[:, 0], rd[:, 1], rd[:, 2]
        h2 = e * e + n * n
        h = np.sqrt(h2)
        az = np.arctan2(e, n)
        el = np.arctan2(u, h)
        az_dot = (n * ed - e * nd) / h2
        el_dot = (ud * h2 - u * (e * ed + n * nd)) / ((h2 + u * u) * h)
        if self.refraction:
            el, el_dot = self.site.observed_el_rad(el, el_dot)
        return az, el, az_dot, el_dot

    def _azel_rad(self, t):
        az, el, _, _ = self._angles(t)
        return az, el

    def evaluate(self, t_s) -> AzElState:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        h = self._H_ACC_S
        az, el, azd, eld = self._angles(np.concatenate([t, t - h, t + h]))
        n = len(t)
        az_acc = (azd[2 * n:] - azd[n:2 * n]) / (2 * h)
        el_acc = (eld[2 * n:] - eld[n:2 * n]) / (2 * h)
        return AzElState(t, np.degrees(az[:n]) % 360.0, np.degrees(el[:n]), np.degrees(azd[:n]),
                         np.degrees(eld[:n]), np.degrees(az_acc), np.degrees(el_acc))


# --- celestial -----------------------------------------------------------------------------

def _evict_except(cache: dict, wanted: set) -> None:
    """Drop every entry of ``cache`` whose key is not in ``wanted`` (a bounded chunk cache
    making room while keeping what the current call still reads)."""
    for k in [k for k in cache if k not in wanted]:
        del cache[k]


class CelestialSource(SkySource):
    """ICRS (J2000) radio/optical source via ``erfa.atco13`` (observed az/el with refraction).

    ``pm_ra_cosdec_mas_yr`` = mu_alpha* (includes cos dec), ``pm_dec_mas_yr``,
    ``parallax_mas``, ``radial_velocity_km_s``: optional catalogue data (epoch J2000.0).
    """

    name = "celestial"
    _H_S = 1.0

    def __init__(self, ra_deg: float, dec_deg: float, site: Site, epoch,
                 pm_ra_cosdec_mas_yr: float = 0.0, pm_dec_mas_yr: float = 0.0,
                 parallax_mas: float = 0.0, radial_velocity_km_s: float = 0.0,
                 name: str | None = None):
        self.ra_deg = _real("ra_deg", ra_deg, 0.0, 360.0)
        self.dec_deg = _real("dec_deg", dec_deg, -90.0, 90.0)
        self.pm_ra_cosdec_mas_yr = _real("pm_ra_cosdec_mas_yr", pm_ra_cosdec_mas_yr, -1e5, 1e5)
        self.pm_dec_mas_yr = _real("pm_dec_mas_yr", pm_dec_mas_yr, -1e5, 1e5)
        self.parallax_mas = _real("parallax_mas", parallax_mas, 0.0, 1000.0)
        self.radial_velocity_km_s = _real("radial_velocity_km_s", radial_velocity_km_s,
                                          -1e4, 1e4)
        if abs(self.dec_deg) == 90.0 and self.pm_ra_cosdec_mas_yr != 0.0:
            raise ValueError("proper motion in RA is undefined at the celestial pole")
        if not isinstance(site, Site):
            raise ValueError("CelestialSource needs a Site")
        super().__init__(epoch, site)
        if name:
            self.name = name
        cd = math.cos(self.dec_deg * _D2R)
        self._pr = (self.pm_ra_cosdec_mas_yr * _MAS2RAD / cd) if cd > 0 else 0.0
        self._pd = self.pm_dec_mas_yr * _MAS2RAD

    def culmination_el_deg(self) -> float:
        """Geometric elevation at upper culmination, 90 - |latitude - dec| (deg): the highest
        the source ever stands at this site (refraction adds at most ~0.5 deg near the
        horizon)."""
        return 90.0 - abs(math.degrees(self.site.lat_rad) - self.dec_deg)

    #: the star-independent astrometry is held over chunks of this many seconds (below)
    ASTROM_CHUNK_S = 2.0

    def _astrom(self, chunks: np.ndarray) -> dict:
        """``erfa.apco13`` contexts at the starts of ``chunks`` (t = k ASTROM_CHUNK_S), computed
        in one vectorized call for those not cached yet."""
        key = (id(self.site), self.site.version)   # (another Site object too: review 89)
        if getattr(self, "_astrom_site_version", None) != key:
            self._astrom_cache = {}
            self._astrom_site_version = key
        cache = self._astrom_cache
        new = [int(k) for k in chunks if int(k) not in cache]
        if new:
            s = self.site
            j1, j2 = self.jd(np.asarray(new, dtype=float) * self.ASTROM_CHUNK_S)
            # pressure 0: no refraction in atioq; the site's ray-traced one is applied after
            ast, _eo = erfa.apco13(
                j1, j2, s.dut1_s, s.lon_rad, s.lat_rad, s.height_m,
                s.xp_arcsec * _ARCSEC2RAD, s.yp_arcsec * _ARCSEC2RAD, 0.0,
                s.temperature_c, s.relative_humidity, s.wavelength_um)
            if len(cache) + len(new) > 4096:      # ~2 MB: an hour's plan and its ticks
                # the chunks not asked for go: clearing all dropped the cached ones this call
                # still needed (KeyError on a source planned a third time, or sampled late in
                # a long window; audit helper-70)
                _evict_except(cache, {int(k) for k in chunks})
            cache.update(zip(new, np.atleast_1d(ast)))
        return cache

    def _stencil_azel_rad(self, t, offs):
        # every point of a sample's stencil in the context of the sample's own chunk: the
        # differences see no step between two chunks' contexts (1e-8 deg would be 3e-8 deg/s^2
        # in the 1-s acceleration stencil)
        anchor = np.repeat(np.floor(t / self.ASTROM_CHUNK_S), len(offs))
        return self._azel_rad((t[:, None] + offs[None, :]).ravel(), anchor)

    def _azel_rad(self, t, chunk=None):
        """Observed az and el: ERFA's own split of ``eraAtco13`` -- ``eraApco13`` (precession-
        nutation, aberration, refraction constants) once per ASTROM_CHUNK_S of time, anchored on
        the epoch so that a sample and a batch evaluation give the same numbers (``chunk``: the
        chunk of each time, default its own), then per time
        ``eraAper13`` (the Earth rotation angle), ``eraAtciq`` and ``eraAtioq``.  Held over 2 s,
        the context (its observer velocity, with the diurnal part) differs from atco13's by
        at most 5e-6 mdeg (a test holds it to atco13), and the steps between chunks (2e-8 deg)
        are far below any encoder; an hour's planning grid costs 0.2 s instead of 2 s."""
        s = self.site
        t = np.atleast_1d(np.asarray(t, dtype=float))
        chunk = np.asarray(np.floor(t / self.ASTROM_CHUNK_S) if chunk is None else chunk,
                           dtype=np.int64)
        uniq, inv = np.unique(chunk, return_inverse=True)
        cache = self._astrom(uniq)
        ast = np.array([cache[int(k)] for k in uniq])[inv]
        j1, j2 = self.jd_uniform(t)                 # UT1 = UTC + DUT1 (uniform days)
        ast = erfa.aper13(j1, j2 + s.dut1_s / _DAY_S, ast)
        ri, di = erfa.atciq(self.ra_deg * _D2R, self.dec_deg * _D2R, self._pr, self._pd,
                            self.parallax_mas * 1e-3, self.radial_velocity_km_s, ast)
        aob, zob, *_ = erfa.atioq(ri, di, ast)
        el = s.observed_el_rad(math.pi / 2 - np.asarray(zob, dtype=float))
        return np.asarray(aob, dtype=float), el


# --- solar-system bodies ---------------------------------------------------------------------

#: bodies of :class:`BodySource` (their centres)
BODIES = ("sun", "moon", "mercury", "venus", "mars", "jupiter", "saturn", "uranus", "neptune")
_PLAN94 = {"mercury": 1, "venus": 2, "mars": 4, "jupiter": 5, "saturn": 6, "uranus": 7,
           "neptune": 8}
AU_KM = 149597870.7
_C_AU_DAY = SPEED_OF_LIGHT_KM_S * _DAY_S / AU_KM


class BodySource(SkySource):
    """The Sun, the Moon or a major planet: topocentric apparent az/el of its centre.

    Ephemerides: ERFA's ``epv00`` (the Earth, barycentric and heliocentric), ``plan94``
    (planets, heliocentric, Simon et al. 1994, J2000 mean equator: 0.023 arcsec from the
    GCRS; ERFA's comparison with DE200 over 1960-2025 gives rms 334-564 000 km, seen from the
    Earth under 10 arcsec for Mercury, Venus and Neptune, 23-40 arcsec = 6-11 mdeg for
    Jupiter, Saturn and Uranus, and about 97 arcsec = 27 mdeg at worst for Mars and Jupiter at
    opposition) and ``moon98`` (the Moon, geocentric; Meeus: 2.9 arcsec rms, 18 worst). The
    pipeline is far better than these (below); a JPL ephemeris comes in as a predicts file.
    The
    direction is the body where it was when the light left it (light time, iterated) seen from
    the site where it is at reception (topocentric: the Moon's parallax is up to 0.95 deg),
    deflected by the Sun (``erfa.ld``; not for the Sun itself), with the aberration of the
    site's barycentric velocity (annual + diurnal, ``erfa.ab``), rotated to the site's
    horizon through ``erfa.c2t06a`` (IAU 2006/2000A, ERA with UT1 = UTC + dut1, polar motion);
    then the site's ray-traced refraction (``refraction``). TT from UTC through
    ``erfa.utctai``; TDB = TT (1.7 ms at most: 2 m of lunar motion). Rates and accelerations:
    the base class's differences. Against astropy's ``get_body`` / ``AltAz`` (its own
    light time, topocentric geometry and Earth orientation on the same ERFA ephemerides and
    the same Earth orientation data; deflection and aberration are the same ERFA calls) within
    0.007 arcsec for every body over a day at DSS-14 (test_bodies.py). Windows outside
    1900-2100 are refused (:meth:`check_window`).
    """

    name = "body"
    _H_S = 1.0

    def __init__(self, body: str, site: Site, epoch, refraction: bool = True,
                 name: str | None = None):
        key = str(body).strip().lower()
        if key not in BODIES:
            raise ValueError(f"body must be one of {', '.join(BODIES)} (got {body!r})")
        if not isinstance(site, Site):
            raise ValueError("BodySource needs a Site")
        super().__init__(epoch, site)
        self.body = key
        self.refraction = bool(refraction)
        self.name = name or key

    #: the years the ephemerides are stated for (epv00: 1900-2100; ERFA's accuracy figures
    #: of plan94 and moon98 end there too): JD of 1900-01-01 and 2100-01-01
    VALID_JD = (2415020.5, 2488069.5)

    def check_window(self, t0_s: float, t1_s: float) -> str | None:
        j1, j2 = self.jd(np.array([t0_s, t1_s], dtype=float))
        jd = j1 + j2
        if jd[0] < self.VALID_JD[0] or jd[1] > self.VALID_JD[1]:
            return (f"{self.body}: the window lies outside 1900-2100, the years ERFA's "
                    "ephemerides (epv00, plan94, moon98) are stated for")
        return None

    def _times(self, t):
        """``(tt1, tt2, ut1_1, ut1_2)`` of the (finite: topocentric_gcrs_au checks) times ``t``;
        ValueError outside 1900-2100 (review helper-91: a Moon at t = -1e12 s came out)."""
        t = np.asarray(t, dtype=float)
        u1, u2 = self.jd_uniform(t)                   # UT1 = UTC + DUT1, continuous
        jd = u1 + u2
        if np.any((jd < self.VALID_JD[0]) | (jd > self.VALID_JD[1])):
            raise ValueError(f"{self.body}: a time outside 1900-2100, the years ERFA's "
                             "ephemerides (epv00, plan94, moon98) are stated for")
        tai1, tai2 = self.tai(t)
        tai1 = np.full_like(tai2, tai1)
        tt1, tt2 = erfa.taitt(tai1, tai2)
        return tt1, tt2, u1, u2 + self.site.dut1_s / _DAY_S

    def _helio_au(self, tt1, tt2):
        """Heliocentric position of a planet (AU) at TT (TDB)."""
        return erfa.plan94(tt1, tt2, _PLAN94[self.body])["p"]

    #: the slowly varying parts (the Earth's ephemeris, precession-nutation) are computed once
    #: per chunk of this many seconds and carried to each time (see topocentric_gcrs_au)
    CHUNK_S = 20.0

    def _chunks(self, keys: np.ndarray) -> dict:
        """Per chunk k (t = k CHUNK_S): the Earth's heliocentric position and velocity, its
        barycentric velocity, the Sun's barycentric velocity (AU, AU/day) and the GCRS->CIRS
        matrix (``erfa.c2i06a``); cached."""
        if not hasattr(self, "_chunk_cache"):
            self._chunk_cache = {}
        cache = self._chunk_cache
        new = [int(k) for k in np.unique(keys) if int(k) not in cache]
        if new:
            tt1, tt2, _, _ = self._times(np.asarray(new, dtype=float) * self.CHUNK_S)
            pvh, pvb = erfa.epv00(tt1, tt2)
            rc2i = erfa.c2i06a(tt1, tt2)
            if len(cache) + len(new) > 20000:
                _evict_except(cache, {int(k) for k in keys})     # (as in CelestialSource)
            for i, k in enumerate(new):
                cache[k] = (pvh["p"][i], pvh["v"][i], pvb["v"][i], pvb["v"][i] - pvh["v"][i],
                            rc2i[i])
        return cache

    def topocentric_gcrs_au(self, t_s, chunk=None):
        """``(q, obs_v, obs_helio, rc2t)``: the natural (light-time) vector site -> body in the
        GCRS (AU, n x 3), the site's barycentric velocity (AU/day), its heliocentric position
        (AU) and the GCRS -> ITRS matrices.

        The Earth's ephemeris (``epv00``) and the precession-nutation (``c2i06a``) are taken
        at the start of each CHUNK_S (``chunk``: the chunk of each time, default its own),
        the Earth carried on with its velocity (its acceleration leaves 1.2 m in 20 s) and
        precession-nutation held (3e-5 arcsec); the Earth rotation angle and the bodies'
        ephemerides are evaluated at each time. Light time: the body where it was at t - tau,
        the site (and the Sun, 13 m/s about the barycentre) where they are at t."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float)).ravel()
        if not np.all(np.isfinite(t)):      # (before the chunks: reviews helper-91, 93)
            raise ValueError(f"{self.body}: a time that is not finite")
        k = np.asarray(np.floor(t / self.CHUNK_S) if chunk is None else chunk,
                       dtype=np.int64).ravel()
        cache = self._chunks(k)
        uniq, inv = np.unique(k, return_inverse=True)
        parts = [np.array([cache[int(j)][m] for j in uniq])[inv] for m in range(5)]
        earth_h0, earth_hv, earth_v, sun_v, rc2i = parts
        dd = (t - k * self.CHUNK_S) / _DAY_S
        earth_h = earth_h0 + earth_hv * dd[:, None]
        tt1, tt2, u1, u2 = self._times(t)
        s = self.site
        # GCRS -> ITRS: polar motion x Earth rotation angle x (GCRS -> CIRS), as c2t06a
        rc2t = np.einsum("ij,njk->nik", s.pom, erfa.rz(erfa.era00(u1, u2), rc2i))
        # the site in the GCRS: its ITRS position and rotation velocity through the transpose
        r_itrs = s.itrs_m / (1000.0 * AU_KM)
        v_itrs = EARTH_ROTATION_RAD_S * _DAY_S * np.array([-r_itrs[1], r_itrs[0], 0.0])
        r_obs = np.einsum("nji,j->ni", rc2t, r_itrs)
        v_obs = np.einsum("nji,j->ni", rc2t, v_itrs)
        tau = np.zeros(len(t))
        for _ in range(3):          # light time: 1.3 s (Moon) to 4 h (Neptune)
            d = tau / _DAY_S
            if self.body == "sun":
                q = -earth_h - r_obs - sun_v * d[:, None]
            elif self.body == "moon":
                q = erfa.moon98(tt1, tt2 - d)["p"] - earth_v * d[:, None] - r_obs
            else:
                q = self._helio_au(tt1, tt2 - d) - sun_v * d[:, None] - earth_h - r_obs
            tau = np.linalg.norm(q, axis=1) / _C_AU_DAY * _DAY_S
        return q, earth_v + v_obs, earth_h + r_obs, rc2t

    def _stencil_azel_rad(self, t, offs):
        # every point of a sample's stencil with the sample's own chunk (no step between two
        # chunks inside a difference)
        anchor = np.repeat(np.floor(t / self.CHUNK_S), len(offs))
        return self._azel_rad((t[:, None] + offs[None, :]).ravel(), anchor)

    def _azel_rad(self, t, chunk=None):
        shape = np.shape(t)
        q, v, obs_h, rc2t = self.topocentric_gcrs_au(t, chunk)
        dist = np.linalg.norm(q, axis=1)
        p = q / dist[:, None]
        em = np.linalg.norm(obs_h, axis=1)
        e = obs_h / em[:, None]
        if self.body != "sun":      # deflection by the Sun's gravity (ERFA's limiter 1e-6)
            qh = q + obs_h
            qn = qh / np.linalg.norm(qh, axis=1)[:, None]
            p = erfa.ld(1.0, p, qn, e, em, 1e-6)
        vc = v / _C_AU_DAY
        bm1 = np.sqrt(1.0 - np.sum(vc * vc, axis=1))
        p = erfa.ab(p, vc, em, bm1)
        p_itrs = np.einsum("nij,nj->ni", rc2t, p)
        enu = p_itrs @ self.site.enu.T
        az = np.arctan2(enu[:, 0], enu[:, 1])
        el = np.arctan2(enu[:, 2], np.hypot(enu[:, 0], enu[:, 1]))
        if self.refraction:
            el = self.site.observed_el_rad(el)
        if len(shape) > 1:
            az, el = az.reshape(shape), el.reshape(shape)
        return az, el


#: the Sun's apparent motion across the sky, at most (deg/s)
_SUN_RATE_DEG_S = 15.0 / 3600.0


def sun_separation_deg(site: Site, epoch, t_s, az_deg, el_deg) -> np.ndarray:
    """Angle (deg) between the az/el directions at ``t_s`` (s after ``epoch``) and the Sun's
    observed (refracted) direction from ``site``."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    saz, sel = BodySource("sun", site, epoch).position(t)
    return np.degrees(erfa.seps(np.radians(saz), np.radians(sel),
                                np.radians(np.asarray(az_deg, dtype=float)),
                                np.radians(np.asarray(el_deg, dtype=float))))


def sun_path_separation_deg(site: Site, epoch, t_s, az_deg, el_deg) -> tuple:
    """``(sep, seg)``: the Sun's separation (deg) at each sample of the path ``az_deg,
    el_deg`` at ``t_s`` (s after ``epoch``), and the closest it comes along each segment
    between two samples, taken as a great-circle arc with the Sun where it is at the
    segment's start (it moves 0.004 deg/s at most): the distance to the arc's great circle
    where the foot of the perpendicular lies on the arc, else the nearer end. (Half a step
    off both samples read an antenna that speeds up sideways past the Sun, or straight away
    from it, as coming closer: audit helper-106.)"""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    az = np.atleast_1d(np.asarray(az_deg, dtype=float))
    el = np.atleast_1d(np.asarray(el_deg, dtype=float))
    saz, sel = BodySource("sun", site, epoch).position(t)
    sep = np.degrees(erfa.seps(np.radians(saz), np.radians(sel), np.radians(az),
                               np.radians(el)))
    if len(t) < 2:
        return sep, np.zeros(0)
    p = erfa.s2c(np.radians(az[:-1]), np.radians(el[:-1]))        # unit vectors
    q = erfa.s2c(np.radians(az[1:]), np.radians(el[1:]))
    s = erfa.s2c(np.radians(saz[:-1]), np.radians(sel[:-1]))
    n = np.cross(p, q)
    norm = np.linalg.norm(n, axis=-1)
    seg = np.minimum(sep[:-1], sep[1:])
    ok = norm > 1e-12                       # (a segment of zero length: its ends)
    n_hat = n[ok] / norm[ok, None]
    sn = np.einsum('ij,ij->i', s[ok], n_hat)
    foot = s[ok] - sn[:, None] * n_hat
    on_arc = ((np.einsum('ij,ij->i', np.cross(p[ok], foot), n_hat) >= 0.0)
              & (np.einsum('ij,ij->i', np.cross(foot, q[ok]), n_hat) >= 0.0)
              & (np.einsum('ij,ij->i', foot, p[ok] + q[ok]) > 0.0))
    d = np.degrees(np.arcsin(np.clip(np.abs(sn), 0.0, 1.0)))
    seg_ok = seg[ok]
    seg_ok[on_arc] = np.minimum(seg_ok[on_arc], d[on_arc])
    seg[ok] = seg_ok
    return sep, seg


def sun_avoidance_reason(site: Site, epoch, t_s, az_deg, el_deg, zone_deg: float) -> str | None:
    """Why the commands ``az_deg, el_deg`` at the times ``t_s`` (s after ``epoch``, in time
    order) must not be used: they come within ``zone_deg`` of the Sun (a large dish focuses
    sunlight on its subreflector and feeds), at the first such time (UTC); None if they stay
    out (or ``zone_deg`` is 0). Between two samples the command may pass closer than either:
    each sample counts as inside when its separation less half the angle to its farther
    neighbour (the command's step and the Sun's) is inside (a fast pass on a coarse grid
    steps degrees). Only commanded points are checked, not the path a slew takes to them."""
    if not zone_deg > 0.0:
        return None
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    az = np.atleast_1d(np.asarray(az_deg, dtype=float))
    el = np.atleast_1d(np.asarray(el_deg, dtype=float))
    sep = sun_separation_deg(site, epoch, t, az, el)
    margin = np.zeros_like(sep)
    if len(t) > 1:              # the command's step and the Sun's (15 deg/h at most)
        step = np.degrees(erfa.seps(np.radians(az[:-1]), np.radians(el[:-1]),
                                    np.radians(az[1:]), np.radians(el[1:])))
        step = step + _SUN_RATE_DEG_S * np.abs(np.diff(t))
        margin[:-1] = step
        margin[1:] = np.maximum(margin[1:], step)
        margin *= 0.5
    inside = np.flatnonzero(sep - margin < zone_deg)
    if not inside.size:
        return None
    k = int(inside[0])
    j1, j2 = epoch_to_jd(epoch)
    y, mo, d, hmsf = erfa.d2dtf("UTC", 0, j1, j2 + t[k] / _DAY_S)
    when = f"{int(y):04d}-{int(mo):02d}-{int(d):02d} {int(hmsf[0]):02d}:{int(hmsf[1]):02d} UTC"
    return (f"the command comes within {float(np.min(sep)):.2f} deg of the Sun "
            f"(sun_avoidance_deg {zone_deg:g}), first at {when} (t = {t[k]:.0f} s, "
            f"{float(sep[k]):.2f} deg): another time or target, or a shorter track_window_s "
            "if that is later in the window")


# --- fixed ---------------------------------------------------------------------------------

class FixedSource(SkySource):
    """Fixed az/el direction (zero rate): a test tower, stow, a slew target."""

    name = "fixed"

    def __init__(self, az_deg: float, el_deg: float, epoch=2451545.0, site: Site | None = None):
        self.az_deg = _real("az_deg", az_deg, -360.0, 360.0) % 360.0
        self.el_deg = _real("el_deg", el_deg, -90.0, 90.0)
        super().__init__(epoch, site)

    def _azel_rad(self, t):
        t = np.asarray(t, dtype=float)
        return np.full_like(t, self.az_deg * _D2R), np.full_like(t, self.el_deg * _D2R)

    def evaluate(self, t_s) -> AzElState:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        z = np.zeros_like(t)
        return AzElState(t, z + self.az_deg, z + self.el_deg, z, z.copy(), z.copy(), z.copy())


# --- sampled (predicts file, tabulated) ------------------------------------------------------

class SampledSource(SkySource):
    """Time-tagged az/el (optionally rates) interpolated by a C1 Hermite (rates given) or C2
    cubic spline (scipy); analytic derivatives.  Outside the span: clamped, zero rate,
    ``out_of_coverage=True``."""

    name = "sampled"
    MIN_ROWS = 4

    def __init__(self, t_s, az_deg, el_deg, az_rate_deg_s=None, el_rate_deg_s=None,
                 epoch=2451545.0, site: Site | None = None, max_gap_s: float | None = None,
                 source: str = "<arrays>", row_lines: Sequence[int] | None = None):
        # ``row_lines``: the file line of each row (from_lines), named in the errors beside
        # the row number (rows after comments and a header were counted, not their lines)
        def rn(i: int) -> str:
            i = int(i)
            if row_lines is not None and 0 <= i < len(row_lines):
                return f"row {i + 1} (line {row_lines[i]})"
            return f"row {i + 1}"
        t = np.asarray(t_s, dtype=float)
        az = np.asarray(az_deg, dtype=float)
        el = np.asarray(el_deg, dtype=float)
        cols = [("time", t), ("az_deg", az), ("el_deg", el)]
        rates = az_rate_deg_s is not None or el_rate_deg_s is not None
        if rates:
            if az_rate_deg_s is None or el_rate_deg_s is None:
                raise ValueError(f"{source}: give both az and el rates or neither")
            azr = np.asarray(az_rate_deg_s, dtype=float)
            elr = np.asarray(el_rate_deg_s, dtype=float)
            cols += [("az_rate_deg_s", azr), ("el_rate_deg_s", elr)]
        if any(c.ndim != 1 or len(c) != len(t) for _, c in cols):
            raise ValueError(f"{source}: columns must be 1-D and of equal length")
        if len(t) < self.MIN_ROWS:
            raise ValueError(f"{source}: need at least {self.MIN_ROWS} rows (got {len(t)})")
        for nm, c in cols:
            bad = np.flatnonzero(~np.isfinite(c))
            if bad.size:
                raise ValueError(f"{source}: {nm} is not finite at {rn(bad[0])}")
        d = np.diff(t)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = bad[0]
            raise ValueError(f"{source}: times must be strictly increasing ({rn(i + 1)}, "
                             f"t = {t[i + 1]:.3f} s, follows t = {t[i]:.3f} s)")
        # the predicts table's row-spacing checks (a duplicated seam row 2 ms after another,
        # 1 mdeg off, swung the spline 84 mdeg off the path: audit helper-134)
        check_row_spacing(d, np.unwrap(az, period=360.0), el, source, rn,
                          PredictsTable.MIN_STEP_S, PredictsTable.MIN_STEP_FRACTION)
        if max_gap_s is None:
            max_gap_s = 2.5 * float(np.median(d))
        max_gap_s = _real("max_gap_s", max_gap_s, 0.0)
        bad = np.flatnonzero(d > max_gap_s * (1 + 1e-9))
        if bad.size:
            i = bad[0]
            raise ValueError(f"{source}: gap of {d[i]:.3f} s between {rn(i)} and {rn(i + 1)} "
                             f"(t = {t[i]:.3f} .. {t[i + 1]:.3f} s) exceeds max_gap_s = "
                             f"{max_gap_s:.3f} s")
        for nm, c, lo, hi in (("az_deg", az, -360.0, 720.0), ("el_deg", el, -90.0, 90.0)):
            bad = np.flatnonzero((c < lo) | (c > hi))
            if bad.size:
                raise ValueError(f"{source}: {nm} = {float(c[bad[0]]):g} at {rn(bad[0])} "
                                 "is outside "
                                 f"[{lo}, {hi}]")
        if rates:
            for nm, c in cols[3:]:
                bad = np.flatnonzero(np.abs(c) > 50.0)
                if bad.size:
                    raise ValueError(f"{source}: {nm} = {float(c[bad[0]]):g} at {rn(bad[0])} "
                                     "exceeds 50 deg/s")
        super().__init__(epoch, site)
        self.source = source
        self.max_gap_s = max_gap_s
        self.t_start_s, self.t_end_s = float(t[0]), float(t[-1])
        azu = np.unwrap(az, period=360.0)
        if rates:
            self._sp = CubicHermiteSpline(t, np.column_stack([azu, el]),
                                          np.column_stack([azr, elr]), axis=0)
        else:
            self._sp = CubicSpline(t, np.column_stack([azu, el]), axis=0)
        self._d1 = self._sp.derivative(1)
        self._d2 = self._sp.derivative(2)
        self.has_rates = rates

    def covers(self, t_s: float) -> bool:
        return self.t_start_s <= t_s <= self.t_end_s

    def check_coverage(self, t0_s: float, t1_s: float) -> str | None:
        """None if ``[t0_s, t1_s]`` is inside the table's span, else the reason."""
        if t0_s < self.t_start_s or t1_s > self.t_end_s:
            return (f"{self.source}: window {t0_s:.1f}..{t1_s:.1f} s not covered by the predicts "
                    f"({self.t_start_s:.1f}..{self.t_end_s:.1f} s after the epoch)")
        return None

    def check_window(self, t0_s: float, t1_s: float) -> str | None:
        """None if the planning window ``[t0_s, t1_s]`` overlaps the table's span (it is
        planned over the overlap, :meth:`clip_window`), else the reason. A window the table
        did not wholly cover was refused: a pass loaded 5 minutes early, a table shorter than
        the window, the last re-plan before a table's end (its tail held, not tracked: audit
        helper-134); as a real target, the antenna waits at the first row instead."""
        if t1_s <= self.t_start_s or t0_s >= self.t_end_s:
            when = "ended" if t0_s >= self.t_end_s else "starts"
            return (f"{self.source}: window {t0_s:.1f}..{t1_s:.1f} s and the predicts "
                    f"({self.t_start_s:.1f}..{self.t_end_s:.1f} s after the epoch) do not "
                    f"overlap (the table {when} outside it)")
        return None

    def clip_window(self, t0_s: float, t1_s: float) -> tuple[float, float]:
        """The part of ``[t0_s, t1_s]`` inside the table's span (the planning window; before
        it the plan holds the first row, after it the last, out of coverage)."""
        return max(t0_s, self.t_start_s), min(t1_s, self.t_end_s)

    def _azel_rad(self, t):
        t = np.clip(np.asarray(t, dtype=float), self.t_start_s, self.t_end_s)
        p = self._sp(t)
        return p[..., 0] * _D2R, p[..., 1] * _D2R

    def evaluate(self, t_s) -> AzElState:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        tc = np.clip(t, self.t_start_s, self.t_end_s)
        inside = (t >= self.t_start_s) & (t <= self.t_end_s)
        p, v, a = self._sp(tc), self._d1(tc) * inside[:, None], self._d2(tc) * inside[:, None]
        return AzElState(t, p[:, 0] % 360.0, p[:, 1], v[:, 0], v[:, 1], a[:, 0], a[:, 1])

    def sample(self, t_s: float) -> TrajectorySample:
        s = self.evaluate([t_s]).sample(0)
        s.out_of_coverage = not self.covers(t_s)
        return s


class PredictsSource(SampledSource):
    """DSN-style predicts file (see the module docstring for the format)."""

    name = "predicts"

    @classmethod
    def from_file(cls, path, epoch=None, site: Site | None = None,
                  max_gap_s: float | None = None,
                  relative_origin_s: float = 0.0) -> "PredictsSource":
        from .files import read_text_lines
        path = os.fspath(path)
        lines = read_text_lines(path, "predicts file")
        return cls.from_lines(lines, epoch=epoch, site=site, max_gap_s=max_gap_s, source=path,
                              relative_origin_s=relative_origin_s)

    @classmethod
    def from_lines(cls, lines: Iterable[str], epoch=None, site: Site | None = None,
                   max_gap_s: float | None = None, source: str = "<text>",
                   relative_origin_s: float = 0.0) -> "PredictsSource":
        """The table of ``lines``. Times in seconds count from ``relative_origin_s`` after
        the epoch (negative: the table's time 0 is before it; a node re-plans a table timed
        from its first load with the epoch now, audit helper-134); UTC times are the SI
        seconds from the epoch (TAI)."""
        relative_origin_s = _real("relative_origin_s", relative_origin_s)
        rows: list[list[str]] = []
        linenos: list[int] = []
        ncols = None
        for lineno, raw in enumerate(lines, start=1):
            s = raw.strip()
            if not s or s.startswith("#"):
                continue
            fields_ = [c.strip() for c in (next(csv.reader([s])) if "," in s else s.split())]
            if not rows and not _is_number(fields_[1] if len(fields_) > 1 else ""):
                continue  # header line (e.g. "time, az_deg, el_deg")
            if len(fields_) not in (3, 5):
                raise ValueError(f"{source}:{lineno}: expected 3 or 5 columns (time, az_deg, "
                                 f"el_deg[, az_rate_deg_s, el_rate_deg_s]), got {len(fields_)}")
            if ncols is None:
                ncols = len(fields_)
            elif len(fields_) != ncols:
                raise ValueError(f"{source}:{lineno}: {len(fields_)} columns, earlier rows "
                                 f"have {ncols}")
            rows.append(fields_)
            linenos.append(lineno)
        if not rows:
            raise ValueError(f"{source}: no data rows")
        absolute = not _is_number(rows[0][0])
        t: list[float] = []
        vals: list[list[float]] = []
        jd0 = tai0 = None
        for f_, ln in zip(rows, linenos):
            try:
                if absolute:
                    j1, j2 = parse_time_utc(f_[0])
                    if jd0 is None:
                        jd0 = epoch_to_jd(epoch) if epoch is not None else (j1, j2)
                        tai0 = _utc_to_tai(*jd0)
                    # SI seconds after the epoch, from TAI (SkySource.tai's time): the
                    # difference of ERFA's quasi-JDs, whose leap-second day has 86 401 s,
                    # put the rows of that day up to 1 s early (audit helper-134; the same
                    # as audit helper-85 for the epoch of a SkySource)
                    a1, a2 = _utc_to_tai(j1, j2)
                    t.append(((a1 - tai0[0]) + (a2 - tai0[1])) * _DAY_S)
                else:
                    t.append(float(f_[0]) + relative_origin_s)
                vals.append([float(c) for c in f_[1:]])
            except ValueError as exc:
                raise ValueError(f"{source}:{ln}: malformed row {','.join(f_)!r}: {exc}") from None
        v = np.array(vals)
        if epoch is None:
            epoch = jd0 if jd0 is not None else 2451545.0
        rates = (v[:, 2], v[:, 3]) if v.shape[1] == 4 else (None, None)
        return cls(np.round(np.array(t), 6), v[:, 0], v[:, 1], *rates, epoch=epoch, site=site,
                   max_gap_s=max_gap_s, source=source, row_lines=linenos)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def tabulate(source: SkySource, t0_s: float, t1_s: float, step_s: float = 10.0
             ) -> SampledSource:
    """Exact source positions AND rates on a grid -> Hermite spline (fast batch evaluation).

    Interpolation error ~ step^4 |f''''|/384: for a sidereal source at 10 s steps far below
    1 udeg (checked in the tests against the exact source)."""
    n = max(4, int(math.ceil((t1_s - t0_s) / step_s)) + 1)
    t = np.linspace(t0_s, t1_s, n)
    st = source.evaluate(t)
    out = SampledSource(t, np.unwrap(st.az_deg, period=360.0), st.el_deg, st.az_rate_deg_s,
                        st.el_rate_deg_s, epoch=source.epoch_jd, site=source.site,
                        max_gap_s=step_s * 1.01, source=f"tabulated {source.name}")
    out.name = source.name
    return out


# ------------------------------------------------------------------------------------------
# factory
# ------------------------------------------------------------------------------------------

SOURCE_TYPES = ("tle", "celestial", "body", "fixed", "predicts") + tuple(
    p for p in TEST_PROFILE_NAMES if p not in ("fixed", "predicts"))


def make_source(source_type: str, site: Site | None = None, epoch=None, **params):
    """Build a source (or a built-in test profile) by name; ValueError with a reason.

    ``tle``: ``tle_line1``, ``tle_line2`` (+ ``refraction``); ``celestial``: ``ra_deg``,
    ``dec_deg`` (+ proper motion etc.); ``body``: ``body`` (:data:`BODIES`); ``fixed``:
    ``az_deg``, ``el_deg``; ``predicts``:
    ``predicts_file`` (+ ``max_gap_s``); other names go to :func:`trajectory.make_profile`.
    """
    key = str(source_type).strip().lower()
    try:
        if key == "tle":
            if site is None:
                raise ValueError("source tle needs a site")
            l1, l2 = params.pop("tle_line1", ""), params.pop("tle_line2", "")
            return TleSource(l1, l2, site, epoch=epoch, **params)
        if key == "celestial":
            if site is None or epoch is None:
                raise ValueError("source celestial needs a site and an epoch")
            return CelestialSource(params.pop("ra_deg"), params.pop("dec_deg"), site, epoch,
                                   **params)
        if key == "body":
            if site is None or epoch is None:
                raise ValueError("source body needs a site and an epoch")
            return BodySource(params.pop("body"), site, epoch, **params)
        if key == "fixed":
            return FixedSource(params.pop("az_deg", 0.0), params.pop("el_deg", 45.0),
                               **({"epoch": epoch} if epoch is not None else {}), site=site,
                               **params)
        if key == "predicts":
            path = params.pop("predicts_file", params.pop("path", ""))
            if not path:
                raise ValueError("source predicts needs predicts_file")
            return PredictsSource.from_file(path, epoch=epoch, site=site, **params)
        if key in TEST_PROFILE_NAMES:
            return make_profile(key, **params)
    except (TypeError, KeyError) as exc:
        raise ValueError(f"bad parameters for source {key!r}: {exc}") from None
    raise ValueError(f"unknown source_type {source_type!r} (valid: {', '.join(SOURCE_TYPES)})")
