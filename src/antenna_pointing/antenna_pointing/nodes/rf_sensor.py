"""rf_sensor: simulated RF beam sensor and RF beam controller (book Ch. 12) as a ROS 2 node.

Thin adapter over `core.rf`. Each /encoder sample (the servo clock) it

1. forms the TRUE target: the latest /pointing_command (brought to the encoder time with its
   rate) plus a configurable offset in EL/XEL -- constant (`target_offset_*_mdeg`), slow drift
   (`target_drift_*_mdeg_s`, integrated tick by tick: a rate set at runtime moves the target on
   from where it is, without a jump) and a step (`target_step_*_mdeg` at `target_step_time_s`
   after the first encoder sample);
2. computes the true beam error `target - beam` (EncoderState.beam_az_deg/beam_el_deg is the true
   RF beam) in EL/XEL (xel = daz cos(el)) and the received power (eq 12.18, `core.rf.RfReceiver`:
   beamwidth, `snr_db`);
3. runs the selected `mode`:
   * `monopulse`: `core.rf.MonopulseDetector` (linear or nonlinear Fig. 12.9b, 0.1-s delay) and the
     RF integrator k/s (eq 12.8, `rf_gain`, book 0.75 over PI) each sample;
   * `conscan`, `sliding`, `lissajous`, `rosette`: the scan offset (eq 12.11/12.29/12.36) is added
     to the correction; `core.rf.ScanEstimator` estimates the target offset from the power at the
     end of each scan period (`sliding`: every `sliding_update_s` over the last period,
     Ch. 12.3.2) using the measured antenna offsets (encoder - command), and the RF controller
     applies `scan_gain` of the estimated error (`c += g (s_hat - c)`);
   * `off`: no sensing; the accumulated correction is held (frozen).
4. publishes /rf_beam_error (measured error, power) and /pointing_correction (source
   'rf_sensor': EL = scan_el + c_el, XEL = scan_xel + c_xel; AZ = 0 -- the position controller
   turns XEL into AZ by 1/cos(el)). With `closed_loop` false the correction is the scan only.

Opening the loop (`closed_loop` false) fades the accumulated correction out over
`CORRECTION_FADE_S` and restarts the RF integrator from 0, so closing it again starts from the
uncorrected command (no step): it used to freeze the correction and add the stale value back in
one tick when the loop closed, up to max_correction_mdeg. While open, /rf_beam_error is the
whole measured error (no correction applied).

Mode and parameter changes are validated (e.g. scan radius >= beamwidth, non-positive period, NaN
are rejected with a reason) and applied at the next encoder sample; the accumulated correction is
kept (bumpless); a change of the scan in use restarts its estimator window, while the scan goes
on at its phase (a new period or radius moves the antenna on without a jump; a switch between
scan types starts the new pattern at the same phase); a change passes only what changed to the
core objects (a seed restarts a noise stream, nothing else does: a beamwidth or a detector
change too is made in place, the detector's delay line and noise go on). A combination is checked
against the constraints of the mode in use only (a `scan_period_s` below `sliding_update_s` is
fine in `conscan`): switching into a mode checks that mode's constraints and refuses the switch
with the reason; a change of a parameter that only one other scan uses (its radius or
harmonics, `sliding_update_s`) is checked against that scan too, so a bad value is refused at
once rather than at the switch.

Scan windows that give no estimate (the correction holds, /rf_beam_error `valid` false,
/diagnostics WARN with the reason, `rejected_estimates` counted over every scan): the target
outside the beam (mean power below 0.1 p0), the antenna not following the scan (its measured
offsets spread less than a quarter of the radius: a stopped position loop, a braked plant, a
constant /encoder; such a window crashed the node or ran the correction to its clamp), an
estimate more than a beamwidth from the scan centre (noise), an estimate whose 1-sigma
uncertainty (eq 12.28 covariance from the fit's residuals, /diagnostics
`estimate_sigma_{el,xel}_mdeg`) exceeds `max_estimate_sigma_mdeg` (noise: a low SNR or a small
radius).

Out of lock: the monopulse detector (linear or nonlinear) has no measurement while the sum
channel is below the difference channel's null leakage (beam more than ~1.6 beamwidths off the
target at the 30 dB null, as in a slew): the RF integrator holds, /rf_beam_error is `valid`
false (with the last good measurement), /diagnostics is WARN and counts `out_of_lock_ticks`.
Out of lock for `lock_timeout_s` (default 10 s) with a correction held, the correction fades
back to 0, the blind pointing on the predicts, from where the detector can lock again
(`lock_resets`; a held correction that had taken the beam out of the lock range, or one held
through a long slew onto another target, kept the beam out of it for good).

RF loop stability: `rf_gain` x `monopulse_delay_s` >= pi/2 is refused (no position loop keeps
the k/s loop with that delay stable, `core.rf.monopulse_gain_reason`); a loop that goes unstable
anyway (a gain above Table 12.2's critical gain) swings its correction from side to side, and
after 3 clamp-to-clamp swings, or (monopulse) 5 lock losses within a minute each from the
target (within half a beamwidth of it in the 2 s before; core.rf.RfBeamController) while the
command held still (a command that jumped by more than 1 mdeg or moved faster than 0.05 deg/s
in the 2 s before -- a nod, a step, a slew -- takes the beam out of lock by the position
loop's lag: not counted), the RF controller opens the loop itself: correction 0 (faded over
2 s), /diagnostics ERROR with the reason, `loop_trips` counted, until one of rf_gain,
scan_gain, max_correction_mdeg, closed_loop, mode or monopulse_delay_s is changed.

Stale commands: when the latest /pointing_command is older than `command_timeout_s` (default
0.5 s, the position controller's own timeout: from then on the controller holds where the
antenna can stop and ignores corrections) the sensor suspends sensing and /diagnostics is WARN
('pointing commands stale'). Meanwhile no scan offset is added (the scan stops, as the antenna
holds), no estimate is made and the RF integrator does not move (the true target, the command,
is unknown: the power would be measured against a command that no longer applies and would wind
the correction up); the accumulated correction is held and still published each tick (a
lock-step controller awaits it), /rf_beam_error is `valid` false. When commands come back the
scan (or monopulse delay line) restarts from its origin with a fresh window, so no estimate mixes
samples from before and after the gap; the held correction continues bumplessly. A restarted
(or new) monopulse delay line has no measurement until the first one comes through it
(`monopulse_delay_s`): /rf_beam_error is `valid` false, the integrator holds, and it is not
counted as out of lock.

Lock-step: a restarted plant's run starts as a fresh node would (the RF correction, a tripped
loop, the scan and its shaping, the detector and the noises from their seeds, the target drift
and step start over); its tick-0 command and corrections that came before the /encoder sample
showing the restart are taken at the restart. A tick whose command was refused for its content
with no good command held is still answered: a zero correction stamped with the tick. Real
time: an /encoder tick further ahead than the time since the last sample allows (a stray
sample) is taken as one tick (`tick_jumps`), so the target's drift and step do not jump.

Topics
  sub /encoder             antenna_interfaces/EncoderState        deg (beam_* = true RF beam)
  sub /pointing_command    antenna_interfaces/PointingCommand     deg, deg/s
  sub /pointing_correction antenna_interfaces/PointingCorrection  mdeg, the other sources' (tlc_lookup)
  pub /rf_beam_error       antenna_interfaces/RfBeamError         mdeg, normalized power
  pub /pointing_correction antenna_interfaces/PointingCorrection  mdeg (source rf_sensor)
  pub /diagnostics         diagnostic_msgs/DiagnosticArray        1 Hz
"""
from __future__ import annotations

import collections
import math
import time

from antenna_interfaces.msg import EncoderState, PointingCommand, PointingCorrection, RfBeamError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core import rf
from antenna_pointing.nodes.common import stamp_reason
from antenna_pointing.core.wrap import clamped_cos_el
from antenna_pointing.nodes.common import diagnostics_timer, live_corrections_deg
from antenna_pointing.nodes.common import correction_timeout_reason, stream_timeout_reason
from antenna_pointing.nodes.common import (dropped_stale_sample, encoder_sample_key, offer_encoder,
                                           LOCKSTEP_PARAM, SCHEDULING_PARAMS, aux_encoder_qos,
                                           lockstep_wait_param, parse_wait_for,
                                           command_reject_reason, DiagnosticState, InputGuard,
                                           LockstepGate, ParameterBridge, ParamSpec,
                                           position_reject_reason, publish_diagnostics, run_node,
                                           stamp_to_ns, stamp_to_s, StartupError, ThreadScheduling,
                                           use_sim_time)

NODE_NAME = 'rf_sensor'
#: the other /pointing_correction sources: dropped beyond this magnitude (mdeg)
MAX_OTHER_CORRECTION_MDEG = 500.0
#: the accumulated RF correction fades out over this time when the loop is opened (s)
CORRECTION_FADE_S = 2.0
#: a scan update's step of the correction is published through a critically damped filter of
#: this natural frequency (rad/s; 95 % of a step in 1.9 s)
SCAN_STEP_OMEGA = 2.5
#: real time: an /encoder tick may run ahead of the node's receive clock by this much (s; the
#: stamps' and the executor's jitter) before the jump is taken for a stray sample (_work)
TICK_JUMP_SLACK_S = 1.0
#: a command faster than this (deg/s, on the sky) is a slew: the RF trip does not count lock
#: losses then (sidereal tracking is 0.004 deg/s, a deep-space target less)
SLEW_RATE_DEG_S = 0.05
MODES = ('off', 'monopulse', 'conscan', 'sliding', 'lissajous', 'rosette')
SCAN_OF_MODE = {'conscan': 'conscan', 'sliding': 'conscan', 'lissajous': 'lissajous',
                'rosette': 'rosette'}

PARAMS = [
    LOCKSTEP_PARAM,
    lockstep_wait_param('pointing_command', 'pointing_command; tlc_lookup, whose corrections '
                        'the scan offsets are measured with (await it when it runs: else the '
                        'estimate takes its correction of this tick or of the last one, by '
                        'arrival order)'),
    ParamSpec('mode', 'off', 'RF sensing: ' + ', '.join(MODES) + ' (Ch. 12).', choices=MODES),
    ParamSpec('closed_loop', True, 'Close the RF loop: add the accumulated RF correction.'),
    ParamSpec('servo_rate_hz', 50.0, 'Encoder rate (sample period of the sensor).', min=1.0,
              max=1000.0, read_only=True),
    ParamSpec('target_offset_el_mdeg', 0.0, 'True target minus command, EL (mdeg).',
              min=-100.0, max=100.0),
    ParamSpec('target_offset_xel_mdeg', 0.0, 'True target minus command, XEL (mdeg).',
              min=-100.0, max=100.0),
    ParamSpec('target_drift_el_mdeg_s', 0.0, 'Target drift rate, EL (mdeg/s), integrated from '
              'the tick it is set (a change moves the target on without a jump).', min=-10.0,
              max=10.0),
    ParamSpec('target_drift_xel_mdeg_s', 0.0, 'Target drift rate, XEL (mdeg/s), integrated '
              'from the tick it is set.', min=-10.0, max=10.0),
    ParamSpec('target_step_time_s', 1e9, 'Time of the target step after the first encoder '
              'sample (s).', min=0.0, max=1e9),
    ParamSpec('target_step_el_mdeg', 0.0, 'Target step, EL (mdeg).', min=-100.0, max=100.0),
    ParamSpec('target_step_xel_mdeg', 0.0, 'Target step, XEL (mdeg).', min=-100.0, max=100.0),
    ParamSpec('beamwidth_mdeg', 17.0, 'Half-power beamwidth h (eq 12.18; Ka band 17).',
              min=0.1, max=10000.0),
    ParamSpec('snr_db', 200.0, 'Carrier power SNR: power noise = p0 10^(-snr/20) (scans).',
              min=-20.0, max=300.0),
    ParamSpec('rf_gain', 0.75, 'Monopulse RF controller gain k of k/s (eq 12.8; 0.75 over PI, '
              '1.0 over LQG), 1/s. Refused at rf_gain x monopulse_delay_s >= pi/2 (unstable '
              'over any position loop); above the critical gain of Table 12.2 the loop opens '
              'itself (ERROR, loop_trips).', min=0.0, max=40.0),
    ParamSpec('scan_gain', 1.0, 'Fraction of the estimated scan error applied per estimate.',
              min=0.0, max=1.5),
    ParamSpec('max_correction_mdeg', 100.0, 'Clamp of the accumulated correction (mdeg).',
              min=0.001, max=1000.0),
    # audit helper-162: the power-gate limit said (ScanEstimator.check_pattern refuses it)
    ParamSpec('conscan_radius_mdeg', 1.55, 'Conscan (and sliding) radius (Ch. 12.3.1); must '
              'be below 0.911 beamwidth_mdeg, where the on-target mean power (eq 12.21) falls '
              'below the estimator\'s power gate (0.1 of p0) and every window would be '
              'rejected.', min=0.01, max=1000.0),
    ParamSpec('lissajous_radius_mdeg', 1.55, 'Lissajous radius (Fig. 12.20); the pattern '
              'reaches sqrt 2 times it from the centre, which must be below beamwidth_mdeg.',
              min=0.01, max=1000.0),
    ParamSpec('rosette_radius_mdeg', 1.10, 'Rosette radius (Fig. 12.23); the pattern reaches '
              'twice it from the centre, which must be below beamwidth_mdeg.',
              min=0.01, max=1000.0),
    ParamSpec('scan_period_s', 60.0, 'Scan period T of every scan type (Ch. 12.3.1: 60 s); at '
              'least 8 max(n, m) servo samples of the scan in use, at least max(n, m) / '
              'max_scan_frequency_hz (and at least sliding_update_s in mode sliding); a switch '
              'to a scan it does not suit is refused. A change keeps the scan phase, and the '
              'step to the new pattern (mode, radius) fades out over one scan period, held '
              'to 0.5-5 s (1 s to a mode without a scan).',
              min=0.1, max=3600.0),
    ParamSpec('max_scan_frequency_hz', 1.0, 'Highest scan harmonic allowed, max(n, m) / '
              'scan_period_s (Hz): the antenna must follow the scan as a rigid body, below its '
              'first structural modes (34-m: 2-3 Hz), or the beam differs from the encoder the '
              'estimate uses (a 0.5-s conscan diverged to 18 mdeg). Raise it for a stiffer '
              'antenna.', min=0.01, max=25.0),
    ParamSpec('sliding_update_s', 5.0, 'Sliding-window update interval dT (Ch. 12.3.2); at '
              'most scan_period_s, checked in mode sliding, when switching to it and when '
              'this is changed (other modes do not use it).', min=0.02, max=3600.0),
    ParamSpec('lissajous_n', 3, 'Lissajous EL harmonic n (eq 12.29).', min=1, max=50),
    ParamSpec('lissajous_m', 4, 'Lissajous XEL harmonic m (eq 12.29).', min=1, max=50),
    ParamSpec('rosette_n', 1, 'Rosette harmonic n (eq 12.36).', min=1, max=50),
    ParamSpec('rosette_m', 3, 'Rosette harmonic m (eq 12.36).', min=1, max=50),
    ParamSpec('estimator', 'log', 'Scan least squares: log (exact without noise, eq 12.31; '
              'biased below ~15 dB SNR) or linear (eq 12.22-12.28: a first-order bias, robust '
              'at low SNR).', choices=('log', 'linear')),
    ParamSpec('monopulse_detector', 'linear', 'Monopulse detector: linear or nonlinear '
              '(Fig. 12.9b).', choices=('linear', 'nonlinear')),
    ParamSpec('monopulse_noise_mdeg', 0.0, 'Monopulse receiver (BVR) noise, 1 sigma (mdeg).',
              min=0.0, max=100.0),
    ParamSpec('monopulse_delay_s', 0.1, 'Monopulse measurement delay (Ch. 12.2.5).', min=0.0,
              max=10.0),
    ParamSpec('monopulse_snr_db_hz', 200.0, 'Nonlinear detector: Pc/N0 (dB-Hz).', min=-20.0,
              max=300.0),
    # audit helper-162: the leak's boresight shift said, and the null depths with no detector
    # zero refused (MonopulseDetector._check, through validate_all)
    ParamSpec('null_depth_db', 30.0, 'Monopulse null depth (dB; Fig. 12.9b). Sets the lock '
              'range of both detectors: out of lock (no measurement, correction held) where '
              'the sum channel is below the null leakage, 1.58 beamwidths off at 30 dB. '
              'Nonlinear detector: the leak is the book\'s coherent signal added to the '
              'difference pattern (Ch. 12.2.5), which also moves the detector\'s zero: the '
              'loop settles with the beam about 10^(-null/20) x slope range above the target '
              'in EL (0.39 mdeg at 30 dB, 1.24 at 20 dB) while the measured error reads 0; '
              'refused where the leak reaches the difference pattern\'s peak and the detector '
              'has no zero (below 7.44 dB at Ka band).',
              min=1.0, max=300.0),
    ParamSpec('calib_phase_deg', 0.0, 'Nonlinear detector: calibration phase error (deg).',
              min=-89.0, max=89.0),
    ParamSpec('monopulse_demod_noise_deg', 0.0, 'Nonlinear detector: receiver demodulation '
              'noise eta_phi, 1 sigma (deg; Fig. 12.9b).', min=0.0, max=90.0),
    ParamSpec('spin_amplitude', 0.0, 'Scans: harmonic carrier power variation, fraction of p0 '
              '(eq 12.18, Fig. 12.25; e.g. a spinning spacecraft).', min=0.0, max=0.99),
    ParamSpec('spin_frequency_hz', 0.0, 'Scans: frequency of the power variation (Hz).',
              min=0.0, max=25.0),
    ParamSpec('position_noise_el_mdeg', 0.0, 'Scans: antenna position noise in EL seen by the '
              'receiver, 1 sigma per sample (Tables 12.3-12.4: 1 mdeg).', min=0.0, max=100.0),
    ParamSpec('position_noise_xel_mdeg', 0.0, 'Scans: antenna position noise in XEL, 1 sigma '
              'per sample.', min=0.0, max=100.0),
    ParamSpec('seed', 0, 'Random seed of the noises.', min=0, max=2**31 - 1),
    ParamSpec('lock_timeout_s', 10.0, 'Monopulse: out of lock for this long, the correction '
              'fades back to 0 (blind pointing on the predicts), from where the detector can '
              'lock again.', min=0.1, max=3600.0),
    ParamSpec('limit_cycle_warn_beamwidths', 0.2, 'Monopulse, closed loop: /diagnostics WARN '
              'when the slow part of the measured error (detector noise removed, '
              'core.rf.LimitCycleMonitor; not while the command moves) exceeds this many '
              'beamwidths rms in two consecutive 10-s blocks: an oscillation in lock (a gain '
              'above the critical one, Table 12.2, or a calibration phase error) that the trip '
              'does not catch, or a strong disturbance (19 m/s wind); 0 = off.',
              min=0.0, max=2.0),
    ParamSpec('max_estimate_sigma_mdeg', 1.0, 'Scans: no estimate whose 1-sigma uncertainty '
              '(eq 12.28 covariance from the fit residuals) exceeds this (mdeg): noise, from a '
              'low SNR or a small radius, would step the correction.', min=0.001, max=1000.0),
    ParamSpec('correction_timeout_s', 2.0, 'The other /pointing_correction sources (tlc_lookup) '
              'silent for longer are left out of the measured scan offsets; set it to the '
              'position controller\'s correction_timeout_s, after which it drops them too. '
              'Must be at least two servo periods (they come at the servo rate).',
              min=0.01, max=3600.0),
    ParamSpec('command_timeout_s', 0.5, 'Pointing commands older than this are stale (the '
              'position controller holds after its own command_timeout_s, 0.5 s): sensing is '
              'suspended (no scan offset, no estimate, the correction held) and /diagnostics '
              'is WARN until they come back; then the scan restarts. Must be at least two '
              'servo periods (the commands come at the servo rate).', min=0.02, max=60.0),
]
MONO_KEYS = ('monopulse_detector', 'monopulse_noise_mdeg', 'monopulse_delay_s',
             'monopulse_snr_db_hz', 'null_depth_db', 'calib_phase_deg',
             'monopulse_demod_noise_deg', 'beamwidth_mdeg', 'seed')
RECEIVER_KEYS = ('beamwidth_mdeg', 'snr_db', 'spin_amplitude', 'spin_frequency_hz',
                 'position_noise_el_mdeg', 'position_noise_xel_mdeg', 'seed')


def receiver_kwargs(v: dict) -> dict:
    """RfReceiver kwargs (eq 12.18 and the Ch. 12.3.5 disturbances) of parameter set `v`."""
    return {k: v[k] for k in RECEIVER_KEYS}


def scan_pattern_kwargs(v: dict) -> dict:
    """ScanPattern kwargs for the scan mode of parameter set `v` (conscan for non-scan modes)."""
    kind = SCAN_OF_MODE.get(v['mode'], 'conscan')
    n, m = {'conscan': (1, 1), 'lissajous': (v['lissajous_n'], v['lissajous_m']),
            'rosette': (v['rosette_n'], v['rosette_m'])}[kind]
    return dict(kind=kind, radius_mdeg=v[f'{kind}_radius_mdeg'], period_s=v['scan_period_s'],
                n=n, m=m)


def build_scan(v: dict, dt_s: float) -> rf.ScanEstimator:
    """Scan estimator for the parameters `v` (ValueError with the reason if invalid)."""
    pattern = rf.ScanPattern(**scan_pattern_kwargs(v))
    return rf.ScanEstimator(pattern, dt_s, beamwidth_mdeg=v['beamwidth_mdeg'],
                            sliding=v['mode'] == 'sliding', update_s=v['sliding_update_s'],
                            estimator=v['estimator'], max_frequency_hz=v['max_scan_frequency_hz'],
                            max_sigma_mdeg=v['max_estimate_sigma_mdeg'])


#: MonopulseDetector keyword of each node parameter (seed: the node's + 1)
MONO_KWARGS = {'monopulse_detector': 'detector', 'monopulse_noise_mdeg': 'noise_mdeg',
               'monopulse_delay_s': 'delay_s', 'beamwidth_mdeg': 'beamwidth_mdeg',
               'monopulse_snr_db_hz': 'snr_db', 'null_depth_db': 'null_depth_db',
               'calib_phase_deg': 'calib_phase_deg', 'monopulse_demod_noise_deg': 'demod_noise_deg',
               'seed': 'seed'}


def monopulse_kwargs(v: dict, keys=None) -> dict:
    """MonopulseDetector kwargs of parameter set `v` (only `keys`, if given)."""
    return {MONO_KWARGS[k]: (v[k] + 1 if k == 'seed' else v[k])
            for k in (MONO_KWARGS if keys is None else keys) if k in MONO_KWARGS}


def build_monopulse(v: dict, dt_s: float) -> rf.MonopulseDetector:
    return rf.MonopulseDetector(dt_s, **monopulse_kwargs(v))


#: parameters that only one scan mode uses (conscan_radius_mdeg: sliding too, whose
#: constraints include conscan's); the shared ones are scan_period_s, beamwidth_mdeg, estimator
OWN_SCAN_PARAMS = {'conscan_radius_mdeg': 'conscan', 'sliding_update_s': 'sliding',
                   'lissajous_radius_mdeg': 'lissajous', 'lissajous_n': 'lissajous',
                   'lissajous_m': 'lissajous', 'rosette_radius_mdeg': 'rosette',
                   'rosette_n': 'rosette', 'rosette_m': 'rosette'}
SHARED_SCAN_KEYS = ('scan_period_s', 'beamwidth_mdeg', 'estimator', 'mode',
                    'max_scan_frequency_hz')


def scan_keys_of(mode: str) -> set:
    """The parameters the scan estimator of `mode` is built from (empty: not a scan mode)."""
    if mode not in SCAN_OF_MODE:
        return set()
    return set(SHARED_SCAN_KEYS) | {k for k, m in OWN_SCAN_PARAMS.items()
                                    if m == mode or (m == 'conscan' and mode == 'sliding')}


def validate_all(v: dict, dt_s: float, changes: dict | None = None) -> str | None:
    """Reason why the parameter set `v` cannot run, else None (uses the core validators).

    The scan constraints are those of the mode in use (`v['mode']`: a switch into a mode is
    checked here with that mode's); a scan that is not in use is checked only when `changes`
    touch a parameter it alone uses, so a shared parameter (scan_period_s, beamwidth_mdeg) is
    never refused for a mode that is not running."""
    # the other sources' corrections (tlc_lookup) come at the servo rate: a timeout under two
    # periods left them out of every scan offset (audit helper-133, F2)
    reason = correction_timeout_reason(v['correction_timeout_s'], 1.0 / dt_s)
    if reason:
        return reason
    # /pointing_command comes at the servo rate on trajectory_predict's timer: at its 0.02-s
    # minimum (one period) one late command suspended sensing and restarted the scan (audit
    # helper-174, F2)
    reason = stream_timeout_reason('command_timeout_s', v['command_timeout_s'], 1.0 / dt_s,
                                   '/pointing_command (at the servo rate)')
    if reason:
        return reason
    mode = v['mode']
    check = [mode] if mode in SCAN_OF_MODE else []
    for k in changes or ():
        owner = OWN_SCAN_PARAMS.get(k)
        if owner is not None and owner not in check:
            check.append(owner)
    try:
        for m in check:
            try:
                build_scan({**v, 'mode': m}, dt_s)
            except ValueError as exc:
                raise ValueError(f'mode {m}: {exc}') from None
        build_monopulse(v, dt_s)
        reason = rf.monopulse_gain_reason(v['rf_gain'], v['monopulse_delay_s'])
        if reason:
            return reason
        rf.RfReceiver(**receiver_kwargs(v))
        rf.RfBeamController(dt_s, **controller_kwargs(v))
    except ValueError as exc:
        return str(exc)
    return None


def controller_kwargs(v: dict) -> dict:
    """RfBeamController kwargs of parameter set `v`."""
    return dict(k=v['rf_gain'], scan_gain=v['scan_gain'],
                max_correction_mdeg=v['max_correction_mdeg'], enabled=v['closed_loop'],
                lock_timeout_s=v['lock_timeout_s'],
                # the anti-windup's backstop: inside the lock range (RfBeamController doc)
                follow_limit_mdeg=1.25 * v['beamwidth_mdeg'])


#: a change of any of these closes an RF loop that opened itself again
REARM_KEYS = ('rf_gain', 'scan_gain', 'max_correction_mdeg', 'closed_loop', 'mode',
              'monopulse_delay_s')

#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = PARAMS + SCHEDULING_PARAMS
#: what rf_sensor may await in lock-step (lockstep_wait_for)
LOCKSTEP_INPUTS = ('pointing_command', 'tlc_lookup')

class RfSensorNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self.dt_s = None
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        self.dt_s = 1.0 / v['servo_rate_hz']
        reason = validate_all(v, self.dt_s)
        if reason:
            raise StartupError(reason)
        self.receiver = rf.RfReceiver(**receiver_kwargs(v))
        self.rfc = rf.RfBeamController(self.dt_s, **controller_kwargs(v))
        self.scan = build_scan(v, self.dt_s) if v['mode'] in SCAN_OF_MODE else None
        self.mono = build_monopulse(v, self.dt_s)
        self.cycle = rf.LimitCycleMonitor(self.dt_s)    # an oscillation in lock (monopulse)
        self.cycle_watching = False     # the monitor has samples of the running loop
        self.guard = InputGuard(self)
        self.cmd = None
        self.cmd_rx_s = 0.0             # receive time of self.cmd (lock-step: its stamp)
        self.stale = False
        self.rate_mismatch = None       # why the plant's servo rate is not this node's
        self.stale_ticks = 0
        self.out_of_lock_ticks = 0      # monopulse samples with the detector out of lock
        self.not_following_events = 0   # monopulse: times the integrator was held (anti-windup)
        self.duplicate_samples = 0      # real time: the last /encoder sample again, not taken
        self.last_sample_key = None
        self.not_following_reported = False
        self.loop_trips = 0             # times the RF loop opened itself (RfBeamController)
        self.rejected_estimates = 0     # scan windows that gave no estimate (all scans)
        self.last_reject_reason = None  # why the last window gave none (None: it gave one)
        self.last_estimate_t = None     # node time of the last estimate
        self.tick0 = None
        self.last_tick = None
        self.last_tick_rx_s = 0.0       # receive time of the last tick worked (_rx_s)
        self.tick_jumps = 0             # real time: /encoder ticks too far ahead (_work)
        self.t_ticks = 0                # ticks since the first sample (the node's time)
        self.scan_u = 0.0               # scan phase, periods since the scan origin (mod 1)
        self.scan_out = (0.0, 0.0)      # the scan offset last published (EL, XEL mdeg)
        self.blend_pending = False      # a scan change: blend from scan_out at the next tick
        self.blend = None               # [d_el, d_xel, time left s, duration s]
        self.corr_fade = None           # the correction fading out of an opened loop, as blend
        self.scan_c = None              # the scan correction last published (EL, XEL mdeg)
        self.scan_v = (0.0, 0.0)        # ... and its rate (mdeg/s): _shape_scan_step
        self._prev_cmd = None           # (t, az, el, rates) of the last tick's command
        self._moved_until = -1.0        # the command moved: RF lock losses until then not counted
        self.samples = 0
        self.estimates = 0
        self.last_meas = (0.0, 0.0)
        self.valid = False
        self.last_true_error = (0.0, 0.0)
        self.last_power = 0.0
        self.drift_mdeg = [0.0, 0.0]    # accumulated target drift (EL, XEL)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub_err = self.create_publisher(RfBeamError, 'rf_beam_error', qos)
        self.pub_corr = self.create_publisher(PointingCorrection, 'pointing_correction', qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(PointingCommand, 'pointing_command', self._on_command, qos)
        self.create_subscription(EncoderState, 'encoder', self._on_encoder, aux_encoder_qos())
        self.create_subscription(PointingCorrection, 'pointing_correction',
                                 self._on_correction, qos)
        self.other_corrections = {}     # source -> (az, el, xel mdeg, receive time)
        self._restart_stash = collections.deque(maxlen=8)   # (_stash_for_restart)
        self.lockstep = v['lockstep']
        self.unawaited_sources: set[str] = set()   # lock-step: correction sources not awaited
        if self.lockstep:
            # the encoder tick t is worked once the pointing command stamped t is in
            use_sim_time(self)
            self.gate = LockstepGate(parse_wait_for(v['lockstep_wait_for'], LOCKSTEP_INPUTS))
            self.gate.on_restart = self._lockstep_restart
        diagnostics_timer(self, self._diagnostics)
        self.get_logger().info(f'rf_sensor: mode {v["mode"]}, closed_loop {v["closed_loop"]}')

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        if self.dt_s is None:
            return None     # start-up: checked in __init__ with the servo rate
        return validate_all(candidate, self.dt_s, changes)

    def _apply_params(self, t_s: float) -> None:
        changes = self.params.take_pending()
        if not changes:
            return
        v = self.params.values
        # only what changed: a `seed` among the changes restarts the noise stream, and every
        # change (a gain, a scan period) used to pass it again and replay the same noise
        rx = {k: v[k] for k in RECEIVER_KEYS if k in changes}
        if rx:
            self.receiver.set_params(**rx)
        self.rfc.set_params(**controller_kwargs(v))
        if self.rfc.tripped and any(k in REARM_KEYS for k in changes):
            self.rfc.rearm()
            self.get_logger().info(f'RF loop re-armed ({", ".join(sorted(changes))} changed)')
        if 'closed_loop' in changes and not v['closed_loop']:
            # opened: the correction fades out and the integrator restarts from 0, so a
            # loop closed again starts from the uncorrected command (module docstring)
            self._fade_out(self.rfc.el_mdeg, self.rfc.xel_mdeg)
            self.rfc.reset()
        if 'max_estimate_sigma_mdeg' in changes and self.scan is not None:
            self.scan.set_params(max_sigma_mdeg=v['max_estimate_sigma_mdeg'])  # window kept
        if 'mode' in changes or any(k in scan_keys_of(v['mode']) for k in changes):
            self.blend_pending = True   # no step in the scan offset (see _blend_scan)
        if any(k in scan_keys_of(v['mode']) for k in changes):
            # a new estimator window; the scan goes on at its phase (scan_u), so a period or
            # radius change moves the antenna on without a jump (restarting at the origin
            # stepped the offset by up to twice the radius)
            self.scan = build_scan(v, self.dt_s)
            self.last_estimate_t = None
            self.valid = False
        elif v['mode'] not in SCAN_OF_MODE:
            self.scan = None
        mono = [k for k in MONO_KEYS if k in changes]
        if mono:
            # delay line and noise go on (a detector or beamwidth change rebuilt the detector:
            # its noise replayed from the seed and its delay line restarted: audit helper-122)
            kw = monopulse_kwargs(v, mono)
            if 'beamwidth_mdeg' in changes:     # (the slope range is derived from it)
                kw['slope_range_mdeg'] = rf.MonopulseDetector.slope_range_for(
                    v['beamwidth_mdeg'])
            self.mono.set_params(**kw)
        if changes.get('mode') == 'monopulse':
            self.mono.reset()
        if 'mode' in changes or 'monopulse_delay_s' in changes:
            self.rfc.reset_lock_timer()
        self.get_logger().info(f'applied {changes}')

    def _command_moving(self, t_s: float, az: float, el: float, cmd, cos_el: float) -> bool:
        """A command that jumped (more than 1 mdeg from the last one carried on at its rate:
        a nod, a step, a new target) or moves fast (above SLEW_RATE_DEG_S) takes the beam
        out of lock by the position loop's lag: for the next 2 s a lock loss is not the RF
        loop's and does not count towards its trip (RfBeamController.forget_target)."""
        prev = self._prev_cmd
        self._prev_cmd = (t_s, az, el, cmd.az_rate_deg_s, cmd.el_rate_deg_s)
        moved = math.hypot(cmd.az_rate_deg_s * cos_el, cmd.el_rate_deg_s) > SLEW_RATE_DEG_S
        if prev is not None:
            dt = t_s - prev[0]
            j_xel = 1e3 * abs((az - prev[1] - prev[3] * dt) * cos_el)
            j_el = 1e3 * abs(el - prev[2] - prev[4] * dt)
            moved = moved or math.hypot(j_el, j_xel) > 1.0
            if j_el > 1.0 or j_xel > 1.0:       # the anti-windup off on the axes that jumped
                self.rfc.command_jumped(el=j_el > 1.0, xel=j_xel > 1.0)
        if moved:
            self._moved_until = t_s + self.rfc.TRIP_DRIVE_S
        return t_s < self._moved_until

    def _fade_out(self, el_mdeg: float, xel_mdeg: float) -> None:
        """Fade a dropped correction out of /pointing_correction over CORRECTION_FADE_S (on
        top of what is left of an earlier fade). A scan correction still on its way fades from
        what was published (it jumped to the RF controller's value first)."""
        if self._scan_shaping():
            el_mdeg, xel_mdeg = self.scan_c
        self.scan_c, self.scan_v = None, (0.0, 0.0)
        if self.corr_fade is not None:
            f = self.corr_fade
            w = max(f[2], 0.0) / f[3]
            el_mdeg, xel_mdeg = el_mdeg + w * f[0], xel_mdeg + w * f[1]
        self.corr_fade = None
        if math.hypot(el_mdeg, xel_mdeg) > 1e-9:
            self.corr_fade = [el_mdeg, xel_mdeg, CORRECTION_FADE_S, CORRECTION_FADE_S]

    # -- inputs -----------------------------------------------------------------------------
    def _on_command(self, msg: PointingCommand) -> None:
        # the command is extrapolated from its stamp (a zero or old stamp by 0.5 s of rate)
        content = command_reject_reason(msg)
        # judged at the newest /encoder tick in lock-step, as position_controller does: /clock
        # is another topic, and after a plant restart the new tick-0 command could come before
        # the new /clock and be dropped (audit helper-71)
        now_s = (getattr(self, 'lock_seen_s', 0.0) if self.lockstep
                 else self.get_clock().now().nanoseconds * 1e-9)
        stamp = stamp_reason(stamp_to_s(msg.header.stamp), now_s,
                             self.params.values['command_timeout_s'])
        if stamp is None and self.lockstep:
            stamp = self.gate.ahead_reason(stamp_to_ns(msg.header.stamp),
                                           int(round(getattr(self, 'lock_seen_s', -1e-9) * 1e9)),
                                           int(round((self.dt_s or 0.0) * 1e9)))
        if content or stamp:
            self.guard.drop('/pointing_command', content or stamp)
            if self.lockstep and content and not stamp:
                # the tick's command came, unusable: the tick runs on the last good one
                # (waiting froze the loop: the same message comes at every re-send)
                self.gate.arrived('pointing_command', stamp_to_ns(msg.header.stamp))
            if stamp and not content:
                self._stash_for_restart(self._on_command, msg)
            return
        self.cmd = msg
        self.cmd_rx_s = self._rx_s(msg)
        if self.lockstep:
            self.gate.arrived('pointing_command', stamp_to_ns(msg.header.stamp))

    def _on_correction(self, msg: PointingCorrection) -> None:
        """The other sources' corrections (tlc_lookup): the position controller adds them to
        the command, so the scan's antenna offsets are measured from the command with them
        (measured from the bare command, the TLC's 3-4 mdeg entered the estimate, and the RF
        loop put the beam that far off the target)."""
        if msg.source == NODE_NAME:
            return
        vals = (msg.az_offset_mdeg, msg.el_offset_mdeg, msg.xel_offset_mdeg)
        content = None
        if not all(math.isfinite(x) and abs(x) <= MAX_OTHER_CORRECTION_MDEG for x in vals):
            content = f'non-finite or beyond {MAX_OTHER_CORRECTION_MDEG:g} mdeg'
        reason = None
        if self.lockstep:
            # its stamp is its receive time here, so it must be near the current tick, as the
            # position controller judges it: a wall-clock-stamped one never expired and biased
            # the scan's offsets 5 mdeg for a whole run, a zero-stamped one vanished uncounted
            # (audit helper-67)
            reason = stamp_reason(stamp_to_s(msg.header.stamp),
                                  getattr(self, 'lock_seen_s', 0.0),
                                  self.params.values['correction_timeout_s'])
        if content or reason:
            self.guard.drop('/pointing_correction', content or reason)
            if self.lockstep and content and not reason:
                # an awaited source's unusable correction still answers its tick (held last
                # good one), as in position_controller: waiting for it froze the loop
                self.gate.arrived(msg.source, stamp_to_ns(msg.header.stamp))
            if reason and not content:
                self._stash_for_restart(self._on_correction, msg)
            return
        if len(self.other_corrections) >= 8 and msg.source not in self.other_corrections:
            self.guard.drop('/pointing_correction', 'more than 8 sources')
            return
        self.other_corrections[msg.source or 'unnamed'] = (*vals, self._rx_s(msg))
        if self.lockstep:
            if msg.source not in self.gate.latest_ns and len(self.unawaited_sources) < 8:
                self.unawaited_sources.add(msg.source or 'unnamed')
            self.gate.arrived(msg.source, stamp_to_ns(msg.header.stamp))

    def _other_corrections_deg(self, now_s: float, el_deg: float) -> tuple[float, float]:
        """(az, el) in deg of the live other corrections, as the controller sums them."""
        return live_corrections_deg(self.other_corrections, now_s, el_deg,
                                    self.params.values['correction_timeout_s'])

    def _stash_for_restart(self, callback, msg) -> None:
        """Lock-step: an input dropped for its stamp may be a restarted plant's new run, come
        before the /encoder sample that shows the restart (trajectory_predict answers the new
        tick 0 before rf_sensor, at nice 5, sees it): kept (the last few since the last
        /encoder sample) for :meth:`_lockstep_restart`, which takes those stamped at the new
        tick, as position_controller does. Dropped for good, tick 0 waited for the plant's
        re-send, the controller that awaits rf_sensor with it (audit helper-122)."""
        if self.lockstep:
            self._restart_stash.append((callback, msg))

    def _lockstep_restart(self, old_ns: int, new_ns: int) -> None:
        """The plant started over (LockstepGate): the new run starts as a fresh node would.
        The scan, the detector (its delay line and its noise, from the seed, as
        wind_disturbance's gusts), the target drift and step, the RF correction and the loop's
        trip, the scan shaping, blend and fade and the limit-cycle monitor start over (the old
        run's correction went out at the new tick 0, a tripped loop stayed open: audit
        helper-122); the counters on /diagnostics go on. The old run's command and
        corrections are forgotten, except those stamped at the new tick (at a later epoch,
        the old ones were kept, and used when the new run's were refused: review helper-79,
        L2); the new run's that came before the sample and were dropped for their stamps are
        taken now (:meth:`_stash_for_restart`)."""
        t = new_ns * 1e-9
        self.get_logger().warning(f'lock-step time went from {old_ns * 1e-9:.3f} to '
                                  f'{t:.3f} s (the plant started over): the RF sensing starts '
                                  'over')
        v = self.params.values
        self.tick0 = None
        self.drift_mdeg = [0.0, 0.0]    # a new run: its target drift starts over, as its step
        self._prev_cmd, self._moved_until = None, -1.0
        self.scan_u = 0.0
        self.last_estimate_t = None
        if self.scan is not None:
            self.scan.reset()
        self.mono.reset()
        self.receiver.set_params(seed=v['seed'])            # (the noises from their seeds)
        self.mono.set_params(seed=v['seed'] + 1)
        self.rfc.reset()                # correction 0, re-armed: rails, losses, lock timer
        self._trip_reported = False
        self.cycle.reset()
        self.cycle_watching = False
        self.scan_c, self.scan_v = None, (0.0, 0.0)
        self.blend, self.blend_pending, self.corr_fade = None, False, None
        self.scan_out = (0.0, 0.0)
        self.last_meas = (0.0, 0.0)
        self.last_reject_reason = None
        self.not_following_reported = False
        self.stale = False
        self.valid = False
        self.last_out = None
        # (stamps in s: the same tick within a microsecond, ticks are 1 ms apart or more)
        if self.cmd is not None and abs(self.cmd_rx_s - t) >= 1e-6:
            self.cmd = None
        self.other_corrections = {k: c for k, c in self.other_corrections.items()
                                  if abs(c[3] - t) < 1e-6}
        stash, self._restart_stash = list(self._restart_stash), collections.deque(maxlen=8)
        for callback, msg in stash:
            if stamp_to_ns(msg.header.stamp) == new_ns:
                callback(msg)

    def _rx_s(self, msg) -> float:
        """Receive time of an input (the position controller's rule): lock-step its stamp,
        real time the steady clock (:meth:`_now_s`)."""
        return stamp_to_s(msg.header.stamp) if self.lockstep else self._now_s()

    def _now_s(self) -> float:
        """The time the inputs' ages are measured on: the node's clock in lock-step (sim
        time), else the steady clock. On the system clock a step back of it made the command
        age 0 (clamped from negative) for the step: the scan went on over a command that had
        stopped (audit helper-126, F3). Stamps are still judged on the ROS clock."""
        if self.lockstep:
            return self.get_clock().now().nanoseconds * 1e-9
        return time.monotonic()

    def command_age_s(self, now_s: float | None = None) -> float | None:
        if self.cmd is None:
            return None
        if now_s is None:
            now_s = self._now_s()
        return max(0.0, now_s - self.cmd_rx_s)

    def _on_encoder(self, msg: EncoderState) -> None:
        reason = position_reject_reason(msg.az_deg, msg.el_deg) or \
            position_reject_reason(msg.beam_az_deg, msg.beam_el_deg)
        if reason:
            self.guard.drop('/encoder', reason)
            return
        if dropped_stale_sample(self, msg):
            return
        if self.lockstep:
            self.lock_seen_s = stamp_to_s(msg.header.stamp)     # (the tick inputs are judged at)
            offer_encoder(self, msg, lambda: self._work(msg), repeat=self._republish)
            # only the inputs dropped since the last /encoder sample may be a restart's new
            # run (the sample just offered used them if it showed one), as position_controller
            # keeps them (review helpers-83, -84)
            self._restart_stash.clear()
        else:
            self._work(msg)

    def _work(self, msg: EncoderState) -> None:
        """One encoder tick: beam error, scan estimate, correction."""
        if self.cmd is None:
            if self.lockstep:
                self._answer_without_command(msg)
            return
        step = 1
        key = (stamp_to_ns(msg.header.stamp),) + encoder_sample_key(msg)
        if self.tick0 is None:
            self.tick0 = self.last_tick = msg.tick
            self.t_ticks = 0
        else:
            step = int(msg.tick) - int(self.last_tick)
            if step == 0 and key == self.last_sample_key:
                # the same sample again, at the same stamp (real time: a second publisher, a
                # replay): taken twice it advanced the scan and integrated the monopulse error
                # twice (audit helper-86); lock-step repeats are answered by the gate. A plant
                # restarted twice sends its tick 0 at another stamp (review helper-88)
                self.duplicate_samples += 1
                return
            rx_s = self._rx_s(msg)
            if step < 1:
                # the tick went back: a restarted plant (real time; lock-step restarts through
                # the gate). The node's time goes on, so a target step or drift is not undone
                self.get_logger().warning(
                    f'/encoder tick went back ({self.last_tick} -> {msg.tick}: the plant '
                    'restarted?): the scan goes on')
                step = 1
            elif (step - 1) * self.dt_s > rx_s - self.last_tick_rx_s + TICK_JUMP_SLACK_S:
                # ahead by more ticks than the time since the last sample allows (a stray
                # sample, a second plant, a glitch): a new stream, one tick on, as a tick that
                # went back. Taken as elapsed it moved the target's drift and step on for
                # good, the target out of the beam (tick 10^9: 2e7 s; audit helper-122). Not
                # dropped: a stream that really jumped would be dropped for good after it
                self.tick_jumps += 1
                self.get_logger().warning(
                    f'/encoder tick jumped {self.last_tick} -> {msg.tick} in '
                    f'{rx_s - self.last_tick_rx_s:.3f} s (a stray sample, another plant?): '
                    'taken as one tick, the target goes on from where it is')
                step = 1
            self.t_ticks += step
            self.last_tick = msg.tick
        self.last_tick_rx_s = self._rx_s(msg)
        self.last_sample_key = key
        t_s = self.t_ticks * self.dt_s
        self._apply_params(t_s)
        v = self.params.values
        cmd = self.cmd
        # the node's time is its ticks times 1 / servo_rate_hz: under a plant at another rate
        # (the 1-kHz LMT files had no rf_sensor rate) it ran 20x fast, the monopulse gain and
        # the scans with it, reported as "detector out of lock" (audit helper-125)
        rate = float(getattr(msg, 'servo_rate_hz', 0.0) or 0.0)
        mismatch = (f'the plant runs at {rate:g} Hz but servo_rate_hz is '
                    f'{v["servo_rate_hz"]:g} (this node\'s time, scans and gains would run '
                    f'{rate / v["servo_rate_hz"]:.3g}x off): sensing suspended, correction held; '
                    f'start rf_sensor with servo_rate_hz {rate:g}'
                    if rate > 0.0 and abs(rate - v['servo_rate_hz']) > 1e-6 * rate else None)
        if mismatch != self.rate_mismatch:
            self.rate_mismatch = mismatch
            if mismatch:
                self.get_logger().error(mismatch)
        stale = (self.command_age_s(self._rx_s(msg)) > v['command_timeout_s']
                 or mismatch is not None)
        if stale != self.stale:
            # (no blend: the controller holds without commands, corrections unused)
            self.stale = stale
            self.blend = None
            if stale and not mismatch:
                self.get_logger().warning(
                    f'no /pointing_command for more than {v["command_timeout_s"]:g} s: '
                    'sensing suspended, correction held')
            else:
                # a fresh window: no estimate mixes samples from before and after the gap
                self.get_logger().info('sensing back (fresh pointing commands, the plant at '
                                       'this node\'s servo rate): scan restarted')
                self.scan_u = 0.0
                # blended in from the 0 published while stale (it stepped by the radius,
                # 2.2 mdeg for a rosette: audit helper-86)
                self.blend_pending = True
                self.last_estimate_t = None
                if self.scan is not None:
                    self.scan.reset()
                self.mono.reset()
                self.rfc.reset_lock_timer()
                self.valid = False
        self.stale_ticks += stale
        lead = max(0.0, min(stamp_to_s(msg.header.stamp) - stamp_to_s(cmd.header.stamp), 0.5))
        c_az = cmd.az_deg + cmd.az_rate_deg_s * lead
        c_el = cmd.el_deg + cmd.el_rate_deg_s * lead
        cos_el = clamped_cos_el(c_el)
        moving = self._command_moving(t_s, c_az, c_el, cmd, cos_el)
        # true target (EL, XEL offsets from the command, mdeg)
        off_el = v['target_offset_el_mdeg'] + self.drift_mdeg[0]
        off_xel = v['target_offset_xel_mdeg'] + self.drift_mdeg[1]
        # (per tick of the plant's time, as the step is timed: per sample taken, a missed
        # tick slowed the drift, audit helper-86)
        self.drift_mdeg[0] += v['target_drift_el_mdeg_s'] * self.dt_s * step
        self.drift_mdeg[1] += v['target_drift_xel_mdeg_s'] * self.dt_s * step
        if t_s >= v['target_step_time_s']:
            off_el += v['target_step_el_mdeg']
            off_xel += v['target_step_xel_mdeg']
        # true beam offset from the command (mdeg): the cross-elevation on the sky, with the
        # true cos(el) (the clamped one, the controller's XEL -> AZ guard, made a 100-mdeg AZ
        # offset at 89.5 deg EL a 5-mdeg XEL error, 0.87 on the sky: audit helper-86)
        beam_el = 1e3 * (msg.beam_el_deg - c_el)
        beam_xel = 1e3 * (msg.beam_az_deg - c_az) * math.cos(math.radians(c_el))
        e_el, e_xel = off_el - beam_el, off_xel - beam_xel          # target - beam (eq 12.14)
        self.last_true_error = (e_el, e_xel)
        mode = v['mode']
        scan_el = scan_xel = 0.0
        if stale:                       # sensing suspended (module docstring), c held
            power = self.receiver.power(e_el, e_xel, t_s)
            self.valid = False
        elif mode == 'monopulse':
            m_el, m_xel, power = self.mono.step(e_el, e_xel)
            # holds on a NaN (detector out of lock), and on an axis the antenna does not
            # follow (the anti-windup: the antenna's offset from the command, as for a scan)
            o_az, o_el = self._other_corrections_deg(self._rx_s(msg), c_el)
            self.rfc.step(m_el, m_xel, power, achieved=(
                1e3 * (msg.el_deg - c_el - o_el), 1e3 * (msg.az_deg - c_az - o_az) * cos_el),
                no_measurement=self.mono.filling)
            if self.rfc.not_following and not self.not_following_reported:
                self.not_following_events += 1
                self.get_logger().warning(
                    'the antenna does not follow the RF correction (a soft limit, a held '
                    'position loop, a stopped drive?): the monopulse integrator is held '
                    f'at ({self.rfc.el_mdeg:.3g}, {self.rfc.xel_mdeg:.3g}) mdeg')
            self.not_following_reported = self.rfc.not_following
            if v['closed_loop'] and self.rfc.tripped is None and not moving:
                self.cycle.push(m_el, m_xel)
                self.cycle_watching = True
            self.valid = math.isfinite(m_el) and math.isfinite(m_xel)
            if self.valid:
                self.last_meas = (m_el, m_xel)
            elif not self.mono.filling:         # (filling: no measurement yet, not out of lock)
                self.out_of_lock_ticks += 1
        elif mode in SCAN_OF_MODE:
            power = self.receiver.power(e_el, e_xel, t_s)
            period = self.scan.pattern.period_s
            ts = self.scan_u * period
            # the antenna's offsets from the command the controller uses, the other sources'
            # corrections in it (this node's own correction is part of the offset)
            o_az, o_el = self._other_corrections_deg(self._rx_s(msg), c_el)
            a_el = 1e3 * (msg.el_deg - c_el - o_el)
            a_xel = 1e3 * (msg.az_deg - c_az - o_az) * cos_el
            rejected = self.scan.rejected
            est = self.scan.push(ts, power, a_el, a_xel)
            if self.scan.rejected > rejected:   # a window that gave no estimate
                self.rejected_estimates += 1
                self.last_reject_reason = self.scan.last_reject_reason
                self.valid = False              # the last estimate is no longer a measurement
            if est is not None:
                self.estimates += 1
                self.last_reject_reason = None
                self.last_meas = (est[0] - self.rfc.el_mdeg, est[1] - self.rfc.xel_mdeg)
                self.valid = True
                since = 0.0 if self.last_estimate_t is None else t_s - self.last_estimate_t
                self.last_estimate_t = t_s
                self.rfc.update_scan(*est, period_s=max(since, 0.0))
            self.scan_u = (self.scan_u + self.dt_s / period) % 1.0
            scan_el, scan_xel = self.scan.pattern.offset(self.scan_u * period)  # next tick's
        else:
            power = self.receiver.power(e_el, e_xel, t_s)
            self.valid = False
        if moving:
            self.rfc.forget_target()
        scan_el, scan_xel = self._blend_scan(scan_el, scan_xel)
        released = self.rfc.released         # a trip or a lock reset dropped the correction
        if self.cycle_watching and (released is not None or stale or mode != 'monopulse'
                                    or not v['closed_loop'] or self.rfc.tripped or moving):
            # (a moving command, a nod: started over; frozen, an old WARN outlived its cause)
            self.cycle.reset()                  # (the loop that was watched has ended)
            self.cycle_watching = False
        if released is not None:
            self._fade_out(*released)
            if not self.rfc.tripped:
                self.get_logger().warning(
                    f'monopulse out of lock for {v["lock_timeout_s"]:g} s: correction '
                    f'({released[0]:.3g}, {released[1]:.3g}) mdeg faded back to 0 (the predicts)')
        if self.rfc.tripped and not getattr(self, '_trip_reported', False):
            self.loop_trips += 1
            self.get_logger().error(self.rfc.tripped + '; lower rf_gain (or the delay), or '
                                    'set closed_loop, then the loop closes again')
        self._trip_reported = bool(self.rfc.tripped)
        self.last_power = float(power)
        self.samples += 1
        out = RfBeamError()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'antenna'
        out.method = mode
        out.el_error_mdeg, out.xel_error_mdeg = self.last_meas
        out.received_power = float(power)
        out.valid = self.valid
        self.pub_err.publish(out)
        corr = PointingCorrection()
        corr.header.stamp = msg.header.stamp
        corr.header.frame_id = 'antenna'
        corr.source = NODE_NAME
        c_el = self.rfc.el_mdeg if v['closed_loop'] else 0.0
        c_xel = self.rfc.xel_mdeg if v['closed_loop'] else 0.0
        c_el, c_xel = self._shape_scan_step(c_el, c_xel, mode in SCAN_OF_MODE)
        if self.corr_fade is not None:
            f = self.corr_fade
            f[2] -= self.dt_s
            w = max(f[2], 0.0) / f[3]
            c_el += w * f[0]
            c_xel += w * f[1]
            if f[2] <= 0.0:
                self.corr_fade = None
        corr.az_offset_mdeg = 0.0
        corr.el_offset_mdeg = scan_el + c_el
        corr.xel_offset_mdeg = scan_xel + c_xel
        # the monopulse loop's correction is feedback (its rate not fed forward by the
        # position controller: through the velocity loop's resonance it made the loop
        # unstable). A scan's is not: it steps once per estimate (a scan update), published
        # shaped (_shape_scan_step) and fed forward by the controller, so the antenna
        # follows it, not the PI loop's slow pole (10 % off after 9.5 s); the scan pattern is
        # not feedback either
        if mode == 'monopulse':
            corr.feedback_el_mdeg, corr.feedback_xel_mdeg = c_el, c_xel
        self.pub_corr.publish(corr)
        self.last_out = (out, corr)

    def _answer_without_command(self, msg: EncoderState) -> None:
        """Lock-step, no good command held (the first ticks of a run, or after a restart)
        while the tick's command came refused for its content: the tick is answered with the
        held correction, 0 (nothing sensed yet), stamped with the tick, and /rf_beam_error not
        valid; /diagnostics stays WARN 'waiting for /pointing_command'. Unanswered, a
        controller that awaits rf_sensor waited for good: every re-send repeats the same bad
        command (audit helper-122; README: an awaited input refused for its content still
        answers its tick)."""
        out = RfBeamError()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'antenna'
        out.method = self.params.values['mode']
        out.el_error_mdeg, out.xel_error_mdeg = self.last_meas
        out.received_power = 0.0
        out.valid = False
        corr = PointingCorrection()
        corr.header.stamp = msg.header.stamp
        corr.header.frame_id = 'antenna'
        corr.source = NODE_NAME
        self.pub_err.publish(out)
        self.pub_corr.publish(corr)
        self.last_out = (out, corr)

    def _shape_scan_step(self, c_el: float, c_xel: float, scanning: bool) -> tuple[float, float]:
        """The scan correction to publish: a scan update's step of the correction goes out
        through a critically damped second-order filter (natural frequency SCAN_STEP_OMEGA,
        95 % of a step in about 2 s): position and rate continuous, so the position
        controller's feed-forward of it does not ring the 34-m structure (a 5-mdeg step,
        shaped only by the preprocessor's acceleration limit, rang 35 % for 4 s and biased
        the next estimate). Updates that follow each other faster than that (a sliding
        window) are tracked, not restarted. The estimators fit the measured antenna offsets,
        so the shaping does not bias them. Not in monopulse (the loop's own correction): on a
        switch to it, or to off, mid-way, the RF controller takes the published value over,
        so nothing jumps; a correction released mid-way fades from what was published
        (:meth:`_fade_out`). A scan update arriving during a fade takes the fade over."""
        target = (c_el, c_xel)
        if not scanning:
            if self.scan_c is not None and self.scan_c != target and self.params.values[
                    'closed_loop'] and self.corr_fade is None:
                self.rfc.el_mdeg, self.rfc.xel_mdeg = self.scan_c     # (continuity)
                target = self.scan_c
            self.scan_c, self.scan_v = None, (0.0, 0.0)
            return target
        if self.corr_fade is not None:
            if target == (0.0, 0.0):
                self.scan_c, self.scan_v = None, (0.0, 0.0)
                return target                   # (the fade publishes the rest)
            f = self.corr_fade                  # an estimate during the fade: shaped from
            w = max(f[2], 0.0) / f[3]           # the whole published value, fade ended
            base = self.scan_c or (0.0, 0.0)
            self.scan_c = (base[0] + w * f[0], base[1] + w * f[1])
            self.corr_fade = None
        if self.scan_c is None:
            self.scan_c, self.scan_v = target, (0.0, 0.0)
            return target
        if self.stale:                          # commands stale: the correction is held
            self.scan_v = (0.0, 0.0)
            return self.scan_c
        wn, dt = SCAN_STEP_OMEGA, self.dt_s
        out, vel = [], []
        for x, v, r in zip(self.scan_c, self.scan_v, target):
            v += dt * (wn * wn * (r - x) - 2.0 * wn * v)       # semi-implicit Euler
            x += dt * v
            out.append(x)
            vel.append(v)
        self.scan_c, self.scan_v = tuple(out), tuple(vel)
        return self.scan_c

    def _scan_shaping(self) -> bool:
        """A shaped scan correction is on its way to the RF controller's value."""
        return self.scan_c is not None and self.scan_c != (self.rfc.el_mdeg, self.rfc.xel_mdeg)

    def _blend_scan(self, scan_el: float, scan_xel: float) -> tuple[float, float]:
        """The scan offset to publish: after a change of mode, pattern, radius or period the
        step between the last published offset and the new pattern's fades out linearly over
        one scan period (0.5-5 s; 1 s to no scan).  A switch conscan -> lissajous at the same
        phase, or a scan stopped, stepped the correction by up to the radius (twice it at a
        radius change), a step the position loop rang on.  The estimators see the blend: they
        fit the measured antenna offsets."""
        if self.blend_pending:
            self.blend_pending = False
            d = (self.scan_out[0] - scan_el, self.scan_out[1] - scan_xel)
            if math.hypot(*d) > 1e-9:
                period = self.scan.pattern.period_s if self.scan is not None else 1.0
                T = min(max(period, 0.5), 5.0)
                self.blend = [d[0], d[1], T, T]
        if self.blend is not None:
            self.blend[2] -= self.dt_s
            w = max(self.blend[2], 0.0) / self.blend[3]
            scan_el += w * self.blend[0]
            scan_xel += w * self.blend[1]
            if self.blend[2] <= 0.0:
                self.blend = None
        self.scan_out = (scan_el, scan_xel)
        return scan_el, scan_xel

    def _sigma(self, i: int) -> str:
        """The last scan estimate's 1-sigma uncertainty on axis `i` ('nan' without one)."""
        s = getattr(self.scan, 'last_sigma_mdeg', None)
        return 'nan' if s is None else f'{s[i]:.4f}'

    def _republish(self) -> None:
        if getattr(self, 'last_out', None) is not None:
            for m, pub in zip(self.last_out, (self.pub_err, self.pub_corr)):
                pub.publish(m)

    def _diagnostics(self) -> None:
        v = self.params.values
        age = self.command_age_s()
        if self.rate_mismatch:
            level, msg = DiagnosticStatus.ERROR, self.rate_mismatch
        elif self.rfc.tripped:          # the highest level first: an opened loop is an ERROR
            level, msg = DiagnosticStatus.ERROR, f'mode {v["mode"]}: {self.rfc.tripped}'
        elif self.cmd is None:
            level, msg = DiagnosticStatus.WARN, 'waiting for /pointing_command'
        elif self.stale or age > v['command_timeout_s']:
            level = DiagnosticStatus.WARN
            msg = (f'mode {v["mode"]}: pointing commands stale (none for {age:.1f} s > '
                   f'command_timeout_s {v["command_timeout_s"]:g} s): sensing suspended, '
                   'correction held')
        elif v['mode'] in SCAN_OF_MODE and self.last_reject_reason:
            level = DiagnosticStatus.WARN
            msg = (f'mode {v["mode"]}: {self.last_reject_reason}: no estimate, correction '
                   'held')
        elif v['mode'] == 'monopulse' and self.samples and not self.valid and \
                not self.mono.filling:
            level = DiagnosticStatus.WARN
            msg = ('mode monopulse: detector out of lock (sum channel below the null leakage: '
                   'beam too far off the target), correction held')
        elif v['mode'] == 'monopulse' and self.rfc.not_following:
            level = DiagnosticStatus.WARN
            msg = ('mode monopulse: the antenna does not follow the RF correction (a soft '
                   'limit, a held position loop, a stopped drive?): the integrator is held '
                   'until the antenna is back on the correction')
        elif self.cycle.oscillating(v['limit_cycle_warn_beamwidths'] * v['beamwidth_mdeg']):
            level = DiagnosticStatus.WARN
            msg = (f'mode monopulse: a large slow pointing error in lock: the slow part of the '
                   f'measured error is {self.cycle.slow_rms_mdeg:.2f} mdeg rms (more than '
                   f'{v["limit_cycle_warn_beamwidths"]:g} beamwidths) for 20 s: the RF loop '
                   'oscillating (rf_gain above the critical gain, Table 12.2, or a calibration '
                   'phase error: calib_phase_deg) or a strong disturbance (wind near the stow '
                   'speed)')
        else:
            level, msg = DiagnosticStatus.OK, f'mode {v["mode"]}'
        if self.unawaited_sources and SCAN_OF_MODE.get(v['mode']):
            # the scan offsets are measured with their corrections of this tick or the last
            # one, by arrival order (audit helper-71)
            level = max(level, DiagnosticStatus.WARN)
            msg += ('; lock-step: corrections from ' + ', '.join(sorted(self.unawaited_sources))
                    + ' are not awaited (add them to lockstep_wait_for): this run is not '
                    'deterministic')
        st = DiagnosticState(level, msg, {
            'mode': v['mode'], 'closed_loop': v['closed_loop'],
            'command_age_s': 'nan' if age is None else f'{age:.3f}',
            'commands_stale': self.stale, 'stale_ticks': self.stale_ticks,
            'out_of_lock_ticks': self.out_of_lock_ticks, 'loop_trips': self.loop_trips,
            'not_following': self.rfc.not_following,
            'duplicate_samples': self.duplicate_samples, 'tick_jumps': self.tick_jumps,
            'not_following_events': self.not_following_events,
            'lock_resets': self.rfc.lock_resets,
            'rejected_estimates': self.rejected_estimates,
            'samples': self.samples,
            'estimates': self.estimates, 'correction_el_mdeg': f'{self.rfc.el_mdeg:.4f}',
            'correction_xel_mdeg': f'{self.rfc.xel_mdeg:.4f}',
            'estimate_sigma_el_mdeg': self._sigma(0), 'estimate_sigma_xel_mdeg': self._sigma(1),
            'true_error_el_mdeg': f'{self.last_true_error[0]:.4f}',
            'true_error_xel_mdeg': f'{self.last_true_error[1]:.4f}',
            'received_power': f'{self.last_power:.5f}',
            'error_slow_rms_mdeg': ('nan' if self.cycle.slow_rms_mdeg is None
                                    else f'{self.cycle.slow_rms_mdeg:.3f}')})
        publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)


def main(args=None) -> int:
    return run_node(RfSensorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
