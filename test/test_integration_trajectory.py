"""trajectory_predict through ROS: profiles switched by parameters, predicts files loaded/refused."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from antenna_interfaces.msg import PointingCommand
from antenna_interfaces.srv import LoadFile

from ros_harness import wait_until

pytestmark = pytest.mark.integration


def set_mode_caller(ros_loop):
    """``call(mode=..., ...)``: a blocking ~/set_mode request, its response."""
    from antenna_interfaces.srv import SetMode
    client = ros_loop.node.create_client(SetMode, '/trajectory_predict/set_mode')
    assert client.wait_for_service(timeout_sec=10.0)

    def call(**kw):
        fut = client.call_async(SetMode.Request(**kw))
        assert wait_until(fut.done, 30.0)
        return fut.result()
    return call


def test_predicts_file_loaded_and_bad_file_refused(ros_loop, tmp_path):
    good = tmp_path / 'pass.csv'
    good.write_text('time_s,az_deg,el_deg\n' + ''.join(
        f'{t},{10 + 0.01 * t},{30 + 0.005 * t}\n' for t in range(0, 400, 10)))
    bad = tmp_path / 'bad.csv'
    bad.write_text('time_s,az_deg,el_deg\n0,10,30\n10,nan,30\n20,10,30\n30,10,30\n')
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command')
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 1.0, 'el_deg': 40.0})
    assert wait_until(lambda: len(cmds) > 5, 20.0), ros_loop.log('trajectory_predict')
    assert cmds.last().az_deg == 1.0 and cmds.last().source == 'fixed'
    # a bad file is refused with its reason; the fixed profile stays
    res = ros_loop.set_params('trajectory_predict', {'predicts_file': str(bad),
                                                     'profile': 'predicts'})
    assert not res[0].successful and 'bad.csv' in res[0].reason, res[0].reason
    time.sleep(0.3)
    assert cmds.last().source == 'fixed' and cmds.last().az_deg == 1.0
    # the service loads a good file and switches to it
    client = ros_loop.node.create_client(LoadFile, '/trajectory_predict/load_predicts')
    assert client.wait_for_service(timeout_sec=10.0)
    fut = client.call_async(LoadFile.Request(path=str(good)))
    assert wait_until(fut.done, 10.0)
    assert fut.result().success, fut.result().message
    assert wait_until(lambda: cmds.last().source == 'predicts', 3.0)
    m = cmds.last()
    assert m.az_deg == pytest.approx(10.0, abs=0.05)
    assert m.az_rate_deg_s == pytest.approx(0.01, rel=1e-3)
    assert m.el_rate_deg_s == pytest.approx(0.005, rel=1e-3)
    fut = client.call_async(LoadFile.Request(path=str(tmp_path / 'missing.csv')))
    assert wait_until(fut.done, 10.0)
    assert not fut.result().success and 'missing.csv' in fut.result().message


def _ra_near_meridian_deg(lon_deg: float, hours_east: float = -1.5) -> float:
    """RA of a source `hours_east` hours from the meridian of the site now (for a visible
    target in a test that runs at any time of day)."""
    import datetime as dt

    import erfa
    now = dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)
    jd = 2440587.5 + (now - dt.datetime(1970, 1, 1)).total_seconds() / 86400.0
    gmst = erfa.gmst06(jd, 0.0, jd, 0.0)
    import math
    return (math.degrees(gmst) + lon_deg + 15.0 * hours_east) % 360.0


def test_operating_modes_and_real_targets(ros_loop):
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m', 'initial_az_deg': 10.0,
                                           'initial_el_deg': 40.0})
    ros_loop.start('position_controller', {})
    ra = _ra_near_meridian_deg(-116.8895)
    # on-target at 10 mdeg (default 2): the end of the slew below is a mode change, not a
    # settling test, and the PI's last mdeg take tens of seconds
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 10.0, 'el_deg': 40.0,
                                          'ra_deg': ra, 'dec_deg': 20.0,
                                          'target_name': 'test source',
                                          'on_target_threshold_mdeg': 10.0})
    assert wait_until(lambda: cmds.last() is not None and cmds.last().on_target, 30.0), \
        ros_loop.log('trajectory_predict')
    call = set_mode_caller(ros_loop)
    import datetime as dt
    from antenna_pointing.core.targets import BODIES, BodySource
    from antenna_pointing.nodes.trajectory_predict import ALL_PARAMS, site_from
    v = {s.name: s.default for s in ALL_PARAMS}
    # Sun avoidance (set while the profile is fixed: no real-target plan to re-check): a SLEW
    # to the Sun's direction is refused with the reason (below the elevation limit, for the
    # elevation)
    res = ros_loop.set_params('trajectory_predict', {'sun_avoidance_deg': 10.0})
    assert res[0].successful, res[0].reason
    s_az, s_el = (float(x[0]) for x in BodySource('sun', site_from(v), dt.datetime.now(
        dt.timezone.utc).replace(tzinfo=None)).position([0.0]))
    r = call(mode='SLEW', az_deg=s_az, el_deg=s_el)
    assert not r.accepted
    assert ('of the Sun' in r.reason) if s_el >= v['el_min_deg'] else ('elevation' in r.reason), \
        (s_el, r.reason)
    res = ros_loop.set_params('trajectory_predict', {'sun_avoidance_deg': 0.0})
    assert res[0].successful, res[0].reason

    # a celestial source near the meridian: tracked at about the sidereal rate
    r = call(mode='TRACK', target='celestial')
    assert r.accepted, r.reason
    assert wait_until(lambda: cmds.last().source == 'celestial', 5.0)
    m = cmds.last()
    assert m.mode == 'TRACK' and m.target == 'test source'
    assert 6.0 < m.el_deg < 90.0 and -270.0 <= m.az_deg <= 270.0
    rate = math.hypot(m.az_rate_deg_s * math.cos(math.radians(m.el_deg)), m.el_rate_deg_s)
    assert rate == pytest.approx(360.0 / 86164.1 * math.cos(math.radians(20.0)), rel=0.05)
    assert not m.on_target and m.time_to_target_s > 0.0     # still slewing there
    # the Sun, Moon or planet standing highest over the next hour: TRACK of profile body, each
    # command the body at its stamp; the one staying lowest (below the elevation limit all
    # hour) is refused with the reason (the Sun by night, say). Which case ran is printed.
    now = dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)
    hour = np.arange(0.0, 3601.0, 60.0)
    top = {b: float(np.max(BodySource(b, site_from(v), now).position(hour)[1])) for b in BODIES}
    high, low = max(top, key=top.get), min(top, key=top.get)
    el_min = v['el_min_deg']
    print(f'bodies, highest in the next hour: {high} {top[high]:.1f} deg, lowest {low} '
          f'{top[low]:.1f} deg')
    res = ros_loop.set_params('trajectory_predict', {'body': high})
    assert res[0].successful, res[0].reason
    r = call(mode='TRACK', target='body')
    tracking = r.accepted
    if top[high] > el_min + 2.0:
        assert r.accepted, r.reason
        assert wait_until(lambda: cmds.last().source == 'body', 5.0)
        m = cmds.last()
        g = BodySource(high, site_from(v), dt.datetime(1970, 1, 1) + dt.timedelta(
            microseconds=(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1000.0)
            ).sample(0.0)
        assert abs(m.el_deg - g.el_deg) < 1e-4 and abs((m.az_deg - g.az_deg + 180.0) % 360.0
                                                       - 180.0) < 1e-4, (high, m, g)
    elif top[high] < el_min - 2.0:              # every body below the limit all hour
        assert not r.accepted and 'elevation' in r.reason, (high, r.reason)
    else:                                       # at the limit: either, with the reason
        assert r.accepted or 'elevation' in r.reason, (high, top[high], r.reason)
    if top[low] < el_min - 2.0:
        res = ros_loop.set_params('trajectory_predict', {'body': low})
        if tracking:                            # the body plan re-made for it: refused
            assert not res[0].successful and 'elevation' in res[0].reason, (low, res[0].reason)
        else:                                   # (profile still celestial) TRACK it: refused
            assert res[0].successful, res[0].reason
            r = call(mode='TRACK', target='body')
            assert not r.accepted and 'elevation' in r.reason, (low, r.reason)
    r = call(mode='TRACK', target='celestial')
    assert r.accepted, r.reason
    assert wait_until(lambda: cmds.last().source == 'celestial', 5.0)
    # never above the horizon from 35 deg N: refused with the reason, the target stays
    res = ros_loop.set_params('trajectory_predict', {'dec_deg': -80.0})
    assert not res[0].successful and 'elevation' in res[0].reason, res[0].reason
    time.sleep(0.3)
    assert cmds.last().source == 'celestial' and cmds.last().el_deg > 6.0
    # TRACK of a satellite without a valid TLE: refused with the reason, the target stays
    r = call(mode='TRACK', target='tle')
    assert not r.accepted and 'TLE' in r.reason.upper(), r.reason
    time.sleep(0.3)
    assert cmds.last().source == 'celestial'
    # SLEW below the elevation limit refused; a valid SLEW and STOW accepted, STOP holds
    r = call(mode='SLEW', az_deg=30.0, el_deg=2.0)
    assert not r.accepted and 'elevation' in r.reason
    r = call(mode='SLEW', az_deg=15.0, el_deg=42.0)
    assert r.accepted, r.reason
    assert wait_until(lambda: cmds.last().mode == 'SLEW', 5.0)
    assert (cmds.last().az_deg, cmds.last().el_deg) == pytest.approx((15.0, 42.0))
    # ~12 s here; up to ~30 s when a stall of the machine hits the end of the slew (the PI's
    # integral then removes a tens-of-mdeg offset slowly): the bound is not the behaviour tested
    assert wait_until(lambda: cmds.last().on_target, 90.0), 'slew must reach the target'
    r = call(mode='STOW')
    assert r.accepted and wait_until(lambda: cmds.last().mode == 'STOW', 5.0)
    assert cmds.last().el_deg == pytest.approx(90.0)
    r = call(mode='STOP')
    assert r.accepted and wait_until(lambda: cmds.last().mode == 'STOP', 5.0)
    assert cmds.last().az_rate_deg_s == 0.0 and cmds.last().el_rate_deg_s == 0.0
    r = call(mode='DANCE')
    assert not r.accepted and 'unknown mode' in r.reason


def test_stow_holds_against_parameter_changes_and_commands_stay_inside_the_limits(ros_loop):
    """(1) A STOW accepted and a source parameter set right after it (within the tick): the
    STOW was silently cancelled in 3 of 5 tries; a profile change also took the antenna out of
    STOW with the request's other values unused. Parameters set while stowed are now kept for
    the next ~/set_mode TRACK, which then applies every one of them. (2) A STOW to a stow
    elevation outside the limits goes to the limit (a STOW is never refused) and WARNs. (3) A test profile beyond the limits
    (a sine to el 140) is clamped to them, flagged out of coverage and WARN on /diagnostics;
    a fixed az 360 is north on the wrap (0). (4) With slew_wrap as_given a SLEW's azimuth is
    the wrap position itself (-200, not 160 on the nearest branch), refused outside the wrap."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from ros_harness import node_status
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 360.0, 'el_deg': 40.0})
    assert wait_until(lambda: len(cmds) > 5, 30.0), ros_loop.log('trajectory_predict')
    assert cmds.last().az_deg == 0.0 and cmds.last().in_coverage
    call = set_mode_caller(ros_loop)
    for k in range(3):
        assert call(mode='STOW').accepted
        res = ros_loop.set_params('trajectory_predict', {'az_deg': 11.0 + k})
        assert res[0].successful
        time.sleep(0.3)
        assert cmds.last().mode == 'STOW' and cmds.last().el_deg == 90.0, cmds.last()
    res = ros_loop.set_params('trajectory_predict', {'profile': 'fixed', 'az_deg': 33.0,
                                                     'el_deg': 33.0})
    assert all(r.successful for r in res)
    time.sleep(0.3)
    assert cmds.last().mode == 'STOW', cmds.last()
    assert call(mode='TRACK').accepted
    assert wait_until(lambda: cmds.last().mode == 'TRACK', 3.0)
    assert (cmds.last().az_deg, cmds.last().el_deg) == (33.0, 33.0)
    # the target's name alone reaches the output at once (it lagged one change behind)
    assert ros_loop.set_params('trajectory_predict', {'target_name': 'cal'})[0].successful
    assert wait_until(lambda: cmds.last().target == 'cal', 2.0), cmds.last().target
    r = call(mode='SLEW', az_deg=-200.0, el_deg=40.0)       # nearest the antenna at 33
    assert r.accepted and wait_until(lambda: cmds.last().mode == 'SLEW', 3.0), r.reason
    assert cmds.last().az_deg == pytest.approx(160.0)
    assert ros_loop.set_params('trajectory_predict', {'slew_wrap': 'as_given'})[0].successful
    r = call(mode='SLEW', az_deg=-200.0, el_deg=40.0)
    assert r.accepted and wait_until(lambda: cmds.last().az_deg == pytest.approx(-200.0), 3.0)
    r = call(mode='SLEW', az_deg=300.0, el_deg=40.0)
    assert not r.accepted and 'outside the cable wrap' in r.reason, r.reason
    assert call(mode='TRACK').accepted                      # back to the profile (33, 33)
    # a stow elevation outside the limits: the STOW goes to the limit, never refused (it was
    # refused when asked for: audit helper-61), and /diagnostics warns
    res = ros_loop.set_params('trajectory_predict', {'stow_el_deg': 95.0})
    assert res[0].successful
    r = call(mode='STOW')
    assert r.accepted, r.reason
    assert wait_until(lambda: cmds.last().mode == 'STOW' and cmds.last().el_deg == 90.0, 3.0)
    assert wait_until(lambda: 'a STOW goes to 90' in
                      node_status(diags, 'trajectory_predict').message, 3.0)
    assert call(mode='TRACK').accepted
    assert ros_loop.set_params('trajectory_predict', {'stow_el_deg': 90.0})[0].successful
    res = ros_loop.set_params('trajectory_predict', {'profile': 'sine', 'el_deg': 95.0,
                                                     'sine_el_amplitude_deg': 45.0,
                                                     'sine_period_s': 2.0})
    assert all(r.successful for r in res)
    t0 = time.monotonic()
    time.sleep(2.5)
    w = cmds.since(t0)
    assert max(m.el_deg for m in w) <= 90.0 and min(m.el_deg for m in w) >= 45.0
    assert any(not m.in_coverage for m in w)
    assert wait_until(lambda: node_status(diags, 'trajectory_predict') is not None
                      and node_status(diags, 'trajectory_predict').level == DiagnosticStatus.WARN
                      and 'out of coverage' in node_status(diags, 'trajectory_predict').message,
                      3.0), node_status(diags, 'trajectory_predict')


def test_a_source_still_up_is_replanned_before_the_window_ends(ros_loop):
    """A real target is planned over track_window_s; at the window's end the command froze
    (rates 0, in_coverage false, /diagnostics OK) although the source was still up. It is now
    re-planned from now before the plan ends (2.5 s before, a quarter window): M82
    (circumpolar at the default site) with a 10-s window is tracked on, continuously, past the
    end of its first plan."""
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command', depth=3000)
    ros_loop.start('trajectory_predict', {'profile': 'celestial', 'ra_deg': 148.96969,
                                          'dec_deg': 69.67938, 'track_window_s': 10.0,
                                          'target_name': 'M82'})
    assert wait_until(lambda: len(cmds) > 5, 30.0), ros_loop.log('trajectory_predict')
    t0 = time.monotonic()
    time.sleep(12.0)
    w = cmds.since(t0)
    assert len(w) > 500
    assert all(m.in_coverage and m.mode == 'TRACK' for m in w), \
        [(i, m.in_coverage) for i, m in enumerate(w) if not m.in_coverage][:3]
    assert min(math.hypot(m.az_rate_deg_s, m.el_rate_deg_s) for m in w) > 1e-3
    step = max(abs(b.az_deg - a.az_deg) + abs(b.el_deg - a.el_deg) for a, b in zip(w, w[1:]))
    assert step < 1e-3, step                 # no jump at a re-plan (sidereal: ~1e-4 per tick)
    assert ros_loop.log('trajectory_predict').count('re-planned') >= 1
    # each command is the source at its own stamp (an independent evaluation at the node's
    # default site): the plan's start was taken after the planning, and the command lagged by
    # the planning time (~15 ms for M82 here: 0.05-0.08 mdeg at its sidereal rate; a keyhole
    # plan takes 0.2 s)
    import datetime as dt
    from antenna_pointing.core.targets import CelestialSource, Site
    from antenna_pointing.core.wrap import great_circle_deg
    site = Site.from_params(35.4259, -116.8895, 1002.0, -1.0, temperature_c=15.0,
                            relative_humidity=0.5, wavelength_um=35700.0)
    errs = []
    for m in w[::100]:
        utc = dt.datetime(1970, 1, 1) + dt.timedelta(
            microseconds=(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1000.0)
        g = CelestialSource(148.96969, 69.67938, site, utc).sample(0.0)
        err = 1000.0 * float(great_circle_deg(m.az_deg, m.el_deg, g.az_deg, g.el_deg))
        errs.append(err)
    assert max(errs) < 0.005, errs           # measured 4e-6; the old node 0.05-0.08


def test_a_real_target_plan_starts_at_its_own_epoch(closing, monkeypatch):
    """The plan of a real target is made for the instant t0 it starts from. The node took
    the plan's epoch before planning and t0 after it, so the command lagged the target by
    the planning time (0.2 s for a keyhole plan: 155 mdeg on a LEO pass). In process, with
    a planning that takes 0.3 s, at start-up and at a parameter change."""
    import datetime as dt
    from rclpy.parameter import Parameter
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    epochs = []
    real = tp.build_profile

    def slow(values, utc, enc_az, start_state=None):
        epochs.append(utc)
        time.sleep(0.3)
        return real(values, utc, enc_az, start_state)
    monkeypatch.setattr(tp, 'build_profile', slow)
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'profile': 'celestial', 'ra_deg': 148.96969, 'dec_deg': 69.67938})
    closing(d)

    def t0_utc(active):
        return dt.datetime(1970, 1, 1) + dt.timedelta(microseconds=active.t0_ns / 1000.0)
    assert abs((t0_utc(d.node.active) - epochs[-1]).total_seconds()) < 1e-5
    res = d.node.set_parameters([Parameter('ra_deg', value=150.0)])
    assert res[0].successful, res[0].reason
    assert abs((t0_utc(d.node._candidate) - epochs[-1]).total_seconds()) < 1e-5


@pytest.mark.parametrize('window_s', [7200.0, 86400.0])
def test_a_real_target_that_set_is_planned_for_its_next_pass(closing, monkeypatch, window_s):
    """A LEO pass ends inside the window: the node held the set point until the window's end
    (the next pass, 90 min later, went untracked unless the operator asked again). A grid step
    and 2 s after the set point it is now planned from then, and its plan is the next pass
    (the command waits at its rise point, out of coverage). With a day's window the grid step
    is 21.6 s: re-planned 2 s after the last visible sample the source was still up, and the
    one-sample interval was refused (review of 2026-12-23). In process, on a test clock."""
    import datetime as dt
    from antenna_pointing.core.targets import format_tle
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    # passes over the node's default site (DSS-14) at 290-990 s and 6360-6960 s after 00:00
    l1, l2 = format_tle(40001, "2026-06-01T00:00:00Z", 98.7, 150.0, 0.001, 0.0, 0.0, 14.2)
    epoch_ns = int((dt.datetime(2026, 6, 1) - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9
    now = {'ns': epoch_ns + 400 * 10**9}
    monkeypatch.setattr(tp.TrajectoryPredictNode, '_now_ns', lambda self: now['ns'])
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'profile': 'tle', 'tle_line1': l1, 'tle_line2': l2,
                       'track_window_s': window_s, 'keyhole_planning': False})
    closing(d)
    node = d.node
    node.pub.publish = lambda m: None
    node._tick()                                    # (the start-up plan swapped in)
    assert node._candidate is None
    first = node.active
    los, step = first.profile.t_los_s, first.profile.grid_step_s
    assert 570.0 < los < 600.0 and first.profile.t_aos_s == 0.0, (first.profile.t_aos_s, los)
    now['ns'] = first.t0_ns + int((los + step + 1.0) * 1e9)      # not yet
    node._replan_check()
    assert node._candidate is None
    now['ns'] = first.t0_ns + int((los + step + 3.0) * 1e9)
    node._replan_check()
    assert node._candidate is not None and node._candidate.t0_ns == now['ns']
    node._tick()                                    # swapped in at the next tick
    nxt = node.active.profile
    assert node.active is not first
    aos = (now['ns'] - epoch_ns) * 1e-9 + nxt.t_aos_s   # since 00:00
    assert 6340.0 < aos < 6390.0, aos
    wait = nxt.sample(0.0)
    assert wait.out_of_coverage and wait.az_rate_deg_s == 0.0
    assert abs(wait.el_deg - nxt.sample(nxt.t_aos_s).el_deg) < 1e-6   # at the rise point


def _leo_pass_node(closing, monkeypatch):
    """An in-process trajectory_predict tracking the LEO test pass (a keyhole plan over a
    1000-s window) on a test clock: ``(node, now)``, ``now['ns']`` the node's clock."""
    import datetime as dt
    from antenna_pointing.core.scenarios_targets import LEO_EPOCH, LEO_TLE
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    epoch = dt.datetime.fromisoformat(LEO_EPOCH.replace('Z', ''))
    now = {'ns': int((epoch - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9}
    monkeypatch.setattr(tp.TrajectoryPredictNode, '_now_ns', lambda self: now['ns'])
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'profile': 'tle', 'tle_line1': LEO_TLE[0], 'tle_line2': LEO_TLE[1],
                       'track_window_s': 1000.0})
    closing(d)
    node = d.node
    node.pub.publish = lambda m: None
    node._tick()
    return node, now


def test_a_replan_inside_a_keyhole_starts_from_the_command(closing, monkeypatch):
    """A LEO pass near the zenith: the keyhole plan lags the target by tens of degrees in AZ.
    A re-plan there (120 s before the window ends) started the new plan on the target, and
    the command stepped 50 deg (audit helper-70). It now starts from the command it replaces
    and rejoins the target within the drive limits. In process, on a test clock."""
    from antenna_pointing.core.wrap import TrackLimits
    node, now = _leo_pass_node(closing, monkeypatch)
    first = node.active
    assert first.profile.az_plan is not None            # the keyhole plan
    t_r = 885.0                     # 115 s before the window's end: re-planned
    old = first.profile.sample(t_r)
    lag = abs(old.az_deg - first.profile.target_sample(t_r).az_deg)
    assert lag > 20.0, lag           # (50 deg at 890 s)
    now['ns'] = first.t0_ns + int(t_r * 1e9)
    node._replan_check()
    assert node._candidate is not None, node.last_error
    node._tick()
    new = node.active.profile
    assert node.active is not first and node.active.t0_ns == now['ns']
    s = new.sample(0.0)
    assert abs(s.az_deg - old.az_deg) < 1e-6 and abs(s.el_deg - old.el_deg) < 1e-6
    assert abs(s.az_rate_deg_s - old.az_rate_deg_s) < 1e-6
    # within the planning limits, and on the target again once the keyhole is past
    lim = TrackLimits()
    t = np.arange(0.0, new.t_los_s, 0.05)
    c = new.sample_array(t)
    assert np.max(np.abs(c[:, 2:4])) <= lim.plan_margin * lim.az_rate_limit_deg_s + 1e-9
    assert np.max(np.abs(np.diff(c[:, 2:4], axis=0))) <= (
        0.05 * lim.plan_margin * lim.az_accel_limit_deg_s2 + 1e-9)
    # on the command's branch: no 360-deg unwind planned from it
    assert new.target_sample(0.0).az_deg == pytest.approx(
        first.profile.target_sample(t_r).az_deg, abs=1e-6)
    assert new.az_plan.t_end_s < new.t_los_s
    g = new.target_sample(new.az_plan.t_end_s + 1.0)
    assert abs(new.sample(new.az_plan.t_end_s + 1.0).az_deg - g.az_deg) < 1e-9


def test_raising_the_sun_zone_into_a_track_stops_it(closing, monkeypatch):
    """sun_avoidance_deg raised while the tracked source heads into the new zone was refused
    and the track went on into the Sun (review of 2026-12-23): now taken, and the track stops
    (holds at the encoder). In process, on a test clock, a source 3 deg from the Sun."""
    import datetime as dt
    import erfa
    from rclpy.parameter import Parameter
    from antenna_pointing.core.targets import BodySource
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    now = {'ns': int((utc - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9}
    monkeypatch.setattr(tp.TrajectoryPredictNode, '_now_ns', lambda self: now['ns'])
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    ra, dec = erfa.c2s(BodySource('sun', tp.site_from(v), utc, refraction=False)
                       .topocentric_gcrs_au([0.0])[0][0])
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'profile': 'celestial', 'ra_deg': math.degrees(ra) % 360.0,
                       'dec_deg': math.degrees(dec) + 3.0})
    closing(d)
    node = d.node
    node.pub.publish = lambda m: None
    node._tick()
    assert node.active.source == 'celestial' and node.active.mode == 'TRACK'
    node.enc_az, node.enc_el = 160.0, 30.0
    res = node.set_parameters([Parameter('sun_avoidance_deg', value=5.0)])
    assert res[0].successful, res[0].reason
    node._tick()
    a = node.active
    assert a.mode == 'STOP' and (a.profile.sample(0.0).az_deg, a.profile.sample(0.0).el_deg) \
        == pytest.approx((160.0, 30.0))
    assert 'of the Sun' in node.last_error
    # stopped, the zone can be changed either way; a TRACK of the source inside it is refused
    for zone in (2.0, 6.0):
        res = node.set_parameters([Parameter('sun_avoidance_deg', value=zone)])
        assert res[0].successful, res[0].reason
    node._tick()
    assert node.active.mode == 'STOP'
    from antenna_interfaces.srv import SetMode
    r = node._on_set_mode(SetMode.Request(mode='TRACK', target='celestial'), SetMode.Response())
    assert not r.accepted and 'of the Sun' in r.reason, r.reason
    # the monitor: /diagnostics is ERROR with the separation while the command is inside the
    # zone (say an operator's fixed test profile there), OK-level when it is not
    from antenna_interfaces.msg import PointingCommand
    from diagnostic_msgs.msg import DiagnosticStatus
    out = []
    node.pub_diag.publish = out.append
    saz, sel = (float(x[0]) for x in BodySource('sun', tp.site_from(v), utc).position([0.0]))
    for az, el in ((saz, sel + 1.0), (saz, sel + 30.0)):
        node.last_msg = PointingCommand(az_deg=az, el_deg=el)
        node._diagnostics()
    inside, outside = (next(st for st in arr.status if st.name == 'trajectory_predict')
                       for arr in out)
    kv = {k.key: k.value for k in inside.values}
    assert inside.level == DiagnosticStatus.ERROR and 'from the Sun' in inside.message
    assert float(kv['sun_separation_deg']) == pytest.approx(1.0, abs=0.05)
    assert 'from the Sun' not in outside.message


def test_on_target_in_a_keyhole_plan_means_on_the_target(closing):
    """A keyhole plan leaves the target near the zenith: an antenna on the planned command read
    on_target true while 27 deg off the satellite. In process, with a stand-in plan 5 deg off
    its target: on the command, not on the target, is not on target."""
    from antenna_pointing.core.trajectory import TrajectorySample
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'profile': 'fixed', 'az_deg': 10.0, 'el_deg': 80.0})
    closing(d)
    node, out = d.node, []
    node.pub.publish = out.append

    class Plan:
        def sample(self, t):
            return TrajectorySample(10.0, 80.0)

        def target_sample(self, t):
            return TrajectorySample(10.0, 85.0)
    for err_mdeg, on in ((5000.0, False), (0.0, True)):
        node._candidate = tp.Active(Plan(), 'TRACK', 'tle', 'sat', node._now_ns(), err_mdeg)
        node.enc_az, node.enc_el = 10.0, 80.0
        node._tick()
        assert out[-1].on_target is on, (err_mdeg, out[-1])


def sun_side_node(closing, monkeypatch, az_offset_deg=-30.0):
    """An in-process trajectory_predict on a test clock (2026-12-23 20:00 UTC), Sun zone 5 deg,
    holding a fixed point ``az_offset_deg`` of azimuth from the Sun, the encoder 30 deg before
    the Sun: ``(node, now, utc, site, sun_az_deg, sun_el_deg)``; ``now['ns']`` is the node's
    clock."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    now = {'ns': int((utc - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9}
    monkeypatch.setattr(tp.TrajectoryPredictNode, '_now_ns', lambda self: now['ns'])
    site = tp.site_from({s.name: s.default for s in tp.ALL_PARAMS})
    saz, sel = (float(x[0]) for x in BodySource('sun', site, utc).position([0.0]))
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'profile': 'fixed', 'az_deg': saz + az_offset_deg, 'el_deg': sel,
                       'sun_avoidance_deg': 5.0})
    closing(d)
    node = d.node
    out = []
    node.pub.publish = out.append
    node._tick()
    # the start-up TRACK's acquisition is checked at the first encoder sample: no command
    # before it
    assert out == [] and node._acq_pending
    node.enc_az, node.enc_el = saz - 30.0, sel
    return node, now, utc, site, saz, sel


def test_a_slew_across_the_sun_is_routed_around_it(closing, monkeypatch):
    """sun_avoidance_deg checked a SLEW's end point only: a slew from one side of the Sun to
    the other passed through it. Now the path is checked and the slew routed (over the Sun
    here), or refused with every route's reason; a slew clear of it is commanded as before, and
    STOW is never refused or routed. In process, on a test clock."""
    from antenna_interfaces.srv import SetMode
    from antenna_pointing.core.targets import sun_separation_deg
    from antenna_pointing.nodes import trajectory_predict as tp
    node, now, utc, site, saz, sel = sun_side_node(closing, monkeypatch)
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    node.pub.publish = lambda m: None

    def slew(az, el, mode='SLEW'):
        return node._on_set_mode(SetMode.Request(mode=mode, az_deg=az, el_deg=el),
                                 SetMode.Response())
    r = slew(saz + 30.0, sel)
    assert r.accepted, r.reason
    node._tick()
    a = node.active
    assert a.mode == 'SLEW' and a.source == 'slew_route'
    route = a.profile
    t, az, el = route.path(0.5)
    assert float(sun_separation_deg(site, utc, t, az, el).min()) > 5.0
    assert (az[0], el[0]) == pytest.approx((saz - 30.0, sel))
    assert (az[-1], el[-1]) == pytest.approx((saz + 30.0, sel))
    # the direct slew there passes within 0.1 deg of the Sun
    plan = tp.slew_path_plan(dict(v, sun_avoidance_deg=5.0), utc, (saz - 30.0, sel),
                             (saz + 30.0, sel))
    assert 'passes 0.1' in plan.refused['direct'], plan.refused
    # the commands follow the route, with its rates
    now['ns'] += int(30e9)
    out = []
    node.pub.publish = out.append
    from builtin_interfaces.msg import Time
    node._tick(Time(sec=now['ns'] // 10**9, nanosec=now['ns'] % 10**9))   # at the test clock
    s = route.sample((now['ns'] - a.t0_ns) * 1e-9)
    assert (out[-1].az_deg, out[-1].el_deg, out[-1].el_rate_deg_s) == pytest.approx(
        (s.az_deg, s.el_deg, s.el_rate_deg_s))
    # on target and the time to it are the route's end's (the route starts at the encoder:
    # on_target read true at its start, and the time to target was the next sample's)
    node.enc_az, node.enc_el = s.az_deg, s.el_deg        # the antenna on the route
    node._tick(Time(sec=now['ns'] // 10**9, nanosec=now['ns'] % 10**9))
    assert not out[-1].on_target
    assert out[-1].time_to_target_s == pytest.approx(route.duration_s - 30.0, abs=0.05)
    # clear of the Sun: the point, as before
    node.enc_az, node.enc_el = saz + 30.0, sel
    r = slew(saz + 30.0, sel + 10.0)
    assert r.accepted
    node._tick()
    assert node.active.source == 'fixed'
    node.enc_az, node.enc_el = saz - 30.0, sel     # STOW (at the zenith) is never routed
    r = slew(0.0, 0.0, mode='STOW')
    assert r.accepted, r.reason
    node._tick()
    assert node.active.mode == 'STOW' and node.active.source == 'fixed'
    # straight up the Sun's azimuth past it, the wrap too narrow to go beside it and the
    # zenith route through it too: refused with every route's reason, the active kept
    from rclpy.parameter import Parameter
    node.enc_az, node.enc_el = saz, sel - 15.0
    res = node.set_parameters([Parameter('az_wrap_min_deg', value=saz - 5.0),
                               Parameter('az_wrap_max_deg', value=saz + 5.0),
                               Parameter('sun_avoidance_deg', value=10.0)])
    assert all(x.successful for x in res), [x.reason for x in res]
    node._tick()
    before = node.active
    r = slew(saz, sel + 12.0)
    assert not r.accepted and 'no slew path stays clear' in r.reason, r.reason
    assert 'direct: passes' in r.reason and 'via elevation 90.0 deg: passes' in r.reason
    node._tick()
    assert node.active is before


def test_a_track_acquisition_across_the_sun_is_routed_around_it(closing, monkeypatch):
    """The slew onto a TRACK from the antenna was not checked for the Sun (a SLEW's path was):
    a held point or a star beyond the Sun was acquired straight through it. Now the direct
    acquisition is checked, and across the zone it is commanded as a route onto where the
    target is at the route's end, then the track (on_target and time_to_target are the route
    end's until then); with no route clear the TRACK is refused and the active kept; a clear
    acquisition is the track as before. In process, on a test clock."""
    import erfa
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from antenna_pointing.core.targets import BodySource, sun_separation_deg
    from antenna_pointing.core.wrap import AcquisitionRoute
    from antenna_pointing.nodes import trajectory_predict as tp
    node, now, utc, site, saz, sel = sun_side_node(closing, monkeypatch)
    out = []
    node.pub.publish = out.append

    def tick(dt_s=0.0):
        now['ns'] += int(dt_s * 1e9)
        node._tick(Time(sec=now['ns'] // 10**9, nanosec=now['ns'] % 10**9))
        return out[-1]
    # a held point beyond the Sun, set by parameter while tracking: routed
    res = node.set_parameters([Parameter('az_deg', value=saz + 30.0)])
    assert res[0].successful, res[0].reason
    tick()
    a = node.active
    assert a.mode == 'TRACK' and a.source == 'fixed' and isinstance(a.profile, AcquisitionRoute)
    t, az, el = a.profile.route.path(0.5)
    assert float(sun_separation_deg(site, utc, t, az, el).min()) > 5.0
    assert (az[0], el[0]) == pytest.approx((saz - 30.0, sel))
    assert (az[-1], el[-1]) == pytest.approx((saz + 30.0, sel))
    acq = a.profile.acquisition_s
    m = tick(20.0)
    s = a.profile.route.sample(20.0)
    assert (m.az_deg, m.el_deg) == pytest.approx((s.az_deg, s.el_deg))
    node.enc_az, node.enc_el = s.az_deg, s.el_deg          # the antenna on the route
    m = tick()
    assert not m.on_target and m.time_to_target_s == pytest.approx(acq - 20.0, abs=0.05)
    node.enc_az, node.enc_el = saz + 30.0, sel
    m = tick(acq)                                           # the route done: the point
    assert (m.az_deg, m.el_deg, m.mode) == pytest.approx((saz + 30.0, sel, 'TRACK'))
    assert m.on_target
    # a star beyond the Sun (the direct acquisition passes within the zone): the route ends
    # where the star is at the route's end, and the star is tracked from there
    ra, dec = erfa.c2s(BodySource('sun', site, utc, refraction=False)
                       .topocentric_gcrs_au([0.0])[0][0])
    star = {'ra_deg': (math.degrees(ra) + 25.0) % 360.0, 'dec_deg': math.degrees(dec)}
    from antenna_pointing.core.targets import make_source
    st = make_source('celestial', site, utc, **star)
    s0 = st.sample(0.0)
    start = (2.0 * saz - s0.az_deg, 2.0 * sel - s0.el_deg)   # the Sun midway
    node.enc_az, node.enc_el = start
    res = node.set_parameters_atomically([Parameter('ra_deg', value=star['ra_deg']),
                                          Parameter('dec_deg', value=star['dec_deg']),
                                          Parameter('profile', value='celestial')])
    assert res.successful, res.reason
    tick()
    a = node.active
    assert a.source == 'celestial' and isinstance(a.profile, AcquisitionRoute), a.profile
    t0 = (now['ns'] - a.t0_ns) * 1e-9
    _, plan = tp.acquisition_plan(node.params.values,
                                  tp.TrajectoryPredictNode._utc_of(a.t0_ns), start, (0.0, 0.0),
                                  a.profile.profile)
    assert 'passes' in plan.refused['direct'], plan.refused
    t, az, el = a.profile.route.path(0.5)
    assert float(sun_separation_deg(site, tp.TrajectoryPredictNode._utc_of(a.t0_ns), t, az,
                                    el).min()) > 5.0
    acq = a.profile.acquisition_s
    end, target = a.profile.route.sample(acq), a.profile.profile.sample(acq)
    assert 1000.0 * float(tp.great_circle_deg(end.az_deg, end.el_deg, target.az_deg,
                                              target.el_deg)) < 5.0
    m = tick(acq + 1.0 - t0)
    assert (m.az_deg, m.el_deg) == pytest.approx((target.az_deg, target.el_deg), abs=0.01)
    # clear of the Sun: the track as it is (the antenna beside the star)
    node.enc_az, node.enc_el = m.az_deg, m.el_deg + 10.0
    res = node.set_parameters([Parameter('dec_deg', value=star['dec_deg'] + 0.5)])
    assert res[0].successful, res[0].reason
    tick()
    assert not isinstance(node.active.profile, AcquisitionRoute)
    # no route clear (the wrap too narrow to go beside the Sun, over it through it too):
    # refused with the reason, the active kept
    node.enc_az, node.enc_el = saz, sel - 15.0
    res = node.set_parameters_atomically([
        Parameter('profile', value='fixed'), Parameter('az_deg', value=saz),
        Parameter('el_deg', value=sel - 15.0), Parameter('az_wrap_min_deg', value=saz - 5.0),
        Parameter('az_wrap_max_deg', value=saz + 5.0),
        Parameter('sun_avoidance_deg', value=10.0)])
    assert res.successful, res.reason
    tick()
    before = node.active
    res = node.set_parameters([Parameter('el_deg', value=sel + 12.0)])
    assert not res[0].successful and 'acquisition: no slew path stays clear' in \
        res[0].reason, res[0].reason
    assert node.last_error.startswith('acquisition: no slew path stays clear')
    assert node.params.values['el_deg'] == sel - 15.0
    tick()
    assert node.active is before


def test_the_start_up_track_and_a_raised_zone_check_the_acquisition(closing, monkeypatch):
    """The start-up TRACK was planned before any encoder sample and its acquisition never
    checked; now nothing is published until the first sample, and the TRACK is planned from
    it (routed here: the held point is beyond the Sun). Raising sun_avoidance_deg while the
    antenna slews straight at the Sun is taken (a safety setting), the track stops at the
    encoder: no route leaves from 1 deg before the Sun at 0.8 deg/s. In process."""
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from antenna_pointing.core.wrap import AcquisitionRoute
    node, now, utc, site, saz, sel = sun_side_node(closing, monkeypatch, az_offset_deg=30.0)
    out = []
    node.pub.publish = out.append
    node._tick(Time(sec=now['ns'] // 10**9, nanosec=now['ns'] % 10**9))
    a = node.active
    assert len(out) == 1 and not node._acq_pending
    assert a.mode == 'TRACK' and isinstance(a.profile, AcquisitionRoute)
    assert (out[-1].az_deg, out[-1].el_deg) == pytest.approx((saz - 30.0, sel))
    # the zone off, a direct TRACK onto the point; the antenna 1 deg before the Sun, at speed
    res = node.set_parameters([Parameter('sun_avoidance_deg', value=0.0)])
    assert res[0].successful
    res = node.set_parameters([Parameter('az_deg', value=saz + 31.0)])
    assert res[0].successful
    node._tick()
    assert not isinstance(node.active.profile, AcquisitionRoute)
    node.enc_az, node.enc_el, node.enc_rate = saz - 1.0, sel, (0.8, 0.0)
    res = node.set_parameters([Parameter('sun_avoidance_deg', value=5.0)])
    assert res[0].successful, res[0].reason
    assert node.params.values['sun_avoidance_deg'] == 5.0
    node._tick()
    a = node.active
    assert a.mode == 'STOP' and a.profile.sample(0.0).az_deg == pytest.approx(saz - 1.0)
    assert node.last_error.startswith('acquisition:'), node.last_error


def _lockstep_encoder(node, t_ns: int, tick: int, az_deg: float = 10.0) -> None:
    from antenna_interfaces.msg import EncoderState
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header
    node._on_encoder(EncoderState(header=Header(stamp=Time(sec=t_ns // 10**9,
                                                           nanosec=t_ns % 10**9)),
                                  tick=tick, az_deg=az_deg, el_deg=45.0))


def _ramp_run_of_a_second(closing):
    """An in-process lock-step trajectory_predict with a 0.5-deg/s AZ ramp, its /encoder
    callback fed 50 ticks (1 s) from the default epoch: ``(node, published commands, epoch
    ns, tick ns)``."""
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'lockstep': True, 'profile': 'ramp', 'ramp_az_rate_deg_s': 0.5})
    closing(d)
    node, out = d.node, []
    node.pub.publish = out.append
    epoch, dt_ns = 1_767_225_600 * 10**9, 20_000_000
    for k in range(50):
        _lockstep_encoder(node, epoch + k * dt_ns, k)
    return node, out, epoch, dt_ns


def test_lockstep_command_starts_over_with_a_restarted_plant(closing):
    """Lock-step audit L2: trajectory_predict had no restart handling. A plant started again
    at a later epoch was answered as the next tick (a ramp went on from the old run's start,
    100 s of it ahead), and at an earlier one the profile's time was negative. The command
    starts over at the new tick 0 now, as a node started with the plant would: the new run
    gets the old run's commands. In process, the node's /encoder callback called directly."""
    node, out, epoch, dt_ns = _ramp_run_of_a_second(closing)
    first = [m.az_deg for m in out[:3]]
    assert out[-1].az_deg == pytest.approx(first[0] + 0.5 * 0.98)
    for start in (epoch + 100 * 10**9, epoch - 100 * 10**9):      # later, then earlier
        n0 = len(out)
        for k in range(3):
            _lockstep_encoder(node, start + k * dt_ns, k, az_deg=20.0)
        assert [m.az_deg for m in out[n0:]] == pytest.approx(first), start
        assert [m.header.stamp.sec for m in out[n0:]] == [start // 10**9] * 3
    assert node.gate.restarts == 2


def test_lockstep_a_request_timed_in_another_run_starts_at_the_tick(closing, monkeypatch):
    """Review helper-79, M3: a parameter change validated while the node started over at a
    restart was timed in the old run (its sim time), and installed at the new tick 0 its ramp
    ran 100 s ahead: a 59-deg command step. The restart times new requests in the new run,
    and a request timed in another run (before a restart, or before the first tick) starts
    at the tick it is installed at. A request of the same run is not (review helper-83: an age
    limit of 1 s of sim time took a keyhole re-plan, 0.23 s of wall time at 4x real time, for
    another run's and re-planned it without its start state: a 50-deg step)."""
    from rclpy.parameter import Parameter
    from antenna_pointing.nodes import trajectory_predict as tp
    node, out, epoch, dt_ns = _ramp_run_of_a_second(closing)
    real, armed = tp.build_profile, [True]

    def change_meanwhile(*a, **kw):         # the parameter thread, inside the restart
        if armed and armed.pop():
            assert node.set_parameters([Parameter('ramp_az_rate_deg_s', value=0.6)])[0] \
                .successful
        return real(*a, **kw)
    monkeypatch.setattr(tp, 'build_profile', change_meanwhile)
    start = epoch + 100 * 10**9
    for k in range(3):
        _lockstep_encoder(node, start + k * dt_ns, k, az_deg=20.0)
    assert not armed and [m.az_deg for m in out[-3:]] == pytest.approx([0.0, 0.012, 0.024])
    # a request timed in another run (before the restart), installed at the next tick:
    # started there
    node._candidate = tp.Active(tp.make_profile('ramp', az_rate_deg_s=1.0), 'TEST', 'ramp',
                                'ramp', start - 50 * 10**9, run=node._run - 1)
    _lockstep_encoder(node, start + 3 * dt_ns, 3, az_deg=20.0)
    _lockstep_encoder(node, start + 4 * dt_ns, 4, az_deg=20.0)
    assert [m.az_deg for m in out[-2:]] == pytest.approx([0.0, 0.02])


def test_lockstep_a_request_of_the_same_run_keeps_its_time(closing):
    """Review helper-83: a request timed many ticks before it is installed (a plan that took
    longer than a second of sim time) was taken for another run's and started at the tick."""
    from antenna_pointing.nodes import trajectory_predict as tp
    node, out, epoch, dt_ns = _ramp_run_of_a_second(closing)
    t0 = epoch + 49 * dt_ns
    node._candidate = tp.Active(tp.make_profile('ramp', az_rate_deg_s=1.0), 'TEST', 'ramp',
                                'ramp', t0 - 2 * 10**9, run=node._run_now())
    _lockstep_encoder(node, epoch + 50 * dt_ns, 50)
    assert out[-1].az_deg == pytest.approx(1.0 * (2.0 + 0.02))


def test_lockstep_a_slew_before_the_first_tick_is_refused_when_the_sun_is_watched(closing):
    """Review helper-83: in lock-step, before the plant's first tick the node has no sim time
    (the unset /clock is 1970): a SLEW's Sun check was made for that epoch. With
    sun_avoidance_deg on it is refused, with the reason, until the plant runs; a STOW (never
    refused) is taken."""
    from antenna_interfaces.srv import SetMode
    from ros_harness import InProcessNode
    from antenna_pointing.nodes import trajectory_predict as tp
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'lockstep': True, 'profile': 'fixed', 'sun_avoidance_deg': 5.0})
    closing(d)
    node = d.node
    node.enc_az, node.enc_el = 10.0, 45.0

    def ask(mode):
        return node._on_set_mode(SetMode.Request(mode=mode, az_deg=20.0, el_deg=40.0),
                                 SetMode.Response())
    r = ask('SLEW')
    assert not r.accepted and 'first /encoder tick' in r.reason
    assert ask('STOW').accepted
    _lockstep_encoder(node, 1_767_225_600 * 10**9, 0)
    assert ask('SLEW').accepted


class _Drive:
    """trajectory_predict in process, its ticks stamped by the test (lock-step-like), its
    commands captured (audit helper-102)."""

    def __init__(self, closing, params, monkeypatch=None, t_ns=None):
        from ros_harness import InProcessNode
        from antenna_pointing.nodes import trajectory_predict as tp
        if monkeypatch is not None:         # the node's clock is the test's
            monkeypatch.setattr(tp.TrajectoryPredictNode, '_now_ns', lambda node: self.t)
        self.t = t_ns
        d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict', params)
        closing(d)
        self.node = d.node
        self.msgs = []
        self.node.pub.publish = self.msgs.append
        self.t = self.node.active.t0_ns if t_ns is None else t_ns

    def tick(self, dt_s=0.02):
        from builtin_interfaces.msg import Time
        self.t += int(round(dt_s * 1e9))
        self.node._tick(Time(sec=self.t // 10**9, nanosec=self.t % 10**9))
        return self.msgs[-1]

    def run(self, seconds, dt_s=0.02):
        for _ in range(int(round(seconds / dt_s))):
            self.tick(dt_s)
        return self.msgs[-1]

    def set(self, **kw):
        from rclpy.parameter import Parameter
        return self.node.set_parameters([Parameter(k, value=v) for k, v in kw.items()])

    def encoder(self, az, el, az_rate=0.0, el_rate=0.0):
        from antenna_interfaces.msg import EncoderState
        self.node._on_encoder(EncoderState(az_deg=az, el_deg=el, az_rate_deg_s=az_rate,
                                           el_rate_deg_s=el_rate))

    def mode(self, mode, az=0.0, el=0.0):
        from antenna_interfaces.srv import SetMode
        return self.node._on_set_mode(SetMode.Request(mode=mode, az_deg=az, el_deg=el),
                                      SetMode.Response())


@pytest.mark.parametrize('profile,extra,change', [
    ('predicts', {}, {'rate_limit_deg_s': 0.7}),
    ('predicts', {}, {'dut1_s': -0.11}),
    ('ramp', {'ramp_az_rate_deg_s': 0.1, 'az_deg': 10.0}, {'el_max_deg': 89.0}),
    ('sine', {'sine_az_amplitude_deg': 5.0, 'sine_period_s': 60.0, 'az_deg': 10.0},
     {'temperature_c': 20.0})])
def test_a_limit_or_site_change_goes_on_with_the_profile(closing, tmp_path, profile, extra,
                                                         change):
    """Audit (helper-102, high): any profile key restarted the running profile from its start:
    a predicts table went back to its first row (az 20 -> 10), a sine stepped 4.3 deg. A
    change of a key that is not the profile's own goes on with it."""
    path = tmp_path / 'p.csv'
    path.write_text('time_s,az_deg,el_deg\n' + ''.join(
        f'{t},{10 + 0.1 * t:.6f},{40 + 0.05 * t:.6f}\n' for t in range(601)))
    if profile == 'predicts':
        extra = {'predicts_file': str(path)}
    d = _Drive(closing, {'profile': profile, **extra})
    before = d.run(100.0)
    assert all(r.successful for r in d.set(**change))
    after = d.tick()
    assert abs(after.az_deg - before.az_deg) < 0.01 and abs(after.el_deg - before.el_deg) < 0.01
    assert abs(after.az_rate_deg_s - before.az_rate_deg_s) < 0.01
    # the profile's own key starts it anew, as before
    own = {'predicts': {'predicts_file': str(path)}, 'ramp': {'ramp_az_rate_deg_s': 0.1},
           'sine': {'sine_period_s': 60.0}}[profile]
    assert all(r.successful for r in d.set(**own))
    assert abs(d.tick().az_deg - 10.0) < 0.05


def test_a_parameter_change_in_a_keyhole_plan_starts_from_the_command(closing, monkeypatch):
    """Audit (helper-102, high): a dut1_s change on a LEO pass's keyhole plan planned anew
    from the target, which the plan lags: the command stepped 44-50 deg in AZ."""
    from rclpy.parameter import Parameter
    node, now = _leo_pass_node(closing, monkeypatch)
    first = node.active
    t_c = 870.0
    old = first.profile.sample(t_c)
    assert abs(old.az_deg - first.profile.target_sample(t_c).az_deg) > 20.0   # in the keyhole
    now['ns'] = first.t0_ns + int(t_c * 1e9)
    assert node.set_parameters([Parameter('dut1_s', value=-0.11)])[0].successful
    node._tick()
    s = node.active.profile.sample(0.0)
    assert node.active is not first
    # (EL is on the target, moved 0.1 mdeg by the dut1_s change itself)
    assert abs(s.az_deg - old.az_deg) < 1e-6 and abs(s.el_deg - old.el_deg) < 1e-3


def test_stop_holds_where_the_antenna_can_stop(closing):
    """Audit (helper-102, medium): STOP held the encoder position of the request; a slewing
    antenna ran v|v|/2a past it (0.8 deg at 0.8 deg/s) and drove back."""
    d = _Drive(closing, {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.8, 'az_deg': 10.0})
    d.run(1.0)
    d.encoder(100.0, 45.0, az_rate=0.8)
    assert d.mode('STOP').accepted
    m = d.tick()
    assert m.mode == 'STOP' and m.az_deg == pytest.approx(100.0 + 0.8 ** 2 / (2 * 0.4))
    assert m.el_deg == pytest.approx(45.0)


def test_a_target_outside_the_limits_is_refused_while_tracked(closing, tmp_path):
    """Audit (helper-102, medium): a fixed point or a predicts table outside the limits was
    accepted and commanded held at the limit (a SLEW there is refused). Refused while it is
    tracked; with nothing tracked (a STOW) a limit change is taken and a TRACK refused."""
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': 100.0, 'el_deg': 45.0})
    d.encoder(100.0, 45.0)
    d.run(0.1)
    r = d.set(el_deg=3.0)[0]
    assert not r.successful and 'elevation 3 deg outside the limits' in r.reason
    r = d.set(az_wrap_min_deg=120.0)[0]
    assert not r.successful and 'no branch inside the cable wrap' in r.reason
    path = tmp_path / 'low.csv'
    path.write_text(''.join(f'{t},{100 + 0.01 * t},{2 + 0.001 * t}\n' for t in range(100)))
    r = d.set(predicts_file=str(path), profile='predicts')
    assert r[0].successful and not r[1].successful
    assert 'no row inside the elevation limits' in r[1].reason
    assert d.tick().el_deg == pytest.approx(45.0)
    assert d.mode('STOW').accepted
    d.tick()
    assert d.set(az_wrap_min_deg=120.0)[0].successful          # nothing tracked
    r = d.mode('TRACK')
    assert not r.accepted and 'no branch inside the cable wrap' in r.reason


def test_profiles_go_on_a_branch_of_the_cable_wrap(closing):
    """Audit (helper-102, low): a sine based at az 300 on the +-270 wrap sat clamped at 270;
    a fixed target at az 100 with the antenna at -250 was commanded at 100 (a 350-deg slew)
    where -260 is 10 deg away; with a [10, 350] wrap a STOW to stow_az_deg 0 was refused."""
    d = _Drive(closing, {'profile': 'sine', 'az_deg': 300.0, 'sine_az_amplitude_deg': 1.0})
    m = d.run(5.0)
    assert -61.0 < m.az_deg < -59.0 and m.in_coverage
    d.encoder(-250.0, 45.0)
    assert all(r.successful for r in d.set(profile='fixed', az_deg=100.0))
    assert d.tick().az_deg == pytest.approx(-260.0)
    assert all(r.successful for r in d.set(az_wrap_min_deg=10.0, az_wrap_max_deg=350.0,
                                           az_deg=100.0))
    d.encoder(100.0, 45.0)
    r = d.mode('STOW')
    assert r.accepted, r.reason
    assert d.tick().az_deg == pytest.approx(10.0)


#: 2026-03-20 17:00 UTC: the Sun at az 121.2, el 36.1 from DSS-14
SUN_AT_121_NS = 1774026000 * 10**9


def _table(tmp_path, name='t.csv'):
    """A predicts table from az 141, el 36 (east of the Sun at SUN_AT_121_NS), moving away."""
    path = tmp_path / name
    path.write_text('time_s,az_deg,el_deg\n' + ''.join(
        f'{t},{141 + 0.005 * t:.6f},{36 + 0.002 * t:.6f}\n' for t in range(0, 3601, 10)))
    return str(path)


def test_a_table_acquired_around_the_sun_goes_on_after_its_route(closing, monkeypatch,
                                                                 tmp_path):
    """Review helper-105 (high): a table whose acquisition was routed around the Sun stays
    wrapped in its route, which the going-on test took for 'on the route' for good: a
    rate_limit_deg_s change 1500 s in sent it back to its first row (az 148.5 -> 141)."""
    from antenna_pointing.core.wrap import AcquisitionRoute
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': 101.0, 'el_deg': 36.0}, monkeypatch,
               SUN_AT_121_NS)
    d.encoder(101.0, 36.0)
    d.tick()
    assert all(r.successful for r in d.set(sun_avoidance_deg=5.0))
    assert all(r.successful for r in d.set(predicts_file=_table(tmp_path), profile='predicts'))
    d.tick()
    assert isinstance(d.node.active.profile, AcquisitionRoute)
    m = d.run(1500.0, dt_s=0.5)
    assert m.az_deg == pytest.approx(148.5, abs=0.01)
    d.encoder(m.az_deg, m.el_deg, az_rate=0.005, el_rate=0.002)
    assert all(r.successful for r in d.set(rate_limit_deg_s=0.7))
    assert d.tick(0.5).az_deg == pytest.approx(148.5 + 0.0025, abs=0.001)


def test_the_sun_zone_raised_during_the_slew_onto_a_table_routes_it(closing, monkeypatch,
                                                                   tmp_path):
    """Review helper-105 (high, safety): a table that goes on skipped the acquisition check,
    so the zone raised while the antenna slewed onto the table across the Sun was taken with
    no route, and the antenna slewed on through the Sun."""
    from antenna_pointing.core.wrap import AcquisitionRoute
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': 101.0, 'el_deg': 36.0}, monkeypatch,
               SUN_AT_121_NS)
    d.encoder(101.0, 36.0)
    d.tick()
    assert all(r.successful for r in d.set(predicts_file=_table(tmp_path), profile='predicts'))
    d.run(5.0)
    d.encoder(104.0, 36.0, az_rate=0.8)              # slewing at the Sun (az 121) toward 141
    assert all(r.successful for r in d.set(sun_avoidance_deg=5.0))
    m = d.tick()
    assert isinstance(d.node.active.profile, AcquisitionRoute) and m.mode == 'TRACK'


def _tracking_table(closing, monkeypatch, tmp_path, az, el, rows: str):
    """A _Drive on the SUN_AT_121_NS clock, the antenna at (az, el), tracking the predicts
    table ``rows`` (CSV text) loaded at its first tick."""
    path = tmp_path / 'rows.csv'
    path.write_text(rows)
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': az, 'el_deg': el}, monkeypatch,
               SUN_AT_121_NS)
    d.encoder(az, el)
    d.tick()
    assert all(r.successful for r in d.set(predicts_file=str(path), profile='predicts'))
    return d


def test_a_past_conjunction_of_a_table_going_on_is_not_checked(closing, monkeypatch, tmp_path):
    """Review helper-105: a table going on was checked for the Sun over its rows already
    flown: raising the zone 20 minutes after a conjunction stopped the track."""
    d = _tracking_table(closing, monkeypatch, tmp_path, 129.0, 36.0, ''.join(
        f'{t},{min(129.0 + 0.03 * t, 167.0):.4f},36.0\n' for t in range(0, 3601, 10)))
    m = d.run(1300.0, dt_s=0.5)        # 20 min ago 8 deg from the Sun, now 32 deg away
    d.encoder(m.az_deg, m.el_deg)
    r = d.set(sun_avoidance_deg=9.5)[0]
    assert r.successful, r.reason
    assert d.tick(0.5).mode == 'TRACK', d.node.last_error


def test_lockstep_a_change_before_the_first_tick_then_a_limit_change_goes_on(closing):
    """Review helper-105: a request restarted at the first tick of another lock-step run kept
    its old run, and every later change that goes on restarted the profile (az 20 -> 0)."""
    from ros_harness import InProcessNode
    from rclpy.parameter import Parameter
    from antenna_pointing.nodes import trajectory_predict as tp
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'lockstep': True, 'profile': 'ramp', 'ramp_az_rate_deg_s': 0.5})
    closing(d)
    node, out = d.node, []
    node.pub.publish = out.append
    assert node.set_parameters([Parameter('ramp_az_rate_deg_s', value=0.2)])[0].successful
    epoch, dt_ns = 1_767_225_600 * 10**9, 20_000_000
    for k in range(500):                                   # 10 s
        _lockstep_encoder(node, epoch + k * dt_ns, k)
    before = out[-1].az_deg
    assert before == pytest.approx(0.2 * 499 * 0.02, abs=1e-6)
    assert node.set_parameters([Parameter('rate_limit_deg_s', value=0.7)])[0].successful
    _lockstep_encoder(node, epoch + 500 * dt_ns, 500)
    assert out[-1].az_deg == pytest.approx(before + 0.2 * 0.02, abs=1e-6)


def test_a_profile_goes_on_on_its_branch_when_the_wrap_changes(closing, tmp_path):
    """Review helper-105: widening the wrap flipped a sine based at 300 (running at -60) by
    +360 deg; a table that a narrowed wrap no longer holds was refused during a STOW."""
    d = _Drive(closing, {'profile': 'sine', 'az_deg': 300.0, 'sine_az_amplitude_deg': 1.0})
    m = d.run(5.0)
    assert all(r.successful for r in d.set(az_wrap_max_deg=360.0))
    assert abs(d.tick().az_deg - m.az_deg) < 0.01
    path = tmp_path / 'p.csv'
    path.write_text(''.join(f'{t},{100 + 0.01 * t},45\n' for t in range(100)))
    assert all(r.successful for r in d.set(predicts_file=str(path), profile='predicts'))
    d.encoder(100.0, 45.0)
    d.tick()
    assert d.mode('STOW').accepted
    d.tick()
    r = d.set(az_wrap_min_deg=-50.0, az_wrap_max_deg=50.0)
    assert all(x.successful for x in r), [x.reason for x in r]


def test_a_profile_clamped_at_the_wrap_stays_on_its_branch(closing):
    """Review helper-108: a sine 260 +- 20 at its peak (commanded held at the 270 wrap limit)
    jumped -350 deg on a temperature_c change: its branch was taken through the wrap's choice,
    which can only answer a branch inside."""
    d = _Drive(closing, {'profile': 'sine', 'az_deg': 260.0, 'sine_az_amplitude_deg': 20.0,
                         'sine_period_s': 60.0})
    m = d.run(15.0)                                          # the peak: 280, held at 270
    assert m.az_deg == pytest.approx(270.0)
    assert all(r.successful for r in d.set(temperature_c=20.0))
    assert d.tick().az_deg == pytest.approx(270.0)


def test_a_change_on_a_tables_acquisition_route_keeps_the_tables_time(closing, monkeypatch,
                                                                     tmp_path):
    """Review helper-108: a change 40 s into a table's acquisition route (around the Sun)
    restarted the table at row 0 from then: it ran 40.5 s late for good."""
    from antenna_pointing.core.wrap import AcquisitionRoute
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': 101.0, 'el_deg': 36.0,
                         'sun_avoidance_deg': 5.0}, monkeypatch, SUN_AT_121_NS)
    d.encoder(101.0, 36.0)
    d.tick()
    t_load = d.t
    assert all(r.successful for r in d.set(predicts_file=_table(tmp_path), profile='predicts'))
    d.tick()
    assert isinstance(d.node.active.profile, AcquisitionRoute)
    m = d.run(40.0, dt_s=0.5)
    d.encoder(m.az_deg, m.el_deg, m.az_rate_deg_s, m.el_rate_deg_s)
    assert all(r.successful for r in d.set(temperature_c=20.0))
    m = d.run(1400.0, dt_s=0.5)
    t = (d.t - t_load) * 1e-9 - 0.02         # (the table was taken at the tick after t_load)
    assert m.az_deg == pytest.approx(141.0 + 0.005 * t, abs=0.002)


def test_a_going_on_table_is_checked_on_its_rows_ahead(closing, monkeypatch, tmp_path):
    """Review helper-108: only the Sun check skipped the rows already flown: a wrap that holds
    every row ahead was refused, a table whose rows ahead all lie below a raised el_min_deg
    was accepted, and an ended table had only its row 0 checked for the Sun (a zone raised
    while it held its last row, 36 deg from the Sun, stopped it)."""
    d = _tracking_table(closing, monkeypatch, tmp_path, 100.0, 40.0, ''.join(   # az 100-244
        f'{t},{100 + 0.04 * t:.3f},{40.0 if t < 3000 else 20.0}\n' for t in range(0, 3601, 10)))
    m = d.run(3020.0, dt_s=1.0)
    d.encoder(m.az_deg, m.el_deg, 0.04)
    r = d.set(az_wrap_min_deg=180.0)[0]
    assert r.successful, r.reason
    r = d.set(el_min_deg=25.0)[0]
    assert not r.successful and 'no row ahead inside the elevation limits' in r.reason
    ended = tmp_path / 'e.csv'                               # ends at 1300 s, 36 deg away
    ended.write_text(''.join(f'{t},{129.0 + 0.03 * t:.3f},36.0\n' for t in range(0, 1301, 10)))
    assert all(x.successful for x in d.set(az_wrap_min_deg=-270.0))
    assert all(x.successful for x in d.set(predicts_file=str(ended)))
    m = d.run(1500.0, dt_s=0.5)
    d.encoder(m.az_deg, m.el_deg)
    r = d.set(sun_avoidance_deg=9.5)[0]
    assert r.successful, r.reason
    assert d.tick(0.5).mode == 'TRACK', d.node.last_error


def test_lockstep_a_table_requested_in_another_run_is_acquired_from_this_runs_antenna(
        closing, tmp_path):
    """Review helper-111: a TRACK of a table timed in another lock-step run kept the
    acquisition planned from that run's encoder (az 160): in this run the antenna at az 101
    was commanded straight onto the table at 141 across the Sun at 121. It is planned again
    from this run's encoder: routed around the Sun."""
    from antenna_interfaces.msg import EncoderState
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header
    from ros_harness import InProcessNode
    from antenna_pointing.core.wrap import AcquisitionRoute
    from antenna_pointing.nodes import trajectory_predict as tp
    d = InProcessNode(tp.TrajectoryPredictNode, 'trajectory_predict',
                      {'lockstep': True, 'profile': 'fixed', 'az_deg': 160.0, 'el_deg': 36.0,
                       'sun_avoidance_deg': 5.0, 'predicts_file': _table(tmp_path)})
    closing(d)
    node = d.node
    node.pub.publish = lambda m: None
    k = [0]

    def enc(az):
        t = SUN_AT_121_NS + k[0] * 20_000_000
        node._on_encoder(EncoderState(header=Header(stamp=Time(sec=t // 10**9,
                                                               nanosec=t % 10**9)),
                                      tick=k[0], az_deg=az, el_deg=36.0))
        k[0] += 1
    for _ in range(5):
        enc(160.0)
    assert node.set_parameters([Parameter('profile', value='predicts')])[0].successful
    node._candidate.run = node._run - 1          # (timed before a restart of the plant)
    enc(101.0)
    assert isinstance(node.active.profile, AcquisitionRoute)


def test_a_command_faster_than_the_drives_is_a_warning(closing):
    """Audit (helper-102, 7): a 20-deg/s ramp or a sine of 11 000 deg/s was accepted with the
    0.8-deg/s rate limit and nothing said it. It stays accepted (the controller's limits take
    it), and /diagnostics is WARN with the peak rate while it runs."""
    d = _Drive(closing, {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.5})
    published = []
    d.node.pub_diag.publish = published.append
    d.run(1.0)
    d.node._diagnostics()
    st = published[-1].status[0]
    assert 'beyond rate_limit_deg_s' not in st.message
    assert all(r.successful for r in d.set(ramp_az_rate_deg_s=2.0))
    d.run(1.0)
    d.node._diagnostics()
    st = published[-1].status[0]
    assert st.level >= b'\x01' and 'asks 2 deg/s, beyond rate_limit_deg_s 0.8' in st.message
    assert dict((kv.key, kv.value) for kv in st.values)['peak_command_rate_deg_s'] == '2'


def _held_point_drive(closing, monkeypatch, tmp_path, zone_deg):
    """A GEO-like dsn_predicts (one fixed direction, absolute UTC rows) the Sun reaches 5400 s
    after the start, tracked with a 3600-s window: ``(drive, site, T0, sun_at)``."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    t0 = dt.datetime(2026, 6, 1, 16, 0, 0)
    site = tp.site_from({s.name: s.default for s in tp.ALL_PARAMS})
    saz, sel = (float(x[0]) for x in BodySource('sun', site, t0).position([5400.0]))
    path = tmp_path / 'geo_predicts.txt'
    path.write_text(''.join(f'{t0 + dt.timedelta(seconds=60 * k):%Y-%m-%dT%H:%M:%S}Z '
                            f'{saz:.4f} {sel:.4f}\n' for k in range(-2, 200)))
    d = _Drive(closing, {'profile': 'dsn_predicts', 'predicts_file': str(path),
                         'track_window_s': 3600.0, 'sun_avoidance_deg': zone_deg},
               monkeypatch, t_ns=int((t0 - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9)
    d.diags = []
    d.node.pub_diag.publish = d.diags.append
    return d, site, t0, (saz, sel)


def test_a_refused_replans_held_end_point_is_left_before_the_sun_comes(closing, monkeypatch,
                                                                       tmp_path):
    """Audit helper-134 (F1, high): the re-plan of a GEO predicts was refused (the Sun comes
    into the next window) and the command held the old plan's last point in TRACK, out of
    coverage; nothing checked the Sun against it, and the Sun walked into it (0.00 deg, 2590 s
    inside the 5-deg zone). The held point is now checked as an ended table's last row is
    (held_point_sun_reason): the track stops for a SLEW off the Sun's path, ERROR on
    /diagnostics naming why, and the point it went to is checked on too."""
    from antenna_pointing.core.targets import sun_separation_deg
    from diagnostic_msgs.msg import DiagnosticStatus
    zone = 5.0
    d, site, t0, sun_at = _held_point_drive(closing, monkeypatch, tmp_path, zone)
    start_ns = d.t
    d.encoder(*sun_at)
    m = d.tick()
    assert m.mode == 'TRACK' and m.source == 'dsn_predicts', d.node.last_error
    seps, modes = [], set()
    for _ in range(800):                     # 10-s steps, 8000 s: past the Sun's transit
        m = d.tick(10.0)
        d.encoder(m.az_deg, m.el_deg)
        d.node._replan_check()
        t_s = (d.t - start_ns) * 1e-9
        seps.append(float(sun_separation_deg(site, t0, [t_s], [m.az_deg], [m.el_deg])[0]))
        modes.add(m.mode)
        if abs(t_s - 5400.0) < 1.0:          # the Sun at the old held point
            d.node._diagnostics()
            st = next(s for s in d.diags[-1].status if s.name == 'trajectory_predict')
            kv = {k.key: k.value for k in st.values}
            # (at a clear point by then: WARN, saying what it did; review helper-142, F5)
            assert st.level == DiagnosticStatus.WARN, st.message
            assert ('its re-plan refused' in st.message
                    and "moved off the Sun's path" in st.message), st.message
            assert float(kv['sun_separation_deg']) >= zone    # (not ERROR for being inside)
            assert (m.mode, m.target) == ('SLEW', 'sun_avoidance')
    assert min(seps) >= zone, f'commanded {min(seps):.2f} deg from the Sun'
    assert 'SLEW' in modes


def test_a_refused_replan_names_its_reason_on_diagnostics(closing, monkeypatch):
    """Audit helper-134: a re-plan refused for a reason other than visibility, here the TLE
    of a GEO satellite growing older than max_tle_age_days mid-track, holds the plan's end
    point in TRACK, out of coverage, until the cause goes (a fresh TLE); /diagnostics said
    only "out of coverage", as for a source that set. It now names the refusal."""
    import datetime as dt
    import erfa
    from antenna_pointing.core.targets import format_tle
    from diagnostic_msgs.msg import DiagnosticStatus
    t0 = dt.datetime(2026, 6, 1, 16, 0, 0)
    ep = t0 - dt.timedelta(days=2.95)
    j1, j2 = erfa.dtf2d('UTC', ep.year, ep.month, ep.day, ep.hour, ep.minute, ep.second)
    mean_anomaly = (-127.0 + math.degrees(erfa.gmst82(j1, j2))) % 360.0    # over DSS-14
    l1, l2 = format_tle(40002, ep, 0.05, 10.0, 0.0002, 0.0, mean_anomaly, 1.00273791)
    d = _Drive(closing, {'profile': 'tle', 'tle_line1': l1, 'tle_line2': l2,
                         'track_window_s': 3600.0, 'keyhole_planning': False},
               monkeypatch, t_ns=int((t0 - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9)
    diags = []
    d.node.pub_diag.publish = diags.append
    d.encoder(180.0, 48.0)
    for _ in range(5):                       # to 4500 s: refused at 3480 s, held from 3600 s
        m = d.tick(900.0)
        d.encoder(m.az_deg, m.el_deg)
        d.node._replan_check()
    assert m.mode == 'TRACK' and not m.in_coverage
    d.node._diagnostics()
    st = next(s for s in diags[-1].status if s.name == 'trajectory_predict')
    assert st.level >= DiagnosticStatus.WARN
    assert 're-plan refused: TLE is' in st.message and 'max 3 days' in st.message, st.message


_JUNE_1_NOON_NS = 1780315200 * 10**9        # 2026-06-01T12:00:00Z


def _relative_table_drive(closing, monkeypatch, tmp_path, t_end_s: int, window_s: float):
    """A dsn_predicts table timed in seconds (az 100 + 0.01 t, el 30 + 0.002 t, 10-s rows to
    ``t_end_s``) tracked from its first row: ``(drive, path)``."""
    path = tmp_path / 'rel.txt'
    path.write_text(''.join(f'{t} {100.0 + 0.01 * t:.4f} {30.0 + 0.002 * t:.4f}\n'
                            for t in range(0, t_end_s + 1, 10)))
    d = _Drive(closing, {'profile': 'dsn_predicts', 'predicts_file': str(path),
                         'track_window_s': window_s}, monkeypatch, _JUNE_1_NOON_NS)
    d.encoder(100.0, 30.0)
    d.tick()
    return d, path


def test_a_dsn_table_in_seconds_keeps_its_time_over_replans_and_changes(closing, monkeypatch,
                                                                       tmp_path):
    """Audit helper-134 F2 (high): a dsn_predicts table timed in seconds was rebuilt with the
    epoch now at every re-plan and every change that goes on with it, so it restarted at
    row 0 (4.8 deg late at the 480-s re-plan of a 600-s window). Its time 0 is its load."""
    d, path = _relative_table_drive(closing, monkeypatch, tmp_path, 7200, 600.0)
    m = d.run(480.0, dt_s=20.0)
    d.encoder(m.az_deg, m.el_deg, 0.01, 0.002)
    d.node._replan_check()                          # the node's own re-plan at 480 s
    assert d.node._candidate is not None
    for _ in range(3):
        m = d.tick(30.0)
    el_s = (d.t - _JUNE_1_NOON_NS) * 1e-9
    assert (m.az_deg, m.el_deg) == pytest.approx((100 + 0.01 * el_s, 30 + 0.002 * el_s),
                                                 abs=1e-3)
    assert all(r.successful for r in d.set(dut1_s=-0.1))     # goes on with the table
    m = d.tick(30.0)
    el_s += 30.0
    assert m.az_deg == pytest.approx(100 + 0.01 * el_s, abs=1e-3)
    # a new file (its own key) starts it anew: row 0 of it now
    assert all(r.successful for r in d.set(predicts_file=str(path)))
    m = d.tick(0.02)
    assert m.az_deg == pytest.approx(100.0, abs=0.01)


def test_a_dsn_pass_loaded_early_is_set_one_parameter_at_a_time(closing, monkeypatch,
                                                                tmp_path):
    """Audit helper-134 F3: a DSN file set while another profile ran was read as the
    predicts CSV and refused, and a pass that starts in 5 minutes was refused as 'not
    covered' for any window; it is taken, and the antenna waits at its first row."""
    import datetime as dt
    t0 = dt.datetime(2026, 6, 1, 12, 0, 0)
    path = tmp_path / 'pass.txt'
    path.write_text(''.join(
        f'{t0 + dt.timedelta(seconds=300 + 10 * k):%Y-%jT%H:%M:%S} {120 + 0.1 * k:.3f} '
        f'{10 + 0.5 * k:.3f}\n' for k in range(61)))
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': 0.0, 'track_window_s': 3600.0},
               monkeypatch, _JUNE_1_NOON_NS)
    d.encoder(120.0, 10.0)
    d.tick()
    bad = tmp_path / 'bad.txt'
    bad.write_text('garbage\n')
    r = d.set(predicts_file=str(bad))[0]
    assert not r.successful and 'neither a predicts CSV' in r.reason
    assert d.set(predicts_file=str(path))[0].successful
    assert d.set(profile='dsn_predicts')[0].successful
    m = d.tick()
    assert m.source == 'dsn_predicts' and not m.in_coverage
    assert (m.az_deg, m.el_deg) == pytest.approx((120.0, 10.0), abs=1e-3)
    m = d.run(600.0, dt_s=10.0)                     # ~600 s: row 30 of the pass
    k = ((d.t - _JUNE_1_NOON_NS) * 1e-9 - 300.0) / 10.0
    assert m.in_coverage and (m.az_deg, m.el_deg) == pytest.approx((120 + 0.1 * k,
                                                                    10 + 0.5 * k), abs=1e-4)


def test_a_garbled_tle_line_is_refused_when_set(closing):
    """Audit helper-134 F6: tle_line1 'garbage' was taken while profile fixed ran and
    refused only at profile:=tle; a line is checked on its own when set."""
    from antenna_pointing.core.scenarios_targets import LEO_TLE
    d = _Drive(closing, {'profile': 'fixed'})
    r = d.set(tle_line1='garbage')[0]
    assert not r.successful and '69 characters' in r.reason
    assert d.node.params.values['tle_line1'] == ''
    assert d.set(tle_line1=LEO_TLE[0])[0].successful       # the pair comes one at a time
    assert d.set(tle_line2=LEO_TLE[1])[0].successful


def _follow(d, m, dt_s, state):
    """The encoder following the command at the drive limits (0.8 deg/s per axis), not
    jumping onto it: its rate is the one it moved at."""
    r = 0.8 * dt_s
    az, el = state
    daz = min(max(m.az_deg - az, -r), r)
    de = min(max(m.el_deg - el, -r), r)
    state[:] = [az + daz, el + de]
    d.encoder(state[0], state[1], daz / dt_s, de / dt_s)


def _sun_drive(closing, monkeypatch, tmp_path, params, rows, sun_at_s, t0=None):
    """trajectory_predict on a test clock from ``t0``, tracking ``rows(saz, sel)`` (the file
    text) at the Sun's direction ``sun_at_s`` later: ``(drive, site, t0, (saz, sel))``."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    t0 = t0 or dt.datetime(2026, 6, 1, 16, 0, 0)
    site = tp.site_from({s.name: s.default for s in tp.ALL_PARAMS})
    saz, sel = (float(x[0]) for x in BodySource('sun', site, t0).position([sun_at_s]))
    path = tmp_path / 'rows.txt'
    path.write_text(rows(t0, saz, sel))
    p = {k: (v(saz, sel) if callable(v) else v) for k, v in params.items()}
    d = _Drive(closing, {'predicts_file': str(path), **p}, monkeypatch,
               t_ns=int((t0 - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9)
    d.diags = []
    d.node.pub_diag.publish = d.diags.append
    return d, site, t0, (saz, sel)


def _diag(d):
    d.node._diagnostics()
    return next(s for s in d.diags[-1].status if s.name == 'trajectory_predict')


def test_an_ended_tables_held_row_is_left_before_the_sun_comes(closing, monkeypatch,
                                                               tmp_path):
    """Review helper-142 (F1, high): an ended predicts table holds its last row in TRACK, and
    nothing checked it for the Sun once it ran out: the Sun walked into it (0.00 deg, 2590 s
    inside a 5-deg zone). Every hold past a profile's end is now checked as a refused
    re-plan's is, and left on a slew clear of the Sun (here followed at the drive limits);
    /diagnostics is ERROR while it moves, WARN "moved off" once there (F5); a zone raised
    during that hold is checked within a second (F3), not at the next half window."""
    from antenna_pointing.core.targets import sun_separation_deg
    from diagnostic_msgs.msg import DiagnosticStatus
    zone = 5.0
    d, site, t0, sun_at = _sun_drive(
        closing, monkeypatch, tmp_path,
        {'profile': 'predicts', 'track_window_s': 1200.0, 'sun_avoidance_deg': zone},
        lambda t0, saz, sel: 'time_s,az_deg,el_deg\n' + ''.join(
            f'{10 * k},{saz:.4f},{sel:.4f}\n' for k in range(31)), 1800.0)
    start_ns = d.t
    enc = list(sun_at)
    d.encoder(*enc)
    m = d.tick()
    assert (m.mode, m.source) == ('TRACK', 'predicts'), d.node.last_error
    seps, levels = [], []
    for _ in range(300):                     # 10-s steps to 3000 s: past the Sun's arrival
        m = d.tick(10.0)
        _follow(d, m, 10.0, enc)
        d.node._replan_check()
        t_s = (d.t - start_ns) * 1e-9
        seps += [float(x) for x in sun_separation_deg(site, t0, [t_s, t_s], [m.az_deg, enc[0]],
                                                      [m.el_deg, enc[1]])]
        if m.target == 'sun_avoidance':
            st = _diag(d)
            levels.append(st.level)
            if st.level == DiagnosticStatus.ERROR:
                assert 'TRACK predicts, held: the held point' in st.message, st.message
    assert min(seps) >= zone, f'{min(seps):.2f} deg from the Sun'
    assert levels and levels[0] == DiagnosticStatus.ERROR       # (moving off)
    st = _diag(d)
    assert st.level == DiagnosticStatus.WARN and 'moved off the Sun\'s path at' in st.message
    # F3: the zone raised during the node's own hold: checked at the next call, 1 s later
    held = (m.az_deg, m.el_deg)
    assert d.set(sun_avoidance_deg=20.0)[0].successful
    m = d.tick(1.0)
    d.node._replan_check()
    m = d.tick(0.02)
    assert m.target == 'sun_avoidance' and (m.az_deg, m.el_deg) != held
    assert _diag(d).level == DiagnosticStatus.ERROR


def test_the_sun_zone_raised_into_a_track_stops_and_the_stop_is_checked(closing, monkeypatch,
                                                                         tmp_path):
    """Review helper-142 (F3): raising the zone while tracking stops the track at the
    encoder, and nothing checked that STOP again: the Sun walked into it (0.00 deg). The STOP
    is the node's own hold, checked at once and left when the Sun comes to it."""
    zone = 10.0
    d, site, t0, sun_at = _sun_drive(
        closing, monkeypatch, tmp_path,
        {'profile': 'predicts', 'track_window_s': 1200.0, 'sun_avoidance_deg': 4.0},
        lambda t0, saz, sel: 'time_s,az_deg,el_deg\n' + ''.join(
            f'{10 * k},{saz:.4f},{sel:.4f}\n' for k in range(61)), 2400.0)
    d.encoder(*sun_at)
    m = d.tick()
    assert (m.mode, m.source) == ('TRACK', 'predicts'), d.node.last_error
    assert d.set(sun_avoidance_deg=zone)[0].successful
    m = d.tick(1.0)
    assert m.mode == 'STOP'
    d.node._replan_check()
    m = d.tick(1.0)
    assert (m.mode, m.target) == ('SLEW', 'sun_avoidance'), d.node.last_error
    assert 'STOP fixed stop, held' in _diag(d).message


def _fallback_drive(closing, monkeypatch, tmp_path, half_width_deg):
    """A GEO-like dsn_predicts near the Sun's noon path, a 15-deg zone, the reachable sky
    +-half_width_deg about it (el_min 50 at least), stow_az_deg the target's (review
    helper-142, r6): tracked to the refusal of its re-plan, 10-s steps."""
    import datetime as dt
    w = half_width_deg
    d, site, t0, sun_at = _sun_drive(
        closing, monkeypatch, tmp_path,
        {'profile': 'dsn_predicts', 'track_window_s': 3600.0, 'sun_avoidance_deg': 15.0,
         'el_min_deg': lambda a, e: max(50.0, e - w), 'el_max_deg': lambda a, e: min(90, e + w),
         'az_wrap_min_deg': lambda a, e: a - w, 'az_wrap_max_deg': lambda a, e: a + w,
         'stow_az_deg': lambda a, e: float(round(a))},
        lambda t0, saz, sel: ''.join(f'{t0 + dt.timedelta(seconds=60 * k):%Y-%m-%dT%H:%M:%S}Z '
                                     f'{saz:.4f} {sel:.4f}\n' for k in range(-2, 200)),
        11000.0, t0=dt.datetime(2026, 6, 1, 17, 0, 0))
    d.encoder(*sun_at)
    m = d.tick()
    assert m.mode == 'TRACK', d.node.last_error
    for _ in range(800):
        m = d.tick(10.0)
        d.encoder(m.az_deg, m.el_deg)
        d.node._replan_check()
        if m.target == 'sun_avoidance' or m.mode == 'STOW':
            return d, site, t0, m
    raise AssertionError('never left the held point')


def test_no_clear_candidate_near_the_held_point_searches_the_reachable_sky(
        closing, monkeypatch, tmp_path):
    """Review helper-142 (F2): none of the 20 points beside the held point nor the stow was
    clear, and the node STOWed unchecked, into the 15-deg zone for 3830 s, while 54 clear
    points lay on a 5-deg grid inside the limits. The reachable sky is searched (grids,
    nearest first): a SLEW to a point the Sun keeps out of for the window."""
    import datetime as dt
    from antenna_pointing.nodes import trajectory_predict as tp
    d, site, t0, m = _fallback_drive(closing, monkeypatch, tmp_path, 40.0)
    assert (m.mode, m.target) == ('SLEW', 'sun_avoidance'), d.node.last_error
    v = dict(d.node.params.values)
    now = dt.datetime(1970, 1, 1) + dt.timedelta(microseconds=d.t / 1000.0)
    assert tp.held_point_sun_reason(v, now, m.az_deg, m.el_deg) is None


def test_nothing_clear_in_reach_is_the_farthest_point_not_an_unchecked_stow(
        closing, monkeypatch, tmp_path):
    """Review helper-142 (F2): with nothing clear the node STOWed, unchecked and never checked
    again. Now it goes to the point in reach the Sun keeps farthest from over the window,
    ERROR on /diagnostics, and checks it again every minute."""
    import datetime as dt
    from diagnostic_msgs.msg import DiagnosticStatus
    from antenna_pointing.nodes import trajectory_predict as tp
    d, site, t0, m = _fallback_drive(closing, monkeypatch, tmp_path, 6.0)
    assert (m.mode, m.target) == ('SLEW', 'sun_avoidance'), (m.mode, d.node.last_error)
    st = _diag(d)
    assert st.level == DiagnosticStatus.ERROR and 'no point in reach is clear' in st.message
    v = dict(d.node.params.values)
    now = dt.datetime(1970, 1, 1) + dt.timedelta(microseconds=d.t / 1000.0)
    lim = tp.limits_from(v)
    ga, ge = np.meshgrid(np.linspace(lim.az_min_deg, lim.az_max_deg, 13),
                         np.linspace(lim.el_min_deg, lim.el_max_deg, 13))
    best = float(np.max(tp.window_sun_separation_deg(v, now, ga.ravel(), ge.ravel())))
    got = float(tp.window_sun_separation_deg(v, now, m.az_deg, m.el_deg)[0])
    assert got >= best - 1.5, (got, best)          # (the farthest, to the grid's step)
    h = d.node._hold_checked
    assert h[0] is d.node.active and (h[1] - d.t) * 1e-9 <= 60.0 + 1e-6


def _sun_outage(closing, monkeypatch, tmp_path, resume, slew=False, operator=None,
                end_s=5400.0):
    """A GEO-like dsn_predicts (one az/el, UTC rows) that the Sun crosses 3000 s after t0
    (2026-06-01 16:00 UTC at DSS-14, the Sun at 14 deg/h), a 5-deg zone, a 1200-s window,
    ``sun_resume`` ``resume`` (tried every 60 s): tracked from t0 (``slew``: an operator's
    SLEW to it instead), the encoder following the command at the drive limits, 10-s steps to
    ``end_s`` (:func:`_sun_wait`); ``operator(drive)`` called 300 s after the move-off.
    ``(drive, site, t0, target, rows)``, a row per step: ``(t_s, command, its separation from
    the Sun, the encoder's, the /diagnostics message every 300 s)``."""
    from antenna_pointing.core.targets import sun_separation_deg
    rows = []

    def each(d, t_s, m, enc, left_s):
        nonlocal operator
        if operator is not None and left_s is not None and t_s >= left_s + 300.0:
            operator(d)
            operator = None
        sep = sun_separation_deg(d.site, d.t0, [t_s, t_s], [m.az_deg, enc[0]],
                                 [m.el_deg, enc[1]])
        said = _diag(d).message if round(t_s) % 300 == 0 else ''
        rows.append((t_s, m, float(sep[0]), float(sep[1]), said))

    def first(d, target):
        if slew:
            assert d.mode('SLEW', *target).accepted, d.node.last_error
    d, target, _, _ = _sun_wait(closing, monkeypatch, tmp_path,
                                {'profile': 'dsn_predicts', 'sun_resume': resume}, end_s,
                                each=each, first=first)
    return d, d.site, d.t0, target, rows


@pytest.mark.parametrize('case', ['off', 'on', 'stop', 'profile', 'slew'])
def test_sun_resume_tracks_the_target_again_once_its_path_is_clear(closing, monkeypatch,
                                                                   tmp_path, case):
    """The Sun crosses a held GEO-like target: its re-plan is refused, the held point left for
    a clear one (SLEW sun_avoidance). sun_resume false: the node stays there (the TRACK is the
    operator's), as before. sun_resume true: the TRACK is tried every sun_resume_check_s as an
    operator's, refused while the target comes within the zone within track_window_s, and
    taken once the Sun has left its path (it never resumed: the operator had to TRACK); no
    command nor the antenna comes within the zone. An operator's STOP while waiting ends it,
    and so does a change of the profile; a SLEW point left for the Sun is never resumed."""
    import datetime as dt
    from antenna_pointing.nodes import trajectory_predict as tp

    def operator(d):
        if case == 'stop':
            assert d.mode('STOP').accepted
        elif case == 'profile':                 # (kept for the next TRACK: the operator's)
            assert d.set(profile='fixed')[0].successful, d.node.last_error
    d, site, t0, target, rows = _sun_outage(closing, monkeypatch, tmp_path, case != 'off',
                                            slew=case == 'slew', operator=operator)
    zone = 5.0
    # (an operator's STOP is never moved for the Sun: the Sun may come to it)
    assert min(min(r[2], r[3]) for r in rows if r[1].mode != 'STOP') >= zone, 'inside the zone'
    left = [r[0] for r in rows if r[1].target == 'sun_avoidance']
    assert left and left[0] < 3000.0 - 1000.0        # (moved off before the Sun came)
    after = [r for r in rows if r[0] > left[0]]
    back = [r for r in after if r[1].mode == 'TRACK']
    v = dict(d.node.params.values)
    if case in ('off', 'profile', 'slew'):
        assert not back and after[-1][1].target == 'sun_avoidance'
        assert d.node.sun_resumes == 0
        said = [r[4] for r in after if r[4] and r[0] > left[0] + 300.0]
        assert said and all('a TRACK is the operator\'s' in m for m in said), said
        assert ('sun_resumes' in {kv.key for kv in _diag(d).values}) is (case != 'off')
        return
    if case == 'stop':
        assert not back and after[-1][1].mode == 'STOP', after[-1][1]
        assert d.node.sun_resumes == 0
        return
    assert back, 'never resumed'
    t_back = back[0][0]
    assert all(r[1].mode == 'TRACK' for r in after if r[0] >= t_back)     # (once, for good)
    assert d.node.sun_resumes == 1
    # resumed only once the TRACK is clear: the target stays out of the zone over the window
    # from then, and a minute earlier it did not (tried, refused, and said so)
    epoch = t0 + dt.timedelta(seconds=t_back - 10.0)
    assert tp.held_point_sun_reason(v, epoch, *target) is None
    assert tp.held_point_sun_reason(v, epoch - dt.timedelta(seconds=60.0), *target)
    said = [r[4] for r in after if r[4] and r[0] < t_back]
    assert said and all('sun_resume: TRACK dsn_predicts tried again at' in m for m in said)
    assert 'refused last:' in said[-1] and 'of the Sun' in said[-1], said[-1]
    assert t_back > 3000.0      # (the Sun crossed the target meanwhile)
    assert back[-1][1].az_deg == pytest.approx(target[0], abs=1e-3)     # (on the target)
    assert back[-1][1].el_deg == pytest.approx(target[1], abs=1e-3)
    said = [r[4] for r in back if r[4] and r[0] < t_back + tp.SUN_RESUMED_SHOWN_S]
    assert said and all('resumed the track after the Sun at' in m for m in said), said
    st = _diag(d)
    assert 'resumed the track' not in st.message          # (for a while)
    kv = {x.key: x.value for x in st.values}
    # (the refused re-plan; the tries are the node's own, not parameters rejected)
    assert kv['sun_resumes'] == '1' and kv['rejected_parameters'] == '1', kv


def _sun_wait(closing, monkeypatch, tmp_path, params, end_s, hook=None, each=None,
              first=None):
    """A target the Sun crosses 3000 s after t0 (2026-06-01 16:00 UTC at DSS-14; ``params``
    over a dsn_predicts of one az/el, a 5-deg zone, a 1200-s window and sun_resume true, tried
    every 60 s), tracked from t0 (then ``first(drive, target)``) with the encoder following
    the command at the drive limits, 10-s steps to ``end_s``; ``hook(drive, t_s, left_s)`` at
    every step after the move-off, ``each(drive, t_s, command, encoder, left_s)`` at every
    step. ``(drive, target, left_s, rows)``, a row ``(t_s, command)`` per step."""
    import datetime as dt
    d, site, t0, target = _sun_drive(
        closing, monkeypatch, tmp_path,
        {'profile': 'dsn_predicts', 'track_window_s': 1200.0, 'sun_avoidance_deg': 5.0,
         'sun_resume': True, 'sun_resume_check_s': 60.0, **params},
        lambda t0, saz, sel: ''.join(f'{t0 + dt.timedelta(seconds=60 * k):%Y-%m-%dT%H:%M:%S}Z '
                                     f'{saz:.4f} {sel:.4f}\n' for k in range(-2, 150)),
        3000.0)
    d.site, d.t0 = site, t0
    start_ns, enc = d.t, list(target)
    d.encoder(*enc)
    assert d.tick().mode == 'TRACK', d.node.last_error
    if first is not None:
        first(d, target)
    rows, left_s = [], None
    while (d.t - start_ns) * 1e-9 < end_s:
        m = d.tick(10.0)
        _follow(d, m, 10.0, enc)
        d.node._replan_check()
        t_s = (d.t - start_ns) * 1e-9
        if left_s is None and m.target == 'sun_avoidance':
            left_s = t_s
        if hook is not None and left_s is not None:
            hook(d, t_s, left_s)
        if each is not None:
            each(d, t_s, m, enc, left_s)
        rows.append((t_s, m))
    return d, target, left_s, rows


def test_sun_resume_ends_when_the_fixed_target_is_moved(closing, monkeypatch, tmp_path):
    """Review helper-194, 1: a fixed target's own parameters (az_deg, el_deg) changed while
    the node waits off the Sun's path did not end the waiting ('fixed' has no OWN_KEYS entry):
    the node itself took the TRACK to the new point, 20 deg away. A change of its direction
    now ends the waiting, as a change of any target's own parameters does."""
    done = []

    def hook(d, t_s, left_s):
        if not done and t_s >= left_s + 300.0:
            assert d.node._sun_hold_left.resume == 'fixed'
            r = d.set(az_deg=d.node.params.values['az_deg'] + 20.0)[0]
            assert r.successful, r.reason
            done.append(t_s)
    d, target, left_s, rows = _sun_wait(
        closing, monkeypatch, tmp_path,
        {'profile': 'fixed', 'az_deg': lambda a, e: a, 'el_deg': lambda a, e: e}, 6000.0, hook)
    assert left_s is not None and done
    assert d.node._sun_hold_left.resume is None
    assert not [r for r in rows if r[0] > left_s and r[1].mode == 'TRACK']
    assert d.node.sun_resumes == 0


def test_sun_resume_a_shorter_check_period_moves_the_next_try(closing, monkeypatch, tmp_path):
    """Review helper-194, 2: sun_resume_check_s set from 3600 to 10 s while waiting left the
    next try where the 3600 s had put it (3290 s ahead). It moves to within the new period;
    a longer period leaves the next try where it is."""
    seen = []

    def hook(d, t_s, left_s):
        h = d.node._sun_hold_left
        if not seen and t_s >= left_s + 300.0:
            before = (h.resume_ns - d.t) * 1e-9
            assert d.set(sun_resume_check_s=10.0)[0].successful
            after = (h.resume_ns - d.t) * 1e-9
            assert d.set(sun_resume_check_s=3000.0)[0].successful
            seen.append((before, after, (h.resume_ns - d.t) * 1e-9))
    d, target, left_s, rows = _sun_wait(closing, monkeypatch, tmp_path,
                                        {'profile': 'dsn_predicts',
                                         'sun_resume_check_s': 3600.0}, 2800.0,
                                        hook)
    assert seen, 'no move-off'
    before, after, longer = seen[0]
    assert before > 3000.0 and 0.0 <= after <= 10.0 and longer == after, seen


def test_sun_resume_text_is_of_the_resumed_track_only(closing, monkeypatch, tmp_path):
    """Review helper-194, 3: "resumed the track after the Sun at ..." was shown for any TRACK
    of the same source within 10 minutes (an operator's STOP and TRACK after the resume), and
    after a lock-step start-over, whose time went back, for the whole gap and more. It is
    said of the resumed TRACK itself. Review helper-194, 4: the node's own refused tries are
    not logged as WARN "parameter change rejected" (about one a minute while it waits)."""
    warned = []
    d0 = {}

    def hook(d, t_s, left_s):
        if not d0:
            log = d.node.get_logger()
            d0['warning'] = log.warning
            log.warning = lambda m, *a, **k: (warned.append(m), d0['warning'](m, *a, **k))
    d, target, left_s, rows = _sun_wait(closing, monkeypatch, tmp_path,
                                        {'profile': 'dsn_predicts'}, 4400.0, hook)
    assert d.node.sun_resumes == 1
    assert 'resumed the track after the Sun at' in _diag(d).message
    assert not [m for m in warned if 'parameter change rejected' in m], warned
    assert d.node.params.logging_refusals and d.node.params.counting_rejections
    assert d.mode('STOP').accepted
    d.tick(1.0)
    assert d.mode('TRACK').accepted, d.node.last_error
    d.tick(1.0)
    assert d.node.active.mode == 'TRACK'
    assert 'resumed the track' not in _diag(d).message
    start_ns = d.t - int(4402.0 * 1e9)
    d.t = start_ns
    d.node._start_over(d.t)
    d.tick(1.0)
    assert 'resumed the track' not in _diag(d).message


def test_the_points_beside_a_held_point_near_the_zenith_are_their_distance_off_it():
    """Review helper-142 (F4): the azimuth offset d / cos(el), floored at 0.1, put the points
    "2-8 zones beside" a held point at el 88 1.4-3.9 deg from it (zone 5). They are the great
    circle's distance off it now, on either side."""
    from antenna_pointing.core.wrap import great_circle_deg
    from antenna_pointing.nodes import trajectory_predict as tp
    for el in (30.0, 80.0, 88.0):
        for k in tp.SUN_HOLD_OFFSETS:
            for bearing in (0.0, 180.0, 90.0, -90.0):
                az2, el2 = tp.great_circle_offset(100.0, el, 5.0 * k, bearing)
                assert abs(float(great_circle_deg(100.0, el, az2, el2)) - 5.0 * k) < 1e-6


def _tle_track(closing, monkeypatch):
    """trajectory_predict tracking LEO_TLE's 85-deg pass, 10 s into it, /diagnostics captured:
    ``(drive, a TLE of the same satellite one day newer)``."""
    import datetime as dt
    from antenna_pointing.core.scenarios_targets import LEO_TLE
    from antenna_pointing.core.targets import format_tle
    n = 14.125
    new = format_tle(99001, "2024-03-21T00:00:00Z", 98.74, 237.9689 + 0.9856, 0.0012, 90.0,
                     (n * 360.0) % 360.0, n)
    t0 = int(dt.datetime(2024, 3, 20, 0, 14, tzinfo=dt.timezone.utc).timestamp()) * 10**9
    d = _Drive(closing, {'profile': 'tle', 'tle_line1': LEO_TLE[0], 'tle_line2': LEO_TLE[1]},
               monkeypatch, t0)
    d.diags = []
    d.node.pub_diag.publish = d.diags.append
    d.encoder(0.0, 45.0)
    d.tick()
    m = d.run(10.0, dt_s=1.0)
    assert m.el_deg > 50.0
    return d, new


def _tracked_tle(d):
    """The (line 1, line 2) of the TLE the active track is planned with."""
    src = d.node.active.profile.source
    return src.line1, src.line2


def _follows(d, a):
    """The next command is the Active ``a``'s plan (the track it was: not planned again)."""
    m = d.tick(1.0)
    s = a.profile.sample((d.t - a.t0_ns) * 1e-9)
    assert d.node.active is a
    assert (m.az_deg, m.el_deg) == pytest.approx((s.az_deg, s.el_deg), abs=1e-9)
    return m


@pytest.mark.parametrize('first', [1, 2])
def test_a_tle_set_one_line_at_a_time_is_tracked_once_both_are_in(closing, monkeypatch,
                                                                  first):
    """Audit helper-144 R4: while profile tle was tracked, a lone tle_line1 of an updated TLE
    (the same satellite, a day newer) was planned with the old line 2, a pair that is
    neither, and commanded (el 58.7 -> 6.0); then refused, so ``ros2 param set`` (one value a
    request) could not update a tracked TLE at all. The first line is taken and waits (the
    track keeps the old TLE, its command the old plan's, a re-plan too; WARN on /diagnostics
    naming what it waits for), the second puts the new TLE on the track."""
    from antenna_pointing.core.scenarios_targets import LEO_TLE
    from diagnostic_msgs.msg import DiagnosticStatus
    d, new = _tle_track(closing, monkeypatch)
    second = 3 - first
    old_track = d.node.active
    assert _tracked_tle(d) == LEO_TLE
    assert d.set(**{f'tle_line{first}': new[first - 1]})[0].successful
    assert d.node.params.values[f'tle_line{first}'] == new[first - 1]
    _follows(d, old_track)
    st = _diag(d)
    assert st.level == DiagnosticStatus.WARN
    assert (f'tle_line{first} set; waiting for a matching tle_line{second} (the track keeps '
            'the old TLE, epoch 2024-03-20T00:00:00Z)') in st.message
    # a re-plan (as _replan_check asks), or a STOP and a TRACK, while it waits: the old TLE
    assert d.set(profile='tle')[0].successful
    d.tick(1.0)
    assert _tracked_tle(d) == LEO_TLE
    assert d.mode('STOP').accepted and d.mode('TRACK').accepted
    d.tick(1.0)
    assert _tracked_tle(d) == LEO_TLE
    _follows(d, d.node.active)
    # the second line: the new TLE tracked, the WARN gone
    assert d.set(**{f'tle_line{second}': new[second - 1]})[0].successful
    d.tick(1.0)
    assert _tracked_tle(d) == new
    _follows(d, d.node.active)
    assert 'waiting for a matching' not in _diag(d).message


@pytest.mark.parametrize('first,other', [
    (1, 'satellite'),   # line 1 of the new TLE, then a line 2 of another satellite
    (2, 'satellite'),   # line 2 of the new TLE, then a line 1 of another satellite
    (1, 'age')])        # a TLE 10 days old, one line at a time
def test_a_tle_line_that_makes_no_tle_with_the_waiting_one_is_refused(closing, monkeypatch,
                                                                      first, other):
    """Audit helper-144 R4: the line that completes a pair is checked with the one waiting
    as a TLE set in one request: one of another satellite, or a TLE too old, is refused with
    the reason; the old track runs on and /diagnostics warns with the reason, the first line
    still waiting (the right line then completes it). Set in one request the pair is tracked
    at once, and so is a line 1 of the same satellite and epoch alone."""
    from rclpy.parameter import Parameter
    from antenna_pointing.core.scenarios_targets import LEO_TLE, WRAP_TLE
    from antenna_pointing.core.targets import format_tle
    from diagnostic_msgs.msg import DiagnosticStatus
    d, new = _tle_track(closing, monkeypatch)
    second = 3 - first
    old_track = d.node.active
    if other == 'satellite':
        lines, bad, why = new, WRAP_TLE[second - 1], 'satellite numbers differ'
    else:
        lines = format_tle(99001, "2024-03-10T00:00:00Z", 98.74, 237.9689 - 9.856, 0.0012,
                           90.0, 123.0, 14.125)
        bad, why = lines[second - 1], 'days from its epoch'
    assert d.set(**{f'tle_line{first}': lines[first - 1]})[0].successful
    r = d.set(**{f'tle_line{second}': bad})[0]
    assert not r.successful and why in r.reason and f'tle_line{second} refused' in r.reason
    assert d.node.params.values[f'tle_line{second}'] == LEO_TLE[second - 1]
    assert d.node.params.values[f'tle_line{first}'] == lines[first - 1]
    _follows(d, old_track)
    st = _diag(d)
    assert st.level == DiagnosticStatus.WARN
    assert f'waiting for a matching tle_line{second}' in st.message and why in st.message
    if other == 'satellite':            # the right line completes it
        assert d.set(**{f'tle_line{second}': new[second - 1]})[0].successful
        d.tick(1.0)
        assert _tracked_tle(d) == new
        assert 'waiting for a matching' not in _diag(d).message
    # atomically: tracked at once (back to the old TLE here)
    res = d.node.set_parameters_atomically([Parameter('tle_line1', value=LEO_TLE[0]),
                                            Parameter('tle_line2', value=LEO_TLE[1])])
    assert res.successful
    d.tick(1.0)
    assert _tracked_tle(d) == LEO_TLE
    assert 'waiting for a matching' not in _diag(d).message
    # a line 1 of the same satellite and epoch (another element set number) makes a TLE
    # with the line 2 tracked: tracked at once
    same_epoch = format_tle(99001, "2024-03-20T00:00:00Z", 98.74, 237.9689, 0.0012, 90.0,
                            0.0, 14.125, elset=998)
    assert same_epoch[0] != LEO_TLE[0] and same_epoch[1][:63] == LEO_TLE[1][:63]
    assert d.set(tle_line1=same_epoch[0])[0].successful
    d.tick(1.0)
    assert _tracked_tle(d) == (same_epoch[0], LEO_TLE[1])
    assert 'waiting for a matching' not in _diag(d).message


def test_a_dsn_table_in_seconds_keeps_its_time_over_stop_and_track(closing, monkeypatch,
                                                                   tmp_path):
    """Audit helper-144 R5: a table timed in seconds kept its time only while it was tracked:
    a STOP (or SLEW) then TRACK restarted it at row 0, late for good, while
    profile:=dsn_predicts again kept it. Its time is kept until predicts_file is set again
    (the same path too), whichever way it is asked for."""
    d, path = _relative_table_drive(closing, monkeypatch, tmp_path, 3600, 3600.0)

    def follow(seconds):
        for _ in range(int(seconds / 10.0)):
            m = d.tick(10.0)
            d.encoder(m.az_deg, m.el_deg, 0.01, 0.002)
        return d.msgs[-1]

    def row_az():
        return 100.0 + 0.01 * (d.t - _JUNE_1_NOON_NS) * 1e-9
    m = follow(300.0)
    assert m.az_deg == pytest.approx(row_az(), abs=1e-3)
    assert d.mode('STOP').accepted
    d.run(10.0, dt_s=1.0)
    d.encoder(d.msgs[-1].az_deg, d.msgs[-1].el_deg)
    assert d.mode('TRACK').accepted
    m = follow(300.0)
    assert d.node.active.mode == 'TRACK'
    assert m.az_deg == pytest.approx(row_az(), abs=1e-3)    # not 0.1 deg late
    assert d.mode('SLEW', 110.0, 35.0).accepted
    d.run(60.0, dt_s=1.0)
    d.encoder(110.0, 35.0)
    assert d.mode('TRACK').accepted
    m = follow(300.0)
    assert m.az_deg == pytest.approx(row_az(), abs=1e-3)
    assert all(r.successful for r in d.set(profile='dsn_predicts'))
    m = follow(20.0)
    assert m.az_deg == pytest.approx(row_az(), abs=1e-3)
    # predicts_file set again (the same path) while stopped: the next TRACK is its row 0
    assert d.mode('STOP').accepted
    d.tick(1.0)
    assert all(r.successful for r in d.set(predicts_file=str(path)))
    d.encoder(100.0, 30.0)
    assert d.mode('TRACK').accepted
    m = d.tick(0.02)
    assert m.az_deg == pytest.approx(100.0, abs=0.01)


def _sun_strip(lat_deg=20.0):
    """A narrow reachable sky along the Sun's morning climb (lat 20, equinox 08:00 UTC at lon
    0, the wrap +-4 deg about its azimuth, el 6 up): the parameters, the epoch, and where the
    Sun is in 55 min (review helper-152, s3/s9)."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    t0 = dt.datetime(2026, 3, 20, 8, 0, 0)
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=lat_deg, site_lon_deg=0.0)
    saz, sel = BodySource('sun', tp.site_from(v), t0).position(np.array([0.0, 3300.0]))
    p = dict(site_lat_deg=lat_deg, site_lon_deg=0.0, az_wrap_min_deg=float(saz[0]) - 4,
             az_wrap_max_deg=float(saz[0]) + 4, el_min_deg=6.0, stow_az_deg=float(round(saz[0])),
             track_window_s=3600.0)
    return p, t0, (float(saz[0]), float(sel[0])), (float(saz[1]), float(sel[1]))


def test_no_clear_path_to_the_farthest_point_is_never_commanded_unchecked():
    """Review helper-152 (F1): when none of the 6 points farthest from the Sun had a clear
    slew, the move-off took the farthest, direct: 3.61 deg from the Sun, 24 s inside a 10-deg
    zone, while staying at the held point was clear for 730 s. The search goes down the pool
    to where the antenna can stop, and what it commands is on a checked path."""
    from antenna_pointing.core.wrap import TrackRefused
    from antenna_pointing.nodes import trajectory_predict as tp
    p, t0, sun_now, sun_later = _sun_strip()
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(p, sun_avoidance_deg=10.0, el_max_deg=sun_later[1] + 3.0, stow_el_deg=90.0)
    held = (min(sun_later[0], v['az_wrap_max_deg']), sun_later[1])
    assert tp.held_point_sun_reason(v, t0, *held)       # (the Sun comes to it)
    off = tp.sun_clear_hold(v, t0, held, (0.0, 0.0), *held)
    assert not off.clear
    try:            # (the held point is outside the zone now: the plain check)
        plan = tp.slew_path_plan(v, t0, held, (off.az_deg, off.el_deg))
    except TrackRefused as exc:
        raise AssertionError(f'commanded on a path that crosses the zone: {exc}') from None
    assert off.source == ('fixed' if plan is None else 'slew_route')
    # (here: no farther point has a clear path; a point in reach is clear, none reached)
    assert off.stays and (off.az_deg, off.el_deg) == held and off.unreachable


def _startup_stop_drive(closing, monkeypatch):
    """A start-up fixed TRACK whose acquisition from the encoder crosses the Sun, the narrow
    wrap leaving no route: the node STOPs at the encoder, where the Sun comes in 730 s
    (review helper-152, s9)."""
    import datetime as dt
    p, t0, sun_now, sun_later = _sun_strip()
    enc = (round(sun_now[0] + 3.99, 4), round(sun_later[1], 4))
    p.update(profile='fixed', az_deg=round(sun_now[0] - 3.0, 4), el_deg=7.0, el_max_deg=70.0,
             stow_el_deg=70.0, sun_avoidance_deg=10.0)
    d = _Drive(closing, p, monkeypatch,
               t_ns=int((t0 - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9)
    d.encoder(*enc)
    m = d.tick()
    assert m.mode == 'STOP' and 'acquisition from the encoder' in d.node.last_error
    return d, t0, enc


def test_a_start_up_stop_is_checked_for_the_sun(closing, monkeypatch):
    """Review helper-152 (F2): the node's STOP after a refused start-up acquisition was never
    checked (only flagged holds were): inside the 10-deg zone for 3280 s from 730 s, 1.90 deg
    from the Sun, with a clear point in reach. Every hold but an operator's STOP/STOW is
    checked now."""
    from antenna_pointing.core.targets import sun_separation_deg
    from antenna_pointing.nodes import trajectory_predict as tp
    d, t0, enc = _startup_stop_drive(closing, monkeypatch)
    site = tp.site_from(dict(d.node.params.values))
    start_ns, state, seps, left = d.t, list(enc), [], False
    for _ in range(150):                     # 10-s steps to 1500 s: past the Sun's arrival
        m = d.tick(10.0)
        _follow(d, m, 10.0, state)
        d.node._replan_check()
        t_s = (d.t - start_ns) * 1e-9
        seps.append(float(sun_separation_deg(site, t0, [t_s], [m.az_deg], [m.el_deg])[0]))
        left = left or m.target == 'sun_avoidance'
    assert left, d.node.last_error
    assert min(seps) >= 10.0, f'commanded {min(seps):.2f} deg from the Sun'


def test_setting_a_site_key_to_its_value_does_not_force_a_sun_recheck(closing, monkeypatch):
    """Review helper-152 (F3): any set of a Sun-check key (a weather feed's pressure_hpa)
    forced the held point's search at the next second, though nothing changed."""
    d, t0, enc = _startup_stop_drive(closing, monkeypatch)
    h = d.node._hold_checked = (d.node.active, d.t + 10**12)     # (checked, not due)
    v = d.node.params.values
    assert d.set(pressure_hpa=v['pressure_hpa'], site_lat_deg=v['site_lat_deg'])[0].successful
    assert d.node._hold_checked is h
    assert d.set(pressure_hpa=v['pressure_hpa'] + 1.0)[0].successful
    assert d.node._hold_checked is None


def test_from_inside_the_zone_a_short_exit_is_taken_over_staying_as_the_sun_comes():
    """Review helper-157 (F1): inside the zone, a move-off slew could come no closer to the
    Sun than the start (less 0.01 deg): at latitude 20 near midsummer noon, in a 60-deg wrap
    about the Sun's azimuth, every exit passed 0.03 deg closer, and the search kept the dish
    where it stood, the Sun then coming within 0.37 deg. From inside, a slew may come as
    close as the Sun comes to where the antenna can stop, no closer: the exit 10 deg down
    is taken, clear for the window."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=20.0, site_lon_deg=0.0, sun_avoidance_deg=5.0)
    t0 = dt.datetime(2026, 6, 21, 11, 30)
    sun = BodySource('sun', tp.site_from(v), t0)
    s0 = float(sun.position([0.0])[0][0])
    v.update(az_wrap_min_deg=s0 - 30.0, az_wrap_max_deg=s0 + 30.0)
    lim = tp.limits_from(v)
    az, el = (float(x[0]) for x in sun.position([2700.0]))
    az = min(max(tp.wrap_branch_deg(az, lim, 0.5 * (lim.az_min_deg + lim.az_max_deg)),
                 lim.az_min_deg), lim.az_max_deg)
    now = (float(x[0]) for x in sun.position([0.0]))
    sep0 = float(tp.great_circle_deg(az, el, *now))
    assert sep0 < 5.0                                   # inside the zone already
    stay_sep = tp.window_sun_separation_deg(v, t0, az, el)
    assert float(np.atleast_1d(stay_sep)[0]) < 1.0      # staying: the Sun comes within 1 deg
    off = tp.sun_clear_hold(v, t0, (az, el), (0.0, 0.0), az, el)
    assert off.clear and not off.stays and off.min_sep_deg >= 5.0, off
    # the slew there: from inside, no closer to the Sun than staying would have come
    plan = tp.slew_path_plan(v, t0, (az, el), (off.az_deg, off.el_deg), inside_ok=True,
                             inside_floor_deg=float(np.atleast_1d(stay_sep)[0]))
    assert off.source == ('fixed' if plan is None else 'slew_route')


def test_from_inside_the_zone_a_slew_that_comes_no_closer_is_taken_first():
    """Review helper-158 (F1): with the relaxed floor taken first (the closest the Sun comes to
    the stopping point in the window, about 0 when the Sun heads for it), a direct slew
    sweeping 1.31 deg past the Sun now was taken where a route kept the antenna's own 3.75
    deg. The search with slews that come no closer goes first; the relaxed one only when that
    leaves the antenna where it stands, not clear."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=10.0, site_lon_deg=0.0, sun_avoidance_deg=5.0, track_window_s=3600.0)
    t0 = dt.datetime(2026, 3, 20, 10, 0)
    sun = BodySource('sun', tp.site_from(v), t0)
    az, el = (float(x[0]) for x in sun.position([900.0]))     # where the Sun is in 15 min
    az = tp.wrap_branch_deg(az, tp.limits_from(v), 0.0)
    saz, sel = (float(x[0]) for x in sun.position([0.0]))
    assert float(tp.great_circle_deg(az, el, saz, sel)) < 5.0      # inside the zone now
    off = tp.sun_clear_hold(v, t0, (az, el), (0.0, 0.0), az, el)
    assert off.clear and not off.stays, off
    # what it commands is the slew that comes no closer to the Sun than the antenna is
    plan = tp.slew_path_plan(v, t0, (az, el), (off.az_deg, off.el_deg), inside_ok=True)
    assert off.source == ('fixed' if plan is None else 'slew_route'), (off.source, plan)


def _sun_box(lat_deg, utc, zone_deg, lead_s, az_box, el_box):
    """A restricted reachable sky (a limit box) and the held point where the Sun is in
    ``lead_s`` (az on the wrap branch, in the box): the parameters, the held point, the Sun
    now (review helper-163)."""
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=lat_deg, site_lon_deg=0.0, sun_avoidance_deg=zone_deg,
             az_wrap_min_deg=az_box[0], az_wrap_max_deg=az_box[1], el_min_deg=el_box[0],
             el_max_deg=el_box[1])
    lim = tp.limits_from(v)
    sun = BodySource('sun', tp.site_from(v), utc)
    s0 = tuple(float(x[0]) for x in sun.position([0.0]))
    az, el = (float(x[0]) for x in sun.position([lead_s]))
    az = min(max(tp.wrap_branch_deg(az, lim, s0[0]), lim.az_min_deg), lim.az_max_deg)
    el = min(max(el, lim.el_min_deg), lim.el_max_deg)
    return v, (az, el), s0


def _commanded_closest_deg(v, utc, start, off):
    """The closest the Sun comes to the move-off's commanded path (a fixed point: the direct
    slew; a route: its legs after its delay), samples and segments."""
    from antenna_pointing.core.targets import sun_path_separation_deg
    from antenna_pointing.core.wrap import SlewRoute
    from antenna_pointing.nodes import trajectory_predict as tp
    if off.source == 'slew_route':
        route = off.profile
    else:
        route = SlewRoute(start, [(off.az_deg, off.el_deg)], tp.limits_from(v), 1.0)
    t, az, el = route.path(0.1)
    if off.source == 'slew_route':
        t = t + route.delay_s
    sep, seg = sun_path_separation_deg(tp.site_from(v), utc, t, az, el)
    return float(min(np.min(sep), np.min(seg) if seg.size else np.inf))


#: the review helper-163 F1 geometry: latitude 0 near equinox noon, an 8-deg zone, the Sun
#: heading straight for the antenna 5.75 deg off it (staying: 0 in 1379 s)
_F1_BOX = (0.0, (2026, 3, 21, 10, 59), 8.0, 1379.0, (63.2, 120.2), (56.3, 90.0))


def test_from_inside_the_zone_the_move_off_keeps_as_far_from_the_sun_as_a_route_found():
    """Review helper-163 (F1): with no slew to a clear point coming no closer than the
    antenna is, the relaxed search (its floor the closest the Sun comes to the stopping
    point, about 0 as the Sun heads for it) took the first clear candidate's direct slew,
    0.17 deg from the Sun, through its disk, where a route kept 5.73 deg. The clear point
    whose slew keeps farthest from the Sun is taken."""
    import datetime as dt
    from antenna_pointing.nodes import trajectory_predict as tp
    lat, utc, zone, lead, az_box, el_box = _F1_BOX
    utc = dt.datetime(*utc)
    v, held, sun0 = _sun_box(lat, utc, zone, lead, az_box, el_box)
    sep0 = float(tp.great_circle_deg(*held, *sun0))
    assert sep0 < zone                                  # inside the zone already
    assert float(tp.window_sun_separation_deg(v, utc, *held)[0]) < 0.5     # the Sun comes
    off = tp.sun_clear_hold(v, utc, held, (0.0, 0.0), *held)
    assert off.clear and not off.stays and off.min_sep_deg >= zone, off
    closest = _commanded_closest_deg(v, utc, held, off)
    assert closest >= 5.0, f'the move-off slew passes {closest:.2f} deg from the Sun'
    assert off.relaxed_deg == pytest.approx(closest, abs=0.05)


def test_a_relaxed_move_off_to_no_clear_point_says_it_passes_closer_to_the_sun():
    """Review helper-173 (F3): with no point in reach clear of the Sun (an 8-deg zone, a small
    limit box at latitude 0 near equinox noon, the antenna 3.77 deg from the Sun), step 3 of
    the search takes a relaxed slew, 0.9 deg closer to the Sun than the antenna is, to a
    point that is not clear; the node's ERROR said "on a path clear of it". It says the path
    passes closer than the antenna is, and by how much."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=0.0, site_lon_deg=0.0, sun_avoidance_deg=8.0, az_wrap_min_deg=69.0,
             az_wrap_max_deg=109.0, el_min_deg=76.6, el_max_deg=90.0)
    t0 = dt.datetime(2026, 3, 21, 11, 35)
    az, el = 85.34, 85.72
    sun = BodySource('sun', tp.site_from(v), t0)
    sep0 = float(tp.great_circle_deg(az, el, *(float(x[0]) for x in sun.position([0.0]))))
    off = tp.sun_clear_hold(v, t0, (az, el), (0.0, 0.0), az, el)
    assert not off.clear and not off.stays and off.relaxed_deg is not None, off
    assert off.relaxed_deg < sep0 - 0.5 < v['sun_avoidance_deg']        # closer, in the zone
    assert off.start_sep_deg == pytest.approx(sep0, abs=0.01)
    text = tp.sun_move_off_text(off, v['track_window_s'])
    assert 'no point in reach is clear of the Sun' in text, text
    assert 'clear of it' not in text, text
    assert (f'passing {off.relaxed_deg:.2f} deg from the Sun, closer than the antenna is '
            f'({sep0:.2f} deg)') in text, text


def test_the_move_off_samples_the_sun_once_and_plans_at_most_its_budget_of_slews(
        monkeypatch):
    """Review helper-163 (F3): the strict and the relaxed searches each sampled the Sun and
    planned up to SUN_ROUTE_TRIES slews (32 in all; 1.1 s a call), against the README and
    the budget's own doc. One search: one SunWindow, at most SUN_ROUTE_TRIES slews (counted,
    not timed), on the F1 geometry, where the whole budget is used."""
    import datetime as dt
    from antenna_pointing.nodes import trajectory_predict as tp
    lat, utc, zone, lead, az_box, el_box = _F1_BOX
    utc = dt.datetime(*utc)
    v, held, _ = _sun_box(lat, utc, zone, lead, az_box, el_box)
    plans, windows = [], []
    plan, window = tp.slew_path_plan, tp.SunWindow

    def counted_plan(*a, **k):
        plans.append(a[3])
        return plan(*a, **k)

    class CountedWindow(window):
        def __init__(self, *a, **k):
            windows.append(a)
            super().__init__(*a, **k)
    monkeypatch.setattr(tp, 'slew_path_plan', counted_plan)
    monkeypatch.setattr(tp, 'SunWindow', CountedWindow)
    off = tp.sun_clear_hold(v, utc, held, (0.0, 0.0), *held)
    assert off.clear
    assert len(windows) == 1
    assert 0 < len(plans) <= tp.SUN_ROUTE_TRIES, len(plans)


def test_a_clear_point_on_a_relaxed_slew_is_taken_over_a_fallback_in_the_zone():
    """Review helper-163 (F4): when the strict search went to a point not clear (not where
    the antenna can stop), the relaxed one was never run: the dish went to a fallback where
    the Sun came within 3.42 deg (1870 s inside the 5-deg zone) though a 12-s pass at 1.68
    deg reached a point clear for the window. A clear point reached on a slew that comes no
    closer than staying would is taken before any fallback."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    utc = dt.datetime(2026, 6, 21, 11, 30)
    base = {s.name: s.default for s in tp.ALL_PARAMS}
    base.update(site_lat_deg=20.0, site_lon_deg=0.0)
    s0, e0 = (float(x[0]) for x in
              BodySource('sun', tp.site_from(base), utc).position([0.0]))
    v, held, sun0 = _sun_box(20.0, utc, 5.0, 900.0, (s0 - 12.0, s0 + 4.0), (e0 - 5.0, 90.0))
    assert float(tp.great_circle_deg(*held, *sun0)) < 5.0         # inside the zone now
    stay_sep = float(tp.window_sun_separation_deg(v, utc, *held)[0])
    off = tp.sun_clear_hold(v, utc, held, (0.0, 0.0), *held)
    assert off.clear and off.min_sep_deg >= 5.0, off
    # (its slew from inside: no closer than staying would bring the Sun)
    assert _commanded_closest_deg(v, utc, held, off) >= stay_sep - 0.01


def test_a_ten_second_window_move_off_does_not_raise():
    """Review helper-163 (F2, the core): track_window_s 10 (its least) left the Sun window
    one coarse gap with no sample inside it, and its .min() of nothing raised in every
    move-off search."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=20.0, site_lon_deg=0.0, sun_avoidance_deg=5.0, track_window_s=10.0)
    utc = dt.datetime(2026, 6, 21, 11, 30)
    saz, sel = (float(x[0]) for x in BodySource('sun', tp.site_from(v), utc).position([0.0]))
    held = (saz, sel - 4.0)                             # inside the 5-deg zone
    assert tp.held_point_sun_reason(v, utc, *held)
    sep = float(tp.window_sun_separation_deg(v, utc, *held)[0])
    assert sep == pytest.approx(4.0, abs=0.1)
    off = tp.sun_clear_hold(v, utc, held, (0.0, 0.0), *held)
    assert off.clear and off.min_sep_deg >= 5.0, off


def _ten_second_window_drive(closing, monkeypatch):
    """A fixed TRACK at latitude 20 the Sun walks into (where it is in 25 min), with a 10-s
    track_window_s, in process (review helper-163, F2)."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {s.name: s.default for s in tp.ALL_PARAMS}
    v.update(site_lat_deg=20.0, site_lon_deg=0.0)
    utc = dt.datetime(2026, 6, 21, 11, 30)
    az, el = (float(x[0]) for x in BodySource('sun', tp.site_from(v), utc).position([1500.0]))
    d = _Drive(closing, {'profile': 'fixed', 'az_deg': az, 'el_deg': el, 'site_lat_deg': 20.0,
                         'site_lon_deg': 0.0, 'sun_avoidance_deg': 5.0,
                         'track_window_s': 10.0}, monkeypatch,
               int((utc - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9)
    d.encoder(az, el)
    d.tick(1.0)
    return d, (az, el)


def test_a_ten_second_window_node_moves_off_and_keeps_serving(closing, monkeypatch):
    """Review helper-163 (F2, the node): with track_window_s 10 the held point's check raised
    in _replan_check, the timer of the executor that serves the parameters and ~/set_mode;
    that thread ended (no STOP answered) and the command kept heading into the Sun. The node
    leaves the held point for a clear one and still answers."""
    d, here = _ten_second_window_drive(closing, monkeypatch)
    left = None
    for _ in range(400):                    # the Sun reaches the 5-deg zone at ~177 s
        d.encoder(*here)
        m = d.tick(1.0)
        d.node._replan_check()
        if m.target == 'sun_avoidance':
            left = m
            break
    assert left is not None, d.node.last_error
    assert 'SLEW off the Sun' in d.node.last_error, d.node.last_error
    assert d.node.get_parameter('track_window_s').value == 10.0
    assert d.mode('STOP').accepted


def test_a_fault_in_the_held_point_sun_check_stops_the_antenna_and_keeps_serving(
        closing, monkeypatch):
    """Review helper-163 (F2): any fault in the held point's Sun check escaped into the
    executor thread (parameters, ~/set_mode). It is caught: ERROR on /diagnostics and a STOP
    where the antenna can stop; the node still answers."""
    from antenna_pointing.nodes import trajectory_predict as tp

    def broken(*a, **k):
        raise RuntimeError('a planning fault')
    d, here = _ten_second_window_drive(closing, monkeypatch)
    monkeypatch.setattr(tp, 'sun_clear_hold', broken)
    for _ in range(400):
        d.encoder(*here)
        m = d.tick(1.0)
        d.node._replan_check()              # (raised before: into the executor)
        if m.mode == 'STOP':
            break
    assert m.mode == 'STOP', d.node.last_error
    assert (m.az_deg, m.el_deg) == pytest.approx(here, abs=1e-9)    # (at rest: there)
    assert 'a planning fault' in d.node.last_error and 'STOP' in d.node.last_error
    d.node._diagnostics()
    assert d.node._sun_hold_left.active is d.node.active and not d.node._sun_hold_left.clear
    assert d.node.get_parameter('track_window_s').value == 10.0
    assert d.mode('STOW').accepted


def test_a_tle_line_waiting_survives_a_switch_to_another_profile_and_back(closing,
                                                                          monkeypatch):
    """Review helper-158 (F2): the TLE tracked was forgotten when another profile was
    selected, so a line 1 waiting for its line 2 made, on the return to profile tle, a pair
    with the old line 2 (the same satellite: it passed) and that mixed pair was tracked (el
    59 -> 6). The TLE tracked is kept: back on tle the old TLE is tracked, the line waits."""
    from antenna_pointing.core.scenarios_targets import LEO_TLE
    d, new = _tle_track(closing, monkeypatch)
    assert d.set(tle_line1=new[0])[0].successful
    d.tick(1.0)
    assert _tracked_tle(d) == LEO_TLE
    assert d.set(profile='fixed', az_deg=10.0, el_deg=40.0)[0].successful
    d.tick(1.0)
    assert d.set(profile='tle')[0].successful
    d.tick(1.0)
    assert _tracked_tle(d) == LEO_TLE
    assert 'tle_line1 set; waiting for a matching tle_line2' in _diag(d).message
    assert d.set(tle_line2=new[1])[0].successful
    d.tick(1.0)
    assert _tracked_tle(d) == new
