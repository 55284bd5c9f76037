"""position_controller: the antenna position loop (Fig. 3.7) as a ROS 2 node.

Thin adapter over `core.controller.PositionController`: PI (eq 7.1) with feedforward (Ch. 7.5),
command preprocessor (eq 11.1-11.7), anti-windup (eq 11.8) and the rate/acceleration limiters of
Fig. 3.7. The encoder is the servo clock: each /encoder sample is answered at once with one
/velocity_command (the command is brought to the encoder's time with its rate). A watchdog timer
covers the missing-input cases:

* no /pointing_command for `command_timeout_s`: HOLD where the antenna can stop (the encoder
  position of that moment plus its braking distance, `core.controller.stopping_point_deg`);
* no /encoder for `encoder_timeout_s`: command zero rate and report ERROR; when the encoder comes
  back the controller re-initializes from it (bumpless); a loss while holding keeps the held
  position (the hold is not moved by a glitch of the encoder).

Gains and switches are ROS parameters (`ros2 param set /position_controller kp 0.8`): validated in
the on-set callback (negative, NaN, ki above 0.25 kp^2 of eq 7.10 with `ki_guard`), applied at the
next tick bumplessly (the integrator absorbs the change).

Topics
  sub /pointing_command  antenna_interfaces/PointingCommand  deg, deg/s
  sub /encoder           antenna_interfaces/EncoderState     deg
  sub /pointing_correction antenna_interfaces/PointingCorrection  mdeg, added to the command:
                         the latest correction of each source (rf_sensor scan offsets and RF
                         beam loop, tlc_lookup), az += az + xel/cos(el), el += el; a source
                         silent for correction_timeout_s is dropped
  sub /wind_disturbance  antenna_interfaces/WindDisturbance  mean wind speed for the wind stow
  pub /velocity_command  antenna_interfaces/VelocityCommand  deg/s, one per encoder sample
  pub /servo_state       antenna_interfaces/ServoState       per encoder sample
  pub /diagnostics       diagnostic_msgs/DiagnosticArray     1 Hz, and at once on encoder loss

Lock-step (`lockstep:=true`): sim time; the answer to the /encoder sample of tick t waits until
the inputs named in `lockstep_wait_for` (pointing_command, correction sources such as
rf_sensor, tlc_lookup, and wind_disturbance for the wind stow) delivered their message
stamped t; timeouts count in sim time.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import os
import time

from antenna_interfaces.msg import (EncoderState, PointingCommand, PointingCorrection, ServoAxis,
                                    ServoState, VelocityCommand, WindDisturbance)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core.hinf import HINF_DEFAULT_WEIGHTS
from antenna_pointing.core.lqg import BOOK_FIG8_17_WEIGHTS as LQG_W
from antenna_pointing.core.model_prep import (design_model_builtin, load_design_model,
                                              resample_design_model, same_file)
from antenna_pointing.core.drive import Dither
from antenna_pointing.core.pid import NODE_PARAMS as PID_NODE_PARAMS
from antenna_pointing.core.switching import (CONTROLLER_TYPES, ControllerBank,
                                             FILE_SCHEDULE_REASON, ElevationModels,
                                             design_in_worker, gain_report,
                                             warm_up, worker_init)
from antenna_pointing.core.ident import IDENT_MODES, WhiteNoiseParams, WhiteNoiseTest
from antenna_pointing.core.stow import STOW, StowParams, WindStow
from antenna_pointing.core.controller import (braking_reference, cpp_overshoot_warning,
                                              stopping_point_deg)
from antenna_pointing.nodes.common import guard_sim_time, helper_node, stamp_reason, stow_elevation
from antenna_pointing.nodes.common import correction_timeout_reason, stream_timeout_reason
from antenna_pointing.nodes.common import (diagnostics_timer, encoder_sample_key,
                                            feedback_reclassified, live_corrections_deg,
                                            servo_timer)
from antenna_pointing.nodes.common import (LOCKSTEP_PARAM, SCHEDULING_PARAMS, dropped_stale_sample,
                                           offer_encoder,
                                           all_finite,
                                           command_reject_reason, DiagnosticState, InputGuard,
                                           lockstep_wait_param, LockstepGate, ParameterBridge,
                                           ParamSpec, parse_wait_for, position_reject_reason,
                                           publish_diagnostics, run_node, stamp_to_ns, stamp_to_s,
                                           StartupError, take_pending, ThreadScheduling,
                                           use_sim_time)

NODE_NAME = 'position_controller'
#: without the CPP, a HOLD brakes to its hold point at this fraction of accel_limit_deg_s2:
#: the controller's margin to correct (at the whole limit the stop overshot by 7.5 mdeg)
BRAKE_FRACTION = 0.9

CONTROLLER_PARAMS = [
    ParamSpec('kp', 0.6, 'Proportional gain kp of the PI controller (eq 7.1), 1/s.',
              min=0.0, max=100.0),
    ParamSpec('ki', 0.06, 'Integral gain ki of the PI controller (eq 7.1), 1/s^2; '
              'with ki_guard it must not exceed the critical 0.25 kp^2 (eq 7.10).',
              min=0.0, max=1000.0),
    ParamSpec('kaw', 2.0, 'Anti-windup gain kaw, G_aw = kaw/s (eq 11.8); dt kaw ki must stay '
              'below 2 with the integral gain in use (PI, PID or the LQG / H-inf design k_i), '
              'else the saturated integrator diverges.', min=0.0, max=1000.0),
    ParamSpec('feedforward', True, 'Add the command rate to the velocity command (Ch. 7.5); '
              'not the rate of the feedback part of a /pointing_correction (feedback_*: the '
              'monopulse loop\'s correction).'),
    ParamSpec('antiwindup', True, 'Anti-windup feedback of uo - u into the integral (Fig. 11.11).'),
    ParamSpec('cpp', True, 'Command preprocessor in front of the controller (Fig. 11.1).'),
    ParamSpec('cpp_ko', 0.88, 'CPP constant gain ko of ki = ko + kv exp(-beta|e|) (eq 11.7); '
              'must be > 0 (the gain for large errors: at 0 a large step stalls, eq 11.6). '
              'dt (cpp_ko + cpp_kv) < 2 is only the linear stability (eq 11.6): above 1 the '
              'small-error transient oscillates (alpha = 1 - dt k < 0, eq 11.6) and steps '
              'overshoot, and above the no-overshoot bound v_max/D(v_max) (D: the discrete stop '
              'from v_max at the CPP\'s acceleration limit, ~2 a/(v_max + a dt); 0.892 at 0.36 '
              'deg/s^2, 0.8 deg/s, 50 Hz; book: 0.88, Fig. 11.5) large steps overshoot and '
              'limit-cycle (Fig. 11.4-11.5): allowed, WARN on /diagnostics.',
              min=0.0, max=100.0),
    ParamSpec('cpp_kv', 5.0, 'CPP variable gain kv (eq 11.7). A gain k(e) = ko + kv '
              'exp(-beta e) whose u = k(e) e takes longer than e to stop at the acceleration '
              'limit anywhere below the cruise (the discrete stop, a dt a tick; book values '
              'within it) overshoots large steps too: allowed, WARN on /diagnostics (kv 20 or '
              'beta 5: 0.2 deg on 10 deg).',
              min=0.0, max=100.0),
    ParamSpec('cpp_beta', 20.0, 'CPP error exponential beta, 1/deg (eq 11.7); see cpp_kv for '
              'the no-overshoot WARN.', min=0.0, max=10000.0),
    ParamSpec('cpp_accel_fraction', 0.9, 'CPP acceleration limit as a fraction of '
              'accel_limit_deg_s2 (book: 90%).', min=0.01, max=1.0),
    ParamSpec('rate_limit_deg_s', 0.8, 'Velocity-command rate limit (Fig. 3.7), deg/s; a cut '
              'below the present rate is reached at the acceleration limit, not in one tick.',
              min=1e-6, max=20.0),
    ParamSpec('accel_limit_deg_s2', 0.4, 'Velocity-command acceleration limit (Fig. 3.7), '
              'deg/s^2.', min=1e-6, max=50.0),
    ParamSpec('ki_guard', True, 'Reject ki above the critical integral gain 0.25 kp^2 (eq 7.10).'),
    ParamSpec('design_worker_at_start', True, 'Start the LQG/H-inf design worker process (and '
              'build its design models) at start-up, so that the first design after a switch '
              'to lqg/hinf or a weight change waits for no process start (about 3 s of CPU and '
              '100 MB); false: started at the first design (a PI/PID-only station).',
              read_only=True),
    ParamSpec('design_timeout_s', 60.0, 'An LQG/H-inf design (in the worker process) taking '
              'longer than this is abandoned, its worker stopped and the change refused with '
              'the reason; the running controller stays (a hung worker held the parameter '
              'thread for good). A worker that died is replaced and the design tried again.',
              min=1.0, max=3600.0),
    ParamSpec('stability_guard', True, 'Reject PI (kp, ki) and PID (pid_*) gains under which '
              'the position loop around the design model (design_model) is unstable (e.g. kp '
              '1.6 on the 34-m, Fig. 7.7); false runs them anyway. The check is as good as the '
              'design model (with single_loop: the same antenna without its velocity loop).'),
    ParamSpec('single_loop', False, 'Single-loop control (Ch. 10, Fig. 10.1b): the plant runs '
              'without its velocity loop (velocity_loop_plant velocity_loop false) and the '
              'output is the drive torque command. Only controller_type pid, with cpp true, '
              'feedforward false and pid_d_on_measurement false: the preprocessed command '
              'carries the rate and acceleration limits and the soft-limit braking, the output '
              'is clipped to +-accel_limit_deg_s2 (the torque of the rated acceleration, unit '
              'inertia); the stability guard checks the design model without the velocity loop '
              '(rigid, dsn34m). Set at start.', read_only=True),
]
LOCKSTEP_INPUTS = ('pointing_command', 'rf_sensor', 'tlc_lookup', 'wind_disturbance')
# /servo_state writer history, in ticks: 20 s at 50 Hz, about 3 s of lock-step at its ~7x real
# time. A reliable KEEP_LAST writer drops the oldest unacknowledged sample when it is full, so
# this is how long a recorder may stall without losing a tick of a white-noise test (Ch. 3).
SERVO_STATE_DEPTH = 1000
NODE_PARAMS = [
    LOCKSTEP_PARAM,
    lockstep_wait_param('pointing_command', 'pointing_command; correction sources rf_sensor, '
                        'tlc_lookup; wind_disturbance, for the wind stow'),
    ParamSpec('controller_type', 'pi', 'Position controller: pi (PI + feedforward, Ch. 7), '
              'lqg (tracking LQG, Ch. 8), hinf (tracking H-infinity, Ch. 9), pid (PID, eq 10.2: '
              'the LP position loop of Ch. 8.5.5, and with single_loop true the single-loop '
              'control of Ch. 10); switched at runtime bumplessly.', choices=CONTROLLER_TYPES),
    ParamSpec('design_model', 'dsn34m', 'Design model of lqg/hinf and the model the stability '
              'guard checks every type on; must be the plant\'s (its /encoder model; else '
              'nothing is commanded, LOOP_MISMATCH): dsn34m '
              '(the 34-m velocity loop of Ch. 2, reduced to 13 states, Ch. 4), lmt50m (the LMT '
              'PI velocity loop, Ch. 8.5.3), lmt50m_lqg (the LMT LQG velocity loop, Ch. 8.5.5: '
              'plant velocity_controller lqg), rigid (the rigid antenna, Ch. 10), or file '
              '(design_model_file_az/_el, e.g. from identification).',
              choices=('dsn34m', 'lmt50m', 'lmt50m_lqg', 'rigid', 'file'), read_only=True),
    ParamSpec('design_model_file_az', '', 'Design model file (.npz/.json) of the azimuth axis '
              '(a file labelled for EL is refused; an unlabelled one is taken).',
              read_only=True),
    ParamSpec('design_model_file_el', '', 'Design model file (.npz/.json) of the elevation axis '
              '(a file labelled for AZ is refused; an unlabelled one is taken).',
              read_only=True),
    ParamSpec('servo_rate_hz', 50.0, 'Servo rate of the controller (dt = 1/servo_rate_hz); '
              'must match the plant encoder rate. It must also exceed (cpp_ko + cpp_kv) / 2, '
              '2.94 Hz with the book\'s CPP gains, even with cpp false (eq 11.6: the CPP '
              'is kept ready to switch on), and ki kaw / 2 with anti-windup.',
              min=1.0, max=1000.0, read_only=True),
    ParamSpec('command_timeout_s', 0.5, 'Hold position when no pointing command arrived for '
              'this long. Must be at least two servo periods: trajectory_predict publishes at '
              'the servo rate on its own timer, and a shorter one holds between two of its '
              'commands.', min=0.01, max=60.0),
    ParamSpec('encoder_timeout_s', 0.03, 'Command zero rate and report ERROR when no encoder '
              'sample arrived for this long (checked every quarter servo period: default 1.5 '
              'periods at 50 Hz, so the loss is acted on within 1.75 ticks, 2 with timer '
              'jitter). Must be at least 1.25 servo periods: a shorter one sees every sample '
              'late.', min=0.005,
              max=10.0),
    ParamSpec('correction_timeout_s', 2.0, 'A /pointing_correction source silent for this '
              'long no longer corrects the command. Must be at least two servo periods: '
              'tlc_lookup and rf_sensor publish at the servo rate, and a shorter one expires '
              'their corrections between two of their messages.', min=0.01, max=3600.0),
    ParamSpec('max_correction_mdeg', 500.0, 'Corrections beyond this magnitude are dropped '
              'as bad input (per source; at most 8 live sources are summed, a 9th is dropped).',
              min=0.0, max=100000.0),
    ParamSpec('az_min_deg', -270.0, 'Azimuth soft limit (cable wrap), deg.', min=-720.0, max=720.0),
    ParamSpec('az_max_deg', 270.0, 'Azimuth soft limit (cable wrap), deg.', min=-720.0, max=720.0),
    ParamSpec('el_min_deg', 0.0, 'Elevation soft limit, deg.', min=-90.0, max=180.0),
    ParamSpec('el_max_deg', 90.0, 'Elevation soft limit, deg.', min=-90.0, max=180.0),
    ParamSpec('soft_limit_braking', 0.5, 'Brake ahead of the soft limits: the rate toward a '
              'limit is held to what can stop in the distance d left, v t_r + v^2/(2 a) <= d, '
              'a this fraction of accel_limit_deg_s2, so the antenna stops at the limit '
              'instead of overshooting it (every controller type; 0 = off: only the command '
              'is clamped).', min=0.0, max=1.0),
    ParamSpec('soft_limit_reaction_s', 0.1, 'Reaction time t_r of the soft-limit braking: the '
              'antenna may go on for this long after a command (a late answer, a stalled '
              'controller); for a PID and a PI without CPP the velocity loop lag, two periods of '
              'the design model\'s lowest lightly damped mode (at most 2 s), is added to it.',
              min=0.0, max=10.0),
    ParamSpec('wind_timeout_s', 5.0, 'Wind data (/wind_disturbance) older than this are stale: '
              'WARN on /diagnostics, and a wind stow is not released until fresh data have '
              'stayed calm for stow_release_hold_s. Must be at least two servo periods and '
              'exceed the wind\'s sample period (1 / wind_disturbance output_rate_hz, default '
              '50 Hz: 0.02 s; 1 s at its 1-Hz minimum): a shorter one takes the wind for stale '
              'between two of its samples.', min=0.02, max=3600.0),
]
MODEL_BASED_PARAMS = [
    ParamSpec('lqg_q_i', LQG_W['q_i'], 'LQG weight of the integral of the servo error '
              '(eq 8.23-8.26; Fig. 8.17: 3).', min=0.0, max=1e9),
    ParamSpec('lqg_q_p', LQG_W['q_p'], 'LQG weight of the servo error / position (Fig. 8.17: 10).',
              min=0.0, max=1e9),
    ParamSpec('lqg_q_f', list(LQG_W['q_f']), 'LQG weights of the flexible modes, lowest '
              'frequency first (Fig. 8.17: q_f1 = 5, others 0); real poles below the '
              'fundamental come last, after the modes, in the built-in models (lmt50m: 4 '
              'modes, then its two real poles, 0.18 and 1.21 Hz AZ, 0.26 and 1.13 Hz EL) and in '
              'an identified one '
              '(design_model file from identify), so q_f1 is the fundamental\'s (audit '
              'helper-135, M2; helper-160, F4).', min=0.0, max=1e9),
    ParamSpec('lqg_el_separate', False, 'Design the EL axis with its own weights lqg_el_q_i, '
              'lqg_el_q_p, lqg_el_q_f (true) or with the lqg_q_* of AZ (false); the axes have '
              'their own inertias and modes (the LMT of Table 8.3 is tuned per axis).'),
    ParamSpec('lqg_el_q_i', LQG_W['q_i'], 'EL LQG weight of the integral of the servo error (with '
              'lqg_el_separate).', min=0.0, max=1e9),
    ParamSpec('lqg_el_q_p', LQG_W['q_p'], 'EL LQG weight of the servo error (with '
              'lqg_el_separate).', min=0.0, max=1e9),
    ParamSpec('lqg_el_q_f', list(LQG_W['q_f']), 'EL LQG weights of the flexible modes (with '
              'lqg_el_separate).', min=0.0, max=1e9),
    ParamSpec('lqg_r', 1.0, 'LQG control weight R.', min=1e-9, max=1e9),
    ParamSpec('lqg_w', 1.0, 'LQG measurement-noise covariance W.', min=1e-12, max=1e9),
    ParamSpec('lqg_v_equals_q', True, 'Estimator process noise V = Q (Ch. 8.4.1); false: '
              'V = diag(lqg_v_p, lqg_v_f).'),
    ParamSpec('lqg_v_p', 1.0, 'Estimator process noise of the position state when '
              'lqg_v_equals_q is false.', min=0.0, max=1e12),
    ParamSpec('lqg_v_f', [0.0], 'Estimator process noise per flexible mode, lowest frequency '
              'first (missing = 0), when lqg_v_equals_q is false.', min=0.0, max=1e12),
    ParamSpec('lqg_v_u', 0.0, 'Estimator process noise of a white disturbance at the velocity '
              'input, added as v_u B B^T (eq 8.1; wind model 3, eq 5.39): the estimator then '
              'tracks the flexible modes wind excites. 0 = the book\'s V = Q.', min=0.0, max=1e12),
    ParamSpec('hinf_q_i', float(HINF_DEFAULT_WEIGHTS['q_i']), 'H-inf weight of the integral of '
              'the servo error (Ch. 9.4).', min=0.0, max=1e9),
    ParamSpec('hinf_q_p', float(HINF_DEFAULT_WEIGHTS['q_p']), 'H-inf weight of the servo error.',
              min=0.0, max=1e9),
    ParamSpec('hinf_q_f', [float(x) for x in HINF_DEFAULT_WEIGHTS['q_f']], 'H-inf weights of the '
              'flexible modes, in the order of lqg_q_f (the fundamental first).', min=0.0,
              max=1e9),
    ParamSpec('hinf_el_separate', False, 'Design the EL axis with its own H-inf weights '
              'hinf_el_q_i, hinf_el_q_p, hinf_el_q_f (true) or with the hinf_q_* of AZ (false).'),
    ParamSpec('hinf_el_q_i', float(HINF_DEFAULT_WEIGHTS['q_i']), 'EL H-inf weight of the '
              'integral of the servo error (with hinf_el_separate).', min=0.0, max=1e9),
    ParamSpec('hinf_el_q_p', float(HINF_DEFAULT_WEIGHTS['q_p']), 'EL H-inf weight of the servo '
              'error (with hinf_el_separate).', min=0.0, max=1e9),
    ParamSpec('hinf_el_q_f', [float(x) for x in HINF_DEFAULT_WEIGHTS['q_f']], 'EL H-inf weights '
              'of the flexible modes (with hinf_el_separate).', min=0.0, max=1e9),
    ParamSpec('hinf_r', 1.0, 'H-inf control weight.', min=1e-9, max=1e9),
    ParamSpec('hinf_w', 1.0, 'H-inf measurement-noise weight.', min=1e-12, max=1e9),
    ParamSpec('hinf_b1_gain', 1.0, 'Scale of the disturbance input B1 (wind filter at the '
              'natural frequencies, Ch. 9.4).', min=1e-9, max=1e9),
    ParamSpec('hinf_gamma_factor', 1.5, 'gamma = factor x the smallest gamma for which the '
              'Riccati conditions hold (bisection, eq 9.5-9.12); a design parameter, not a '
              'certified bound: near factor 1 the built controller\'s closed-loop norm exceeds '
              'gamma by up to ~7 % (it integrates the measured error, a current estimator of the '
              'plant part), from 1.1 it stays below.', min=1.0001, max=1e6),
    ParamSpec('hinf_worst_case', True, 'The central H-inf estimator with the worst-case '
              'disturbance term rho^-2 B1 B1^T S x_hat (eq 9.9, the book); false drops it '
              '(an observer of the plant alone, separation principle).'),
    ParamSpec('az_schedule_step_deg', 0.0, 'AZ gain schedule of lqg/hinf by elevation (the AZ '
              'structure changes with elevation, Ch. 3.2.4): 0 off, one AZ design on the 45-deg '
              'model (the default H-inf then reaches |z| 1.0027 at 90 deg EL on the '
              'elevation-dependent plant); else one AZ design at the centre of each band no '
              'wider than this over 0-90 deg EL (30: at 15, 45 and 75 deg), each checked on the '
              'elevation-dependent velocity loop over its band and refused with the reason if '
              'it does not stabilize it, switched with a bumpless hand-over where the elevation '
              'leaves a band. design_model dsn34m only; for the plant with '
              'az_elevation_dependent true. /servo_state reports az_design_el_deg.',
              min=0.0, max=90.0),
    ParamSpec('az_schedule_hysteresis_deg', 1.0, 'The AZ design in use is kept this far beyond '
              'the edges of its band (az_schedule_step_deg), so that an antenna on an edge does '
              'not switch back and forth (0 chattered: 5000 hand-overs in 10 000 noisy ticks on '
              'an edge); below half the step.', min=0.1, max=5.0),
]
MODEL_BASED_PARAMS += [ParamSpec(n, d, desc + '.', min=lo, max=hi)
                       for n, d, desc, lo, hi in PID_NODE_PARAMS]
DITHER_PARAMS = [
    ParamSpec('dither_enabled', False, 'Velocity dither added to the AZ velocity command against '
              'dry friction at low rates (eq 11.15, Ch. 11.2.2). It passes the plant\'s rate and '
              'acceleration limiter: at the 34-m 0.4 deg/s^2 a 10-Hz, 0.18-deg/s dither is cut '
              'down and does not help (scenario fig11_17_dither); use velocity_loop_plant '
              'dither_enabled (after the limiter) or a higher accel_limit_deg_s2, which then '
              'runs the motors at ~110 A, 22x their 5.05-A rating, as the plant-side one does '
              '(a WARN of velocity_loop_plant with the nonlinear drive). Near a soft '
              'limit it fades, so that the command plus its amplitude stays inside the braking '
              'envelope.'),
    ParamSpec('dither_amplitude_deg_s', 0.18, 'Dither amplitude d_o, deg/s (Green Bank: 0.18).',
              min=0.0, max=10.0),
    ParamSpec('dither_frequency_hz', 10.0, 'Dither frequency, Hz; below half the servo rate '
              '(the Green Bank 30 Hz needs a faster servo, or the plant-side dither).',
              min=0.01, max=500.0),
]
DITHER_KEYS = {'dither_enabled': 'enabled', 'dither_amplitude_deg_s': 'amplitude_deg_s',
               'dither_frequency_hz': 'frequency_hz'}
STOW_PARAMS = [
    ParamSpec('stow_enabled', True, 'Wind stow: drive to the stow position above '
              'stow_wind_speed_m_s and refuse to track until released.'),
    ParamSpec('stow_wind_speed_m_s', 20.0, 'Mean wind speed that engages the stow (20 m/s = '
              '72 km/h, the 34-m operating limit).', min=0.0, max=100.0),
    ParamSpec('stow_release_wind_speed_m_s', 15.0, 'The wind must stay below this speed '
              '(above 0, lower than the stow speed) ...', min=0.0, max=100.0),
    ParamSpec('stow_release_hold_s', 600.0, '... for this long before tracking is allowed '
              'again, observed: the calm period starts over at a gap between wind samples of '
              'more than a tenth of it (at least 2 s, or 1.5x the stream\'s own spacing; at '
              'most wind_timeout_s), or when time goes back.',
              min=0.0, max=86400.0),
    ParamSpec('stow_el_deg', 90.0, 'Stow elevation (zenith); azimuth stays where it was. A '
              'stow goes to it held to el_min_deg..el_max_deg (never refused; /diagnostics '
              'WARN while it is outside).',
              min=-90.0, max=180.0),
]
IDENT_PARAMS = [
    ParamSpec('ident_mode', 'off', 'White-noise test (Ch. 3.1): open_loop (Fig. 3.2: the tested '
              'axis gets offset + noise as its velocity command, position loop open) or '
              'closed_loop (Fig. 3.3: noise added to the controller output, the axis follows a '
              'ramp at the offset rate); the antenna is first brought to ident_el_deg. Setting '
              'it (re)starts a test, built at the next tick from all the ident_* set by then '
              '(those given with it, before or after it, in one request or not); off returns '
              'to the pointing commands. The other ident_* set while a test positions or runs '
              'are taken for the next test: the running one keeps the values it started with '
              '(logged and on /diagnostics, ident_held: "takes effect at the next test"; set '
              'ident_mode again to restart with them). A soft-limit change during a test is '
              "judged on the running test's elevation; a held ident_el_deg set outside the "
              'limits is refused, and one a limit change leaves out is named in ident_held '
              '(ident_mode is refused until it is set inside). A wind stow or an '
              'encoder loss ends a test (ident_phase DONE, ident_reason on /diagnostics says '
              'why; it then holds). Record /servo_state and identify: antenna-pointing '
              'identify FILE.mcap.', choices=IDENT_MODES, acts_when_set=True),
    ParamSpec('ident_axis', 'el', 'Axis under test.', choices=('az', 'el')),
    ParamSpec('ident_amplitude_deg_s', 0.005, 'Noise standard deviation, deg/s. The test signal '
              'goes around the controller\'s limiter; where a noise step is beyond what the '
              'acceleration limit allows in one servo tick (accel_limit_deg_s2, or the plant\'s '
              'lower one on /encoder, / servo_rate_hz: 0.008 deg/s for 0.4 deg/s2 at 50 Hz), '
              'the drives\' limiter (the plant\'s limits_enabled) clips it: a nonlinear test '
              'whose recorded velocity command is not what the drive applied (lower coherence). '
              'At 50 Hz about 15 % of the ticks are clipped at 0.005, 40 % at 0.01; a typical '
              'step (sqrt(2) times it) beyond the one-tick step is logged and on /diagnostics '
              'when a test starts and when the limits change during it. The book asks for a '
              'noise above the disturbances and at least 5 % of the maximum (Ch. 3.1.2): 5 % '
              'of the 0.8 deg/s rate limit, 0.04 deg/s, would need about 2.8 deg/s2 at 50 Hz '
              'against the 0.4 limit, so the default stays near the one-tick step.',
              min=1e-6, max=0.5),
    ParamSpec('ident_offset_deg_s', 0.008, 'Velocity offset, deg/s (about 1 % of the maximum '
              'rate, Ch. 3.1.3).', min=-0.5, max=0.5),
    ParamSpec('ident_rate_hz', 30.0, 'Rate at which the noise is drawn (held in between; book '
              '30 Hz). The record is sampled at the servo rate (servo_rate_hz 30 for the '
              'book\'s sampling, on both nodes; the plant\'s internal_rate_hz then a multiple '
              'of 30, e.g. 900).', min=1.0, max=1000.0),
    ParamSpec('ident_duration_s', 600.0, 'Test length, s.', min=1.0, max=86400.0),
    ParamSpec('ident_el_deg', 45.0, 'Elevation of the test, deg (Ch. 3.2.4: azimuth models at '
              'several elevations).', min=0.0, max=90.0),
    ParamSpec('ident_seed', 0, 'Seed of the test noise.', min=0, max=2**31 - 1),
]
IDENT_KEYS = {p.name: p.name[len('ident_'):] for p in IDENT_PARAMS}


def ident_params(values: dict) -> WhiteNoiseParams:
    return WhiteNoiseParams(**{IDENT_KEYS[k]: values[k] for k in IDENT_KEYS})


STOW_KEYS = {'stow_enabled': 'enabled', 'stow_wind_speed_m_s': 'stow_speed_m_s',
             'stow_release_wind_speed_m_s': 'release_speed_m_s',
             'stow_release_hold_s': 'release_hold_s'}
CONTROL_KEYS = tuple(s.name for s in CONTROLLER_PARAMS + MODEL_BASED_PARAMS) + \
    ('controller_type',)
#: parameters of the limiters' soft-limit braking (RateAccelLimiter.set_position_limits)
SOFT_LIMIT_KEYS = ('az_min_deg', 'az_max_deg', 'el_min_deg', 'el_max_deg', 'soft_limit_braking',
                   'soft_limit_reaction_s')


#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = (CONTROLLER_PARAMS + NODE_PARAMS + MODEL_BASED_PARAMS + DITHER_PARAMS + STOW_PARAMS
              + IDENT_PARAMS + SCHEDULING_PARAMS)

#: Live /pointing_correction sources summed at most (rf_sensor, tlc_lookup, a pointing model,
#: ...): each is bounded by max_correction_mdeg, and so is their number, hence their sum.
MAX_CORRECTION_SOURCES = 8


def ident_el_reason(v: dict, el_deg: float | None = None, whose: str = '') -> str | None:
    """Why the white-noise test of parameters ``v`` can never reach ``ident_el_deg``, else
    None: it is not strictly inside the elevation soft limits. The reference was clamped to
    the limit and the test waited for its elevation for ever (audit helper-80, L1); at the
    limit itself it stopped after 0.12 s (review helper-83). ``el_deg``, if given, is the
    elevation judged instead of ``v['ident_el_deg']`` (a running test's own), and ``whose``
    says whose it is, in the reason (review helper-154, F1)."""
    el = v['ident_el_deg'] if el_deg is None else el_deg
    if v['el_min_deg'] < el < v['el_max_deg']:
        return None
    return (f"{whose or 'ident_el_deg'} {el:g} not inside the elevation soft limits "
            f"[{v['el_min_deg']:g}, {v['el_max_deg']:g}]: the test could never reach its "
            'elevation')


def ident_clip_warning(v: dict, dt_s: float, whose: str = '') -> str:
    """Why the white-noise test of parameters ``v`` will be clipped by an acceleration limit
    (its typical noise step, sqrt(2) ``ident_amplitude_deg_s``, beyond what
    ``accel_limit_deg_s2`` allows in one servo tick ``dt_s``), else ''. The test signal
    goes around the controller's limiter, and the drives' own limiter (the plant's
    ``limits_enabled``) then clips it: a nonlinear test whose recorded command is not what
    the drive applied (default amplitude 0.01 at 50 Hz: 40 % of the ticks clipped, coherence
    0.85, 3.7 dB off; audit helper-80, M1). ``v['accel_limit_deg_s2']`` is the limit in use
    (the node's :meth:`PositionControllerNode._limits_in_use`); ``whose``, if given, is said
    after it (e.g. the plant's)."""
    step = math.sqrt(2.0) * v['ident_amplitude_deg_s']
    allowed = v['accel_limit_deg_s2'] * dt_s
    if step <= allowed:
        return ''
    whose = f' ({whose})' if whose else ''
    return (f'the typical noise step {step:.4g} deg/s is beyond the {allowed:.4g} deg/s the '
            f"acceleration limit {v['accel_limit_deg_s2']:g} deg/s2{whose} allows in one servo "
            "tick: with the drives' limits on the test is clipped (nonlinear; lower coherence); "
            f'ident_amplitude_deg_s <= {allowed / math.sqrt(2.0):.2g} keeps the typical step '
            'inside (its larger steps are still clipped: about 15 % of the ticks at 0.005 '
            'deg/s and 50 Hz)')


class PositionControllerNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self._staged = None              # gains designed in the parameter thread
        self.apply_fault = None          # (keys, why) a parameter change did not go in
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        self.dt_s = 1.0 / v['servo_rate_hz']
        try:
            self.bank = ControllerBank(self.dt_s, v, self._design_model, self._designer,
                                       self._elevation_models)
            self._apply_soft_limits()
            self.stow = WindStow(StowParams(**{STOW_KEYS[k]: v[k] for k in STOW_KEYS}))
            self.dither = Dither(sample_rate_hz=v['servo_rate_hz'],
                                 **{DITHER_KEYS[k]: v[k] for k in DITHER_KEYS})
        except (ValueError, OSError) as exc:
            raise StartupError(str(exc)) from exc
        self.wind_speed_m_s: float | None = None
        self.wind_rx_s: float | None = None
        self.no_wind_since_s: float | None = None     # the first report without wind data
        self.clamped_axes: tuple[str, ...] = ()   # axes whose command the soft limits clamp
        self.nonfinite_outputs = 0      # velocity commands replaced by zero (not finite)
        self.nonfinite_at_s: float | None = None     # the last one (ERROR for 10 s)
        self.ident: WhiteNoiseTest | None = None
        self._ident_restart = v['ident_mode'] != 'off'
        self.corrections: dict[str, tuple[float, float, float, float]] = {}  # src -> az, el, xel, t
        self.feedback_corrections: dict[str, tuple[float, float, float, float]] = {}  # their
        # feedback parts (PointingCorrection feedback_*: the RF loop's, not fed forward)
        self._fb_sources: frozenset = frozenset()     # the live ones at the last TRACK tick
        self._fb_reclassified = False                 # a source moved a part into/out of them
        self.stow_az = 0.0
        self.stowed_at_tick = False     # the stow state the servo tick last acted on
        self._engagements_acted = 0     # the stow engagements it acted on
        self.wind_unawaited = False     # lock-step: wind samples come, not awaited
        self.guard = InputGuard(self)
        self.cmd: PointingCommand | None = None
        self.cmd_rx_s: float | None = None
        self.enc_rx_s: float | None = None
        self.watchdog_s: float | None = None   # when the encoder watchdog last ran
        self.watchdog_defer_until_s = -1.0
        self.watchdog_deferrals = 0
        self.watchdog_stalls = 0     # the watchdog woke more than two of its periods late
        self.zero_sent_s = -1.0
        self.initialized = False     # controller state taken from the encoder
        self.encoder_lost = False    # zero rate commanded while the encoder was missing
        self.loop_mismatch = None    # why the plant is not of this controller's kind (or None)
        self.loop_mismatch_samples = 0
        self.plant_limits = (0.0, 0.0)   # the plant's drive limiters (EncoderState; 0 unknown)
        #: source -> (time, size) of its last correction dropped for its size
        self.oversized_corrections: dict[str, tuple[float, float]] = {}
        self.mode_before_loss = None  # the mode an encoder loss interrupted
        self.mode = 'HOLD'
        self.hold_az = self.hold_el = 0.0
        self.brake_ref = None        # without the CPP: the braking curve to the hold point
        self.hold_cpp = True         # the CPP setting the hold was planned with
        self.ticks = 0
        self.encoder_losses = 0
        self.final_limits = (0, 0)      # the plant's final limit switches, from /encoder
        self.loss_detected_after_s = float('nan')   # last encoder sample -> zero rate + ERROR
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        # The servo entities live on a companion node spun by its own executor thread
        # (run_node): this node keeps the parameters, whose on-set callback may wait for an
        # LQG/H-inf design (15-500 ms, in a worker process) without delaying a servo tick.
        # The companion is a hidden node (leading underscore) with the same topics.
        self.servo_node = helper_node('_' + NODE_NAME + '_servo')
        guard_sim_time(self.servo_node, self.params.values['lockstep'])
        sn = self.servo_node
        self.pub_cmd = sn.create_publisher(VelocityCommand, 'velocity_command', qos)
        # deep history (SERVO_STATE_DEPTH ticks): a recorder falling behind (lock-step runs at
        # several times real time) still gets every tick of a white-noise test
        self.pub_state = sn.create_publisher(ServoState, 'servo_state',
                                             QoSProfile(depth=SERVO_STATE_DEPTH,
                                                        reliability=ReliabilityPolicy.RELIABLE))
        self.pub_diag = sn.create_publisher(DiagnosticArray, 'diagnostics', 10)
        sn.create_subscription(PointingCommand, 'pointing_command', self._on_command, qos)
        self.enc_sub = sn.create_subscription(EncoderState, 'encoder', self._on_encoder, qos)
        sn.create_subscription(WindDisturbance, 'wind_disturbance', self._on_wind, 10)
        sn.create_subscription(PointingCorrection, 'pointing_correction', self._on_correction,
                               qos)
        self.lockstep = v['lockstep']
        self.lock_now_s = 0.0
        self.lock_seen_s = 0.0
        self.cmd_ns = -1                # lock-step: the stamp of the command held
        self.unawaited_sources: set[str] = set()   # lock-step: correction sources not awaited
        self.last_enc_ns = 0            # stamp of the last encoder sample answered (real time),
        #                                 at most the clock of its arrival
        self.last_enc_stamp_ns = 0      # its stamp itself (an exact duplicate of it is dropped)
        self.last_enc_key = None        # its encoder_sample_key (tick first), real time
        self.last_enc_steady_s = 0.0    # its arrival on the steady clock (_steady_s)
        if self.lockstep:
            self.gate = LockstepGate(parse_wait_for(v['lockstep_wait_for'], LOCKSTEP_INPUTS))
            self.gate.on_restart = self._lockstep_restart
            use_sim_time(self, sn)
        self._restart_stash = collections.deque(maxlen=8)   # (_stash_for_restart)
        self.ident_warning = ''         # why the running white-noise test is clipped
        self.ident_held = ''            # the ident_* set for the next test, not the running one
        self.ident_warning_limits = None  # the drive limits in use it was judged with
        self.ident_hold_at_encoder = False  # an encoder loss ended the test: hold at return
        # (loss seen <= 1.75 ticks + jitter; steady clock in real time: audit helper-126, F1)
        servo_timer(sn, 0.25 * self.dt_s, self._watchdog, self.lockstep)
        diagnostics_timer(sn, self._diagnostics)
        if v['design_worker_at_start']:
            self._design_pool()
        names, values = gain_report(self.bank.axes['az'], self.bank.axes['el'])
        self.get_logger().info(f'{self.bank.kind} position loop at {v["servo_rate_hz"]:g} Hz: '
                               + ', '.join(f'{n}={x:g}' for n, x in zip(names, values)))

    def _designer(self, kind: str, values: dict):
        """LQG/H-inf designs run in a worker process: a Python thread would hold this
        process's GIL and delay the servo callbacks for the 15-500 ms of a design.

        A worker that died (killed, out of memory) is replaced and the design tried once more
        (a broken pool refused every later design until the node restarted); a design that
        takes longer than `design_timeout_s` is abandoned, its worker stopped, and the change
        refused (a stopped worker held the parameter thread, and every parameter request
        behind it, for good). Either way the running controller stays."""
        from concurrent.futures import TimeoutError as FutureTimeout
        from concurrent.futures.process import BrokenProcessPool
        plain = {k: (list(x) if isinstance(x, (list, tuple)) else x) for k, x in values.items()}
        timeout_s = self.params.values['design_timeout_s']
        for attempt in (1, 2):
            try:
                future = self._design_pool().submit(design_in_worker, kind, plain,
                                                    self._model_source(), self.dt_s)
                return future.result(timeout=timeout_s)
            except BrokenProcessPool:
                self._drop_design_pool()
                self.get_logger().warning(f'the design worker died (attempt {attempt}): '
                                          'a new one')
                if attempt == 2:
                    raise ValueError('the design worker died twice: design refused, the '
                                     'running controller stays') from None
            except FutureTimeout:
                self._drop_design_pool()
                raise ValueError(f'the {kind} design took longer than {timeout_s:g} s: '
                                 'abandoned (worker stopped), the running controller '
                                 'stays') from None

    def _drop_design_pool(self) -> None:
        """Stop the design worker now, without waiting for a design in flight."""
        pool = getattr(self, '_pool', None)
        self._pool = None
        if pool is None:
            return
        workers = list((getattr(pool, '_processes', None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for w in workers:
            try:
                w.kill()            # SIGKILL: a stopped (SIGSTOP) worker ignores SIGTERM
            except (OSError, ValueError):     # already gone
                pass

    def _model_source(self) -> tuple:
        v = self.params.values
        return (('file', v['design_model_file_az'], v['design_model_file_el'])
                if v['design_model'] == 'file' else (v['design_model'],))

    def _design_pool(self):
        """One low-priority worker process, started (and its design models built) when the
        node starts (`design_worker_at_start`, else at the first design), so that neither its
        start nor a design competes with a servo tick."""
        import concurrent.futures
        import multiprocessing
        if getattr(self, '_pool', None) is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context('spawn'),
                initializer=worker_init, initargs=(10, os.getpid()))
            self._pool.submit(warm_up, self._model_source(), self.dt_s)
        return self._pool

    def destroy_node(self):
        # a design in flight would hold the node's exit until it ends (an H-inf synthesis
        # takes seconds under load): its worker is stopped, not waited for
        self._drop_design_pool()
        if getattr(self, 'servo_node', None) is not None:
            self.servo_node.destroy_node()
        return super().destroy_node()

    def _design_model(self, axis: str):
        """Design model of an axis for lqg/hinf (built on first use, then cached)."""
        v = self.params.values
        if v['design_model'] == 'file':
            path = v[f'design_model_file_{axis}']
            if not path:
                raise ValueError(f'design_model is file but design_model_file_{axis} is empty')
            other = v[f'design_model_file_{"el" if axis == "az" else "az"}']
            # one file given for both axes: meant (its axis label is not checked)
            model = load_design_model(path, None if same_file(other, path) else axis)
            try:
                return resample_design_model(model, self.dt_s)   # e.g. a 30-Hz test, 50 Hz
            except ValueError as exc:
                raise ValueError(f'{path}: model at dt {model.dt_s} s, servo dt {self.dt_s} '
                                 f's: {exc}') from None
        return design_model_builtin(v['design_model'], axis, self.dt_s,
                                    single_loop=v['single_loop'])

    def _elevation_models(self) -> ElevationModels:
        """The AZ design models by elevation of the AZ gain schedule (az_schedule_step_deg):
        built-in dsn34m only (ValueError with the reason otherwise)."""
        v = self.params.values
        if v['design_model'] == 'file':
            raise ValueError(FILE_SCHEDULE_REASON)
        return ElevationModels(v['design_model'], self.dt_s)

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        if candidate['az_min_deg'] >= candidate['az_max_deg']:
            return 'az_min_deg must be below az_max_deg'
        if candidate['el_min_deg'] >= candidate['el_max_deg']:
            return 'el_min_deg must be below el_max_deg'
        period = 1.0 / candidate['servo_rate_hz']
        if candidate['encoder_timeout_s'] < 1.25 * period:
            return (f'encoder_timeout_s {candidate["encoder_timeout_s"]:g} s is shorter than '
                    f'1.25 servo periods ({1.25 * period:g} s at {candidate["servo_rate_hz"]:g} '
                    'Hz): every encoder sample would count as a loss')
        # (the whole candidate: a servo rate given with it is checked too; audit helper-133)
        reason = correction_timeout_reason(candidate['correction_timeout_s'],
                                           candidate['servo_rate_hz'])
        if reason:
            return reason
        # /pointing_command (trajectory_predict, at the servo rate) and /wind_disturbance come
        # on their own timers: a timeout under two servo periods held the controller in HOLD
        # with commands arriving, or took the wind for stale (audit helper-174, F2)
        for param, stream in (('command_timeout_s', '/pointing_command (at the servo rate)'),
                              ('wind_timeout_s', '/wind_disturbance')):
            reason = stream_timeout_reason(param, candidate[param], candidate['servo_rate_hz'],
                                           stream)
            if reason:
                return reason
        if candidate['single_loop'] and candidate['dither_enabled']:
            return ('dither_enabled with single_loop: the dither is a rate added to the velocity '
                    'command (eq 11.15), and the single-loop output is a torque; use the '
                    'plant-side dither (velocity_loop_plant dither_*)')
        if not hasattr(self, 'bank'):
            # at start-up the constructors validate the full set; a test asked for in the
            # parameters is checked here (it positioned for ever, review helper-84)
            return ident_el_reason(candidate) if candidate['ident_mode'] != 'off' else None
        # the whole candidate set (with the changes accepted earlier and not yet applied), not
        # the changes against the applied set: two requests between ticks must not cross
        if any(k in changes for k in STOW_KEYS):
            reason = self.stow.validate({STOW_KEYS[k]: candidate[k] for k in STOW_KEYS})
            if reason:
                return reason
        if any(k in changes for k in DITHER_KEYS):
            reason = self.dither.validate({DITHER_KEYS[k]: candidate[k] for k in DITHER_KEYS})
            if reason:
                return reason
        # a test running, or asked for and not yet started (it starts at the next tick)
        # (asked for again after one ended, the new one is pending too: review helper-84)
        test = getattr(self, 'ident', None)
        running = ((test is not None and test.phase != 'DONE')
                   or self._ident_restart or self.params.is_pending('ident_mode')
                   or (test is None and self.params.values['ident_mode'] != 'off'))
        # ident_* set while a test positions or runs are taken and held for the next test
        # (the running one keeps the values it was built with; the tick says so: log and
        # /diagnostics, :meth:`_judge_ident_held`). Refused unless ident_mode came with them,
        # the outcome of a non-atomic request (ros2 param load, set_parameters: one callback
        # per parameter, a dump's keys sorted: ident_amplitude_deg_s before ident_mode)
        # depended on the order: a reload restarted the test with a mix of old and new values
        # (review helper-143, F1). A (re)start reads every ident_* at the tick, in any order.
        if candidate['ident_mode'] != 'off' and (
                any(k in IDENT_KEYS for k in changes)
                or (running and any(k in ('el_min_deg', 'el_max_deg') for k in changes))):
            reason = ident_params(candidate).validate()
            if reason:
                return reason
            # (a limit change is checked only while a test runs or is pending, not after one
            # ended: review helper-83)
            if (test is not None and test.phase != 'DONE' and 'ident_mode' not in changes
                    and not self._ident_restart and not self.params.is_pending('ident_mode')):
                # a test runs and goes on with its own elevation: the candidate's ident_el_deg
                # may be one held for the next test. A limit change judged on it went in and
                # left the running test positioning for ever (audit helper-80 L1 back), or was
                # refused with a false reason (review helper-154, F1): the limits are judged
                # against the running test's elevation; a held ident_el_deg set now against
                # the limits (refused: it names itself as held), and one the new limits leave
                # out is not a reason to refuse them (limits come first): the tick WARNs that
                # the next test could not reach it (:meth:`_judge_ident_held`), and ident_mode
                # is refused until ident_el_deg is set inside
                reason = ident_el_reason(candidate, test.p.el_deg, "the running test's "
                                         'elevation (ident_el_deg it started with)')
                if reason is None and 'ident_el_deg' in changes:
                    reason = ident_el_reason(candidate, whose='ident_el_deg (held for the next '
                                             'test)')
            else:
                reason = ident_el_reason(candidate)
            if reason:
                return reason
        if not any(k in CONTROL_KEYS for k in changes):
            return None
        # runs in the parameter service's thread: designs here, never in a servo tick
        reason, staged = self.bank.validate(candidate, changes)
        if reason is None:
            self._staged = staged       # (None too: the candidate needs no new design)
        return reason

    def _apply_soft_limits(self) -> None:
        v = self.params.values
        for a in ('az', 'el'):
            self.bank.set_position_limits(a, v[a + '_min_deg'], v[a + '_max_deg'],
                                          v['soft_limit_braking'], v['soft_limit_reaction_s'])

    def _apply_params(self) -> None:
        changes = self.params.take_pending()
        if any(k in CONTROL_KEYS for k in changes):
            staged, self._staged = self._staged, None
            kind_before = self.bank.kind
            applied_before = dict(self.bank._values)
            try:
                self.bank.apply(self.params.values, changes, staged)
                if self.apply_fault:            # the keys that failed, set again and in
                    keys = self.apply_fault[0] - set(changes)
                    self.apply_fault = (keys, self.apply_fault[1]) if keys else None
            except (ValueError, TypeError) as exc:     # (LinAlgError is a ValueError)
                # a check missed (validate checks the whole candidate): the running controllers
                # stay, an ERROR says so until those keys are set again and go in, and the node
                # goes on (it ended in the servo tick); the rest of the batch is applied
                self.bank._values = applied_before
                keys = {k for k in changes if k in CONTROL_KEYS}
                if self.apply_fault:            # (an earlier fault's keys still count)
                    keys |= self.apply_fault[0]
                self.apply_fault = (keys, f'{", ".join(sorted(keys))} not applied: {exc}; the '
                                    'running controllers stay (the parameters read back as set: '
                                    'set them again)')
                self.get_logger().error(self.apply_fault[1])
            else:
                if self.bank.kind != kind_before:
                    self.get_logger().info(f'controller {kind_before} -> {self.bank.kind} '
                                           '(bumpless hand-over)')
                self.get_logger().info('applied ' + ', '.join(
                    f'{k}={v}' for k, v in changes.items() if k in CONTROL_KEYS))
        stow_changes = {STOW_KEYS[k]: v for k, v in changes.items() if k in STOW_KEYS}
        if stow_changes:
            self.stow.set_params(**stow_changes)
        dither_changes = {DITHER_KEYS[k]: v for k, v in changes.items() if k in DITHER_KEYS}
        if dither_changes:
            self.dither.set_params(**dither_changes)
        if 'ident_mode' in changes:
            self._ident_restart = True        # (re)start or end the test at this tick
        if any(k in changes for k in SOFT_LIMIT_KEYS):
            self._apply_soft_limits()         # (the bank gives a type switch's limiters them)

    # -- inputs -----------------------------------------------------------------------------
    def _on_command(self, msg: PointingCommand) -> None:
        # the stamp is the command's time: it is extrapolated from there to the encoder's
        # (a zero or old stamp was extrapolated by command_timeout_s of rate: 0.1 deg off at
        # 0.2 deg/s while /servo_state showed 1 mdeg)
        content = command_reject_reason(msg)
        stamp = self._input_stamp_reason(msg, 'command_timeout_s')
        if content or stamp:
            self.guard.drop('/pointing_command', content or stamp)
            self._arrived_unusable('pointing_command', msg, content, stamp)
            if stamp and not content:
                self._stash_for_restart(self._on_command, msg)
            return
        if self.lockstep and stamp_to_ns(msg.header.stamp) < self.cmd_ns:
            # an older command than the one held (a second publisher, a replay): it would
            # be used for this tick in place of the tick's own (audit helper-71)
            self.guard.drop('/pointing_command', 'older than the command already held '
                            '(lock-step: a second publisher or a replay)')
            self._stash_for_restart(self._on_command, msg)
            return
        self.cmd = msg
        self.cmd_rx_s = self._rx_s(msg)
        if self.lockstep:
            self.cmd_ns = stamp_to_ns(msg.header.stamp)
            self.gate.arrived('pointing_command', self.cmd_ns)

    def _input_stamp_reason(self, msg, timeout_param: str) -> str | None:
        """Why an input's stamp is not plausible now (:func:`stamp_reason`; in lock-step
        also one stamped more than a tick ahead of the newest /encoder tick,
        :meth:`LockstepGate.ahead_reason`), else None."""
        t_s = stamp_to_s(msg.header.stamp)
        reason = stamp_reason(t_s, self._stamp_now_s(), self.params.values[timeout_param])
        if reason is None and self.lockstep:
            reason = self.gate.ahead_reason(stamp_to_ns(msg.header.stamp),
                                            int(round(self.lock_seen_s * 1e9)),
                                            int(round(self.dt_s * 1e9)))
        return reason

    def _arrived_unusable(self, stream: str, msg, content: str | None,
                          stamp: str | None) -> None:
        """Lock-step: an awaited input whose stamp answers a tick but whose content was
        refused (out of range, beyond max_correction_mdeg) still counts as arrived for its
        tick, which then runs on the last good value (held, as in real time, until its
        timeout). Waiting for it froze the loop for good: its node re-publishes the same
        message at every re-send (e.g. max_correction_mdeg lowered under a live correction;
        audit helper-71)."""
        if self.lockstep and content and not stamp:
            self.gate.arrived(stream, stamp_to_ns(msg.header.stamp))

    def _on_wind(self, msg: WindDisturbance) -> None:
        """Every wind sample goes to the stow state machine as it comes (audit helper-97):
        offered only at the servo tick, a gust between two ticks, or one during an encoder
        outage, did not restart the release hold, and a spell above the stow speed that ended
        before the next tick never stowed. In lock-step a sample is judged by its stamp as
        the commands are (within ``wind_timeout_s`` of the tick, at most one tick ahead of the
        newest /encoder tick, not older than the one held), and ``wind_disturbance`` in
        ``lockstep_wait_for`` makes the tick wait for its own sample (deterministic stow
        times; not awaited, /diagnostics says the run is not deterministic)."""
        content = None
        if not all_finite(msg.mean_speed_m_s) or not 0.0 <= msg.mean_speed_m_s < 200.0:
            content = f'mean speed {msg.mean_speed_m_s!r} m/s'
        stamp = self._input_stamp_reason(msg, 'wind_timeout_s') if self.lockstep else None
        if (stamp is None and not content and self.lockstep and self.wind_rx_s is not None
                and stamp_to_s(msg.header.stamp) < self.wind_rx_s):
            stamp = ('older than the wind sample already held (lock-step: a second '
                     'publisher or a replay)')
        if content or stamp:
            self.guard.drop('/wind_disturbance', content or stamp)
            self._arrived_unusable('wind_disturbance', msg, content, stamp)
            if stamp and not content:
                self._stash_for_restart(self._on_wind, msg)
            return
        self.wind_speed_m_s = msg.mean_speed_m_s
        self.wind_rx_s = self._rx_s(msg)
        self.stow.update(self.wind_rx_s, self.wind_speed_m_s, self.wind_rx_s,
                         max_gap_s=self.params.values['wind_timeout_s'])
        if self.lockstep:
            if 'wind_disturbance' not in self.gate.latest_ns:
                self.wind_unawaited = True
            self.gate.arrived('wind_disturbance', stamp_to_ns(msg.header.stamp))

    def _on_correction(self, msg: PointingCorrection) -> None:
        vals = (msg.az_offset_mdeg, msg.el_offset_mdeg, msg.xel_offset_mdeg)
        fb = (msg.feedback_az_mdeg, msg.feedback_el_mdeg, msg.feedback_xel_mdeg)
        content = None
        if not all_finite(*vals, *fb):
            content = 'non-finite offset'
        elif max(map(abs, vals + fb)) > self.params.values['max_correction_mdeg']:
            content = 'offset beyond max_correction_mdeg'
            # (said on /diagnostics: rf_sensor may clamp at up to 1000 mdeg, and a held RF
            # correction above this node's 500 expired with every node OK, audit helper-125)
            # (aged on _now_s in real time, the steady clock, as the report ages it)
            now = self._stamp_now_s() if self.lockstep else self._now_s()
            for old in [k for k, (t, _) in self.oversized_corrections.items()
                        if not 0.0 <= now - t <= self._oversized_window_s()]:
                del self.oversized_corrections[old]     # (8 stale sources silenced it)
            if len(self.oversized_corrections) < MAX_CORRECTION_SOURCES or \
                    (msg.source or 'unnamed') in self.oversized_corrections:
                self.oversized_corrections[msg.source or 'unnamed'] = (
                    now, max(map(abs, vals + fb)))
        stamp = (self._input_stamp_reason(msg, 'correction_timeout_s') if self.lockstep
                 else None)
        if content or stamp:
            self.guard.drop('/pointing_correction', content or stamp)
            self._arrived_unusable(msg.source, msg, content, stamp)
            if stamp and not content:
                self._stash_for_restart(self._on_correction, msg)
            return
        src = msg.source or 'unnamed'
        held = self.corrections.get(src)
        if self.lockstep and held is not None and stamp_to_s(msg.header.stamp) < held[3]:
            self.guard.drop('/pointing_correction', 'older than the correction already held '
                            'from its source (lock-step: a second publisher or a replay)')
            self._stash_for_restart(self._on_correction, msg)
            return
        rx_s = self._rx_s(msg)
        if src not in self.corrections and len(self.corrections) >= MAX_CORRECTION_SOURCES:
            timeout = self.params.values['correction_timeout_s']
            for old in [k for k, c in self.corrections.items() if rx_s - c[3] > timeout]:
                del self.corrections[old]               # (pruned here too: also in HOLD)
                self.feedback_corrections.pop(old, None)
            if len(self.corrections) >= MAX_CORRECTION_SOURCES:
                self.guard.drop('/pointing_correction',
                                f'more than {MAX_CORRECTION_SOURCES} live correction sources')
                return
        last, last_fb = self.corrections.get(src), self.feedback_corrections.get(src)
        if last is not None and last_fb is not None and feedback_reclassified(
                (*last[:3], *last_fb[:3]), (*vals, *fb)):
            self._fb_reclassified = True        # (the next TRACK tick shapes it)
        self.corrections[src] = (*vals, rx_s)
        self.feedback_corrections[src] = (*fb, rx_s)
        if self.lockstep:
            if src not in self.gate.latest_ns and len(self.unawaited_sources) < 8:
                self.unawaited_sources.add(src)
            self.gate.arrived(msg.source, stamp_to_ns(msg.header.stamp))

    def correction_deg(self, now_s: float, el_deg: float, feedback: bool = False
                       ) -> tuple[float, float]:
        """Sum of the live corrections (az, el) in deg; xel becomes az through 1/cos(el).
        ``feedback``: of their feedback parts only (not fed forward, CommandPreprocessor)."""
        return live_corrections_deg(self.feedback_corrections if feedback else self.corrections,
                                    now_s, el_deg, self.params.values['correction_timeout_s'])

    def _on_encoder(self, msg: EncoderState) -> None:
        reason = position_reject_reason(msg.az_deg, msg.el_deg)
        if reason:
            self.guard.drop('/encoder', reason)
            return
        if self._plant_of_another_kind(msg):
            return
        if dropped_stale_sample(self, msg):
            return
        if self.lockstep:
            self.lock_seen_s = stamp_to_s(msg.header.stamp)   # the loop's time for the stamps
            offer_encoder(self, msg, lambda: self._servo_tick(msg),
                          repeat=lambda: self.pub_cmd.publish(self.last_out))
            # only the inputs dropped since the last /encoder sample may be a restart's new
            # run (the sample just offered used them if it showed one): kept longer, an old
            # run's late duplicate of its tick-0 command answered a same-epoch restart
            # (review helper-83); cleared when a tick was worked, a new run's command that
            # came between that tick and the restart sample was lost (review helper-84)
            self._restart_stash.clear()
        elif not self._encoder_replayed(msg):
            self._servo_tick(msg)

    def _encoder_replayed(self, msg: EncoderState) -> bool:
        """Real time: True, and the sample dropped and counted, when the /encoder sample is not
        a new servo tick (a duplicated, replayed or reordered message: answered, it would step
        the integrators and the CPP a second time) or is stamped ahead of the stream.

        The plant's tick (EncoderState.tick, +1 a sample) tells a replay from a clock step: a
        sample of a later tick than the last answered is new whatever its stamp says, one of
        the same tick with the same readings (:func:`encoder_sample_key`) is a repeat. Judged
        on the stamps alone, after a step back of the system clock (NTP, a leap second) by
        less than 1 s every sample was "not newer" and dropped for as long as the step: no
        velocity command, no NO_ENCODER, /diagnostics OK (audit helper-126, F2). A tick that
        is not later (a tick-less plant sends 0; a restarted one starts at 0 again) is judged
        by its stamp, as before: a stamp not newer than the last answered is a replay, a jump
        back by a second or more a new stream (a clock set back)."""
        t_ns = stamp_to_ns(msg.header.stamp)
        if not t_ns:
            return False
        now_s = self._stamp_now_s()
        tick, key = int(msg.tick), encoder_sample_key(msg)
        last = self.last_enc_key
        # later by no more ticks than the time since the last sample allows (+1 s): an old
        # run's late sample (tick 503 after a restart's tick 1) was answered as new (review
        # helper-129)
        later_tick = last is not None and tick > last[0] and (
            (tick - last[0] - 1) * self.dt_s
            <= self._steady_s() - self.last_enc_steady_s + 1.0)
        # a sample stamped ahead of this node's clock by more than the encoder timeout (a
        # clock-skewed or mis-stamped plant) is dropped: answered, its stamp made every good
        # sample after it "not newer" and the watchdog held zero rate until the clock caught
        # up (0.46 s blind from one sample 0.5 s ahead, audit helper-114). Once a stream is
        # answered, only if it is also ahead of the stream (its stamp moved on from the last
        # answered by more than the steady time since then): a plant on another machine whose
        # clock did not step when this one stepped back is that far ahead of this clock at
        # every sample, and was dropped at every sample (audit helper-126, F2)
        timeout = self.params.values['encoder_timeout_s']
        ahead_s = 1e-9 * t_ns - now_s
        if now_s > 0 and ahead_s > timeout and (
                last is None or 1e-9 * (t_ns - self.last_enc_stamp_ns)
                - (self._steady_s() - self.last_enc_steady_s) > timeout):
            self.guard.drop('/encoder', f'stamped {ahead_s:+.3f} s ahead of this node\'s '
                            'clock, beyond encoder_timeout_s (a clock-skewed or mis-stamped '
                            'sample)')
            return True
        if t_ns == self.last_enc_stamp_ns or (tick > 0 and key == last) or (
                not later_tick and 0 <= self.last_enc_ns - t_ns < 1_000_000_000):
            self.guard.drop('/encoder', 'not newer than the last sample answered '
                            '(a duplicated or replayed message)')
            return True
        # (a sample stamped ahead within the tolerance is held at the clock: 0.028 s ahead,
        # it shadowed the next two good samples and the watchdog fired, review helper-119)
        self.last_enc_ns = min(t_ns, int(round(now_s * 1e9))) if now_s > 0 else t_ns
        self.last_enc_stamp_ns = t_ns
        self.last_enc_key = key
        self.last_enc_steady_s = self._steady_s()
        return False

    def _plant_of_another_kind(self, msg: EncoderState) -> bool:
        """True, and nothing is commanded, while the plant is not of this controller's kind
        (:meth:`_mismatch_reason`: its loop, its model, its servo rate). A rate command read
        as a drive torque, or a torque read as a rate, is a loop the design never saw: a PI
        around J s^2 is unstable (eq 10.6); the rigid PI (kp 2.0) on the 34-m plant vibrated
        at 22 mdeg, a 50-Hz controller on the 1-kHz LMT limit-cycled at 989 mdeg (audit
        helper-125). With no velocity command the plant brakes at its command timeout (in
        lock-step the loop waits), the encoder watchdog stays quiet, and /diagnostics says
        ERROR and why. When the two agree again the controller starts afresh at the
        encoder."""
        reason = self._mismatch_reason(msg)
        if reason is None:
            if self.loop_mismatch is not None:
                self.loop_mismatch = None
                self.initialized = False
                self.get_logger().info('the plant is of this controller\'s kind again: '
                                       'starting at the encoder')
            return False
        if self.loop_mismatch != reason:
            self.loop_mismatch = reason
            self.get_logger().error(self.loop_mismatch)
        first = self.mode != 'LOOP_MISMATCH'
        self.mode = 'LOOP_MISMATCH'
        self.loop_mismatch_samples += 1
        if first:
            self._diagnostics()           # the ERROR at once, not at the next 1 Hz report
        return True

    def _oversized_window_s(self) -> float:
        """How long a correction dropped for its size is said on /diagnostics (s)."""
        return max(10.0, self.params.values['correction_timeout_s'])

    def _limits_in_use(self) -> dict:
        """The drive limits this node plans with: its own `rate_limit_deg_s` /
        `accel_limit_deg_s2`, or the plant's where they are lower (EncoderState; unknown: 0).
        Planned with its own, a controller faster than the drives braked too late: with 0.1
        against 0.4 deg/s^2 the antenna ran 1.1 deg past the soft limit into the final switch
        (audit helper-125, review helper-128)."""
        v = self.params.values
        return {k: (min(v[k], p) if p > 0.0 else v[k]) for k, p in
                (('rate_limit_deg_s', self.plant_limits[0]),
                 ('accel_limit_deg_s2', self.plant_limits[1]))}

    def _follow_plant_limits(self) -> None:
        """The controllers' limiters (the output limits, the soft-limit braking envelope, the
        CPP's acceleration) set to :meth:`_limits_in_use` where they differ (the plant's
        drives lower than this node's, or back up to them; after a type switch, built with the
        parameters, too). Not for single-loop control: its output is a torque."""
        v = self.params.values
        if v['single_loop']:
            return
        want = self._limits_in_use()
        lim = self.bank.axes['az'].limiter
        have = {'rate_limit_deg_s': lim.rate_limit_deg_s,
                'accel_limit_deg_s2': lim.accel_limit_deg_s2}
        changes = {k: x for k, x in want.items() if have[k] != x}
        if not changes:
            return
        try:
            self.bank.apply({**v, **want}, changes, None)
        except (ValueError, TypeError) as exc:
            self.get_logger().error(f'the plant\'s drive limits could not be taken: {exc}')
            return
        self.get_logger().warning('planning with drive limits ' + ', '.join(
            f'{k} {x:g}' for k, x in changes.items()) + (' (the plant\'s, below this node\'s)'
                                                         if want != {k: v[k] for k in want}
                                                         else ' (this node\'s again)'))

    def _judge_ident_clipping(self) -> None:
        """``ident_warning`` of the running test from the drive limits this node plans with
        (:meth:`_limits_in_use`), at its start and again whenever they change (the plant's on
        /encoder, or this node's). Judged with this node's accel_limit_deg_s2 it said nothing
        with the plant's drives at 0.1 deg/s2: 48 % of the default test's ticks clipped
        (audit helper-135, L1)."""
        in_use = self._limits_in_use()
        if in_use == self.ident_warning_limits:
            return
        self.ident_warning_limits = in_use
        v = self.params.values
        whose = ("the plant's, below this node's accel_limit_deg_s2"
                 if in_use['accel_limit_deg_s2'] < v['accel_limit_deg_s2'] else '')
        # the running test's amplitude (one set for the next test is held: review helper-143)
        warning = ident_clip_warning({**v, 'ident_amplitude_deg_s': self.ident.p.amplitude_deg_s,
                                      **in_use}, self.dt_s, whose)
        if warning != self.ident_warning:
            if warning:
                self.get_logger().warning(f'white-noise test: {warning}')
            elif self.ident_warning:
                self.get_logger().info('white-noise test: inside the acceleration limit again')
        self.ident_warning = warning

    def _judge_ident_held(self) -> None:
        """``ident_held``: the ident_* set since the running test was built, which it does not
        use (it keeps the values it started with) and the next test will; logged when that
        changes, and on /diagnostics. They were refused, in a way that depended on the order
        of a non-atomic request (review helper-143, F1); judged here, in the tick, against
        the test's own values, a change accepted while the test was being built is named
        too."""
        held = ''
        test = self.ident
        if test is not None and test.phase != 'DONE':
            v = dict(self.params.values)
            diff = [f'{k} {v[k]!r} (the running test keeps {getattr(test.p, IDENT_KEYS[k])!r})'
                    for k in IDENT_KEYS
                    if k != 'ident_mode' and v[k] != getattr(test.p, IDENT_KEYS[k])]
            if diff:
                held = ('takes effect at the next test: ' + ', '.join(diff)
                        + '; set ident_mode to restart with it')
                # a limit set since, which the running test's elevation allows, may leave the
                # held one out: accepted (review helper-154, F1), said here
                if v['ident_el_deg'] != test.p.el_deg:
                    out = ident_el_reason(v, whose='ident_el_deg (held for the next test)')
                    if out:
                        held += (f'; {out}: the next test could not reach it (ident_mode is '
                                 'refused until ident_el_deg is set inside)')
        if held != self.ident_held:
            if held:
                self.get_logger().warning(f'white-noise test: {held}')
            self.ident_held = held

    def _faster_than_the_plant(self) -> str:
        """Which of this node's drive limits exceed the plant's (EncoderState
        rate_limit_deg_s, accel_limit_deg_s2; unknown: 0), as text, else ''. With the plant's
        acceleration at 0.1 and this node's at 0.4 deg/s^2 the antenna ran 1.1 deg past the
        soft limit into the final switch, every node OK until then (audit helper-125)."""
        v = self.params.values
        out = []
        for name, mine, plant, unit in (('rate_limit_deg_s', v['rate_limit_deg_s'],
                                         self.plant_limits[0], 'deg/s'),
                                        ('accel_limit_deg_s2', v['accel_limit_deg_s2'],
                                         self.plant_limits[1], 'deg/s^2')):
            if plant > 0.0 and mine > plant * (1.0 + 1e-9):
                out.append(f'{name} {mine:g} here, {plant:g} {unit} in the plant')
        return ', '.join(out)

    def _mismatch_reason(self, msg: EncoderState) -> str | None:
        """Why this controller must not command the plant of ``msg``, else None: the loop
        (EncoderState single_loop, velocity_loop_plant velocity_loop false, against this node's
        `single_loop`), the model (EncoderState model against `design_model`, which the gains
        were designed and checked on; not for `file`) and the servo rate (EncoderState
        servo_rate_hz against `servo_rate_hz`: every design is discrete at one period). A
        plant that does not say its model or rate (empty, 0) is not judged on them."""
        v = self.params.values
        plant_single = bool(getattr(msg, 'single_loop', False))
        if plant_single != bool(v['single_loop']):
            return ('the plant runs without its velocity loop (velocity_loop false: its input '
                    'is a drive torque) but single_loop is false' if plant_single else
                    'the plant closes its velocity loop (its input is a rate) but single_loop '
                    'is true') + ': nothing commanded (the plant brakes); start both for the ' \
                'same loop'
        model = str(getattr(msg, 'model', '') or '')
        if model and v['design_model'] != 'file' and model != v['design_model']:
            return (f'the plant runs model {model} but design_model is {v["design_model"]} '
                    '(the gains were designed and checked on it): nothing commanded (the plant '
                    f'brakes); start the controller with design_model {model}')
        rate = float(getattr(msg, 'servo_rate_hz', 0.0) or 0.0)
        if rate > 0.0 and abs(rate - v['servo_rate_hz']) > 1e-6 * rate:
            return (f'the plant runs at {rate:g} Hz but servo_rate_hz is '
                    f'{v["servo_rate_hz"]:g} (every design is discrete at its period): nothing '
                    f'commanded (the plant brakes); start the controller with servo_rate_hz '
                    f'{rate:g}')
        return None

    def _servo_tick(self, msg: EncoderState) -> None:
        """Answer one encoder sample with one velocity command (and the servo state)."""
        if self.lockstep:
            self.lock_now_s = stamp_to_s(msg.header.stamp)
        now_s = self._now_s()
        self.enc_rx_s = now_s
        self._apply_params()
        v = self.params.values
        self.plant_limits = (float(getattr(msg, 'rate_limit_deg_s', 0.0) or 0.0),
                             float(getattr(msg, 'accel_limit_deg_s2', 0.0) or 0.0))
        self._follow_plant_limits()
        if self.encoder_lost:
            self.encoder_lost = False
            # from the antenna's measured rates (the drives only began to slow it on the
            # watchdog's zero): resumed from zero, a 0.8-deg/s slew was commanded 0.000 and
            # then ramped back up from 0.008 deg/s after one late sample (audit helper-114)
            # (a test the loss ended holds where the antenna can stop: audit helper-135, M1)
            ended = self.ident_hold_at_encoder and self.ident is not None
            self.ident_hold_at_encoder = False
            self._continue_moving(msg, hold=ended)
            if ended:
                self.ident.hold = [self.hold_az, self.hold_el]
            self.get_logger().info(f'encoder back at az {msg.az_deg:.4f}, el {msg.el_deg:.4f} '
                                   'deg: resuming from the measured rates')
        if not self.initialized:
            self.bank.reset(msg.az_deg, msg.el_deg)
            # the antenna may be moving (a restart in a lock-step run: nothing brakes there);
            # drives that brake follow a zero command: start there (the rate the encoder then
            # shows is the structure ringing down, not motion a command should carry on)
            if not msg.braking:
                self.bank.start_moving(msg.az_deg, msg.el_deg, msg.az_rate_deg_s,
                                       msg.el_rate_deg_s)
            self._set_hold(msg)
            self.initialized = True
            self.get_logger().info(f'initialized at encoder az {msg.az_deg:.4f}, '
                                   f'el {msg.el_deg:.4f} deg')
        if self._ident_restart:
            self._ident_restart = False
            # from one copy of the values (a dict copy is atomic under the GIL: one request's
            # changes all in or all out): a change the parameter thread accepts after it is
            # not in this test and is named as held for the next one by _judge_ident_held
            # below, never taken silently nor lost (review helper-143, F1)
            iv = dict(v)
            if iv['ident_mode'] != 'off':
                self.ident = WhiteNoiseTest(ident_params(iv), now_s, msg.az_deg, msg.el_deg)
                self.get_logger().warning(f'white-noise test {iv["ident_mode"]} on '
                                          f'{iv["ident_axis"].upper()} at EL '
                                          f'{iv["ident_el_deg"]:g} deg: pointing commands '
                                          'ignored until ident_mode off')
                self.ident_warning_limits = None     # judged below, with the limits in use
            elif self.ident is not None:
                self.ident = None
                self._continue_moving(msg)
                self.mode = 'HOLD'
                self.get_logger().info('white-noise test off: back to the pointing commands')
        if self.ident is not None and self.ident.phase != 'DONE':
            self._judge_ident_clipping()
        self._judge_ident_held()
        fresh = self.cmd is not None and now_s - self.cmd_rx_s <= v['command_timeout_s']
        off: list[float | None] = [None, None]     # the corrections in the command (TRACK)
        # (the state this tick last acted on: a wind sample may have moved the stow since, or
        # engaged and released it between two ticks: a hold of 0, an encoder outage longer
        # than the hold; that is acted on too, engaged and released: review helper-100)
        was_stowed = self.stowed_at_tick
        engaged = self.stow.engagements != self._engagements_acted
        self._engagements_acted = self.stow.engagements
        # (without fresh data too: a stow disabled releases with no wind known)
        fresh_wind = self.wind_speed_m_s is not None and not self.wind_stale(now_s)
        self.stow.update(now_s, self.wind_speed_m_s if fresh_wind else None,
                         self.wind_rx_s if fresh_wind else None, max_gap_s=v['wind_timeout_s'])
        if self.stow.state == STOW or (engaged and not was_stowed):
            if not was_stowed:
                # where the azimuth can stop (the encoder of that moment made a 0.8-deg/s
                # slew run 0.88 deg past it and drive back)
                self.stow_az = self._stop_point(msg)[0]
                self.get_logger().warning(f'WIND STOW: {self.stow.reason}')
                if self.ident is not None and self.ident.phase != 'DONE':
                    # a test went on from the stow after the release, its record refused as
                    # "servo ticks missing" (audit helper-80, L4): it ends here, saying why
                    self.ident.phase, self.ident.reason = 'DONE', 'interrupted by a wind stow'
                    self.get_logger().warning('white-noise test interrupted by the wind stow')
            self.stowed_at_tick = True
        if self.stow.state == STOW:
            self.mode = 'STOW'
            r_az, r_el, v_az, v_el = self.stow_az, stow_elevation(v), 0.0, 0.0
        elif self.stowed_at_tick:
            self.stowed_at_tick = False
            self.get_logger().info(f'wind stow released: {self.stow.reason}')
            self.mode = 'HOLD'
            self._hold_moving(msg)              # released while moving
            if self.ident is not None:          # (a test the stow ended holds here too)
                self.ident.hold = [self.hold_az, self.hold_el]
            r_az, r_el, v_az, v_el = self._hold_reference(now_s)
        elif self.ident is not None:
            phase_before = self.ident.phase
            phase = self.ident.update(now_s, msg.az_deg, msg.el_deg,
                                      (v['az_min_deg'], v['az_max_deg'], v['el_min_deg'],
                                       v['el_max_deg']))
            if phase != phase_before:
                self.get_logger().info(f'white-noise test: {self.ident.reason}')
                if phase == 'DONE':
                    self._continue_moving(msg, hold=False)     # from the test's last input
            self.mode = 'IDENT' if phase == 'RUNNING' else 'IDENT_' + phase
            r_az, r_el, v_az, v_el = self.ident.reference(now_s, msg.az_deg, msg.el_deg)
            if (phase == 'DONE' and self.brake_ref is not None
                    and (r_az, r_el) == (self.hold_az, self.hold_el)):
                # a test held at the node's hold point (a stow released it): the braking
                # curve there, as in HOLD (review helper-119)
                r_az, r_el, v_az, v_el = self._hold_reference(now_s)
        elif fresh:
            if self.mode != 'TRACK':
                self.get_logger().info('pointing commands received: tracking')
            self.mode = 'TRACK'
            # bring the command to the encoder's time with its rate (by the stamps: a command
            # delivered late is brought forward by how old it is; the clocks of the two
            # streams are taken to agree: README "Clock steps")
            lead = max(0.0, min(stamp_to_s(msg.header.stamp) - stamp_to_s(self.cmd.header.stamp),
                                v['command_timeout_s']))
            r_az = self.cmd.az_deg + self.cmd.az_rate_deg_s * lead
            r_el = self.cmd.el_deg + self.cmd.el_rate_deg_s * lead
            c_az, c_el = self.correction_deg(now_s, r_el)
            # the feedback part (the same elevation for its xel): shaped by the CPP with the
            # command, its rate not fed forward; None (a jump, shaped as a command step) in the
            # tick the set of sources changes or a source moves a part between its open-loop
            # and feedback parts (nodes.common.feedback_reclassified)
            off = list(self.correction_deg(now_s, r_el, feedback=True))
            fb_sources = frozenset(self.feedback_corrections)
            if fb_sources != self._fb_sources or self._fb_reclassified:
                off = [None, None]
            self._fb_sources = fb_sources
            self._fb_reclassified = False
            r_az += c_az
            r_el += c_el
            v_az, v_el = self.cmd.az_rate_deg_s, self.cmd.el_rate_deg_s
        else:
            # hold where the antenna can stop when the commands stop (or stopped during an
            # encoder loss); an encoder loss while already holding keeps the held position
            if self.mode == 'TRACK' or (self.mode == 'NO_ENCODER'
                                        and self.mode_before_loss != 'HOLD'):
                if self.mode == 'TRACK':
                    self.get_logger().warning(f'no pointing command for more than '
                                              f'{v["command_timeout_s"]:g} s: holding')
                self._hold_moving(msg)
            elif self.mode == 'HOLD' and self.hold_cpp != v['cpp']:
                # the CPP switched during a hold: planned again from the motion (off while
                # still braking, the step to the hold point overshot it by 0.4 deg, review
                # helper-119)
                self._hold_moving(msg)
            self.mode = 'HOLD'
            r_az, r_el, v_az, v_el = self._hold_reference(now_s)
        # soft limits: never command past them
        r_az_c = min(max(r_az, v['az_min_deg']), v['az_max_deg'])
        r_el_c = min(max(r_el, v['el_min_deg']), v['el_max_deg'])
        if r_az_c != r_az:
            v_az = 0.0
            off[0] = None
        if r_el_c != r_el:
            v_el = 0.0
            off[1] = None
        self.clamped_axes = tuple(a for a, c, r in (('az', r_az_c, r_az), ('el', r_el_c, r_el))
                                  if c != r)
        # the plant's final limit switches: nothing commanded further into one (anti-windup)
        self.final_limits = (getattr(msg, 'az_final_limit', 0), getattr(msg, 'el_final_limit', 0))
        self.bank.set_final_limits(*self.final_limits)
        u_az, u_el, (s_az, s_el) = self.bank.step(r_az_c, r_el_c, v_az, v_el,
                                                  msg.az_deg, msg.el_deg, *off)
        out = VelocityCommand()
        out.header.stamp = msg.header.stamp if self.lockstep else self.get_clock().now().to_msg()
        out.header.frame_id = 'antenna'
        out.encoder_stamp = msg.header.stamp
        if self.mode == 'TRACK':
            # eq 11.15 (zero when disabled), faded near a soft limit (core Dither.step)
            lo, hi = self.bank.axes['az'].limiter.position_bounds(msg.az_deg)
            u_az += self.dither.step(now_s, u_az, lo, hi)
        elif self.mode == 'IDENT':
            du = self.ident.excitation(now_s)
            lim = self._limits_in_use()['rate_limit_deg_s']
            if self.ident.p.mode == 'open_loop':  # Fig. 3.2: the velocity input is the signal
                u = du
            else:                                 # Fig. 3.3: added to the controller output
                u = (u_az, u_el)[self.ident.i] + du
            u = min(max(u, -lim), lim)
            if self.ident.i == 0:
                u_az = u
            else:
                u_el = u
        u_az, u_el = self._guard_output(u_az, u_el, msg.az_deg, msg.el_deg)
        out.az_rate_deg_s, out.el_rate_deg_s = u_az, u_el
        self.pub_cmd.publish(out)
        self.last_out = out
        self.ticks += 1
        self._publish_state(out.header.stamp, (s_az, s_el), (u_az, u_el))

    def _guard_output(self, u_az: float, u_el: float, y_az: float,
                      y_el: float) -> tuple[float, float]:
        """The last word on a velocity command: what is added after the limiter (dither, the
        open-loop test signal) stays inside the soft-limit braking envelope and off a tripped
        final limit switch, and a non-finite output (a controller that diverged) is never sent:
        zero rate instead, the axis controllers restart at the encoder, ERROR on /diagnostics."""
        out = []
        for a, u, y in (('az', u_az, y_az), ('el', u_el, y_el)):
            lo, hi = self.bank.axes[a].limiter.position_bounds(y)
            out.append(min(max(u, lo), hi))
        if not all(math.isfinite(u) for u in out):
            self.nonfinite_outputs += 1
            self.nonfinite_at_s = self._now_s()
            self.get_logger().error(f'{self.bank.kind} controller output not finite ({out}): '
                                    'zero rate, controllers restarted at the encoder')
            for a, y in (('az', y_az), ('el', y_el)):
                self.bank.axes[a].reset(y)
            out = [0.0, 0.0]
        return out[0], out[1]

    def _publish_state(self, stamp, states, commanded) -> None:
        st = ServoState()
        st.header.stamp = stamp
        st.header.frame_id = 'antenna'
        st.controller_type = self.bank.kind
        st.mode = self.mode
        for field_, s, u in zip(('az', 'el'), states, commanded):
            a = ServoAxis()
            a.command_deg = s.command_deg
            a.preprocessed_command_deg = s.preprocessed_command_deg
            a.encoder_deg = s.encoder_deg
            a.servo_error_mdeg = 1000.0 * (s.command_deg - s.encoder_deg)   # e = r - y, Ch. 6.1
            a.integral_deg_times_s = s.integral
            a.velocity_command_deg_s = float(u)      # what was sent (incl. dither, test input)
            a.velocity_command_unlimited_deg_s = s.velocity_command_unlimited_deg_s
            a.rate_limited, a.accel_limited = s.rate_limited, s.accel_limited
            a.cpp_limited, a.cpp_gain = s.cpp_limited, s.cpp_gain
            setattr(st, field_, a)
        st.gain_names, st.gain_values = gain_report(self.bank.axes['az'], self.bank.axes['el'])
        st.ticks = self.ticks
        st.dropped_messages = self.guard.total
        self.pub_state.publish(st)

    # -- watchdog ---------------------------------------------------------------------------
    def _watchdog(self) -> None:
        if self.enc_rx_s is None or self.loop_mismatch is not None:
            return                        # no plant yet, or one it must not command
        timeout = self.params.values['encoder_timeout_s']
        now_s = self._now_s()
        asleep = (self.watchdog_s is not None and not self.lockstep
                  and now_s - self.watchdog_s > 0.5 * self.dt_s)   # two watchdog periods
        self.watchdog_s = now_s
        self.watchdog_stalls += asleep
        if now_s - self.enc_rx_s > timeout and not self.lockstep:
            # A watchdog that was itself asleep (the process or the machine stalled) cannot tell
            # a lost encoder from samples not yet delivered: it judges an encoder timeout after
            # waking (after a whole-process stall DDS needs a few ms to hand over the samples
            # that came meanwhile: a quarter period was too short after 1.5 s of SIGSTOP).
            # Samples already waiting are answered first: rclpy runs this timer before them
            # (take_pending).
            if asleep:
                self.watchdog_defer_until_s = now_s + max(0.25 * self.dt_s, timeout)
                self.watchdog_deferrals += 1
            if now_s < self.watchdog_defer_until_s:
                return
            take_pending(self.enc_sub, self._on_encoder)
        if self._now_s() - self.enc_rx_s > timeout:
            first = self.mode != 'NO_ENCODER'
            if first:
                self.mode_before_loss = self.mode
            self.mode = 'NO_ENCODER'
            self.encoder_lost = True      # resume bumplessly from the encoder when it returns
            if not first and now_s - self.zero_sent_s < 0.9 * self.dt_s:
                return                    # zero rate once per servo period, not per check
            self.zero_sent_s = now_s
            out = VelocityCommand()
            out.header.stamp = self.get_clock().now().to_msg()
            out.header.frame_id = 'antenna'
            self.pub_cmd.publish(out)
            if first:
                self.encoder_losses += 1
                self.loss_detected_after_s = self._now_s() - self.enc_rx_s
                self.get_logger().error(f'no encoder sample for more than {timeout:g} s: '
                                        'commanding zero rate')
                if self.ident is not None and self.ident.phase != 'DONE':
                    # the test went on after the outage: the servo ticks count encoder
                    # samples, so its record ran on consecutively across the gap in which the
                    # drives braked on this zero, and the spectra were made from the splice
                    # (audit helper-135, M1). It ends here, as at a wind stow, saying why; it
                    # holds where the antenna can stop when the encoder is back
                    self.ident.phase, self.ident.reason = 'DONE', 'interrupted by an encoder loss'
                    self.ident_hold_at_encoder = True
                    self.get_logger().warning('white-noise test interrupted by the encoder loss')
                self._diagnostics()       # the ERROR at once, not at the next 1 Hz report

    def _diagnostics(self) -> None:
        level = {'TRACK': DiagnosticStatus.OK, 'HOLD': DiagnosticStatus.WARN,
                 'STOW': DiagnosticStatus.WARN,
                 'NO_ENCODER': DiagnosticStatus.ERROR,
                 'LOOP_MISMATCH': DiagnosticStatus.ERROR}.get(self.mode, DiagnosticStatus.OK)
        if self.mode.startswith('IDENT'):
            level = DiagnosticStatus.WARN
        msg = {'TRACK': 'tracking', 'HOLD': 'holding position: no pointing command',
               'STOW': f'wind stow: {self.stow.reason}',
               'NO_ENCODER': 'no encoder: commanding zero rate',
               'LOOP_MISMATCH': self.loop_mismatch}.get(self.mode, self.mode)
        if self.ident is not None and self.mode.startswith('IDENT'):
            msg = f'white-noise test: {self.ident.reason}'
            if self.ident_held:
                msg += f'; {self.ident_held}'

        now_s = self._now_s()
        if self.clamped_axes and self.mode != 'STOW':
            level = max(level, DiagnosticStatus.WARN)
            msg += '; command clamped at the soft limit (' + ', '.join(self.clamped_axes) + ')'
        final = ','.join(f'{a}{"+" if side > 0 else "-"}' for a, side in
                         zip(('az', 'el'), self.final_limits) if side)
        if final:
            level = max(level, DiagnosticStatus.ERROR)
            msg += f'; plant at its final limit switch ({final}): nothing commanded into it'
        if stow_elevation(self.params.values) != self.params.values['stow_el_deg']:
            level = max(level, DiagnosticStatus.WARN)
            msg += (f'; stow_el_deg {self.params.values["stow_el_deg"]:g} outside the elevation '
                    f'soft limits: a stow goes to {stow_elevation(self.params.values):g} deg')
        cpp_bound = self._cpp_overshoot()
        if cpp_bound:
            # accepted (the book shows the high-gain case, Ch. 11.1.1) but said: an accepted
            # cpp_ko 2 overshot a 10-deg slew by 0.5 deg with no warning (audit helper-160, F3)
            level = max(level, DiagnosticStatus.WARN)
            msg += '; ' + cpp_bound
        if self.wind_speed_m_s is not None and self.wind_stale(now_s):
            level = max(level, DiagnosticStatus.WARN)
            msg += f'; wind data stale ({now_s - self.wind_rx_s:.1f} s old)'
        # an armed stow with no anemometer cannot engage: say so once the node has waited
        # wind_timeout_s for the first sample (audit: the diagnostics only showed None)
        if self.wind_rx_s is not None or not self.stow.params.enabled:
            self.no_wind_since_s = None
        elif self.no_wind_since_s is None or now_s < self.no_wind_since_s:
            self.no_wind_since_s = now_s
        elif now_s - self.no_wind_since_s > self.params.values['wind_timeout_s']:
            level = max(level, DiagnosticStatus.WARN)
            msg += ('; wind stow armed but no wind data (/wind_disturbance) received: it '
                    'cannot engage')
        if self.nonfinite_at_s is not None and now_s - self.nonfinite_at_s < 10.0:
            level = max(level, DiagnosticStatus.ERROR)
            msg += (f'; {self.nonfinite_outputs} non-finite controller output(s) replaced by '
                    'zero rate (controllers restarted; the last within 10 s)')
        faster = self._faster_than_the_plant()
        if faster:
            level = max(level, DiagnosticStatus.WARN)
            msg += ('; the plant\'s drives are slower than this node\'s limits (' + faster +
                    '): planning with the plant\'s (output limits, soft-limit braking, hold '
                    'points); set rate_limit_deg_s / accel_limit_deg_s2 to them')
        big = {src: size for src, (t, size) in self.oversized_corrections.items()
               if 0.0 <= now_s - t <= self._oversized_window_s()}
        if big:
            level = max(level, DiagnosticStatus.WARN)
            msg += ('; corrections dropped for their size (' + ', '.join(
                f'{src} {size:.0f} mdeg' for src, size in sorted(big.items())) +
                f' > max_correction_mdeg {self.params.values["max_correction_mdeg"]:g}): '
                'each such source falls back to nothing when its last good correction expires')
        if self.bank.schedule_fault:
            level = max(level, DiagnosticStatus.ERROR)
            msg += '; AZ gain schedule: ' + self.bank.schedule_fault
        if self.apply_fault:
            level = max(level, DiagnosticStatus.ERROR)
            msg += '; ' + self.apply_fault[1]
        if self.unawaited_sources:
            # their corrections are summed at whichever tick they happen to arrive: the same
            # run gives other commands on another machine (audit helper-71)
            level = max(level, DiagnosticStatus.WARN)
            msg += ('; lock-step: corrections from ' + ', '.join(sorted(self.unawaited_sources))
                    + ' are not awaited (add them to lockstep_wait_for): this run is not '
                    'deterministic')
        if self.wind_unawaited and self.stow.params.enabled:
            # a sample used at the tick it arrives before or after: stow times a tick apart
            level = max(level, DiagnosticStatus.WARN)
            msg += ('; lock-step: /wind_disturbance is not awaited (add wind_disturbance to '
                    'lockstep_wait_for): the wind stow is not deterministic')
        st = DiagnosticState(level, msg, {'mode': self.mode, 'ticks': self.ticks,
                                          'encoder_losses': self.encoder_losses,
                                          'watchdog_deferrals': self.watchdog_deferrals,
                                          'watchdog_stalls': self.watchdog_stalls,
                                          'encoder_loss_detected_after_ms':
                                              f'{1e3 * self.loss_detected_after_s:.1f}',
                                          'controller_type': self.bank.kind,
                                          'stow_state': self.stow.state,
                                          'stow_reason': self.stow.reason,
                                          'stow_engagements': self.stow.engagements,
                                          # (no wind sample yet: 'nan', as every numeric
                                          # key without a value; review helper-190, 8)
                                          'wind_speed_m_s': (
                                              'nan' if self.wind_speed_m_s is None
                                              else self.wind_speed_m_s),
                                          'wind_data_age_s': (
                                              f'{now_s - self.wind_rx_s:.2f}'
                                              if self.wind_rx_s is not None else 'nan'),
                                          'soft_limit_clamped': ','.join(self.clamped_axes)
                                          or 'none',
                                          'plant_final_limit': final or 'none',
                                          'nonfinite_outputs': self.nonfinite_outputs,
                                          'loop_mismatch_samples':
                                              self.loop_mismatch_samples,
                                          'plant_rate_limit_deg_s': self.plant_limits[0],
                                          'plant_accel_limit_deg_s2': self.plant_limits[1]})
        if self.ident is not None:
            st.values.update({'ident_phase': self.ident.phase, 'ident_reason': self.ident.reason,
                              'ident_samples': self.ident.samples})
            if self.ident_warning:
                st.values['ident_warning'] = self.ident_warning
            if self.ident_held:
                st.values['ident_held'] = self.ident_held
        if self.bank.schedule_el_deg is not None:
            st.values['az_design_el_deg'] = f'{self.bank.schedule_el_deg:g}'
        if self.lockstep:
            st.values['lockstep_waiting_for'] = ','.join(self.gate.waiting_for())
            st.values['lockstep_ticks'] = self.gate.ticks
        publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)

    def _cpp_overshoot(self) -> str:
        """Why the CPP in use overshoots large steps, else '' (also with the CPP off):
        dt (cpp_ko + cpp_kv) above 1 (eq 11.6, review-B F2), `cpp_ko` above the discrete
        no-overshoot bound v_max/D(v_max) (~2 a/(v_max + a dt), review-B F3) of the limits the
        CPP runs with (the plant's lower ones followed, cpp_accel_fraction applied), or the
        gain ko + kv exp(-beta e) asking more than the acceleration limit to stop below the
        cruise (review helper-175 F2; :func:`core.controller.cpp_overshoot_warning`)."""
        pre = getattr(self.bank.axes['az'], 'preprocessor', None)
        if pre is None or not self.params.values['cpp']:
            return ''
        return cpp_overshoot_warning(pre.ko, pre.accel_limit_deg_s2, pre.rate_limit_deg_s,
                                     kv=pre.kv, beta=pre.beta, dt_s=pre.dt_s)

    def wind_stale(self, now_s: float) -> bool:
        return (self.wind_rx_s is not None
                and now_s - self.wind_rx_s > self.params.values['wind_timeout_s'])

    def _stash_for_restart(self, callback, msg) -> None:
        """Lock-step: an input dropped for its stamp (ahead of the newest /encoder tick, or
        older than the one held) may be a restarted plant's new run, come before the sample
        that shows the restart: kept (the last few since the last tick worked) for
        :meth:`_lockstep_restart`, which takes those stamped at the new tick. Dropped for good, they stalled the loop until
        the plant's re-send (review helper-79, L1)."""
        if self.lockstep:
            self._restart_stash.append((callback, msg))

    def _lockstep_restart(self, old_ns: int, new_ns: int) -> None:
        """The lock-step time went back or the plant started over (LockstepGate): start over
        at the next tick, at the encoder (and its rate), with the inputs stamped at the new
        tick only: an input of the old run stamped later (a time gone back) or earlier (a
        plant started at a later epoch, whose tick 0 ran on the old run's command when the
        new run's was refused, review helper-79, L2) is forgotten. The new run's inputs that
        came before the sample and were dropped for their stamp are taken now."""
        t = new_ns * 1e-9
        self.get_logger().warning(
            f'lock-step time went from {old_ns * 1e-9:.3f} to {t:.3f} s (the plant '
            'started over, or a stray /encoder sample was ahead of the loop): starting over')
        self.initialized = False
        self.oversized_corrections.clear()      # (the old run's, review helper-128)
        if self.cmd is not None and self.cmd_ns != new_ns:
            self.cmd = None
            self.cmd_ns = -1
        # (stamps in s: the same tick within a microsecond, ticks are 1 ms apart or more)
        self.corrections = {k: c for k, c in self.corrections.items() if abs(c[3] - t) < 1e-6}
        self.feedback_corrections = {k: c for k, c in self.feedback_corrections.items()
                                     if k in self.corrections}
        if self.wind_rx_s is not None and self.wind_rx_s > t:
            self.wind_rx_s = self.wind_speed_m_s = None
        # the new run starts unstowed, its calm period unobserved (the old run's stow held a
        # calm new run stowed for the whole hold: review helper-100); engagements count on
        count = self.stow.engagements
        self.stow = WindStow(dataclasses.replace(self.stow.params))
        self.stow.engagements = self._engagements_acted = count
        self.stowed_at_tick = False
        stash, self._restart_stash = list(self._restart_stash), collections.deque(maxlen=8)
        for callback, msg in stash:
            if stamp_to_ns(msg.header.stamp) == new_ns:
                callback(msg)

    def _stop_point(self, msg: EncoderState) -> tuple[float, float]:
        """Where the antenna comes to rest from the encoder's position and rate, decelerating
        at the loop's acceleration limit (the CPP's share when it is on): ``y + v |v| / (2 a)``.
        The hold point of a command stream that stopped: holding the encoder position of that
        moment made a 0.8-deg/s slew run 0.89 deg past it and drive back (now 8 mdeg)."""
        v = self.params.values
        lim = self._limits_in_use()
        a = lim['accel_limit_deg_s2'] * (v['cpp_accel_fraction'] if v['cpp'] else BRAKE_FRACTION)
        # the measured rate within the drives' rate limit: a glitched (finite) 50 deg/s put
        # the hold point 3500 deg away, and the antenna slewed to the cable-wrap limit
        lim = lim['rate_limit_deg_s']
        az_rate = min(max(msg.az_rate_deg_s, -lim), lim)
        el_rate = min(max(msg.el_rate_deg_s, -lim), lim)
        return (stopping_point_deg(msg.az_deg, az_rate, a),
                stopping_point_deg(msg.el_deg, el_rate, a))

    def _set_hold(self, msg: EncoderState) -> None:
        """Hold where the antenna can stop (:meth:`_stop_point`); without the CPP along the
        braking curve there (:func:`core.controller.braking_reference`), else the CPP shapes
        the step to it."""
        self.hold_az, self.hold_el = self._stop_point(msg)
        self.brake_ref = None
        v = self.params.values
        self.hold_cpp = bool(v['cpp'])
        if not v['cpp']:
            in_use = self._limits_in_use()
            lim = in_use['rate_limit_deg_s']
            self.brake_ref = (self._now_s(), in_use['accel_limit_deg_s2'] * BRAKE_FRACTION,
                              [(msg.az_deg, min(max(msg.az_rate_deg_s, -lim), lim)),
                               (msg.el_deg, min(max(msg.el_rate_deg_s, -lim), lim))])

    def _hold_moving(self, msg: EncoderState) -> None:
        """HOLD from a motion the controllers did not command to stop (the commands stopped,
        a wind stow released): without the CPP the controllers also take the antenna over as
        it moves (:meth:`_continue_moving`): the integral wound up in a saturated slew acted
        on the stop and reversed the antenna by 1.06 deg, settling in 67 s (audit
        helper-114). With the CPP its own state shapes the stop."""
        if self.params.values['cpp']:
            self._set_hold(msg)
        else:
            self._continue_moving(msg)

    def _hold_reference(self, now_s: float) -> tuple[float, float, float, float]:
        """The HOLD reference (az, el, az rate, el rate): the hold point at rest, or without
        the CPP the braking curve to it (:meth:`_set_hold`)."""
        if self.brake_ref is None:
            return self.hold_az, self.hold_el, 0.0, 0.0
        t0, a, axes = self.brake_ref
        (r_az, v_az), (r_el, v_el) = (braking_reference(y, rate, a, now_s - t0)
                                      for y, rate in axes)
        return r_az, r_el, v_az, v_el

    def _continue_moving(self, msg: EncoderState, hold: bool = True) -> None:
        """Back from a white-noise test or an encoder outage to the position loop, or into a
        HOLD without the CPP: the controllers take over the antenna as it moves (its measured
        rates, at the acceleration limit from there) and, `hold`, hold where it can stop.
        `resume` alone restarted the output at zero: a step of 0.79 deg/s in one tick."""
        self.bank.resume(msg.az_deg, msg.el_deg)
        if not msg.braking:
            self.bank.start_moving(msg.az_deg, msg.el_deg, msg.az_rate_deg_s,
                                   msg.el_rate_deg_s)
        if hold:
            self._set_hold(msg)

    def _stamp_now_s(self) -> float:
        """The time an input's stamp is judged against: in lock-step the latest /encoder tick
        received (not the last one worked: after a plant restart the new tick's command must
        pass before that tick can be worked), else the ROS clock (the stamps' clock)."""
        return self.lock_seen_s if self.lockstep else self.get_clock().now().nanoseconds * 1e-9

    def _rx_s(self, msg) -> float:
        """Receive time of an input: in lock-step the tick it is stamped for, else the steady
        clock (:meth:`_now_s`)."""
        return stamp_to_s(msg.header.stamp) if self.lockstep else self._now_s()

    def _now_s(self) -> float:
        """The time ages and durations are measured on: in lock-step the sim time of the
        tick being answered; in real time the steady clock. On the system clock a step back
        of it (NTP, a leap second) made every age negative: a stopped command stream was
        fresh for the step plus command_timeout_s (TRACK on a frozen reference with its rate
        fed forward instead of HOLD), the watchdog, the correction and wind expiries and the
        braking curve went back with it (audit helper-126, F3). Stamps are judged on the ROS
        clock (:meth:`_stamp_now_s`)."""
        if self.lockstep:                 # the sim time of the tick being answered
            return self.lock_now_s
        return self._steady_s()

    @staticmethod
    def _steady_s() -> float:
        return time.monotonic()


def main(args=None) -> int:
    return run_node(PositionControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
