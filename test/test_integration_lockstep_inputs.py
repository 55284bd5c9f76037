"""position_controller's lock-step inputs, in process: the real PositionControllerNode (its
input callbacks called directly by the test, its publisher captured), lock-step on, awaiting
the trajectory's commands and rf_sensor's corrections. Audit helper-71: an awaited input
refused for its content froze the loop for good; an old command from a second publisher was
used for the tick; a command stamped ticks ahead let ticks run without their own; one stale
/encoder sample restarted the controller."""
from __future__ import annotations

import pytest
from antenna_interfaces.msg import (EncoderState, PointingCommand, PointingCorrection,
                                    WindDisturbance)
from builtin_interfaces.msg import Time
from std_msgs.msg import Header
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration

EPOCH_NS = 1_767_225_600 * 10**9
T_NS = 20_000_000                                   # 50 Hz


def _stamp(k: int) -> Time:
    ns = EPOCH_NS + k * T_NS
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


class Loop:
    """The controller and what the test sends it, tick by tick."""

    def __init__(self, closing, wait_for='pointing_command,rf_sensor', **params):
        from antenna_pointing.nodes.position_controller import PositionControllerNode
        d = InProcessNode(PositionControllerNode, 'position_controller', {
            'lockstep': True, 'design_worker_at_start': False,
            'lockstep_wait_for': wait_for, **params})
        closing(d)
        self.node = n = d.node
        self.answered, self.r_az = [], []
        n.pub_cmd.publish = lambda m: self.answered.append(
            (m.encoder_stamp.sec * 10**9 + m.encoder_stamp.nanosec - EPOCH_NS) // T_NS)
        step = n.bank.step
        n.bank.step = lambda r_az, *a: (self.r_az.append(round(r_az, 6)), step(r_az, *a))[1]

    def enc(self, k, tick=None):
        self.node._on_encoder(EncoderState(header=Header(stamp=_stamp(k)), az_deg=10.0,
                                           el_deg=45.0, tick=k if tick is None else tick))

    def cmd(self, k, az=None):
        az = 10.0 + 0.1 * k * T_NS * 1e-9 if az is None else az
        self.node._on_command(PointingCommand(header=Header(stamp=_stamp(k)), az_deg=az,
                                              el_deg=45.0, az_rate_deg_s=0.1, mode='TRACK'))

    def corr(self, k, el=1.0):
        self.node._on_correction(PointingCorrection(header=Header(stamp=_stamp(k)),
                                                    source='rf_sensor', el_offset_mdeg=el))

    def wind(self, k, speed_m_s):
        self.node._on_wind(WindDisturbance(header=Header(stamp=_stamp(k)),
                                           mean_speed_m_s=float(speed_m_s)))

    def dropped(self, topic):
        return self.node.guard.dropped.get(topic, 0)


def test_a_refused_correction_answers_its_tick(closing):
    loop = Loop(closing)
    for k in range(3):
        loop.enc(k), loop.cmd(k), loop.corr(k, el=50.0)
    assert loop.answered == [0, 1, 2]
    res = loop.node.set_parameters([Parameter('max_correction_mdeg', value=20.0)])
    assert res[0].successful
    loop.enc(3), loop.cmd(3), loop.corr(3, el=50.0)          # now beyond max_correction_mdeg
    assert loop.answered == [0, 1, 2, 3], loop.node.gate.waiting_for()
    assert loop.dropped('/pointing_correction') == 1
    loop.enc(4), loop.cmd(4), loop.corr(4, el=5.0)           # a correction it takes again
    assert loop.answered[-1] == 4


def test_an_older_command_is_not_used_for_the_tick(closing):
    loop = Loop(closing)
    for k in range(3):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.enc(3), loop.cmd(3), loop.cmd(0, az=12.0), loop.corr(3)   # a second, older writer
    assert loop.answered == [0, 1, 2, 3]
    assert loop.r_az[-1] == round(10.0 + 0.1 * 3 * T_NS * 1e-9, 6)
    assert loop.dropped('/pointing_command') == 1


def test_a_command_stamped_ticks_ahead_is_dropped(closing):
    loop = Loop(closing)
    for k in range(2):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.cmd(6)                                              # five ticks ahead of tick 1
    assert loop.dropped('/pointing_command') == 1
    loop.enc(2), loop.corr(2)
    assert loop.answered == [0, 1]                           # tick 2 waits for its own command
    loop.cmd(2)
    assert loop.answered == [0, 1, 2]


def test_a_stale_encoder_sample_is_dropped_not_a_restart(closing):
    loop = Loop(closing)
    for k in range(6):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.enc(1)                                              # a duplicated tick-1 sample
    assert loop.node.gate.restarts == 0 and loop.node.initialized
    assert loop.dropped('/encoder') == 1 and loop.node.gate.stale_samples == 1
    loop.cmd(6), loop.corr(6), loop.enc(6)
    assert loop.answered == [0, 1, 2, 3, 4, 5, 6]
    # a restarted plant begins again at tick 0, earlier: that is a restart
    loop.cmd(0), loop.corr(0), loop.enc(0, tick=0)
    assert loop.node.gate.restarts == 1


def test_corrections_that_are_not_awaited_are_reported(closing):
    """Audit (helper-71, high): corrections from a source the controller does not await are
    summed at whichever tick they arrive (another machine, other commands), silently. The
    controller now says so on /diagnostics (WARN, naming the source)."""
    loop = Loop(closing)
    published = []
    loop.node.pub_diag.publish = published.append
    for k in range(3):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.node._diagnostics()
    assert 'not awaited' not in published[-1].status[0].message
    loop.node._on_correction(PointingCorrection(header=Header(stamp=_stamp(3)),
                                                source='tlc_lookup', el_offset_mdeg=0.5))
    loop.node._diagnostics()
    st = published[-1].status[0]
    assert st.level >= b'\x01' and 'tlc_lookup' in st.message and 'not awaited' in st.message


def test_an_awaited_wind_stows_at_its_own_tick(closing):
    """Audit (helper-97, low): the controller could not await /wind_disturbance, so a wind
    sample was used at the tick it happened to arrive before or after (stow times a tick
    apart between identical runs), and one stamped ticks ahead was taken (a release 4.9 s early
    in sim time). Awaited, a tick waits for its wind; one stamped ahead is dropped."""
    loop = Loop(closing, 'pointing_command,wind_disturbance', stow_wind_speed_m_s=10.0,
                stow_release_wind_speed_m_s=7.0)
    for k in range(3):
        loop.enc(k), loop.cmd(k), loop.wind(k, 5.0)
    assert loop.answered == [0, 1, 2]
    loop.enc(3), loop.cmd(3)
    assert loop.answered == [0, 1, 2], 'tick 3 waits for its wind'
    loop.wind(3, 12.0)
    assert loop.answered[-1] == 3 and loop.node.mode == 'STOW'
    loop.wind(9, 5.0)                                         # six ticks ahead of tick 3
    assert loop.dropped('/wind_disturbance') == 1 and loop.node.stow.state == 'STOW'
    loop.wind(2, 5.0)                                         # older than the one held
    assert loop.dropped('/wind_disturbance') == 2
    published = []
    loop.node.pub_diag.publish = published.append
    loop.node._diagnostics()
    assert 'wind_disturbance is not awaited' not in published[-1].status[0].message


def test_wind_that_is_not_awaited_is_reported(closing):
    """Wind samples coming in lock-step without wind_disturbance in lockstep_wait_for: the
    stow is not deterministic, and /diagnostics says so."""
    loop = Loop(closing, 'pointing_command')
    published = []
    loop.node.pub_diag.publish = published.append
    for k in range(3):
        loop.enc(k), loop.cmd(k)
    loop.node._diagnostics()
    assert 'wind_disturbance is not awaited' not in published[-1].status[0].message
    loop.wind(3, 5.0)
    loop.node._diagnostics()
    st = published[-1].status[0]
    assert st.level >= b'\x01' and 'wind_disturbance is not awaited' in st.message
    # the stow off, the wind does nothing to the controller: no warning (review helper-100)
    assert loop.node.set_parameters([Parameter('stow_enabled', value=False)])[0].successful
    loop.enc(4), loop.cmd(4)                                    # (applied at the tick)
    loop.node._diagnostics()
    assert 'wind_disturbance is not awaited' not in published[-1].status[0].message


def test_a_restarted_run_starts_unstowed(closing):
    """Review helper-100: a plant restarted while the old run was stowed kept the new,
    calm run stowed for the whole release hold."""
    loop = Loop(closing, 'pointing_command,wind_disturbance', stow_wind_speed_m_s=10.0,
                stow_release_wind_speed_m_s=7.0, stow_release_hold_s=600.0)
    for k in range(3):
        loop.enc(k), loop.cmd(k), loop.wind(k, 12.0)
    assert loop.node.mode == 'STOW' and loop.node.stow.engagements == 1
    loop.cmd(0), loop.wind(0, 5.0), loop.enc(0, tick=0)         # the plant started over
    assert loop.node.gate.restarts == 1
    for k in range(1, 4):
        loop.enc(k), loop.cmd(k), loop.wind(k, 5.0)
    assert loop.node.stow.state == 'NORMAL' and loop.node.mode != 'STOW'
    assert loop.node.stow.engagements == 1                     # (counted on)


def test_an_input_before_the_first_encoder_tick_is_not_ahead(closing):
    """Review helper-100: an input that came before the controller's first /encoder sample
    was dropped as '8.8e10 ticks ahead', and tick 0 waited for the plant's re-send."""
    loop = Loop(closing, 'pointing_command,wind_disturbance')
    loop.wind(0, 5.0), loop.cmd(0)
    assert loop.dropped('/wind_disturbance') == 0 and loop.dropped('/pointing_command') == 0
    loop.enc(0)
    assert loop.answered == [0]


def test_a_plant_without_lockstep_under_a_lockstep_controller_is_reported(closing):
    """Audit (helper-71, medium): a plant started without lockstep:=true (no /clock) under
    lock-step nodes ran them, nondeterministically, with only clock_publishers=0 reported at
    level OK. After 100 ticks without a /clock publisher the nodes WARN."""
    from antenna_pointing.nodes.common import LOCKSTEP_NO_CLOCK_TICKS
    loop = Loop(closing)
    published = []
    loop.node.pub_diag.publish = published.append
    loop.node.servo_node.count_publishers = lambda topic: 0
    loop.node.count_publishers = lambda topic: 0
    for k in range(LOCKSTEP_NO_CLOCK_TICKS + 2):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.node._diagnostics()
    st = published[-1].status[0]
    assert st.level >= b'\x01' and 'no /clock publisher' in st.message, st.message


def test_a_plant_started_again_at_a_later_epoch_is_a_restart(closing):
    """Lock-step audit L2: a plant started again with a later epoch sent its tick 0 stamped
    after the last tick done, and the controller answered it as the next tick, on the old
    run's state (its integrator, its command). Its tick 0 starts the controller over now, at
    the encoder, and waits for the new run's own inputs."""
    loop = Loop(closing)
    for k in range(4):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.enc(100, tick=0)
    assert loop.node.gate.restarts == 1 and loop.answered == [0, 1, 2, 3]
    assert not loop.node.initialized
    loop.cmd(100), loop.corr(100)
    assert loop.answered[-1] == 100 and loop.node.initialized


@pytest.mark.parametrize('start', [100, 0])
def test_a_restarted_runs_inputs_that_come_before_its_tick_0_count(closing, start):
    """Review helper-79, L1: the new run's command and correction reaching the controller
    before the /encoder tick 0 that shows the restart were dropped for their stamps (ahead
    of the old run's ticks at a later epoch, older than the ones held at the same epoch), and
    the loop stalled until the plant's re-send. They are taken at the restart now."""
    loop = Loop(closing)
    for k in range(4):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.cmd(start), loop.corr(start)          # the new run's answers, before its tick 0
    loop.enc(start, tick=0)
    assert loop.node.gate.restarts == 1 and loop.answered[-1] == start, loop.answered


def test_a_restart_forgets_the_old_runs_command(closing):
    """Review helper-79, L2: at a later-epoch restart the controller kept the old run's command
    (it forgot only inputs stamped after the new time); when the new run's first command was
    refused for its content, tick 0 ran on the old run's. It holds at the encoder now."""
    loop = Loop(closing)
    for k in range(4):
        loop.enc(k), loop.cmd(k, az=12.0), loop.corr(k)
    loop.enc(25, tick=0)
    assert loop.node.cmd is None and loop.node.corrections == {}
    loop.cmd(25, az=float('nan'))              # refused for its content: its tick runs
    loop.corr(25)
    assert loop.answered[-1] == 25
    assert loop.r_az[-1] != 12.0, loop.r_az[-3:]


def test_an_old_runs_late_input_is_not_taken_at_a_restart(closing):
    """Review helper-83: the inputs dropped for their stamps were kept until a restart, so an
    old run's late duplicate of its tick-0 command, dropped during the run, answered the new
    tick 0 at a same-epoch restart (r_az 12.0 for the new run's 10.0). Only those dropped
    since the last tick worked are taken now."""
    loop = Loop(closing)
    for k in range(2):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.cmd(0, az=12.0)                       # the old run's late duplicate: dropped, older
    for k in range(2, 6):
        loop.enc(k), loop.cmd(k), loop.corr(k)
    loop.enc(0, tick=0)                        # the plant starts over at the same epoch
    loop.corr(0)
    assert loop.answered[-1] == 5              # tick 0 waits for the new run's command
    loop.cmd(0, az=10.0)
    assert loop.answered[-1] == 0 and loop.r_az[-1] == 10.0, loop.r_az[-3:]
