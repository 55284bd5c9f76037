"""trajectory_predict: the commanded az/el trajectory as a ROS 2 node.

Thin adapter over `core.trajectory` (test profiles), `core.targets` (real targets) and
`core.wrap` (cable wrap, elevation limits, zenith keyhole). A timer at the servo rate samples the
active source and publishes position, rate and acceleration (computed from the source, for the
controller's feedforward, Ch. 7.5), the operating mode and target, and the feedback: on-target flag
(great-circle distance command - encoder below `on_target_threshold_mdeg`), time to target (rest-to-
rest slew estimate with the drive limits) and, for a keyhole-planned pass, the unavoidable error.

Sources (`profile`): built-in test profiles fixed, step, ramp, sine, acquire_track (Fig. 11.7),
predicts (CSV time_s, az_deg, el_deg); real targets tle (Earth satellite, sgp4), celestial (RA/Dec
J2000, pyerfa atco13 with refraction), dsn_predicts (DSN-style file: time, az, el [, rates]).
A real target is planned at acquisition over `track_window_s`: cable-wrap branch chosen so the pass
never runs into a limit, refused (with the reason; the previous target stays) when it is outside
the elevation limits for the whole window, keyhole-planned within the drive limits when
`keyhole_planning` is on.

Operating modes (service ~/set_mode, antenna_interfaces/SetMode): STOP (hold where the antenna
can stop: the encoder plus its braking distance), SLEW (to az_deg/el_deg, within the limits),
TRACK (the configured `profile`; `target` may name the profile), STOW (stow position). The mode shows in every /pointing_command.

Sun avoidance (`sun_avoidance_deg` > 0): plans and held points that come within the zone are
refused; a SLEW whose path from the antenna would cross it (both axes at once at the drive
limits, as the position controller slews to a held point) is commanded instead as a route
(source `slew_route`: rest-to-rest legs within plan_margin of the limits, with rates and
accelerations for the feed-forward) -- elevation first, azimuth first, or over or under the
Sun, the shortest that stays clear -- and refused with every route's reason if none does. The
slew onto a TRACK (a real target, a held `fixed` point, a predicts table) from the antenna is
checked the same way: a direct acquisition across the zone is commanded as such a route onto the
target's position at the route's end, then the track (on_target and time_to_target are the
route end's until then), or the TRACK is refused. With the zone on, a TRACK at start-up is
published only from the first /encoder sample, from which it is planned and checked. Every
hold past a plan's or a profile's end (a refused re-plan's end point, an ended table's last row,
a fixed point, a SLEW point, the node's own holds; not an operator's STOP or STOW) is checked as
every held point is, every half window: if the Sun comes to it, the command leaves it for a
SLEW to the nearest point clear of the Sun (else the farthest from it on a path clear of it,
at worst where it can stop: never a path known to cross the zone), ERROR on /diagnostics
until the antenna is at a clear point (audit helper-134, review helpers 142 and 152). A TRACK
of the target is then the operator's; with `sun_resume`, the node asks that TRACK (of a real
or a fixed target) again every `sun_resume_check_s`, as an operator's, and takes it once the
Sun has left its path (:meth:`TrajectoryPredictNode._sun_resume_check`).

Topics
  sub /encoder           antenna_interfaces/EncoderState     for on-target / time to target / STOP
  pub /pointing_command  antenna_interfaces/PointingCommand  deg, deg/s, deg/s^2, servo rate
  pub /diagnostics       diagnostic_msgs/DiagnosticArray     1 Hz
Services
  ~/load_predicts        antenna_interfaces/LoadFile   load a predicts CSV and track it
  ~/set_mode             antenna_interfaces/SetMode    STOP / SLEW / TRACK / STOW
"""
from __future__ import annotations

import dataclasses
import datetime as dt
import math
import threading

import erfa
import numpy as np
from antenna_interfaces.msg import EncoderState, PointingCommand
from antenna_interfaces.srv import LoadFile, SetMode
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core.targets import (BODIES, PredictsSource, Site, check_tle_line,
                                           make_source, sun_avoidance_reason,
                                           sun_path_separation_deg, sun_separation_deg)
from antenna_pointing.core.controller import stopping_point_deg
from antenna_pointing.core.trajectory import (PROFILE_NAMES, Continued, Fixed, PredictsTable,
                                              Step, make_profile)
from antenna_pointing.core.wrap import (AcquisitionRoute, SlewRoute, TrackLimits, TrackRefused,
                                        choose_wrap,
                                        great_circle_deg, plan_slew, plan_track, slew_time_s)
from antenna_pointing.nodes.common import guard_sim_time, helper_node, stow_elevation
from antenna_pointing.nodes.common import diagnostics_timer, servo_timer
from antenna_pointing.nodes.common import (dropped_stale_sample, offer_encoder,
                                           LOCKSTEP_PARAM, SANE_AZ_DEG, SCHEDULING_PARAMS,
                                           all_finite, DiagnosticState, InputGuard, LockstepGate,
                                           ParameterBridge, ParamSpec, position_reject_reason,
                                           publish_diagnostics, run_node, stamp_to_ns,
                                           StartupError, ThreadScheduling, use_sim_time)

NODE_NAME = 'trajectory_predict'
TARGET_TYPES = ('tle', 'celestial', 'body', 'dsn_predicts')
#: a real target's plan is renewed this long (at most a quarter window) before it ends
REPLAN_MARGIN_S = 120.0
#: a real target that set inside its window is planned again this long after its set point (s)
LOS_REPLAN_S = 2.0
PROFILES = tuple(PROFILE_NAMES) + TARGET_TYPES
MODES = ('STOP', 'SLEW', 'TRACK', 'STOW')

PARAMS = [
    LOCKSTEP_PARAM,
    ParamSpec('profile', 'fixed', 'Command source: test profiles ' + ', '.join(PROFILE_NAMES)
              + '; real targets ' + ', '.join(TARGET_TYPES) + '.', choices=PROFILES),
    ParamSpec('publish_rate_hz', 50.0, 'Command publication rate (servo rate).',
              min=1.0, max=1000.0, read_only=True),
    ParamSpec('az_deg', 0.0, 'fixed: azimuth; step/ramp/sine: base azimuth (deg).',
              min=-360.0, max=360.0),
    ParamSpec('el_deg', 45.0, 'fixed: elevation; step/ramp/sine: base elevation (deg).',
              min=-5.0, max=95.0),
    ParamSpec('step_az_deg', 0.01, 'step: azimuth step amplitude (deg).', min=-360.0, max=360.0),
    ParamSpec('step_el_deg', 0.0, 'step: elevation step amplitude (deg).', min=-90.0, max=90.0),
    ParamSpec('step_time_s', 1.0, 'step: time of the step after the profile start (s).',
              min=0.0, max=1e6),
    ParamSpec('ramp_az_rate_deg_s', 0.01, 'ramp: azimuth rate (deg/s).', min=-20.0, max=20.0),
    ParamSpec('ramp_el_rate_deg_s', 0.0, 'ramp: elevation rate (deg/s).', min=-20.0, max=20.0),
    ParamSpec('sine_az_amplitude_deg', 1.0, 'sine: azimuth amplitude (deg).', min=0.0, max=180.0),
    ParamSpec('sine_el_amplitude_deg', 0.5, 'sine: elevation amplitude (deg).', min=0.0, max=45.0),
    ParamSpec('sine_period_s', 60.0, 'sine: period (s).', min=0.1, max=1e6),
    ParamSpec('acquire_start_az_deg', 10.0, 'acquire_track: initial azimuth (Fig. 11.7: 10), '
              'commanded until acquire_time_s.', min=-360.0, max=360.0),
    ParamSpec('acquire_time_s', 0.0, 'acquire_track: time after the profile start at which the '
              'command jumps from the initial azimuth to the target (0: at once, the antenna\'s '
              'own position is the start).', min=0.0, max=1e6),
    ParamSpec('acquire_target_az_deg', 24.0, 'acquire_track: target azimuth at the start '
              '(Fig. 11.7: 24).', min=-360.0, max=360.0),
    ParamSpec('acquire_target_rate_deg_s', 0.005, 'acquire_track: target azimuth rate.',
              min=-20.0, max=20.0),
    ParamSpec('predicts_file', '', 'predicts / dsn_predicts: the file (predicts: CSV time_s, '
              'az_deg, el_deg, seconds from the profile start, README "Predicts files"; dsn_predicts: time (UTC or s), az, el '
              '[, rates]; rows in seconds count from its first TRACK, kept until this is set '
              'again).'),
    ParamSpec('tle_line1', '', 'tle: line 1 of the two-line element set. While profile tle '
              'is in use, a line set alone that differs from the tracked TLE is taken and '
              'waits for the other (WARN on /diagnostics; the track keeps the old TLE), then '
              'the pair is checked and tracked; a second line that does not make a TLE with '
              'it is refused (a line 1 of the same satellite and epoch is tracked at once).'),
    ParamSpec('tle_line2', '', 'tle: line 2 of the two-line element set (with tle_line1: '
              'see there).'),
    ParamSpec('target_name', '', 'Name shown in /pointing_command.target.'),
    ParamSpec('body', 'moon', 'body: the Sun, the Moon or a major planet (its centre; ERFA '
              'epv00 / moon98 / plan94 ephemerides, topocentric with light time, aberration and '
              'refraction). Mind the Sun: a large dish focuses it on the subreflector.',
              choices=BODIES),
    ParamSpec('ra_deg', 187.70593, 'celestial: right ascension J2000 (deg; default Virgo A).',
              min=0.0, max=360.0),
    ParamSpec('dec_deg', 12.39112, 'celestial: declination J2000 (deg).', min=-90.0, max=90.0),
    ParamSpec('pm_ra_cosdec_mas_yr', 0.0, 'celestial: proper motion in RA*cos(dec), mas/yr.',
              min=-1e5, max=1e5),
    ParamSpec('pm_dec_mas_yr', 0.0, 'celestial: proper motion in dec, mas/yr.',
              min=-1e5, max=1e5),
    ParamSpec('site_lat_deg', 35.4259, 'Site geodetic latitude (deg; default DSS-14 Goldstone).',
              min=-90.0, max=90.0),
    ParamSpec('site_lon_deg', -116.8895, 'Site longitude, east positive (deg).',
              min=-180.0, max=360.0),
    ParamSpec('site_height_m', 1002.0, 'Site height above the WGS84 ellipsoid (m).',
              min=-500.0, max=9000.0),
    ParamSpec('pressure_hpa', -1.0, 'Air pressure for refraction (hPa; negative = standard '
              'atmosphere at the site height).', min=-1.0, max=1200.0),
    ParamSpec('temperature_c', 15.0, 'Air temperature for refraction (C).', min=-80.0, max=60.0),
    ParamSpec('relative_humidity', 0.5, 'Relative humidity 0..1 for refraction.',
              min=0.0, max=1.0),
    ParamSpec('wavelength_um', 35700.0, 'Observing wavelength (um; > 100 = radio; 8.4 GHz X band '
              '= 35700).', min=0.2, max=1e9),
    ParamSpec('dut1_s', 0.0, 'UT1 - UTC (s), from IERS Bulletin A (-0.11 s in Dec 2026). Left at '
              '0 it costs up to 5 mdeg on a LEO pass, 0.5 mdeg on a star.', min=-0.9, max=0.9),
    ParamSpec('polar_motion_x_arcsec', 0.0, 'Pole coordinate x_p (arcsec, IERS Bulletin A; '
              'about 0.1): 1 mdeg on a LEO pass, 0.1 on a star.', min=-1.0, max=1.0),
    ParamSpec('polar_motion_y_arcsec', 0.0, 'Pole coordinate y_p (arcsec, IERS Bulletin A; '
              'about 0.35).', min=-1.0, max=1.0),
    ParamSpec('max_tle_age_days', 3.0, 'A TLE farther than this from its epoch is refused '
              '(SGP4 drifts 1-3 km per day on a LEO: 0.1 deg per day at 1000 km; the '
              'diagnostics warn from 1 day).', min=0.01, max=30.0),
    ParamSpec('az_wrap_min_deg', -270.0, 'Cable wrap: lowest azimuth (deg).',
              min=-720.0, max=720.0),
    ParamSpec('az_wrap_max_deg', 270.0, 'Cable wrap: highest azimuth (deg).',
              min=-720.0, max=720.0),
    ParamSpec('el_min_deg', 6.0, 'Lowest elevation a track or slew may command (deg).',
              min=-5.0, max=95.0),
    ParamSpec('el_max_deg', 90.0, 'Highest elevation (deg).', min=-5.0, max=95.0),
    ParamSpec('rate_limit_deg_s', 0.8, 'Drive rate limit used for planning (34-m: 0.8).',
              min=1e-6, max=20.0),
    ParamSpec('accel_limit_deg_s2', 0.4, 'Drive acceleration limit used for planning (0.4).',
              min=1e-6, max=50.0),
    ParamSpec('keyhole_planning', True, 'Plan high passes within the drive limits (zenith '
              'keyhole), and the entry at a rise and the exit at a set from and to rest, '
              'instead of commanding the raw target (false: the raw target throughout, its '
              'rate stepping at rise and set; the controller\'s limits take the step).'),
    ParamSpec('sun_avoidance_deg', 0.0, 'A real-target plan (its holds at rise and set '
              'included), a predicts table, a fixed target or a SLEW point whose command comes '
              'within this angle of the Sun (deg) within track_window_s is refused, with the '
              'UTC time and the separation (a large dish focuses sunlight on its subreflector '
              'and feeds); /diagnostics is ERROR while the command is inside; 0 off. A SLEW '
              'whose path from the antenna crosses the zone is routed around it (elevation or '
              'azimuth first, or over or under the Sun), and refused if no route is clear; so '
              'is the slew onto a TRACK from the antenna (routed onto the target, then the '
              'track); STOW is never refused or routed. Every hold past a plan\'s or a '
              'profile\'s end (a refused re-plan\'s end point, an ended table\'s last row, a '
              'fixed point, a SLEW point, the node\'s own holds; not an operator\'s STOP or '
              'STOW) is checked likewise every half window (at once after a change of this, '
              'track_window_s or the site), and left (a SLEW to the nearest point clear of '
              'the Sun, else the farthest from it on a clear path; ERROR on /diagnostics '
              'until there) when '
              'the Sun comes to it.',
              min=0.0, max=45.0),
    ParamSpec('sun_resume', False, 'Sun avoidance: while the node holds a point it moved '
              'to off the Sun\'s path from a TRACK of a target (a real target or a fixed '
              'one; not a predicts table, a test profile, a SLEW point or one of its own '
              'STOPs), it tries that TRACK again every sun_resume_check_s, as an operator\'s '
              'TRACK (the plan refused if the target comes within sun_avoidance_deg of the '
              'Sun within track_window_s, the slew onto it from the antenna clear of the '
              'zone or routed around it), and takes it once it is accepted; any operator '
              'command (STOP, SLEW, STOW, TRACK, a change of profile or of the target\'s own '
              'parameters) ends the waiting. false: the TRACK is the operator\'s.'),
    ParamSpec('sun_resume_check_s', 60.0, 'sun_resume: how often the TRACK is tried again '
              'while the node holds its point off the Sun\'s path (s); set shorter while it '
              'waits, the next try comes within the new period.',
              min=10.0, max=3600.0),
    ParamSpec('track_window_s', 3600.0, 'Real targets: planning window from acquisition (s); '
              'a source still up is re-planned from now 2 minutes (at most a quarter window) '
              'before the plan ends, and one that set inside the window 2 s after its set '
              'point, for its next pass in a window from then (the antenna waits at the rise '
              'point); a refused re-plan (for any reason) holds the plan\'s end point and is '
              'tried again a quarter window later.',
              min=10.0, max=86400.0),
    ParamSpec('on_target_threshold_mdeg', 2.0, 'On-target when the command - encoder distance '
              'is below this (mdeg); in a keyhole plan that leaves the target, the target - '
              'encoder distance too.', min=0.0, max=1e6),
    ParamSpec('stow_az_deg', 0.0, 'Stow azimuth (deg); a STOW goes to it on the cable-wrap '
              'branch nearest the antenna, held to the wrap if no branch holds it (never '
              'refused).', min=-360.0, max=360.0),
    ParamSpec('stow_el_deg', 90.0, 'Stow elevation (deg, zenith); a STOW goes to it held to '
              'el_min_deg..el_max_deg (never refused; /diagnostics WARN while it is outside).',
              min=-5.0, max=95.0),
    ParamSpec('slew_wrap', 'nearest', 'Cable-wrap branch of a ~/set_mode SLEW: nearest (az_deg '
              'modulo 360, on the branch nearest the antenna) or as_given (az_deg is the wrap '
              'position itself, e.g. -200 to unwind the cable; refused outside '
              'az_wrap_min_deg..az_wrap_max_deg).', choices=('nearest', 'as_given')),
]

#: trajectory_predict warns of a TLE older than this (days)
TLE_AGE_WARN_DAYS = 1.0

PROFILE_KEYS = tuple(s.name for s in PARAMS if s.name not in (
    'publish_rate_hz', 'on_target_threshold_mdeg', 'stow_az_deg', 'stow_el_deg', 'target_name',
    'slew_wrap', 'sun_resume', 'sun_resume_check_s'))
# a profile key (`profile` and `predicts_file` too) set at its value while a source is
# commanded plans again (the validator is the planner): a refused re-plan (a TLE now too old, a target now set, the Sun in the way) stays
# refused with its reason, not taken as a no-op while the old plan runs on (review-A, 1)
PARAMS = [dataclasses.replace(s, acts_when_set=True) if s.name in PROFILE_KEYS else s
          for s in PARAMS]
#: the parameters that say what each profile commands: a change of one (or of ``profile``)
#: starts it anew; a change of any other profile key (limits, site, atmosphere, time
#: corrections, the Sun zone, planning) goes on with it: a test profile or a predicts table
#: from its own start, a real target planned from the command (a dut1_s change sent a table
#: back to its first row and stepped a keyhole pass 44 deg: audit helper-102). A fixed
#: target has no time to go on from.
OWN_KEYS = {
    'step': ('az_deg', 'el_deg', 'step_az_deg', 'step_el_deg', 'step_time_s'),
    'ramp': ('az_deg', 'el_deg', 'ramp_az_rate_deg_s', 'ramp_el_rate_deg_s'),
    'sine': ('az_deg', 'el_deg', 'sine_az_amplitude_deg', 'sine_el_amplitude_deg',
             'sine_period_s'),
    'acquire_track': ('el_deg', 'acquire_start_az_deg', 'acquire_time_s',
                      'acquire_target_az_deg', 'acquire_target_rate_deg_s'),
    'predicts': ('predicts_file',),
    'tle': ('tle_line1', 'tle_line2', 'max_tle_age_days'),
    'celestial': ('ra_deg', 'dec_deg', 'pm_ra_cosdec_mas_yr', 'pm_dec_mas_yr'),
    'body': ('body',),
    'dsn_predicts': ('predicts_file',),
}


def limits_from(v: dict) -> TrackLimits:
    return TrackLimits(az_min_deg=v['az_wrap_min_deg'], az_max_deg=v['az_wrap_max_deg'],
                       el_min_deg=v['el_min_deg'], el_max_deg=v['el_max_deg'],
                       az_rate_limit_deg_s=v['rate_limit_deg_s'],
                       el_rate_limit_deg_s=v['rate_limit_deg_s'],
                       az_accel_limit_deg_s2=v['accel_limit_deg_s2'],
                       el_accel_limit_deg_s2=v['accel_limit_deg_s2'])


#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = PARAMS + SCHEDULING_PARAMS

#: Active.run of a request not checked against the lock-step run
ANY_RUN = 'any'


class Active:
    """What the node publishes: a profile, its mode, target name and the time it started."""

    def __init__(self, profile, mode: str, source: str, target: str, t0_ns: int,
                 unavoidable_error_mdeg: float = 0.0, run=ANY_RUN):
        self.profile, self.mode, self.source, self.target = profile, mode, source, target
        self.t0_ns = t0_ns
        self.unavoidable_error_mdeg = unavoidable_error_mdeg
        #: lock-step: the run (TrajectoryPredictNode._run) its t0_ns was taken in; None:
        #: before the first tick (not sim time); ANY_RUN: not checked
        self.run = run
        #: a dsn_predicts table's time 0 (ns; None: t0_ns), which its rows timed in seconds
        #: count from: its first load, kept by its re-plans and the changes that go on with it
        #: (planned with the epoch now, the table restarted at row 0: audit helper-134)
        self.origin_ns = None
        #: an operator's STOP or STOW (~/set_mode): the one hold not checked for the Sun.
        #: Every other hold is, the node's own by default (a start-up STOP, a failed start
        #: over: flagged one by one, three were missed: review helper-152, F2)
        self.operator_hold = False
        #: the number of predicts_file settings it was planned after (None: the current);
        #: a dsn_predicts table's time is kept until the next (audit helper-144 R5)
        self.predicts_set = None

    @property
    def table_origin_ns(self) -> int | None:
        return self.t0_ns if self.origin_ns is None else self.origin_ns


class OutsideLimits(ValueError):
    """A fixed target or a predicts table the limits do not hold (build_profile): refused
    while it is commanded (TRACK), kept for a later TRACK otherwise, which is refused then
    (a limit narrowed during a STOW is not refused for a target nobody tracks)."""


def wrap_branch_deg(az_deg: float, lim: TrackLimits, current_az_deg: float | None) -> float:
    """``az_deg`` on the branch of the cable wrap nearest ``current_az_deg`` (the antenna),
    or, not known, nearest ``az_deg`` itself; the nearest the wrap holds, a tie to the one
    farther from the wrap's ends (as :func:`~antenna_pointing.core.wrap.choose_wrap` chooses a
    SLEW's), else (no branch inside) the one nearest the wrap."""
    ref = az_deg if current_az_deg is None else current_az_deg
    base = az_deg % 360.0
    cands = [base + 360.0 * k for k in range(-3, 4)]
    inside = [c for c in cands if lim.az_min_deg <= c <= lim.az_max_deg]
    if inside:
        return min(inside, key=lambda c: (round(abs(c - ref), 9),
                                          -min(c - lim.az_min_deg, lim.az_max_deg - c)))
    mid = 0.5 * (lim.az_min_deg + lim.az_max_deg)
    return min(cands, key=lambda c: abs(c - mid))


def build_test_profile(v: dict, lim: TrackLimits, from_s: float = 0.0,
                       ref_az_deg: float | None = None):
    """The test profile (step, ramp, sine, acquire_track) of the parameters ``v``, on a
    branch of the cable wrap: its base (acquire_track: its start) as given when the wrap holds
    it, else on the branch nearest it (based at az 300 on a +-270 wrap, a ramp sat clamped at
    270: audit helper-102), acquire_track's target on the branch nearest its start; going on
    from its own time ``from_s``, shifted by the turns that put its command there nearest
    ``ref_az_deg``, the command it runs (a wrap change flipped a sine 360 deg: review
    helper-105)."""
    def make(shift: float):
        name = v['profile']
        base = dict(az_base_deg=v['az_deg'] + shift, el_base_deg=v['el_deg'])
        if name == 'step':
            return make_profile('step', t0_s=v['step_time_s'],
                                az_amplitude_deg=v['step_az_deg'],
                                el_amplitude_deg=v['step_el_deg'], **base)
        if name == 'ramp':
            return make_profile('ramp', az_rate_deg_s=v['ramp_az_rate_deg_s'],
                                el_rate_deg_s=v['ramp_el_rate_deg_s'], **base)
        if name == 'sine':
            return make_profile('sine', az_amplitude_deg=v['sine_az_amplitude_deg'],
                                el_amplitude_deg=v['sine_el_amplitude_deg'],
                                period_s=v['sine_period_s'], **base)
        a0 = v['acquire_start_az_deg'] + shift
        return make_profile('acquire_track', az_start_deg=a0,
                            az_target_deg=wrap_branch_deg(v['acquire_target_az_deg'], lim, a0),
                            az_target_rate_deg_s=v['acquire_target_rate_deg_s'],
                            el_start_deg=v['el_deg'], el_target_deg=v['el_deg'],
                            t0_s=v['acquire_time_s'])
    a = v['acquire_start_az_deg'] if v['profile'] == 'acquire_track' else v['az_deg']
    shift = 0.0 if lim.az_min_deg <= a <= lim.az_max_deg else wrap_branch_deg(a, lim, None) - a
    profile = make(shift)
    if ref_az_deg is not None:
        # the turns that put it where it runs (its unclamped command): through the wrap's
        # choice, a profile clamped at the wrap was moved a full turn inside (review
        # helper-108)
        turns = 360.0 * round((ref_az_deg - profile.sample(from_s).az_deg) / 360.0)
        if turns:
            profile = make(shift + turns)
    return profile


def held_point_sun_reason(v: dict, epoch, az_deg: float, el_deg: float) -> str | None:
    """Why a direction held from ``epoch`` on (a fixed profile, a SLEW) must not be commanded:
    the Sun comes within ``sun_avoidance_deg`` of it within track_window_s (checked every
    10 s); None if not, or off."""
    zone = v['sun_avoidance_deg']
    if not zone > 0.0:
        return None
    t = np.arange(0.0, v['track_window_s'] + 10.0, 10.0)
    return sun_avoidance_reason(site_from(v), epoch, t, np.full(len(t), az_deg),
                                np.full(len(t), el_deg), zone)


#: a slew's path is checked at samples this far apart (s), and each step's chord taken as the
#: path less the most it can bend off it: each axis accelerates on its own, so in one step the
#: path leaves the chord by up to a dt^2 / 8 per axis (0.063 deg measured at 1-s steps, review
#: helper-107; 0.025 deg at 0.5 s, both axes at 0.4 deg/s^2)
SUN_PATH_STEP_S = 0.5
#: the path a slew is checked on is this much wider than the zone (deg): the antenna follows
#: the modelled path within 0.023 deg (direct) and 0.017 deg (a route) on the 34-m
PATH_TOLERANCE_DEG = 0.1


def slew_path_plan(v: dict, epoch, start: tuple[float, float], end: tuple[float, float],
                   rate: tuple[float, float] = (0.0, 0.0), inside_ok: bool = False,
                   inside_floor_deg: float = math.inf, relaxed_floor_deg: float | None = None):
    """The SLEW from the antenna at ``start`` to ``end`` (az on its wrap branch, el; deg) that
    keeps out of ``sun_avoidance_deg`` of the Sun on the way (:func:`core.wrap.plan_slew`): None
    when the zone is off or the direct slew is clear (the point is commanded and the position
    controller slews to it), else the :class:`core.wrap.SlewPlan` whose route is commanded.
    ``TrackRefused`` when no route is clear.

    * ``rate``: the antenna's (az, el) rate, deg/s. A moving antenna first brakes at the
      acceleration limit; the check covers the braking and the route starts where it stops (a
      slew planned from the encoder as if at rest overshot the checked path by 0.9 deg).
    * An antenna already inside the zone (the Sun came to the held point) may leave it, on a
      path that comes no closer to the Sun than it is until it is out (skipping the samples
      until it was out sent one 4 deg from the Sun through it). ``inside_ok``: one that never
      leaves it, coming no closer, is clear too (the move-off when nothing in reach is out of
      the zone: from the Sun itself the farthest point was refused on every path, review
      helper-152, F1). ``inside_floor_deg``: from inside, a path may come as close as that
      too.
    * ``relaxed_floor_deg``: when no route passes with ``inside_floor_deg``, of the routes
      that would pass with this floor the one whose path keeps farthest from the Sun (its
      closest approach, the minimum over the whole path, the braking too), the plan's
      ``fallback`` True and ``score`` that approach, the direct slew too (the first that
      passed swept the Sun's disk, 0.17 deg, where a route kept 5.73: review helper-163, F1).
      The move-off search passes the closest the Sun comes to where the antenna can stop
      within the window (a short exit passing 0.03 deg closer than the start was refused,
      and the dish stayed still while the Sun came within 0.37 deg: review helper-157, F1).
    * The zone is widened by :data:`PATH_TOLERANCE_DEG` for the path, less within that
      distance of the end point (0 there: the point's own check covers it)."""
    zone = v['sun_avoidance_deg']
    if not zone > 0.0:
        return None
    site = site_from(v)
    lim = limits_from(v)
    # the braking of a moving antenna (per axis at its acceleration limit)
    brake_t, stop = 0.0, list(start)
    acc = (lim.az_accel_limit_deg_s2, lim.el_accel_limit_deg_s2)
    bend = (acc[0] + acc[1]) * SUN_PATH_STEP_S ** 2 / 8.0
    for i in (0, 1):
        if rate[i]:
            stop[i] += rate[i] * abs(rate[i]) / (2.0 * acc[i])
            brake_t = max(brake_t, abs(rate[i]) / acc[i])
    tb = np.append(np.arange(0.0, brake_t, 0.5), brake_t) if brake_t > 0.0 else np.zeros(0)

    def braked(t):                          # position while braking, per axis
        out = []
        for i in (0, 1):
            r, a = rate[i], acc[i]
            tt = np.minimum(t, abs(r) / a)
            out.append(start[i] + r * tt - np.sign(r) * 0.5 * a * tt * tt)
        return out
    pre = braked(tb) if tb.size else None

    relaxed = [None]                        # the last path's score with relaxed_floor_deg

    def clear(t, az, el):
        if pre is not None:                 # (the route's first sample is the stop point)
            t = np.concatenate([tb, brake_t + t[1:]])
            az = np.concatenate([pre[0], az[1:]])
            el = np.concatenate([pre[1], el[1:]])
        # between two samples the path may pass closer than either: the closest it comes on
        # each segment (sun_path_separation_deg). Half a step off both samples read an
        # antenna that speeds up going away from the Sun as coming closer, and a slew out of
        # the zone to its far side was refused on every route (audit helper-106)
        sep, seg = sun_path_separation_deg(site, epoch, t, az, el)
        # the tolerance narrows to 0 at the end: the antenna arrives on the end point, which
        # the point's own check covers (a point 5.05 deg from the Sun with a 5-deg zone was
        # accepted, and every path onto it refused)
        wide = zone + np.minimum(PATH_TOLERANCE_DEG,
                                 great_circle_deg(az, el, end[0], end[1]))
        reason = verdict(t, az, el, sep, seg, wide, inside_floor_deg)
        relaxed[0] = None
        if reason is not None and relaxed_floor_deg is not None and verdict(
                t, az, el, sep, seg, wide, relaxed_floor_deg) is None:
            relaxed[0] = float(min(np.min(sep), np.min(seg) if seg.size else np.inf))
        return reason

    def verdict(t, az, el, sep, seg, wide, floor_deg):
        k = 0
        if sep[0] < wide[0]:                # inside: out without coming closer
            # out: the first sample outside; up to it no sample or segment closer than the
            # start (its first step too: review helper-107, an approach of 0.23 deg in the
            # first step passed, the baseline held that step's own closest point)
            out = np.flatnonzero(sep >= wide)
            k = int(out[0]) if out.size else len(sep)
            near = np.minimum(sep[:k], seg[:k]) if k < len(sep) else np.minimum(
                sep, np.append(seg, np.inf))
            closer = np.flatnonzero(near < min(float(sep[0]), floor_deg) - 0.01)
            if closer.size:
                i = int(closer[0])
                return (f'comes closer to the Sun while inside the zone ({float(near[i]):.2f} '
                        f'deg, {t[i]:.0f} s into the slew; it started {float(sep[0]):.2f} deg '
                        'from it)')
            if k == len(sep) and not inside_ok:
                return (f'does not leave the zone (closest {float(np.min(sep)):.2f} deg from '
                        'the Sun)')
        # from there on every sample and segment outside (a route out of the zone and back in
        # passed: review helper-107), each segment less the most the commanded path can bend
        # off its chord in one step (SUN_PATH_STEP_S)
        # (the bend only where the segment comes closest inside itself: off a segment whose
        # nearest point is its own end, it refused an antenna at rest just outside the band
        # whatever its slew, review helper-111)
        ends = np.minimum(sep[:-1], sep[1:])
        seg_b = np.where(seg < ends - 1e-12, seg - bend, seg)
        rest = np.minimum(sep[k:], np.append(seg_b[k:], np.inf))
        bound = np.minimum(wide[k:], np.append(wide[k + 1:], np.inf))
        inside = np.flatnonzero(rest < bound)
        if not inside.size:
            return None
        i = k + int(np.argmin(sep[k:]))
        return (f'passes {float(sep[i]):.2f} deg from the Sun (zone {zone:g} deg), '
                f'{t[i]:.0f} s into the slew at az {az[i]:.1f}, el {el[i]:.1f} deg')

    from antenna_pointing.core.targets import BodySource
    saz, sel = (float(x[0]) for x in BodySource('sun', site, epoch).position([0.0]))
    wide = zone + PATH_TOLERANCE_DEG
    via_el = [sel + wide + 2.0, sel - wide - 2.0, lim.el_max_deg]
    # beside the Sun, on the wrap branch of the slew (its azimuth is 0..360): the azimuth
    # whose vertical circle passes the zone and 2 deg from the Sun, sin d = cos(el) sin(daz)
    # (the small-angle offset passed closer above the Sun's elevation)
    mid = 0.5 * (stop[0] + end[0])
    saz += 360.0 * round((mid - saz) / 360.0)
    ratio = math.sin(math.radians(min(wide + 2.0, 90.0))) / max(
        math.cos(math.radians(sel)), 1e-9)
    via_az = ([saz - math.degrees(math.asin(ratio)), saz + math.degrees(math.asin(ratio))]
              if ratio <= 1.0 else [])
    plan = plan_slew(tuple(stop), end, lim, clear, via_el_deg=via_el, via_az_deg=via_az,
                     step_s=SUN_PATH_STEP_S,
                     fallback=None if relaxed_floor_deg is None else lambda *p: relaxed[0])
    if plan.name == 'direct' and not plan.fallback:
        return None
    # commanded from now: the stop point held while the antenna brakes onto it, then the legs
    # (the route from t 0 ran ahead of the braking antenna by the braking time, off the path
    # the check covered)
    plan.route.delay_s = brake_t
    return plan


#: a held point that the Sun comes to is left for a point this many ``sun_avoidance_deg``
#: off it (great circle; the nearest first), above, below, then either side (audit
#: helper-134)
SUN_HOLD_OFFSETS = (2.0, 3.0, 4.0, 6.0, 8.0)
#: when none of those (nor the stow position) is clear: grids over the reachable sky (the
#: cable wrap and the elevation limits), coarse to fine (deg), their clear points tried
#: nearest the antenna first, at most :data:`SUN_GRID_TRIES` slews planned each (the 20
#: candidates failed while a 5-deg grid held 54 clear reachable points: review helper-142, F2)
SUN_GRID_STEPS_DEG = (10.0, 5.0, 2.5)
SUN_GRID_TRIES = 12
#: the most slews one move-off search plans (:func:`slew_path_plan`, about 25 ms each), over
#: all its stages and choices (the strict one, the relaxed one, the fallback: one budget, the
#: Sun sampled once; two searches planned up to 32, review helper-163, F3): the search runs
#: on the executor thread that serves ~/set_mode (an operator's STOP too) and the parameters
#: (review helper-152, F3)
SUN_ROUTE_TRIES = 16
#: the search's pre-filter samples the Sun this far apart (s; a multiple of the held-point
#: rule's 10 s, whose samples these are): a 1-day window on the 2.5-deg grid was 7595 points x
#: 8641 samples, 525 MB a temporary and 12 s (review helper-152, F3)
SUN_COARSE_STEP_S = 60.0
#: the most the Sun is off its nearer coarse sample at a rule sample between them (deg):
#: 30 s at 15 deg/h is 0.125; doubled for refraction near the horizon
SUN_COARSE_SLACK_DEG = 0.25
#: points x Sun samples of one separation chunk (8 MB of float64)
SUN_CHUNK_ELEMENTS = 1 << 20


def great_circle_offset(az_deg: float, el_deg: float, dist_deg: float,
                        bearing_deg: float) -> tuple[float, float]:
    """The direction ``dist_deg`` (great circle) from ``(az_deg, el_deg)`` along the bearing
    ``bearing_deg`` (0 up, 90 towards increasing azimuth), its azimuth on the branch of
    ``az_deg`` (the spherical "destination point"; the small-angle azimuth offset
    ``d / cos(el)``, floored, put the points beside one at el 88 1.4-3.9 deg from it, not
    10-40: review helper-142, F4)."""
    la, d, b = math.radians(el_deg), math.radians(dist_deg), math.radians(bearing_deg)
    sin_la2 = math.sin(la) * math.cos(d) + math.cos(la) * math.sin(d) * math.cos(b)
    la2 = math.asin(min(max(sin_la2, -1.0), 1.0))
    dlon = math.atan2(math.sin(b) * math.sin(d) * math.cos(la),
                      math.cos(d) - math.sin(la) * sin_la2)
    return az_deg + math.degrees(dlon), math.degrees(la2)


class SunWindow:
    """The Sun over ``track_window_s`` from ``epoch`` on the held-point rule's 10-s grid
    (:func:`held_point_sun_reason`), for one search: computed once, every
    :data:`SUN_COARSE_STEP_S` (the pre-filter), and at the rule's samples between only where a
    point may come closer than at those (review helper-152, F3: the full grid for every
    point was 29 s and 764 MB with a 1-day window). Separations are the rule's, less its
    half step (15 deg/h over 10 s), so a point is clear by the rule when at least the zone."""

    def __init__(self, v: dict, epoch):
        from antenna_pointing.core.targets import BodySource
        self._source = BodySource('sun', site_from(v), epoch)
        self.t = np.arange(0.0, v['track_window_s'] + 10.0, 10.0)
        k = int(round(SUN_COARSE_STEP_S / 10.0))
        self.ic = np.unique(np.append(np.arange(0, len(self.t), k), len(self.t) - 1))
        self.az = np.full(len(self.t), np.nan)        # (rad; NaN: not computed yet)
        self.el = np.full(len(self.t), np.nan)
        self._fill(self.ic)
        self.uc = erfa.s2c(self.az[self.ic], self.el[self.ic])      # (N, 3) unit vectors
        self.margin_deg = 0.5 * (15.0 / 3600.0) * 10.0

    def _fill(self, idx) -> None:
        idx = np.asarray(idx, dtype=int)
        idx = idx[np.isnan(self.az[idx])]
        if idx.size:
            saz, sel = self._source.position(self.t[idx])
            self.az[idx], self.el[idx] = np.radians(saz), np.radians(sel)

    def coarse_deg(self, az_deg, el_deg) -> np.ndarray:
        """The closest the Sun comes to each point at the coarse samples, less the rule's half
        step: at least the rule's value (those samples are the rule's), at most
        :data:`SUN_COARSE_SLACK_DEG` more. In chunks of :data:`SUN_CHUNK_ELEMENTS`."""
        p = np.atleast_2d(erfa.s2c(np.radians(np.atleast_1d(az_deg)),
                                   np.radians(np.atleast_1d(el_deg))))
        best = np.empty(len(p))
        n = max(1, SUN_CHUNK_ELEMENTS // len(self.uc))
        for i in range(0, len(p), n):
            best[i:i + n] = (p[i:i + n] @ self.uc.T).max(axis=1)
        return np.degrees(np.arccos(np.clip(best, -1.0, 1.0))) - self.margin_deg

    def min_sep_deg(self, az_deg, el_deg) -> np.ndarray:
        """The rule's value for each (of a few) points: the closest the Sun comes on the 10-s
        grid (erfa.seps, as the rule), less its half step; the rule samples between two coarse
        ones only where the Sun at one of them is within the slack of the point's closest."""
        az, el = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (az_deg, el_deg))
        ic, out = self.ic, np.empty(len(az))
        for i in range(len(az)):
            a, e = math.radians(az[i]), math.radians(el[i])
            sc = np.degrees(erfa.seps(self.az[ic], self.el[ic], a, e))
            lo = np.minimum(sc[:-1], sc[1:]) - SUN_COARSE_SLACK_DEG
            # (gaps with no rule sample inside them skipped: a 10-s track_window_s, its least,
            # has one, and .min() of nothing raised in every move-off: review helper-163, F2)
            idx = [np.arange(ic[j] + 1, ic[j + 1]) for j in np.flatnonzero(lo < sc.min())
                   if ic[j + 1] > ic[j] + 1]
            best = float(sc.min())
            if idx:
                idx = np.concatenate(idx)
                self._fill(idx)
                best = min(best, float(np.degrees(
                    erfa.seps(self.az[idx], self.el[idx], a, e)).min()))
            out[i] = best - self.margin_deg
        return out


def window_sun_separation_deg(v: dict, epoch, az_deg, el_deg) -> np.ndarray:
    """The closest the Sun comes to each held direction ``(az_deg, el_deg)`` (arrays) within
    ``track_window_s`` from ``epoch``, on the held-point rule's 10-s grid, less that rule's
    half step (:func:`held_point_sun_reason`; :class:`SunWindow`)."""
    return SunWindow(v, epoch).min_sep_deg(az_deg, el_deg)


@dataclasses.dataclass
class SunClearHold:
    """:func:`sun_clear_hold`'s choice: the point (az on its wrap branch), what commands it
    (a ``fixed`` profile or its ``slew_route``), whether it is clear of the Sun by the
    held-point rule (False: the fallback, the best reached on a path clear of the Sun) and the
    closest the Sun comes to it within the window (deg); ``stays``: the point is where the
    antenna can stop (no farther point had a clear path there); ``unreachable``: a point in
    reach is clear of the Sun, but no slew there is; ``relaxed_deg``: the slew there, from
    inside the zone, comes closer to the Sun than the antenna is, to this (deg; None: it does
    not); ``held_min_sep_deg``: the closest the Sun comes to the held point in the window
    (the same Sun samples: the node's fallback re-check compares with it); ``start_sep_deg``:
    the antenna's separation from the Sun now (the one ``relaxed_deg`` passes closer than)."""
    az_deg: float
    el_deg: float
    profile: object
    source: str
    clear: bool
    min_sep_deg: float
    stays: bool = False
    unreachable: bool = False
    relaxed_deg: float | None = None
    held_min_sep_deg: float = math.nan
    start_sep_deg: float = math.nan


def sun_clear_hold(v: dict, epoch, start: tuple[float, float], rate: tuple[float, float],
                   az_deg: float, el_deg: float) -> SunClearHold | None:
    """Where the antenna goes when the Sun comes to the point it holds: one search
    (:func:`_sun_clear_search`, its rules), the Sun sampled once, at most
    :data:`SUN_ROUTE_TRIES` slews planned. (Two searches, a strict then a relaxed one, each
    with its own Sun samples and budget, planned up to 32 slews and, from inside the zone,
    took the first slew above a floor of about 0, through the Sun's disk: review
    helper-163, F1 and F3.)"""
    return _sun_clear_search(v, epoch, start, rate, az_deg, el_deg)


def _sun_clear_search(v: dict, epoch, start: tuple[float, float], rate: tuple[float, float],
                      az_deg: float, el_deg: float) -> SunClearHold | None:
    """Where the antenna at ``start`` (moving at ``rate``) goes when the point it holds,
    ``(az_deg, el_deg)`` (az on its wrap branch), is one the Sun comes to. The candidates, in
    order, inside the limits:

    * the points :data:`SUN_HOLD_OFFSETS` zones off it (great circle, :func:`great_circle_offset`:
      above, below, either side), on the wrap branch nearest the antenna;
    * the stow position (held to the wrap and the elevation limits, as a STOW is);
    * the clear points of grids over the reachable sky, :data:`SUN_GRID_STEPS_DEG` coarse to
      fine, nearest the antenna (in slew time: the farther axis) first, at most
      :data:`SUN_GRID_TRIES` tried each.

    Each candidate clear by the rule of every held point (:func:`held_point_sun_reason`: no Sun
    within the zone for ``track_window_s``) gets one slew planned (:func:`slew_path_plan`),
    which says whether it is clear of the Sun and, from inside the zone, coming no closer than
    the antenna is (less 0.01 deg), else the route keeping farthest from the Sun of those
    coming no closer than the Sun comes to where the antenna can stop (its stopping point at
    ``rate``) in the window, and that route's closest approach. The choice:

    1. the first clear point whose slew comes no closer than the antenna is;
    2. none: of the clear points evaluated, the one whose slew keeps farthest from the Sun
       (never one closer than staying would bring the Sun). A clear point reached by a short
       pass keeping as far from the Sun as the candidates allow is taken over a long stay
       inside the zone (every exit 0.03 deg closer was refused and the dish stayed while the
       Sun came within 0.37 deg: review helper-157, F1; the first slew above that floor swept
       the Sun's disk, 0.17 deg, where one kept 5.73: review helper-163, F1; a fallback
       1870 s inside the zone was kept over a 12-s pass at 1.68 deg: review helper-163, F4).
       It is the best of the candidates evaluated within the budget, not a global optimum;
    3. none clear (review helper-142, F2: the STOW it fell back on, unchecked, was inside the
       zone for 3830 s): the best there is, of those, the held point and where the antenna can
       stop (whose path, the braking, is the antenna's anyway), farthest from the Sun over the
       window first: the first with a slew coming no closer than the antenna, else the first
       with a slew as in 2; at worst the stopping point, ``clear`` False.

    Never a path that is not checked: "the farthest, direct" swept the dish 3.61 deg from the
    Sun, 24 s inside a 10-deg zone, where staying was clear for 730 s (review helper-152, F1).
    The cost: the Sun sampled once (:class:`SunWindow`), at most :data:`SUN_ROUTE_TRIES` slews
    planned over all of it. None only with the zone off."""
    zone = v['sun_avoidance_deg']
    if not zone > 0.0:
        return None
    lim = limits_from(v)
    win = SunWindow(v, epoch)
    routes = {}                     # (az, el) rounded: (profile, source, relaxed) or None
    budget = [SUN_ROUTE_TRIES]
    # where the antenna can stop, and the closest the Sun comes to it in the window
    acc = (lim.az_accel_limit_deg_s2, lim.el_accel_limit_deg_s2)
    stay = (min(max(stopping_point_deg(start[0], rate[0], acc[0]), lim.az_min_deg),
                lim.az_max_deg),
            min(max(stopping_point_deg(start[1], rate[1], acc[1]), lim.el_min_deg),
                lim.el_max_deg))
    stay_sep = float(win.min_sep_deg(*stay)[0])
    start_sep = float(np.degrees(erfa.seps(win.az[0], win.el[0], math.radians(start[0]),
                                           math.radians(start[1]))))
    unreachable = [False]           # a clear point with no clear slew there

    def result(az, el, how, clear, sep, **kw):
        return SunClearHold(az, el, how[0], how[1], clear, sep, relaxed_deg=how[2],
                            held_min_sep_deg=float(win.min_sep_deg(az_deg, el_deg)[0]),
                            start_sep_deg=start_sep, **kw)

    def inside(az, el):
        return lim.az_min_deg <= az <= lim.az_max_deg and lim.el_min_deg <= el <= lim.el_max_deg

    def key_of(az, el):
        return (round(az, 6), round(el, 6))

    def route(az, el):              # (profile, source, relaxed approach), None: no slew
        key = key_of(az, el)
        if key not in routes:
            if budget[0] <= 0:
                return None
            budget[0] -= 1
            try:
                plan = slew_path_plan(v, epoch, start, (az, el), rate=rate, inside_ok=True,
                                      relaxed_floor_deg=stay_sep)
            except TrackRefused:
                routes[key] = None
            else:
                relaxed = plan.score if plan is not None and plan.fallback else None
                routes[key] = ((make_profile('fixed', az_deg=az, el_deg=el), 'fixed', relaxed)
                               if plan is None or plan.name == 'direct' else
                               (plan.route, 'slew_route', relaxed))
        return routes[key]

    tried = set()
    best = []                       # 2: the clear point whose relaxed slew keeps farthest

    def first_clear(cands):
        for az, el in cands:
            key = key_of(az, el)
            if key in tried or not inside(az, el):
                continue
            tried.add(key)
            if budget[0] <= 0:
                return None
            sep = float(win.min_sep_deg(az, el)[0])
            if sep < zone:
                continue
            how = route(az, el)
            if how is None:
                unreachable[0] = True
            elif how[2] is None:
                return result(az, el, how, True, sep)
            elif not best or how[2] > best[0][2][2]:
                best[:] = [(az, el, how, sep)]
        return None

    near = []
    for k in SUN_HOLD_OFFSETS:
        for bearing in (0.0, 180.0, 90.0, -90.0):
            a2, e2 = great_circle_offset(az_deg, el_deg, k * zone, bearing)
            near.append((wrap_branch_deg(a2, lim, start[0]), e2))
    stow_az = wrap_branch_deg(v['stow_az_deg'], lim, start[0])
    near.append((min(max(stow_az, lim.az_min_deg), lim.az_max_deg), stow_elevation(v)))
    found = first_clear(near)
    if found is not None:
        return found
    pool = [p for p in near if inside(*p)] + [(az_deg, el_deg)]
    pool_sep = [win.coarse_deg([p[0] for p in pool], [p[1] for p in pool])]
    for step in SUN_GRID_STEPS_DEG:
        # (the limits themselves on it: the corner farthest from the Sun is often the best)
        ga, ge = (np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / step)) + 1))
                  for lo, hi in ((lim.az_min_deg, lim.az_max_deg),
                                 (lim.el_min_deg, lim.el_max_deg)))
        gaz, gel = (x.ravel() for x in np.meshgrid(ga, ge))
        # (the coarse samples' value is at least the rule's: every point clear by the rule
        # passes; first_clear checks each on the rule's samples)
        sep = win.coarse_deg(gaz, gel)
        pool += list(zip(gaz, gel))
        pool_sep.append(sep)
        ok = np.flatnonzero(sep >= zone)
        cost = np.maximum(np.abs(gaz[ok] - start[0]), np.abs(gel[ok] - start[1]))
        order = ok[np.argsort(cost, kind='stable')][:SUN_GRID_TRIES]
        found = first_clear(zip(gaz[order], gel[order]))
        if found is not None:
            return found
    if best:                        # 2: no clear point on a slew coming no closer
        az, el, how, sep = best[0]
        return result(az, el, how, True, sep)
    # 3, nothing clear on a clear slew: down the pool, farthest from the Sun first, to where
    # the antenna can stop (its path the braking, the antenna's whatever it is commanded)
    pool.append(stay)
    pool_sep.append(win.coarse_deg(stay[0], stay[1]))
    sep = np.concatenate(pool_sep)
    fall = None                     # the first with a relaxed slew
    for i in np.argsort(-sep, kind='stable'):
        az, el = (float(x) for x in pool[i])
        if i == len(pool) - 1 or (key_of(az, el) not in routes and budget[0] <= 0):
            break
        how = route(az, el)
        if how is not None:
            s = float(win.min_sep_deg(az, el)[0])
            if how[2] is None:
                return result(az, el, how, s >= zone, s, unreachable=unreachable[0])
            if fall is None:
                fall = (az, el, how, s)
        elif sep[i] >= zone and float(win.min_sep_deg(az, el)[0]) >= zone:
            unreachable[0] = True
    if fall is not None:
        az, el, how, s = fall
        return result(az, el, how, s >= zone, s, unreachable=unreachable[0])
    return result(stay[0], stay[1],
                  (make_profile('fixed', az_deg=stay[0], el_deg=stay[1]), 'fixed', None),
                  stay_sep >= zone, stay_sep, stays=True, unreachable=unreachable[0])


def sun_move_off_text(off: SunClearHold, window_s: float) -> str:
    """What the node's ERROR says (after the held point's reason) of the move-off ``off``
    (:func:`sun_clear_hold`) with ``track_window_s`` ``window_s``."""
    relaxed = ('' if off.relaxed_deg is None else
               f' (passing {off.relaxed_deg:.2f} deg from the Sun, closer than the antenna is, '
               f'{off.start_sep_deg:.2f} deg: no slew to it came no closer)')
    if off.clear:
        return (f': SLEW off the Sun\'s path to az {off.az_deg:.2f} el {off.el_deg:.2f}'
                + relaxed)
    # (a clear point with no clear path to it is not "no point clear": review helper-152, F1)
    why = (': a point in reach is clear of the Sun, but no slew there is'
           if off.unreachable else ': no point in reach is clear of the Sun')
    if off.stays:
        why += (f': held where the antenna can stop, az {off.az_deg:.2f} el {off.el_deg:.2f} '
                '(no slew farther from the Sun clear of it)')
    elif off.relaxed_deg is not None:
        # step 3's relaxed slew passes closer to the Sun than the antenna is, inside the zone:
        # it said "on a path clear of it" (review helper-173, F3)
        why += (f': SLEW to the farthest from it, az {off.az_deg:.2f} el {off.el_deg:.2f}, '
                f'on a path passing {off.relaxed_deg:.2f} deg from the Sun, closer than the '
                f'antenna is ({off.start_sep_deg:.2f} deg): no slew there came no closer')
    else:
        why += (f': SLEW to the farthest from it on a path clear of it, az {off.az_deg:.2f} '
                f'el {off.el_deg:.2f}')
    return why + (f' (the Sun within {max(off.min_sep_deg, 0.0):.2f} deg of it in the '
                  f'window; checked again every {min(0.5 * window_s, SUN_FALLBACK_RECHECK_S):g} s)')


def held_from_s(profile) -> float | None:
    """The profile time from which ``profile`` commands one point for good, held (a fixed
    point, a step after its step, a predicts table past its last row, a slew route at its
    end; through a :class:`~antenna_pointing.core.trajectory.Continued` or an acquisition
    route), or None if it moves on (a ramp, a sine, a real target's plan: its hold past the
    window is its refused re-plan's)."""
    if isinstance(profile, Continued):
        h = held_from_s(profile.profile)
        return None if h is None else max(h - profile.offset_s, 0.0)
    if isinstance(profile, AcquisitionRoute):
        h = held_from_s(profile.profile)
        return None if h is None else max(h, profile.acquisition_s)
    if isinstance(profile, SlewRoute):
        return profile.duration_s
    if isinstance(profile, Fixed):
        return 0.0
    if isinstance(profile, Step):
        return profile.t0_s
    if isinstance(profile, PredictsTable):
        return float(profile.t_end_s)
    return None


#: the parameters the Sun check of a held point depends on: a change re-checks it at once
#: (a zone raised during the node's own SLEW waited for the next half-window check, 1370 s
#: inside the raised zone: review helper-142, F3)
SUN_CHECK_KEYS = ('sun_avoidance_deg', 'track_window_s', 'site_lat_deg', 'site_lon_deg',
                  'site_height_m', 'pressure_hpa', 'temperature_c', 'relative_humidity',
                  'wavelength_um', 'dut1_s', 'polar_motion_x_arcsec', 'polar_motion_y_arcsec')
#: a held point the node left for the best there was, not clear of the Sun (the fallback of
#: :func:`sun_clear_hold`), is checked again this often (s; at most half a window)
SUN_FALLBACK_RECHECK_S = 60.0


@dataclasses.dataclass
class SunHoldLeft:
    """A hold the node left for the Sun: the Active that left it (``active``), what was held
    (``what``), why (``why``, for /diagnostics and the log) and where it went (``az_deg``,
    ``el_deg``; ``clear``: the point passes the held-point rule, False for the fallback).
    ``resume``: the profile whose TRACK ``sun_resume`` tries again (that of the target left,
    kept over the node's further move-offs; None: nothing to resume), next at ``resume_ns``
    (node time); ``refused``: why the last try was refused."""
    active: object
    what: str
    why: str
    az_deg: float
    el_deg: float
    clear: bool
    resume: str | None = None
    resume_ns: int = 0
    refused: str = ''


#: the TRACKs ``sun_resume`` takes again once the Sun has left their path: a real target and
#: a fixed one, whose TRACK later is the same target. Not a ``predicts`` table (its rows count
#: from its TRACK: tracked again, it starts over at row 0), a test profile, an operator's
#: SLEW point or the node's own STOPs (nothing the operator tracked)
SUN_RESUMABLE = TARGET_TYPES + ('fixed',)
#: /diagnostics says ``resumed the track after the Sun at ...`` this long after it (s)
SUN_RESUMED_SHOWN_S = 600.0


#: the direct acquisition's meeting point with a moving target: fixed-point iterations of
#: "the slew time to where the target is at the end of the slew", to this tolerance (s)
ACQUISITION_TOL_S = 0.5


def acquisition_meeting(profile, start: tuple[float, float], limits: TrackLimits,
                        t0_s: float = 0.0) -> tuple[float, float, float]:
    """Where a direct slew from ``start`` at profile time ``t0_s`` meets ``profile``: ``(az,
    el, t)`` with ``t - t0_s`` the rest-to-rest slew time onto the profile's position at ``t``
    (fixed-point iterations, :data:`ACQUISITION_TOL_S`)."""
    t_s = t0_s
    for _ in range(6):
        s = profile.sample(t_s)
        t_new = t0_s + slew_time_s(start[0], start[1], s.az_deg, s.el_deg, limits)
        done = abs(t_new - t_s) < ACQUISITION_TOL_S
        t_s = t_new
        if done:
            break
    s = profile.sample(t_s)
    return s.az_deg, s.el_deg, t_s


def acquisition_plan(v: dict, epoch, start: tuple[float, float] | None,
                     rate: tuple[float, float], profile):
    """The TRACK of ``profile`` (profile time 0 at ``epoch``) entered from the antenna at
    ``start`` (its encoder az on the wrap branch, el; deg) clear of the Sun: ``(profile,
    plan)``, with ``plan`` None when the zone is off, the encoder unknown, the antenna already
    on the target (within :data:`PATH_TOLERANCE_DEG`: a re-plan of the track it follows, whose
    own path the track's check covers), or the direct acquisition stays clear (the profile as
    it is: the position controller slews onto it); else ``(AcquisitionRoute, SlewPlan)``: the
    route onto the target's position at the route's end, then the profile. ``TrackRefused``
    when no route is clear.

    The direct acquisition is modelled as the direct slew onto where the target is when the
    slew ends (:func:`acquisition_meeting`). That is the path the controller takes onto a held
    point (a fixed target, the rise point a plan holds before the source rises) and, within the
    path tolerance, onto the slow celestial and GEO rates; onto a fast target already up (a LEO
    overhead) the controller chases it on another path, and the check is an estimate. A route
    ends at rest at the target's position at the route's end (planned again until its duration
    agrees within :data:`ACQUISITION_TOL_S`); what is left, from the route's end onto the target
    moved on, is checked as a slew too."""
    if start is None or not v['sun_avoidance_deg'] > 0.0:
        return profile, None
    lim = limits_from(v)
    az, el, _ = acquisition_meeting(profile, start, lim)
    if float(great_circle_deg(start[0], start[1], az, el)) < PATH_TOLERANCE_DEG:
        return profile, None
    plan = slew_path_plan(v, epoch, start, (az, el), rate)
    if plan is None:
        return profile, None
    for _ in range(4):
        end = profile.sample(plan.route.duration_s)
        again = slew_path_plan(v, epoch, start, (end.az_deg, end.el_deg), rate)
        if again is None:               # (clear onto the later point: keep the route found)
            break
        converged = abs(again.route.duration_s - plan.route.duration_s) < ACQUISITION_TOL_S
        plan = again
        if converged:
            break
    t_end = plan.route.duration_s
    last = plan.route.sample(t_end)
    az2, el2, _ = acquisition_meeting(profile, (last.az_deg, last.el_deg), lim, t_end)
    if float(great_circle_deg(last.az_deg, last.el_deg, az2, el2)) > 0.01:
        try:
            rest = slew_path_plan(v, epoch + dt.timedelta(seconds=t_end),
                                  (last.az_deg, last.el_deg), (az2, el2))
        except TrackRefused as exc:
            rest = exc
        if rest is not None:
            raise TrackRefused('the acquisition is routed around the Sun, but the target '
                               'moves on while the route is slewed, and the rest of the '
                               'slew onto it would cross the zone')
    return AcquisitionRoute(plan.route, profile, plan.name), plan


def tle_same_epoch(line1: str, cur: str) -> bool:
    """Whether the TLE line 1 ``line1`` is of the satellite and epoch of the line 1 ``cur``
    (an element set number changed, say): it makes a TLE with ``cur``'s line 2."""
    return (len(line1) >= 32 and len(cur) >= 32 and line1[2:7] == cur[2:7]
            and line1[18:32] == cur[18:32])


def tle_epoch_text(line1: str) -> str:
    """The epoch of the TLE line 1 ``line1`` as UTC text (``?`` if it has none)."""
    try:
        yy, day = int(line1[18:20]), float(line1[20:32])
    except (TypeError, ValueError):
        return '?'
    t = dt.datetime(1900 + yy + (100 if yy < 57 else 0), 1, 1) + dt.timedelta(days=day - 1.0)
    return f'{t:%Y-%m-%dT%H:%M:%S}Z'


def check_predicts_file(path: str) -> None:
    """ValueError with both reasons unless ``path`` is a predicts (test CSV) or a
    dsn_predicts file (:class:`~antenna_pointing.core.targets.PredictsSource`)."""
    try:
        make_profile('predicts', path=path)
        return
    except ValueError as exc:
        as_csv = str(exc)
    try:
        PredictsSource.from_file(path)
    except ValueError as exc:
        raise ValueError(f'neither a predicts CSV ({as_csv}) nor a dsn_predicts file '
                         f'({exc})') from None


def site_from(v: dict) -> Site:
    """The observing site and atmosphere of the node parameters ``v``."""
    return Site.from_params(v['site_lat_deg'], v['site_lon_deg'], v['site_height_m'],
                            v['pressure_hpa'], temperature_c=v['temperature_c'],
                            relative_humidity=v['relative_humidity'],
                            wavelength_um=v['wavelength_um'], dut1_s=v['dut1_s'],
                            xp_arcsec=v['polar_motion_x_arcsec'],
                            yp_arcsec=v['polar_motion_y_arcsec'])


def build_profile(v: dict, epoch: dt.datetime, current_az_deg: float | None,
                  start_state: dict | None = None, from_s: float = 0.0,
                  branch_ref_az_deg: float | None = None, table_origin_s: float = 0.0):
    """(profile, unavoidable error mdeg) for the parameter set `v` (ValueError with a reason).

    Test profiles start at profile time 0; a real target is planned over the window from `epoch`
    with the cable wrap chosen from `current_az_deg`, and from `start_state` (the command of
    the plan it replaces, :func:`~antenna_pointing.core.wrap.plan_track`) when given.
    A test profile or table that goes on from its own time ``from_s`` (``epoch`` its time 0)
    stays on the cable-wrap branch of its command ``branch_ref_az_deg`` (a wrap change flipped
    a sine 360 deg), and a table's Sun check covers its rows from ``from_s`` on (a conjunction
    20 minutes past stopped the track: review helper-105). A dsn_predicts table's rows timed
    in seconds count from ``table_origin_s`` after ``epoch`` (its first load: 0 or less)."""
    name = v['profile']
    lim = limits_from(v)
    if name in ('step', 'ramp', 'sine', 'acquire_track'):
        return build_test_profile(v, lim, from_s, branch_ref_az_deg), 0.0
    if name == 'fixed':       # the same direction on a branch of the cable wrap (az 360: 0)
        # the branch nearest the antenna (it slewed 350 deg for a target 10 deg away on the
        # other branch); one inside the limits, else refused (it was held at the limit,
        # silently: audit helper-102)
        az = wrap_branch_deg(v['az_deg'], lim, current_az_deg)
        if not lim.az_min_deg <= az <= lim.az_max_deg:
            raise OutsideLimits(f'fixed: azimuth {v["az_deg"]:g} deg has no branch inside the '
                                f'cable wrap [{lim.az_min_deg:g}, {lim.az_max_deg:g}] deg')
        if not lim.el_min_deg <= v['el_deg'] <= lim.el_max_deg:
            raise OutsideLimits(f'fixed: elevation {v["el_deg"]:g} deg outside the limits '
                                f'[{lim.el_min_deg:g}, {lim.el_max_deg:g}]')
        reason = held_point_sun_reason(v, epoch, az, v['el_deg'])
        if reason:
            raise ValueError(reason)
        return make_profile('fixed', az_deg=az, el_deg=v['el_deg']), 0.0
    if name == 'predicts':
        if not v['predicts_file']:
            raise ValueError('profile predicts needs predicts_file')
        table = make_profile('predicts', path=v['predicts_file'])
        # the rows still ahead (going on from from_s: from the row it is past; a table that
        # ended, its last row), which the wrap, elevation and Sun checks look at (rows already
        # flown refused a wrap that holds the rest, and a conjunction 20 min past stopped the
        # track: reviews helper-105, helper-108)
        t_rows = np.asarray(table.time_s)
        i0 = int(np.searchsorted(t_rows, from_s + 1e-9, side='right')) - 1
        keep = slice(max(i0, 0), None)      # (the row at or before from_s on)
        # on the cable-wrap branch that holds the whole (unwrapped) table, nearest the antenna
        # (a table at az 300 was commanded past the 270-deg wrap); refused if none does
        # (going on: the branch of the row it is at nearest its command, the rows ahead held;
        # row 0 against the antenna flipped a wide wrap's branch by 360 deg: review helper-105)
        az = (np.r_[table.sample(from_s).az_deg, np.asarray(table.az_deg)[keep]]
              if branch_ref_az_deg is not None else table.az_deg)
        try:
            w = choose_wrap(az, lim, current_az_deg if branch_ref_az_deg is None
                            else branch_ref_az_deg)
        except TrackRefused as exc:     # (a STOW's narrowed wrap is not refused for it)
            raise OutsideLimits(f'predicts table: {exc}') from None
        if w.offset_deg:
            table = table.shifted(w.offset_deg)     # (a branch beyond +-360 deg too)
        els = np.asarray(table.el_deg)[keep]
        if not np.any((els >= lim.el_min_deg) & (els <= lim.el_max_deg)):
            # (a table wholly below the limit was commanded held at it: audit helper-102)
            raise OutsideLimits(f'predicts table: no row {"ahead " if from_s else ""}inside '
                                f'the elevation limits [{lim.el_min_deg:g}, '
                                f'{lim.el_max_deg:g}] (its rows {els.min():g} to '
                                f'{els.max():g} deg)')
        if v['sun_avoidance_deg'] > 0.0:        # the table's rows, from the profile's start
            reason = sun_avoidance_reason(site_from(v), epoch, t_rows[keep],
                                          np.asarray(table.az_deg)[keep],
                                          np.asarray(table.el_deg)[keep],
                                          v['sun_avoidance_deg'])
            if not reason and from_s >= float(t_rows[-1]):
                # an ended table holds its last row (held to the elevation limits, as
                # commanded): that point from now on, as a fixed one (the Sun coming to it
                # was not checked: review helper-111; a table still running is checked on
                # its rows, its hold after the end not: a source 12-17 deg ahead of the Sun
                # on its daily path was refused for it, review helper-112)
                el_held = min(max(float(table.el_deg[-1]), lim.el_min_deg), lim.el_max_deg)
                reason = held_point_sun_reason(v, epoch + dt.timedelta(seconds=from_s),
                                               float(table.az_deg[-1]), el_held)
            if reason:
                raise ValueError(f'predicts table: {reason}')
        return table, 0.0
    site = site_from(v)
    if name == 'tle':
        src = make_source('tle', site, epoch, tle_line1=v['tle_line1'], tle_line2=v['tle_line2'],
                          max_tle_age_days=v['max_tle_age_days'])
    elif name == 'celestial':
        src = make_source('celestial', site, epoch, ra_deg=v['ra_deg'], dec_deg=v['dec_deg'],
                          pm_ra_cosdec_mas_yr=v['pm_ra_cosdec_mas_yr'],
                          pm_dec_mas_yr=v['pm_dec_mas_yr'])
    elif name == 'body':
        src = make_source('body', site, epoch, body=v['body'])
    elif name == 'dsn_predicts':
        if not v['predicts_file']:
            raise ValueError('profile dsn_predicts needs predicts_file')
        src = make_source('predicts', site, epoch, predicts_file=v['predicts_file'],
                          relative_origin_s=table_origin_s)
    else:
        raise ValueError(f'unknown profile {name!r}')
    zone = v['sun_avoidance_deg']
    avoid = ((lambda t, az, el: sun_avoidance_reason(site, epoch, t, az, el, zone))
             if zone > 0.0 else None)
    plan = plan_track(src, 0.0, v['track_window_s'], limits_from(v),
                      current_az_deg=current_az_deg, keyhole=v['keyhole_planning'],
                      avoid=avoid, start_state=start_state)
    # (a keyhole, a replaced plan's catch-up, a rise / set from / to rest: the commands leave
    # the target, by this much at most; on_target then checks the target too)
    return plan.profile, plan.max_error_mdeg if plan.profile.segments else 0.0


class TrajectoryPredictNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self._lock = threading.Lock()
        self._candidate = None
        self._track_request = False     # ~/set_mode TRACK is setting the profile
        #: the dsn_predicts table's time 0 (ns, its lock-step run, the predicts_file setting
        #: it was for) when its TRACK was last replaced (a STOP, SLEW, STOW, another profile),
        #: and the number of predicts_file settings: its time is kept until predicts_file is
        #: set again (audit helper-144 R5)
        self._table_origin = None
        self._predicts_sets = 0
        #: the TLE (line 1, line 2) profile tle was last planned with (None before; kept while
        #: another profile runs), and why the line that completed a pair with a waiting line was refused
        #: (''): a line set alone waits for the other (:meth:`_validate`, audit helper-144 R4)
        self._tle_pair = None
        self._tle_refused = ''
        self.enc_az = self.enc_el = None
        self.enc_rate = (0.0, 0.0)
        self.last_msg = None             # the last /pointing_command published
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        self.dt_s = 1.0 / v['publish_rate_hz']
        try:
            limits_from(v)
            t0_ns = self._now_ns()      # the plan's epoch and its start: one instant
            profile, err = build_profile(v, self._utc_of(t0_ns), None)
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self._acq_pending = False       # a TRACK's acquisition not yet checked (no encoder)
        if self._mode_of(v['profile']) == 'TRACK':
            profile = self._acquisition(v, t0_ns, profile)
        self.active = Active(profile, self._mode_of(v['profile']), v['profile'],
                             v['target_name'], t0_ns, err)
        self.published = 0
        self.clamped = 0                # samples clamped to the limits (_within_limits)
        #: the fastest command rate (deg/s, either axis) of TRACK/TEST since the last report
        self.peak_rate_deg_s = 0.0
        self.in_coverage = True
        self.last_error = ''
        self.guard = InputGuard(self)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        # publisher and timer on a companion node of their own executor thread (run_node): a
        # track plan in a parameter or service callback never delays a command
        self.servo_node = helper_node('_' + NODE_NAME + '_publisher')
        guard_sim_time(self.servo_node, self.params.values['lockstep'])
        self.pub = self.servo_node.create_publisher(PointingCommand, 'pointing_command', qos)
        self.pub_diag = self.servo_node.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.servo_node.create_subscription(EncoderState, 'encoder', self._on_encoder, qos)
        self.lockstep = v['lockstep']
        self.lock_now_ns = None
        self._run = 0                   # lock-step: plant restarts seen (Active.run)
        if self.lockstep:
            # one command per /encoder tick, stamped with it; the profile (and a real target's
            # plan) starts at the first tick's sim time
            use_sim_time(self, self.servo_node)
            self.gate = LockstepGate(())
            self.gate.on_restart = self._lockstep_restart
            self.active.t0_ns = None
            self._candidate = None      # the start-up check's copy: its time is not sim time
        else:
            servo_timer(self.servo_node, self.dt_s, self._tick, False)
        diagnostics_timer(self.servo_node, self._diagnostics)
        # a real target is planned over track_window_s: re-planned from now before the plan
        # ends (in this node's executor, off the publishing thread), so a source still up is
        # tracked on (the command froze at the window's end, silently)
        self._replan_refused_t0 = None      # (t0 of the plan, when its re-plan was refused)
        self._replan_refused_reason = ''    # (why, for /diagnostics)
        # the refused plan's held end point, checked for the Sun: (t0 of the plan, the next
        # check's time); and the SLEW that left it for the Sun, why (audit helper-134)
        self._hold_checked = None
        self._sun_hold_left = None
        self._replanning = False            # _replan_check's set: from the active command
        # sun_resume: the node's own TRACK of the target left for the Sun (_sun_resume_check),
        # how many were taken, and the last (its profile, node time)
        self._resuming = False
        self.sun_resumes = 0
        self._sun_resumed = None
        servo_timer(self, 1.0, self._replan_check, self.lockstep)
        self.create_service(LoadFile, '~/load_predicts', self._on_load_predicts)
        self.create_service(SetMode, '~/set_mode', self._on_set_mode)
        self.get_logger().info(f'profile {v["profile"]} at {v["publish_rate_hz"]:g} Hz')

    @staticmethod
    def _mode_of(profile: str) -> str:
        return 'TRACK' if profile in TARGET_TYPES or profile in ('predicts', 'fixed') else 'TEST'

    def _run_now(self):
        """The lock-step run a request timed now belongs to (:attr:`Active.run`): the number
        of plant restarts seen, None before the first tick (the time is not sim time then),
        ANY_RUN without lock-step. Read before the time (:meth:`_now_ns`): a restart in
        between makes the request the old run's, which is started at its tick."""
        if not getattr(self, 'lockstep', False):
            return ANY_RUN
        return None if getattr(self, 'lock_now_ns', None) is None else self._run

    def _now_ns(self) -> int:
        """Node time; in lock-step the sim time of the last tick."""
        if getattr(self, 'lock_now_ns', None) is not None:
            return self.lock_now_ns
        return self.get_clock().now().nanoseconds

    def _utc_now(self) -> dt.datetime:
        return self._utc_of(self._now_ns())

    @staticmethod
    def _utc_of(t_ns: int) -> dt.datetime:
        return dt.datetime(1970, 1, 1) + dt.timedelta(microseconds=t_ns / 1000.0)

    def _sun_zone_raised(self, zone: float, why: str) -> str | None:
        """The Sun zone raised so that the profile's target enters it: taken (a safety
        setting must not be refused for the target it guards against); a track under way stops
        and holds at the encoder (else the last command). The next TRACK of the target is
        refused. Refused only while tracking with no position to hold."""
        if self._mode_now() in ('TRACK', 'TEST'):
            # (at the encoder, not where it can stop (STOP): heading into the Sun, the point
            # where it can stop lies further in; the antenna drives back out to the encoder's)
            here = ((self.enc_az, self.enc_el) if self.enc_az is not None else
                    (self.last_msg.az_deg, self.last_msg.el_deg) if self.last_msg is not None
                    else None)
            if here is None:
                return why
            run = self._run_now()
            stop = Active(make_profile('fixed', az_deg=here[0], el_deg=here[1]),
                          'STOP', 'fixed', 'stop', self._now_ns(), run=run)
            # (the node's own hold: checked for the Sun as every held point is, from the next
            # check on; the Sun walked into it, 0.00 deg: review helper-142, F3)
            with self._lock:
                self._candidate = stop
            self.get_logger().warning(f'sun_avoidance_deg {zone:g}: the track stops ({why})')
        return None

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        """A change of the parameters (:meth:`_validate_profile`), with the TLE lines of
        profile tle taken one at a time: while it is the profile, a line set alone that
        differs from the tracked TLE's (:attr:`_tle_pair`) is checked on its own
        (:func:`check_tle_line`) and taken, and the track keeps the old TLE, waiting for the
        other line (WARN on /diagnostics); the line that makes both differ completes the pair,
        checked and planned as a TLE set in one request, refused with the reason if it is not
        one (a line of another satellite, a TLE too old: the first line waits on). A line 1 of
        the same satellite and epoch makes a TLE with the line 2 tracked: planned at once.
        Built with the other, old line, an updated TLE set one line at a time was planned as a
        pair that is neither (the new epoch with the old mean anomaly: 69 deg off for a one-day
        update) and commanded: el 58.7 -> 6.0; refused instead, ``ros2 param set`` (one value
        a request) and ``ros2 param load`` (one value at a time) could not update a tracked
        TLE at all (audit helper-144 R4)."""
        asked = changes
        lone = [i for i in (1, 2) if f'tle_line{i}' in changes]
        pair = self._tle_pair if candidate['profile'] == 'tle' else None
        planned, completes = candidate, None
        if pair is not None and len(lone) == 1:
            i = lone[0]
            line = changes[f'tle_line{i}']
            reason = check_tle_line(i, line)
            if reason:
                return f'tle_line{i}: {reason}'
            differ = [k for k in (1, 2)
                      if candidate[f'tle_line{k}'].strip() != pair[k - 1].strip()]
            if len(differ) == 2:            # (the other one waited: the pair is in)
                completes = i
            elif not (differ == [1] and tle_same_epoch(candidate['tle_line1'], pair[0])):
                # (the line waits: planned, and tracked, with the TLE tracked)
                planned = {**candidate, 'tle_line1': pair[0], 'tle_line2': pair[1]}
                changes = {k: x for k, x in changes.items() if k != f'tle_line{i}'}
                self._tle_refused = ''
        elif pair is not None and not lone:
            differ = [k for k in (1, 2)
                      if candidate[f'tle_line{k}'].strip() != pair[k - 1].strip()]
            if len(differ) == 1 and not (differ == [1] and tle_same_epoch(
                    candidate['tle_line1'], pair[0])):
                # (a line waits: a re-plan, a TRACK, another change, a return to profile tle
                # plans the TLE tracked; both lines new, set while another profile ran: the
                # new TLE)
                planned = {**candidate, 'tle_line1': pair[0], 'tle_line2': pair[1]}
        reason = self._validate_profile(planned, changes)
        if reason is not None:
            if completes is not None:
                # (the line that completes the pair is refused, the first one set waits on:
                # the old track runs, WARN naming why)
                j = 3 - completes
                self._tle_refused = (f'tle_line{completes} refused: with the tle_line{j} set '
                                     f'before it, {reason}')
                reason = f'{self._tle_refused}; {self._tle_waiting_text(j)}'
            return reason
        was = self._tle_pair
        # (kept over a switch to another profile: forgotten there, a line waiting was planned
        # with the old other line on the return to tle, the mixed pair again: review
        # helper-158, F2)
        self._tle_pair = ((planned['tle_line1'], planned['tle_line2'])
                          if candidate['profile'] == 'tle' else was)
        waiting = self._tle_waiting(candidate)
        if waiting is None:
            self._tle_refused = ''
            if completes is not None or (lone and was is not None and self._tle_pair != was):
                self.get_logger().info(f'tle: the new TLE (epoch '
                                       f'{tle_epoch_text(self._tle_pair[0])}) is tracked')
        elif lone:
            self.get_logger().warning(self._tle_waiting_text(waiting))
        self._sun_resume_ended(asked)
        return None

    def _tle_waiting(self, v: dict) -> int | None:
        """The TLE line (1, 2) of the parameters ``v`` set alone and waiting for the other
        while profile tle is tracked (:meth:`_validate`), or None."""
        pair = self._tle_pair
        if pair is None or v['profile'] != 'tle':
            return None
        differ = [k for k in (1, 2) if v[f'tle_line{k}'].strip() != pair[k - 1].strip()]
        return differ[0] if len(differ) == 1 else None

    def _tle_waiting_text(self, i: int) -> str:
        return (f'tle_line{i} set; waiting for a matching tle_line{3 - i} (the track keeps the '
                f'old TLE, epoch {tle_epoch_text(self._tle_pair[0])})')

    def _tle_planned(self, v: dict) -> dict:
        """The parameters ``v`` as a plan takes them: the TLE tracked while a line waits for
        the other (:meth:`_validate`)."""
        if self._tle_waiting(v) is None:
            return v
        return {**v, 'tle_line1': self._tle_pair[0], 'tle_line2': self._tle_pair[1]}

    def _validate_profile(self, candidate: dict, changes: dict) -> str | None:
        if 'target_name' in changes:    # the name of what is tracked: at once (it lagged one
            with self._lock:            # change behind, and alone it never reached the output)
                c = self._candidate
                if c is not None and c.mode in ('TRACK', 'TEST'):
                    c.target = changes['target_name']
                elif getattr(self, 'active', None) is not None and \
                        self.active.mode in ('TRACK', 'TEST'):
                    self.active.target = changes['target_name']
        old = getattr(getattr(self, 'params', None), 'values', {})
        if any(k in SUN_CHECK_KEYS and changes[k] != old.get(k) for k in changes):
            # a held point's Sun check is made again at the next _replan_check, within 1 s,
            # not at its half-window deadline (review helper-142, F3); only for a value that
            # changed (a weather feed setting pressure_hpa forced a search every second:
            # review helper-152, F3)
            self._hold_checked = None
        if not any(k in PROFILE_KEYS for k in changes):
            return None
        try:
            limits_from(candidate)
            if changes.get('predicts_file') and candidate['profile'] not in ('dsn_predicts',
                                                                              'predicts'):
                # a new file is checked at once, whichever profile is active (profile
                # predicts: by build_profile below, once: a 44-MB table was parsed twice),
                # as either profile's file: the profile that uses it comes later (a DSN file
                # read as the test CSV was refused, so dsn_predicts could not be selected one
                # parameter at a time: audit helper-134); it is checked for it then
                check_predicts_file(changes['predicts_file'])
            for i in (1, 2):        # a TLE line when it is set (the pair when planned)
                line = changes.get(f'tle_line{i}')
                if line and candidate['profile'] != 'tle':
                    reason = check_tle_line(i, line)
                    if reason:
                        raise ValueError(f'tle_line{i}: {reason}')
            # the epoch of the plan is the instant it starts from (t0_ns): taken after the
            # planning, t0 made the command lag the target by the planning time (0.2 s for a
            # keyhole plan: 155 mdeg on a LEO pass)
            run = self._run_now()
            t0_ns = self._now_ns()
            start = self._replan_start(candidate, t0_ns)
            cont = self._continued(candidate, changes, t0_ns)
            from_s, ref = 0.0, None
            if cont is not None and cont.source in TARGET_TYPES:
                start = start or self._command_state(cont, t0_ns)
            elif cont is not None:
                # it goes on from where it is (its own time from_s), re-based to start now;
                # on the cable-wrap branch it runs on (the command's)
                from_s = (t0_ns - cont.t0_ns) * 1e-9 + getattr(cont.profile, 'offset_s', 0.0)
                ref = cont.profile.sample((t0_ns - cont.t0_ns) * 1e-9).az_deg
            going_on = {'from_s': from_s, 'branch_ref_az_deg': ref} if ref is not None else {}
            origin_ns = self._table_origin_ns(candidate, changes, t0_ns)
            if origin_ns != t0_ns:          # (a dsn_predicts table going on)
                going_on['table_origin_s'] = (origin_ns - t0_ns) * 1e-9
            profile, err = build_profile(candidate, self._utc_of(t0_ns - int(from_s * 1e9)),
                                         self.enc_az, start, **going_on)
            if from_s:
                profile = Continued(profile, from_s)
        except (ValueError, OSError) as exc:
            if isinstance(exc, OutsideLimits) and not (
                    self._track_request or self._mode_now() in ('TRACK', 'TEST')):
                if 'predicts_file' in changes:      # (taken: a new load)
                    self._predicts_sets += 1
                return None                 # (not commanded now: a TRACK of it is refused)
            self.last_error = str(exc)
            if set(changes) == {'sun_avoidance_deg'} and 'of the Sun' in str(exc):
                return self._sun_zone_raised(changes['sun_avoidance_deg'], str(exc))
            return str(exc)
        # a source parameter (the profile too) changes what is commanded only while a source
        # is commanded (TRACK/TEST); in STOP/SLEW/STOW it is checked and kept for the next
        # ~/set_mode TRACK. The mode is the one requested last (a STOW accepted in this tick
        # is still pending): a parameter set right after a STOW silently cancelled it, and a
        # profile change took the antenna out of STOW with the request's other values unused
        if self._track_request or self._mode_now() in ('TRACK', 'TEST'):
            if self._mode_of(candidate['profile']) == 'TRACK':
                # the slew onto it from the antenna, clear of the Sun (acquisition_plan)
                try:
                    profile = self._acquisition(candidate, t0_ns, profile)
                except TrackRefused as exc:
                    self.last_error = f'acquisition: {exc}'
                    if set(changes) == {'sun_avoidance_deg'}:   # taken: the track stops
                        return self._sun_zone_raised(changes['sun_avoidance_deg'],
                                                     self.last_error)
                    return self.last_error
            with self._lock:
                self._candidate = Active(profile, self._mode_of(candidate['profile']),
                                         candidate['profile'], candidate['target_name'],
                                         t0_ns, err, run=run)
                self._candidate.origin_ns = origin_ns
                self._candidate.predicts_set = self._predicts_sets + ('predicts_file' in changes)
        if 'predicts_file' in changes:      # (a new load: the table's time is now)
            self._predicts_sets += 1
        return None

    def _table_origin_ns(self, v: dict, changes: dict, now_ns: int) -> int:
        """The time 0 (ns) of the dsn_predicts table ``v`` plans: that of the table
        commanded (pending or active: a TRACK of it in this lock-step run), else that of its
        last TRACK (kept over a STOP, SLEW, STOW or another profile:
        :meth:`_keep_table_origin`), until ``predicts_file`` is set again (the same path
        too); else ``now_ns`` (loaded now). Its re-plans and the changes that go on with it
        kept restarting a table timed in seconds at row 0 (audit helper-134), and so did a
        STOP then TRACK, while profile:=dsn_predicts again kept its time (audit helper-144
        R5)."""
        if v['profile'] != 'dsn_predicts' or 'predicts_file' in changes:
            return now_ns
        with self._lock:
            pending = self._candidate
        run = self._run_now()
        for a in (pending, getattr(self, 'active', None)):     # (a STOP pending: the active)
            if (a is not None and a.mode == 'TRACK' and a.source == 'dsn_predicts'
                    and a.table_origin_ns is not None and a.run in (ANY_RUN, run)
                    and a.predicts_set in (None, self._predicts_sets)):
                return a.table_origin_ns
        kept = self._table_origin
        if kept is not None and kept[1] in (ANY_RUN, run) and kept[2] == self._predicts_sets:
            return kept[0]
        return now_ns

    def _keep_table_origin(self, a: Active | None) -> None:
        """Keep the time 0 of the dsn_predicts table ``a`` commands as it is replaced (a
        TRACK of it, timed), for a later TRACK of it (:meth:`_table_origin_ns`)."""
        if (a is not None and a.mode == 'TRACK' and a.source == 'dsn_predicts'
                and a.t0_ns is not None and a.table_origin_ns is not None):
            self._table_origin = (a.table_origin_ns, a.run, self._predicts_sets
                                  if a.predicts_set is None else a.predicts_set)

    def _replan_start(self, v: dict, t0_ns: int) -> dict | None:
        """The active command at ``t0_ns`` as a plan's start state, while ``_replan_check``
        re-plans the target it tracks (None otherwise): the new plan starts from it, not from
        the target, which a keyhole plan lags by up to tens of degrees (a 50-deg command step
        at a LEO pass's re-plan, audit helper-70)."""
        a = getattr(self, 'active', None)           # (None, unset: the start-up check)
        if (not getattr(self, '_replanning', False) or a is None or a.mode != 'TRACK'
                or a.t0_ns is None or a.source != v['profile']):
            return None
        return self._command_state(a, t0_ns)

    @staticmethod
    def _command_state(a: Active, t0_ns: int) -> dict | None:
        """The command of ``a`` at ``t0_ns`` as a plan's start state (None while it holds a
        rise or set point: no track to join)."""
        s = a.profile.sample((t0_ns - a.t0_ns) * 1e-9)
        if s.out_of_coverage:
            return None
        return {'az': (s.az_deg, s.az_rate_deg_s), 'el': (s.el_deg, s.el_rate_deg_s)}

    def _continued(self, v: dict, changes: dict, now_ns: int) -> Active | None:
        """The running (or accepted, pending) profile that a change of ``changes`` goes on
        with (:data:`OWN_KEYS`), else None: the same source in TRACK or TEST, timed in this
        lock-step run, none of its own keys nor ``profile`` in the change, not the node's own
        re-plan, and, a real target, not on its acquisition route at ``now_ns`` (planned again
        from the encoder then, as before: a plan from the route's command crossed the Sun,
        review helper-105). A table on its route goes on, its route planned again (its rows
        are timed from its start: restarted, it ran late for good, review helper-108)."""
        own = OWN_KEYS.get(v['profile'])
        if own is None or 'profile' in changes or any(k in changes for k in own) \
                or getattr(self, '_replanning', False):
            return None
        with self._lock:
            a = self._candidate
        if a is None:
            a = getattr(self, 'active', None)
        if (a is None or a.mode not in ('TRACK', 'TEST') or a.source != v['profile']
                or a.t0_ns is None or a.run not in (ANY_RUN, self._run_now())):
            return None
        if (a.source in TARGET_TYPES     # (a table on its route goes on: its rows are timed)
                and (now_ns - a.t0_ns) * 1e-9 < getattr(a.profile, 'acquisition_s', 0.0)):
            return None
        return a

    def _acquisition(self, v: dict, t0_ns: int, profile):
        """``profile`` entered from the encoder clear of the Sun (:func:`acquisition_plan`):
        itself, or an AcquisitionRoute onto it (TrackRefused if no route is clear). With no
        encoder yet (the node's start) the check is pending: nothing is published until the
        first /encoder sample, when the TRACK is planned again from it (_tick)."""
        self._acq_pending = False
        if self.enc_az is None:
            if v['sun_avoidance_deg'] > 0.0:
                self._acq_pending = True
                self.get_logger().warning('TRACK: no /encoder yet: the slew onto the target is '
                                          'checked for the Sun at the first encoder sample, '
                                          'no command until then')
            return profile
        out, plan = acquisition_plan(v, self._utc_of(t0_ns), (self.enc_az, self.enc_el),
                                     self.enc_rate, profile)
        if plan is not None:
            self.get_logger().info(f'TRACK acquisition routed around the Sun, {plan.name} '
                                   f'({plan.route.duration_s:.0f} s; direct: '
                                   f'{plan.refused.get("direct")})')
        return out

    def _replan_check(self) -> None:
        a, v = self.active, self.params.values
        if a.t0_ns is None or self._candidate is not None:
            return
        if self._held_point_sun_check(a, v):
            return                      # (left for a point clear of the Sun)
        if self._sun_resume_check(a, v):
            return                      # (the TRACK of the target left for the Sun, again)
        if a.mode != 'TRACK' or a.source not in TARGET_TYPES:
            return
        window = v['track_window_s']
        if (self._replan_refused_t0 is not None and self._replan_refused_t0[0] == a.t0_ns
                and (self._now_ns() - self._replan_refused_t0[1]) * 1e-9
                < max(60.0, 0.25 * window)):
            return                      # refused: tried again a quarter window later
        elapsed = (self._now_ns() - a.t0_ns) * 1e-9
        if elapsed < getattr(a.profile, 'acquisition_s', 0.0):
            return                      # on the acquisition route (a short window)
        los = getattr(a.profile, 't_los_s', None)
        # the source set (or left the elevation limits) inside the window: planned again at
        # once, for its next pass in a window from now (the antenna waits at its rise point),
        # instead of holding the set point until the window's end. The set point is the last
        # visible sample of the plan's grid: the true set is up to a grid step later.
        step = getattr(a.profile, 'grid_step_s', 0.0)
        gone = (los is not None and los < window - step - 1.0
                and elapsed > los + step + LOS_REPLAN_S)
        if elapsed < window - min(REPLAN_MARGIN_S, 0.25 * window) and not gone:
            return
        self._replanning = not gone     # (a set source's next pass starts at its rise)
        try:
            result = self.set_parameters([Parameter('profile', value=a.source)])[0]
        finally:
            self._replanning = False
        if result.successful:
            self.get_logger().info(f'{a.source} {a.target}: '
                                   + ('set; planned for its next pass' if gone else 're-planned')
                                   + f' in the next {window:g} s')
        else:                       # (set, or gone: the command holds, out of coverage)
            self._replan_refused_t0 = (a.t0_ns, self._now_ns())
            self._replan_refused_reason = result.reason
            self.get_logger().warning(f'{a.source} {a.target}: no new plan ({result.reason})')
            self._held_point_sun_check(a, v)

    def _sun_resume_check(self, a: Active, v: dict) -> bool:
        """``sun_resume``: while ``a`` is the node's hold off the Sun's path from the TRACK of
        a target (:data:`SUN_RESUMABLE`; :attr:`SunHoldLeft.resume`), with the zone on and the
        encoder known, that TRACK is asked again every ``sun_resume_check_s``, as an
        operator's (:meth:`_track`: the plan refused if the target comes within the zone
        within track_window_s, the slew onto it from the antenna checked, routed around the
        Sun or refused); taken if accepted (True), else the hold stays and the reason is kept
        for /diagnostics. An operator's command replaces ``a`` (STOP, SLEW, STOW, TRACK) or
        ends the resume (a change of the target: :meth:`_sun_resume_ended`)."""
        h = self._sun_hold_left
        now_ns = self._now_ns()
        if (not v['sun_resume'] or h is None or h.active is not a or h.resume is None
                or not v['sun_avoidance_deg'] > 0.0 or self.enc_az is None
                or now_ns < h.resume_ns):
            return False
        h.resume_ns = now_ns + int(v['sun_resume_check_s'] * 1e9)
        last_error = self.last_error
        # (the node's own try: not an operator's parameter refused, not rejected_parameters)
        # (not logged as a WARN "parameter change rejected" each try: review helper-194, 4)
        self._resuming, self.params.counting_rejections = True, False
        self.params.logging_refusals = False
        try:
            result = self._track(h.resume)
        finally:
            self._resuming, self.params.counting_rejections = False, True
            self.params.logging_refusals = True
        if not result.successful:
            h.refused = result.reason
            self.last_error = last_error        # (the move-off's: the try is not an error)
            self.get_logger().debug(f'sun_resume: TRACK {h.resume} refused ({result.reason})')
            return False
        self.sun_resumes += 1
        with self._lock:                # the TRACK taken: said while it is the one commanded
            self._sun_resumed = (self._candidate, now_ns)   # (review helper-194, 3)
        self.get_logger().info(f'sun_resume: {h.what}: the Sun has left its path, TRACK '
                               f'{h.resume} resumed at {self._utc_of(now_ns):%H:%M:%S}Z')
        return True

    def _sun_resume_ended(self, changes: dict) -> None:
        """An operator's change of the target a hold off the Sun's path would resume
        (``profile``, or the target's own keys, :data:`OWN_KEYS`): no resume of it (the TRACK
        later is of the parameters then, the operator's)."""
        h = getattr(self, '_sun_hold_left', None)
        if (h is None or h.resume is None or self._resuming or self._replanning
                or self._track_request):
            return
        if 'sun_resume_check_s' in changes:
            # a shorter period moves the next try (it stayed where the longer one had put
            # it, up to an hour: review helper-194, 2)
            h.resume_ns = min(h.resume_ns,
                              self._now_ns() + int(changes['sun_resume_check_s'] * 1e9))
        # a fixed target's own keys are its direction (not in OWN_KEYS, which says what a
        # profile goes on from: a fixed target has no time to go on from); a changed one was
        # resumed at the new point (review helper-194, 1)
        own = OWN_KEYS.get(h.resume, ('az_deg', 'el_deg') if h.resume == 'fixed' else ())
        if 'profile' in changes or any(k in changes for k in own):
            self.get_logger().info(f'sun_resume: {h.what}: the target changed, no resume')
            h.resume = None

    def _held_point_sun_check(self, a: Active, v: dict) -> bool:
        """:meth:`_held_point_sun_check_unguarded`, never raising: it runs on the executor
        thread that serves the parameters and ~/set_mode (an operator's STOP), and a fault
        in it (a 10-s track_window_s raised in every search) ended that thread while the
        command kept heading into the Sun (review helper-163, F2). On a fault: ERROR on
        /diagnostics and a STOP where the antenna can stop, checked again every
        :data:`SUN_FALLBACK_RECHECK_S`. True if it left the hold."""
        try:
            return self._held_point_sun_check_unguarded(a, v)
        except Exception as exc:            # noqa: BLE001 (any fault: STOP, keep serving)
            return self._sun_check_fault(a, exc)

    def _sun_check_fault(self, a: Active, exc: Exception) -> bool:
        """The STOP (where the antenna can stop; no encoder: the last command) after the
        held point's Sun check raised ``exc``; ERROR on /diagnostics while it holds."""
        if self.enc_az is not None:
            here = self._stop_point()
        elif self.last_msg is not None:
            here = (self.last_msg.az_deg, self.last_msg.el_deg)
        else:
            here = None
        what = f'{a.mode} {a.source} {a.target}'.rstrip() + ', held'
        why = (f'{what}: the Sun check of the held point failed ({type(exc).__name__}: '
               f'{exc})')
        if here is None:
            self.last_error = why + ': no position to STOP at'
            self.get_logger().error(self.last_error)
            return False
        why += (f': STOP where the antenna can stop, az {here[0]:.2f} el {here[1]:.2f} '
                f'(checked again every {SUN_FALLBACK_RECHECK_S:g} s)')
        run = self._run_now()
        new = Active(make_profile('fixed', az_deg=here[0], el_deg=here[1]),
                     'STOP', 'fixed', 'stop', self._now_ns(), run=run)
        with self._lock:
            if self._candidate is not None:     # (a request since: it stands)
                return False
            self._candidate = new
        # (the node's own hold: its check, and this STOP, not again at the next second)
        self._hold_checked = (new, self._now_ns() + int(SUN_FALLBACK_RECHECK_S * 1e9))
        self._sun_hold_left = SunHoldLeft(new, what, why, here[0], here[1], False)
        self.last_error = why
        self.get_logger().error(why)
        return True

    def _held_point_sun_check_unguarded(self, a: Active, v: dict) -> bool:
        """Every hold past a plan's or a profile's end, checked for the Sun by the rule of
        every held point (:func:`held_point_sun_reason`, over ``track_window_s``) from its hold
        on (from now once held), again every half window, so always at least half a window
        ahead; the checks start :data:`REPLAN_MARGIN_S` (at most a quarter window) before it:

        * a real target whose re-plan was refused (for any reason: nothing visible, the TLE
          too old, the Sun in the next window) holds its plan's end point past the window, in
          TRACK, for as long as the cause lasts: the plan's Sun check ended with the window,
          and the Sun walked into the held point (0.00 deg, 2590 s inside a 5-deg zone: audit
          helper-134, F1);
        * a profile that ends holding (:func:`held_from_s`): a predicts table past its last
          row (checked when it was built, not once it ran out: the same 2590 s, review
          helper-142, F1), a step after its step, a fixed TRACK, an operator's SLEW point (each
          checked for the window from its start, not past it);
        * the node's own holds, whatever their mode: the point this check left one for, the
          STOP of a raised Sun zone (the Sun walked into it, review helper-142, F3), the STOPs
          of a start-up acquisition, a sim-epoch plan or a start over that failed (review
          helper-152, F2).

        Not an operator's STOP or STOW (:attr:`Active.operator_hold`: never refused or moved;
        ERROR while inside). A change
        of :data:`SUN_CHECK_KEYS` checks again at the next call (``_validate``). If the Sun
        comes to the held point, the command leaves it at once (a table's or a plan's last
        minutes are lost, not the time to get away): a SLEW (target ``sun_avoidance``) to the
        nearest point clear of the Sun, reached on a path clear of it (:func:`sun_clear_hold`);
        none clear, to the one farthest from it, checked again every
        :data:`SUN_FALLBACK_RECHECK_S`. ERROR on /diagnostics with the reason until the antenna
        is at a clear point (then WARN). True if it left."""
        r, zone, window = self._replan_refused_t0, v['sun_avoidance_deg'], v['track_window_s']
        if not zone > 0.0:
            return False
        left = self._sun_hold_left
        own = left if left is not None and left.active is a else None
        now_ns = self._now_ns()
        elapsed = (now_ns - a.t0_ns) * 1e-9
        if a.mode == 'TRACK' and a.source in TARGET_TYPES:
            if r is None or r[0] != a.t0_ns:
                return False        # (re-planned before its end: its plan covers it)
            end_s = getattr(a.profile, 't_los_s', elapsed)
        elif a.operator_hold:
            return False            # (an operator's STOP, STOW)
        else:
            end_s = held_from_s(a.profile)
            if end_s is None:
                return False        # (it moves on: a ramp, a sine)
        if elapsed < end_s - min(REPLAN_MARGIN_S, 0.25 * window):
            return False
        h = self._hold_checked
        if h is not None and h[0] is a and now_ns < h[1]:
            return False
        period = 0.5 * window
        if own is not None and not own.clear:
            period = min(period, SUN_FALLBACK_RECHECK_S)
        self._hold_checked = (a, now_ns + int(period * 1e9))
        held = a.profile.sample(max(elapsed, end_s + 1e-3))
        lim = limits_from(v)
        az_held = min(max(held.az_deg, lim.az_min_deg), lim.az_max_deg)    # (as commanded)
        el_held = min(max(held.el_deg, lim.el_min_deg), lim.el_max_deg)
        from_ns = max(now_ns, a.t0_ns + int(end_s * 1e9))
        reason = held_point_sun_reason(v, self._utc_of(from_ns), az_held, el_held)
        if not reason:
            if own is not None:
                own.clear = True    # (a fallback the Sun has left)
            return False
        here = (self.enc_az, self.enc_el) if self.enc_az is not None else (az_held, el_held)
        rate = self.enc_rate if self.enc_az is not None else (0.0, 0.0)
        off = sun_clear_hold(v, self._utc_of(now_ns), here, rate, az_held, el_held)
        if own is not None and not off.clear:
            # a fallback still: moved only for a point the Sun keeps farther from (by 1 deg;
            # not hopping between grid points; the held point's value from the search's own
            # Sun samples, not a third sampling: review helper-163, F3)
            if off.min_sep_deg < off.held_min_sep_deg + 1.0:
                return False
        if own is not None:
            what = own.what
        elif a.mode == 'TRACK' and a.source in TARGET_TYPES:
            what = f'{a.source} {a.target}'.rstrip() + ', its re-plan refused'
        else:
            what = f'{a.mode} {a.source} {a.target}'.rstrip() + ', held'
        why = (f'{what}: the held point az {az_held:.2f} el {el_held:.2f}: {reason}'
               + sun_move_off_text(off, window))
        # timed from the search's end, not its start: taken at the next tick, a route was
        # entered as far along as the search took (review helper-152, F3)
        # (the run read before the time, as _run_now says: review helper-157, F2)
        run = self._run_now()
        new = Active(off.profile, 'SLEW', off.source, 'sun_avoidance', self._now_ns(),
                     run=run)
        with self._lock:
            if self._candidate is not None:     # (a request since: it stands)
                return False
            self._candidate = new
        if own is not None:
            resume = own.resume             # (a move-off of the node's own hold: kept)
        else:
            resume = a.source if a.mode == 'TRACK' and a.source in SUN_RESUMABLE else None
        self._sun_hold_left = SunHoldLeft(
            new, what, why, off.az_deg, off.el_deg, off.clear, resume,
            self._now_ns() + int(v['sun_resume_check_s'] * 1e9))
        self.last_error = why
        self.get_logger().error(why)
        return True

    def _track(self, target: str):
        """A TRACK of the profile ``target`` (~/set_mode's, :meth:`_sun_resume_check`'s):
        through the parameter, validated, planned from now, its acquisition from the antenna
        checked for the Sun, and the parameter set stays the truth of what is tracked; the
        SetParametersResult."""
        self._track_request = True      # builds the track even from STOP/STOW/SLEW
        try:
            return self.set_parameters([Parameter('profile', value=target)])[0]
        finally:
            self._track_request = False

    def _mode_now(self) -> str:
        """The mode last requested: a pending (accepted, not yet swapped in) one, else the
        active one."""
        with self._lock:
            c = self._candidate
        if c is not None:
            return c.mode
        active = getattr(self, 'active', None)      # (None: the start-up check)
        return active.mode if active is not None else 'TRACK'

    def _on_load_predicts(self, request, response):
        # atomically: one by one, a refused file would leave `profile predicts` accepted with
        # the file held before, and switch the antenna (out of STOW, say) to that older table
        result = self.set_parameters_atomically([Parameter('predicts_file', value=request.path),
                                                 Parameter('profile', value='predicts')])
        ok = result.successful
        response.success = ok
        response.message = ('loaded ' + request.path) if ok else result.reason
        if not ok:
            self.guard.refuse('/trajectory_predict/load_predicts', response.message)
        return response

    def _on_set_mode(self, request, response):
        mode = request.mode.strip().upper()
        v = self.params.values
        run = self._run_now()
        now_ns = self._now_ns()
        response.accepted, response.reason = True, ''
        try:
            limits = limits_from(v)
            if mode == 'STOP':
                if self.enc_az is None:
                    raise ValueError('STOP needs the encoder position (no /encoder yet)')
                new = Active(self._stop_profile(),
                             'STOP', 'fixed', 'stop', now_ns)
                new.operator_hold = True        # (never moved for the Sun)
            elif mode in ('SLEW', 'STOW'):
                az, el = ((request.az_deg, request.el_deg) if mode == 'SLEW'
                          else (v['stow_az_deg'], stow_elevation(v)))
                if not all_finite(az, el):
                    raise ValueError(f'{mode}: az/el must be finite (got {az}, {el})')
                if abs(az) > SANE_AZ_DEG:
                    raise ValueError(f'{mode}: azimuth {az:g} deg is not a position '
                                     f'(|az| <= {SANE_AZ_DEG:g})')
                if not limits.el_min_deg <= el <= limits.el_max_deg:   # (STOW too: el 95)
                    raise ValueError(f'{mode}: elevation {el:g} deg outside the limits '
                                     f'[{limits.el_min_deg:g}, {limits.el_max_deg:g}]')
                if mode == 'SLEW' and v['slew_wrap'] == 'as_given':
                    # the operator's own branch (unwinding the cable, say)
                    if not limits.az_min_deg <= az <= limits.az_max_deg:
                        raise ValueError(f'SLEW: azimuth {az:g} deg outside the cable wrap '
                                         f'[{limits.az_min_deg:g}, {limits.az_max_deg:g}] '
                                         '(slew_wrap as_given)')
                    az_wrap = az
                else:
                    # the branch nearest the antenna: its encoder, else the last command (the
                    # antenna follows it); never a guess (a 358-deg slew for a 2-deg one)
                    here = self.enc_az if self.enc_az is not None else (
                        self.last_msg.az_deg if self.last_msg is not None else None)
                if mode == 'STOW':
                    # never refused: on the branch nearest the antenna (nearest the stow
                    # azimuth itself if not known), held to the wrap when none holds it (with
                    # a [10, 350] wrap stow_az_deg 0 was refused: audit helper-102)
                    az_wrap = wrap_branch_deg(az, limits, here)
                    held = min(max(az_wrap, limits.az_min_deg), limits.az_max_deg)
                    if held != az_wrap:
                        self.get_logger().warning(
                            f'STOW: stow_az_deg {az:g} has no branch inside the cable wrap '
                            f'[{limits.az_min_deg:g}, {limits.az_max_deg:g}]: stowing at '
                            f'{held:g}')
                    az_wrap = held
                elif not (mode == 'SLEW' and v['slew_wrap'] == 'as_given'):
                    if here is None:
                        raise ValueError(f'{mode} needs the antenna azimuth to choose the '
                                         'cable-wrap branch (no /encoder and no command yet)')
                    w = choose_wrap([az % 360.0], limits, here)
                    az_wrap = (az % 360.0) + w.offset_deg
                profile, source = make_profile('fixed', az_deg=az_wrap, el_deg=el), 'fixed'
                if (mode == 'SLEW' and self.lockstep and self.lock_now_ns is None
                        and v['sun_avoidance_deg'] > 0.0):
                    # no sim time before the plant's first tick: the Sun was checked for the
                    # 1970 epoch of the unset /clock (review helper-83)
                    raise ValueError('SLEW: lock-step, before the first /encoder tick there is '
                                     'no sim time to check the Sun at; ask again once the '
                                     'plant runs')
                if mode == 'SLEW':      # the point is held: the Sun may come to it (a stow is
                    reason = held_point_sun_reason(v, self._utc_of(now_ns), az, el)  # never
                    if reason:                                                # refused)
                        raise ValueError(f'SLEW: {reason}')
                    if self.enc_az is not None:     # and the path there (module docstring)
                        try:
                            plan = slew_path_plan(v, self._utc_of(now_ns),
                                                  (self.enc_az, self.enc_el), (az_wrap, el),
                                                  rate=self.enc_rate)
                        except TrackRefused as exc:
                            raise ValueError(f'SLEW: {exc}') from None
                        if plan is not None:
                            profile, source = plan.route, 'slew_route'
                            self.get_logger().info(
                                f'SLEW routed around the Sun, {plan.name} '
                                f'({plan.route.duration_s:.0f} s; direct: '
                                f'{plan.refused.get("direct")})')
                    elif v['sun_avoidance_deg'] > 0.0:
                        self.get_logger().warning('SLEW: no /encoder yet, the path to the '
                                                  'point is not checked for the Sun')
                new = Active(profile, mode, source, request.target or mode.lower(), now_ns)
                # (an operator's STOW is never moved for the Sun; a SLEW point is checked)
                new.operator_hold = mode == 'STOW'
            elif mode == 'TRACK':
                target = request.target or v['profile']
                if target not in PROFILES:
                    raise ValueError(f'TRACK: unknown target type {target!r} '
                                     f'(valid: {", ".join(PROFILES)})')
                result = self._track(target)
                if not result.successful:
                    raise ValueError(result.reason)
                self.get_logger().info(f'mode TRACK: {target}')
                return response
            else:
                raise ValueError(f'unknown mode {request.mode!r} (valid: {", ".join(MODES)})')
        except (ValueError, OSError) as exc:       # TrackRefused is a ValueError
            response.accepted, response.reason = False, str(exc)
            self.last_error = str(exc)
            self.guard.refuse('/trajectory_predict/set_mode', str(exc))
            self.get_logger().warning(f'set_mode {mode} refused: {exc}')
            return response
        new.run = run
        with self._lock:
            self._candidate = new
        self.get_logger().info(f'mode {new.mode}: {new.source} {new.target}'.rstrip())
        return response

    # -- servo-rate output ------------------------------------------------------------------
    def _on_encoder(self, msg: EncoderState) -> None:
        reason = position_reject_reason(msg.az_deg, msg.el_deg)
        if reason:
            self.guard.drop('/encoder', reason)
            return
        if dropped_stale_sample(self, msg):
            return
        self.enc_az, self.enc_el = msg.az_deg, msg.el_deg
        rates = (msg.az_rate_deg_s, msg.el_rate_deg_s)
        self.enc_rate = rates if all(math.isfinite(r) and abs(r) < 100.0 for r in rates) \
            else (0.0, 0.0)
        if self.lockstep:
            t_ns = stamp_to_ns(msg.header.stamp)
            offer_encoder(self, msg, lambda: self._tick(msg.header.stamp),
                          repeat=lambda: self.pub.publish(self.last_msg))

    def _lockstep_restart(self, old_ns: int, new_ns: int) -> None:
        """The plant started over (LockstepGate): so does the command, as at the node's start:
        the profile of the parameters from the new tick 0 (a real target planned again for the
        new sim epoch from the encoder, at that tick). A SLEW, STOW or STOP active in the old
        run ends with it; one asked for while the plant starts over (timed in the old run) is
        started at the new tick (:class:`Active` ``run``). Before, the profile went on in the old run's time: from a time
        gone back the elapsed time was negative, or the plan was for another epoch."""
        self.get_logger().warning(f'lock-step time went from {old_ns * 1e-9:.3f} to '
                                  f'{new_ns * 1e-9:.3f} s (the plant started over): the '
                                  f'command starts over ({self.params.values["profile"]})')
        self._start_over(new_ns)

    def _start_over(self, new_ns: int) -> None:
        """The command of the parameters' profile from the lock-step tick ``new_ns`` on, as
        at the node's start (:meth:`_lockstep_restart`)."""
        v = self.params.values
        with self._lock:
            self._candidate = None
            self.lock_now_ns = new_ns       # (a request from now on is timed in the new run)
            self._run += 1
        self._replan_refused_t0 = self._hold_checked = None
        mode, profile, err = self._mode_of(v['profile']), self.active.profile, 0.0
        try:
            if v['profile'] not in TARGET_TYPES:    # (a target is planned at the tick)
                profile, err = build_profile(v, self._utc_of(new_ns), self.enc_az)
                if mode == 'TRACK':
                    profile = self._acquisition(v, new_ns, profile)
        except (ValueError, OSError) as exc:        # (a predicts file gone, the Sun)
            self.last_error = f'cannot start over: {exc}'
            self.get_logger().error(self.last_error + ': STOP')
            self.active = Active(self._stop_profile(),
                                 'STOP', 'fixed', 'stop', new_ns)
            return
        self.active = Active(profile, mode, v['profile'], v['target_name'], None, err)

    def _tick(self, stamp=None) -> None:
        self.params.take_pending()
        with self._lock:
            if self._candidate is not None:
                c, self._candidate = self._candidate, None
                if (stamp is not None and c.t0_ns is not None and c.run != ANY_RUN
                        and c.run != self._run):
                    # lock-step: timed in another run (requested while the plant started
                    # over, or before the first tick): it starts at this tick, as at the
                    # node's start (a real target planned for it); run at its own time, the
                    # profile jumped (59 deg after a restart 100 s later, review helper-79,
                    # M3). (By the run, not by the request's age: a keyhole re-plan takes
                    # more than a second of sim time at 4x real time, review helper-83.)
                    self.get_logger().warning(
                        f'{c.mode} {c.source}: timed in another lock-step run (before the '
                        'plant started over, or before its first tick): started at this tick')
                    c.t0_ns = c.origin_ns = None
                    inner = getattr(c.profile, 'profile', None)     # (a route's or a
                    if isinstance(c.profile, Continued) or isinstance(inner, Continued):
                        # went on in that run: from its start here, as a new request
                        c.profile = (c.profile if isinstance(c.profile, Continued)
                                     else inner).profile
                    if c.mode == 'TRACK' and c.source not in TARGET_TYPES:
                        # its acquisition was planned from that run's encoder: planned again
                        # from this one's (a table was commanded past the Sun: review
                        # helper-111); a real target is planned at this tick below
                        self._acq_pending = True
                self._keep_table_origin(self.active)
                self.active = c
                self.get_logger().info(f'{c.mode} {c.source} (re)started')
        a = self.active
        if stamp is None:
            now = self.get_clock().now()
            now_ns, stamp = now.nanoseconds, now.to_msg()
        else:                                   # lock-step: the encoder tick's sim time
            now_ns = stamp_to_ns(stamp)
            self.lock_now_ns = now_ns
            if a.t0_ns is None:
                a.t0_ns, a.run = now_ns, self._run     # (timed in this run from now on)
                # plan from the sim epoch: the parameters' target (a SLEW or STOW started at
                # this tick is not replaced by it)
                if a.source in TARGET_TYPES and a.source == self.params.values['profile']:
                    try:
                        a.profile, a.unavoidable_error_mdeg = build_profile(
                            self._tle_planned(self.params.values), self._utc_now(),
                            self.enc_az)
                        a.profile = self._acquisition(self.params.values, now_ns, a.profile)
                    except (ValueError, OSError) as exc:      # (a TLE file gone since)
                        # never the start-up plan, made for the wall clock's epoch: hold
                        self.last_error = f'cannot plan at the sim epoch: {exc}'
                        self.get_logger().error(self.last_error + ': STOP')
                        here = (self._stop_point() if self.enc_az is not None
                                else (self.params.values['stow_az_deg'],
                                      self.params.values['stow_el_deg']))
                        a = self.active = Active(make_profile('fixed', az_deg=here[0],
                                                              el_deg=here[1]),
                                                 'STOP', 'fixed', 'stop', now_ns)
        if self._acq_pending and a.mode == 'TRACK':
            if self.enc_az is None:
                return                  # no command before the acquisition is checked
            a = self._acquire_from_encoder(a, now_ns)
        s = a.profile.sample((now_ns - a.t0_ns) * 1e-9)
        s, clamped = self._within_limits(s)
        if a.mode in ('TRACK', 'TEST'):
            self.peak_rate_deg_s = max(self.peak_rate_deg_s, abs(s.az_rate_deg_s),
                                       abs(s.el_rate_deg_s))
        msg = PointingCommand()
        msg.header.stamp = stamp
        msg.header.frame_id = 'antenna'
        msg.mode, msg.source, msg.target = a.mode, a.source, a.target
        msg.az_deg, msg.el_deg = s.az_deg, s.el_deg
        msg.az_rate_deg_s, msg.el_rate_deg_s = s.az_rate_deg_s, s.el_rate_deg_s
        msg.az_accel_deg_s2, msg.el_accel_deg_s2 = s.az_accel_deg_s2, s.el_accel_deg_s2
        msg.in_coverage = not s.out_of_coverage and not clamped
        self.in_coverage = msg.in_coverage
        msg.unavoidable_error_mdeg = a.unavoidable_error_mdeg
        if self.enc_az is not None:
            goal, left_s = s, 0.0
            elapsed_s = (now_ns - a.t0_ns) * 1e-9
            acq_s = getattr(a.profile, 'acquisition_s', 0.0)   # a TRACK's acquisition route
            if a.source == 'slew_route':        # on target: at the route's end, not on it
                goal = a.profile.sample(a.profile.duration_s)
                left_s = max(0.0, a.profile.duration_s - elapsed_s)
            elif 0.0 < acq_s and elapsed_s < acq_s:    # (a clock stepped back: no route)
                goal = a.profile.route.sample(acq_s)
                left_s = acq_s - elapsed_s
            err_mdeg = 1000.0 * float(great_circle_deg(goal.az_deg, goal.el_deg, self.enc_az,
                                                       self.enc_el))
            thr = self.params.values['on_target_threshold_mdeg']
            msg.on_target = err_mdeg < thr
            if msg.on_target and a.unavoidable_error_mdeg > thr:
                # a keyhole plan leaves the target: on the command is not on the target (it
                # read true 27 deg off a satellite)
                g = a.profile.target_sample((now_ns - a.t0_ns) * 1e-9)
                msg.on_target = 1000.0 * float(great_circle_deg(
                    g.az_deg, g.el_deg, self.enc_az, self.enc_el)) < thr
            msg.time_to_target_s = 0.0 if msg.on_target else left_s or slew_time_s(
                self.enc_az, self.enc_el, goal.az_deg, goal.el_deg,
                limits_from(self.params.values))
        self.pub.publish(msg)
        self.last_msg = msg
        self.published += 1

    def _acquire_from_encoder(self, a: Active, now_ns: int) -> Active:
        """The start-up TRACK planned again from now and the first encoder sample, its
        acquisition checked for the Sun; a STOP at the encoder if it cannot be."""
        v = self._tle_planned(self.params.values)
        try:
            profile, err = build_profile(v, self._utc_of(now_ns), self.enc_az)
            profile = self._acquisition(v, now_ns, profile)
            new = Active(profile, a.mode, a.source, a.target, now_ns, err)
        except (ValueError, OSError) as exc:
            self._acq_pending = False
            self.last_error = f'cannot plan the acquisition from the encoder: {exc}'
            self.get_logger().error(self.last_error + ': STOP')
            new = Active(self._stop_profile(),
                         'STOP', 'fixed', 'stop', now_ns)
        self.active = new
        return new

    def _stop_point(self) -> tuple[float, float]:
        """Where the antenna can stop (the encoder known): the encoder plus the braking
        distance at its rate, ``v |v| / 2a`` at ``accel_limit_deg_s2`` (the rate held to
        ``rate_limit_deg_s``), within the limits. A STOP at the encoder made a 0.8-deg/s slew
        run 0.89 deg past it and drive back (audit helper-102), as the controller's own hold
        did before it held its stopping point."""
        v = self.params.values
        lim, a, r = limits_from(v), v['accel_limit_deg_s2'], v['rate_limit_deg_s']
        az = stopping_point_deg(self.enc_az, min(max(self.enc_rate[0], -r), r), a)
        el = stopping_point_deg(self.enc_el, min(max(self.enc_rate[1], -r), r), a)
        return (min(max(az, lim.az_min_deg), lim.az_max_deg),
                min(max(el, lim.el_min_deg), lim.el_max_deg))

    def _stop_profile(self):
        """A STOP's profile: held at :meth:`_stop_point`."""
        az, el = self._stop_point()
        return make_profile('fixed', az_deg=az, el_deg=el)

    def _within_limits(self, s):
        """The sample clamped to the cable wrap and elevation limits (a test profile, a fixed
        position or a predicts table can ask for any position: a sine to el 140, a ramp without
        end, a step of 360 deg), its rates zeroed on a clamped axis; and whether it was."""
        lim = limits_from(self.params.values)
        az = min(max(s.az_deg, lim.az_min_deg), lim.az_max_deg)
        el = min(max(s.el_deg, lim.el_min_deg), lim.el_max_deg)
        if az == s.az_deg and el == s.el_deg:
            return s, False
        self.clamped += 1
        return dataclasses.replace(
            s, az_deg=az, el_deg=el,
            az_rate_deg_s=s.az_rate_deg_s if az == s.az_deg else 0.0,
            el_rate_deg_s=s.el_rate_deg_s if el == s.el_deg else 0.0,
            az_accel_deg_s2=s.az_accel_deg_s2 if az == s.az_deg else 0.0,
            el_accel_deg_s2=s.el_accel_deg_s2 if el == s.el_deg else 0.0), True

    def _diagnostics(self) -> None:
        a = self.active
        st = DiagnosticState(DiagnosticStatus.OK, f'{a.mode} {a.source} {a.target}'.rstrip(),
                             {'published': self.published, 'mode': a.mode,
                              'last_error': self.last_error, 'clamped_commands': self.clamped,
                              'in_coverage': self.in_coverage,
                              'unavoidable_error_mdeg': f'{a.unavoidable_error_mdeg:.1f}'})
        age = self._tle_age_days(a)
        if age is not None:
            st.values['tle_age_days'] = f'{age:.2f}'
            if abs(age) > TLE_AGE_WARN_DAYS:
                st.level = DiagnosticStatus.WARN
                st.message = (f'TLE {age:+.2f} days from its epoch (more than '
                              f'{TLE_AGE_WARN_DAYS:g}: ~0.1 deg per day on a LEO, get a fresh '
                              'one); ' + st.message)
        waiting = self._tle_waiting(self.params.values)
        if waiting is not None:
            # a TLE line set alone: the track keeps the old TLE until the other line makes a
            # TLE with it (audit helper-144 R4)
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.values['tle_waiting_for'] = f'tle_line{3 - waiting}'
            st.message = (self._tle_waiting_text(waiting)
                          + (f'; {self._tle_refused}' if self._tle_refused else '')
                          + '; ' + st.message)
        if a.mode in ('TRACK', 'TEST') and self.last_msg is not None and not self.in_coverage:
            # the command holds a set point: LOS, the end of track_window_s, a predicts table
            # before its first or after its last row, or a profile beyond the limits
            st.level = DiagnosticStatus.WARN
            st.message = (f'{a.mode} {a.source}: out of coverage (the target below the limits, '
                          'past the planned window or the table, or the profile beyond the '
                          'limits: the command holds at its limit); ' + st.message)
            r = self._replan_refused_t0
            if r is not None and r[0] == a.t0_ns:
                # (why it holds: a TLE past max_tle_age_days holds until a fresh one is set,
                # audit helper-134)
                st.message = f're-plan refused: {self._replan_refused_reason}; ' + st.message
        h = self._sun_hold_left
        if h is not None and h.active is a:
            # the hold left for the Sun (audit helper-134): ERROR while it moves, or holds a
            # point the Sun comes to (the fallback); WARN once the antenna is at a clear point
            # or the zone is off (it stayed ERROR for good: review helper-142, F5)
            there = (self.enc_az is not None and float(great_circle_deg(
                self.enc_az, self.enc_el, h.az_deg, h.el_deg)) < PATH_TOLERANCE_DEG)
            if not self.params.values['sun_avoidance_deg'] > 0.0 or (h.clear and there):
                st.level = max(st.level, DiagnosticStatus.WARN)
                # (not "moved off" before it is there, the zone turned off on the way:
                # review helper-152)
                done = ('moved off the Sun\'s path at' if there else
                        'moving off the Sun\'s path (sun_avoidance_deg 0: no longer checked) to')
                st.message = (f'{h.what}: {done} az {h.az_deg:.2f} el {h.el_deg:.2f} '
                              f'({self._sun_resume_text(h)}); ' + st.message)
            else:
                st.level = DiagnosticStatus.ERROR
                st.message = f'{h.why} ({self._sun_resume_text(h)}); ' + st.message
        r = self._sun_resumed
        # (the resumed TRACK itself: not an operator's TRACK of the same source after it, nor
        # a lock-step start-over's, whose time went back: review helper-194, 3)
        if (r is not None and r[0] is not None and a is r[0]
                and 0.0 <= (self._now_ns() - r[1]) * 1e-9 < SUN_RESUMED_SHOWN_S):
            st.message = ('resumed the track after the Sun at '
                          f'{self._utc_of(r[1]):%Y-%m-%dT%H:%M:%S}Z; ' + st.message)
        if self.params.values['sun_resume']:
            st.values['sun_resumes'] = self.sun_resumes
        v = self.params.values
        if stow_elevation(v) != v['stow_el_deg']:
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.message = (f'stow_el_deg {v["stow_el_deg"]:g} is outside the elevation limits '
                          f'[{v["el_min_deg"]:g}, {v["el_max_deg"]:g}]: a STOW goes to '
                          f'{stow_elevation(v):g} deg; ' + st.message)
        # a command faster than the drives (a test profile, a predicts table, a raw target
        # without keyhole planning) is taken by the position controller's limits, and the
        # servo error grows: said, not refused (audit helper-102)
        peak, self.peak_rate_deg_s = self.peak_rate_deg_s, 0.0
        st.values['peak_command_rate_deg_s'] = f'{peak:.4g}'
        if peak > v['rate_limit_deg_s'] * (1.0 + 1e-6):
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.message = (f'the command asks {peak:.3g} deg/s, beyond rate_limit_deg_s '
                          f'{v["rate_limit_deg_s"]:g} (the position controller\'s limits take '
                          'it: the servo error grows); ' + st.message)
        if self.last_error.startswith('cannot plan'):
            st.level = DiagnosticStatus.ERROR
            st.message = f'{self.last_error}; ' + st.message
        zone = self.params.values['sun_avoidance_deg']
        if zone > 0.0 and self.last_msg is not None:
            m = self.last_msg
            sep = float(sun_separation_deg(site_from(self.params.values), self._utc_now(),
                                           [0.0], [m.az_deg], [m.el_deg])[0])
            st.values['sun_separation_deg'] = f'{sep:.2f}'
            if sep < zone:              # (a stow, a test profile, or the Sun's own motion)
                st.level = DiagnosticStatus.ERROR
                st.message = (f'the command is {sep:.2f} deg from the Sun (sun_avoidance_deg '
                              f'{zone:g}); ' + st.message)
        publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)

    def _sun_resume_text(self, h: SunHoldLeft) -> str:
        """What follows the hold off the Sun's path ``h``, for /diagnostics: the operator's
        TRACK, or ``sun_resume``'s next try of it (:meth:`_sun_resume_check`)."""
        v = self.params.values
        if not v['sun_resume'] or h.resume is None or not v['sun_avoidance_deg'] > 0.0:
            return 'a TRACK is the operator\'s'
        text = (f'sun_resume: TRACK {h.resume} tried again at '
                f'{self._utc_of(max(h.resume_ns, self._now_ns())):%Y-%m-%dT%H:%M:%S}Z')
        return text + (f', refused last: {h.refused}' if h.refused else '')

    def _tle_age_days(self, a) -> float | None:
        """Age of the tracked TLE now (days after its epoch), None if no TLE is tracked."""
        src = getattr(a.profile, 'source', None)
        if a.mode != 'TRACK' or not hasattr(src, 'tle_age_days') or a.t0_ns is None:
            return None
        return src.tle_age_days((self._now_ns() - a.t0_ns) * 1e-9)

    def destroy_node(self):
        self.servo_node.destroy_node()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(TrajectoryPredictNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
