"""velocity_loop_plant: the antenna velocity loop (Ch. 2), both axes, as a ROS 2 node.

Thin adapter over `core.plant.VelocityLoopPlant`: a timer at the servo rate advances the plant one
servo period (integrating at the internal rate, default 1 kHz) with the latest velocity command and
publishes the encoder. If velocity commands stop for longer than `command_timeout_s`, the drives
brake to zero rate (through the acceleration limiter) and the node says so on /diagnostics.
Final limit switches (`final_limits_enabled`, `az_final_limit_*_deg`, `el_final_limit_*_deg`, 1 deg
past the controller's soft limits by default): an axis at or past one is braked against commands
further into it and driven out by commands out of it; /encoder `az_final_limit`/`el_final_limit`
(+1 upper, -1 lower) and an ERROR on /diagnostics say so.

Topics
  sub /velocity_command   antenna_interfaces/VelocityCommand  deg/s
  sub /wind_disturbance   antenna_interfaces/WindDisturbance  drive torque N m (wind models 2 and
                          steady), velocity-loop input deg/s (model 3; not taken without the
                          velocity loop: WARN), dish moment N m (model 1, at the dish); zero
                          when stale
  pub /encoder            antenna_interfaces/EncoderState     deg, deg/s, servo rate
  pub /inclinometers      antenna_interfaces/Inclinometers    mdeg, inclinometer_rate_hz (only
                          with track_enabled; lock-step: published by the servo tick, every
                          round(servo_rate_hz / inclinometer_rate_hz)-th, stamped with it)

Azimuth track (Ch. 13, `core.track.TrackModel`; parameters track_*, axis_tilt_*,
inclinometer_*): with track_enabled the uneven azimuth track tilts the alidade by X, Y, Z(az):
the azimuth encoder reads +Z (the twist is above the encoder, so the az servo removes it,
Fig. 13.11), the true RF beam (beam_az_deg/beam_el_deg) gets +Z in az, +X in el and -Y sin(EL)
in cross-elevation (eq 13.16-13.17); the four alidade inclinometers (Fig. 13.2, with the
azimuth-axis tilt and noise) are published on /inclinometers. Default off: unchanged behaviour.
  pub /drive_state        antenna_interfaces/DriveState       per-motor currents/torques, gear
                          torques, friction (only while an axis runs the nonlinear drive)

Nonlinear drive (Ch. 11.2-11.3, `core.drive`; parameters drive_axes, friction_*, backlash_*,
torque_bias_*, max_motor_torque_nm, dither_*): dry friction (eq 11.9-11.14), backlash (eq 11.21),
two-motor torque bias (Fig. 11.20) and a plant-side velocity dither (eq 11.15), all runtime-
tunable and validated by the core (e.g. a negative gap or alpha < 1 is refused with the reason).
  pub /joint_states       sensor_msgs/JointState              rad, rad/s (REP 103), servo rate
  pub /diagnostics        diagnostic_msgs/DiagnosticArray     1 Hz
  pub /clock              rosgraph_msgs/Clock                 lock-step only: the sim time

Lock-step simulation (`lockstep:=true`, Issue "run like a station"): no servo timer; the plant
publishes /clock and the encoder sample of tick k (stamped with the sim time t_k = epoch + k dt),
then waits until the velocity command answering that sample (its encoder_stamp = t_k) and, when
`lockstep_wait_for` names it, the wind disturbance stamped t_k have arrived, steps one servo
period and publishes tick k+1. Nothing moves between ticks, so a missing controller freezes the
simulation (the safe state); a stalled tick is re-sent every `lockstep_resend_s` of wall time for
nodes that join late, and the nodes ignore a tick they have already done.
"""
from __future__ import annotations

import math
import time

from antenna_interfaces.msg import EncoderState, Inclinometers, VelocityCommand, WindDisturbance
try:  # added with the Ch. 11 drive model; absent until antenna_interfaces is rebuilt
    from antenna_interfaces.msg import DriveState
except ImportError:  # pragma: no cover
    DriveState = None
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from antenna_pointing.core.drive import DEFAULT_MAX_MOTOR_TORQUE_NM, backlash_bias_rule
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant, nonlinear_axes
from antenna_pointing.core.track import TrackConfig, TrackModel
from antenna_pointing.nodes.common import LOCKSTEP_IDLE_WARN_S, stamp_reason
from antenna_pointing.nodes.common import diagnostics_timer, servo_timer, stream_timeout_reason
from antenna_pointing.nodes.common import (LOCKSTEP_PARAM, SCHEDULING_PARAMS, all_finite,
                                           DiagnosticState, InputGuard, LatencyStats,
                                           lockstep_wait_param, ParameterBridge, ParamSpec,
                                           parse_wait_for, publish_diagnostics, run_node,
                                           stamp_to_ns, stamp_to_s, StartupError, take_pending,
                                           ThreadScheduling, use_sim_time)

NODE_NAME = 'velocity_loop_plant'
#: A velocity command beyond this magnitude is not a command but garbage: dropped (deg/s).
MAX_ACCEPTED_RATE_DEG_S = 100.0

PARAMS = [
    ParamSpec('model', 'dsn34m', 'Velocity-loop model: dsn34m (34-m antenna, Ch. 2.2-2.4), '
              'rigid (eq 2.1-2.3) or lmt50m (LMT-like 50-m telescope, Ch. 8.5). A change '
              'starts the new model in steady motion at the present position and rate (under '
              'the wind it is in); without the velocity loop it starts at rest, so there it is '
              'changed at rest only (below 1 mdeg/s). position_controller '
              'commands only the model of its design_model (LOOP_MISMATCH otherwise: the plant '
              'brakes).',
              choices=('dsn34m', 'rigid', 'lmt50m')),
    ParamSpec('velocity_loop', True, 'Drive tachometer (rate) feedback on; false = single-loop '
              'control (Ch. 10): the position controller commands the drive directly, and the '
              'brake (command timeout, final limit switch) is a rate feedback on the drive '
              'command (rigid tau 0.5 s; 34-m 5 s: 2.5 deg to stop from 0.5 deg/s, so widen the '
              'final limits). With limits on, the drive command (a torque) is clipped at the '
              'torque of accel_limit_deg_s2 and an overspeed trip brakes an axis above 1.25 x '
              'rate_limit_deg_s (ERROR on /diagnostics). position_controller single_loop true. '
              'Changed at rest only (below 1 mdeg/s: the other loop takes another input).'),
    ParamSpec('az_elevation_dependent', False, 'dsn34m: the azimuth structure follows the '
              'elevation (Ch. 3.2.4; in this model the lowest closed velocity-loop AZ pole '
              'is 1.94 Hz at 15 deg EL, 1.75 Hz at 75 deg; re-discretized per 5 deg); '
              'false: the 45-deg model at every elevation. A '
              'model-based position controller designed at one elevation may not hold the '
              'others: position_controller az_schedule_step_deg.'),
    ParamSpec('velocity_controller', 'pi', 'Velocity-loop controller of the lmt50m model: pi '
              '(PI 300/300 AZ, 300/400 EL at 1 ms, Ch. 8.5.3: the PP and PL systems of '
              'Fig. 8.21) or lqg (the LQG velocity loop of Ch. 8.5.5: the LP and LL systems; '
              'position_controller design_model lmt50m_lqg). Other models have their PI loop '
              'only. A change starts the new loop in steady motion at the present position '
              'and rate.',
              choices=('pi', 'lqg')),
    ParamSpec('servo_rate_hz', 50.0, 'Encoder publication rate (servo rate, dt = 0.02 s at 50 Hz).',
              min=1.0, max=1000.0, read_only=True),
    ParamSpec('internal_rate_hz', 1000.0, 'Integration rate of the velocity-loop model.',
              min=50.0, max=20000.0, read_only=True),
    ParamSpec('rate_limit_deg_s', 0.8, 'Drive rate limit (34-m: 0.8 deg/s).', min=1e-6,
              max=20.0),
    ParamSpec('accel_limit_deg_s2', 0.4, 'Drive acceleration limit (34-m: 0.4 deg/s^2).',
              min=1e-6, max=50.0),
    ParamSpec('limits_enabled', True, 'Apply the drive rate and acceleration limits (Fig. 3.7).'),
    ParamSpec('final_limits_enabled', True, 'Final limit switches: with an axis at or past one, '
              'a command further into it is braked to zero rate, a command out of it passes '
              '(/encoder az_final_limit, el_final_limit; ERROR on /diagnostics).'),
    ParamSpec('az_final_limit_min_deg', -271.0, 'Azimuth lower final limit switch, deg (1 deg '
              'past the controller\'s -270 soft limit).', min=-720.0, max=720.0),
    ParamSpec('az_final_limit_max_deg', 271.0, 'Azimuth upper final limit switch, deg.',
              min=-720.0, max=720.0),
    ParamSpec('el_final_limit_min_deg', -1.0, 'Elevation lower final limit switch, deg.',
              min=-90.0, max=180.0),
    ParamSpec('el_final_limit_max_deg', 91.0, 'Elevation upper final limit switch, deg.',
              min=-90.0, max=180.0),
    ParamSpec('encoder_resolution_deg', 0.0, 'Encoder quantization step (0 = none).',
              min=0.0, max=1.0),
    ParamSpec('encoder_noise_deg', 0.0, 'Encoder noise, 1 sigma.', min=0.0, max=1.0),
    ParamSpec('seed', 0, 'Random seed of the encoder noise.', min=0, max=2**31 - 1),
    ParamSpec('rigid_inertia', 1.0, 'Rigid model: inertia J (eq 2.1), N m s^2/rad. Without '
              'the velocity loop changed at rest only (below 1 mdeg/s).',
              min=1e-6, max=1e9),
    ParamSpec('rigid_ko', 20.0, 'Rigid model: velocity-loop gain ko (eq 2.3), N m s; ko / J '
              'at most 1e6 rad/s. Without the velocity loop unused (taken, in force once the '
              'loop is on).',
              min=1e-6, max=1e12),
    ParamSpec('initial_az_deg', 0.0, 'Azimuth at start (deg).', min=-360.0, max=360.0,
              read_only=True),
    ParamSpec('initial_el_deg', 45.0, 'Elevation at start (deg).', min=-5.0, max=95.0,
              read_only=True),
    ParamSpec('command_timeout_s', 0.2, 'Brake when no velocity command arrived for this long.',
              min=0.01, max=60.0),
    # (default 2 s, above the wind's 1-s sample period at its 1-Hz minimum: the 1-s default
    # broke its own rule there, review-A, 4)
    ParamSpec('wind_timeout_s', 2.0, 'Wind disturbance older than this is dropped (zero wind). '
              'Must be at least two servo periods and exceed the wind\'s sample period '
              '(1 / wind_disturbance output_rate_hz, default 50 Hz: 0.02 s; 1 s at its 1-Hz '
              'minimum): a shorter one drops the wind between two of its samples.',
              min=0.01, max=60.0),
]
TRACK_PARAMS = [
    ParamSpec('track_enabled', False, 'Azimuth track unevenness (Ch. 13): alidade rotations '
              'X, Y, Z(az) enter the azimuth encoder (Z, quantized with it) and the true beam '
              '(X, -Y sin EL, Z); inclinometers published on /inclinometers. Set at runtime the '
              'effect fades in (cleared: out) over 5 s: an antenna does not jump. So does a '
              'new track or axis tilt (track_seed, track_unevenness_pp_mm, track_file, '
              'axis_tilt_*) set at runtime: the old geometry fades into the new one.'),
    ParamSpec('track_seed', 0, 'Seed of the generated track profile (and of the inclinometer '
              'noise).', min=0, max=2**31 - 1),
    ParamSpec('track_unevenness_pp_mm', 1.2, 'Peak-to-peak unevenness of the generated track '
              '(Fig. 13.4: 1.2 mm); tilt scaling 14.8 mdeg per 2.5 mm (shim, Ch. 13.2).',
              min=0.0, max=50.0),
    ParamSpec('axis_tilt_mdeg', 4.2, 'Azimuth-axis tilt amplitude a (Ch. 13.3: 4.2 mdeg); seen '
              'by the inclinometers (eq 13.1).', min=0.0, max=1000.0),
    ParamSpec('axis_tilt_phase_deg', 274.5, 'Azimuth-axis tilt phase phi (Ch. 13.3: 274.5 deg).',
              min=-360.0, max=720.0),
    ParamSpec('track_file', '', 'Track profile CSV (az_deg,height_mm); empty = generated from '
              'track_seed and track_unevenness_pp_mm. A bad file is refused with its reason.'),
    ParamSpec('inclinometer_noise_mdeg', 4.0, 'Inclinometer noise, 1 sigma per channel '
              '(Fig. 13.5: "extremely noisy").', min=0.0, max=1000.0),
    ParamSpec('inclinometer_rate_hz', 10.0, 'Inclinometer publication rate. Lock-step: '
              'published by the servo tick itself, after its sample and stamped with it, on '
              'every n-th tick, n = round(servo_rate_hz / inclinometer_rate_hz) and at least 1 '
              '(a ratio that is not whole is rounded: 15 Hz at 50 Hz is every 3rd tick, 16.7 '
              'Hz), so their stamps are exactly n ticks apart.', min=0.1, max=1000.0),
]
#: the track effect fades in (out) over this time when track_enabled is set (cleared), s
TRACK_FADE_S = 5.0

TRACK_KEYS = {'track_seed': 'track_seed', 'track_unevenness_pp_mm': 'track_unevenness_pp_mm',
              'axis_tilt_mdeg': 'axis_tilt_mdeg', 'axis_tilt_phase_deg': 'axis_tilt_phase_deg',
              'track_file': 'track_file', 'inclinometer_noise_mdeg': 'inclinometer_noise_mdeg'}


def track_config(values: dict) -> TrackConfig:
    """Core track configuration from the node parameters (noise seed = track_seed)."""
    return TrackConfig(noise_seed=values['track_seed'],
                       **{TRACK_KEYS[k]: values[k] for k in TRACK_KEYS})
#: Disturbances beyond these are garbage: dropped (N m, deg/s). The velocity bound is fixed, not
#: scaled with the wind's sample period (which the plant does not know: the wind node's
#: output_rate_hz): gust model 3 differentiates the gust torque (eq 5.40, std ~ v^2/sqrt(dt)),
#: so at 1000 Hz it passes the bound from about 60 m/s (25 % dropped at 100 m/s), at 50 Hz not
#: up to 100 m/s -- storm speeds far above a 34-m's operating wind; wind_disturbance's
#: gust_model and output_rate_hz say so (audit helper-185, 6)
MAX_WIND_TORQUE_NM = 1e8
MAX_WIND_VELOCITY_DEG_S = 10.0
DRIVE_PARAMS = [
    ParamSpec('drive_axes', 'az', 'Axes simulated by the nonlinear two-motor drive (Ch. 11.2-11.3, '
              'core.drive) when friction, backlash, torque bias or dither is enabled.',
              choices=('az', 'el', 'both')),
    ParamSpec('friction_enabled', False, 'Dry friction (eq 11.9-11.14), where '
              'friction_location says.'),
    ParamSpec('friction_location', 'drive_point', 'Where the dry friction acts: drive_point (one '
              'friction at the wheels/pinions, Fig. 11.14) or motors (in each gearbox on the '
              'motor shaft, Fig. 11.21d; same total axis friction in steady motion).',
              choices=('drive_point', 'motors')),
    ParamSpec('friction_mu', 0.0015, 'Friction coefficient mu of Tc = mu r F (eq 11.10; hard '
              'steel 0.0012-0.002).', min=0.0, max=1.0),
    ParamSpec('friction_radius_m', 9.0, 'Lever arm r of the friction forces about the axis, m '
              '(eq 11.10).', min=0.0, max=1000.0),
    ParamSpec('friction_normal_force_n', 3.95e6, 'Normal force F, N (eq 11.10); default gives '
              'Tc = 5.33e4 N m, the 34-m +-1 A per motor of Fig. 11.22.', min=0.0, max=1e10),
    ParamSpec('friction_alpha', 1.25, 'Stiction/Coulomb ratio, Ts = alpha Tc (eq 11.11; book '
              '1.2-1.3); stiction below the Coulomb torque (alpha < 1) is refused.',
              min=1.0, max=5.0),
    ParamSpec('friction_velocity_threshold_deg_s', 0.00067, 'Velocity threshold v_t of eq 11.9 '
              '(book: 0.67 mdeg/s).', min=1e-9, max=1.0),
    ParamSpec('backlash_enabled', False, 'Backlash dead zone at each gearbox (eq 11.21).'),
    ParamSpec('backlash_gap_deg', 0.003, 'Backlash gap b at the gearbox output, deg (eq 11.21); '
              'a negative gap is refused.', min=0.0, max=0.5),
    ParamSpec('torque_bias_pct', 0.0, 'Counter-torque of the two motors: each motor\'s offset '
              'at zero load, +- this % of the maximum motor torque (Fig. 11.20; the torque '
              'difference, Ch. 11.3.1\'s Delta T, is twice it; Ch. 11.3.2 test: 15).',
              min=0.0, max=99.0),
    ParamSpec('torque_bias_fade_pct', 50.0, 'Axis load (% of max) at which the bias has faded '
              'out (Fig. 11.20).', min=0.1, max=100.0),
    ParamSpec('max_motor_torque_nm', DEFAULT_MAX_MOTOR_TORQUE_NM, 'Maximum motor torque, N m '
              '(normalizes the bias profile; i_max = it / km is the continuous rating: the '
              'currents are not limited to it, a 60-s rms current above it, a current above '
              'the peak rating (the model\'s current at the rated 0.4 deg/s^2 plus friction, '
              'x1.2; the book gives none) and a friction stiction above the two motors\' axis '
              'torque are a WARN on /diagnostics).', min=1e-6, max=1e6),
    ParamSpec('dither_enabled', False, 'Plant-side velocity dither at the internal rate, added to '
              'the drives\' velocity input (eq 11.15, Ch. 11.2.3). The book\'s amplitude is far '
              'beyond this drive\'s current rating: 0.18 deg/s runs the motors at ~113 A at '
              '10 Hz and ~133 A at 30 Hz (22-26x i_max, scenario fig11_17_dither '
              'peak_motor_current_a_with_dither), a WARN on /diagnostics for as long as it is '
              'on.'),
    ParamSpec('dither_amplitude_deg_s', 0.18, 'Dither amplitude d_o (book: 0.18 deg/s; the motor '
              'current grows with it, ~110 A at 0.18: see dither_enabled).',
              min=0.0, max=10.0),
    ParamSpec('dither_frequency_hz', 30.0, 'Dither frequency 1/t_o (book: 30 Hz; below half the '
              'internal rate).', min=0.01, max=10000.0),
]
DRIVE_KEYS = tuple(p.name for p in DRIVE_PARAMS)
LOCKSTEP_INPUTS = ('velocity_command', 'wind_disturbance')
LOCKSTEP_PARAMS = [
    LOCKSTEP_PARAM,
    lockstep_wait_param('velocity_command', 'velocity_command (always), wind_disturbance'),
    ParamSpec('lockstep_epoch_s', 1767225600.0, 'Lock-step only (read-only): sim time of tick 0, '
              'Unix seconds (default 2026-01-01T00:00:00Z, so real targets are reproducible); '
              'at most 2.1e9 (2036-07-18): the seconds of a ROS time stamp are an int32.',
              min=1.0, max=2.1e9, read_only=True),
    ParamSpec('lockstep_resend_s', 0.5, 'Lock-step only: re-send the current tick after this '
              'much wall time without an answer (for nodes that start late).', min=0.01,
              max=60.0),
    ParamSpec('lockstep_start_subscribers', 0, 'Lock-step only (read-only): hold tick 0 until '
              '/encoder has this many matched subscriptions (the nodes, a recorder, a test '
              'probe), so every observer sees the run from tick 0; 0: start at once. make demo '
              'LOCKSTEP=1 passes the /encoder subscriptions it sees before the plant starts.',
              min=0, max=1000, read_only=True),
]
PLANT_KEYS = ('model', 'velocity_loop', 'velocity_controller', 'rate_limit_deg_s',
              'accel_limit_deg_s2', 'limits_enabled', 'encoder_resolution_deg',
              'encoder_noise_deg', 'seed', 'rigid_inertia', 'rigid_ko', 'final_limits_enabled',
              'az_final_limit_min_deg', 'az_final_limit_max_deg', 'el_final_limit_min_deg',
              'el_final_limit_max_deg', 'az_elevation_dependent') + DRIVE_KEYS


def plant_config(values: dict) -> PlantConfig:
    return PlantConfig(internal_rate_hz=values['internal_rate_hz'],
                       **{k: values[k] for k in PLANT_KEYS})


#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = PARAMS + TRACK_PARAMS + DRIVE_PARAMS + LOCKSTEP_PARAMS + SCHEDULING_PARAMS

def plant_model_name(model: str, velocity_controller: str) -> str:
    """The plant's model as position_controller's design_model names it (EncoderState
    ``model``): lmt50m with its LQG velocity loop is lmt50m_lqg (Ch. 8.5.5)."""
    return 'lmt50m_lqg' if model == 'lmt50m' and velocity_controller == 'lqg' else model


def command_timeout_reason(v: dict) -> str | None:
    """Why `command_timeout_s` cannot work at this servo rate, else None: below 1.25 servo
    periods every command, answered within the tick, would count as missing (brakes on at
    every tick)."""
    period = 1.0 / v['servo_rate_hz']
    if v['command_timeout_s'] < 1.25 * period:
        return (f'command_timeout_s {v["command_timeout_s"]:g} s is shorter than 1.25 servo '
                f'periods ({1.25 * period:g} s at {v["servo_rate_hz"]:g} Hz): the plant would '
                'brake at every tick')
    return None


def wind_timeout_reason(v: dict) -> str | None:
    """Why `wind_timeout_s` cannot work at this servo rate, else None: /wind_disturbance
    comes on the wind node's own timer (its rate is not known here), and below two servo
    periods every sample older than it at a tick was dropped, the plant simulating no wind
    without a word (audit helper-174, F2)."""
    return stream_timeout_reason('wind_timeout_s', v['wind_timeout_s'], v['servo_rate_hz'],
                                 '/wind_disturbance')


class VelocityLoopPlantNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        try:
            self.plant = VelocityLoopPlant(plant_config(v), az_deg=v['initial_az_deg'],
                                           el_deg=v['initial_el_deg'])
            self.track = TrackModel(track_config(v))
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.track_enabled = v['track_enabled']
        self.track_weight = 1.0 if self.track_enabled else 0.0
        self.last_sample = None
        self.incl_timer = None
        self.dt_s = 1.0 / v['servo_rate_hz']
        self.guard = InputGuard(self)
        reason = command_timeout_reason(v) or wind_timeout_reason(v)
        if reason:
            raise StartupError(reason)
        steps = v['internal_rate_hz'] / v['servo_rate_hz']
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise StartupError(
                f'internal_rate_hz {v["internal_rate_hz"]:g} is not a whole multiple of '
                f'servo_rate_hz {v["servo_rate_hz"]:g}: the plant integrates whole internal steps '
                f'per servo tick (e.g. internal_rate_hz {math.ceil(steps) * v["servo_rate_hz"]:g})')
        self.cmd_az = 0.0
        self.cmd_el = 0.0
        self.last_cmd_time = None     # node clock seconds of the last command (latency)
        #: steady clock of the last command and wind sample: the brake watchdog and the wind
        #: expiry (on the system clock a step back released the brake for as long as the step,
        #: and the plant drove on the last command with nothing arriving; audit helper-66)
        self.last_cmd_mono: float | None = None
        self.last_cmd_stamped = False   # the last command answered an encoder sample
        self.wind_rx_mono = -1e18
        self.braking = True           # no command yet: brakes on
        self.brake_events = 0
        self.wind_torques_ignored = 0   # wind samples whose torques the rigid model left out
        self.wind_velocity_ignored = 0  # ... whose velocity input the single loop left out
        self._wind_ignored_seen = (0, 0)  # both counts at the last /diagnostics report
        self.last_rates = (0.0, 0.0)    # the last sample's true rates (deg/s)
        self.overspeed_ticks = 0        # velocity loop: samples above 1.25 x the rate limit
        self.final_limits = (0, 0)          # (az, el) final limit switch states (+1 / -1 / 0)
        self.final_limit_trips = 0
        self.tick = 0
        self.latency = LatencyStats()       # encoder published -> its velocity command here
        self.jitter = LatencyStats()        # |tick interval - dt|
        self.last_tick_mono = None      # time.monotonic() of the last tick (real time)
        self.last_enc_stamp_ns = None
        self.answered = True                # the last encoder sample got its command
        self.missed_ticks = 0               # encoder samples not answered before the next tick
        self.taken_at_tick = 0              # commands waiting when a late tick woke (take_pending)
        self.lock_repeat_answers = 0        # lock-step: further answers to the current tick
        self.lock_wrong_tick_commands = 0   # ... and answers to another tick (not used)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub_enc = self.create_publisher(EncoderState, 'encoder', qos)
        self.pub_js = self.create_publisher(JointState, 'joint_states', 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.pub_incl = self.create_publisher(Inclinometers, 'inclinometers', 10)
        self.pub_drive = (self.create_publisher(DriveState, 'drive_state', 10)
                          if DriveState is not None else None)
        self.cmd_sub = self.create_subscription(VelocityCommand, 'velocity_command',
                                                self._on_command, qos)
        self.create_subscription(WindDisturbance, 'wind_disturbance', self._on_wind, qos)
        self.wind: dict | None = None
        self.wind_rx_s = -1e18
        self.lockstep = v['lockstep']
        if self.lockstep:
            self._start_lockstep(v)
        else:
            self.timer = servo_timer(self, self.dt_s, self._tick, False)
        self._start_inclinometer_timer(v['inclinometer_rate_hz'])
        diagnostics_timer(self, self._diagnostics)
        self.stats_tick0 = 0
        self.create_service(Trigger, '~/reset_statistics', self._on_reset_statistics)
        self.get_logger().info(
            f'{v["model"]} plant at {v["servo_rate_hz"]:g} Hz servo / '
            f'{v["internal_rate_hz"]:g} Hz internal rate; '
            + (f'lock-step, awaiting {", ".join(self.wait_for)} each tick' if self.lockstep
               else 'braked until commands arrive'))

    # -- lock-step --------------------------------------------------------------------------
    def _start_lockstep(self, v: dict) -> None:
        self.wait_for = ('velocity_command',) + tuple(
            x for x in parse_wait_for(v['lockstep_wait_for'], LOCKSTEP_INPUTS)
            if x != 'velocity_command')
        use_sim_time(self)
        self.pub_clock = self.create_publisher(ClockMsg, '/clock', 10)
        self.tick_ns = int(round(self.dt_s * 1e9))
        self.sim_ns = int(round(v['lockstep_epoch_s'] * 1e9))
        self.lock_wind_ns = -1
        self.wind_unawaited = False     # lock-step: wind comes but is not awaited
        self.lock_sent_wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.lock_sent_ns = 0
        self.lock_resends = 0
        self.lock_wall_t0 = None
        self.lock_sim_t0_ns = self.sim_ns
        self.lock_start_subscribers = v['lockstep_start_subscribers']
        self.lock_started = False
        if self.lock_start_subscribers == 0:
            self._begin_lockstep()
        self.create_timer(0.05, self._lockstep_resend,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _begin_lockstep(self) -> None:
        """Publish the sample of tick 0 (the antenna at rest at its initial position)."""
        self.lock_started = True
        self.lock_advance_wall_ns = self.lock_sent_wall.now().nanoseconds
        self._publish_tick(self.plant.step(0.0, 0.0, 0.0))

    def _publish_tick(self, sample, resend: bool = False) -> None:
        stamp = TimeMsg(sec=self.sim_ns // 1_000_000_000, nanosec=self.sim_ns % 1_000_000_000)
        self.pub_clock.publish(ClockMsg(clock=stamp))
        self._publish_sample(sample, stamp, new_tick=not resend)
        if not resend and (self.tick - 1) % self.inclinometer_every_ticks() == 0:
            self._publish_inclinometers()       # (after the tick's sample, stamped with it)
        self.last_enc_stamp_ns = self.sim_ns
        if not resend:                  # a re-sent tick keeps the answers already in
            self.answered = False
        self.lock_sent_ns = self.lock_sent_wall.now().nanoseconds

    def _lockstep_resend(self) -> None:
        if not self.lock_started:
            if self.pub_enc.get_subscription_count() >= self.lock_start_subscribers:
                self._begin_lockstep()
            return      # (/diagnostics run on the steady clock, also before the first tick)
        now = self.lock_sent_wall.now().nanoseconds
        if (now - self.lock_sent_ns) * 1e-9 < self.params.values['lockstep_resend_s']:
            return
        self.lock_resends += 1
        # a parameter change waiting for the next step goes in now, the state unchanged, so
        # that the re-sent tick says the plant it is (the same step follows): a model
        # switched and switched back, a controller refusing the other model, froze the loop
        # for good (review helper-128)
        self._apply_params()
        if getattr(self, 'last_enc_msg', None) is not None:
            self._say_plant(self.last_enc_msg)      # (its readings: the tick's, unchanged)
        self._publish_tick(self.last_sample, resend=True)

    def _lockstep_waiting(self) -> list[str]:
        """The awaited inputs whose answer to the current tick is not in yet."""
        if not self.lock_started:
            return [f'encoder_subscribers ({self.pub_enc.get_subscription_count()}/'
                    f'{self.lock_start_subscribers})']
        return [x for x in self.wait_for if (x == 'velocity_command' and not self.answered)
                or (x == 'wind_disturbance' and self.lock_wind_ns < self.sim_ns)]

    def _lockstep_advance(self) -> None:
        """Step one servo period once every awaited answer to the current tick is in."""
        if not self.lock_started or self._lockstep_waiting():
            return
        if self.lock_wall_t0 is None:
            self.lock_wall_t0 = self.lock_sent_wall.now().nanoseconds
        self.lock_advance_wall_ns = self.lock_sent_wall.now().nanoseconds
        self.latency.add((self.lock_sent_wall.now().nanoseconds - self.lock_sent_ns) * 1e-9)
        self._apply_params()
        self.braking = False
        # the real-time rule in sim time: wind older than wind_timeout_s is dropped (a
        # stream that stopped was applied for ever)
        fresh = 1e-9 * self.sim_ns - self.wind_rx_s <= self.params.values['wind_timeout_s']
        s = self.plant.step(self.cmd_az, self.cmd_el, self.dt_s, brake=False,
                            disturbance=self._wind_for_model(self.wind if fresh else None))
        self.sim_ns += self.tick_ns
        self._publish_tick(s)

    def sim_speed(self) -> float:
        """Sim seconds per wall second since the first lock-step tick."""
        if self.lock_wall_t0 is None:
            return 0.0
        wall = (self.lock_sent_wall.now().nanoseconds - self.lock_wall_t0) * 1e-9
        return (self.sim_ns - self.lock_sim_t0_ns) * 1e-9 / wall if wall > 0 else 0.0

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        reason = command_timeout_reason(candidate) or wind_timeout_reason(candidate)
        if reason:
            return reason
        if not hasattr(self, 'plant'):
            return None  # at start-up the constructors validate the whole config
        track_changes = {TRACK_KEYS[k]: candidate[k] for k in TRACK_KEYS if k in changes}
        if 'track_seed' in changes:
            track_changes['noise_seed'] = candidate['track_seed']
        if track_changes:
            reason = self.track.validate(track_changes)
            if reason:
                return reason
        if not any(k in PLANT_KEYS for k in changes):
            return None
        # the whole candidate set, not only this request's keys: changes accepted earlier but
        # not applied yet (at the next tick) take part in the cross-checks (a min and a max
        # limit set in one request, or one after the other within a tick)
        return self.plant.validate({k: candidate[k] for k in PLANT_KEYS})

    def _apply_params(self) -> None:
        changes = self.params.take_pending()
        plant_changes = {k: v for k, v in changes.items() if k in PLANT_KEYS}
        if plant_changes:
            try:
                self.plant.set_params(**plant_changes)
                self.get_logger().info(f'applied {plant_changes}')
            except ValueError as exc:    # validated on the whole set; never crash a tick
                self.get_logger().error(f'plant change {plant_changes} refused: {exc}')
        track_changes = {TRACK_KEYS[k]: v for k, v in changes.items() if k in TRACK_KEYS}
        if 'track_seed' in changes:
            track_changes['noise_seed'] = changes['track_seed']
        if track_changes:
            try:
                # a new track or axis tilt fades in, as enabling the track does
                self.track.set_params(fade_s=TRACK_FADE_S, **track_changes)
                self.get_logger().info(f'track: applied {track_changes}')
            except ValueError as exc:   # e.g. the track file changed since it was validated
                self.get_logger().error(f'track change refused: {exc}')
        if 'track_enabled' in changes:
            self.track_enabled = changes['track_enabled']
            self.get_logger().info(f'track {"enabled" if self.track_enabled else "disabled"}')
        if 'inclinometer_rate_hz' in changes:
            self._start_inclinometer_timer(changes['inclinometer_rate_hz'])

    def inclinometer_every_ticks(self) -> int:
        """Lock-step: /inclinometers on every n-th tick, n = round(servo_rate_hz /
        inclinometer_rate_hz), at least 1 (a ratio that is not whole is rounded: 15 Hz at a
        50-Hz servo rate comes every 3rd tick, 16.7 Hz)."""
        v = self.params.values
        return max(1, round(v['servo_rate_hz'] / v['inclinometer_rate_hz']))

    def _start_inclinometer_timer(self, rate_hz: float) -> None:
        """Real time: /inclinometers on a timer of the steady clock at `rate_hz`. Lock-step:
        no timer; the servo tick publishes them on every `inclinometer_every_ticks`-th tick
        (tick k a multiple of it), stamped with the tick and read at its azimuth. A timer on
        sim time, driven by the plant's own /clock subscription, fired at whichever sample was
        latest: 4 to 6 ticks apart at 10 Hz, not deterministic (review helper-190, 2)."""
        if self.incl_timer is not None:
            self.destroy_timer(self.incl_timer)
            self.incl_timer = None
        if not self.lockstep:
            self.incl_timer = servo_timer(self, 1.0 / rate_hz, self._publish_inclinometers,
                                          False)

    def _publish_inclinometers(self) -> None:
        """Four two-axis inclinometers at the alidade (Fig. 13.2) at the plant's azimuth."""
        if self.track_weight <= 0.0 or self.last_sample is None:
            return
        w = self.track_weight               # faded in and out as the beam effect
        x, y = self.track.inclinometers(self.last_sample.az_deg)
        x, y = x * w, y * w
        msg = Inclinometers()
        # in lock-step the sample's own stamp (published by the tick, after its sample)
        msg.header.stamp = self.last_sample_stamp if self.lockstep else \
            self.get_clock().now().to_msg()
        msg.header.frame_id = 'alidade'
        az = self.last_sample.az_deg + 1e-3 * w * float(self.track.rotations(
            self.last_sample.az_deg)[2])          # the azimuth encoder (sees Z)
        res = self.params.values['encoder_resolution_deg']
        msg.az_deg = res * round(az / res) if res > 0 else az
        msg.x_mdeg = [float(v) for v in x]
        msg.y_mdeg = [float(v) for v in y]
        self.pub_incl.publish(msg)

    def _on_reset_statistics(self, _req, resp):
        """`~/reset_statistics` (std_srvs/Trigger): restart the latency, tick-jitter and
        missed-tick statistics of /diagnostics, e.g. after start-up for a benchmark window."""
        self.latency.reset()
        self.jitter.reset()
        self.missed_ticks = 0
        self.taken_at_tick = 0
        self.stats_tick0 = self.tick
        resp.success = True
        resp.message = f'statistics reset at tick {self.tick}'
        return resp

    # -- inputs -----------------------------------------------------------------------------
    def _on_command(self, msg: VelocityCommand) -> None:
        if not all_finite(msg.az_rate_deg_s, msg.el_rate_deg_s):
            self.guard.drop('/velocity_command', 'non-finite rate')
            return
        if max(abs(msg.az_rate_deg_s), abs(msg.el_rate_deg_s)) > MAX_ACCEPTED_RATE_DEG_S:
            self.guard.drop('/velocity_command',
                            f'rate beyond {MAX_ACCEPTED_RATE_DEG_S} deg/s')
            return
        if self.lockstep:
            if stamp_to_ns(msg.encoder_stamp) == self.last_enc_stamp_ns and not self.answered:
                self.cmd_az, self.cmd_el = msg.az_rate_deg_s, msg.el_rate_deg_s
                self.answered = True
                self._lockstep_advance()
            elif stamp_to_ns(msg.encoder_stamp) == self.last_enc_stamp_ns:
                # a second answer to this tick: a re-sent tick's repeat (the first one counts),
                # or a second commander (audit helper-71, M2)
                self.lock_repeat_answers += 1
            else:               # an answer to another tick (late, after a re-send, or stray)
                self.lock_wrong_tick_commands += 1
            return
        enc_stamp = stamp_to_s(msg.encoder_stamp)
        if enc_stamp < 0.0:
            # not a time of this plant (a negative-seconds stamp was taken as an unstamped
            # manual command and kept the brake off)
            self.guard.drop('/velocity_command', f'encoder_stamp {enc_stamp:.3f} s is negative')
            return
        if enc_stamp > 0.0 and self.last_enc_stamp_ns is None:
            # no encoder sample published yet: it answers none of this plant's (a replayed
            # stream at start released the brake and set latency_max_ms to 3 600 000; audit
            # helper-66)
            self.guard.drop('/velocity_command', 'answers an encoder sample before the first '
                            'one this plant published')
            return
        if enc_stamp > 0.0 and self.last_enc_stamp_ns is not None:
            # an answer to an encoder sample older than the brake timeout (a replayed or stuck
            # stream) is no command: it must not keep the brake off, nor its latency count
            # (one 50-s-old stamp set latency_max_ms to 50 000); zero: a manual command
            age = 1e-9 * self.last_enc_stamp_ns - enc_stamp
            timeout = self.params.values['command_timeout_s']
            if not -timeout <= age <= timeout:
                self.guard.drop('/velocity_command', f'answers an encoder sample {age:+.3f} s '
                                f'from the latest one (beyond command_timeout_s {timeout:g})')
                return
        self.cmd_az = msg.az_rate_deg_s
        self.cmd_el = msg.el_rate_deg_s
        self.last_cmd_time = self.get_clock().now().nanoseconds * 1e-9
        self.last_cmd_mono = time.monotonic()
        self.last_cmd_stamped = enc_stamp > 0.0
        if enc_stamp > 0.0:
            # loop latency: encoder published -> velocity command received here
            self.latency.add(self.last_cmd_time - enc_stamp)
            enc_ns = msg.encoder_stamp.sec * 10**9 + msg.encoder_stamp.nanosec
            if enc_ns == self.last_enc_stamp_ns:
                self.answered = True

    def _on_wind(self, msg: WindDisturbance) -> None:
        torques = (msg.az_torque_nm, msg.el_torque_nm, msg.az_dish_moment_nm,
                   msg.el_dish_moment_nm)
        vels = (msg.az_velocity_deg_s, msg.el_velocity_deg_s)
        content = None
        if not all_finite(*torques, *vels):
            content = 'non-finite value'
        elif max(map(abs, torques)) > MAX_WIND_TORQUE_NM or \
                max(map(abs, vels)) > MAX_WIND_VELOCITY_DEG_S:
            content = 'disturbance out of range'
        reason = None
        if self.lockstep:   # the stamp is the sample's sim time: near the current tick
            reason = stamp_reason(stamp_to_s(msg.header.stamp), 1e-9 * self.sim_ns,
                                  self.params.values['wind_timeout_s'])
            if reason is None and stamp_to_ns(msg.header.stamp) > self.sim_ns:
                # a sample of a tick not yet published: it satisfied the wait for wind up to
                # its stamp, 50 ticks ran on commands alone with that future wind (audit
                # helper-66)
                reason = (f'stamped {1e-9 * (stamp_to_ns(msg.header.stamp) - self.sim_ns):.3f}'
                          ' s ahead of the current tick')
            elif reason is None and stamp_to_ns(msg.header.stamp) < self.lock_wind_ns:
                # a late re-send of an earlier tick's wind: it replaced the wind of the tick
                # held, which then stepped on the older gust (lock-step audit)
                reason = 'older than the wind sample held (an earlier tick\'s, sent again)'
        if content or reason:
            self.guard.drop('/wind_disturbance', content or reason)
            if self.lockstep and content and not reason:
                # the tick's wind came, unusable: the tick runs on the last good wind (held,
                # as in real time, until wind_timeout_s) instead of waiting for a sample its
                # node re-publishes unchanged at every re-send (audit helper-71)
                self.lock_wind_ns = max(self.lock_wind_ns, stamp_to_ns(msg.header.stamp))
                self._lockstep_advance()
            return
        self.wind = {'az_torque_nm': msg.az_torque_nm, 'el_torque_nm': msg.el_torque_nm,
                     'az_velocity_deg_s': msg.az_velocity_deg_s,
                     'el_velocity_deg_s': msg.el_velocity_deg_s,
                     'az_dish_moment_nm': msg.az_dish_moment_nm,
                     'el_dish_moment_nm': msg.el_dish_moment_nm}
        self.wind_rx_s = (stamp_to_s(msg.header.stamp) if self.lockstep
                          else self.get_clock().now().nanoseconds * 1e-9)
        self.wind_rx_mono = time.monotonic()
        if self.lockstep:
            t_ns = stamp_to_ns(msg.header.stamp)
            if t_ns > self.lock_wind_ns:
                self.lock_wind_ns = t_ns
            self.wind_unawaited = 'wind_disturbance' not in self.wait_for
            self._lockstep_advance()

    # -- servo tick -------------------------------------------------------------------------
    def _tick(self) -> None:
        self._apply_params()
        if not self.answered:
            self.taken_at_tick += take_pending(self.cmd_sub, self._on_command)
        now = self.get_clock().now()
        timeout = self.params.values['command_timeout_s']
        mono = time.monotonic()
        stale = self.last_cmd_mono is None or (mono - self.last_cmd_mono) > timeout
        if stale and not self.braking:
            self.brake_events += 1
            self.get_logger().warning(
                f'no velocity command for more than {timeout:g} s: braking to zero rate')
        elif not stale and self.braking:
            self.get_logger().info('velocity commands resumed: brakes released')
        self.braking = stale
        if self.last_tick_mono is not None:
            # on the steady clock, which the tick's timer runs on: on the system clock a
            # stall of the tick across a step back of it (3 s) showed as 84 ms (audit
            # helper-126, F1)
            self.jitter.add(abs(mono - self.last_tick_mono - self.dt_s))
            # (a manual command, encoder_stamp 0, answers no sample: no tick is missed; every
            # tick was counted and logged, 50 warnings a second; audit helper-66)
            if not self.answered and not stale and self.last_cmd_stamped:
                self.missed_ticks += 1
                late_ms = (now.nanoseconds - self.last_enc_stamp_ns) * 1e-6
                self.get_logger().warning(f'missed tick {self.tick}: no answer to the encoder '
                                          f'sample of {late_ms:.1f} ms ago')
        self.last_tick_mono = mono
        wind = self.wind if mono - self.wind_rx_mono <= self.params.values['wind_timeout_s'] \
            else None
        s = self.plant.step(self.cmd_az, self.cmd_el, self.dt_s, brake=self.braking,
                            disturbance=self._wind_for_model(wind))
        self._publish_sample(s, now.to_msg())
        self.last_enc_stamp_ns = now.nanoseconds
        self.answered = False

    #: the wind inputs in N m (wind_disturbance's torques: the 34-m antenna's, eq 5.35-5.38)
    TORQUE_KEYS = ('az_torque_nm', 'el_torque_nm', 'az_dish_moment_nm', 'el_dish_moment_nm')

    #: the wind's velocity-loop inputs, deg/s (gust model 3, eq 5.39-5.40)
    VELOCITY_KEYS = ('az_velocity_deg_s', 'el_velocity_deg_s')

    def _wind_for_model(self, wind: dict | None) -> dict | None:
        """The wind sample this model takes: the rigid model (eq 2.1-2.3, J and ko in the
        book's normalized units, J = 1 N m s^2/rad) takes the gust velocity input (gust
        model 3, deg/s) only. The wind node's torques are the 34-m's (Ch. 5): its default 32
        km/h gusts, 6.6e4 N m, drove the rigid velocity loop (droop T / ko) at 1.9e5 deg/s
        through the final limits (audit helper-113). Counted in `wind_torques_ignored` and
        said on /diagnostics (the servo ticks whose wind had torques).

        Without the velocity loop (Ch. 10) no model takes the velocity input: gust model 3 is
        defined at a velocity loop's input only (F = s/kd, kd that loop's velocity-input-to-
        torque gain, eq 5.39-5.40, Fig. 5.11); added to the drive (torque) command it was an
        acceleration, 0.01 deg/s of it grew the rate 0.01 deg/s every second (audit
        helper-185, 1). Counted in `wind_velocity_ignored` and said on /diagnostics (the
        34-m takes gust models 1 and 2, torques; the rigid model no wind at all)."""
        if wind is None:
            return wind
        cfg = self.plant.config                                     # the model running
        drop = set()
        if cfg.model == 'rigid':
            if any(wind.get(k, 0.0) for k in self.TORQUE_KEYS):
                self.wind_torques_ignored += 1
            drop.update(self.TORQUE_KEYS)
        if not cfg.velocity_loop:
            if any(wind.get(k, 0.0) for k in self.VELOCITY_KEYS):
                self.wind_velocity_ignored += 1
            drop.update(self.VELOCITY_KEYS)
        if not drop:
            return wind
        return {k: (0.0 if k in drop else x) for k, x in wind.items()}

    def _publish_sample(self, s, stamp, new_tick: bool = True) -> None:
        """Encoder, drive state and joint states of one plant sample, stamped `stamp`. A
        re-sent tick (``new_tick`` false) publishes the tick's /encoder and /joint_states
        messages again, exactly: built anew, a parameter changed while the tick waited (the
        track model's encoder_resolution_deg) made a re-sent tick 0 differ, and every
        lock-step node took it for a restarted plant (review helper-79, M2)."""
        last = getattr(self, 'last_enc_msg', None)
        if not new_tick and last is not None and last.header.stamp == stamp:
            self.pub_enc.publish(last)
            self.pub_js.publish(self.last_js_msg)
            drive = getattr(self, 'last_drive_msg', None)
            if drive is not None and drive.header.stamp == stamp:
                self.pub_drive.publish(drive)       # (it was not re-sent)
            return
        self.last_sample = s             # before the track model: what a re-send publishes
        self.last_sample_stamp = stamp
        if new_tick:                     # the track fades in and out (TRACK_FADE_S)
            step = self.dt_s / TRACK_FADE_S
            goal = 1.0 if self.track_enabled else 0.0
            self.track_weight = min(max(goal, self.track_weight - step), self.track_weight + step)
            self.track.advance(self.dt_s)
        if self.track_weight > 0.0:
            s = self.track.apply_to_sample(
                s, self.track_weight, self.params.values['encoder_resolution_deg'])
        self.tick += int(new_tick)
        msg = EncoderState()
        msg.header.stamp = stamp
        msg.header.frame_id = 'antenna'
        msg.tick = self.tick - 1      # k of t_k = epoch + k dt: the first sample is tick 0
        msg.az_deg, msg.el_deg = s.az_deg, s.el_deg
        msg.az_rate_deg_s, msg.el_rate_deg_s = s.az_rate_deg_s, s.el_rate_deg_s
        if new_tick:
            self.last_rates = (s.az_rate_deg_s, s.el_rate_deg_s)
            lim = self.plant.OVERSPEED_FACTOR * self.params.values['rate_limit_deg_s']
            self.overspeed_ticks += max(map(abs, self.last_rates)) > lim
        msg.beam_az_deg, msg.beam_el_deg = s.beam_az_deg, s.beam_el_deg
        msg.braking = self.braking
        msg.az_rate_limited, msg.el_rate_limited = s.az_rate_limited, s.el_rate_limited
        msg.az_accel_limited, msg.el_accel_limited = s.az_accel_limited, s.el_accel_limited
        msg.az_final_limit, msg.el_final_limit = s.az_final_limit, s.el_final_limit
        msg.single_loop = not self.params.values['velocity_loop']
        self._say_plant(msg)
        if (s.az_final_limit, s.el_final_limit) != self.final_limits:
            self._final_limit_changed(s)
        self.pub_enc.publish(msg)
        self.last_enc_msg = msg
        self._publish_drive_state(msg.header)
        js = JointState()
        js.header = msg.header
        js.name = ['azimuth', 'elevation']
        js.position = [math.radians(s.az_deg), math.radians(s.el_deg)]
        js.velocity = [math.radians(s.az_rate_deg_s), math.radians(s.el_rate_deg_s)]
        self.pub_js.publish(js)
        self.last_js_msg = js

    def _say_plant(self, msg: EncoderState) -> None:
        """The plant's model, servo rate and drive limits in ``msg``: what the controller and
        rf_sensor check themselves against (audit helper-125: a plant switched to another
        model, rate or limits ran on under a controller designed for the first)."""
        cfg = self.plant.config
        msg.model = plant_model_name(cfg.model, cfg.velocity_controller)
        msg.servo_rate_hz = float(self.params.values['servo_rate_hz'])
        lim = cfg.limits_enabled      # (limits off: none, inf)
        msg.rate_limit_deg_s = float(cfg.rate_limit_deg_s) if lim else math.inf
        msg.accel_limit_deg_s2 = float(cfg.accel_limit_deg_s2) if lim else math.inf

    def _final_limit_changed(self, s) -> None:
        new = (s.az_final_limit, s.el_final_limit)
        for ax, old_side, side in zip(('az', 'el'), self.final_limits, new):
            if side and side != old_side:
                self.final_limit_trips += 1
                self.get_logger().error(
                    f'{ax} at its {"upper" if side > 0 else "lower"} final limit switch '
                    f'({getattr(s, ax + "_deg"):.4f} deg): commands further into it braked')
            elif old_side and not side:
                self.get_logger().info(f'{ax} final limit switch clear')
        self.final_limits = new

    def _final_limit_text(self) -> str:
        return ', '.join(f'{ax}{"+" if side > 0 else "-"}'
                         for ax, side in zip(('az', 'el'), self.final_limits) if side)

    def _publish_drive_state(self, header) -> None:
        """Per-motor currents/torques of the nonlinear drive axes (Ch. 11.3) on /drive_state."""
        if self.pub_drive is None:
            return
        ds = self.plant.drive_state()
        active = ds['az'] is not None or ds['el'] is not None
        if not active and not getattr(self, 'drive_was_active', False):
            return
        # one message with both axes inactive when the nonlinear drive goes off, so that a
        # reader does not keep the last currents as if they were still flowing
        self.drive_was_active = active
        m = DriveState()
        m.header = header
        for ax in ('az', 'el'):
            d = ds[ax]
            setattr(m, f'{ax}_active', d is not None)
            if d is None:
                continue
            setattr(m, f'{ax}_motor_current_a', [float(v) for v in d['motor_current_a']])
            setattr(m, f'{ax}_motor_torque_nm', [float(v) for v in d['motor_torque_nm']])
            setattr(m, f'{ax}_gear_torque_nm', [float(v) for v in d['gear_torque_nm']])
            setattr(m, f'{ax}_in_gap', [bool(v) for v in d['in_gap']])
            setattr(m, f'{ax}_friction_torque_nm', float(d['friction_torque_nm']))
            setattr(m, f'{ax}_friction_regime', d['friction_regime'])
        self.pub_drive.publish(m)
        self.last_drive_msg = m

    def _diagnostics(self) -> None:
        if self.lockstep:
            waiting = self._lockstep_waiting()
            st = DiagnosticState(DiagnosticStatus.OK, 'lock-step: ' + (
                'waiting for ' + ', '.join(waiting) if waiting else 'stepping'))
            last = getattr(self, 'lock_advance_wall_ns', None)
            frozen_s = (None if last is None or not self.lock_started
                        else (self.lock_sent_wall.now().nanoseconds - last) * 1e-9)
            if frozen_s is not None and frozen_s > LOCKSTEP_IDLE_WARN_S:
                # the safe state (nothing moves between ticks), but it must be seen
                st.level = DiagnosticStatus.WARN
                st.message = (f'lock-step frozen for {frozen_s:.1f} s: waiting for '
                              f'{", ".join(waiting) or "nothing"} (a node stopped?)')
            elif self.wind_unawaited:
                # the wind of this tick or of the last one, by arrival order (audit helper-71)
                st.level = DiagnosticStatus.WARN
                st.message += ('; /wind_disturbance is not awaited (add wind_disturbance to '
                               'lockstep_wait_for): this run is not deterministic')
            st.values = {'lockstep': True, 'ticks': self.tick,
                         'sim_time_s': f'{(self.sim_ns - self.lock_sim_t0_ns) * 1e-9:.3f}',
                         'sim_speed_x_real_time': f'{self.sim_speed():.2f}',
                         'lockstep_waiting_for': ','.join(waiting),
                         'lockstep_resends': self.lock_resends,
                         'lockstep_repeat_answers': self.lock_repeat_answers,
                         'lockstep_wrong_tick_commands': self.lock_wrong_tick_commands,
                         'model': self.params.values['model'],
                         'track_enabled': self.track_enabled}
            st.values.update({k.replace('latency', 'tick_round_trip'): v
                              for k, v in self.latency.summary().items()})
            self._drive_diagnostics(st)
            self._final_limit_diagnostics(st)
            publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)
            return
        if self.braking:
            st = DiagnosticState(DiagnosticStatus.WARN, 'braking: no velocity command')
        else:
            st = DiagnosticState(DiagnosticStatus.OK, 'tracking velocity commands')
        st.values = {'braking': self.braking, 'brake_events': self.brake_events,
                     'ticks': self.tick, 'model': self.params.values['model'],
                     'track_enabled': self.track_enabled}
        st.values.update(self.latency.summary())
        st.values.update({k.replace('latency', 'tick_jitter'): v
                          for k, v in self.jitter.summary().items()})
        st.values['missed_ticks'] = self.missed_ticks
        st.values['commands_taken_at_tick'] = self.taken_at_tick
        st.values['statistics_ticks'] = self.tick - self.stats_tick0
        self._drive_diagnostics(st)
        self._final_limit_diagnostics(st)
        publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)

    def _final_limit_diagnostics(self, st: DiagnosticState) -> None:
        """An axis in a final limit switch is an ERROR: the position controller's soft limits
        should have stopped it (a wrong soft limit, a failed controller). With the velocity
        loop, an axis measured above 1.25 x rate_limit_deg_s is an ERROR too (nothing the
        commands can reach: a disturbance drives it). The rigid model leaving out wind
        torques is a WARN, and so is the single loop leaving out the gust velocity input, in
        a report after which more were left out (the totals stay in the values)."""
        single = not self.params.values['velocity_loop']
        rigid = self.params.values['model'] == 'rigid'
        # the totals are kept as values; the WARN only while they grow (since the last
        # report): after a switch to a configuration that takes the input, the message
        # described the old one for good (review-C, 5)
        seen = self._wind_ignored_seen
        grew = (self.wind_torques_ignored > seen[0], self.wind_velocity_ignored > seen[1])
        self._wind_ignored_seen = (self.wind_torques_ignored, self.wind_velocity_ignored)
        if self.wind_torques_ignored:
            st.values['wind_torques_ignored'] = self.wind_torques_ignored
        if grew[0]:
            if st.level < DiagnosticStatus.WARN:
                st.level = DiagnosticStatus.WARN
            st.message += ('; wind torques not applied: the rigid model ' + (
                'without the velocity loop takes no wind (its torques are the 34-m\'s; the '
                'gust velocity input needs the velocity loop): wind_disturbance gusts_enabled '
                'and steady_enabled false' if single else
                'takes the gust velocity input only (wind_disturbance gust_model 3, steady '
                'wind off; its torques are the 34-m\'s)'))
        if self.wind_velocity_ignored:
            st.values['wind_velocity_ignored'] = self.wind_velocity_ignored
        if grew[1]:
            if st.level < DiagnosticStatus.WARN:
                st.level = DiagnosticStatus.WARN
            st.message += ('; wind velocity input not applied without the velocity loop: gust '
                           'model 3 is defined at the velocity-loop input only (eq 5.39-5.40): '
                           + ('the rigid model takes no wind without it' if rigid else
                              'use wind_disturbance gust_model 1 or 2 (torques)'))
        st.values['final_limit'] = self._final_limit_text() or 'none'
        st.values['final_limit_trips'] = self.final_limit_trips
        if any(self.final_limits):
            st.level = DiagnosticStatus.ERROR
            st.message = (f'final limit switch ({self._final_limit_text()}): commands further '
                          'into it braked; ' + st.message)
        if self.params.values['velocity_loop']:
            lim = self.plant.OVERSPEED_FACTOR * self.params.values['rate_limit_deg_s']
            fast = [f'{a} {r:.3g} deg/s' for a, r in
                    (('az', self.last_rates[0]), ('el', self.last_rates[1])) if abs(r) > lim]
            st.values['overspeed'] = ', '.join(fast) or 'none'
            st.values['overspeed_ticks'] = self.overspeed_ticks
            if fast:
                st.level = DiagnosticStatus.ERROR
                st.message = (f'overspeed ({", ".join(fast)}: above '
                              f'{self.plant.OVERSPEED_FACTOR:g} x rate_limit_deg_s with the '
                              'velocity loop: a disturbance drives the axis, or the structure '
                              'rings on a fast step); ' + st.message)
        if not self.params.values['velocity_loop']:     # single loop: the overspeed trip
            over = [a for a, o in zip(('az', 'el'), self.plant.overspeed) if o]
            st.values['overspeed'] = ', '.join(over) or 'none'
            st.values['overspeed_trips'] = self.plant.overspeed_trips
            if over:
                st.level = DiagnosticStatus.ERROR
                st.message = (f'overspeed ({", ".join(over)}: above '
                              f'{self.plant.OVERSPEED_FACTOR:g} x rate_limit_deg_s without the '
                              'velocity loop): drive braking; ' + st.message)

    #: a motor current above its peak rating within this much plant time is a WARN
    CURRENT_OVER_MAX_WINDOW_S = 10.0

    def _drive_diagnostics(self, st: DiagnosticState) -> None:
        self._backlash_diagnostics(st)
        self._motor_rating_diagnostics(st)

    def _motor_rating_diagnostics(self, st: DiagnosticState) -> None:
        """With the nonlinear drive: the motors' ratings (audit helper-132, F2; the currents are
        not limited, so a drive that needs more than its motors give runs on regardless).
        The continuous (thermal) rating ``i_max = max_motor_torque_nm / km`` is judged on the
        rms current over the last 60 s of plant time, a WARN while it is above;
        the peak rating (core.drive.rated_peak_motor_current_a: the model's current at the
        rated 0.4 deg/s^2 plus friction, with a margin; the book gives none) on each internal
        step's |current|, a WARN for CURRENT_OVER_MAX_WINDOW_S of plant time after the last
        tick above it.  An instantaneous i_max called every rated slew and every 1.5-mdeg
        re-point an overload (audit helper-145, R1).  ``*_steps`` count servo ticks since start.
        A stiction Ts above the two motors' maximum axis torque 2 T_max N Np is a WARN as long
        as it is set."""
        if not nonlinear_axes(self.plant.config):
            return
        ov = self.plant.motor_overload()
        last = ov['current_over_peak_rating_last_t_s']
        recent = last is not None and self.plant.t_s - last <= self.CURRENT_OVER_MAX_WINDOW_S
        hot = ov['rms_over_continuous_rating']

        def per_axis(v):
            return ', '.join(f'{a} {p:.3g}' for a, p in zip(('az', 'el'), v))
        st.values.update({
            'motor_current_continuous_rating_a': f"{ov['continuous_rating_a']:.3g}",
            'motor_current_rms_60s_a': per_axis(ov['rms_motor_current_a']),
            'motor_current_rms_over_continuous_rating_steps': ov['current_rms_over_rating_steps'],
            'motor_current_peak_rating_a': per_axis(ov['peak_current_rating_a']),
            'motor_current_peak_a': per_axis(ov['peak_motor_current_a']),
            'motor_current_over_peak_rating_steps': ov['current_over_peak_rating_steps'],
            'friction_above_motor_torque': ov['friction'] is not None})
        if (recent or hot or ov['friction']) and st.level < DiagnosticStatus.WARN:
            st.level = DiagnosticStatus.WARN
        if hot:
            st.message += (f"; a motor's 60-s rms current above its continuous rating "
                           f"{ov['continuous_rating_a']:.3g} A (az "
                           f"{ov['rms_motor_current_a'][0]:.3g} A, el "
                           f"{ov['rms_motor_current_a'][1]:.3g} A; not limited)")
        if recent:
            st.message += (f"; a motor current above its peak rating (az "
                           f"{ov['peak_current_rating_a'][0]:.3g} A, el "
                           f"{ov['peak_current_rating_a'][1]:.3g} A) within the last "
                           f"{self.CURRENT_OVER_MAX_WINDOW_S:g} s (peak az "
                           f"{ov['peak_motor_current_a'][0]:.3g} A, el "
                           f"{ov['peak_motor_current_a'][1]:.3g} A; not limited)")
        if ov['friction']:
            st.message += '; ' + ov['friction']

    def _backlash_diagnostics(self, st: DiagnosticState) -> None:
        """With backlash on: Ch. 11.3.1's rule "the torque bias should be greater than 2kb"
        (core.drive.backlash_bias_rule; k the gearbox stiffness) -- the values, and a WARN when
        the bias is below it (the motors then float in their gaps at low load, Fig. 11.23)."""
        v = self.params.values
        if not (v['backlash_enabled'] and nonlinear_axes(self.plant.config)):
            return
        rule = backlash_bias_rule(v['backlash_gap_deg'], v['torque_bias_pct'],
                                  v['max_motor_torque_nm'])
        st.values.update({'backlash_stiffness_nm_rad': f"{rule['stiffness_nm_rad']:.4g}",
                          'backlash_2kb_nm': f"{rule['two_kb_nm']:.1f}",
                          'torque_bias_nm': f"{rule['bias_torque_nm']:.1f}",
                          'torque_bias_needed_pct': f"{rule['bias_needed_pct']:.2f}"})
        if not rule['bias_ok'] and st.level < DiagnosticStatus.WARN:
            st.level = DiagnosticStatus.WARN
            st.message += (f"; torque bias {v['torque_bias_pct']:g} % is below 2kb "
                           f"({rule['bias_needed_pct']:.1f} %, Ch. 11.3.1): the gears can "
                           "float in their backlash gaps")


def main(args=None) -> int:
    return run_node(VelocityLoopPlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
