"""Cable wrap, elevation limits and zenith keyhole planning (core.wrap)."""
import math
import warnings

import erfa
import numpy as np
import pytest

from antenna_pointing.core.scenarios_targets import LEO_EPOCH, LEO_TLE, WRAP_TLE
from antenna_pointing.core.targets import (DSS14, CelestialSource, FixedSource, Site,
                                           TleSource)
from antenna_pointing.core.wrap import (TrackLimits, TrackRefused, choose_wrap,
                                        great_circle_deg, plan_axis, plan_track, slew_time_s,
                                        unwrap_az_deg, visible_intervals, wrap_violations)

warnings.filterwarnings("ignore", category=erfa.ErfaWarning)


@pytest.fixture(scope="module")
def site():
    return Site(**DSS14)


@pytest.fixture(scope="module")
def leo_plan(site):
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    return src, plan_track(src, 0.0, 1800.0, TrackLimits(), current_az_deg=0.0)


def test_choose_wrap_pass_crossing_north():
    az = unwrap_az_deg([318.0, 340.0, 359.0, 10.0, 60.0, 113.0])
    lim = TrackLimits()
    w = choose_wrap(az, lim, current_az_deg=250.0)
    assert w.offset_deg == -360.0 and w.az_start_deg == pytest.approx(-42.0)
    # two valid branches: the one nearest the antenna wins
    w2 = choose_wrap(unwrap_az_deg([100.0, 120.0]), lim, current_az_deg=-200.0)
    assert w2.offset_deg == -360.0 and w2.n_candidates == 2
    w3 = choose_wrap(unwrap_az_deg([100.0, 120.0]), lim, current_az_deg=90.0)
    assert w3.offset_deg == 0.0
    with pytest.raises(TrackRefused, match="does not fit the cable wrap"):
        choose_wrap(np.linspace(0.0, 600.0, 50), lim)


@pytest.mark.parametrize("tle", [LEO_TLE, WRAP_TLE])
@pytest.mark.parametrize("current_az", [-260.0, 0.0, 265.0])
def test_wrap_never_violated_over_a_day_of_passes(site, tle, current_az):
    src = TleSource(*tle, site, epoch=LEO_EPOCH)
    lim = TrackLimits()
    t = np.arange(0.0, 86400.0, 20.0)
    _, el = src.position(t)
    passes = visible_intervals(t, el, lim.el_min_deg)
    assert len(passes) >= 3
    for i0, i1 in passes:
        if t[i1] - t[i0] < 60:
            continue
        plan = plan_track(src, t[i0] - 100.0, t[i1] + 100.0, lim, current_az_deg=current_az)
        ts = np.arange(plan.t_aos_s - 50.0, plan.t_los_s + 50.0, 1.0)
        az = np.array([plan.profile.sample(x).az_deg for x in ts])
        assert wrap_violations(az, lim) == 0
        assert np.max(np.abs(np.diff(az))) < 10.0   # continuous: no 360-deg jump


def test_below_horizon_for_whole_window_refused(site):
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    with pytest.raises(TrackRefused, match="below the elevation limits.*max el"):
        plan_track(src, 2000.0, 5000.0, TrackLimits())
    south = CelestialSource(10.0, -80.0, site, "2024-03-20T00:00:00Z")   # never rises at 35 N
    with pytest.raises(TrackRefused, match=r"elevation limits.*never rises above -25\.4 deg"):
        plan_track(south, 0.0, 3600.0, TrackLimits())
    # a source that rises later is not called "never"
    later = CelestialSource(10.0, 20.0, site, "2024-03-20T00:00:00Z")
    for t0 in np.arange(0.0, 86400.0, 7200.0):
        try:
            plan_track(later, t0, t0 + 3600.0, TrackLimits())
        except TrackRefused as exc:
            assert "never" not in str(exc)
    with pytest.raises(TrackRefused, match="elevation"):
        plan_track(FixedSource(10.0, 3.0), 0.0, 100.0, TrackLimits())
    with pytest.raises(TrackRefused, match="days from its epoch"):
        plan_track(src, 40 * 86400.0, 40 * 86400.0 + 600, TrackLimits())


def test_keyhole_plan_within_limits(leo_plan):
    src, plan = leo_plan
    lim = TrackLimits()
    assert plan.keyhole and plan.planned_axes == ("az",)
    assert plan.required_max_rate_deg_s["az"] > 5.0      # the raw target is not trackable
    dt = 0.02
    t = np.arange(plan.t_aos_s, plan.t_los_s, dt)
    cmd = plan.profile.sample_array(t)       # = sample() tick by tick (test below)
    vmax = lim.plan_margin * lim.az_rate_limit_deg_s
    amax = lim.plan_margin * lim.az_accel_limit_deg_s2
    assert np.max(np.abs(cmd[:, 2:4])) <= vmax + 1e-9
    assert np.max(np.abs(cmd[:, 4:6])) <= amax + 1e-9
    # the published rates are the derivative of the published positions (no differencing needed)
    fd = np.diff(cmd[:, 0]) / dt
    mid = 0.5 * (cmd[1:, 2] + cmd[:-1, 2])
    assert np.max(np.abs(fd - mid)) < 1e-6
    assert np.max(np.abs(np.diff(cmd[:, 2]) / dt)) <= amax + 1e-6
    # reported unavoidable error equals the great-circle error of the plan vs the target
    tgt = np.array([[s.az_deg, s.el_deg] for s in map(plan.profile.target_sample, t[::50])])
    err = 1000 * great_circle_deg(cmd[::50, 0], cmd[::50, 1], tgt[:, 0], tgt[:, 1])
    assert np.max(err) == pytest.approx(plan.max_error_mdeg, rel=0.02)
    assert 0 < plan.rms_error_mdeg < plan.max_error_mdeg


def test_sample_array_equals_sample_tick_by_tick(leo_plan):
    """The batch scenarios sample a planned track in one call; trajectory_predict calls sample()
    each tick: both give the same command, before AOS, in and out of the keyhole plan, after
    LOS."""
    _, plan = leo_plan
    p = plan.profile
    ap = p.az_plan
    t = np.concatenate([np.arange(p.t_aos_s - 3.0, p.t_los_s + 3.0, 0.02 * 97),
                        [p.t_aos_s, p.t_los_s, ap.t0_s, ap.t_end_s, ap.t0_s - 1e-3,
                         ap.t_end_s + 1e-3]])
    one = np.array([[s.az_deg, s.el_deg, s.az_rate_deg_s, s.el_rate_deg_s, s.az_accel_deg_s2,
                     s.el_accel_deg_s2] for s in map(p.sample, t)])
    many = p.sample_array(t)
    assert np.any(t < p.t_aos_s) and np.any(t > p.t_los_s)
    assert np.any((ap.t0_s <= t) & (t <= ap.t_end_s))
    np.testing.assert_allclose(many, one, rtol=0, atol=1e-9)


def test_keyhole_plan_beats_rate_limited_following(leo_plan):
    """The LP plan's max error is below that of simply rate/accel-limiting the target."""
    from antenna_pointing.core.controller import RateAccelLimiter
    src, plan = leo_plan
    lim = TrackLimits()
    dt = 0.1
    t = np.arange(plan.t_aos_s, plan.t_los_s, dt)
    tgt = np.array([[s.az_deg, s.el_deg] for s in map(plan.profile.target_sample, t)])
    lm = RateAccelLimiter(0.72, 0.36, dt)
    x = tgt[0, 0]
    follow = []
    for az in tgt[:, 0]:
        u, _, _ = lm.step(1.0 * (az - x))      # P-follow with limits
        x += u * dt
        follow.append(x)
    err_follow = 1000 * great_circle_deg(np.array(follow), tgt[:, 1], tgt[:, 0], tgt[:, 1])
    assert plan.max_error_mdeg < 0.9 * np.max(err_follow)


def test_no_keyhole_when_within_limits(site):
    src = CelestialSource(187.70593, 12.39112, site, "2024-03-20T06:00:00Z")
    plan = plan_track(src, 0.0, 1800.0, TrackLimits(), current_az_deg=180.0)
    assert not plan.keyhole and plan.max_error_mdeg < 1e-6
    s, e = plan.profile.sample(900.0), src.sample(900.0)
    assert abs(s.az_deg - plan.wrap.offset_deg - e.az_deg) < 1e-9 and s.el_deg == e.el_deg


def test_the_wrap_branch_holds_the_rest_of_the_pass():
    """A source still up at the window's end: the branch is chosen for the rest of its pass
    too. M87's 8.5-h pass at DSS-14 runs az 116 -> 281 deg; the first 30 min (116-124) fit
    branch 0, nearest an antenna at az 180, but the pass leaves it 7.3 h on (270 deg): each
    re-plan keeps the branch it holds, and one then unwound 360 deg mid-pass (7.5 min lost at
    0.8 deg/s; audit helper-70). Now branch -360 from the start, and the re-plans stay on it."""
    site = Site(**DSS14)
    src = CelestialSource(187.70593, 12.39112, site, "2024-03-20T06:00:00Z")
    lim = TrackLimits()
    up = src.evaluate(np.arange(0.0, 12 * 3600.0, 60.0))
    vis = np.flatnonzero(up.el_deg >= lim.el_min_deg)
    assert vis[0] == 0 and (vis[-1] - vis[0] + 1) == len(vis)       # one pass, up at t0
    pass_az = unwrap_az_deg(up.az_deg[vis])
    assert np.ptp(pass_az) < 540.0 and np.min(pass_az) < 180.0 < np.max(pass_az) - 90.0
    p = plan_track(src, 0.0, 1800.0, lim, current_az_deg=180.0)
    branch = p.wrap.offset_deg
    assert wrap_violations(pass_az + branch, lim) == 0, (branch, pass_az[[0, -1]])
    # hourly re-plans over the pass (each from the command's az): never a 360-deg jump
    az = p.profile.sample(1799.0).az_deg
    for t0 in np.arange(1800.0, vis[-1] * 60.0 - 1800.0, 3600.0):
        q = plan_track(src, t0, t0 + 1800.0, lim, current_az_deg=az)
        assert q.wrap.offset_deg == branch, t0
        assert abs(q.profile.sample(t0).az_deg - az) < 20.0
        az = q.profile.sample(t0 + 1799.0).az_deg


def test_plan_axis_exact_when_feasible_and_rate_limited_when_not():
    h = 0.5
    t = np.arange(0, 200, h)
    r = 10 + 0.3 * t
    p = plan_axis(0.0, h, r, 0.3, np.ones_like(t), 0.72, 0.36, -270, 270)
    assert p.max_weighted_error_deg < 1e-6
    r2 = np.where(t < 50, 0.0, 20.0)          # a jump: the plan moves early and late
    p2 = plan_axis(0.0, h, r2, 0.0, np.ones_like(t), 0.72, 0.36, -270, 270)
    assert np.max(np.abs(p2.v)) <= 0.72 + 1e-12 and np.max(np.abs(p2.a)) <= 0.36 + 1e-12
    assert 9.0 < p2.max_weighted_error_deg < 10.0   # half the jump, minus the early start
    p3 = plan_axis(0.0, h, r2, 0.0, np.ones_like(t), 0.72, 0.36, -270, 5.0)
    assert np.max(p3.x) <= 5.0 + 1e-9


def test_limits_validate_and_slew_time():
    lim = TrackLimits()
    assert "az_min_deg" in lim.validate({"az_min_deg": 300.0})
    assert "plan_margin" in lim.validate({"plan_margin": 2.0})
    assert lim.validate({"nope": 1}).startswith("unknown")
    with pytest.raises(ValueError):
        lim.set_params(el_min_deg=95.0)
    assert lim.el_min_deg == 6.0
    with pytest.raises(ValueError):
        TrackLimits(az_rate_limit_deg_s=0.0)
    assert slew_time_s(0, 45, 10, 45, lim) == pytest.approx(10 / 0.8 + 0.8 / 0.4)
    assert slew_time_s(0, 45, 0.4, 45, lim) == pytest.approx(2 * math.sqrt(0.4 / 0.4))
    assert great_circle_deg(10.0, 90.0, 200.0, 90.0) == pytest.approx(0.0, abs=1e-9)


def test_a_keyhole_plan_commands_the_exact_source_where_it_can():
    """An 88-deg LEO pass: the LP window (padded by 300 s) covered the whole pass, and where
    the plan lay on the target at its 0.9-s nodes its rate zigzagged +-0.14 deg/s between
    them (30 mdeg off, more than the 17-mdeg X-band beam): within the beam 17.6 % of the pass.
    Now the plan keeps its rate on the target's and is trimmed to where it leaves it: 44.6 %
    (a rate-limited follower: 47.5 %, with a 70-deg worst error instead of 27); no rate step
    beyond the acceleration limit at the plan's ends."""
    from antenna_pointing.core.targets import DSS14, Site, TleSource
    from antenna_pointing.core.wrap import plan_track
    tle = ("1 99100U 00001A   26357.64625000  .00000000  00000-0  10000-3 0  9990",
           "2 99100  97.5000 214.0000 0010000  90.0000 297.0000 14.80000000    11")
    p = plan_track(TleSource(*tle, Site(**DSS14), epoch="2026-12-23T15:30:36Z"), 0, 3600)
    assert p.keyhole and p.max_error_mdeg > 20000
    t = np.arange(p.t_aos_s, p.t_los_s, 0.02)
    a = p.profile.sample_array(t)
    g = [p.profile.target_sample(x) for x in t[::5]]
    e = 1000 * great_circle_deg(a[::5, 0], a[::5, 1], np.array([s.az_deg for s in g]),
                                np.array([s.el_deg for s in g]))
    assert np.mean(e < 17.0) > 0.4, np.mean(e < 17.0)
    assert np.max(np.abs(np.diff(a[:, 2:4], axis=0))) <= 0.4 * 0.02 + 1e-9
    assert p.profile.az_plan.t_end_s < p.t_los_s - 100            # trimmed


def test_slew_route_legs_are_rest_to_rest_within_the_limits():
    """A route's legs: each axis a trapezoidal rate profile within the margin of the limits,
    continuous in position and rate, at rest at each waypoint; the end is held."""
    from antenna_pointing.core.wrap import SlewRoute
    lim = TrackLimits()
    r = SlewRoute((10.0, 20.0), [(10.0, 60.0), (50.0, 60.0), (50.5, 30.0)], lim, margin=0.9)
    t = np.arange(0.0, r.duration_s + 5.0, 0.01)
    s = [r.sample(float(x)) for x in t]
    az = np.array([p.az_deg for p in s])
    el = np.array([p.el_deg for p in s])
    ra = np.array([p.az_rate_deg_s for p in s])
    re = np.array([p.el_rate_deg_s for p in s])
    acc = np.array([[p.az_accel_deg_s2, p.el_accel_deg_s2] for p in s])
    assert max(np.abs(ra).max(), np.abs(re).max()) <= 0.9 * 0.8 + 1e-9
    assert np.abs(acc).max() <= 0.9 * 0.4 + 1e-9
    assert np.abs(np.diff(az)).max() < 0.72 * 0.01 + 1e-9 and np.abs(np.diff(el)).max() < 0.0073
    assert np.abs(np.diff(ra)).max() < 0.0037 and np.abs(np.diff(re)).max() < 0.0037
    # the rates are the positions' derivatives (feed-forward)
    assert np.allclose(np.gradient(az, t)[1:-1], ra[1:-1], atol=0.004)
    for wp in r.waypoints[:2]:          # at rest at the waypoints
        i = int(np.argmin(np.hypot(az - wp[0], el - wp[1])))
        assert abs(ra[i]) + abs(re[i]) < 0.01
    assert (az[-1], el[-1]) == (50.5, 30.0) and ra[-1] == re[-1] == 0.0


def test_plan_slew_takes_the_shortest_clear_route():
    """A keep-out disc on the direct path (a stand-in for the Sun): the direct slew when it is
    clear, else the shortest route that is; refused with every route's reason if none is."""
    from antenna_pointing.core.wrap import plan_slew
    lim = TrackLimits()

    def disc(c, r):
        def clear(t, az, el):
            d = np.hypot((az - c[0]) * np.cos(np.radians(el)), el - c[1])
            return None if d.min() >= r else f"{d.min():.2f} deg from the disc"
        return clear
    assert plan_slew((100.0, 30.0), (160.0, 30.0), lim, disc((130.0, 60.0), 5.0)).name == \
        "direct"
    p = plan_slew((100.0, 30.0), (160.0, 30.0), lim, disc((130.0, 30.0), 5.0),
                  via_el_deg=[37.0, 23.0, 90.0])
    assert p.name in ("via elevation 37.0 deg", "via elevation 23.0 deg"), p.name
    assert set(p.refused) == {"direct", "elevation first", "azimuth first"}
    t, az, el = p.route.path(0.5)
    assert disc((130.0, 30.0), 5.0)(t, az, el) is None
    # straight up through the disc: beside it in azimuth
    p = plan_slew((130.0, 10.0), (130.0, 50.0), lim, disc((130.0, 30.0), 5.0),
                  via_el_deg=[37.0, 23.0], via_az_deg=[121.0, 139.0])
    assert p.name.startswith("via azimuth"), p.name
    with pytest.raises(TrackRefused, match="no slew path stays clear: direct: .*azimuth first"):
        plan_slew((130.0, 10.0), (130.0, 50.0), lim, disc((130.0, 30.0), 5.0))


def test_plan_slew_falls_back_on_the_route_keeping_farthest():
    """Review helper-163 (F1): with no route passing ``clear``, ``fallback`` scores each one
    (here its closest approach to a disc) and the highest-scored is taken, not the first (the
    direct slew through the disc); without ``fallback`` it is refused as before."""
    from antenna_pointing.core.wrap import plan_slew
    lim = TrackLimits()

    def closest(t, az, el):
        return float(np.hypot((az - 130.0) * np.cos(np.radians(el)), el - 30.0).min())
    never = (lambda t, az, el: "refused")
    p = plan_slew((130.0, 10.0), (130.0, 50.0), lim, never, via_az_deg=[121.0, 139.0],
                  fallback=closest)
    assert p.fallback and p.name.startswith("via azimuth"), p.name
    assert p.score == pytest.approx(closest(*p.route.path(0.5)))
    assert p.score > 7.0            # (9 deg of azimuth at el 30; the direct slew: 0 deg)
    with pytest.raises(TrackRefused):
        plan_slew((130.0, 10.0), (130.0, 50.0), lim, never, via_az_deg=[121.0, 139.0],
                  fallback=lambda t, az, el: None)


def test_an_acquisition_route_is_the_route_then_the_profile():
    """AcquisitionRoute (a TRACK entered around the Sun): the route's samples while it runs,
    the profile's from its end on; the profile's own attributes (a track's set time, its exact
    target) pass through."""
    from antenna_pointing.core.trajectory import TrajectorySample
    from antenna_pointing.core.wrap import AcquisitionRoute, SlewRoute

    class Track:
        name, t_los_s = "sat", 500.0

        def sample(self, t):
            return TrajectorySample(50.0 + 0.01 * t, 40.0, 0.01, 0.0)

        def target_sample(self, t):
            return TrajectorySample(51.0, 41.0)
    r = SlewRoute((10.0, 20.0), [(10.0, 60.0), (51.0, 40.0)], TrackLimits(), margin=0.9)
    a = AcquisitionRoute(r, Track(), "via elevation 60.0 deg")
    assert a.acquisition_s == r.duration_s and a.name == "sat" and a.t_los_s == 500.0
    for t in (0.0, 10.0, r.duration_s - 0.01):
        assert a.sample(t) == r.sample(t)
    for t in (r.duration_s, r.duration_s + 10.0):
        assert a.sample(t) == Track().sample(t)
    assert (a.target_sample(3.0).az_deg, a.route_name) == (51.0, "via elevation 60.0 deg")
    with pytest.raises(AttributeError):
        a.grid_step_s


def test_the_position_loop_follows_a_slew_route():
    """The route is commanded with its rates and accelerations: the 34-m's PI loop with
    feed-forward and the CPP (the node defaults) follows it within 0.02 deg, so the path the
    Sun avoidance checked is the path the antenna takes."""
    from antenna_pointing.core.scenarios import simulate, _AZ0_DEG, _EL0_DEG
    from antenna_pointing.core.wrap import SlewRoute
    r = SlewRoute((_AZ0_DEG, _EL0_DEG), [(_AZ0_DEG, _EL0_DEG + 10.0),
                                         (_AZ0_DEG + 30.0, _EL0_DEG + 10.0),
                                         (_AZ0_DEG + 30.0, _EL0_DEG)], TrackLimits(), 0.9)
    for axis in ("az", "el"):
        rec = simulate(r, r.duration_s + 5.0, axis=axis,
                       controller=dict(feedforward=True, cpp=True))
        assert np.abs(rec["encoder"] - rec["command"]).max() < 0.02, axis


@pytest.mark.parametrize("window_s, phase_s", [(86400.0, 0.0), (86400.0, 9.0), (43200.0, 5.4)])
def test_a_zenith_keyhole_is_seen_in_a_long_window(window_s, phase_s):
    """Audit (helper-70, high): the limits were checked on the planning grid, window / 4000
    (21.6 s for 24 h); a near-zenith LEO pass's keyhole (8-19 s above the rate limit) fell
    between two samples, the plan said no keyhole, and the raw target was commanded through
    the zenith at ~370 deg/s (18.6 deg a tick). A fast target's long window now plans on a
    2-s grid: the keyhole is planned and the commands stay within the drives' rate."""
    from antenna_pointing.core.targets import DSS14, Site, TleSource, format_tle
    epoch = "2026-12-23T15:30:36Z"
    l1, l2 = format_tle(99100, epoch, 97.5, 213.9, 0.001, 90.0, 297.0, 14.8, bstar=1e-4)
    src = TleSource(l1, l2, Site(**DSS14), epoch=epoch)
    t_zenith = 142.8                                  # an 89.9-deg pass
    t0 = t_zenith - 600.0 - phase_s
    plan = plan_track(src, t0, t0 + window_s, TrackLimits(), current_az_deg=0.0)
    assert "az" in plan.planned_axes
    ts = np.arange(t_zenith - 60.0, t_zenith + 60.0, 0.05)
    c = plan.profile.sample_array(ts)
    assert np.abs(c[:, 2]).max() <= TrackLimits().az_rate_limit_deg_s
    assert np.abs(np.diff(c[:, 0])).max() < 0.05     # deg a 50-ms tick


def test_a_replan_starts_from_the_command_it_replaces(site):
    """plan_track(start_state=): an axis whose start command is off the target is planned
    from it (position and rate continuous) and rejoins the exact target; a start on the
    target changes nothing (a sidereal re-plan)."""
    src = CelestialSource(187.70593, 12.39112, site, "2024-03-20T06:00:00Z")
    lim = TrackLimits()
    on = src.sample(0.0)
    on.az_deg += plan_track(src, 0.0, 3600.0, lim).wrap.offset_deg     # (the pass's branch)
    same = plan_track(src, 0.0, 3600.0, lim, start_state={
        "az": (on.az_deg, on.az_rate_deg_s), "el": (on.el_deg, on.el_rate_deg_s)})
    assert not same.keyhole and same.planned_axes == ()
    p = plan_track(src, 0.0, 3600.0, lim, start_state={
        "az": (on.az_deg - 3.0, 0.5), "el": (on.el_deg, on.el_rate_deg_s)})
    assert p.planned_axes == ("az",)
    s = p.profile.sample(0.0)
    assert s.az_deg == pytest.approx(on.az_deg - 3.0, abs=1e-9)
    assert s.az_rate_deg_s == pytest.approx(0.5, abs=1e-9)
    assert s.el_deg == pytest.approx(on.el_deg, abs=1e-9)
    t = np.arange(0.0, 120.0, 0.05)
    c = p.profile.sample_array(t)
    assert np.max(np.abs(c[:, 2])) <= lim.plan_margin * lim.az_rate_limit_deg_s + 1e-9
    assert np.max(np.abs(np.diff(c[:, 2]))) <= 0.05 * lim.plan_margin * 0.4 + 1e-9
    ap = p.profile.az_plan
    assert ap.t_end_s < 60.0                # 3 deg at 0.72 deg/s: caught up within a minute
    g = p.profile.target_sample(ap.t_end_s + 1.0)
    assert p.profile.sample(ap.t_end_s + 1.0).az_deg == pytest.approx(g.az_deg, abs=1e-9)


def test_a_replan_stays_on_the_branch_of_its_start_command(site):
    """Review of the start_state change (helper-73): the branch was chosen from
    current_az_deg alone; with none (or the encoder a branch away) a source that two
    branches hold was put on the other one, and the plan from the command unwound 360 deg.
    Now the start command's az picks the branch. A start the limits cannot plan from (outside
    the wrap) is planned from the target, with a note, not refused."""
    lim = TrackLimits()
    src = FixedSource(100.0, 45.0)
    assert plan_track(src, 0.0, 600.0, lim).wrap.offset_deg == 0.0      # the larger margin
    p = plan_track(src, 0.0, 600.0, lim, start_state={"az": (-259.0, 0.0), "el": (45.0, 0.0)})
    assert p.wrap.offset_deg == -360.0
    c = p.profile.sample_array(np.arange(0.0, 600.0, 0.1))
    assert c[0, 0] == pytest.approx(-259.0) and np.min(c[:, 0]) > -261.0
    assert c[-1, 0] == pytest.approx(-260.0, abs=1e-9)     # on the target again
    q = plan_track(src, 0.0, 600.0, TrackLimits(az_min_deg=-100.0, az_max_deg=200.0),
                   start_state={"az": (250.0, 0.0), "el": (45.0, 0.0)})
    assert q.profile.sample(0.0).az_deg == pytest.approx(100.0)
    assert "no plan from the replaced plan's command" in q.notes


def test_the_wrap_look_ahead_is_shortened_to_what_the_source_covers(site):
    """A source that refuses the day's look-ahead (a TLE near its age limit) lost all of it,
    and the branch was chosen for the window alone (review helper-73). It is halved until
    the source covers it: M87's pass (116 -> 281 deg, 8.5 h) on a source valid for 13 h
    still gets the branch that holds it all."""
    class Covered(CelestialSource):
        def check_window(self, t0_s, t1_s):
            return "beyond the source's validity" if t1_s > 13 * 3600.0 else None
    src = Covered(187.70593, 12.39112, site, "2024-03-20T06:00:00Z")
    assert plan_track(src, 0.0, 1800.0, TrackLimits(), current_az_deg=180.0
                      ).wrap.offset_deg == -360.0


def test_a_near_zenith_pass_swings_the_way_the_wrap_holds(site):
    """A pass 0.02 deg from the zenith swings 184 deg through the south (88 -> 272), which
    a -270..270 wrap with the rest of its path does not hold, and it was refused (audit
    helper-70, finding 4). The keyhole plan re-plans the swing anyway: it now also tries
    the swing the other way round (through the north), within the drive limits."""
    src = CelestialSource(100.0, 35.4259, site, "2024-03-20T00:00:00Z")
    tz = 9400.65                                        # culmination, el 89.98 deg
    lim = TrackLimits()
    p = plan_track(src, tz - 1800.0, tz + 1800.0, lim, current_az_deg=0.0)
    assert p.max_el_deg > 89.9 and "other way round" in p.notes
    t = np.arange(p.t_aos_s, p.t_los_s, 0.1)
    c = p.profile.sample_array(t)
    assert wrap_violations(c[:, 0], lim) == 0
    assert np.max(np.abs(c[:, 2])) <= lim.plan_margin * lim.az_rate_limit_deg_s + 1e-9
    assert np.max(np.abs(np.diff(c[:, 2]))) <= 0.1 * lim.plan_margin * 0.4 + 1e-9
    assert p.max_error_mdeg < 300.0            # 182 mdeg: the keyhole's own error


def test_the_command_starts_and_ends_a_pass_at_rest_within_the_limits(site):
    """Audit helper-70, finding 5: the command holds the rise / set point at rest before /
    after the pass and stepped to / from the target's rate there, so the servo overshot the
    set point by v^2/2a (past el_max_deg when that limit ended the interval: 0.26 deg at
    0.43 deg/s). The pass is now entered and left at rest within the drive limits. The LEO
    pass with el_max 80 deg (it leaves the limits at el 79.68 deg moving 0.43 deg/s in el,
    0.72 in az), and a low pass that rises and sets inside the window."""
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    for t0, t1, lim in ((480.0, 4080.0, TrackLimits(el_max_deg=80.0)),
                        (6660.0, 10260.0, TrackLimits())):
        p = plan_track(src, t0, t1, lim, current_az_deg=0.0)
        assert p.t_aos_s > t0 and p.t_los_s < t1
        dt = 0.02
        t = np.arange(p.t_aos_s - 1.0, p.t_los_s + 1.0, dt)
        c = p.profile.sample_array(t)
        amax = lim.plan_margin * lim.az_accel_limit_deg_s2
        assert np.max(np.abs(np.diff(c[:, 2:4], axis=0))) <= amax * dt + 1e-9
        for x in (p.t_aos_s, p.t_los_s):
            s = p.profile.sample(x)
            # (a rate below 1 mdeg/s, START_TOL_DEG_S, is stepped to: a step of < 3e-5 deg)
            assert abs(s.az_rate_deg_s) <= 1e-3 and abs(s.el_rate_deg_s) <= 1e-3
        assert np.max(c[:, 1]) <= lim.el_max_deg and np.min(c[:, 1]) >= lim.el_min_deg - 1e-9
        # from the rise point; to rest where the plan stops, held after the set (pinned to
        # the set point, the keyhole plan reaching it had 5x its error: review helper-74)
        g0, g1 = p.profile.target_sample(p.t_aos_s), p.profile.target_sample(p.t_los_s)
        assert abs(p.profile.sample(p.t_aos_s).el_deg - g0.el_deg) < 1e-9
        held = p.profile.sample(p.t_los_s + 60.0)
        assert held.out_of_coverage
        assert abs(c[-1, 0] - held.az_deg) < 1e-9 and abs(c[-1, 1] - held.el_deg) < 1e-9
        miss = 1000.0 * float(great_circle_deg(held.az_deg, held.el_deg, g1.az_deg, g1.el_deg))
        assert miss <= p.max_error_mdeg + 1e-6, (miss, p.max_error_mdeg)


def test_rise_and_set_plans_on_long_windows_short_passes_and_their_error(site):
    """Review helper-74 of the rise / set plans: (1) on a window over ~11 h (grid step > 10 s)
    a rise / set plan had 2 nodes and plan_axis raised ValueError; (2) their error was
    measured at the grid nodes only (0.4 mdeg reported, 9 mdeg between them) and the node
    reported none; (3) pinned to the set point, a keyhole plan reaching the set had 5x its
    error (2935 -> 15434 mdeg at el_max 84.99); (4) on a short pass the two widened into
    each other and the pass did not start at rest."""
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    p = plan_track(TleSource(*WRAP_TLE, site, epoch=LEO_EPOCH), 0.0, 86400.0)      # (1)
    assert p.profile.segments and p.t_los_s < 86400.0
    p = plan_track(src, 1000.0, 1600.0)                                             # (2)
    assert not p.keyhole and p.profile.segments
    t = np.arange(p.t_aos_s, p.t_los_s, 0.01)
    c, g = p.profile.sample_array(t), p.profile.target_array(t)
    true_max = float(np.max(1000.0 * great_circle_deg(c[:, 0], c[:, 1], g[:, 0], g[:, 1])))
    assert true_max > 2.0 and p.max_error_mdeg == pytest.approx(true_max, rel=0.05)
    p = plan_track(src, 480.0, 4080.0, TrackLimits(el_max_deg=84.99))               # (3)
    assert p.keyhole and p.max_error_mdeg < 4000.0          # 3080 (free end: 2935)
    lim = TrackLimits(el_min_deg=84.5)                                              # (4)
    p = plan_track(src, 480.0, 4080.0, lim)
    t = np.arange(p.t_aos_s, p.t_los_s, 0.01)
    c = p.profile.sample_array(t)
    assert np.max(np.abs(np.diff(c[:, 2:4], axis=0))) <= 0.01 * 0.36 + 1e-9
    for x in (p.t_aos_s, p.t_los_s):
        s = p.profile.sample(x)
        assert abs(s.az_rate_deg_s) < 1e-9 and abs(s.el_rate_deg_s) < 1e-9


def test_the_node_reports_the_error_of_a_rise_or_set_plan():
    """trajectory_predict's unavoidable_error_mdeg (and with it on_target's check of the
    target) came only with a keyhole plan: a pass that rises inside the window, entered from
    rest, leaves the target by several mdeg and reported 0 (review helper-74)."""
    import datetime as dt
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(profile="tle", tle_line1=LEO_TLE[0], tle_line2=LEO_TLE[1], track_window_s=600.0)
    epoch = dt.datetime.fromisoformat(LEO_EPOCH.replace("Z", "")) + dt.timedelta(seconds=1000)
    profile, err = tp.build_profile(v, epoch, None)      # (the LEO pass sets at ~1300 s)
    assert profile.segments
    assert err > v["on_target_threshold_mdeg"], err
    v.update(profile="celestial", ra_deg=148.96969, dec_deg=69.67938)   # M82: up all day
    _, err = tp.build_profile(v, epoch, None)
    assert err == 0.0


def test_plan_track_refuses_bad_grids_and_windows_shorter_than_two_steps():
    """Audit helper-70 (low): dt_s 0 raised ZeroDivisionError, -1 and nan other errors; a
    keyhole_pad_s under a grid step made the LP infeasible or plan_axis raise; a window under
    ~1 s was refused as "inside the elevation limits for only 0.5 s" for a source always up."""
    src = FixedSource(10.0, 45.0)
    for dt in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt_s"):
            plan_track(src, 0.0, 600.0, dt_s=dt)
    for pad in (0.0, 0.5, math.nan):
        with pytest.raises(ValueError, match="keyhole_pad_s"):
            plan_track(src, 0.0, 600.0, keyhole_pad_s=pad)
    with pytest.raises(TrackRefused, match="shorter than two planning steps"):
        plan_track(src, 0.0, 0.6)
    assert plan_track(src, 0.0, 1.0).t_los_s == pytest.approx(1.0)
