"""Solar-system bodies as targets (core.targets.BodySource; trajectory_predict profile body).

The reference is astropy (``get_body`` transformed to ``AltAz``): its own implementation of
light time, deflection, aberration, precession-nutation and the topocentric transformation,
on the same ERFA ephemerides (``solar_system_ephemeris`` 'builtin': epv00, plan94, moon98) and
the same Earth orientation (UT1 - UTC and polar motion of astropy's bundled IERS table, given
to the Site). No network: astropy's IERS download is off.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from antenna_pointing.core.targets import BODIES, DSS14, BodySource, Site, make_source

EPOCH = "2026-12-23T18:00:00"


@pytest.fixture(scope="module")
def astropy_reference():
    from astropy.utils import iers
    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    import astropy.units as u
    from astropy.coordinates import AltAz, EarthLocation, get_body, solar_system_ephemeris
    from astropy.time import Time
    ts = np.arange(0.0, 86400.0, 1800.0)
    t = Time(EPOCH, scale="utc") + ts * u.s
    dut1 = float(np.asarray(t[0].delta_ut1_utc))
    xp, yp = (float(u.Quantity(x).to_value(u.arcsec))
              for x in iers.earth_orientation_table.get().pm_xy(t[0]))
    t.delta_ut1_utc = dut1           # one UT1 - UTC over the day, as the Site holds one
    site = Site(DSS14["lat_deg"], DSS14["lon_deg"], DSS14["height_m"], pressure_hpa=0.0,
                dut1_s=dut1, xp_arcsec=xp, yp_arcsec=yp)
    loc = EarthLocation.from_geodetic(site.lon_deg * u.deg, site.lat_deg * u.deg,
                                      site.height_m * u.m)
    frame = AltAz(obstime=t, location=loc, pressure=0)
    ref = {}
    with solar_system_ephemeris.set("builtin"), warnings.catch_warnings():
        warnings.simplefilter("ignore")          # (IERS table age)
        for b in BODIES:
            aa = get_body(b, t, loc).transform_to(frame)
            ref[b] = (aa.az.deg, aa.alt.deg)
    return site, ts, ref


@pytest.mark.parametrize("body", BODIES)
def test_body_directions_equal_astropys(astropy_reference, body):
    """Topocentric apparent az/el of each body's centre over a day: within 0.02 arcsec of
    astropy (measured 0.001 for the Moon and the planets, 0.007 for the Sun; 0.003-0.014
    before the Sun's motion about the barycentre entered the light time). For scale, on this
    day: leaving out the aberration moves the Sun, the Moon and Jupiter by 21, 21 and 12
    arcsec; the light time moves the Moon by 21.6 and Jupiter by 8.6 (review of 2026-12-23);
    the Moon's parallax is 3680."""
    site, ts, ref = astropy_reference
    az, el = BodySource(body, site, EPOCH, refraction=False).position(ts)
    daz = ((az - ref[body][0] + 180.0) % 360.0 - 180.0) * np.cos(np.radians(el))
    sep = 3600.0 * np.hypot(daz, el - ref[body][1])
    assert sep.max() < 0.02, (body, sep.max())


def test_refraction_raises_the_body_and_the_plan_is_the_source():
    """With refraction the Moon stands higher (the site's ray trace); trajectory_predict's
    profile body plans the same source: its command at the start is the body there."""
    from antenna_pointing.core.wrap import great_circle_deg
    from antenna_pointing.nodes import trajectory_predict as tp
    import datetime as dt
    site = Site(DSS14["lat_deg"], DSS14["lon_deg"], DSS14["height_m"])
    ts = np.arange(0.0, 86400.0, 600.0)
    geo = BodySource("moon", site, EPOCH, refraction=False).position(ts)[1]
    obs = BodySource("moon", site, EPOCH).position(ts)[1]
    up = geo > 5.0
    assert up.any() and np.all(obs[up] > geo[up]) and np.all(obs[up] - geo[up] < 0.2)
    # the node's planning, at an instant when the Moon is up
    k = int(np.argmax(geo))
    utc = dt.datetime(2026, 12, 23, 18, 0, 0) + dt.timedelta(seconds=float(ts[k]))
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(profile="body", body="moon")
    profile, _ = tp.build_profile(v, utc, None)
    node_site = tp.site_from(v)
    for t in (0.0, 600.0):
        a, b = profile.sample(t), BodySource("moon", node_site, utc).sample(t)
        assert 1000.0 * float(great_circle_deg(a.az_deg, a.el_deg, b.az_deg, b.el_deg)) < 1e-3
        assert a.el_rate_deg_s == pytest.approx(b.el_rate_deg_s, abs=1e-6)


def test_unknown_body_refused():
    site = Site(DSS14["lat_deg"], DSS14["lon_deg"], DSS14["height_m"])
    with pytest.raises(ValueError, match="body must be one of"):
        make_source("body", site, EPOCH, body="pluto")
    with pytest.raises(ValueError, match="needs a site and an epoch"):
        make_source("body", site, None, body="moon")
    assert math.isfinite(float(BodySource("sun", site, EPOCH).sample(0.0).az_deg))
    # beyond the years of the ephemerides: refused with the reason
    with warnings.catch_warnings():         # (ERFA: UTC of 2099 is a 'dubious year')
        warnings.simplefilter("ignore")
        late = BodySource("moon", site, "2099-12-31T00:00:00")
    assert "outside 1900-2100" in late.check_window(0.0, 3 * 86400.0)
    assert BodySource("moon", site, EPOCH).check_window(0.0, 3600.0) is None


def test_sun_avoidance_refuses_a_plan_that_comes_near_the_sun():
    """A celestial source 3 deg from the Sun: refused with sun_avoidance_deg 5 (time and
    separation named), planned with 2; the Sun itself is refused at any zone; a SLEW check at
    the Sun's own direction is refused, one 20 deg away is not."""
    import datetime as dt
    import erfa
    from antenna_pointing.core.targets import sun_avoidance_reason, sun_separation_deg
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    site = tp.site_from(v)
    # an instant with the Sun high at the default site (DSS-14): about 20 UTC
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    sun = BodySource("sun", site, utc, refraction=False)
    saz, sel = (float(x[0]) for x in sun.position([0.0]))
    assert sel > 25.0
    # the Sun's apparent RA/Dec, then a source 3 deg north of it (fixed ICRS: it stays ~3 deg
    # off over the hour; the Sun moves 0.04 deg)
    q = sun.topocentric_gcrs_au([0.0])[0][0]          # its direction in the GCRS
    ra, dec = erfa.c2s(q)
    src = dict(v, profile="celestial", ra_deg=math.degrees(ra) % 360.0,
               dec_deg=math.degrees(dec) + 3.0)
    with pytest.raises(ValueError, match=r"within (2\.9|3\.0)\d deg of the Sun .*first at 2026-12-23 20:00 UTC \(t = 0 s"):
        tp.build_profile(dict(src, sun_avoidance_deg=5.0), utc, None)
    profile, _ = tp.build_profile(dict(src, sun_avoidance_deg=2.0), utc, None)
    a = profile.sample(600.0)
    sep = float(sun_separation_deg(site, utc, [600.0], [a.az_deg], [a.el_deg])[0])
    assert 2.5 < sep < 3.5
    with pytest.raises(ValueError, match="of the Sun"):
        tp.build_profile(dict(v, profile="body", body="sun", sun_avoidance_deg=0.5), utc, None)
    assert "of the Sun" in sun_avoidance_reason(site, utc, [0.0], [saz], [sel], 1.0)
    assert sun_avoidance_reason(site, utc, [0.0], [saz], [sel + 20.0], 10.0) is None
    assert sun_avoidance_reason(site, utc, [0.0], [saz], [sel], 0.0) is None      # off


def test_sun_avoidance_covers_held_points_fixed_targets_tables_and_coarse_grids(tmp_path):
    """Review of 2026-12-23: (1) a source rising an hour after the Sun along its path was
    accepted with a 10-deg zone while the antenna, waiting at its rise point, had the Sun come
    within 0.07 deg; (2) a TRACK of the fixed profile and a predicts table skipped the check;
    (3) a SLEW was checked only at the request, while the point is held; (4) commands a grid
    step apart could step across the zone."""
    import datetime as dt
    import erfa
    from antenna_pointing.core.targets import sun_avoidance_reason
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    site = tp.site_from(v)
    day = dt.datetime(2026, 6, 1, 10, 0, 0)
    t = np.arange(0.0, 6 * 3600.0, 60.0)
    sun = BodySource("sun", site, day)
    epoch = day + dt.timedelta(seconds=float(t[int(np.argmax(sun.position(t)[1] > -2.0))]))
    ra, dec = erfa.c2s(BodySource("sun", site, epoch, refraction=False)
                       .topocentric_gcrs_au([0.0])[0][0])
    src = dict(v, profile="celestial", ra_deg=(math.degrees(ra) + 15.0) % 360.0,
               dec_deg=math.degrees(dec), track_window_s=3 * 3600.0, sun_avoidance_deg=10.0)
    with pytest.raises(ValueError, match="of the Sun"):                           # (1)
        tp.build_profile(src, epoch, None)
    saz, sel = (float(x[0]) for x in BodySource("sun", site, epoch).position([1800.0]))
    noon = day + dt.timedelta(hours=9.5)                       # the Sun high at DSS-14
    naz, nel = (float(x[0]) for x in BodySource("sun", site, noon).position([0.0]))
    with pytest.raises(ValueError, match="of the Sun"):                           # (2) fixed
        tp.build_profile(dict(v, profile="fixed", az_deg=naz, el_deg=nel,
                              sun_avoidance_deg=5.0), noon, None)
    assert tp.build_profile(dict(v, profile="fixed", az_deg=naz, el_deg=nel), noon, None)
    # (3) a held point the Sun reaches 30 min after the request (SLEW and fixed alike)
    assert "of the Sun" in tp.held_point_sun_reason(dict(v, sun_avoidance_deg=2.0), epoch,
                                                    saz, sel)
    assert tp.held_point_sun_reason(dict(v, sun_avoidance_deg=2.0, track_window_s=600.0),
                                    epoch, saz, sel) is None
    # (4) a fast pass sampled 8 deg apart, crossing 1 deg from the Sun between two samples
    az = naz + np.array([-12.0, -4.0, 4.0, 12.0]) / math.cos(math.radians(nel))
    el = np.full(4, nel + 1.0)
    assert sun_avoidance_reason(site, noon, [0.0, 10.0, 20.0, 30.0], az, el, 2.0)
    assert sun_avoidance_reason(site, noon, [0.0, 10.0, 20.0, 30.0], az, el + 8.0, 2.0) is None
    # (2) a predicts table across the Sun, through the node's planning
    f = tmp_path / "predicts.csv"
    f.write_text("time_s,az_deg,el_deg\n" + "".join(
        f"{10.0 * k:g},{naz + 0.5 * (k - 10):.6f},{nel:.6f}\n" for k in range(21)))
    with pytest.raises(ValueError, match="predicts table: the command comes within"):
        tp.build_profile(dict(v, profile="predicts", predicts_file=str(f),
                              sun_avoidance_deg=1.0), noon, None)
    assert tp.build_profile(dict(v, profile="predicts", predicts_file=str(f)), noon, None)


def _sun_at(utc):
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    site = tp.site_from(v)
    saz, sel = (float(x[0]) for x in BodySource("sun", site, utc).position([0.0]))
    return tp, v, site, saz, sel


def test_a_slew_path_from_inside_the_zone_comes_no_closer_to_the_sun():
    """Review of the slew routes: an antenna 4 deg beside the Sun (zone 5) sent to its far
    side was passed as "direct" (the samples were skipped until the path was out) and went
    0.016 deg from the Sun's centre. Leaving the zone, a path must not come closer; a route
    round it exists (every route was refused as 'coming closer' while it sped up going away,
    and an early return passed the test on that refusal: audit helper-106)."""
    import datetime as dt
    from antenna_pointing.core.targets import sun_separation_deg
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    tp, v, site, saz, sel = _sun_at(utc)
    c = math.cos(math.radians(sel))
    start, end = (saz - 4.0 / c, sel), (saz + 10.0 / c, sel)
    plan = tp.slew_path_plan(dict(v, sun_avoidance_deg=5.0), utc, start, end)
    assert plan is not None and "closer to the Sun" in plan.refused["direct"], plan.refused
    t, az, el = plan.route.path(0.2)
    sep = sun_separation_deg(site, utc, t, az, el)
    assert sep.min() >= sep[0] - 0.05, (sep.min(), sep[0])


def test_a_moving_antenna_is_planned_from_where_it_stops():
    """A slew planned from the encoder as if at rest, the antenna moving at 0.8 deg/s, left
    the checked path by 0.6 deg: the antenna brakes first (0.8 deg at 0.4 deg/s^2), the check
    covers the braking, the route starts where it stops; braking into the zone is refused."""
    import datetime as dt
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    tp, v, site, saz, sel = _sun_at(utc)
    c = math.cos(math.radians(sel))
    vz = dict(v, sun_avoidance_deg=5.0)
    plan = tp.slew_path_plan(vz, utc, (saz - 30.0 / c, sel), (saz + 30.0 / c, sel),
                             rate=(0.8, 0.0))
    assert plan.route.start == pytest.approx((saz - 30.0 / c + 0.8, sel))
    # heading at the Sun from 5.6 deg: the braking (0.8 deg) reaches the 5-deg zone
    with pytest.raises(ValueError, match="no slew path stays clear"):
        tp.slew_path_plan(vz, utc, (saz - 5.6 / c, sel), (saz - 20.0 / c, sel),
                          rate=(0.8, 0.0))
    assert tp.slew_path_plan(vz, utc, (saz - 5.6 / c, sel), (saz - 20.0 / c, sel),
                             rate=(0.0, 0.0)) is None       # at rest: direct, away


def test_beside_the_sun_high_up_uses_the_great_circle_offset():
    """With the Sun at 65 deg EL and a 20-deg zone the small-angle azimuth offset (52 deg)
    passed 19.9 deg from the Sun and the route was refused; the vertical circle's own
    distance, sin d = cos(el) sin(daz), gives one that is clear (63 deg)."""
    import datetime as dt
    from antenna_pointing.core.targets import sun_separation_deg
    day = dt.datetime(2026, 6, 1, 15, 0, 0)
    tp, v, site, _, _ = _sun_at(day)
    sun = BodySource("sun", site, day)
    t = np.arange(0.0, 6 * 3600.0, 60.0)
    saz_t, sel_t = sun.position(t)
    k = int(np.argmin(np.abs(sel_t - 65.0)))
    utc = day + dt.timedelta(seconds=float(t[k]))
    tp, v, site, saz, sel = _sun_at(utc)
    assert abs(sel - 65.0) < 1.0
    plan = tp.slew_path_plan(dict(v, sun_avoidance_deg=20.0), utc, (saz, sel - 30.0),
                             (saz, min(sel + 22.0, 89.0)))
    assert plan.name.startswith("via azimuth"), (plan.name, plan.refused)
    tt, az, el = plan.route.path(0.5)
    assert sun_separation_deg(site, utc, tt, az, el).min() > 20.0


def test_the_closest_approach_between_two_path_samples():
    """sun_path_separation_deg: a segment across the Sun has its closest approach between the
    samples (not at either end); one going straight away or sideways from it comes no closer
    than its nearer end, however long its step (audit helper-106: half a step off both ends
    read a path speeding up away from the Sun as coming closer)."""
    import datetime as dt
    from antenna_pointing.core.targets import sun_path_separation_deg
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    tp, v, site, saz, sel = _sun_at(utc)
    c = math.cos(math.radians(sel))
    t = [0.0, 1.0]
    # (a 1-deg step at constant elevation: within 1e-3 deg of its great circle)
    sep, seg = sun_path_separation_deg(site, utc, t, [saz - 0.5 / c, saz + 0.5 / c], [sel, sel])
    assert sep.min() > 0.49 and seg[0] < 0.01                 # across the Sun
    sep, seg = sun_path_separation_deg(site, utc, t, [saz + 4.0 / c, saz + 9.0 / c], [sel, sel])
    assert seg[0] == pytest.approx(sep[0], abs=1e-3)          # straight away
    sep, seg = sun_path_separation_deg(site, utc, t, [saz + 4.0 / c] * 2, [sel, sel + 3.0])
    assert seg[0] == pytest.approx(sep[0], abs=1e-3)          # sideways, away


@pytest.mark.parametrize("start,end", [
    ((179.58775, 30.45245), (191.88345, 27.23977)),     # out of the zone and back in
    ((185.33104, 31.29025), (166.19191, 36.00942)),     # the same, shallower
    ((183.40976, 28.82154), (171.35372, 29.12079))])    # 0.23 deg closer in its first step
def test_a_path_out_of_the_zone_neither_comes_closer_nor_comes_back(start, end):
    """Review helper-107: with the segment check, a route that left the zone and crossed back
    in (5.16 deg out, then 3.85) was accepted, and so was one that came 0.23 deg closer in
    its first step. Each is now routed so that, sampled every 10 ms, it comes no closer than
    it started while inside, and once out stays out of the zone."""
    import datetime as dt
    from antenna_pointing.core.targets import sun_separation_deg
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    tp, v, site, saz, sel = _sun_at(utc)
    plan = tp.slew_path_plan(dict(v, sun_avoidance_deg=5.0), utc, start, end)
    assert plan is not None                            # (the direct slew is not clear)
    t, az, el = plan.route.path(0.01)
    sep = sun_separation_deg(site, utc, t, az, el)
    out = int(np.flatnonzero(sep >= 5.0)[0])
    assert sep[:out].min() >= sep[0] - 0.01
    assert sep[out:].min() >= 5.0


def test_an_antenna_just_outside_the_band_slews_away_direct():
    """Review helper-111: the chord's bend was taken off every segment, also one whose nearest
    point is its own end: an antenna at rest 5.10-5.125 deg from the Sun (zone 5, band 5.1)
    had every slew refused, radially outward too."""
    import datetime as dt
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    tp, v, site, saz, sel = _sun_at(utc)
    c = math.cos(math.radians(sel))
    for r0 in (5.105, 5.11, 5.124):
        assert tp.slew_path_plan(dict(v, sun_avoidance_deg=5.0), utc, (saz + r0 / c, sel),
                                 (saz + 15.0 / c, sel)) is None, r0


def test_a_going_on_table_is_checked_from_its_row_and_its_held_end():
    """Review helper-111: a table going on kept one past row more than its rows ahead (on row
    j exactly, row j-1's Sun was checked), and an ended table, holding its last row, had that
    row checked at its own past time: the Sun coming to the held point passed."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    t0 = dt.datetime(2026, 3, 20, 17, 0, 0)
    tp, v, site, saz, sel = _sun_at(t0)

    def build(rows, from_s, path):
        path.write_text(''.join(f'{t},{a:.5f},{e:.5f}\n' for t, a, e in rows))
        w = dict(v, profile='predicts', predicts_file=str(path), sun_avoidance_deg=3.0)
        return tp.build_profile(w, t0, rows[0][1], from_s=from_s,
                                branch_ref_az_deg=rows[0][1])
    import pathlib
    import tempfile
    d = pathlib.Path(tempfile.mkdtemp())
    rows = [(t, saz + 6.0 + 0.1 * t, sel) for t in (0, 100, 200, 300)]   # row 0 5.2 deg away
    with pytest.raises(ValueError, match="of the Sun"):
        build(rows, 99.0, d / "a.csv")
    build(rows, 100.0, d / "b.csv")                  # on row 1: row 0 is flown
    p = tuple(float(x[0]) for x in BodySource("sun", site, t0 + dt.timedelta(seconds=1800))
              .position([0.0]))                      # where the Sun is at 1800 s, +1 deg AZ
    rows = [(t, p[0] + 1.0 - 0.01 * (300 - t), p[1]) for t in (0, 100, 200, 300)]
    with pytest.raises(ValueError, match="of the Sun"):
        build(rows, 1500.0, d / "c.csv")             # ended, holding its last row


def test_an_ended_tables_hold_is_checked_where_it_is_commanded(monkeypatch, tmp_path):
    """Review helper-112: a table still running was refused for its hold after its end
    (sources 12-17 deg ahead of the Sun on their daily path). Only an ended table's hold, the
    point it commands now, is checked, from now. (An ended table whose last row lies outside
    the elevation limits is refused by the limits already: no row ahead inside them.)"""
    import datetime as dt
    tp, v, site, saz, sel = _sun_at(dt.datetime(2026, 3, 20, 13, 0, 0))
    calls = []
    monkeypatch.setattr(tp, 'held_point_sun_reason',
                        lambda w, epoch, az, el: calls.append((epoch, az, el)))
    path = tmp_path / 't.csv'
    path.write_text(''.join(f'{t},{100.0 - 0.01 * t:.3f},{20.0 - 0.03 * t:.3f}\n'
                            for t in range(0, 301, 10)))          # ends at az 97, el 11
    w = dict(v, profile='predicts', predicts_file=str(path), sun_avoidance_deg=5.0)
    t0 = dt.datetime(2026, 3, 20, 13, 0, 0)
    tp.build_profile(w, t0, 100.0, from_s=100.0, branch_ref_az_deg=99.0)     # running
    assert calls == []
    tp.build_profile(w, t0, 97.0, from_s=500.0, branch_ref_az_deg=97.0)      # ended
    assert calls == [(t0 + dt.timedelta(seconds=500.0), pytest.approx(97.0),
                      pytest.approx(11.0))]
