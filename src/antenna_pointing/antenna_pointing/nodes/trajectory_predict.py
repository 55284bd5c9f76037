"""trajectory_predict: the commanded az/el trajectory as a ROS 2 node.

Thin adapter over `core.trajectory`: a timer at the servo rate samples the active profile and
publishes position, rate and acceleration (the rates feed the controller's feedforward, Ch. 7.5).
Profiles: fixed, step, ramp, sine, acquire_track (Fig. 11.7), predicts (CSV: time_s, az_deg,
el_deg, cubic-spline interpolated). Changing `profile` or any of its parameters at runtime builds
the new profile (a bad predicts file is refused with its reason; the old profile stays) and restarts
profile time at zero.

Topics
  pub /pointing_command  antenna_interfaces/PointingCommand  deg, deg/s, deg/s^2, servo rate
  pub /diagnostics       diagnostic_msgs/DiagnosticArray     1 Hz
Services
  ~/load_predicts        antenna_interfaces/LoadFile   load a predicts CSV and switch to it
"""
from __future__ import annotations

from antenna_interfaces.msg import PointingCommand
from antenna_interfaces.srv import LoadFile
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core.trajectory import PROFILE_NAMES, make_profile
from antenna_pointing.nodes.common import (DiagnosticState, ParameterBridge, ParamSpec,
                                           StartupError, publish_diagnostics, run_node)

NODE_NAME = 'trajectory_predict'

PARAMS = [
    ParamSpec('profile', 'fixed', 'Command source: ' + ', '.join(PROFILE_NAMES) + '.',
              choices=tuple(PROFILE_NAMES)),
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
    ParamSpec('acquire_start_az_deg', 10.0, 'acquire_track: initial azimuth (Fig. 11.7: 10).',
              min=-360.0, max=360.0),
    ParamSpec('acquire_target_az_deg', 24.0, 'acquire_track: target azimuth at the start '
              '(Fig. 11.7: 24).', min=-360.0, max=360.0),
    ParamSpec('acquire_target_rate_deg_s', 0.005, 'acquire_track: target azimuth rate.',
              min=-20.0, max=20.0),
    ParamSpec('predicts_file', '', 'predicts: CSV file with columns time_s, az_deg, el_deg '
              '(time relative to the profile start).'),
]
PROFILE_KEYS = tuple(s.name for s in PARAMS if s.name not in ('publish_rate_hz',))


def build_profile(v: dict):
    """The core profile for the parameter set `v` (raises ValueError with a reason)."""
    name = v['profile']
    base = dict(az_base_deg=v['az_deg'], el_base_deg=v['el_deg'])
    if name == 'fixed':
        return make_profile('fixed', az_deg=v['az_deg'], el_deg=v['el_deg'])
    if name == 'step':
        return make_profile('step', t0_s=v['step_time_s'], az_amplitude_deg=v['step_az_deg'],
                            el_amplitude_deg=v['step_el_deg'], **base)
    if name == 'ramp':
        return make_profile('ramp', az_rate_deg_s=v['ramp_az_rate_deg_s'],
                            el_rate_deg_s=v['ramp_el_rate_deg_s'], **base)
    if name == 'sine':
        return make_profile('sine', az_amplitude_deg=v['sine_az_amplitude_deg'],
                            el_amplitude_deg=v['sine_el_amplitude_deg'],
                            period_s=v['sine_period_s'], **base)
    if name == 'acquire_track':
        return make_profile('acquire_track', az_start_deg=v['acquire_start_az_deg'],
                            az_target_deg=v['acquire_target_az_deg'],
                            az_target_rate_deg_s=v['acquire_target_rate_deg_s'],
                            el_start_deg=v['el_deg'], el_target_deg=v['el_deg'])
    if name == 'predicts':
        if not v['predicts_file']:
            raise ValueError('profile predicts needs predicts_file')
        return make_profile('predicts', path=v['predicts_file'])
    raise ValueError(f'unknown profile {name!r}')


class TrajectoryPredictNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self._candidate_profile = None
        self.params = ParameterBridge(self, PARAMS, self._validate)
        v = self.params.values
        try:
            self.profile = build_profile(v)
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.dt_s = 1.0 / v['publish_rate_hz']
        self.t0_ns = self.get_clock().now().nanoseconds
        self.published = 0
        self.last_error = ''
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub = self.create_publisher(PointingCommand, 'pointing_command', qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_service(LoadFile, '~/load_predicts', self._on_load_predicts)
        self.create_timer(self.dt_s, self._tick)
        self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(f'profile {v["profile"]} at {v["publish_rate_hz"]:g} Hz')

    def _validate(self, candidate: dict, changes: dict) -> str | None:
        if not any(k in PROFILE_KEYS for k in changes):
            return None
        try:
            if changes.get('predicts_file'):
                # a new file is checked at once, whichever profile is active
                make_profile('predicts', path=changes['predicts_file'])
            self._candidate_profile = build_profile(candidate)
        except (ValueError, OSError) as exc:
            self.last_error = str(exc)
            return str(exc)
        return None

    def _on_load_predicts(self, request, response):
        result = self.set_parameters([Parameter('predicts_file', value=request.path),
                                      Parameter('profile', value='predicts')])
        ok = all(r.successful for r in result)
        response.success = ok
        response.message = ('loaded ' + request.path) if ok else next(
            r.reason for r in result if not r.successful)
        return response

    def _tick(self) -> None:
        if self.params.take_pending() and self._candidate_profile is not None:
            self.profile = self._candidate_profile
            self._candidate_profile = None
            self.t0_ns = self.get_clock().now().nanoseconds
            self.get_logger().info(f'profile {self.params.values["profile"]} (re)started')
        now = self.get_clock().now()
        t_s = (now.nanoseconds - self.t0_ns) * 1e-9
        s = self.profile.sample(t_s)
        msg = PointingCommand()
        msg.header.stamp = now.to_msg()
        msg.header.frame_id = 'antenna'
        msg.mode = 'TRACK'
        msg.source = self.params.values['profile']
        msg.az_deg, msg.el_deg = s.az_deg, s.el_deg
        msg.az_rate_deg_s, msg.el_rate_deg_s = s.az_rate_deg_s, s.el_rate_deg_s
        msg.az_accel_deg_s2, msg.el_accel_deg_s2 = s.az_accel_deg_s2, s.el_accel_deg_s2
        msg.in_coverage = not s.out_of_coverage
        self.pub.publish(msg)
        self.published += 1

    def _diagnostics(self) -> None:
        st = DiagnosticState(DiagnosticStatus.OK, f'publishing {self.params.values["profile"]}',
                             {'published': self.published, 'last_error': self.last_error})
        publish_diagnostics(self, self.pub_diag, NODE_NAME, st, None, self.params)


def main(args=None) -> int:
    return run_node(TrajectoryPredictNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
