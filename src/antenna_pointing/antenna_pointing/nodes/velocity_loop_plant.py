"""velocity_loop_plant: the antenna velocity loop (Ch. 2), both axes, as a ROS 2 node.

Thin adapter over `core.plant.VelocityLoopPlant`: a timer at the servo rate advances the plant one
servo period (integrating at the internal rate, default 1 kHz) with the latest velocity command and
publishes the encoder. If velocity commands stop for longer than `command_timeout_s`, the drives
brake to zero rate (through the acceleration limiter) and the node says so on /diagnostics.

Topics
  sub /velocity_command   antenna_interfaces/VelocityCommand  deg/s
  sub /wind_disturbance   antenna_interfaces/WindDisturbance  drive torque N m (wind models 2 and
                          steady), velocity-loop input deg/s (model 3); zero when stale
  pub /encoder            antenna_interfaces/EncoderState     deg, deg/s, servo rate
  pub /joint_states       sensor_msgs/JointState              rad, rad/s (REP 103), servo rate
  pub /diagnostics        diagnostic_msgs/DiagnosticArray     1 Hz
"""
from __future__ import annotations

import math

from antenna_interfaces.msg import EncoderState, VelocityCommand, WindDisturbance
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState

from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
from antenna_pointing.nodes.common import (DiagnosticState, InputGuard, LatencyStats,
                                           ParameterBridge,
                                           ParamSpec, StartupError, all_finite,
                                           publish_diagnostics, run_node, stamp_to_s)

NODE_NAME = 'velocity_loop_plant'
#: A velocity command beyond this magnitude is not a command but garbage: dropped (deg/s).
MAX_ACCEPTED_RATE_DEG_S = 100.0

PARAMS = [
    ParamSpec('model', 'dsn34m', 'Velocity-loop model: dsn34m (34-m antenna, Ch. 2.2-2.4) or '
              'rigid (eq 2.1-2.3). A change re-initializes the plant at rest at its position.',
              choices=('dsn34m', 'rigid')),
    ParamSpec('servo_rate_hz', 50.0, 'Encoder publication rate (servo rate, dt = 0.02 s at 50 Hz).',
              min=1.0, max=1000.0, read_only=True),
    ParamSpec('internal_rate_hz', 1000.0, 'Integration rate of the velocity-loop model.',
              min=50.0, max=20000.0, read_only=True),
    ParamSpec('rate_limit_deg_s', 0.8, 'Drive rate limit (34-m: 0.8 deg/s).', min=0.0, max=20.0),
    ParamSpec('accel_limit_deg_s2', 0.4, 'Drive acceleration limit (34-m: 0.4 deg/s^2).',
              min=0.0, max=50.0),
    ParamSpec('limits_enabled', True, 'Apply the drive rate and acceleration limits (Fig. 3.7).'),
    ParamSpec('encoder_resolution_deg', 0.0, 'Encoder quantization step (0 = none).',
              min=0.0, max=1.0),
    ParamSpec('encoder_noise_deg', 0.0, 'Encoder noise, 1 sigma.', min=0.0, max=1.0),
    ParamSpec('seed', 0, 'Random seed of the encoder noise.', min=0, max=2**31 - 1),
    ParamSpec('rigid_inertia', 1.0, 'Rigid model: inertia J (eq 2.1), N m s^2/rad.',
              min=1e-6, max=1e9),
    ParamSpec('rigid_ko', 20.0, 'Rigid model: velocity-loop gain ko (eq 2.3), N m s.',
              min=1e-6, max=1e12),
    ParamSpec('initial_az_deg', 0.0, 'Azimuth at start (deg).', min=-360.0, max=360.0,
              read_only=True),
    ParamSpec('initial_el_deg', 45.0, 'Elevation at start (deg).', min=-5.0, max=95.0,
              read_only=True),
    ParamSpec('command_timeout_s', 0.2, 'Brake when no velocity command arrived for this long.',
              min=0.01, max=60.0),
    ParamSpec('wind_timeout_s', 1.0, 'Wind disturbance older than this is dropped (zero wind).',
              min=0.01, max=60.0),
]
#: Disturbances beyond these are garbage: dropped (N m, deg/s).
MAX_WIND_TORQUE_NM = 1e8
MAX_WIND_VELOCITY_DEG_S = 10.0
PLANT_KEYS = ('model', 'rate_limit_deg_s', 'accel_limit_deg_s2', 'limits_enabled',
              'encoder_resolution_deg', 'encoder_noise_deg', 'seed', 'rigid_inertia', 'rigid_ko')


def plant_config(values: dict) -> PlantConfig:
    return PlantConfig(internal_rate_hz=values['internal_rate_hz'],
                       **{k: values[k] for k in PLANT_KEYS})


class VelocityLoopPlantNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self.params = ParameterBridge(self, PARAMS, self._validate)
        v = self.params.values
        try:
            self.plant = VelocityLoopPlant(plant_config(v), az_deg=v['initial_az_deg'],
                                           el_deg=v['initial_el_deg'])
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.dt_s = 1.0 / v['servo_rate_hz']
        self.guard = InputGuard(self)
        self.cmd_az = 0.0
        self.cmd_el = 0.0
        self.last_cmd_time = None     # monotonic-ish node clock seconds of the last command
        self.braking = True           # no command yet: brakes on
        self.brake_events = 0
        self.tick = 0
        self.latency = LatencyStats()       # encoder published -> its velocity command here
        self.jitter = LatencyStats()        # |tick interval - dt|
        self.last_tick_ns = None
        self.last_enc_stamp_ns = None
        self.answered = True                # the last encoder sample got its command
        self.missed_ticks = 0               # encoder samples not answered before the next tick
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub_enc = self.create_publisher(EncoderState, 'encoder', qos)
        self.pub_js = self.create_publisher(JointState, 'joint_states', 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(VelocityCommand, 'velocity_command', self._on_command, qos)
        self.create_subscription(WindDisturbance, 'wind_disturbance', self._on_wind, qos)
        self.wind: dict | None = None
        self.wind_rx_s = -1e18
        self.timer = self.create_timer(self.dt_s, self._tick)
        self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(
            f'{v["model"]} plant at {v["servo_rate_hz"]:g} Hz servo / '
            f'{v["internal_rate_hz"]:g} Hz internal rate; braked until commands arrive')

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        plant_changes = {k: candidate[k] for k in PLANT_KEYS if k in changes}
        if not plant_changes or not hasattr(self, 'plant'):
            return None  # at start-up the plant constructor validates the whole config
        return self.plant.validate(plant_changes)

    def _apply_params(self) -> None:
        changes = self.params.take_pending()
        plant_changes = {k: v for k, v in changes.items() if k in PLANT_KEYS}
        if plant_changes:
            self.plant.set_params(**plant_changes)
            self.get_logger().info(f'applied {plant_changes}')

    # -- inputs -----------------------------------------------------------------------------
    def _on_command(self, msg: VelocityCommand) -> None:
        if not all_finite(msg.az_rate_deg_s, msg.el_rate_deg_s):
            self.guard.drop('/velocity_command', 'non-finite rate')
            return
        if max(abs(msg.az_rate_deg_s), abs(msg.el_rate_deg_s)) > MAX_ACCEPTED_RATE_DEG_S:
            self.guard.drop('/velocity_command',
                            f'rate beyond {MAX_ACCEPTED_RATE_DEG_S} deg/s')
            return
        self.cmd_az = msg.az_rate_deg_s
        self.cmd_el = msg.el_rate_deg_s
        self.last_cmd_time = self.get_clock().now().nanoseconds * 1e-9
        enc_stamp = stamp_to_s(msg.encoder_stamp)
        if enc_stamp > 0.0:
            # loop latency: encoder published -> velocity command received here
            self.latency.add(self.last_cmd_time - enc_stamp)
            enc_ns = msg.encoder_stamp.sec * 10**9 + msg.encoder_stamp.nanosec
            if enc_ns == self.last_enc_stamp_ns:
                self.answered = True

    def _on_wind(self, msg: WindDisturbance) -> None:
        torques = (msg.az_torque_nm, msg.el_torque_nm)
        vels = (msg.az_velocity_deg_s, msg.el_velocity_deg_s)
        if not all_finite(*torques, *vels):
            self.guard.drop('/wind_disturbance', 'non-finite value')
            return
        if max(map(abs, torques)) > MAX_WIND_TORQUE_NM or \
                max(map(abs, vels)) > MAX_WIND_VELOCITY_DEG_S:
            self.guard.drop('/wind_disturbance', 'disturbance out of range')
            return
        self.wind = {'az_torque_nm': msg.az_torque_nm, 'el_torque_nm': msg.el_torque_nm,
                     'az_velocity_deg_s': msg.az_velocity_deg_s,
                     'el_velocity_deg_s': msg.el_velocity_deg_s}
        self.wind_rx_s = self.get_clock().now().nanoseconds * 1e-9

    # -- servo tick -------------------------------------------------------------------------
    def _tick(self) -> None:
        self._apply_params()
        now = self.get_clock().now()
        now_s = now.nanoseconds * 1e-9
        timeout = self.params.values['command_timeout_s']
        stale = self.last_cmd_time is None or (now_s - self.last_cmd_time) > timeout
        if stale and not self.braking:
            self.brake_events += 1
            self.get_logger().warning(
                f'no velocity command for more than {timeout:g} s: braking to zero rate')
        elif not stale and self.braking:
            self.get_logger().info('velocity commands resumed: brakes released')
        self.braking = stale
        if self.last_tick_ns is not None:
            self.jitter.add(abs((now.nanoseconds - self.last_tick_ns) * 1e-9 - self.dt_s))
            if not self.answered and not stale:
                self.missed_ticks += 1
        self.last_tick_ns = now.nanoseconds
        wind = self.wind if now_s - self.wind_rx_s <= self.params.values['wind_timeout_s'] \
            else None
        s = self.plant.step(self.cmd_az, self.cmd_el, self.dt_s, brake=self.braking,
                            disturbance=wind)
        self.tick += 1
        msg = EncoderState()
        msg.header.stamp = now.to_msg()
        msg.header.frame_id = 'antenna'
        msg.tick = self.tick
        msg.az_deg, msg.el_deg = s.az_deg, s.el_deg
        msg.az_rate_deg_s, msg.el_rate_deg_s = s.az_rate_deg_s, s.el_rate_deg_s
        msg.beam_az_deg, msg.beam_el_deg = s.beam_az_deg, s.beam_el_deg
        msg.braking = self.braking
        msg.az_rate_limited, msg.el_rate_limited = s.az_rate_limited, s.el_rate_limited
        msg.az_accel_limited, msg.el_accel_limited = s.az_accel_limited, s.el_accel_limited
        self.pub_enc.publish(msg)
        self.last_enc_stamp_ns = now.nanoseconds
        self.answered = False
        js = JointState()
        js.header = msg.header
        js.name = ['azimuth', 'elevation']
        js.position = [math.radians(s.az_deg), math.radians(s.el_deg)]
        js.velocity = [math.radians(s.az_rate_deg_s), math.radians(s.el_rate_deg_s)]
        self.pub_js.publish(js)

    def _diagnostics(self) -> None:
        if self.braking:
            st = DiagnosticState(DiagnosticStatus.WARN, 'braking: no velocity command')
        else:
            st = DiagnosticState(DiagnosticStatus.OK, 'tracking velocity commands')
        st.values = {'braking': self.braking, 'brake_events': self.brake_events,
                     'ticks': self.tick, 'model': self.params.values['model']}
        st.values.update(self.latency.summary())
        st.values.update({k.replace('latency', 'tick_jitter'): v
                          for k, v in self.jitter.summary().items()})
        st.values['missed_ticks'] = self.missed_ticks
        publish_diagnostics(self, self.pub_diag, NODE_NAME, st, self.guard, self.params)


def main(args=None) -> int:
    return run_node(VelocityLoopPlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
