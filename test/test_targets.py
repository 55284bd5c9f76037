"""Targets (core.targets) against the libraries' own results: sgp4 + site transform, erfa.atco13."""
import math
import warnings

import erfa
import numpy as np
import pytest
from sgp4.api import Satrec

from antenna_pointing.core.wrap import great_circle_deg
from antenna_pointing.core.targets import (DSS14, CelestialSource, FixedSource, PredictsSource,
                                           SampledSource, Site, TleSource, check_tle, tle_checksum,
                                           epoch_to_jd, format_tle, make_source,
                                           parse_time_utc, refract_el_rad, tabulate)
from antenna_pointing.core.scenarios_targets import LEO_EPOCH, LEO_TLE

warnings.filterwarnings("ignore", category=erfa.ErfaWarning)

MDEG = 1e-3


@pytest.fixture(scope="module")
def site():
    return Site(**DSS14)


@pytest.fixture(scope="module")
def tle(site):
    return TleSource(*LEO_TLE, site, epoch=LEO_EPOCH, refraction=False)


def _reference_azel(line1, line2, site, jd1, jd2, light_time=True):
    """Independent route, in the inertial TEME frame: the site taken there (erfa.pom00 and
    R3(GMST82) with erfa.rz, transposed), the light time iterated to convergence against the
    satellite's sgp4 position, the diurnal aberration of the site's inertial velocity
    w z x r_site (first order); then back to ITRS -> meridian frame (erfa.rz(lon)) -> hour
    angle/dec -> erfa.hd2ae(phi)."""
    c = 299792.458
    sat = Satrec.twoline2rv(line1, line2)
    gst = erfa.gmst82(jd1, jd2 + site.dut1_s / 86400.0)
    to_itrs = erfa.rxr(erfa.pom00(site.xp_arcsec * math.pi / 648000,
                                  site.yp_arcsec * math.pi / 648000, 0.0),
                       erfa.rz(gst, erfa.ir()))
    xyz = np.asarray(erfa.gd2gc(1, math.radians(site.lon_deg), math.radians(site.lat_deg),
                                site.height_m)) / 1000.0
    site_teme = erfa.trxp(to_itrs, xyz)
    tau = 0.0
    for _ in range(4 if light_time else 1):
        e, r, _ = sat.sgp4(jd1, jd2 - tau / 86400.0)
        assert e == 0
        rho_teme = np.array(r) - site_teme
        tau = np.linalg.norm(rho_teme) / c
    v_site = 7.292115146706979e-5 * np.array([-site_teme[1], site_teme[0], 0.0])
    u = rho_teme / np.linalg.norm(rho_teme) + (v_site / c if light_time else 0.0)
    rho = erfa.rxp(erfa.rz(math.radians(site.lon_deg), erfa.ir()), erfa.rxp(to_itrs, u))
    ha = -math.atan2(rho[1], rho[0])
    dec = math.atan2(rho[2], math.hypot(rho[0], rho[1]))
    az, el = erfa.hd2ae(ha, dec, math.radians(site.lat_deg))
    return math.degrees(az) % 360.0, math.degrees(el)


@pytest.mark.parametrize("t_s", [540.0, 800.0, 905.0, 921.3, 940.0, 1100.0, 1290.0, 3000.0])
def test_tle_azel_equals_sgp4_plus_site_transform(tle, site, t_s):
    """To 1e-3 mdeg (measured 2e-5): the light time and aberration included; without them
    (the geometric direction, as before) the pass is 1.4 mdeg off at its fastest."""
    s = tle.sample(t_s)
    j1, j2 = tle.jd(t_s)
    az, el = _reference_azel(*LEO_TLE, site, j1, float(j2))
    d_az = (s.az_deg - az + 180.0) % 360.0 - 180.0
    assert abs(d_az) * math.cos(math.radians(el)) < 1e-3 * MDEG
    assert abs(s.el_deg - el) < 1e-3 * MDEG


def test_tle_light_time_is_applied(tle):
    """The signal received at t left the satellite tau = range / c earlier (3-10 ms on a LEO):
    the commanded direction differs from the geometric one by up to 1.4 mdeg on the pass."""
    t = np.arange(560.0, 1280.0, 5.0)
    az, el = tle.position(t)
    geo = [_reference_azel(*LEO_TLE, tle.site, *(lambda j: (j[0], float(j[1])))(tle.jd(x)),
                           light_time=False) for x in t]
    d = 1000 * great_circle_deg(az, el, np.array([g[0] for g in geo]),
                                np.array([g[1] for g in geo]))
    assert 1.0 < np.max(d) < 2.0, np.max(d)


def test_tle_with_polar_motion_and_dut1():
    site = Site(**{**DSS14, "dut1_s": 0.3, "xp_arcsec": 0.2, "yp_arcsec": 0.35})
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH, refraction=False)
    for t in (700.0, 1000.0):
        j1, j2 = src.jd(t)
        az, el = _reference_azel(*LEO_TLE, site, j1, float(j2))
        s = src.sample(t)
        assert abs(((s.az_deg - az + 180) % 360 - 180) * math.cos(math.radians(el))) < 1e-3 * MDEG
        assert abs(s.el_deg - el) < 1e-3 * MDEG


def _fd(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_tle_rates_and_accels_equal_finite_differences(tle):
    t = np.arange(560.0, 1280.0, 3.7)
    st = tle.evaluate(t)
    h = 0.01
    azp = lambda x: np.unwrap(np.degrees(tle._azel_rad(x)[0]), period=360)  # noqa: E731
    elp = lambda x: np.degrees(tle._azel_rad(x)[1])  # noqa: E731
    a2 = np.unwrap(np.stack([azp(t - h), azp(t + h)]), axis=0, period=360)
    az_fd = (a2[1] - a2[0]) / (2 * h)
    el_fd = _fd(elp, t, h)
    scale_az = np.max(np.abs(st.az_rate_deg_s))
    assert np.max(np.abs(st.az_rate_deg_s - az_fd)) < 1e-5 * scale_az + 1e-7
    assert np.max(np.abs(st.el_rate_deg_s - el_fd)) < 1e-6
    # accelerations: finite differences of the exact positions (second difference)
    hh = 0.05
    a_el = (elp(t + hh) - 2 * elp(t) + elp(t - hh)) / hh ** 2
    assert np.max(np.abs(st.el_accel_deg_s2 - a_el)) < 1e-4
    a3 = np.unwrap(np.stack([azp(t - hh), azp(t), azp(t + hh)]), axis=0, period=360)
    a_az = (a3[2] - 2 * a3[1] + a3[0]) / hh ** 2
    assert np.max(np.abs(st.az_accel_deg_s2 - a_az)) < 2e-3 * np.max(np.abs(a_az)) + 1e-5


def _ray_traced_refraction_rad(site, el_obs_rad):
    """Refraction of an exponential atmosphere (ERFA's own surface refractivity and scale
    height, eraRefco's radio formula) by the Bouguer invariant n r cos(el) = const, integrated
    over height: an independent reference (audit of 2026-12-23)."""
    from scipy.integrate import quad
    p, tc, rh = site.effective_pressure_hpa, site.temperature_c, site.relative_humidity
    t = tc + 273.15
    ps = 10.0 ** ((0.7859 + 0.03477 * tc) / (1.0 + 0.00412 * tc)) * (
        1.0 + p * (4.5e-6 + 6e-10 * tc * tc))
    pw = rh * ps / (1.0 - (1.0 - rh) * ps / p)
    gamma = (77.6890e-6 * p - (6.3938e-6 - 0.375463 / t) * pw) / t
    R0 = 6371.0 + site.height_m / 1000.0
    H = 4.4474e-6 * t * R0
    k = (1 + gamma) * R0 * math.cos(el_obs_rad)

    def f(x):                                   # h = x^2 km
        h = x * x
        n = 1 + gamma * math.exp(-h / H)
        q = n * n * (R0 + h) ** 2 - k * k
        return 0.0 if q <= 0 else gamma / H * math.exp(-h / H) * k / (n * math.sqrt(q)) * 2 * x
    return quad(f, 0.0, math.sqrt(120.0), limit=400, epsabs=1e-14)[0]


def test_refraction_is_ray_traced_to_the_horizon(site):
    """The site's refraction (PAL's ray trace) against an independent ray trace, and ERFA's
    A tan z + B tan^3 z (what atco13 uses) beside it: alike above 20 deg; below 10 deg ERFA's
    reads too little (2.8 mdeg at 6 deg, 51 at 3 deg, and below 2.9 deg a constant 0.19 deg),
    the ray trace does not.  A TLE target's observed elevation is the same refraction."""
    for el_o in (45.0, 20.0, 10.0, 8.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0):
        eo = math.radians(el_o)
        ray = _ray_traced_refraction_rad(site, eo)
        eg = eo - ray
        ours = math.degrees(site.observed_el_rad(np.array([eg]))[0] - eg)
        erfa_r = math.degrees(refract_el_rad(np.array([eg]), site.refa, site.refb)[0] - eg)
        ray = math.degrees(ray)
        if el_o >= 20.0:
            assert abs(ours - erfa_r) < 0.01 * MDEG and abs(ours - ray) < 0.05 * MDEG
        else:       # the two ray traces: 0.5 mdeg at 6 deg, 10 % of the refraction at 0 deg
            assert abs(ours - ray) < max(0.5 * MDEG, 0.1 * ray), (el_o, ours, ray)
            if el_o <= 6.0:
                assert abs(erfa_r - ray) > 4 * abs(ours - ray), (el_o, ours, erfa_r, ray)
    # the rate by the chain rule; pressure 0: none
    eg = np.radians([2.0, 5.0, 30.0])
    obs, rate = site.observed_el_rad(eg, np.ones(3))
    d = 1e-6
    fd = (site.observed_el_rad(eg + d) - site.observed_el_rad(eg - d)) / (2 * d)
    np.testing.assert_allclose(rate, fd, rtol=1e-6)
    vac = Site(**{**DSS14, "pressure_hpa": 0.0})
    np.testing.assert_array_equal(vac.observed_el_rad(eg), eg)
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH, refraction=True)
    geo = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH, refraction=False)
    s, g = src.sample(700.0), geo.sample(700.0)
    assert s.el_deg == pytest.approx(math.degrees(site.observed_el_rad(math.radians(g.el_deg))),
                                     abs=1e-9)
    assert 0.005 < s.el_deg - g.el_deg < 0.7
    assert abs(s.az_deg - g.az_deg) < 1e-9


def _virgo_a(site):
    """Virgo A with catalogue motion, and erfa.atco13's (az, zenith distance) of it at t_s."""
    src = CelestialSource(187.70593, 12.39112, site, "2024-03-20T06:00:00Z",
                          pm_ra_cosdec_mas_yr=50.0, pm_dec_mas_yr=-30.0, parallax_mas=10.0,
                          radial_velocity_km_s=20.0)

    def atco13(t_s):
        j1, j2 = epoch_to_jd("2024-03-20T06:00:00Z")
        aob, zob, *_ = erfa.atco13(
            math.radians(187.70593), math.radians(12.39112),
            50.0 / math.cos(math.radians(12.39112)) * math.pi / 648e6, -30.0 * math.pi / 648e6,
            0.010, 20.0, j1, j2 + t_s / 86400, 0.0, site.lon_rad, site.lat_rad, site.height_m,
            0.0, 0.0, 0.0, 10.0, 0.5, 35700.0)       # unrefracted: the site's refraction
        return aob, math.pi / 2 - site.observed_el_rad(math.pi / 2 - zob)
    return src, atco13


def test_celestial_equals_atco13(site):
    src, atco13 = _virgo_a(site)
    for t in (0.0, 1234.5, 7200.0):
        aob, zob = atco13(t)
        s = src.sample(t)
        el = 90 - math.degrees(zob)
        assert abs(((s.az_deg - math.degrees(aob) + 180) % 360 - 180)
                   * math.cos(math.radians(el))) < MDEG
        assert abs(s.el_deg - el) < MDEG


def test_celestial_split_astrometry_equals_atco13_over_an_hour(site):
    """The per-2-s eraApco13 context (then aper13 / atciq / atioq per time) against
    erfa.atco13 at every time of an hour's 0.5-s grid: within 2e-5 mdeg; a
    sample and a batch evaluation give the same numbers."""
    src, atco13 = _virgo_a(site)
    t = np.arange(0.0, 3600.0, 0.5)
    az, el = src.position(t)
    aob, zob = atco13(t)
    err = 1000 * great_circle_deg(az, el, np.degrees(aob), 90 - np.degrees(zob))
    assert np.max(err) < 2e-5, np.max(err)
    for tk in (0.0, 9.99, 10.0, 1234.5):
        one = src.sample(tk)
        many = src.evaluate(np.array([tk - 7.0, tk, tk + 3.0])).sample(1)
        assert (one.az_deg, one.el_deg) == (many.az_deg, many.el_deg)
        assert one.az_rate_deg_s == pytest.approx(many.az_rate_deg_s, rel=1e-12)


def test_celestial_rates_equal_finite_differences_and_tabulation(site):
    src = CelestialSource(83.63308, 22.01450, site, "2024-03-20T00:00:00Z")
    t = np.linspace(0.0, 20000.0, 11)
    st = src.evaluate(t)
    h = 0.5
    a1, e1 = src.position(t + h)
    a0, e0 = src.position(t - h)
    az_fd = ((a1 - a0 + 180) % 360 - 180) / (2 * h)
    assert np.max(np.abs(st.az_rate_deg_s - az_fd)) < 1e-7
    assert np.max(np.abs(st.el_rate_deg_s - (e1 - e0) / (2 * h))) < 1e-7
    hh = 20.0
    ap, ep = src.position(t + hh)
    am, em = src.position(t - hh)
    a_el = (ep - 2 * st.el_deg + em) / hh ** 2
    assert np.max(np.abs(st.el_accel_deg_s2 - a_el)) < 1e-8
    tab = tabulate(src, 0.0, 3600.0, 10.0)
    tc = np.linspace(3.3, 3590.0, 37)
    ex, ta = src.evaluate(tc), tab.evaluate(tc)
    assert np.max(np.abs((ex.az_deg - ta.az_deg + 180) % 360 - 180)) < 1e-6
    assert np.max(np.abs(ex.el_deg - ta.el_deg)) < 1e-6
    assert np.max(np.abs(ex.az_rate_deg_s - ta.az_rate_deg_s)) < 1e-7


# ---------------------------------------------------------------------------- bad input

def _corrupt(line, col, ch):
    return line[:col] + ch + line[col + 1:]


@pytest.mark.parametrize("l1,l2,reason", [
    (_corrupt(LEO_TLE[0], 68, "0"), LEO_TLE[1], "checksum"),
    (LEO_TLE[0], _corrupt(LEO_TLE[1], 20, "9"), "checksum"),
    (LEO_TLE[0][:60], LEO_TLE[1], "69 characters"),
    (LEO_TLE[1], LEO_TLE[0], "must start with"),
    ("", "", "69 characters"),
    (LEO_TLE[0], format_tle(12345, LEO_EPOCH, 98.7, 10, 0.001, 0, 0, 14.1)[1], "numbers differ"),
    (LEO_TLE[0], "2 99001  98.7400 237.9689 0012000  90.0000   0.0000 14.125000xx    1" + "0",
     "checksum"),
])
def test_bad_tle_refused_with_reason(site, l1, l2, reason):
    with pytest.raises(ValueError, match=reason):
        TleSource(l1, l2, site)


def test_tle_nonnumeric_field_with_valid_checksum(site):
    l2 = LEO_TLE[1][:52] + "14.12x00000    1"
    from antenna_pointing.core.targets import tle_checksum
    l2 = l2[:68] + str(tle_checksum(l2))
    assert "non-numeric" in check_tle(LEO_TLE[0], l2)


def _with_field(line, col, text):
    from antenna_pointing.core.targets import tle_checksum
    out = line[:col] + text + line[col + len(text):68]
    return out + str(tle_checksum(out))


@pytest.mark.parametrize("l1,l2,reason", [
    (_with_field(LEO_TLE[0], 20, "400.00000000"), LEO_TLE[1], "day of year 400"),
    (LEO_TLE[0], _with_field(LEO_TLE[1], 34, "999.0000"), "argument of perigee 999"),
    (LEO_TLE[0], _with_field(LEO_TLE[1], 17, "-10.0000"), "right ascension of the node -10"),
    (LEO_TLE[0], _with_field(LEO_TLE[1], 43, "360.0000"), "mean anomaly 360"),
])
def test_out_of_range_tle_fields_are_refused(l1, l2, reason):
    """Accepted before (day 400 read as February of the next year, perigee 999 deg)."""
    assert reason in check_tle(l1, l2)


def test_second_60_is_refused_on_a_day_without_a_leap_second():
    """12:00:60 became 12:01:00 with only a warning; 23:59:60 of a leap-second day stays."""
    for text in ("2024-02-03T12:00:60", "2030-03-05T12:00:75", "2016-12-31T23:58:60",
                 "2016-12-30T23:59:60"):        # (2030: a "dubious" year for ERFA)
        with pytest.raises(ValueError, match="past the end of its minute"):
            parse_time_utc(text)
    with pytest.raises(ValueError, match="invalid UTC time"):
        parse_time_utc("9999-12-31T23:59:60")        # (no next day: OverflowError before)
    j1, j2 = parse_time_utc("2016-12-31T23:59:60.5Z")
    assert j1 + j2 < sum(parse_time_utc("2017-01-01T00:00:00Z"))


def test_format_tle_roundtrip():
    l1, l2 = format_tle(42, "2024-03-20T12:00:00Z", 51.6, 123.4567, 0.0012345, 45.0, 300.0,
                        15.5, bstar=-2.5e-5)
    assert check_tle(l1, l2) is None
    sat = Satrec.twoline2rv(l1, l2)
    assert sat.satnum == 42
    assert math.isclose(math.degrees(sat.inclo), 51.6, abs_tol=1e-9)
    assert math.isclose(math.degrees(sat.nodeo), 123.4567, abs_tol=1e-9)
    assert math.isclose(sat.ecco, 0.0012345, abs_tol=1e-12)
    assert math.isclose(sat.bstar, -2.5e-5, rel_tol=1e-4)
    assert math.isclose(sat.jdsatepoch + sat.jdsatepochF,
                        sum(epoch_to_jd("2024-03-20T12:00:00Z")), abs_tol=1e-8)


@pytest.mark.parametrize("kw,reason", [
    (dict(ra_deg=400.0, dec_deg=10.0), "ra_deg"),
    (dict(ra_deg=10.0, dec_deg=-91.0), "dec_deg"),
    (dict(ra_deg=float("nan"), dec_deg=10.0), "finite"),
    (dict(ra_deg="12h", dec_deg=10.0), "real number"),
    (dict(ra_deg=10.0, dec_deg=90.0, pm_ra_cosdec_mas_yr=5.0), "pole"),
])
def test_bad_coordinates_refused(site, kw, reason):
    with pytest.raises(ValueError, match=reason):
        CelestialSource(site=site, epoch="2024-03-20T00:00:00Z", **kw)


@pytest.mark.parametrize("kw,reason", [
    (dict(lat_deg=91.0, lon_deg=0.0), "lat_deg"),
    (dict(lat_deg=0.0, lon_deg=400.0), "lon_deg"),
    (dict(lat_deg=0.0, lon_deg=0.0, height_m=20000.0), "height_m"),
    (dict(lat_deg=0.0, lon_deg=0.0, relative_humidity=2.0), "relative_humidity"),
    (dict(lat_deg=0.0, lon_deg=0.0, pressure_hpa=-5.0), "pressure_hpa"),
    (dict(lat_deg=0.0, lon_deg=0.0, dut1_s=1.5), "dut1_s"),
])
def test_bad_site_refused(kw, reason):
    with pytest.raises(ValueError, match=reason):
        Site(**kw)


def test_site_validate_keeps_state():
    s = Site(**DSS14)
    assert "lat_deg" in s.validate({"lat_deg": 100.0})
    assert s.validate({"bogus": 1}).startswith("unknown")
    with pytest.raises(ValueError):
        s.set_params(lat_deg=100.0)
    assert s.lat_deg == DSS14["lat_deg"]
    s.set_params(temperature_c=25.0)
    assert s.temperature_c == 25.0
    assert Site.from_params(35.0, -116.0, 1000.0, -1.0).pressure_hpa is None


def test_time_parsing():
    assert epoch_to_jd("2024-080T00:00:00") == parse_time_utc("2024-03-20T00:00:00Z")
    with pytest.raises(ValueError, match="day of year"):
        parse_time_utc("2023-366T00:00:00")
    with pytest.raises(ValueError, match="unrecognised"):
        parse_time_utc("yesterday")


# ---------------------------------------------------------------------------- predicts

def _write(tmp_path, text, name="p.txt"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_predicts_doy_times_with_rates(tmp_path, site):
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    t = np.arange(600.0, 1200.0, 10.0)
    st = src.evaluate(t)
    lines = ["# DSN-style predicts", "time, az_deg, el_deg, az_rate_deg_s, el_rate_deg_s"]
    for k, tk in enumerate(t):
        sec = tk % 60
        mi = int(tk // 60)
        lines.append(f"2024-080T00:{mi:02d}:{sec:06.3f}, {st.az_deg[k]:.9f}, {st.el_deg[k]:.9f}, "
                     f"{st.az_rate_deg_s[k]:.9f}, {st.el_rate_deg_s[k]:.9f}")
    p = _write(tmp_path, "\n".join(lines))
    pr = PredictsSource.from_file(p, epoch=LEO_EPOCH)
    assert pr.has_rates and pr.t_start_s == pytest.approx(600.0)
    tc = np.array([605.0, 700.3, 800.0, 1100.7])   # away from the keyhole
    ex, ip = src.evaluate(tc), pr.evaluate(tc)
    assert np.max(np.abs((ex.az_deg - ip.az_deg + 180) % 360 - 180)) < 2e-3
    assert np.max(np.abs(ex.el_deg - ip.el_deg)) < 1e-3
    assert pr.check_coverage(600.0, 1190.0) is None
    assert "not covered" in pr.check_coverage(500.0, 1000.0)
    assert pr.sample(2000.0).out_of_coverage and pr.sample(2000.0).az_rate_deg_s == 0.0


def test_predicts_relative_times_whitespace_and_az_unwrap(tmp_path):
    rows = [f"{t:.1f} {(350 + 2 * t) % 360:.6f} {30 + 0.1 * t:.6f}" for t in range(0, 20)]
    pr = PredictsSource.from_file(_write(tmp_path, "\n".join(rows)))
    assert not pr.has_rates
    s = pr.sample(5.5)  # crossed North between t = 5 and 6
    assert s.az_rate_deg_s == pytest.approx(2.0, abs=1e-6)
    assert s.az_deg == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("text,reason", [
    ("0 10 20\n60 11 21\n120 12 22\n400 13 23\n460 14 24\n", "gap"),
    ("0 10 20\n60 11 21\n60 12 22\n120 13 23\n180 14 24\n", "strictly increasing"),
    ("0 10 20\n60 11 21\n120 12 x\n180 13 23\n", "malformed"),
    ("0 10 20\n60 11 21 5\n", "3 or 5 columns"),
    ("0 10 20\n60 11 21\n", "at least 4"),
    ("0 10 20\n60 11 21\n120 12 95\n180 13 23\n", "el_deg"),
    ("# nothing\n", "no data rows"),
])
def test_bad_predicts_refused(tmp_path, text, reason):
    with pytest.raises(ValueError, match=reason):
        PredictsSource.from_file(_write(tmp_path, text))


def test_predicts_gap_threshold_parameter(tmp_path):
    text = "0 10 20\n60 11 21\n120 12 22\n400 13 23\n460 14 24\n"
    pr = PredictsSource.from_file(_write(tmp_path, text), max_gap_s=300.0)
    assert pr.t_end_s == 460.0
    with pytest.raises(ValueError, match="cannot read"):
        PredictsSource.from_file(tmp_path / "missing.txt")


def test_make_source_and_fixed(site):
    f = make_source("fixed", az_deg=-90.0, el_deg=30.0)
    s = f.sample(3.0)
    assert (s.az_deg, s.el_deg, s.az_rate_deg_s) == (270.0, 30.0, 0.0)
    assert isinstance(make_source("tle", site=site, tle_line1=LEO_TLE[0], tle_line2=LEO_TLE[1]),
                      TleSource)
    assert make_source("sine", az_amplitude_deg=1.0).sample(0.0).az_rate_deg_s > 0
    with pytest.raises(ValueError, match="unknown source_type"):
        make_source("planet")
    with pytest.raises(ValueError, match="needs a site"):
        make_source("tle", tle_line1=LEO_TLE[0], tle_line2=LEO_TLE[1])
    with pytest.raises(ValueError, match="el_deg"):
        FixedSource(0.0, 100.0)
    assert isinstance(tabulate(f, 0, 100, 10), SampledSource)


def test_stale_tle_window_refused(tle):
    assert tle.check_window(0.0, 3600.0) is None
    assert "days from its epoch" in tle.check_window(0.0, 30 * 86400.0)


def test_a_tle_with_a_garbled_drag_field_is_refused(site):
    """sgp4 reads a garbled ndot / nddot / bstar as NaN without an error: the source was made
    and planning refused it as "outside the elevation limits (max el nan)"."""
    from antenna_pointing.core.targets import tle_checksum
    l1 = LEO_TLE[0][:33] + "xxxxxxxxxx" + LEO_TLE[0][43:68]
    l1 += str(tle_checksum(l1))
    with pytest.raises(ValueError, match="not a number"):
        TleSource(l1, LEO_TLE[1], site)


@pytest.mark.parametrize("temperature_c, humidity, ray_traced", [
    (30.0, 1.0, True), (40.0, 0.8, True), (48.0, 0.6, True), (60.0, 1.0, False)])
def test_refraction_in_warm_humid_air(temperature_c, humidity, ray_traced):
    """PAL's radio ray trace turns erratic near the horizon in warm, humid air (-15.6, +2.9,
    +12 deg within 0.15 deg at 30 C, 100 %): the table's geometric elevations stopped rising
    and every target plan was refused ("x must be strictly increasing"). The table now keeps
    the good part above the horizon (ERFA's model if none); plans go on."""
    from antenna_pointing.core.wrap import plan_track
    site = Site(**DSS14, temperature_c=temperature_c, relative_humidity=humidity)
    eg = np.radians(np.linspace(-3.0, 89.0, 500))
    obs, rate = site.observed_el_rad(eg, np.ones_like(eg))
    R = np.degrees(obs - eg)
    assert np.all(np.isfinite(R)) and np.all((R >= 0) & (R < 3.0))
    assert np.all(np.diff(obs) > 0) and np.all(rate > 0)
    erfa_obs = refract_el_rad(eg, site.refa, site.refb)
    assert (site._refraction_table() is not None) is ray_traced
    if ray_traced:          # near ERFA's at 6 deg (ERFA reads too little low down)
        at6 = R[np.argmin(np.abs(np.degrees(obs) - 6.0))]
        erfa6 = math.degrees(refract_el_rad(np.array([math.radians(6.0 - at6)]),
                                            site.refa, site.refb)[0]) - (6.0 - at6)
        assert 0.8 * erfa6 < at6 < 1.5 * erfa6, (at6, erfa6)
    else:                   # no good ray trace at all: ERFA's model, as it is
        np.testing.assert_array_equal(obs, erfa_obs)
    plan_track(TleSource(*LEO_TLE, site, epoch=LEO_EPOCH), 0.0, 1800.0)


def test_predicts_source_errors_name_the_file_line(tmp_path):
    """Audit (helper-53, low): the data row only was named (and as np.float64(95.0))."""
    text = "# c\n# c2\ntime, az_deg, el_deg\n0 10 45\n10 10 45\n20 10 95\n30 10 45\n40 10 45\n"
    with pytest.raises(ValueError, match=r'el_deg = 95 at row 3 \(line 6\) is outside'):
        PredictsSource.from_file(_write(tmp_path, text))


def test_a_source_reused_over_long_windows_keeps_the_chunks_it_needs():
    """Audit (helper-70, medium): the bounded chunk caches of CelestialSource and BodySource
    were cleared whole when full, dropping chunks the same call still read: a source planned
    a third time, or sampled late in a 10000-s window, raised KeyError (not a refusal)."""
    from antenna_pointing.core.targets import BodySource, Site
    from antenna_pointing.core.wrap import TrackLimits, plan_track
    site = Site(**DSS14)
    src = CelestialSource(100.0, 20.0, site, "2024-03-20T00:00:00Z")
    for t0 in (0.0, 3480.0, 6960.0):
        plan_track(src, t0, t0 + 3600.0, TrackLimits(), current_az_deg=0.0)
    plan = plan_track(CelestialSource(100.0, 20.0, site, "2024-03-20T00:00:00Z"), 0.0,
                      10000.0, TrackLimits(), current_az_deg=0.0)
    assert plan.profile.sample_array(np.arange(9000.0, 10000.0, 1.0)).shape == (1000, 6)
    moon = BodySource('moon', site, "2024-03-20T00:00:00Z")
    k = moon.CHUNK_S
    moon.position(np.arange(0.0, 19000 * k, k))
    late = moon.position(np.arange(18000 * k, 20005 * k, k))
    assert np.all(np.isfinite(np.asarray(late[0], dtype=float)))


def test_a_satellite_planned_on_a_leap_second_day_is_where_sgp4_puts_it(site):
    """Audit helper-85: the epoch's ERFA quasi-JD (2016-12-31 has 86 401 s) plus t/86400 went to
    SGP4 and GMST82 as a uniform JD: a pass planned at 16:00 UTC on that day was 0.67 s, 330
    mdeg, off. Planned from the day before (no leap second between) over the same instants,
    the positions now agree."""
    from antenna_pointing.core.targets import TleSource, format_tle
    l1, l2 = format_tle(99001, "2016-12-30T11:50:00Z", 98.74, 237.9689, 0.0012, 90.0, 0.0,
                        14.125)
    t = np.arange(0.0, 3600.0, 2.0)
    worst = 0.0
    for hh in (4, 10, 16, 22):
        a = TleSource(l1, l2, site, epoch=f"2016-12-31T{hh:02d}:00:00Z", refraction=False)
        b = TleSource(l1, l2, site, epoch=f"2016-12-30T{hh:02d}:00:00Z", refraction=False)
        (aa, ea), (ab, eb) = a.position(t), b.position(t + 86400.0)
        up = eb > 0.0
        if up.any():
            worst = max(worst, float(np.max(1000 * great_circle_deg(aa, ea, ab, eb)[up])))
    assert worst < 1e-3, worst


def test_a_celestial_source_on_a_leap_second_day_equals_atco13(site):
    """Audit helper-85: UT1 for aper13 was the quasi-JD plus DUT1: 3 mdeg off on 2016-12-31
    (atco13, which converts UTC itself, was right)."""
    ep = "2016-12-31T18:00:00Z"
    src = CelestialSource(187.70593, 12.39112, site, ep)
    t = np.array([0.0, 3600.0, 21599.0])
    az, el = src.position(t)
    j1, j2 = epoch_to_jd(ep)
    aob, zob, *_ = erfa.atco13(math.radians(187.70593), math.radians(12.39112), 0.0, 0.0, 0.0,
                               0.0, j1, j2 + t / 86401.0, 0.0, site.lon_rad, site.lat_rad,
                               site.height_m, 0.0, 0.0, 0.0, 10.0, 0.5, 35700.0)
    el_ref = np.degrees([site.observed_el_rad(math.pi / 2 - z) for z in zob])
    err = 1000 * great_circle_deg(az, el, np.degrees(aob), el_ref)
    assert np.max(err) < 1e-4, err


def test_a_tle_epoch_on_a_leap_second_day_is_written_as_its_calendar_time():
    """Audit helper-85: format_tle wrote the day fraction of the quasi-JD, 0.49 s early at
    noon on 2016-12-31; sgp4 reads back the uniform JD of the calendar time."""
    from sgp4.api import jday
    from antenna_pointing.core.targets import format_tle
    l1, l2 = format_tle(99001, "2016-12-31T12:00:00Z", 98.74, 237.9689, 0.0012, 90.0, 0.0,
                        14.125)
    sat = Satrec.twoline2rv(l1, l2)
    u1, u2 = jday(2016, 12, 31, 12, 0, 0)
    assert abs(((sat.jdsatepoch - u1) + (sat.jdsatepochF - u2)) * 86400.0) < 1e-3


def test_the_moon_on_a_leap_second_day_is_where_it_is_planned_from_the_day_before(site):
    """Audit helper-85: BodySource added t/86400 to the quasi-JD (a 86 401-s day), 0.98 mdeg
    after 6 h on 2016-12-31; counted in TAI, the same instants planned from two epochs agree."""
    from antenna_pointing.core.targets import BodySource
    t = np.array([0.0, 10800.0, 21599.0])
    a = BodySource("moon", site, "2016-12-31T12:00:00Z").position(t)
    b = BodySource("moon", site, "2016-12-30T12:00:00Z").position(t + 86400.0)
    assert np.max(1000 * great_circle_deg(*a, *b)) < 1e-4


def test_a_source_follows_a_change_of_its_site():
    """Audit helper-85: Site.set_params left a CelestialSource's cached astrometry of the old
    site: the same source answered 92 deg from a new one."""
    s = Site(**DSS14)
    src = CelestialSource(187.70593, 12.39112, s, "2024-03-20T06:00:00Z")
    src.position(np.array([0.0]))
    s.set_params(lon_deg=s.lon_deg + 90.0)
    fresh = CelestialSource(187.70593, 12.39112, s, "2024-03-20T06:00:00Z")
    got, want = src.position(np.array([0.0])), fresh.position(np.array([0.0]))
    assert np.max(great_circle_deg(*got, *want)) < 1e-9


def test_a_track_across_a_leap_second_is_continuous(site):
    """Review helper-89: the uniform JD mapped instant by instant to the calendar ran 1 s ahead
    through 23:59:60 and stepped back at midnight: a LEO pass jumped back 1.2 deg in az, a
    celestial source 3 mdeg. It is the epoch's calendar time plus t now: the positions are
    smooth across the leap (second differences as small as elsewhere)."""
    from antenna_pointing.core.targets import TleSource, format_tle
    l1, l2 = format_tle(99001, "2016-12-31T23:50:00Z", 98.74, 30.0, 0.0012, 90.0, 0.0, 14.125)
    t = np.arange(0.0, 20.01, 0.25)              # 23:59:50 .. 00:00:09 (t = 10: 23:59:60)
    for src in (TleSource(l1, l2, site, epoch="2016-12-31T23:59:50Z", refraction=False),
                CelestialSource(30.0, 20.0, site, "2016-12-31T23:59:50Z")):
        ev = src.evaluate(t)
        for v in (np.unwrap(np.radians(ev.az_deg)), np.radians(ev.el_deg)):
            d2 = np.abs(np.diff(v, 2))
            assert d2.max() < 5.0 * np.median(d2) + 1e-12, (src.name, d2.max(), np.median(d2))


def test_a_tle_epoch_inside_a_leap_second_and_a_source_given_another_site(site):
    """Review helper-89: an epoch at 23:59:60.5 was written as day 367 (refused by check_tle);
    a source whose .site was replaced by another Site kept the old site's astrometry."""
    l1, l2 = format_tle(99001, "2016-12-31T23:59:60.5Z", 98.74, 30.0, 0.0012, 90.0, 0.0,
                        14.125)
    assert check_tle(l1, l2) is None and l1[18:23] == "16366"
    src = CelestialSource(187.70593, 12.39112, site, "2024-03-20T06:00:00Z")
    src.position(np.array([0.0]))
    other = Site(**{**DSS14, "lon_deg": DSS14["lon_deg"] + 90.0})
    src.site = other
    want = CelestialSource(187.70593, 12.39112, other, "2024-03-20T06:00:00Z")
    assert np.max(great_circle_deg(*src.position(np.array([0.0])),
                                   *want.position(np.array([0.0])))) < 1e-9


def test_a_body_at_a_time_that_is_not_finite_or_out_of_range_raises(site):
    """Review helper-91: BodySource gave NaN az/el for a NaN time, and a finite Moon at
    t = -1e12 s (the year -29 700), where the other sources raise."""
    from antenna_pointing.core.targets import BodySource
    moon = BodySource("moon", site, "2024-03-20T06:00:00Z")
    for t in (math.nan, math.inf, -1e12):
        with pytest.raises(ValueError):
            moon.position(np.array([0.0, t]))
    assert np.all(np.isfinite(moon.position(np.array([0.0, 3600.0]))))


def test_dsn_predicts_refuses_a_duplicated_seam_row_as_the_predicts_table_does():
    """Audit helper-134 F4: a row 2 ms after another (1 mdeg off) in a 1-s table was taken by
    dsn_predicts, and its spline swung 84 mdeg off the path; the predicts profile refused it.
    Both share one row-spacing check now; an extra row on the path stays accepted."""
    rows = [f"{t:.3f} {100 + 0.01 * t:.6f} {30 + 0.002 * t:.6f}" for t in range(0, 601)]
    dup = rows[:301] + [f"300.002 {100 + 0.01 * 300 + 0.001:.6f} {30 + 0.002 * 300:.6f}"] \
        + rows[301:]
    with pytest.raises(ValueError, match=r"0\.002 s apart .*duplicated row"):
        PredictsSource.from_lines(dup, epoch="2026-06-01T00:00:00Z")
    close = rows[:301] + ["300.0005 103.000005 30.600001"] + rows[301:]
    with pytest.raises(ValueError, match="less than 0.001 s"):
        PredictsSource.from_lines(close, epoch="2026-06-01T00:00:00Z")
    on_path = rows[:301] + [f"300.002 {100 + 0.01 * 300.002:.6f} {30 + 0.002 * 300.002:.6f}"] \
        + rows[301:]
    assert PredictsSource.from_lines(on_path, epoch="2026-06-01T00:00:00Z").t_end_s == 600.0


def test_row_spacing_takes_an_exact_culmination_row_of_a_high_pass(site):
    """Audit helper-144 R3: the shared row-spacing check compared a close row's rate with its
    neighbours' to 20 %, and refused the exact culmination row (0.5 s after a grid row) of
    the 85-deg LEO pass in a 10-s table as "a duplicated row?" (the az rate changes more than
    that in a step near the zenith). It is judged against a cubic through its neighbours:
    taken, by dsn_predicts and the predicts table alike, and the spline follows the path
    closer with it; a row as close but 10 mdeg off a straight path is still refused."""
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    t = np.arange(525.0, 1311.0, 0.05)
    t_culm = float(t[np.argmax(src.evaluate(t).el_deg)])
    grid = t_culm - 0.5 + 10.0 * np.arange(-38, 39)
    tg = np.sort(np.r_[grid, t_culm])
    s = src.evaluate(tg)
    assert float(np.max(s.el_deg)) > 84.0
    rows = [f"{a:.3f} {b:.7f} {c:.7f}" for a, b, c in zip(tg, s.az_deg, s.el_deg)]
    with_row = PredictsSource.from_lines(rows, epoch=LEO_EPOCH)
    on_grid = [r for r, x in zip(rows, tg) if x != t_culm]
    without = PredictsSource.from_lines(on_grid, epoch=LEO_EPOCH)
    tt = np.arange(tg[0], tg[-1], 0.05)
    exact = src.evaluate(tt)

    def off_mdeg(p):
        q = p.evaluate(tt)
        return 1000.0 * float(np.max(great_circle_deg(exact.az_deg, exact.el_deg,
                                                      q.az_deg, q.el_deg)))
    assert off_mdeg(with_row) < off_mdeg(without)
    from antenna_pointing.core.trajectory import PredictsTable
    tbl = PredictsTable(tg - tg[0], np.unwrap(s.az_deg, period=360.0), s.el_deg)
    assert tbl.t_end_s == pytest.approx(tg[-1] - tg[0])
    line = [f"{x:.3f} {100 + 0.01 * x:.7f} {30 + 0.002 * x:.7f}" for x in grid - grid[0]]
    bad = line[:40] + [f"{grid[39] - grid[0] + 0.5:.3f} "
                       f"{100 + 0.01 * (grid[39] - grid[0] + 0.5) + 0.01:.7f} "
                       f"{30 + 0.002 * (grid[39] - grid[0] + 0.5):.7f}"] + line[40:]
    with pytest.raises(ValueError, match=r"0\.5 s apart .*duplicated row"):
        PredictsSource.from_lines(bad, epoch=LEO_EPOCH)


def test_row_spacing_takes_a_1_khz_table():
    """Audit helper-144 R6: a 1-kHz table's steps came out as 0.000999999 s and were refused
    as "0.001 s apart (less than 0.001 s)"; times are compared to a microsecond."""
    rows = [f"{k * 0.001:.6f} {100 + 0.1 * k * 0.001:.6f} {30 + 0.05 * k * 0.001:.6f}"
            for k in range(4000)]
    assert PredictsSource.from_lines(rows, epoch=LEO_EPOCH).t_end_s == pytest.approx(3.999)
    src = TleSource(*LEO_TLE, Site(**DSS14), epoch=LEO_EPOCH)
    assert tabulate(src, 0.0, 20.0, 0.001).t_end_s == pytest.approx(20.0)
    half = rows[:101] + ["0.1005 100.01005 30.005025"] + rows[101:]
    with pytest.raises(ValueError, match="less than 0.001 s"):
        PredictsSource.from_lines(half, epoch=LEO_EPOCH)


def test_dsn_predicts_utc_rows_on_a_leap_second_day_are_si_seconds():
    """Audit helper-134 F5: rows on 2016-12-31 (a day ending with a leap second) were the
    difference of ERFA quasi-JDs (86 401-s day) times 86 400: 0.5 s early at 12:00. They are
    SI seconds after the epoch now, and a row after the leap second is one second later."""
    rows = [f"2016-12-31T{h:02d}:00:00Z 100.0 {10 + h:.1f}" for h in range(0, 24)]
    p = PredictsSource.from_lines(rows, epoch="2016-12-31T00:00:00Z")
    assert p._sp.x[[1, 6, 12, 23]] == pytest.approx([3600.0, 21600.0, 43200.0, 82800.0],
                                                     abs=1e-6)
    q = PredictsSource.from_lines(rows[20:] + ["2016-12-31T23:59:60Z 100 34",
                                               "2017-01-01T00:00:00Z 100 34"],
                                  epoch="2016-12-31T00:00:00Z", max_gap_s=4000.0)
    assert q._sp.x[-3:] == pytest.approx([82800.0, 86400.0, 86401.0], abs=1e-6)


def test_dsn_predicts_window_clipped_to_the_table_waits_at_its_first_row(site):
    """Audit helper-134 F3: check_window refused any window the table did not wholly cover
    (a pass loaded 5 minutes early; the last re-plan before a table's end). A window that
    overlaps the table is planned over the overlap: the first row held before it (out of
    coverage), the last after it; only a window outside the table is refused."""
    from antenna_pointing.core.wrap import TrackLimits, TrackRefused, plan_track
    rows = [f"{300 + 10 * k} {120 + 0.1 * k:.3f} {10 + 0.5 * k:.3f}" for k in range(61)]
    p = PredictsSource.from_lines(rows, epoch="2026-06-01T12:00:00Z", site=site)
    assert p.check_window(0.0, 600.0) is None and p.check_window(800.0, 1500.0) is None
    assert "do not overlap" in p.check_window(0.0, 300.0)
    assert "do not overlap" in p.check_window(900.0, 1200.0)
    plan = plan_track(p, 0.0, 3600.0, TrackLimits())
    prof = plan.profile
    before, mid, after = (prof.sample(t) for t in (100.0, 600.0, 2000.0))
    assert before.out_of_coverage and (before.az_deg, before.el_deg) == pytest.approx(
        (120.0, 10.0), abs=1e-6)
    assert not mid.out_of_coverage and (mid.az_deg, mid.el_deg) == pytest.approx(
        (123.0, 25.0), abs=1e-3)
    assert after.out_of_coverage and (after.az_deg, after.el_deg) == pytest.approx(
        (126.0, 40.0), abs=1e-3)
    with pytest.raises(TrackRefused, match="do not overlap"):
        plan_track(p, 1000.0, 4600.0, TrackLimits())


def test_dsn_predicts_wait_at_the_first_row_and_hold_after_the_last_are_sun_checked(site):
    """Audit helper-144 R1: after the window was clipped to the table, the hold at its first
    row before it starts was left out of the Sun check: the Sun passed that point 30 minutes
    before the pass (its rows at least 6 deg off) and the antenna sat on it. The holds before
    the first row and after the last, to the window's end, are checked as a real target's
    holds at its rise and set."""
    from antenna_pointing.core.targets import BodySource, sun_avoidance_reason
    from antenna_pointing.core.wrap import TrackLimits, TrackRefused, plan_track
    epoch = "2026-06-01T17:00:00Z"
    sun = BodySource("sun", site, epoch)
    saz, sel = (float(x[0]) for x in sun.position(np.array([1200.0])))
    s_end = [float(x[0]) for x in sun.position(np.array([3500.0]))]

    def avoid(t, az, el):
        return sun_avoidance_reason(site, epoch, t, az, el, 5.0)
    first = [f"{3000 + 10 * k} {saz + 0.02 * k:.4f} {sel + 0.05 * k:.4f}" for k in range(61)]
    p = PredictsSource.from_lines(first, epoch=epoch, site=site)
    # the rows alone are clear of the Sun (a window from the table's start is planned) ...
    assert plan_track(p, 3000.0, 3600.0, TrackLimits(), avoid=avoid).t_aos_s == 3000.0
    # ... the wait at the first row, from t = 0, is not
    with pytest.raises(TrackRefused, match="within 0.00 deg of the Sun"):
        plan_track(p, 0.0, 3600.0, TrackLimits(), avoid=avoid)
    # the hold at the last row after the table's end: the Sun reaches it at 3500 s
    last = [f"{1200 + 10 * k} {s_end[0] - 0.02 * (60 - k):.4f} {s_end[1] - 0.05 * (60 - k):.4f}"
            for k in range(61)]
    q = PredictsSource.from_lines(last, epoch=epoch, site=site)
    assert plan_track(q, 1200.0, 1800.0, TrackLimits(), avoid=avoid).t_los_s == 1800.0
    with pytest.raises(TrackRefused, match="of the Sun"):
        plan_track(q, 1200.0, 4800.0, TrackLimits(), avoid=avoid)


def test_dsn_predicts_clipped_table_starts_and_stops_from_rest(site):
    """Audit helper-144 R2: a table that starts and ends mid-pass (the 85-deg LEO pass from
    el 40 deg, a 1-s table) planned over a wider window: its first and last rows were the
    grid's ends, so the rise / set plans from / to rest were never made, and the command
    stepped from rest to 0.26 deg/s at the first row and back at the last. A window clipped
    at the start treats the first row as a rise, at the end the last row as a set."""
    from antenna_pointing.core.wrap import TrackLimits, plan_track
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    t = np.arange(0.0, 1500.0, 1.0)
    up = np.flatnonzero(src.evaluate(t).el_deg > 40.0)
    t = t[up[0]:up[-1] + 1]
    s = src.evaluate(t)
    assert abs(s.el_rate_deg_s[0]) > 0.2 and abs(s.el_rate_deg_s[-1]) > 0.2
    rows = [f"{a:.1f} {b:.5f} {c:.5f}" for a, b, c in zip(t, s.az_deg % 360, s.el_deg)]
    p = PredictsSource.from_lines(rows, epoch=LEO_EPOCH, site=site)
    plan = plan_track(p, 0.0, 3600.0, TrackLimits())
    pr = plan.profile
    assert "el planned from / to rest at the rise / set point" in plan.notes
    lim = TrackLimits()
    for t_s in (pr.t_aos_s + 0.02, pr.t_los_s - 0.02):
        q = pr.sample(t_s)
        assert not q.out_of_coverage
        # from / to rest within the drive's acceleration over 0.02 s, not the table's rate
        assert abs(q.el_rate_deg_s) <= lim.el_accel_limit_deg_s2 * 0.02 + 1e-3
        assert abs(q.az_rate_deg_s) <= lim.az_accel_limit_deg_s2 * 0.02 + 1e-3
    assert pr.sample(pr.t_aos_s - 0.5).el_rate_deg_s == 0.0


def test_a_tle_line_checked_on_its_own_and_its_age_with_two_decimals(site):
    """Audit helper-134 F6: check_tle_line refuses a garbled line alone (the node checks a
    line when it is set); a TLE 3.03 days old read '+3.0 days (max 3 days)'."""
    from antenna_pointing.core.targets import check_tle_line
    assert check_tle_line(1, LEO_TLE[0]) is None and check_tle_line(2, LEO_TLE[1]) is None
    assert "69 characters" in check_tle_line(1, "garbage")
    assert "must start with '2 '" in check_tle_line(2, LEO_TLE[0])
    bad = LEO_TLE[1][:8] + "abc" + LEO_TLE[1][11:68]
    assert "non-numeric" in check_tle_line(2, bad + str(tle_checksum(bad)))
    tle = TleSource(*LEO_TLE, site, max_tle_age_days=3.0)
    msg = tle.check_window(0.0, 3.03 * 86400.0)
    assert "+3.03 days" in msg and "max 3 days" in msg
