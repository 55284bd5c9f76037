"""rf_sensor's node logic, in process: the real RfSensorNode (its parameter callbacks, its
_apply_params) fed /pointing_command and /encoder by calling its callbacks one servo tick at a
time, with an ideal position loop (encoder = command + the correction published the tick
before). What is asserted is the node's own bookkeeping around the core objects: scan phase
across parameter changes, windows with no scan motion, the linear estimator in the loop, the
noise streams across changes, a plant whose tick goes back.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from antenna_interfaces.msg import EncoderState, PointingCommand, PointingCorrection
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration

EL0 = 45.0


class Driver(InProcessNode):
    """One in-process rf_sensor on its own ROS domain (nothing else on it)."""

    def __init__(self, params: dict):
        from antenna_pointing.nodes.rf_sensor import RfSensorNode
        super().__init__(RfSensorNode, 'rf_sensor', params)
        self.tick = 0
        self.corr = (0.0, 0.0)
        self.pubs = []              # (el, xel) of every /pointing_correction
        self.errs = []              # every /rf_beam_error
        pub_corr, pub_err = self.node.pub_corr.publish, self.node.pub_err.publish

        def corr(msg):
            self.corr = (msg.el_offset_mdeg, msg.xel_offset_mdeg)
            self.pubs.append(self.corr)
            pub_corr(msg)

        def err(msg):
            self.errs.append(msg)
            pub_err(msg)
        self.node.pub_corr.publish = corr
        self.node.pub_err.publish = err

    def _stamp(self, msg):
        msg.header.stamp = self.node.get_clock().now().to_msg()
        return msg

    def step(self, n: int = 1, follow: bool = True, tick: int | None = None,
             other=(0.0, 0.0), cmd_az: float = 0.0) -> None:
        """`other`: (el, xel) mdeg of another correction source (tlc_lookup) that the
        controller adds to the command and that cancels a beam error of the structure (the
        track): the encoder moves by it, the beam does not."""
        cos_el = math.cos(math.radians(EL0))
        for _ in range(n):
            self.node._on_command(self._stamp(PointingCommand(mode='TRACK', az_deg=cmd_az,
                                                              el_deg=EL0)))
            if other != (0.0, 0.0):
                self.node._on_correction(self._stamp(PointingCorrection(
                    source='tlc_lookup', el_offset_mdeg=other[0], xel_offset_mdeg=other[1])))
            el, az = EL0, cmd_az
            if follow:
                el = EL0 + 1e-3 * (self.corr[0] + other[0])
                az = cmd_az + 1e-3 * (self.corr[1] + other[1]) / cos_el
            e = EncoderState(tick=self.tick if tick is None else tick, az_deg=az, el_deg=el,
                             beam_az_deg=az - 1e-3 * other[1] / cos_el,
                             beam_el_deg=el - 1e-3 * other[0])
            self.node._on_encoder(self._stamp(e))
            self.tick += 1

    def set(self, **values) -> None:
        res = self.node.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert all(r.successful for r in res), [r.reason for r in res]

    def jump(self, i: int) -> float:
        return math.hypot(self.pubs[i][0] - self.pubs[i - 1][0],
                          self.pubs[i][1] - self.pubs[i - 1][1])



@pytest.fixture
def driver(closing):
    def make(**params):
        d = Driver(params)
        closing(d)
        return d
    return make


@pytest.mark.parametrize('change', [{'scan_period_s': 2.1}, {'conscan_radius_mdeg': 1.5},
                                    {'estimator': 'linear'}, {'beamwidth_mdeg': 17.5}])
def test_a_scan_change_mid_scan_moves_on_without_a_jump(driver, change):
    """The scan keeps its phase across a change (it restarted at its origin: a 3-mdeg step at
    phase pi); the published correction moves by a normal tick's step, plus a radius change's
    own 0.05 mdeg."""
    d = driver(mode='conscan', scan_period_s=2.0)
    d.step(150)                                   # 1.5 periods: phase pi
    normal = max(d.jump(i) for i in range(2, 150))
    d.set(**change)
    d.step(3)
    assert d.jump(150) < normal + 0.06, (d.jump(150), normal)


@pytest.mark.parametrize('mode', ['lissajous', 'rosette', 'monopulse', 'off'])
def test_a_mode_switch_mid_scan_blends_the_scan_offset_without_a_step(driver, mode):
    """A switch from conscan to another pattern (at the same phase) or to no scan stepped the
    scan offset by up to the radius in one tick; now the step fades out over one period."""
    d = driver(mode='conscan', scan_period_s=4.0)   # (lissajous: 4 harmonics in 1 Hz)
    d.step(300)                                   # phase pi: the offset is at -radius
    normal = max(d.jump(i) for i in range(2, 300))
    d.set(mode=mode)
    d.step(400)
    jumps = [d.jump(i) for i in range(300, 700)]
    after = max(d.jump(i) for i in range(550, 700))          # the new pattern's own steps
    assert max(jumps) < max(normal, after) + 0.5 * normal, (max(jumps), normal, after)
    if mode in ('monopulse', 'off'):
        # the scan is gone once the blend is over (the correction is the RF loop's alone)
        assert after < 0.1 * normal, (after, normal)


def test_a_window_without_scan_motion_gives_no_estimate(driver):
    """A constant /encoder (a stopped position loop, a braked plant, `ros2 topic pub`): the fit
    of eq 12.28 is singular (the node crashed at the end of the first window) or, with little
    motion, runs the correction to its clamp. No estimate, the correction held, the reason on
    /diagnostics, /rf_beam_error not valid."""
    d = driver(mode='conscan', scan_period_s=2.0, closed_loop=True)
    d.step(400, follow=False)                    # 4 windows, the antenna never moves
    n = d.node
    assert n.estimates == 0 and n.rejected_estimates == 4
    assert 'did not follow the scan' in n.last_reject_reason
    assert d.corr == pytest.approx(n.scan.pattern.offset(n.scan_u * 2.0), abs=1e-9)
    assert (n.rfc.el_mdeg, n.rfc.xel_mdeg) == (0.0, 0.0)
    assert not any(m.valid for m in d.errs)
    d.step(250)                                   # the antenna follows again: estimates
    assert n.estimates >= 1 and n.last_reject_reason is None


@pytest.mark.parametrize('gain', [0.5, 1.0, 1.5])
def test_the_linear_estimator_closes_the_loop_on_the_target(driver, gain):
    """eq 12.22-12.28 estimate the offset from the scan centre; the loop's c += g (s - c)
    needs the target offset: it settled at half the offset (g 0.5) or in a limit cycle (1.5)."""
    d = driver(mode='conscan', scan_period_s=2.0, estimator='linear', scan_gain=gain,
               target_offset_el_mdeg=2.0, target_offset_xel_mdeg=-1.5)
    d.step(100 * 30)
    c = (d.node.rfc.el_mdeg, d.node.rfc.xel_mdeg)
    # the first-order bias of eq 12.19 only (about 0.15 mdeg at this offset, smaller near it)
    assert c == pytest.approx((2.0, -1.5), abs=0.05), c


def test_an_unrelated_change_does_not_replay_the_noise(driver):
    """Only what changed reaches the core: a `seed` among the receiver's changes restarts its
    noise, and every change (here scan_gain, with the loop open) used to pass it again."""
    params = dict(mode='conscan', scan_period_s=2.0, closed_loop=False, snr_db=20.0, seed=3)
    a, b = driver(**params), None
    a.step(600)
    a.close()
    b = driver(**params)
    b.step(300)
    b.set(scan_gain=0.9)
    b.step(300)
    pa = np.array([m.received_power for m in a.errs])
    pb = np.array([m.received_power for m in b.errs])
    assert np.array_equal(pa, pb)                # the same noise stream, change or not


def test_a_plant_restart_does_not_undo_the_target_step(driver):
    """Real time, the plant restarted (its tick back to 0): the node's time goes on, so a
    target step already made stays (the time restarted and the step was undone)."""
    d = driver(mode='conscan', scan_period_s=2.0, target_step_time_s=2.0,
               target_step_el_mdeg=3.0)
    d.step(250)
    before = d.node.last_true_error
    d.tick = 0
    d.step(400)
    after = d.node.last_true_error
    assert d.node.t_ticks == 649
    assert d.node.rfc.el_mdeg == pytest.approx(3.0, abs=0.05), (before, after)


def test_the_scan_is_measured_from_the_command_with_the_other_corrections(driver):
    """The controller adds tlc_lookup's corrections to the command: the encoder moves by them
    while the beam (whose track error they cancel) does not. Measured from the bare command,
    the scan offsets carried the TLC's (3, 4) mdeg into the estimate, and the loop put the
    beam that far off the target (the demo's scan centre stayed 1.5 / 3.8 mdeg off)."""
    d = driver(mode='conscan', scan_period_s=2.0, target_offset_el_mdeg=2.0,
               target_offset_xel_mdeg=-1.5)
    d.step(100 * 12, other=(3.0, 4.0))
    c = (d.node.rfc.el_mdeg, d.node.rfc.xel_mdeg)
    assert c == pytest.approx((2.0, -1.5), abs=0.05), c


def test_opening_the_loop_fades_the_correction_and_closing_it_starts_from_zero(driver):
    """closed_loop false froze the accumulated correction, and true again added the stale value
    back in one tick (up to max_correction_mdeg). Now opening fades it out over 2 s and the
    integrator restarts from 0: no step either way; /rf_beam_error, while open, is the whole
    measured error (it was reported against the correction no longer applied)."""
    d = driver(mode='conscan', scan_period_s=2.0, target_offset_el_mdeg=6.0,
               target_offset_xel_mdeg=-4.5)
    d.step(100 * 8)
    n = d.node
    assert (n.rfc.el_mdeg, n.rfc.xel_mdeg) == pytest.approx((6.0, -4.5), abs=0.05)
    normal = max(d.jump(i) for i in range(600, 800))           # the scan's own steps
    d.set(closed_loop=False)
    d.step(100 * 6)
    fade = max(d.jump(i) for i in range(800, 1400))
    # 7.5 mdeg faded over 100 ticks: 0.075 mdeg per tick on top of the scan's steps
    assert fade < normal + 0.1, (fade, normal)
    assert (n.rfc.el_mdeg, n.rfc.xel_mdeg) == (0.0, 0.0)
    scan = n.scan.pattern.offset(n.scan_u * 2.0)
    assert d.corr == pytest.approx(scan, abs=1e-9)             # the scan only
    last = [m for m in d.errs[-200:] if m.valid][-1]
    assert (last.el_error_mdeg, last.xel_error_mdeg) == pytest.approx((6.0, -4.5), abs=0.05)
    d.set(closed_loop=True)
    d.step(100 * 8)
    assert max(d.jump(i) for i in range(1400, 2200)) < 7.6     # an estimate's own step
    assert d.jump(1400) < normal + 1e-6
    assert (n.rfc.el_mdeg, n.rfc.xel_mdeg) == pytest.approx((6.0, -4.5), abs=0.05)


def test_a_scan_estimate_above_the_uncertainty_bound_is_refused(driver):
    """max_estimate_sigma_mdeg: a 2-s conscan at 20 dB SNR estimates with ~0.5 mdeg 1 sigma
    (eq 12.28); below that bound no estimate is made and /diagnostics says why."""
    d = driver(mode='conscan', scan_period_s=2.0, snr_db=20.0, seed=5,
               target_offset_el_mdeg=1.0)
    d.step(100 * 4)
    n = d.node
    assert n.estimates == 4 and n.rejected_estimates == 0
    sig = n.scan.last_sigma_mdeg
    assert 0.2 < max(sig) < 1.0, sig
    d.set(max_estimate_sigma_mdeg=0.1)
    d.step(100 * 4)
    assert n.estimates == 4 and n.rejected_estimates >= 3
    assert 'uncertainty' in n.last_reject_reason


def test_the_other_corrections_timeout_is_a_parameter(driver):
    """The measured scan offsets leave out another source's correction once it is silent for
    correction_timeout_s (it was a constant 2 s, whatever the controller's timeout)."""
    import time
    d = driver(mode='conscan', scan_period_s=2.0, correction_timeout_s=0.3)
    d.step(5, other=(3.0, 4.0))
    now = d.node._now_s()       # (the steady clock the ages are on)
    assert d.node._other_corrections_deg(now, EL0)[1] == pytest.approx(3e-3)
    time.sleep(0.5)
    now = d.node._now_s()       # (the steady clock the ages are on)
    assert d.node._other_corrections_deg(now, EL0) == (0.0, 0.0)


def test_monopulse_out_of_lock_fades_the_held_correction_back_to_the_predicts(driver):
    """The target jumps 40 mdeg (beyond the 27-mdeg lock range): the detector is out of lock,
    the correction holds, and after lock_timeout_s it fades back to 0 over 2 s (it held the
    beam off for good, a stale correction applied to whatever came next)."""
    d = driver(mode='monopulse', lock_timeout_s=1.0, target_offset_el_mdeg=5.0)
    d.step(100 * 8)
    n = d.node
    assert n.rfc.el_mdeg == pytest.approx(5.0, abs=0.05)
    d.set(target_offset_el_mdeg=45.0)
    d.step(100 * 4)
    assert n.rfc.lock_resets == 1 and n.rfc.el_mdeg == 0.0
    assert d.corr == (0.0, 0.0)
    assert max(d.jump(i) for i in range(800, 1200)) < 5.0 / 100 + 1e-6   # faded, no step
    assert n.out_of_lock_ticks > 300 and not d.errs[-1].valid


def test_a_command_that_moves_does_not_count_towards_the_rf_trip(driver):
    """A nod or a slew takes the beam out of lock by the position loop's lag: five such losses
    a minute (nodding every 10 s) would open the RF loop as unstable. For 2 s after the
    command jumps (or while it moves faster than 0.05 deg/s) a loss does not count."""
    d = driver(mode='monopulse')
    d.step(100)
    rfc = d.node.rfc
    assert rfc._on_target_t is not None               # steady, on the target
    d.step(1, cmd_az=0.05)                            # a 35-mdeg nod (on the sky)
    assert rfc._on_target_t is None
    d.step(90, cmd_az=0.05)
    assert rfc._on_target_t is None                   # within 2 s of it
    d.step(20, cmd_az=0.05)
    assert rfc._on_target_t is not None               # steady again
    rfc._lock_lost()
    assert len(rfc._losses) == 1                      # a loss from the target counts
    d.step(1, cmd_az=0.0)
    rfc._lock_lost()
    assert len(rfc._losses) == 1                      # one just after a nod does not


def test_an_oscillation_in_lock_is_a_warning_and_ends_with_the_loop(driver):
    """A monopulse loop swinging 5 mdeg at 0.3 Hz in lock (the detector's output replaced:
    what a loop above its critical gain, or with a calibration phase error, measures) is a
    WARN on /diagnostics after two 10-s blocks, with the slow rms; opening the loop ends it."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver(mode='monopulse')
    n = d.node
    t = [0.0]

    def swinging(e_el, e_xel):
        t[0] += 0.02
        w = 2 * math.pi * 0.3 * t[0]
        return 5.0 * math.sin(w), 5.0 * math.cos(w), 1.0
    n.mono.step = swinging
    out = []
    n.pub_diag.publish = out.append

    def status():
        n._diagnostics()
        st = next(s for s in out[-1].status if s.name == 'rf_sensor')
        return st, {k.key: k.value for k in st.values}
    d.step(50 * 15)
    assert status()[0].level == DiagnosticStatus.OK              # one block so far
    d.step(50 * 6)
    st, kv = status()
    assert st.level == DiagnosticStatus.WARN, st.message
    assert 'large slow pointing error in lock' in st.message, st.message
    assert float(kv['error_slow_rms_mdeg']) == pytest.approx(5.0, rel=0.1)
    d.set(limit_cycle_warn_beamwidths=0.0)                      # 0: off
    assert status()[0].level == DiagnosticStatus.OK
    d.set(limit_cycle_warn_beamwidths=0.2)
    assert status()[0].level == DiagnosticStatus.WARN
    d.set(closed_loop=False)
    d.step(2)
    st, kv = status()
    assert st.level == DiagnosticStatus.OK and kv['error_slow_rms_mdeg'] == 'nan', st.message


@pytest.mark.parametrize('case', ['conscan', 'sliding', 'opened', 'monopulse'])
def test_a_scan_update_is_published_shaped(driver, case):
    """A conscan update steps the correction (here by the 5-mdeg offset); it is published
    through a critically damped filter (95 % in 2 s), which the position controller feeds
    forward without ringing the structure (fed forward as a step, 35 % for 4 s). Review
    (helper-58): a raised-cosine ramp restarted at zero rate at every sliding-window update;
    leaving it mid-way (loop opened, monopulse) published the rest in one tick."""
    offsets = dict(target_offset_el_mdeg=4.0, target_offset_xel_mdeg=-3.0, closed_loop=True,
                   scan_period_s=10.0)
    if case == 'sliding':       # an estimate every 0.1 s: followed, not restarted
        d = driver(mode='sliding', sliding_update_s=0.1, **offsets)
        d.step(50 * 15)
        assert d.node.scan_c[0] == pytest.approx(4.0, abs=0.3)
        return
    d = driver(mode='conscan', **offsets)
    n = d.node
    if case == 'conscan':
        d.step(50 * 10 + 5)
        assert n.rfc.el_mdeg == pytest.approx(4.0, abs=0.2)      # the first estimate is in
        assert n.scan_v[0] > 0.1                                 # ... and on its way
        d.step(50 * 3)
        assert abs(n.scan_v[0]) < 0.05
        assert n.scan_c[0] == pytest.approx(n.rfc.el_mdeg, abs=0.05)
        jumps = [d.jump(i) for i in range(1, len(d.pubs))]
        assert max(jumps) < 0.15, max(jumps)                     # no step anywhere
        return
    d.step(50 * 10 + 10)
    if case == 'opened':        # faded from what was published: no jump
        d.set(closed_loop=False)
        d.step(50 * 3)
        assert max(d.jump(i) for i in range(50 * 10, len(d.pubs))) < 0.15
    else:                       # the monopulse integrator takes the published value over
        d.set(mode='monopulse')
        d.step(5)
        assert max(d.jump(i) for i in range(50 * 10, len(d.pubs))) < 1.6   # (the scan radius)


def test_lockstep_other_corrections_are_judged_by_their_stamps(closing):
    """Audit (helper-67, medium): in lock-step a wall-clock-stamped correction of another source
    never expired and biased the scan's measured offsets 5 mdeg for a whole run, and a
    zero-stamped one vanished uncounted; the position controller drops both."""
    from antenna_interfaces.msg import EncoderState, PointingCommand, PointingCorrection
    from ros_harness import InProcessNode
    from antenna_pointing.nodes.rf_sensor import RfSensorNode
    d = InProcessNode(RfSensorNode, 'rf_sensor', {'lockstep': True, 'mode': 'conscan',
                                                  'scan_period_s': 8.0})
    closing(d)
    n = d.node
    seen = []
    push = n.scan.push
    n.scan.push = lambda ts, p, a_el, a_xel: (seen.append((a_el, a_xel)),
                                              push(ts, p, a_el, a_xel))[1]

    def stamp(m, t):
        m.header.stamp.sec = int(t)
        m.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
        return m
    n._on_correction(stamp(PointingCorrection(source='tlc_lookup', el_offset_mdeg=5.0), 1.8e9))
    n._on_correction(stamp(PointingCorrection(source='zero_stamped', el_offset_mdeg=3.0), 0.0))
    assert n.guard.dropped.get('/pointing_correction') == 1          # the zero stamp
    for k in range(1, 301):
        t = 100.0 + 0.02 * k
        n._on_command(stamp(PointingCommand(mode='TRACK', az_deg=0.0, el_deg=45.0), t))
        n._on_encoder(stamp(EncoderState(tick=k, az_deg=0.0, el_deg=45.0, beam_az_deg=0.0,
                                         beam_el_deg=45.0), t))
        if k == 150:                                 # one stamped with the wall clock, now
            n._on_correction(stamp(PointingCorrection(source='tlc_lookup',
                                                      el_offset_mdeg=5.0), 1.8e9))
    assert n.other_corrections == {}
    assert n.guard.dropped.get('/pointing_correction') == 2
    assert max(abs(a) for a, _ in seen[-100:]) < 1e-9       # the antenna measured on the command


def test_lockstep_rf_sensor_can_await_the_tlc_correction_of_its_tick(closing):
    """Audit (helper-71, high): rf_sensor measures the scan offsets with the other sources'
    corrections (tlc_lookup) but could not await them: the estimate took the TLC correction of
    this tick or of the last one, by arrival order. With lockstep_wait_for including
    tlc_lookup a tick waits for it; not awaited, the node says the run is not deterministic."""
    from antenna_interfaces.msg import EncoderState, PointingCommand, PointingCorrection
    from ros_harness import InProcessNode
    from antenna_pointing.nodes.rf_sensor import RfSensorNode

    def stamp(m, t):
        m.header.stamp.sec = int(t)
        m.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
        return m

    def run(wait_for, tlc_first):
        d = InProcessNode(RfSensorNode, 'rf_sensor', {'lockstep': True, 'mode': 'conscan',
                                                      'scan_period_s': 8.0,
                                                      'lockstep_wait_for': wait_for})
        try:
            return drive(d.node, tlc_first)
        finally:
            d.close()

    def drive(n, tlc_first):
        seen = []
        push = n.scan.push
        n.scan.push = lambda ts, p, a_el, a_xel: (seen.append(round(a_el, 9)),
                                                  push(ts, p, a_el, a_xel))[1]
        for k in range(1, 41):
            t = 100.0 + 0.02 * k
            corr = stamp(PointingCorrection(source='tlc_lookup', el_offset_mdeg=0.1 * k), t)
            if tlc_first:
                n._on_correction(corr)
            n._on_command(stamp(PointingCommand(mode='TRACK', az_deg=0.0, el_deg=45.0), t))
            n._on_encoder(stamp(EncoderState(tick=k, az_deg=0.0, el_deg=45.0,
                                             beam_az_deg=0.0, beam_el_deg=45.0), t))
            if not tlc_first:
                n._on_correction(corr)
        published = []
        n.pub_diag.publish = published.append
        n._diagnostics()
        return seen, published[-1].status[0].message
    awaited = [run('pointing_command,tlc_lookup', first) for first in (True, False)]
    assert awaited[0][0] == awaited[1][0] and len(awaited[0][0]) >= 39   # arrival order: same
    assert 'not awaited' not in awaited[0][1]
    seen_a, _ = run('pointing_command', True)
    seen_b, message = run('pointing_command', False)
    assert seen_a != seen_b                      # what the audit found: order-dependent
    assert 'tlc_lookup' in message and 'not awaited' in message


def _status(d):
    out = []
    d.node.pub_diag.publish = out.append
    d.node._diagnostics()
    st = next(s for s in out[-1].status if s.name == 'rf_sensor')
    return st, {k.key: k.value for k in st.values}


def test_monopulse_is_held_while_the_antenna_does_not_follow_and_reacquires(driver):
    """Audit helper-86: with the antenna not carrying out the correction (a soft limit, a held
    position loop) and the beam in lock, the monopulse integrator ran to its 100-mdeg clamp;
    followed again, the beam was 95 mdeg off the target and out of lock for 10 s. Now it is
    held (WARN on /diagnostics) and the beam reaches the target once the antenna follows."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver(mode='monopulse', target_offset_el_mdeg=5.0, monopulse_noise_mdeg=0.0)
    d.step(50 * 30, follow=False)
    n = d.node
    assert 2.0 < n.rfc.el_mdeg < 21.25 and n.valid, n.rfc.el_mdeg
    st, kv = _status(d)
    assert st.level == DiagnosticStatus.WARN and 'does not follow' in st.message, st.message
    assert kv['not_following'] == 'True' and kv['not_following_events'] == '1'
    d.step(50 * 10, follow=True)
    assert abs(n.last_true_error[0]) < 0.05 and n.valid and n.out_of_lock_ticks == 0
    assert not n.rfc.not_following and _status(d)[0].level == DiagnosticStatus.OK


def test_a_scan_is_blended_in_when_the_commands_come_back(driver):
    """Audit helper-86: after a stale-command gap the scan restarted at phase 0 with no blend,
    a 1.55-mdeg step of the conscan offset (2.2 for a rosette) in one tick."""
    d = driver(mode='conscan', scan_period_s=2.0)
    d.step(130)
    normal = max(d.jump(i) for i in range(5, len(d.pubs)))
    n = d.node
    cos_el = math.cos(math.radians(EL0))
    for _ in range(10):                     # ticks with the last command 1 s older each
        n.cmd_rx_s -= 1.0
        az, el = 1e-3 * d.corr[1] / cos_el, EL0 + 1e-3 * d.corr[0]
        n._on_encoder(d._stamp(EncoderState(tick=d.tick, az_deg=az, el_deg=el,
                                            beam_az_deg=az, beam_el_deg=el)))
        d.tick += 1
    assert n.stale
    back = len(d.pubs)
    d.step(200)
    assert not n.stale
    assert max(d.jump(i) for i in range(back, len(d.pubs))) < 1.5 * normal


def test_a_repeated_encoder_sample_is_not_taken_twice(driver):
    """Audit helper-86: in real time the same /encoder sample delivered again was a new tick:
    the monopulse error integrated twice (7.5 mdeg for 3.75)."""
    d = driver(mode='monopulse', target_offset_el_mdeg=5.0, monopulse_delay_s=0.0,
               monopulse_noise_mdeg=0.0)
    n = d.node
    for i in range(50):
        n._on_command(d._stamp(PointingCommand(mode='TRACK', az_deg=0.0, el_deg=EL0)))
        e = d._stamp(EncoderState(tick=i, az_deg=0.0, el_deg=EL0, beam_az_deg=0.0,
                                  beam_el_deg=EL0))
        n._on_encoder(e)
        n._on_encoder(e)                        # the very sample again
    assert n.rfc.el_mdeg == pytest.approx(0.75 * 5.0 * 50 * 0.02, rel=1e-6)
    assert _status(d)[1]['duplicate_samples'] == '50'
    # a plant restarted twice: its tick 0 again, the same readings, another stamp: taken
    before = n.samples
    for _ in range(2):
        n._on_command(d._stamp(PointingCommand(mode='TRACK', az_deg=0.0, el_deg=EL0)))
        n._on_encoder(d._stamp(EncoderState(tick=0, az_deg=0.0, el_deg=EL0, beam_az_deg=0.0,
                                            beam_el_deg=EL0)))
    assert n.samples == before + 2 and _status(d)[1]['duplicate_samples'] == '50'


def test_the_target_drift_runs_on_the_plants_ticks(driver):
    """Audit helper-86: the drift was integrated per sample taken, the step timed in ticks:
    with every other tick missed the drift ran at half its rate."""
    d = driver(mode='off', target_drift_el_mdeg_s=1.0)
    for i in range(0, 200, 2):
        d.step(1, tick=i)
    assert d.node.drift_mdeg[0] == pytest.approx(1.0 * 198 * 0.02 + 0.02, abs=1e-9)


def test_near_the_zenith_the_true_cross_elevation_is_the_sky_angle(driver):
    """Audit helper-86: the true beam error used the clamped cos(el) of the XEL -> AZ guard:
    at 89.5 deg a 100-mdeg AZ offset was a 5-mdeg XEL error, 0.87 mdeg on the sky."""
    d = driver(mode='off')
    n = d.node
    el = 89.5
    n._on_command(d._stamp(PointingCommand(mode='TRACK', az_deg=0.0, el_deg=el)))
    n._on_encoder(d._stamp(EncoderState(tick=0, az_deg=0.1, el_deg=el, beam_az_deg=0.1,
                                        beam_el_deg=el)))
    assert n.last_true_error[1] == pytest.approx(-100.0 * math.cos(math.radians(el)), rel=1e-9)


# -- audit helper-122 ---------------------------------------------------------------------------
T0 = 100.0          # the lock-step runs' epoch (s)


def _at(msg, t: float):
    """`msg` stamped `t` s (lock-step: sim time)."""
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
    return msg


def _ls_command(d, k: int, el: float = EL0):
    d.node._on_command(_at(PointingCommand(mode='TRACK', az_deg=0.0, el_deg=el), T0 + 0.02 * k))


def _ls_encoder(d, k: int):
    """The lock-step /encoder sample of tick `k`: the antenna (and the beam) at the command plus
    the correction published the tick before (an ideal position loop)."""
    cos_el = math.cos(math.radians(EL0))
    el, az = EL0 + 1e-3 * d.corr[0], 1e-3 * d.corr[1] / cos_el
    msg = _at(EncoderState(tick=k, az_deg=az, el_deg=el, beam_az_deg=az, beam_el_deg=el),
              T0 + 0.02 * k)
    d.node._on_encoder(msg)
    return msg                  # (a re-send is this very message)


def _ls_run(d, k0: int, k1: int, encoder_first_at_0: bool = False) -> None:
    for k in range(k0, k1):
        if k == 0 and encoder_first_at_0:
            _ls_encoder(d, k)
            _ls_command(d, k)
        else:
            _ls_command(d, k)
            _ls_encoder(d, k)


RESTART_CASES = {
    'monopulse': dict(mode='monopulse', monopulse_noise_mdeg=1.0, target_offset_el_mdeg=5.0,
                      target_offset_xel_mdeg=-3.0, target_drift_el_mdeg_s=0.2),
    'conscan': dict(mode='conscan', scan_period_s=2.0, target_offset_el_mdeg=2.0,
                    target_offset_xel_mdeg=-1.5, snr_db=40.0),
    'tripped': dict(mode='monopulse', rf_gain=15.0, monopulse_noise_mdeg=0.0,
                    target_offset_el_mdeg=5.0),
}


@pytest.mark.parametrize('case', sorted(RESTART_CASES))
def test_lockstep_a_restarted_run_equals_a_fresh_node(driver, case):
    """Audit helper-122: a lock-step plant restart kept the old run's RF correction (tick 0 of
    the new run went out with it: 3.5 mdeg for a fresh node's 1.5), its trip (an opened loop
    and its ERROR), the scan shaping, blend and fade, the limit-cycle monitor and the noise
    streams. The new run now publishes exactly what a fresh node fed the same inputs does."""
    from diagnostic_msgs.msg import DiagnosticStatus
    params = dict(lockstep=True, **RESTART_CASES[case])
    d = driver(**params)
    _ls_run(d, 0, 800 if case != 'conscan' else 1500)
    n = d.node
    if case == 'tripped':
        assert n.rfc.tripped and _status(d)[0].level == DiagnosticStatus.ERROR  # opened
    else:
        assert math.hypot(n.rfc.el_mdeg, n.rfc.xel_mdeg) > 1.0  # the old run's correction
    start = len(d.pubs), len(d.errs)
    d.corr = (0.0, 0.0)                 # the new run's antenna starts at the command, too
    _ls_run(d, 0, 300, encoder_first_at_0=True)                # the new run, same epoch
    assert n.gate.restarts == 1
    restarted = (d.pubs[start[0]:],
                 [(m.valid, m.el_error_mdeg, m.xel_error_mdeg, m.received_power)
                  for m in d.errs[start[1]:]])
    d.close()
    f = driver(**params)
    _ls_run(f, 0, 300, encoder_first_at_0=True)
    fresh = (f.pubs, [(m.valid, m.el_error_mdeg, m.xel_error_mdeg, m.received_power)
                      for m in f.errs])
    assert len(restarted[0]) == len(fresh[0]) == 300
    assert restarted[0] == fresh[0]
    assert restarted[1] == fresh[1]


@pytest.mark.parametrize('wait_for', ['pointing_command', 'pointing_command,tlc_lookup'])
def test_lockstep_the_new_runs_inputs_that_came_before_the_restart_sample_are_taken(
        driver, wait_for):
    """Audit helper-122: the new run's tick-0 command (and an awaited tlc_lookup correction)
    that reached rf_sensor before the /encoder tick 0 showing the restart were dropped for
    their stamps and forgotten: tick 0 waited for the plant's re-send, and the controller that
    awaits rf_sensor with it. Kept as position_controller keeps them, they are taken at the
    restart, and tick 0 is answered at once."""
    d = driver(lockstep=True, mode='conscan', scan_period_s=2.0, lockstep_wait_for=wait_for)
    n = d.node
    tlc = 'tlc_lookup' in wait_for

    def corr(k, el):
        n._on_correction(_at(PointingCorrection(source='tlc_lookup', el_offset_mdeg=el),
                             T0 + 0.02 * k))
    for k in range(150):                        # 3 s: tick 0's stamp is stale by now
        if tlc:
            corr(k, 1.0)
        _ls_command(d, k)
        _ls_encoder(d, k)
    published = len(d.pubs)
    dropped = sum(n.guard.dropped.values())
    _ls_command(d, 0)                           # the new run's, first
    if tlc:
        corr(0, 2.0)
    assert sum(n.guard.dropped.values()) == dropped + 1 + tlc       # dropped for the stamp
    _ls_encoder(d, 0)                           # the sample that shows the restart
    assert n.gate.restarts == 1 and n.gate.waiting_for() == []
    assert len(d.pubs) == published + 1         # tick 0 answered, no re-send needed
    assert n.cmd.header.stamp.sec == int(T0) and n.cmd.header.stamp.nanosec == 0
    if tlc:
        assert n.other_corrections['tlc_lookup'][1] == 2.0
    if tlc:
        corr(1, 2.0)
    _ls_command(d, 1)                           # the stash is cleared at each sample: an
    _ls_encoder(d, 1)                           # old input never comes back
    assert len(d.pubs) == published + 2 and not n._restart_stash


def test_lockstep_a_tick_whose_command_is_refused_with_none_held_is_answered(driver):
    """Audit helper-122: the tick's command refused for its content (EL 200 deg) with no good
    command held (a run's first tick, or after a restart) was worked with nothing published:
    a controller awaiting rf_sensor waited for good, every re-send repeating the bad command.
    Now the tick is answered with the held correction, 0, stamped with the tick; /diagnostics
    stays WARN 'waiting for /pointing_command'."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver(lockstep=True, mode='conscan', scan_period_s=2.0)
    n = d.node
    stamps = []
    pub = n.pub_corr.publish
    n.pub_corr.publish = lambda m: (stamps.append((m.header.stamp.sec, m.header.stamp.nanosec,
                                                   m.source)), pub(m))[1]
    for restart in (False, True):
        if restart:
            _ls_run(d, 0, 50)
            assert n.cmd is not None
        before = len(d.pubs)
        sample = _ls_encoder(d, 0)
        _ls_command(d, 0, el=200.0)             # out of range: dropped for its content
        assert n.gate.ticks >= 1 and n.gate.waiting_for() == []
        assert len(d.pubs) == before + 1, restart
        assert d.pubs[-1] == (0.0, 0.0) and stamps[-1] == (int(T0), 0, 'rf_sensor')
        assert not d.errs[-1].valid
        st, _ = _status(d)
        assert st.level == DiagnosticStatus.WARN and 'waiting for /pointing_command' in st.message
        n._on_encoder(sample)                   # the plant's re-send: the answer again
        assert len(d.pubs) == before + 2 and d.pubs[-1] == (0.0, 0.0)
        _ls_run(d, 1, 3)                        # good commands: the node runs
        assert len(d.pubs) == before + 4 and n.cmd is not None


def test_a_stray_far_ahead_encoder_tick_does_not_move_the_target_on(driver):
    """Audit helper-122 (real time): one /encoder sample with tick 10^9 was taken as 2e7 s of
    the plant's time: the target's drift jumped to 200 000 mdeg and its step fired, for good
    (the plant's next sample only 'went back', one tick on). A jump beyond the time since the
    last sample (plus TICK_JUMP_SLACK_S) is now one tick, counted in `tick_jumps`."""
    d = driver(mode='conscan', scan_period_s=2.0, target_drift_el_mdeg_s=0.01,
               target_step_time_s=3600.0, target_step_el_mdeg=5.0)
    n = d.node
    d.step(50)
    d.step(1, tick=10 ** 9)                     # the stray sample
    d.tick = 51
    d.step(10)                                  # the plant goes on
    assert n.t_ticks == 60 and _status(d)[1]['tick_jumps'] == '1'    # one tick each
    assert n.drift_mdeg[0] == pytest.approx(0.01 * 0.02 * 61, abs=1e-9)
    assert abs(n.last_true_error[0]) < 2.0      # the scan's radius: no drift, no step
    d.step(1, tick=d.tick + 9)                  # a gap of 9 ticks is the plant's time
    assert n.t_ticks == 70 and _status(d)[1]['tick_jumps'] == '1'


@pytest.mark.parametrize('change', [{'beamwidth_mdeg': 17.5},
                                    {'monopulse_detector': 'nonlinear'}])
def test_a_detector_change_keeps_its_noise_and_delay_line(driver, change):
    """Audit helper-122: a beamwidth or detector change rebuilt the monopulse detector: its
    noise replayed from the seed and its delay line restarted (the module docstring says only
    a seed restarts a noise stream). Now it is changed in place: the measurements go on as
    without the change (beamwidth, linear detector), the line's five are those measured
    before it, and the noise stream is the same one."""
    params = dict(mode='monopulse', monopulse_noise_mdeg=1.0, closed_loop=False, seed=3)
    a = driver(**params)
    a.step(200)
    rng = a.node.mono._rng
    a.set(**change)
    a.step(20)
    got = [m.el_error_mdeg for m in a.errs[200:]]
    assert a.node.mono._rng is rng
    if 'beamwidth_mdeg' in change:
        assert a.node.mono.slope_range_mdeg == pytest.approx(
            a.node.mono.slope_range_for(17.5))
    assert all(m.valid for m in a.errs[200:])
    a.close()
    b = driver(**params)
    b.step(220)
    want = [m.el_error_mdeg for m in b.errs[200:]]
    if 'beamwidth_mdeg' in change:
        assert got == want
    else:
        assert got[:5] == want[:5] and got[5:] != want[5:]


@pytest.mark.parametrize('offset', [40.0, 5.0])
def test_a_restarted_delay_line_is_no_measurement(driver, offset):
    """Audit helper-122: switched to monopulse, the restarted delay line reported 0.1 s of
    valid zero-error measurements, out of lock too (40 mdeg off; the lock range is 27), and
    the RF controller took them for lock. Now /rf_beam_error is not valid until the first
    measurement comes through; the fill is not counted as out of lock."""
    d = driver(mode='off', target_offset_el_mdeg=offset, monopulse_noise_mdeg=0.0)
    d.step(10)
    n = d.node
    d.set(mode='monopulse')
    locked = []
    for _ in range(10):
        d.step(1)
        locked.append(n.rfc._locked)
    valid = [m.valid for m in d.errs[10:]]
    fill = n.mono.delay_samples
    assert valid[:fill] == [False] * fill and locked[:fill] == [False] * fill
    if offset > n.mono.lock_radius_mdeg:
        assert not any(valid) and n.out_of_lock_ticks == 10 - fill
    else:
        assert all(valid[fill:]) and n.out_of_lock_ticks == 0
        assert d.errs[10 + fill].el_error_mdeg == pytest.approx(offset, abs=1e-9)


def test_lockstep_an_old_runs_input_stashed_before_a_resend_does_not_answer_a_restart(driver):
    """The stash is cleared at each /encoder sample (the controller's rule, reviews helper-83/
    -84): an old run's late duplicate of its tick-0 command (EL 45), dropped for its stamp
    before a re-send of the old run's last tick, must not answer a later same-epoch restart
    whose command is another (EL 46): tick 0 waits for the new run's (review helper-124)."""
    d = driver(lockstep=True, mode='conscan', scan_period_s=2.0)
    n = d.node
    last = None
    for k in range(150):
        _ls_command(d, k)
        last = _ls_encoder(d, k)
    _ls_command(d, 0, el=45.0)              # the old run's duplicate: dropped, stashed
    n._on_encoder(last)                     # a re-send of the old run's last tick
    published = len(d.pubs)
    n._on_encoder(_at(EncoderState(tick=0, az_deg=0.0, el_deg=46.0, beam_az_deg=0.0,
                                   beam_el_deg=46.0), T0))          # the restart, same epoch
    assert n.gate.restarts == 1 and n.gate.waiting_for() == ['pointing_command'], \
        n.gate.waiting_for()
    assert len(d.pubs) == published
    _ls_command(d, 0, el=46.0)              # the new run's
    assert len(d.pubs) == published + 1 and n.cmd.el_deg == 46.0


def test_the_delay_lines_fill_does_not_time_out_a_correction_handed_over(driver):
    """Conscan, then monopulse with lock_timeout_s 0.1 s, the detector's delay 0.1 s: the
    delay line's fill (no measurement yet) counted towards the lock timeout, and the scan's
    correction (3, -2) mdeg, on the target, was released as 'out of lock' and faded to 0
    (review helper-124). The fill holds the correction and the lock timers."""
    d = driver(mode='conscan', scan_period_s=2.0, target_offset_el_mdeg=3.0,
               target_offset_xel_mdeg=-2.0, lock_timeout_s=0.1)
    n = d.node
    d.step(1500)                            # 30 s of conscan
    c0 = (n.rfc.el_mdeg, n.rfc.xel_mdeg)
    assert abs(c0[0] - 3.0) < 1.0 and abs(c0[1] + 2.0) < 1.0, c0
    d.set(mode='monopulse')
    d.step(20)
    assert n.rfc.lock_resets == 0 and n.out_of_lock_ticks == 0, n.rfc.lock_resets
    assert abs(n.rfc.el_mdeg - 3.0) < 1.0 and abs(n.rfc.xel_mdeg + 2.0) < 1.0, \
        (n.rfc.el_mdeg, n.rfc.xel_mdeg)


def test_a_plant_at_another_servo_rate_suspends_sensing_and_says_why(driver):
    """rf_sensor's time is its /encoder ticks x 1 / servo_rate_hz: under the 1-kHz LMT plant
    (its params files had no rf_sensor rate) it ran 20x fast, gains and scans with it,
    reported as 'detector out of lock' (audit helper-125). A plant that says another rate
    (EncoderState servo_rate_hz): sensing suspended, correction held, ERROR says why."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver(mode='conscan', scan_period_s=2.0, target_offset_el_mdeg=3.0)
    n = d.node
    d.step(300)
    held = (n.rfc.el_mdeg, n.rfc.xel_mdeg)
    assert abs(held[0]) > 0.5
    # (the Driver's encoder samples carry no rate, 0: unknown, not judged)
    orig = EncoderState.__init__

    def with_rate(self, *a, **kw):
        orig(self, *a, **kw)
        self.servo_rate_hz = 1000.0
    EncoderState.__init__ = with_rate
    try:
        d.step(100)
    finally:
        EncoderState.__init__ = orig
    # held, published without the scan's offset (the scan stops)
    assert n.stale and (n.rfc.el_mdeg, n.rfc.xel_mdeg) == held, held
    assert abs(d.corr[0] - held[0]) < 0.01 and abs(d.corr[1] - held[1]) < 0.01, (d.corr, held)
    sent = []
    n.pub_diag.publish = sent.append
    n._diagnostics()
    st = [x for x in sent[-1].status if x.name.endswith('rf_sensor')][0]
    assert st.level == DiagnosticStatus.ERROR and '1000 Hz' in st.message, st.message
    d.step(10)                              # the rate agrees again (unknown): sensing back
    assert not n.stale and n.rate_mismatch is None


def test_a_system_clock_step_back_does_not_keep_the_command_fresh(driver, monkeypatch):
    """Audit (helper-126, F3): the command's age was measured on the system clock, clamped
    at 0: after a step back of 3 s a command that stopped at the step was 0 s old for 3 s,
    and the scan went on over it. On the steady clock it ages as the time goes."""
    import time
    from rclpy.time import Time
    d = driver(mode='conscan', scan_period_s=2.0)
    wall = [d.node.get_clock().now().nanoseconds]

    class Clock:
        def now(self):
            return Time(nanoseconds=wall[0])
    d.node.get_clock = lambda: Clock()
    steady = [1000.0]
    monkeypatch.setattr(time, 'monotonic', lambda: steady[0])
    d.step(5)
    assert d.node.command_age_s() == pytest.approx(0.0)
    wall[0] -= 3_000_000_000                   # the clock steps back, the commands stop
    steady[0] += 1.0
    assert d.node.command_age_s() == pytest.approx(1.0)


def test_a_correction_timeout_under_two_servo_periods_is_refused(driver):
    """Audit helper-133, F2: rf_sensor's correction_timeout_s (the other sources', tlc_lookup's,
    which come at the servo rate) took 0.01 s at 50 Hz: every one expired before the next
    tick, out of every scan offset. Refused below two servo periods, at start and when set."""
    d = driver(mode='conscan', scan_period_s=2.0)
    res = d.node.set_parameters([Parameter('correction_timeout_s', value=0.03)])
    assert not res[0].successful and 'two servo periods' in res[0].reason, res[0].reason
    assert d.node.params.values['correction_timeout_s'] == 2.0
    d.set(correction_timeout_s=0.04)


def test_a_command_timeout_under_two_servo_periods_is_refused(driver):
    """Audit helper-174, F2: rf_sensor's command_timeout_s took its 0.02-s minimum, one
    50-Hz period of the commands: one late command suspended sensing and restarted the scan.
    Refused below two servo periods with the reason, the old value kept."""
    d = driver(mode='conscan', scan_period_s=2.0)
    for bad in (0.02, 0.039):
        res = d.node.set_parameters([Parameter('command_timeout_s', value=bad)])
        assert not res[0].successful, bad
        assert 'two servo periods' in res[0].reason and 'command_timeout_s' in res[0].reason
    assert d.node.params.values['command_timeout_s'] == 0.5
    d.set(command_timeout_s=0.04)
    assert d.node.params.values['command_timeout_s'] == 0.04


def test_a_correction_timeout_under_two_servo_periods_of_the_start_rate_is_refused():
    """Audit helper-133, F2: rf_sensor's servo_rate_hz (read-only) against the timeout."""
    import rclpy
    from antenna_pointing.nodes.common import StartupError
    try:
        with pytest.raises(StartupError, match='two servo periods'):
            Driver({'servo_rate_hz': 10.0, 'correction_timeout_s': 0.1})
    finally:
        rclpy.try_shutdown()


def test_a_null_depth_without_a_detector_zero_and_a_conscan_leaving_the_beam_are_refused(driver):
    """Audit helper-162, F1/F3, through the node's parameters (validate_all -> the core
    checks): a nonlinear detector's null depth whose leak reaches the difference pattern's
    peak (no zero in its lock range: below ~7.4 dB at Ka band), and a conscan whose on-target
    mean power is below the estimator's power gate (radius above 0.911 beamwidths)."""
    d = driver(mode='conscan', scan_period_s=2.0, monopulse_detector='nonlinear')
    res = d.node.set_parameters([Parameter('null_depth_db', value=5.0)])
    assert not res[0].successful and 'no zero' in res[0].reason, res[0].reason
    assert d.node.params.values['null_depth_db'] == 30.0
    res = d.node.set_parameters([Parameter('conscan_radius_mdeg', value=16.0)])
    assert not res[0].successful and 'itself leaves the beam' in res[0].reason, res[0].reason
    d.set(null_depth_db=10.0, conscan_radius_mdeg=15.0)


@pytest.mark.parametrize('mode', ['monopulse', 'conscan', 'off'])
def test_rf_outputs_are_in_the_antenna_frame_and_off_still_publishes(driver, mode):
    """Review helper-190, 9 and 5: /rf_beam_error and rf_sensor's /pointing_correction had
    an empty frame_id (tlc_lookup's says 'antenna', as /encoder does). Mode off still answers
    every tick: /rf_beam_error method 'off', not valid, zero errors, and a zero correction."""
    d = driver(mode=mode)
    corrs = []
    pub = d.node.pub_corr.publish
    d.node.pub_corr.publish = lambda m: (corrs.append(m), pub(m))
    d.step(20)
    assert len(d.errs) == len(corrs) == 20
    assert {m.header.frame_id for m in d.errs + corrs} == {'antenna'}
    if mode == 'off':
        assert all(m.method == 'off' and not m.valid and m.el_error_mdeg == 0.0
                   and m.xel_error_mdeg == 0.0 for m in d.errs)
        assert all((m.az_offset_mdeg, m.el_offset_mdeg, m.xel_offset_mdeg,
                    m.feedback_az_mdeg, m.feedback_el_mdeg, m.feedback_xel_mdeg)
                   == (0.0,) * 6 and m.source == 'rf_sensor' for m in corrs)
    assert all(m.az_offset_mdeg == 0.0 and m.feedback_az_mdeg == 0.0 for m in corrs)


def test_rf_diagnostics_say_no_value_as_nan(driver):
    """Review helper-190, 8: a value not known yet was '' here and 'nan' in
    position_controller (encoder_loss_detected_after_ms): both 'nan', so that every numeric
    key parses with float()."""
    import math
    d = driver(mode='monopulse')
    out = []
    d.node.pub_diag.publish = out.append
    d.node._diagnostics()
    kv = {k.key: k.value for k in out[-1].status[0].values}
    for key in ('command_age_s', 'estimate_sigma_el_mdeg', 'estimate_sigma_xel_mdeg',
                'error_slow_rms_mdeg'):
        assert math.isnan(float(kv[key])), (key, kv[key])
