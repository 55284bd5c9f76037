"""position_controller's node logic, in process: the real PositionControllerNode (its
parameter callbacks, its modes) fed /pointing_command, /encoder and /wind_disturbance by calling
its callbacks one servo tick at a time, on a clock of the test's own, with an ideal rate plant
(the position integrates the last velocity command). Asserted: where it holds after a wind stow
or a white-noise test ends while the antenna moves, a glitched encoder rate, the design worker
dying or hanging, parameters given that the node does not declare, a white-noise test ended by
an encoder loss, its clip warning and its parameters while it runs.
"""
from __future__ import annotations

import os
import signal
import time

import pytest
from antenna_interfaces.msg import EncoderState, PointingCommand, WindDisturbance
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.parameter import Parameter
from rclpy.time import Time

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration

DT = 0.02
ACCEL_STEP = 0.4 * DT               # one tick of the 0.4 deg/s^2 acceleration limit


class Driver(InProcessNode):
    def __init__(self, params: dict, az0: float = 0.0, el0: float = 45.0):
        from antenna_pointing.nodes.position_controller import PositionControllerNode
        super().__init__(PositionControllerNode, 'position_controller', params)
        self.t_ns = 1_000_000_000_000   # the steady clock (the node's _steady_s)
        self.wall_offset_ns = 0         # the system (ROS) clock less the steady clock: a step
        self.ticks = None               # the plant's next EncoderState.tick (None: 0, tick-less)
        self.az, self.el = az0, el0
        self.v_az = self.v_el = 0.0
        self.rate_glitch = None
        self.accel = None               # deg/s^2: the drives' rate follows the command at it
        self.enc_fields = {}            # more EncoderState fields (the plant's model, rate...)
        self.out = []
        publish = self.node.pub_cmd.publish

        def cmd(m):
            self.out.append((m.az_rate_deg_s, m.el_rate_deg_s))
            publish(m)
        self.node.pub_cmd.publish = cmd
        drv = self

        class Clock:
            def now(self):
                return Time(nanoseconds=drv.t_ns + drv.wall_offset_ns)
        self.node.get_clock = lambda: Clock()
        self.node.servo_node.get_clock = lambda: Clock()
        self.node._steady_s = lambda: 1e-9 * drv.t_ns

    def _stamp(self):
        t = self.t_ns + self.wall_offset_ns
        return TimeMsg(sec=t // 10**9, nanosec=t % 10**9)

    def command(self, az: float, el: float) -> None:
        m = PointingCommand(mode='TRACK', az_deg=float(az), el_deg=float(el))
        m.header.stamp = self._stamp()
        self.node._on_command(m)

    def wind(self, speed_m_s: float) -> None:
        m = WindDisturbance(mean_speed_m_s=float(speed_m_s))
        m.header.stamp = self._stamp()
        self.node._on_wind(m)

    def tick(self, n: int = 1, az=None, el=None, wind=None, encoder: bool = True,
             ahead_s: float = 0.0) -> None:
        """n servo ticks; ``encoder`` False: the sample is lost (the watchdog runs at
        mid-tick and at the tick's end instead); ``ahead_s``: the sample stamped that far ahead
        of the clock."""
        for _ in range(n):
            if az is not None:
                self.command(az, el)
            if wind is not None:
                self.wind(wind)
            if encoder:
                rate_az = self.v_az if self.rate_glitch is None else self.rate_glitch
                e = EncoderState(az_deg=self.az, el_deg=self.el, az_rate_deg_s=rate_az,
                                 el_rate_deg_s=self.v_el)
                e.header.stamp = self._stamp()
                for k, val in self.enc_fields.items():
                    setattr(e, k, val)
                if self.ticks is not None:
                    e.tick = self.ticks
                    self.ticks += 1
                if ahead_s:
                    t = self.t_ns + self.wall_offset_ns + int(ahead_s * 1e9)
                    e.header.stamp = TimeMsg(sec=t // 10**9, nanosec=t % 10**9)
                self.node._on_encoder(e)
            else:
                for _ in range(2):
                    self.t_ns += int(0.5 * DT * 1e9)
                    self.node._watchdog()
                self.t_ns -= int(DT * 1e9)
            if self.out:
                u_az, u_el = self.out[-1]
                if self.accel is None:
                    self.v_az, self.v_el = u_az, u_el
                else:
                    a = self.accel * DT
                    self.v_az += min(max(u_az - self.v_az, -a), a)
                    self.v_el += min(max(u_el - self.v_el, -a), a)
            self.az += self.v_az * DT
            self.el += self.v_el * DT
            self.t_ns += int(DT * 1e9)

    def set(self, **values):
        return self.node.set_parameters([Parameter(k, value=v) for k, v in values.items()])

    def max_step(self, i0: int) -> float:
        return max(abs(self.out[i][k] - self.out[i - 1][k])
                   for i in range(i0 + 1, len(self.out)) for k in (0, 1))



@pytest.fixture
def driver(closing):
    def make(params=None, **kw):
        d = Driver({'design_worker_at_start': False, **(params or {})}, **kw)
        closing(d)
        return d
    return make


def test_a_wind_stow_mid_slew_holds_azimuth_where_it_can_stop(driver):
    """The stow drives EL to the zenith and holds AZ: at the stopping point of the moment, not
    at the encoder (a 0.8-deg/s slew ran 0.88 deg past it and drove back)."""
    d = driver(el0=20.0)
    d.tick(300, az=60.0, el=20.0)                 # slewing in AZ at the rate limit
    assert d.v_az == pytest.approx(0.8, abs=0.01)
    d.tick(1, wind=25.0)
    assert d.node.mode == 'STOW'
    azs = []
    for _ in range(200):
        d.tick(1, wind=25.0)
        azs.append(d.az)
    assert max(azs) - d.node.stow_az < 0.02, (max(azs), d.node.stow_az)
    assert d.max_step(300) <= ACCEL_STEP * 1.01


def test_every_wind_sample_reaches_the_stow(driver):
    """Audit (helper-97, medium): the stow saw only the wind sample current at a servo tick.
    A gust between two ticks did not restart the release hold (released 10.0 s after the calm
    began, hold 10 s), and a spell above the stow speed during an encoder outage that ended
    before the next tick never stowed (next test). Each sample now goes to the stow as it
    comes."""
    d = driver({'stow_release_hold_s': 10.0})
    d.tick(50, az=10.0, el=45.0, wind=5.0)
    d.tick(5, az=10.0, el=45.0, wind=25.0)
    assert d.node.mode == 'STOW'
    t_calm = d.t_ns
    d.tick(int(5.0 / DT), az=10.0, el=45.0, wind=14.0)      # 5 s calm
    d.wind(16.0)                                             # a gust between two ticks ...
    d.t_ns += 10_000_000
    d.wind(14.0)                                             # ... over before the next one
    d.t_ns -= 10_000_000
    while d.node.mode == 'STOW' and d.t_ns - t_calm < 30e9:
        d.tick(1, az=10.0, el=45.0, wind=14.0)
    assert (d.t_ns - t_calm) * 1e-9 > 15.0, 'the gust restarts the 10-s hold'


def test_wind_above_the_stow_speed_during_an_encoder_outage_stows(driver):
    """Audit (helper-97): 25 m/s for 1.5 s while no /encoder sample comes, then 18 m/s
    (between the thresholds): the spell was never seen by the stow, which stayed NORMAL."""
    e = driver({'stow_release_hold_s': 10.0})
    e.tick(50, az=10.0, el=45.0, wind=5.0)
    for _ in range(int(1.5 / DT)):
        e.wind(25.0)
        e.t_ns += int(DT * 1e9)
    e.tick(20, az=10.0, el=45.0, wind=18.0)
    assert e.node.mode == 'STOW' and e.node.stow.engagements == 1
    assert e.v_el > 0.0, 'driving to the zenith stow'


def test_a_stow_engaged_and_released_between_two_ticks_is_acted_on(driver):
    """Review helper-100: with the stow engaged and released between two ticks (a hold
    shorter than an encoder outage) the tick saw NORMAL twice: counted, never logged, and the
    antenna went on tracking. The tick acts on it: the antenna holds where it can stop."""
    d = driver({'stow_release_hold_s': 0.5})
    d.tick(50, az=10.0, el=45.0, wind=5.0)
    for speed in [25.0] * 10 + [5.0] * 60:                  # no /encoder for 1.4 s
        d.wind(speed)
        d.t_ns += int(DT * 1e9)
    assert d.node.stow.state == 'NORMAL' and d.node.stow.engagements == 1
    d.tick(1, az=10.0, el=45.0, wind=5.0)
    assert d.node.mode == 'HOLD'


def test_ident_off_while_moving_goes_on_at_the_acceleration_limit(driver):
    """ident_mode off while the test still brings the antenna to ident_el_deg at 0.8 deg/s:
    the controllers take the antenna over as it moves (the output restarted at zero: 0.79
    deg/s in one tick), and hold where it can stop."""
    d = driver(el0=10.0)
    d.tick(5, az=0.0, el=10.0)
    assert d.set(ident_mode='open_loop', ident_axis='el', ident_el_deg=60.0)[0].successful
    d.tick(300, az=0.0, el=10.0)
    assert d.v_el > 0.7
    i0 = len(d.out)
    assert d.set(ident_mode='off')[0].successful
    els = []
    for _ in range(300):
        d.tick(1)                                  # no pointing commands: HOLD
        els.append(d.el)
    assert d.node.mode == 'HOLD'
    assert d.max_step(i0 - 1) <= ACCEL_STEP * 1.01, d.max_step(i0 - 1)
    assert max(els) - d.node.hold_el < 0.02


def test_a_glitched_encoder_rate_does_not_move_the_hold_point_away(driver):
    """The hold point when the commands stop is y + v|v|/2a from the encoder's rate: a finite
    but false 50 deg/s put it 3500 deg away and the antenna slewed to the cable-wrap limit.
    The rate is taken within the rate limit."""
    d = driver()
    d.tick(100, az=5.0, el=45.0)
    d.rate_glitch = 50.0
    d.tick(60)                                     # the commands stop: HOLD
    d.rate_glitch = None
    assert d.node.mode == 'HOLD'
    # at most the stopping distance of the rate limit, 0.8^2 / (2 * 0.4 * 0.9) deg
    assert abs(d.node.hold_az - d.az) < 1.0, (d.node.hold_az, d.az)


def test_the_encoder_back_after_an_outage_resumes_from_the_measured_rate(driver):
    """Two /encoder samples lost in a 0.8-deg/s slew: the watchdog commands zero rate and the
    drives begin to slow the antenna (0.4 deg/s^2). When the encoder returns, the output goes
    on from the antenna's measured rate: it restarted at zero (0.000, then 0.008 deg/s) and
    the antenna had to slow down to meet it (audit helper-114)."""
    d = driver()
    d.accel = 0.4
    d.tick(400, az=30.0, el=45.0)
    assert d.node.mode == 'TRACK' and abs(d.v_az - 0.8) < 1e-9, (d.node.mode, d.v_az)
    d.tick(2, az=30.0, el=45.0, encoder=False)
    assert d.node.mode == 'NO_ENCODER' and d.out[-1] == (0.0, 0.0)
    v_lost = d.v_az                     # what the drives kept of the slew's rate
    assert 0.7 < v_lost < 0.8
    n0 = len(d.out)
    d.tick(1, az=30.0, el=45.0)
    assert d.node.mode == 'TRACK'
    assert d.out[n0][0] >= v_lost - 1e-9, (d.out[n0][0], v_lost)
    d.tick(50, az=30.0, el=45.0)
    assert min(u for u, _ in d.out[n0:]) >= v_lost - 1e-9
    assert abs(d.v_az - 0.8) < 1e-9


def test_an_encoder_sample_stamped_ahead_of_the_clock_is_dropped(driver):
    """One /encoder sample stamped 0.5 s ahead of the clock (a skewed or mis-stamped plant)
    is dropped and counted. Answered, its stamp made every good sample after it "not newer
    than the last answered": the controller was blind for 0.46 s, zero rate and an ERROR
    (audit helper-114)."""
    d = driver()
    d.tick(50, az=1.0, el=45.0)
    n0 = len(d.out)
    d.tick(1, az=1.0, el=45.0, ahead_s=0.5)
    assert len(d.out) == n0 and d.node.guard.dropped.get('/encoder') == 1
    d.tick(30, az=1.0, el=45.0)
    assert d.node.mode == 'TRACK' and len(d.out) == n0 + 30
    assert d.node.guard.dropped.get('/encoder') == 1
    # a sample within encoder_timeout_s ahead (two clocks a few ms apart) is answered
    d.tick(1, az=1.0, el=45.0, ahead_s=0.5 * d.node.params.values['encoder_timeout_s'])
    assert len(d.out) == n0 + 31


def test_a_hold_without_the_cpp_mid_slew_stops_where_the_antenna_can(driver):
    """The commands stop during a 0.8-deg/s slew with `cpp false`: the antenna brakes along the
    curve to the hold point (where it can stop, at 0.9 of the acceleration limit) and stops
    within a few mdeg of it, the PI's own lag on the deceleration. The integral wound up in
    the saturated slew acted on a step to the hold point: 1.06 deg back and 67 s to settle
    (audit helper-114)."""
    d = driver({'cpp': False})
    d.accel = 0.4
    d.tick(420, az=30.0, el=45.0)
    assert abs(d.v_az - 0.8) < 1e-9
    d.tick(int(0.7 / DT))               # command_timeout_s 0.5: HOLD
    assert d.node.mode == 'HOLD'
    hold = d.node.hold_az
    assert d.v_az > 0.5                 # braking
    peak = d.az
    for _ in range(int(30.0 / DT)):
        d.tick()
        peak = max(peak, d.az)
        assert d.az > peak - 0.006, (d.az, peak)        # no reversal
    assert peak < hold + 0.006, (peak, hold)
    assert abs(d.az - hold) < 0.001, (d.az, hold)


def test_a_sample_stamped_just_ahead_does_not_shadow_the_next(driver):
    """A sample stamped ahead by less than encoder_timeout_s is answered, and held at the
    clock: its stamp (0.028 s ahead) made the next good sample "not newer" (review
    helper-119). An exact duplicate of it is still dropped."""
    d = driver()
    d.tick(50, az=1.0, el=45.0)
    n0 = len(d.out)
    d.tick(1, az=1.0, el=45.0, ahead_s=0.028)
    d.tick(5, az=1.0, el=45.0)
    assert len(d.out) == n0 + 6 and not d.node.guard.dropped.get('/encoder'), \
        d.node.guard.dropped
    m = EncoderState(az_deg=d.az, el_deg=d.el)
    m.header.stamp = d._stamp()
    d.node._on_encoder(m)
    d.node._on_encoder(m)               # the same sample again
    assert d.node.guard.dropped.get('/encoder') == 1


def test_the_cpp_switched_off_during_a_hold_plans_it_again(driver):
    """`cpp false` set while the antenna brakes into a HOLD (planned with the CPP): the hold
    is planned again from the motion (the braking curve), not a step to the hold point that
    overshot it by 0.4 deg and drove back (review helper-119)."""
    d = driver()
    d.accel = 0.4
    d.tick(420, az=30.0, el=45.0)
    d.tick(int(0.55 / DT))              # command_timeout_s 0.5: HOLD, braking
    assert d.node.mode == 'HOLD' and d.v_az > 0.7
    assert d.set(cpp=False)[0].successful
    d.tick(1)
    hold = d.node.hold_az
    peak = d.az
    for _ in range(int(20.0 / DT)):
        d.tick()
        peak = max(peak, d.az)
    assert peak < hold + 0.006 and abs(d.az - hold) < 0.002, (peak, d.az, hold)


@pytest.mark.parametrize('fields, word', [
    ({'model': 'rigid'}, 'design_model'),
    ({'model': 'lmt50m_lqg'}, 'design_model'),
    ({'servo_rate_hz': 1000.0}, 'servo_rate_hz')])
def test_a_plant_of_another_model_or_rate_is_not_commanded(driver, fields, word):
    """The plant's model (switched at runtime, or another params file) or servo rate not this
    controller's: its gains were designed and checked on another plant (the rigid PI on the
    34-m vibrated at 22 mdeg; a 50-Hz controller on the 1-kHz LMT limit-cycled at 989 mdeg,
    audit helper-125). Nothing is commanded (the plant brakes), ERROR says why; when the plant
    agrees again the controller starts afresh at the encoder."""
    d = driver()
    d.enc_fields = {'model': 'dsn34m', 'servo_rate_hz': 50.0}
    d.tick(10, az=1.0, el=45.0)
    n0 = len(d.out)
    assert n0 == 10 and d.node.mode != 'LOOP_MISMATCH'
    d.enc_fields.update(fields)
    d.tick(10, az=1.0, el=45.0)
    assert len(d.out) == n0 and d.node.mode == 'LOOP_MISMATCH'
    assert word in d.node.loop_mismatch, d.node.loop_mismatch
    d.enc_fields = {'model': 'dsn34m', 'servo_rate_hz': 50.0}
    d.tick(5, az=1.0, el=45.0)
    assert len(d.out) == n0 + 5 and d.node.mode == 'TRACK'


def _diag(d):
    sent = []
    d.node.pub_diag.publish = sent.append
    d.node._diagnostics()
    st = [x for x in sent[-1].status if 'position_controller' in x.name][0]
    return st, {kv.key: kv.value for kv in st.values}


def test_drives_slower_than_the_controller_plans_are_planned_with(driver):
    """The plant's drive limits below this controller's (one `ros2 param set` on the plant):
    planned with its own, the soft-limit braking came too late: with 0.1 against 0.4 deg/s^2
    the antenna ran 1.1 deg past the soft limit into the final switch, every node OK until
    then (audit helper-125, review helper-128). The controller plans with the plant's limits
    (its limiters, the braking envelope) and says so (WARN); back up, its own again."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver({'az_max_deg': 10.0})
    d.accel = 0.1                               # the drives: 0.1 deg/s^2
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.4}
    d.tick(5, az=0.0, el=45.0)
    st, kv = _diag(d)
    assert 'slower' not in st.message and float(kv['plant_accel_limit_deg_s2']) == 0.4
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.1}
    furthest = 0.0
    for _ in range(int(90.0 / DT)):             # a slew at the soft limit (the target beyond)
        d.tick(1, az=20.0, el=45.0)
        furthest = max(furthest, d.az)
    assert furthest <= 10.0 + 0.005, furthest
    assert abs(d.az - 10.0) < 0.01, d.az
    assert d.node.bank.axes['az'].limiter.accel_limit_deg_s2 == 0.1
    st, kv = _diag(d)
    assert st.level == DiagnosticStatus.WARN and 'accel_limit_deg_s2 0.4 here, 0.1' in \
        st.message, st.message
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.4}
    d.tick(1, az=0.0, el=45.0)
    assert d.node.bank.axes['az'].limiter.accel_limit_deg_s2 == 0.4
    assert d.node.bank.axes['el'].limiter.accel_limit_deg_s2 == 0.4


def test_a_cpp_gain_above_the_no_overshoot_bound_is_a_warning(driver):
    """cpp_ko above v_max/D(v_max) of the CPP's limits (D the discrete stop, review-B F3;
    ~2 a/(v_max + a dt): 0.892 at 0.36 deg/s^2, 0.8 deg/s; book
    0.88, Fig. 11.4-11.5) passes eq 11.6's dt (ko + kv) < 2 but large steps overshoot and
    limit-cycle: cpp_ko 2 overshot a 10-deg slew by 0.5 deg with every node OK (audit
    helper-160, F3). Accepted (the book shows the high-gain case), WARN on /diagnostics naming
    the bound; judged with the limits the CPP runs with (the plant's lower acceleration), not
    with the CPP off."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver()
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.4}
    d.tick(5, az=0.0, el=45.0)
    st, _ = _diag(d)
    assert st.level == DiagnosticStatus.OK and 'no-overshoot' not in st.message, st.message
    assert all(r.successful for r in d.set(cpp_ko=2.0))
    d.tick(2, az=0.0, el=45.0)
    st, _ = _diag(d)
    assert st.level == DiagnosticStatus.WARN, st.message
    assert 'cpp_ko 2 above' in st.message and 'bound v_max/D(v_max) = 0.892 ' in st.message
    assert 'overshoot and limit-cycle (Fig. 11.4-11.5)' in st.message
    assert all(r.successful for r in d.set(cpp=False))
    d.tick(2, az=0.0, el=45.0)
    st, _ = _diag(d)
    assert 'no-overshoot' not in st.message, st.message
    # the book's 0.88 with drives at half the acceleration: the CPP's bound is then 0.448
    assert all(r.successful for r in d.set(cpp=True, cpp_ko=0.88))
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.2}
    d.tick(2, az=0.0, el=45.0)
    st, _ = _diag(d)
    assert 'cpp_ko 0.88 above' in st.message and '= 0.448 ' in st.message, st.message
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.4}
    d.tick(2, az=0.0, el=45.0)
    st, _ = _diag(d)
    assert st.level == DiagnosticStatus.OK and 'no-overshoot' not in st.message, st.message


def test_corrections_dropped_for_their_size_are_said(driver):
    """A correction above max_correction_mdeg (rf_sensor may clamp at up to 1000 mdeg, this
    node drops above 500) is dropped as bad input: the source's correction then expired with
    every node OK (audit helper-125). /diagnostics WARN names the source and the size."""
    from antenna_interfaces.msg import PointingCorrection
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver()
    d.tick(5, az=1.0, el=45.0)
    m = PointingCorrection(source='rf_sensor', el_offset_mdeg=510.0)
    m.header.stamp = d._stamp()
    d.node._on_correction(m)
    st, _ = _diag(d)
    assert st.level >= DiagnosticStatus.WARN and 'rf_sensor 510 mdeg' in st.message, st.message


def test_eight_stale_oversized_sources_do_not_silence_a_new_one(driver):
    """The table of sources whose corrections were dropped for their size is pruned of those
    older than its window: after 8 sources once, a later rf_sensor was never named (review
    helper-128)."""
    from antenna_interfaces.msg import PointingCorrection
    d = driver()
    d.tick(5, az=1.0, el=45.0)
    for i in range(8):
        m = PointingCorrection(source=f'src{i}', el_offset_mdeg=600.0)
        m.header.stamp = d._stamp()
        d.node._on_correction(m)
    d.tick(int(12.0 / DT), az=1.0, el=45.0)          # past the 10-s window
    m = PointingCorrection(source='rf_sensor', el_offset_mdeg=510.0)
    m.header.stamp = d._stamp()
    d.node._on_correction(m)
    st, _ = _diag(d)
    assert 'rf_sensor 510 mdeg' in st.message and 'src0' not in st.message, st.message


def test_every_refused_parameter_request_is_counted_once(driver):
    """rclpy refuses a value outside its descriptor (range, type) before the node's on-set
    callback runs: those refusals were not in `rejected_parameters` (audits helper-113,
    -115). Through the parameter service's path (set_parameters_atomically, what `ros2 param
    set` reaches) every refusal counts once: the descriptor's, the callback's own (ki above
    0.25 kp^2, eq 7.10), an undeclared name; an accepted change does not."""
    from rclpy.exceptions import ParameterNotDeclaredException
    d = driver()
    n = d.node
    r0 = n.params.rejected
    set_ = n.set_parameters_atomically
    assert not set_([Parameter('kp', value=-1.0)]).successful           # descriptor range
    assert n.params.rejected == r0 + 1
    assert not set_([Parameter('kp', value='high')]).successful         # descriptor type
    assert n.params.rejected == r0 + 2
    assert not set_([Parameter('ki', value=0.5)]).successful            # callback: eq 7.10
    assert n.params.rejected == r0 + 3
    with pytest.raises(ParameterNotDeclaredException):
        set_([Parameter('kpp', value=1.0)])
    assert n.params.rejected == r0 + 4
    assert set_([Parameter('kp', value=0.7)]).successful
    assert n.params.rejected == r0 + 4 and n.get_parameter('kp').value == 0.7


def test_a_dead_design_worker_is_replaced(driver):
    """The worker killed (out of memory, an operator): the next design starts a new one
    (every later LQG / H-inf design was refused until the node restarted)."""
    d = driver({'design_worker_at_start': True})
    d.tick(5, az=0.0, el=45.0)
    assert d.set(controller_type='lqg')[0].successful
    assert d.set(controller_type='pi')[0].successful
    for pid in list(d.node._pool._processes):
        os.kill(pid, signal.SIGKILL)
    time.sleep(0.5)
    r = d.set(controller_type='lqg')[0]
    assert r.successful, r.reason
    d.tick(1, az=0.0, el=45.0)
    assert d.node.bank.kind == 'lqg'


def test_a_hung_design_is_abandoned_after_the_timeout(driver):
    """A worker that stops answering (SIGSTOP) held the parameter thread, and every parameter
    request behind it, for good: after design_timeout_s the change is refused with the reason,
    the running controller stays, and the next design gets a new worker."""
    d = driver({'design_worker_at_start': True})
    d.tick(5, az=0.0, el=45.0)
    assert d.set(controller_type='lqg')[0].successful   # the worker's warm-up: seconds
    d.tick(1, az=0.0, el=45.0)                     # applied at the next tick
    assert d.set(design_timeout_s=3.0)[0].successful
    pids = list(d.node._pool._processes)
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    t0 = time.monotonic()
    r = d.set(lqg_q_p=20.0)[0]
    assert not r.successful and 'longer than 3 s' in r.reason, r.reason
    assert time.monotonic() - t0 < 10.0
    assert d.node.bank.kind == 'lqg'
    # a new worker for the next design (its start and warm-up take longer than 3 s)
    assert d.set(design_timeout_s=60.0)[0].successful
    r = d.set(lqg_q_p=20.0)[0]
    assert r.successful, r.reason


def test_parameters_the_node_does_not_declare_are_reported(driver):
    """`kpp: 1.6` or `controller_typ: lqg` in a params file: ROS ignores them without a word;
    the node says so at start and on /diagnostics (`unknown_parameters`)."""
    d = driver({'kpp': 1.6, 'controller_typ': 'lqg'})
    assert d.node.params.unknown_overrides == ['controller_typ', 'kpp']


def test_the_feedback_part_of_a_correction_is_not_fed_forward():
    """A /pointing_correction swinging 1 mdeg at 1.7 Hz (the 34-m velocity loop's resonance):
    as an open-loop correction (a scan pattern, a TLC table) its rate is fed forward with the
    command's (0.011 deg/s in the velocity command); as the feedback part (feedback_*: the RF
    loop's correction) only the PI's answer to it reaches the velocity command (the CPP
    differentiated the RF loop's output into the feed-forward, and over the node's PI the
    monopulse loop went unstable from rf_gain 1.4)."""
    import math
    from antenna_interfaces.msg import PointingCorrection
    swing = {}
    for feedback in (False, True):
        d = Driver({'design_worker_at_start': False})      # (one node at a time)
        try:
            d.tick(50, az=0.0, el=45.0)
            rates = []
            for k in range(150):
                c = 1.0 * math.sin(2.0 * math.pi * 1.7 * k * DT)
                m = PointingCorrection(source='rf_sensor', el_offset_mdeg=c)
                if feedback:
                    m.feedback_el_mdeg = c
                m.header.stamp = d._stamp()
                d.node._on_correction(m)
                d.tick(1, az=0.0, el=45.0)
                rates.append(d.out[-1][1])
        finally:
            d.close()
        swing[feedback] = max(rates[50:]) - min(rates[50:])
    assert swing[False] == pytest.approx(2 * 2.0 * math.pi * 1.7 * 0.001, rel=0.2)
    assert swing[True] < 0.1 * swing[False], swing


def test_a_change_that_fails_to_go_in_is_an_error_and_the_rest_goes_in(driver):
    """Review (helper-56): an apply that raised (a check validate missed: none is known, so
    it is forced here) returned before the batch's stow change, recorded the failed change as
    applied, and the next good apply cleared the ERROR. Now the rest goes in, the running
    controllers and their record stay, and the ERROR holds until the keys are set again."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver({})
    d.tick(5, az=0.0, el=45.0)
    n = d.node
    real_apply = n.bank.apply

    def failing(*a, **k):
        raise ValueError('forced')
    n.bank.apply = failing
    kp0 = n.bank._values['kp']
    assert all(r.successful for r in d.set(kp=0.5, stow_wind_speed_m_s=18.0))
    d.tick(1, az=0.0, el=45.0)
    assert n.stow.params.stow_speed_m_s == 18.0                 # the rest of the batch
    assert n.bank._values['kp'] == kp0 and n.apply_fault is not None
    out = []
    n.pub_diag.publish = out.append
    n._diagnostics()
    st = next(s for s in out[-1].status if s.name == 'position_controller')
    assert st.level == DiagnosticStatus.ERROR and 'kp not applied: forced' in st.message
    n.bank.apply = real_apply
    assert d.set(ki=0.05)[0].successful                         # another key: still ERROR
    d.tick(1, az=0.0, el=45.0)
    assert n.apply_fault is not None
    assert d.set(kp=0.55)[0].successful                         # set again: in, cleared
    d.tick(1, az=0.0, el=45.0)
    assert n.apply_fault is None and n.bank._values['kp'] == 0.55


def test_an_armed_stow_without_wind_data_is_a_warning(driver):
    """Audit (helper-57, low): with the stow armed and no anemometer publishing, the stow can
    never engage, and the diagnostics only showed wind_speed_m_s None. After wind_timeout_s
    without a first sample the node warns; a wind sample, or the stow disabled, clears it."""
    from diagnostic_msgs.msg import DiagnosticStatus
    d = driver({})
    n = d.node
    out = []
    n.pub_diag.publish = out.append

    def status():
        n._diagnostics()
        return next(s for s in out[-1].status if s.name == 'position_controller')
    d.tick(5, az=0.0, el=45.0)
    assert 'no wind data' not in status().message          # the first report starts the wait
    d.tick(int(5.5 / DT), az=0.0, el=45.0)                  # wind_timeout_s 5 s
    st = status()
    assert st.level == DiagnosticStatus.WARN and 'wind stow armed but no wind data' in st.message
    assert d.set(stow_enabled=False)[0].successful
    d.tick(1, az=0.0, el=45.0)
    assert 'no wind data' not in status().message          # disabled: nothing to warn of
    assert d.set(stow_enabled=True)[0].successful
    d.tick(1, az=0.0, el=45.0)
    assert 'no wind data' not in status().message          # armed again: the wait restarts
    d.tick(int(5.5 / DT), az=0.0, el=45.0)
    assert 'wind stow armed but no wind data' in status().message
    d.tick(1, az=0.0, el=45.0, wind=8.0)
    assert 'no wind data' not in status().message


def test_a_stow_elevation_outside_the_soft_limits_is_held_to_them(driver):
    """Review (helper-64): stow_el_deg outside the soft limits was refused as a parameter, so a
    params file that lowers el_max_deg alone failed to start and a batch depended on its order.
    The stow goes to the limit and /diagnostics warns."""
    d = driver({'el_max_deg': 85.0})                       # stow_el_deg 90 left as it is
    out = []
    d.node.pub_diag.publish = out.append
    d.tick(5, az=0.0, el=45.0, wind=5.0)
    d.node._diagnostics()
    st = next(s for s in out[-1].status if s.name == 'position_controller')
    assert 'a stow goes to 85 deg' in st.message, st.message
    d.tick(1, az=0.0, el=45.0, wind=25.0)
    assert d.node.mode == 'STOW'
    for _ in range(3000):
        d.tick(1, wind=25.0)
    assert d.el == pytest.approx(85.0, abs=0.01)


def test_an_integer_for_a_float_parameter_is_taken(driver):
    """Audit (helper-66, medium): `ros2 param set /position_controller kp 1` (an integer) was
    refused by rclpy's type check, and `-p command_timeout_s:=1` or `kp: 1` in a params file
    ended the node at start. An integer is the float it means; a list of integers for a float
    list too."""
    from rcl_interfaces.msg import ParameterType
    d = driver({'command_timeout_s': 1, 'kp': 1})            # integer overrides at start
    n = d.node
    assert n.params.values['command_timeout_s'] == 1.0
    assert n.get_parameter('kp').type_ == Parameter.Type.DOUBLE
    r = d.set(kp=0.5)
    assert r[0].successful
    r = n.set_parameters([Parameter('ki', Parameter.Type.INTEGER, 0)])
    assert r[0].successful, r[0].reason
    assert n.get_parameter('ki').value == 0.0 and isinstance(n.get_parameter('ki').value, float)
    r = n.set_parameters([Parameter('lqg_q_f', Parameter.Type.INTEGER_ARRAY, [5])])
    assert r[0].successful, r[0].reason
    assert n.get_parameter('lqg_q_f').value == [5.0]
    assert n.get_parameter('lqg_q_f').to_parameter_msg().value.type == \
        ParameterType.PARAMETER_DOUBLE_ARRAY


def test_a_wind_stow_ends_a_white_noise_test(driver):
    """Audit helper-80, L4: a wind stow during a white-noise test left it running; after the
    release it went on from the stow position, and its record was refused as "servo ticks
    missing". The stow ends it (DONE, saying why), and it holds where the stow released."""
    d = driver()
    d.tick(5, az=0.0, el=45.0)
    assert d.set(ident_mode='open_loop', ident_duration_s=60.0)[0].successful
    d.tick(200)
    assert d.node.ident.phase == 'RUNNING'
    d.tick(5, wind=25.0)
    assert d.node.mode == 'STOW' and d.node.ident.phase == 'DONE'
    assert 'wind stow' in d.node.ident.reason


def test_an_encoder_loss_ends_a_white_noise_test(driver):
    """Audit helper-135, M1: an encoder outage during a white-noise test was spliced into the
    record: the test went on after it (the servo ticks counted on, consecutive across a 3-s
    gap in which the drives braked on the watchdog's zero). The loss ends the test (DONE,
    saying why, on /diagnostics too), so the recording has a clean end; it holds after it."""
    d = driver()
    n = d.node
    diags, states = [], []
    n.pub_diag.publish = diags.append
    publish = n.pub_state.publish

    def state(m):
        states.append((m.mode, m.ticks))
        publish(m)
    n.pub_state.publish = state

    def status():
        n._diagnostics()
        st = next(s for s in diags[-1].status if s.name == 'position_controller')
        return st, {kv.key: kv.value for kv in st.values}
    d.tick(5, az=0.0, el=45.0)
    assert d.set(ident_mode='open_loop', ident_axis='el', ident_duration_s=60.0)[0].successful
    d.tick(400)
    assert n.mode == 'IDENT' and n.ident.phase == 'RUNNING'
    d.tick(150, encoder=False)                       # 3 s without an encoder sample
    assert n.mode == 'NO_ENCODER'
    assert n.ident.phase == 'DONE' and n.ident.reason == 'interrupted by an encoder loss'
    _, values = status()
    assert values['ident_phase'] == 'DONE'
    assert values['ident_reason'] == 'interrupted by an encoder loss'
    k0 = len(states)
    d.tick(300)                                      # the encoder back
    assert n.mode == 'IDENT_DONE' and n.ident.phase == 'DONE'
    assert all(mode == 'IDENT_DONE' for mode, _ in states[k0:]), set(states[k0:])
    st, values = status()
    assert 'interrupted by an encoder loss' in st.message
    # no IDENT tick after the outage: the test's record ends at the loss
    last_ident = max(i for i, (mode, _) in enumerate(states) if mode == 'IDENT')
    assert last_ident < k0
    # held after it (the open-loop offset no longer drives EL)
    assert abs(d.v_el) < 1e-4, d.v_el


def test_a_white_noise_test_outside_the_elevation_limits_is_refused(driver):
    """Audit helper-80, L1: ident_el_deg beyond el_max_deg was accepted; the reference was
    clamped to the limit and the test waited for its elevation for ever."""
    d = driver()
    assert d.set(el_max_deg=88.0)[0].successful
    assert d.set(ident_el_deg=89.0)[0].successful         # (no test: not checked yet)
    res = d.set(ident_mode='open_loop')
    assert not res[0].successful and 'soft limits' in res[0].reason, res[0].reason
    assert d.node.params.values['ident_mode'] == 'off'
    assert d.set(ident_el_deg=80.0)[0].successful
    assert d.set(ident_mode='open_loop')[0].successful
    res = d.set(el_max_deg=70.0)                 # a limit that would exclude the running test
    assert not res[0].successful and 'ident_el_deg' in res[0].reason


def test_ident_clip_warning():
    """Audit helper-80, M1: the test signal goes around the controller's limiter, and the
    default 0.01-deg/s noise stepped beyond what 0.4 deg/s2 allows in a 50-Hz tick: with the
    drives' limits on the test was clipped (40 % of the ticks), silently. The node says so
    when a test starts; the default amplitude (now 0.005) is inside."""
    from antenna_pointing.nodes.position_controller import ALL_PARAMS, ident_clip_warning
    v = {p.name: p.default for p in ALL_PARAMS}
    assert ident_clip_warning(v, 0.02) == ''
    w = ident_clip_warning(dict(v, ident_amplitude_deg_s=0.01), 0.02)
    assert 'clipped' in w and '0.0057' in w


def test_the_clip_warning_uses_the_plants_lower_acceleration_limit(driver):
    """Audit helper-135, L1: the acceleration-clip warning judged the test amplitude against
    this node's accel_limit_deg_s2 (0.4 deg/s2: 0.008 deg/s in a 50-Hz tick), not the plant's
    lower drive limit the node plans with (0.1 deg/s2: 0.002 deg/s): the default 0.005-deg/s
    test gave no warning while about half of its ticks were clipped by the drives. It is
    judged against the limits in use, also when they change during a test."""
    d = driver()
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.1}
    d.tick(5, az=0.0, el=45.0)
    assert d.node._limits_in_use()['accel_limit_deg_s2'] == 0.1
    assert d.set(ident_mode='open_loop', ident_axis='el', ident_duration_s=60.0)[0].successful
    d.tick(5)
    w = d.node.ident_warning
    assert 'clipped' in w and 'acceleration limit 0.1 deg/s2' in w, w
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.4}   # the drives back up
    d.tick(5)
    assert d.node.ident_warning == '', d.node.ident_warning
    d.enc_fields = {'rate_limit_deg_s': 0.8, 'accel_limit_deg_s2': 0.1}   # and down, mid-test
    d.tick(5)
    assert 'acceleration limit 0.1 deg/s2' in d.node.ident_warning


def test_ident_parameters_set_during_a_test_are_held_for_the_next_one(driver):
    """Audit helper-135, L2: ident_amplitude_deg_s, ident_axis, ... set during a test were
    accepted and read back as set while the running test kept its own values, silently. They
    were then refused unless ident_mode came with them: in a non-atomic request (ros2 param
    load, set_parameters: one callback per parameter, a dump's keys sorted, ident_amplitude
    before ident_mode) the restarted test mixed old and new values (review helper-143, F1).
    Now they are taken and held for the next test (the running one keeps its values; log and
    /diagnostics say so), and a (re)start builds the test from all of them, in any order,
    atomic or not."""
    d = driver()
    d.tick(5, az=0.0, el=45.0)
    assert all(r.successful for r in d.set(ident_mode='open_loop', ident_axis='el',
                                           ident_duration_s=2.0))
    d.tick(1)
    assert d.node.ident.phase == 'POSITIONING'
    assert d.set(ident_el_deg=30.0)[0].successful          # positioning: held too
    d.tick(1)
    assert d.node.ident.p.el_deg == 45.0 and d.node.get_parameter('ident_el_deg').value == 30.0
    st, kv = _diag(d)
    assert 'takes effect at the next test' in kv['ident_held'], kv
    assert 'ident_el_deg 30.0 (the running test keeps 45.0)' in kv['ident_held'], kv
    assert 'takes effect at the next test' in st.message, st.message
    assert d.set(ident_el_deg=45.0)[0].successful          # back to the running value
    d.tick(1)
    assert d.node.ident_held == '' and 'ident_held' not in _diag(d)[1]
    d.tick(120)
    assert d.node.ident.phase == 'RUNNING'
    held = {'ident_amplitude_deg_s': 0.003, 'ident_axis': 'az', 'ident_offset_deg_s': -0.006,
            'ident_duration_s': 1.5, 'ident_rate_hz': 25.0, 'ident_seed': 7}
    assert all(r.successful for r in d.set(**held))
    d.tick(1)
    p = d.node.ident.p
    assert (p.amplitude_deg_s, p.axis, p.seed) == (0.005, 'el', 0)      # the running one's
    for k in held:
        assert k in d.node.ident_held, (k, d.node.ident_held)
    # non-atomic, ident_* before ident_mode (a dump's order) and after it: all in the restart
    res = d.set(ident_amplitude_deg_s=0.004, ident_duration_s=1.0, ident_mode='open_loop',
                ident_offset_deg_s=0.006)
    assert all(r.successful for r in res), [r.reason for r in res]
    d.tick(1)
    p = d.node.ident.p
    assert d.node.ident.phase == 'POSITIONING'
    assert (p.amplitude_deg_s, p.duration_s, p.offset_deg_s) == (0.004, 1.0, 0.006)
    assert (p.axis, p.rate_hz, p.seed) == ('az', 25.0, 7)   # the ones held before: in it too
    assert d.node.ident_held == ''
    # non-atomic, ident_mode first
    res = d.set(ident_mode='open_loop', ident_amplitude_deg_s=0.002, ident_seed=3)
    assert all(r.successful for r in res), [r.reason for r in res]
    d.tick(1)
    p = d.node.ident.p
    assert (p.amplitude_deg_s, p.seed) == (0.002, 3) and d.node.ident_held == ''
    # atomic, ident_mode in the middle
    res = d.node.set_parameters_atomically([
        Parameter('ident_rate_hz', value=50.0), Parameter('ident_mode', value='closed_loop'),
        Parameter('ident_axis', value='el')])
    assert res.successful, res.reason
    d.tick(1)
    p = d.node.ident.p
    assert (p.mode, p.rate_hz, p.axis) == ('closed_loop', 50.0, 'el')
    assert d.node.ident_held == ''
    # ident_mode off with the next test's values before it (non-atomic): taken, not lost
    res = d.set(ident_axis='az', ident_seed=11, ident_mode='off')
    assert all(r.successful for r in res), [r.reason for r in res]
    d.tick(1)
    assert d.node.ident is None
    assert d.set(ident_mode='open_loop')[0].successful
    d.tick(1)
    assert (d.node.ident.p.axis, d.node.ident.p.seed) == ('az', 11)


def test_an_ident_change_accepted_while_a_test_is_built_is_named_as_held(driver, monkeypatch):
    """Review helper-143, F1: a change accepted by the parameter thread between the tick's
    taking a restart and building the test (``_ident_restart = False`` ..
    ``WhiteNoiseTest(...)``) was taken silently: read back as set, not in the test. The test is
    built from one copy of the values and anything set after it is named as held."""
    import antenna_pointing.nodes.position_controller as pc
    d = driver()
    d.tick(5, az=0.0, el=45.0)
    built = pc.WhiteNoiseTest

    def racing(*args, **kw):
        test = built(*args, **kw)
        assert d.set(ident_seed=9)[0].successful         # lands while the test is built
        return test
    monkeypatch.setattr(pc, 'WhiteNoiseTest', racing)
    assert d.set(ident_mode='open_loop', ident_duration_s=60.0)[0].successful
    d.tick(1)
    assert d.node.ident.p.seed == 0 and d.node.get_parameter('ident_seed').value == 9
    assert 'ident_seed 9 (the running test keeps 0)' in d.node.ident_held, d.node.ident_held


def test_a_test_asked_for_again_or_at_start_is_checked_against_the_limits(driver):
    """Review helper-84: a test asked for again after one ended was not taken as pending, so
    an elevation limit set right after it went in and the test positioned for ever; at start
    ident_el_deg was not checked at all."""
    d = driver()
    assert d.set(ident_duration_s=1.0)[0].successful
    assert d.set(ident_mode='open_loop')[0].successful
    d.tick(200)
    assert d.node.ident.phase == 'DONE'
    assert d.set(el_max_deg=40.0)[0].successful          # (none running: taken)
    assert d.set(el_max_deg=90.0)[0].successful
    assert d.set(ident_mode='open_loop')[0].successful   # asked for again
    res = d.set(el_max_deg=40.0)
    assert not res[0].successful and 'ident_el_deg' in res[0].reason


def test_a_limit_change_during_a_test_is_judged_on_its_own_elevation_not_a_held_one(driver):
    """Review helper-154, F1: with an ident_el_deg held for the next test, a soft-limit change
    during a test was judged on the held value, not on the running test's elevation: (1) a
    limit that left the running test out went in and it positioned for ever (audit helper-80
    L1 back); (2) a limit the running test is inside was refused, saying it could never reach
    its elevation. The limits are judged on the running test's elevation; a held value set
    against them is refused, naming itself as held; one a limit change leaves out is said on
    /diagnostics, and the next test is refused until it is set inside."""
    d = driver()
    d.tick(5, az=0.0, el=45.0)
    # (1) a test positioning to EL 30, ident_el_deg 60 held, then el_min_deg 40: refused
    assert all(r.successful for r in d.set(ident_mode='open_loop', ident_axis='az',
                                           ident_el_deg=30.0, ident_duration_s=2.0))
    d.tick(3)
    assert d.node.ident.phase == 'POSITIONING' and d.node.ident.p.el_deg == 30.0
    assert d.set(ident_el_deg=60.0)[0].successful
    res = d.set(el_min_deg=40.0)[0]
    assert not res.successful and "the running test's elevation" in res.reason, res.reason
    assert ' 30 not inside the elevation soft limits [40, 90]' in res.reason, res.reason
    assert d.node.get_parameter('el_min_deg').value != 40.0
    d.tick(1500)                                 # the running test reaches its elevation
    assert d.node.ident.phase in ('RUNNING', 'DONE') and abs(d.el - 30.0) < 0.05, d.el
    # a held value set against the limits: refused, named as held
    assert d.set(ident_mode='off')[0].successful
    d.tick(5)
    assert all(r.successful for r in d.set(ident_mode='open_loop', ident_el_deg=45.0,
                                           ident_duration_s=60.0))
    d.tick(3)
    assert d.node.ident.p.el_deg == 45.0 and d.node.ident.phase != 'DONE'
    assert d.set(el_max_deg=80.0)[0].successful          # (the running test is inside)
    res = d.set(ident_el_deg=85.0)[0]
    assert not res.successful and 'ident_el_deg (held for the next test) 85' in res.reason, \
        res.reason
    assert d.set(el_max_deg=90.0)[0].successful
    # (2) running at EL 45, ident_el_deg 30 held, then el_min_deg 35: taken (the running test
    # is inside), and the held 30 that it leaves out is said
    assert d.set(ident_el_deg=30.0)[0].successful
    res = d.set(el_min_deg=35.0)[0]
    assert res.successful, res.reason
    d.tick(1)
    kv = _diag(d)[1]
    assert 'ident_el_deg (held for the next test) 30 not inside' in kv['ident_held'], kv
    assert 'the next test could not reach it' in kv['ident_held'], kv
    d.tick(1500)                                 # the running test reaches its EL 45
    assert d.node.ident.phase == 'RUNNING' and abs(d.el - 45.0) < 0.05, d.el
    # ... and the next test with it is refused; set inside, it goes
    res = d.set(ident_mode='open_loop')[0]
    assert not res.successful and 'ident_el_deg 30 not inside' in res.reason, res.reason
    assert d.set(ident_el_deg=40.0)[0].successful
    d.tick(1)
    assert 'not inside' not in d.node.ident_held, d.node.ident_held
    assert d.set(ident_mode='open_loop')[0].successful
    d.tick(1)
    assert d.node.ident.p.el_deg == 40.0


def test_a_test_in_the_start_parameters_is_checked_against_the_limits():
    """Review helper-84: at start ident_el_deg was not checked against the elevation limits
    (a test at el_max_deg 88 positioned for ever)."""
    import rclpy
    from antenna_pointing.nodes.common import StartupError
    try:
        with pytest.raises(StartupError, match='ident_el_deg'):
            Driver({'design_worker_at_start': False, 'ident_mode': 'open_loop',
                    'ident_el_deg': 88.0, 'el_max_deg': 88.0})
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize('step_s', [0.8, 1.0, 2.0])
def test_a_system_clock_step_back_drops_no_encoder_sample(driver, step_s):
    """Audit (helper-126, F2): after a step back of the system clock by less than a second (a
    leap second: 1 s) every /encoder sample was "not newer than the last answered" and
    dropped for the length of the step: no velocity command for 50 ticks, no NO_ENCODER,
    /diagnostics OK. The plant's tick tells the new samples from a replay: every one is
    answered. Repeats (the same tick and readings) and older ticks stamped back are dropped."""
    d = driver()
    d.ticks = 0
    d.tick(50, az=1.0, el=45.0)
    n0 = len(d.out)
    d.wall_offset_ns -= int(step_s * 1e9)        # the system clock steps back
    d.tick(60, az=1.0, el=45.0)
    assert len(d.out) == n0 + 60, (len(d.out) - n0, d.node.guard.dropped)
    assert not d.node.guard.dropped.get('/encoder') and d.node.mode == 'TRACK'
    assert d.node.encoder_losses == 0
    # a replay is still one: a sample again at another stamp (the same tick and readings),
    # an older tick stamped back
    def sample(tick, back_ns=0):
        m = EncoderState(tick=tick, az_deg=d.az, el_deg=d.el)
        t = d.t_ns + d.wall_offset_ns - back_ns
        m.header.stamp = TimeMsg(sec=t // 10**9, nanosec=t % 10**9)
        d.node._on_encoder(m)
    sample(d.ticks)
    assert len(d.out) == n0 + 61
    d.t_ns += 10_000_000
    sample(d.ticks)
    sample(d.ticks - 5, back_ns=int(5 * DT * 1e9))
    assert len(d.out) == n0 + 61 and d.node.guard.dropped.get('/encoder') == 2


def test_a_remote_plant_whose_clock_did_not_step_is_not_dropped(driver):
    """Audit (helper-126, F2): with the plant on another machine whose clock did not step,
    a step back of this node's clock by 2 s put every sample 2 s ahead of it: each was dropped
    as stamped beyond encoder_timeout_s ahead, the controller blind until the clocks agreed.
    Once a stream is answered a sample is dropped as ahead only if it is ahead of the stream
    too (a stray one, as in test_an_encoder_sample_stamped_ahead_of_the_clock_is_dropped)."""
    d = driver()
    d.ticks = 0
    d.tick(50, az=1.0, el=45.0)
    n0 = len(d.out)
    d.wall_offset_ns -= 2_000_000_000          # this machine's clock steps back 2 s ...
    d.tick(30, az=1.0, el=45.0, ahead_s=2.0)   # ... the plant's does not
    assert len(d.out) == n0 + 30 and not d.node.guard.dropped.get('/encoder'), \
        d.node.guard.dropped
    d.tick(1, az=1.0, el=45.0, ahead_s=2.5)    # a stray sample 0.5 s ahead of the stream
    assert len(d.out) == n0 + 30 and d.node.guard.dropped.get('/encoder') == 1


RAMP_DEG_S = 0.2


def _ramp(d, t: list, n: int, ahead_s: float = 0.0, late_s: float = 0.0) -> None:
    """n ticks of a RAMP_DEG_S azimuth ramp from 10 deg: the command of late_s ago stamped
    with its time, then the encoder sample (stamped ahead_s ahead: a plant on another clock);
    t[0] the ramp's time."""
    for _ in range(n):
        tc = t[0] - late_s
        m = PointingCommand(mode='TRACK', az_deg=10.0 + RAMP_DEG_S * tc, el_deg=45.0,
                            az_rate_deg_s=RAMP_DEG_S)
        ns = d.t_ns + d.wall_offset_ns - int(round(late_s * 1e9))
        m.header.stamp = TimeMsg(sec=ns // 10**9, nanosec=ns % 10**9)
        d.node._on_command(m)
        d.tick(1, ahead_s=ahead_s)
        t[0] += DT


def _ramp_error_mdeg(d, t: list) -> float:
    return 1e3 * (d.az - (10.0 + RAMP_DEG_S * t[0]))


def test_commands_delivered_late_with_the_clocks_together_are_led_by_their_stamps(driver):
    """Review helper-130: taking the arrival times whenever they disagreed with the stamps by
    0.125 s mistook commands delivered 0.2 s late (the clocks together) for a clock step: led
    0.2 s short, 40 mdeg behind a 0.2 deg/s target. A late command is brought forward by its
    stamp: the error stays at its baseline."""
    d = driver(az0=10.0)
    d.ticks = 0
    t = [0.0]
    _ramp(d, t, 500)
    e0 = _ramp_error_mdeg(d, t)
    for _ in range(10):                           # the link slows down: 0.2 s with nothing,
        d.tick(1)
        t[0] += DT
    _ramp(d, t, 500, late_s=0.2)                  # then every command 0.2 s late
    e1 = _ramp_error_mdeg(d, t)
    assert abs(e1 - e0) < 1.0, (e0, e1)


def test_an_old_runs_late_sample_after_a_plant_restart_is_dropped(driver):
    """Review helper-129: a later tick was new whatever its stamp: the old run's tick 503,
    arriving after the restarted plant's tick 1, was answered (one more integrator and CPP
    step on a stale position). A tick later by more than the time since the last sample
    allows is judged by its stamp."""
    d = driver()
    d.ticks = 500
    d.tick(4, az=1.0, el=45.0)                 # the old run: ticks 500-503
    old = EncoderState(tick=503, az_deg=d.az, el_deg=d.el)
    old.header.stamp = d._stamp()
    d.ticks = 0
    d.tick(2, az=1.0, el=45.0)                 # the restarted plant: ticks 0, 1
    n0 = len(d.out)
    old.header.stamp = TimeMsg(sec=(d.t_ns + d.wall_offset_ns - 60_000_000) // 10**9,
                               nanosec=(d.t_ns + d.wall_offset_ns - 60_000_000) % 10**9)
    d.node._on_encoder(old)                    # late, 60 ms older than the newest
    assert len(d.out) == n0 and d.node.guard.dropped.get('/encoder') == 1


def test_a_system_clock_step_back_does_not_keep_a_stopped_command_fresh(driver):
    """Audit (helper-126, F3): the ages were measured on the system clock: after a step back
    of 3 s a command stream that stopped at the step stayed "fresh" for 3.5 s, the controller
    in TRACK on the frozen command with its rate fed forward (58 mdeg past it) instead of
    HOLD; a lost encoder was not seen either (its age negative). On the steady clock the
    command goes stale after command_timeout_s and the loss is seen within 2 ticks."""
    d = driver()
    d.tick(100, az=1.0, el=45.0)
    assert d.node.mode == 'TRACK'
    d.wall_offset_ns -= 3_000_000_000          # the clock steps back; the commands stop
    d.tick(int(0.7 / DT))                      # command_timeout_s 0.5
    assert d.node.mode == 'HOLD', d.node.mode
    d.tick(2, encoder=False)                   # the encoder stops: zero rate and ERROR
    assert d.node.mode == 'NO_ENCODER' and d.node.encoder_losses == 1


def test_a_correction_timeout_under_two_servo_periods_is_refused(driver):
    """Audit helper-133, F2: correction_timeout_s 0.01 at 50 Hz was accepted, and every
    tlc_lookup and rf_sensor correction (they come at the servo rate, the freshest one a
    period old at the tick) expired at every tick: the TLC table was never applied, silently.
    Refused with the reason below two servo periods, the old value kept."""
    d = driver()
    for bad in (0.01, 0.039):
        res = d.set(correction_timeout_s=bad)
        assert not res[0].successful and 'two servo periods' in res[0].reason, res[0].reason
        assert '0.04 s at 50 Hz' in res[0].reason, res[0].reason
    assert d.node.params.values['correction_timeout_s'] == 2.0
    assert d.set(correction_timeout_s=0.04)[0].successful


@pytest.mark.parametrize('param, default', [('command_timeout_s', 0.5),
                                            ('wind_timeout_s', 5.0)])
def test_a_command_or_wind_timeout_under_two_servo_periods_is_refused(driver, param, default):
    """Audit helper-174, F2: command_timeout_s 0.01 at 50 Hz was accepted and, with the
    commands (trajectory_predict's own 50-Hz timer) 15 ms before each encoder sample, the
    controller sat in HOLD for good; wind_timeout_s the same for /wind_disturbance. Refused
    with the reason below two servo periods, the old value kept; two periods are taken."""
    d = driver()
    for bad in (0.02, 0.039):
        res = d.set(**{param: bad})
        assert not res[0].successful, (param, bad)
        assert 'two servo periods' in res[0].reason and param in res[0].reason, res[0].reason
        assert '0.04 s at 50 Hz' in res[0].reason, res[0].reason
    assert d.node.params.values[param] == default
    assert d.set(**{param: 0.04})[0].successful
    assert d.node.params.values[param] == 0.04


def test_a_correction_timeout_under_two_servo_periods_of_the_start_rate_is_refused():
    """Audit helper-133, F2: the servo rate given at start is checked against the timeout."""
    import rclpy
    from antenna_pointing.nodes.common import StartupError
    try:
        # 0.1 s is five periods at 50 Hz, half of one at 10 Hz
        with pytest.raises(StartupError, match='two servo periods'):
            Driver({'design_worker_at_start': False, 'servo_rate_hz': 10.0,
                    'encoder_timeout_s': 0.2, 'correction_timeout_s': 0.1})
    finally:
        rclpy.try_shutdown()


def test_velocity_commands_and_servo_states_are_in_the_antenna_frame(driver):
    """Review helper-190, 9: /velocity_command and /servo_state had an empty frame_id, while
    /encoder, /pointing_command and the rest say 'antenna'; the zero-rate command of an
    encoder loss too."""
    d = driver({})
    n = d.node
    cmds, states = [], []
    pub_cmd, pub_state = n.pub_cmd.publish, n.pub_state.publish
    n.pub_cmd.publish = lambda m: (cmds.append(m), pub_cmd(m))
    n.pub_state.publish = lambda m: (states.append(m), pub_state(m))
    d.tick(5, az=0.0, el=45.0)
    assert cmds and states
    d.tick(3, encoder=False)                    # the encoder lost: zero rate
    assert n.mode == 'NO_ENCODER'
    assert {m.header.frame_id for m in cmds} == {'antenna'}, [m.header.frame_id for m in cmds]
    assert {m.header.frame_id for m in states} == {'antenna'}
