"""rf_sensor in the loop: plant + position controller + trajectory + rf_sensor as processes.

The TRUE pointing error (target - RF beam) is computed here from /encoder (beam_az_deg,
beam_el_deg) and /pointing_command plus the known target offset, independently of the node.
"""
from __future__ import annotations

import math
import time

import pytest
from antenna_interfaces.msg import EncoderState, PointingCommand, RfBeamError, ServoState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from ros_harness import node_status, sim_s, stamped_between, start_lockstep_loop, wait_until

pytestmark = pytest.mark.integration

OFF_EL, OFF_XEL = 4.0, -3.0        # mdeg, target minus command
RADIUS = 1.55
PERIOD = 10.0                      # shorter than the book's 60 s for test speed
EL0 = 45.0


def true_errors(enc_msgs, cmd, off_el=OFF_EL, off_xel=OFF_XEL):
    """(t, e_el, e_xel) in mdeg for each encoder sample, fixed command `cmd`."""
    cos_el = math.cos(math.radians(cmd.el_deg))
    out = []
    for m in enc_msgs:
        e_el = off_el - 1e3 * (m.beam_el_deg - cmd.el_deg)
        e_xel = off_xel - 1e3 * (m.beam_az_deg - cmd.az_deg) * cos_el
        out.append((m.tick / 50.0, e_el, e_xel))
    return out


def window_stats(errs, period_s=None):
    """(|mean error| over the window, peak |error|); `period_s`: only the last full period."""
    if period_s is not None:
        errs = errs[-int(round(period_s * 50)):]
    n = len(errs)
    mean_el = sum(e[1] for e in errs) / n
    mean_xel = sum(e[2] for e in errs) / n
    peak = max(math.hypot(e[1], e[2]) for e in errs)
    return math.hypot(mean_el, mean_xel), peak


def test_rf_closed_loop_conscan_then_monopulse_and_bad_params(ros_loop):
    """In lock-step: the controller awaits the rf_sensor correction of each tick."""
    enc = ros_loop.subscribe(EncoderState, '/encoder', depth=1000)
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command')
    rfe = ros_loop.subscribe(RfBeamError, '/rf_beam_error', depth=1000)
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=3000)
    start_lockstep_loop(ros_loop, {
        'position_controller': {'kp': 0.6, 'ki': 0.06,
                                'lockstep_wait_for': 'pointing_command,rf_sensor'},
        'trajectory_predict': {'profile': 'fixed', 'az_deg': 0.0, 'el_deg': EL0},
        'rf_sensor': {'mode': 'conscan', 'closed_loop': True, 'scan_period_s': PERIOD,
                      'conscan_radius_mdeg': RADIUS, 'target_offset_el_mdeg': OFF_EL,
                      'target_offset_xel_mdeg': OFF_XEL}}, {'model': 'dsn34m'})
    assert wait_until(lambda: len(rfe) > 10 and cmds.last() is not None
                      and enc.last() is not None, 30.0), (
        'rf_sensor not running:\n' + ros_loop.log('rf_sensor')[-3000:])
    cmd = cmds.last()
    now = lambda: sim_s(enc.last())                     # noqa: E731  (sim time)
    # from the first sample on record (recorded since before the nodes started): lock-step runs
    # faster than real time, so "now" may already be seconds into the scan
    with enc.lock:
        t_start = sim_s(enc.msgs[0])
    first = true_errors(stamped_between(enc, t_start, t_start + 1.0), cmd)
    assert math.hypot(first[0][1], first[0][2]) > 4.0, (   # initially 5 mdeg off target
        f'first sample at sim {t_start:.2f} s, already {first[0][1:]} mdeg off')
    t0 = t_start + 2.0 * PERIOD + 1.0
    assert wait_until(lambda: now() >= t0 + PERIOD + 1.0, 120.0)
    centre, peak = window_stats(true_errors(stamped_between(enc, t0, t0 + PERIOD + 1.0), cmd),
                                PERIOD)
    assert centre < 0.2 * RADIUS, f'scan centre error {centre:.3f} mdeg'
    assert peak < 1.3 * RADIUS, f'peak true error {peak:.3f} mdeg'
    assert any(m.valid and m.method == 'conscan'
               for m in stamped_between(rfe, t0, t0 + PERIOD + 1.0))
    # the first scan update steps the correction by the 5-mdeg offset. rf_sensor publishes the
    # step shaped (critically damped, 95 % in 2 s), and the controller feeds it forward (a
    # scan's correction is not feedback_*): the antenna follows it, and 5 s after the update
    # the servo error is within 10 % of the step; passed by, as the monopulse correction is, it
    # settled on the PI's slow pole (10 % off after 9.5 s); a step fed forward rang 35 % for 4 s
    cos_el = math.cos(math.radians(EL0))
    with enc.lock:      # (the probe may hear the loop from some ticks in: from tick 0)
        t_origin = sim_s(enc.msgs[0]) - enc.msgs[0].tick / 50.0
    by_tick = {m.ticks: m for m in stamped_between(servo, t_origin, t0)}

    def ref(m):
        return 1e3 * m.el.command_deg, 1e3 * m.az.command_deg * cos_el

    def delta(k):       # the reference less its value a period before: the correction's change
        a, b = by_tick.get(k), by_tick.get(k - int(PERIOD * 50))
        return None if a is None or b is None else math.dist(ref(a), ref(b))
    step = math.hypot(OFF_EL, OFF_XEL)
    k_up = next(k for k in sorted(by_tick) if sim_s(by_tick[k]) >= t_origin + PERIOD)
    start, ramped = delta(k_up + 2), delta(k_up + 110)
    assert start is not None and ramped is not None, 'servo states missing around the update'
    assert start < 0.05 * step and ramped == pytest.approx(step, rel=0.1), (start, ramped)
    assert 0.2 * step < delta(k_up + 25) < 0.6 * step                  # 36 % at 0.5 s: shaped
    errs = [(sim_s(m) - sim_s(by_tick[k_up]), math.hypot(m.el.servo_error_mdeg,
                                                          m.az.servo_error_mdeg * cos_el))
            for k, m in sorted(by_tick.items()) if k >= k_up]
    assert max(e for t, e in errs if t >= 5.0) < 0.1 * step
    assert max(e for t, e in errs) < 0.3 * step                         # followed, no ringing

    res = ros_loop.set_params('rf_sensor', {'mode': 'monopulse', 'rf_gain': 0.75})
    assert all(r.successful for r in res), [r.reason for r in res]
    t1 = now() + 5.0
    assert wait_until(lambda: now() >= t1 + 3.0, 60.0)
    centre, peak = window_stats(true_errors(stamped_between(enc, t1, t1 + 3.0), cmd))
    assert peak < 0.3, f'monopulse: true error {peak:.3f} mdeg'
    window = stamped_between(rfe, t1, t1 + 3.0)
    assert window and all(m.method == 'monopulse' for m in window)   # (not an empty window)
    # a target step at runtime (step time 0: at once), followed by the monopulse loop
    STEP_EL = 2.0
    res = ros_loop.set_params('rf_sensor', {'target_step_time_s': 0.0,
                                            'target_step_el_mdeg': STEP_EL})
    assert all(r.successful for r in res), [r.reason for r in res]
    t_step = now()
    assert wait_until(lambda: now() >= t_step + 11.0, 60.0)
    early = true_errors(stamped_between(enc, t_step, t_step + 1.0), cmd, OFF_EL + STEP_EL)
    assert max(abs(e[1]) for e in early) > 0.7 * STEP_EL, 'the step must be seen'
    _, peak = window_stats(true_errors(stamped_between(enc, t_step + 8.0, t_step + 11.0), cmd,
                                       OFF_EL + STEP_EL))
    assert peak < 0.3, f'monopulse after the target step: true error {peak:.3f} mdeg'
    # a slow target drift at runtime: the target moves on from where it is (no jump) and the
    # monopulse loop follows it, lagging by about drift / rf_gain (type-1 RF loop, eq 12.8)
    DRIFT = 0.1                                                     # mdeg/s, EL
    res = ros_loop.set_params('rf_sensor', {'target_drift_el_mdeg_s': DRIFT})
    assert all(r.successful for r in res), [r.reason for r in res]
    t_d = now()
    assert wait_until(lambda: now() >= t_d + 12.0, 60.0)
    res = ros_loop.set_params('rf_sensor', {'target_drift_el_mdeg_s': 0.0})
    assert all(r.successful for r in res), [r.reason for r in res]
    drift_errs = [(t, e_el + DRIFT * max(t - t_d, 0.0), e_xel) for t, e_el, e_xel in
                  true_errors(stamped_between(enc, t_d, t_d + 12.0), cmd, OFF_EL + STEP_EL)]
    assert max(abs(e[1]) for e in drift_errs[:25]) < 0.3, 'no jump when the drift starts'
    late = [e for e in drift_errs if e[0] >= t_d + 8.0]
    assert all(abs(e[1]) < 2.0 * DRIFT / 0.75 + 0.1 and abs(e[2]) < 0.3 for e in late), (
        'monopulse must follow the drift', max(abs(e[1]) for e in late))
    beam = [1e3 * m.beam_el_deg for m in stamped_between(enc, t_d, t_d + 12.0)]
    assert beam[-1] - beam[0] > 0.8 * DRIFT * 12.0, 'the beam follows the drifting target'

    bad = [({'conscan_radius_mdeg': 20.0}, 'beamwidth'),
           ({'scan_period_s': -5.0}, 'period'),
           ({'rf_gain': math.nan}, 'rf_gain'),
           ({'rf_gain': 40.0}, 'pi/2'),                 # k x the 0.1-s delay = 4
           ({'monopulse_delay_s': 10.0}, 'pi/2'),
           ({'mode': 'bogus'}, 'mode'),
           ({'lissajous_n': 2, 'lissajous_m': 2}, 'n != m')]
    for change, word in bad:
        res = ros_loop.set_params('rf_sensor', change)
        assert not all(r.successful for r in res), change
        reason = ' '.join(r.reason for r in res if not r.successful)
        assert word in reason, (change, reason)
    got = ros_loop.get_params('rf_sensor', ['conscan_radius_mdeg', 'scan_period_s', 'mode'])
    assert got == {'conscan_radius_mdeg': RADIUS, 'scan_period_s': PERIOD, 'mode': 'monopulse'}
    n = len(rfe)
    time.sleep(1.0)
    assert len(rfe) - n > 30
    # a gain the delay bound lets through (12 x 0.1 s < pi/2) but above the critical gain of
    # this PI loop (7.86 in lock-step with rf_sensor awaited, Table 12.2): the correction swings clamp to clamp, the RF controller
    # opens the loop (correction 0: the beam back on the command) and says so; a gain change
    # closes it again and the beam returns onto the target (where the drift left it)
    def beam_mdeg(t_a, t_b):                  # mean beam offset from the command, EL and XEL
        errs = true_errors(stamped_between(enc, t_a, t_b), cmd, 0.0, 0.0)
        return (-sum(e[1] for e in errs) / len(errs), -sum(e[2] for e in errs) / len(errs))
    t_on = now()
    target = beam_mdeg(t_on - 1.0, t_on)      # the converged loop: the beam on the target
    rf_status = lambda: node_status(diags, 'rf_sensor')            # noqa: E731
    # (with a 5-mdeg target step towards the command to start the swing: from the converged
    # loop alone it took 109 sim s to trip)
    KICK = -5.0
    res = ros_loop.set_params('rf_sensor', {'rf_gain': 12.0,
                                            'target_step_el_mdeg': STEP_EL + KICK})
    assert all(r.successful for r in res), [r.reason for r in res]
    target = (target[0] + KICK, target[1])
    assert wait_until(lambda: rf_status() is not None
                      and 'RF loop unstable' in rf_status().message, 60.0), rf_status()
    st = rf_status()
    assert st.level == DiagnosticStatus.ERROR
    assert {kv.key: kv.value for kv in st.values}['loop_trips'] == '1'
    # the PI loop settles from the correction's fade (its slow pole, 8 s: the correction's
    # rate is not fed forward; 0.2 mdeg off 14 s after the fade in the core loop, 0.32 in
    # the node loop 16 s after it)
    t_trip = now() + 24.0
    assert wait_until(lambda: now() >= t_trip + 1.0, 60.0)
    opened = beam_mdeg(t_trip, t_trip + 1.0)
    assert abs(opened[0]) < 0.3 and abs(opened[1]) < 0.3, opened
    res = ros_loop.set_params('rf_sensor', {'rf_gain': 0.75})
    assert all(r.successful for r in res), [r.reason for r in res]
    t_re = now() + 14.0               # from 3 mdeg off: the type-1 loop of Table 12.1
    assert wait_until(lambda: now() >= t_re + 2.0, 60.0)
    back = beam_mdeg(t_re, t_re + 2.0)
    assert abs(back[0] - target[0]) < 0.3 and abs(back[1] - target[1]) < 0.3, (back, target)
    assert wait_until(lambda: rf_status().level == DiagnosticStatus.OK, 5.0), rf_status()

    # the other scans at runtime, one 5-s period each: each gives estimates by its own method
    for mode in ('sliding', 'lissajous', 'rosette'):
        res = ros_loop.set_params('rf_sensor', {'mode': mode, 'scan_period_s': 5.0})
        assert all(r.successful for r in res), (mode, [r.reason for r in res])
        t_m = now()
        assert wait_until(lambda: now() >= t_m + 6.0, 60.0), mode
        got = stamped_between(rfe, t_m, t_m + 6.0)
        assert any(m.valid and m.method == mode for m in got), (mode, {m.method for m in got})
        assert all(math.isfinite(m.el_error_mdeg) and math.isfinite(m.xel_error_mdeg)
                   for m in got)

    # the receiver's disturbances (eq 12.18, Ch. 12.3.5) are runtime parameters too: mode off
    # (no RF loop) shows the carrier power with a 50 % harmonic variation at 1 Hz
    res = ros_loop.set_params('rf_sensor', {'mode': 'off', 'spin_amplitude': 0.5,
                                            'spin_frequency_hz': 1.0})
    assert all(r.successful for r in res), [r.reason for r in res]
    t2 = now() + 0.5
    assert wait_until(lambda: now() >= t2 + 4.0, 60.0)
    off = [m for m in stamped_between(rfe, t2, t2 + 4.0) if m.method == 'off']
    assert len(off) > 150 and not any(m.valid for m in off)
    p = [m.received_power for m in off]
    assert max(p) - min(p) > 0.6, (min(p), max(p))      # p0 (1 +- 0.5) exp(-mu eps^2/h^2)


class IdealServo:
    """The probe as trajectory + plant at 50 Hz (real time): /pointing_command fixed at
    (0, EL0) while `commanding` is set, /encoder = that command plus the latest rf_sensor
    correction (a perfect servo one tick late), so the scan moves the beam. `other` (el, xel
    mdeg): a tlc_lookup-like source the probe also publishes and adds to the encoder, whose
    track error it cancels (the beam does not move by it)."""

    def __init__(self, loop, other=(0.0, 0.0)):
        import threading
        from antenna_interfaces.msg import PointingCorrection
        self.loop = loop
        self.other = other
        self.corr = loop.subscribe(PointingCorrection, '/pointing_correction')
        self.pub_other = loop.publisher(PointingCorrection, '/pointing_correction')
        self.pub_enc = loop.publisher(EncoderState, '/encoder')
        self.pub_cmd = loop.publisher(PointingCommand, '/pointing_command')
        self.commanding = threading.Event()
        self.commanding.set()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        t0, k, dt = time.monotonic(), 0, 0.02
        while not self.stop.is_set():
            stamp = self.loop.node.get_clock().now().to_msg()
            if self.commanding.is_set():
                c = PointingCommand()
                c.header.stamp = stamp
                c.az_deg, c.el_deg, c.mode = 0.0, EL0, 'TRACK'
                self.pub_cmd.publish(c)
            if self.other != (0.0, 0.0):
                from antenna_interfaces.msg import PointingCorrection
                o = PointingCorrection(source='tlc_lookup', el_offset_mdeg=self.other[0],
                                       xel_offset_mdeg=self.other[1])
                o.header.stamp = stamp
                self.pub_other.publish(o)
            m = self.rf_correction()
            el_off, xel_off = (m.el_offset_mdeg, m.xel_offset_mdeg) if m else (0.0, 0.0)
            cos_el = math.cos(math.radians(EL0))
            e = EncoderState()
            e.header.stamp = stamp
            e.tick = k
            e.el_deg = EL0 + 1e-3 * (el_off + self.other[0])
            e.az_deg = 1e-3 * (xel_off + self.other[1]) / cos_el
            e.beam_el_deg = e.el_deg - 1e-3 * self.other[0]
            e.beam_az_deg = e.az_deg - 1e-3 * self.other[1] / cos_el
            self.pub_enc.publish(e)
            k += 1
            time.sleep(max(0.0, t0 + k * dt - time.monotonic()))

    def rf_correction(self):
        """The latest /pointing_correction of rf_sensor (the probe's own are on the topic too)."""
        with self.corr.lock:
            for m in reversed(self.corr.msgs):
                if m.source == 'rf_sensor':
                    return m
        return None

    def close(self):
        self.stop.set()
        self.thread.join(2.0)


def rf_status(diags):
    return node_status(diags, 'rf_sensor')


def status_value(st, key):
    return next((kv.value for kv in st.values if kv.key == key), None) if st else None


def test_rf_conscan_stale_commands_and_mode_constraints(ros_loop):
    """Real time. (1) conscan starts with scan_period_s 2 < sliding_update_s 5 (a sliding-only
    constraint), refuses a period of 0.16 s (a 6-Hz scan: above max_scan_frequency_hz) and
    accepts 1 s; switching into sliding then is refused with the reason. (2) When /pointing_command stops the sensor reports WARN 'stale' on /diagnostics,
    makes no estimate and holds its correction without the scan offset; when the commands come
    back it is OK again and the scan gives estimates again. (3) A target outside the beam:
    no estimate, `valid` false, `rejected_estimates` counted."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics', depth=1000)
    rfe = ros_loop.subscribe(RfBeamError, '/rf_beam_error', depth=1000)
    ros_loop.start('rf_sensor', {'mode': 'conscan', 'scan_period_s': 2.0, 'closed_loop': True,
                                 'conscan_radius_mdeg': RADIUS, 'target_offset_el_mdeg': 3.0,
                                 'command_timeout_s': 0.5})
    servo = IdealServo(ros_loop)
    try:
        assert wait_until(lambda: any(m.valid for m in rfe.since(0.0)), 30.0), \
            ros_loop.log('rf_sensor')[-3000:]
        assert ros_loop.procs['rf_sensor'].poll() is None
        assert wait_until(lambda: (st := rf_status(diags)) is not None
                          and st.level == DiagnosticStatus.OK, 5.0), rf_status(diags)

        # (1) a conscan period below sliding_update_s is fine; sliding is refused with it;
        # a scan faster than max_scan_frequency_hz is refused with the reason
        r = ros_loop.set_params('rf_sensor', {'scan_period_s': 0.16})
        assert not r[0].successful and 'rigid body' in r[0].reason, r[0].reason
        for period in (1.0, 2.0):
            r = ros_loop.set_params('rf_sensor', {'scan_period_s': period})
            assert r[0].successful, r[0].reason
            if period == 1.0:
                r = ros_loop.set_params('rf_sensor', {'mode': 'sliding'})
                assert not r[0].successful and 'update_s' in r[0].reason, r[0].reason
                assert ros_loop.get_params('rf_sensor', ['mode'])['mode'] == 'conscan'
        time.sleep(2.5)                          # a full 2-s scan with estimates again
        t_ok = time.monotonic()
        assert wait_until(lambda: any(m.valid for m in rfe.since(t_ok)), 5.0)

        # (2) the commands stop
        servo.commanding.clear()
        t_stop = time.monotonic()
        assert wait_until(lambda: (st := rf_status(diags)) is not None
                          and st.level == DiagnosticStatus.WARN and 'stale' in st.message,
                          4.0), rf_status(diags)
        est0 = status_value(rf_status(diags), 'estimates')
        t_w = time.monotonic()
        time.sleep(2.5)                          # longer than a scan period
        held = servo.corr.since(t_w)
        assert len(held) > 50
        assert len({(c.el_offset_mdeg, c.xel_offset_mdeg) for c in held}) == 1, \
            'the correction is held, without the scan offset'
        assert not any(m.valid for m in rfe.since(t_w))
        st = rf_status(diags)
        assert st.level == DiagnosticStatus.WARN and status_value(st, 'estimates') == est0
        assert status_value(st, 'commands_stale') == 'True'
        assert float(status_value(st, 'command_age_s')) > time.monotonic() - t_stop - 1.5

        # the commands come back: OK again, a fresh scan gives estimates
        servo.commanding.set()
        t_back = time.monotonic()
        assert wait_until(lambda: (st := rf_status(diags)) is not None
                          and st.level == DiagnosticStatus.OK, 4.0), rf_status(diags)
        assert wait_until(lambda: any(m.valid for m in rfe.since(t_back)), 6.0)
        moving = servo.corr.since(t_back + 0.5)
        assert len({round(c.el_offset_mdeg, 6) for c in moving}) > 10, 'the scan moves again'

        # (3) the target jumps 80 mdeg off (outside the beam): the windows give no estimate,
        # /rf_beam_error says so (valid false, not the last estimate kept as valid) and the
        # rejections are counted; back on target, estimates again
        r = ros_loop.set_params('rf_sensor', {'target_offset_el_mdeg': 80.0})
        assert r[0].successful, r[0].reason
        assert wait_until(lambda: (st := rf_status(diags)) is not None
                          and 'outside the beam' in st.message
                          and int(status_value(st, 'rejected_estimates')) >= 1, 8.0), \
            rf_status(diags)
        t_out = time.monotonic()
        time.sleep(2.5)                          # another window outside the beam
        out = rfe.since(t_out)
        assert len(out) > 50 and not any(m.valid for m in out), \
            sum(m.valid for m in out)
        r = ros_loop.set_params('rf_sensor', {'target_offset_el_mdeg': 3.0})
        assert r[0].successful, r[0].reason
        t_on = time.monotonic()
        assert wait_until(lambda: any(m.valid for m in rfe.since(t_on)), 8.0)
        assert ros_loop.procs['rf_sensor'].poll() is None
    finally:
        servo.close()


def test_rf_scan_is_measured_from_the_command_with_the_tlc_corrections(ros_loop):
    """Real time, through ROS: a tlc_lookup source corrects the command by (3, 4) mdeg (the
    probe adds it to the encoder; the beam, whose track error it cancels, does not move).
    rf_sensor measures its scan from that corrected command, so its correction converges on
    the target (2, -1.5) mdeg, not on the target plus the TLC's offsets (the demo's scan
    centre was 1.5 / 3.8 mdeg off)."""
    ros_loop.start('rf_sensor', {'mode': 'conscan', 'scan_period_s': 2.0, 'closed_loop': True,
                                 'conscan_radius_mdeg': RADIUS, 'target_offset_el_mdeg': 2.0,
                                 'target_offset_xel_mdeg': -1.5})
    servo = IdealServo(ros_loop, other=(3.0, 4.0))
    try:
        def converged():
            m = servo.rf_correction()
            return m is not None and len(servo.corr) > 300
        assert wait_until(converged, 30.0), ros_loop.log('rf_sensor')[-2000:]
        time.sleep(8.0)                           # four more 2-s windows
        # the correction is the scan offset plus the loop's c: average over a whole circle
        t0 = time.monotonic()
        time.sleep(2.0)
        got = [m for m in servo.corr.since(t0) if m.source == 'rf_sensor']
        assert len(got) > 50
        el = sum(m.el_offset_mdeg for m in got) / len(got)
        xel = sum(m.xel_offset_mdeg for m in got) / len(got)
        assert el == pytest.approx(2.0, abs=0.3) and xel == pytest.approx(-1.5, abs=0.3), \
            (el, xel)
    finally:
        servo.close()
