"""velocity_loop_plant's node logic, in process: the real VelocityLoopPlantNode (its parameter
and command callbacks, its servo tick called directly by the test, its timer not spun), on a
ROS domain of its own. Asserted: the command watchdog runs on the steady clock."""
from __future__ import annotations

import time

import pytest
from antenna_interfaces.msg import VelocityCommand
from rclpy.parameter import Parameter
from rclpy.time import Time

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration


def _stamp(ns: int):
    from builtin_interfaces.msg import Time as TimeMsg
    return TimeMsg(sec=ns // 10**9, nanosec=ns % 10**9)


def _lockstep_plant_awaiting_wind(closing):
    """An in-process lock-step plant that awaits the velocity command and the wind."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'lockstep': True, 'lockstep_wait_for': 'velocity_command,wind_disturbance'})
    closing(d)
    return d.node


def _fake_clocks(n, monkeypatch) -> tuple[list, list]:
    """The node's clock (system time, ns: ``wall[0]``) and time.monotonic (``steady[0]``, s),
    both set by the test."""
    wall = [1_000_000_000_000]

    class Clock:
        def now(self):
            return Time(nanoseconds=wall[0])
    n.get_clock = lambda: Clock()
    steady = [100.0]
    monkeypatch.setattr(time, 'monotonic', lambda: steady[0])
    return wall, steady


def test_a_system_clock_step_back_does_not_release_the_brake(closing, monkeypatch):
    """Audit (helper-66, high): the missing-command brake was timed on the system clock; a
    step back of the clock while braking released the brake for as long as the step, and the
    plant drove on the last command (0.5 deg/s) with nothing arriving."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', {})
    closing(d)
    n = d.node
    wall, steady = _fake_clocks(n, monkeypatch)  # the node clock (system time, ns), steady

    def tick(n_ticks):
        for _ in range(n_ticks):
            n._tick()
            wall[0] += 20_000_000
            steady[0] += 0.02
    tick(5)
    n._on_command(VelocityCommand(az_rate_deg_s=0.5, el_rate_deg_s=0.0))
    tick(1)
    assert not n.braking
    tick(int(1.0 / 0.02))                        # no command for 1 s: brakes
    assert n.braking
    tick(int(1.0 / 0.02))                        # braked to rest
    az0 = n.last_sample.az_deg
    wall[0] -= 60 * 10**9                        # the system clock steps back 60 s
    tick(int(2.0 / 0.02))
    assert n.braking                             # still braking on the steady clock
    assert abs(n.last_sample.az_deg - az0) < 0.05, (az0, n.last_sample.az_deg)   # 0.5 deg/s: 1 deg


def test_lockstep_drops_wind_stamped_ahead_of_the_tick(closing):
    """Audit (helper-66, medium): in lock-step a wind sample stamped 0.9 s ahead satisfied the
    wait for wind up to its stamp: 40 ticks ran on commands alone, with that future wind, and
    nothing was counted."""
    from antenna_interfaces.msg import WindDisturbance
    n = _lockstep_plant_awaiting_wind(closing)
    ts = _stamp

    def cmd():
        m = VelocityCommand(az_rate_deg_s=0.1)
        m.encoder_stamp = ts(n.sim_ns)
        n._on_command(m)

    def wind(ns, tq=1000.0):
        m = WindDisturbance(az_torque_nm=tq)
        m.header.stamp = ts(ns)
        n._on_wind(m)
    t0 = n.tick
    for _ in range(5):
        wind(n.sim_ns)
        cmd()
    assert n.tick - t0 == 5
    wind(n.sim_ns + 900_000_000, tq=5e7)             # 45 ticks ahead
    t1 = n.tick
    for _ in range(40):
        cmd()                                        # no wind for these ticks
    assert n.tick == t1 and n.guard.dropped.get('/wind_disturbance') == 1
    assert n.wind['az_torque_nm'] == 1000.0


def test_lockstep_an_earlier_ticks_wind_sent_again_does_not_replace_the_ticks(closing):
    """Lock-step audit: the wind node re-publishes its last sample when the plant re-sends a
    tick; arriving after the next tick's wind, that earlier sample replaced it, and the tick
    stepped on the older gust. It is dropped and counted now."""
    from antenna_interfaces.msg import WindDisturbance
    n = _lockstep_plant_awaiting_wind(closing)

    def wind(ns, tq):
        m = WindDisturbance(az_torque_nm=tq)
        m.header.stamp = _stamp(ns)
        n._on_wind(m)

    def cmd():
        m = VelocityCommand(az_rate_deg_s=0.1)
        m.encoder_stamp = _stamp(n.sim_ns)
        n._on_command(m)
    wind(n.sim_ns, 1000.0)
    cmd()
    wind(n.sim_ns, 2000.0)                           # the next tick's wind
    wind(n.sim_ns - 20_000_000, 1000.0)              # the last tick's, sent again
    assert n.wind['az_torque_nm'] == 2000.0
    assert n.guard.dropped.get('/wind_disturbance') == 1
    wind(n.sim_ns, 2000.0)                           # this tick's again: the same wind, taken
    assert n.guard.dropped.get('/wind_disturbance') == 1


def test_lockstep_commands_to_another_tick_and_second_answers_are_counted(closing):
    """Audit (helper-71, M2): in lock-step a command answering another tick, and a second
    answer to the current one (a second commander, or a repeat while the tick waits for its
    wind), were dropped with nothing on /diagnostics. They are counted apart; the tick's first
    answer is the one used."""
    from antenna_interfaces.msg import WindDisturbance
    n = _lockstep_plant_awaiting_wind(closing)
    ts = _stamp

    def cmd(ns, rate):
        m = VelocityCommand(az_rate_deg_s=rate)
        m.encoder_stamp = ts(ns)
        n._on_command(m)

    def wind():
        m = WindDisturbance()
        m.header.stamp = ts(n.sim_ns)
        n._on_wind(m)
    t0, now = n.tick, n.sim_ns
    cmd(now - 20_000_000, 0.3)                  # the tick before: not this tick's answer
    assert n.lock_wrong_tick_commands == 1 and not n.answered
    cmd(now, 0.1)                               # the answer; the tick waits for its wind
    cmd(now, 0.5)                               # a second answer to it
    assert n.tick == t0 and n.lock_repeat_answers == 1 and n.cmd_az == 0.1
    wind()
    assert n.tick == t0 + 1
    cmd(now, 0.2)                               # an answer to the tick just run
    assert n.lock_wrong_tick_commands == 2 and n.lock_repeat_answers == 1
    vals = {}
    n.pub_diag.publish = lambda a: vals.update({kv.key: kv.value for st in a.status
                                                for kv in st.values})
    n._diagnostics()
    assert vals['lockstep_wrong_tick_commands'] == '2' and vals['lockstep_repeat_answers'] == '1'


def test_a_command_before_the_first_encoder_sample_and_manual_commands(closing):
    """Audit (helper-66, low): a stamped command before the plant published any encoder sample
    skipped the age check (a replayed stream released the brake, latency_max_ms 3 600 000);
    manual commands (encoder_stamp 0) counted and logged every tick as missed."""
    from builtin_interfaces.msg import Time as TimeMsg
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', {})
    closing(d)
    n = d.node
    m = VelocityCommand(az_rate_deg_s=0.5)
    m.encoder_stamp = TimeMsg(sec=1_700_000_000)
    n._on_command(m)
    assert n.guard.dropped.get('/velocity_command') == 1 and n.last_cmd_mono is None
    for _ in range(20):
        n._on_command(VelocityCommand(az_rate_deg_s=0.1))     # manual: encoder_stamp 0
        n._tick()
    assert not n.braking and n.missed_ticks == 0


@pytest.mark.parametrize('wait_for, warned', [('velocity_command', True),
                                              ('velocity_command,wind_disturbance', False)])
def test_lockstep_wind_that_is_not_awaited_is_reported(closing, wait_for, warned):
    """Audit (helper-71, high): with the default lockstep_wait_for (velocity_command) a wind
    node's samples were used from this tick or the last one by arrival order, silently; an
    out-of-range wind sample that is awaited answers its tick (it froze the loop before)."""
    from builtin_interfaces.msg import Time as TimeMsg
    from antenna_interfaces.msg import WindDisturbance
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'lockstep': True, 'lockstep_wait_for': wait_for})
    closing(d)
    n = d.node
    published = []
    n.pub_diag.publish = published.append

    def ts(ns):
        return TimeMsg(sec=ns // 10**9, nanosec=ns % 10**9)

    def wind(tq):
        m = WindDisturbance(az_torque_nm=tq)
        m.header.stamp = ts(n.sim_ns)
        n._on_wind(m)

    def cmd():
        m = VelocityCommand(az_rate_deg_s=0.0)
        m.encoder_stamp = ts(n.sim_ns)
        n._on_command(m)
    n.lock_started = True
    t0 = n.tick
    for _ in range(3):
        wind(1000.0)
        cmd()
    wind(1e12)                                   # out of range: dropped, still this tick's
    cmd()
    assert n.tick == t0 + 4, (n.tick, t0, n._lockstep_waiting())
    n._diagnostics()
    message = published[-1].status[0].message
    assert ('not awaited' in message) == warned, message


def test_lockstep_a_re_sent_tick_is_the_tick_sent(closing):
    """Review helper-79, M2: a re-sent tick was built anew, and with the track model on, an
    encoder_resolution_deg change while tick 0 waited made the re-send differ: every
    lock-step node took it for a restarted plant. The re-send is the tick's message again."""
    from rclpy.parameter import Parameter
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'lockstep': True, 'track_enabled': True})
    closing(d)
    n, sent = d.node, []
    n.pub_enc.publish = sent.append
    if not n.lock_started:
        n._begin_lockstep()
    n._publish_tick(n.last_sample, resend=True)         # what _lockstep_resend does
    res = n.set_parameters([Parameter('encoder_resolution_deg', value=0.001)])
    assert res[0].successful, res[0].reason
    n._publish_tick(n.last_sample, resend=True)
    assert len(sent) == 2 and sent[1] == sent[0] and sent[0].tick == 0


def _plant_with_diagnostics(closing, params):
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', params)
    closing(d)
    n = d.node
    sent = []
    n.pub_diag.publish = sent.append

    def status():
        n._diagnostics()
        st = [s for s in sent[-1].status if 'velocity_loop_plant' in s.name][0]
        return st, {kv.key: kv.value for kv in st.values}
    return n, status


def test_the_rigid_model_leaves_out_the_wind_torques_and_says_so(closing):
    """The wind node's torques are the 34-m's (Ch. 5): its default 32-km/h gusts (6.6e4 N m)
    drove the rigid velocity loop (J 1, ko 20: droop T / ko) at 1.9e5 deg/s through the final
    limits (audit helper-113). The rigid model takes the gust velocity input only and says so
    (WARN, `wind_torques_ignored`)."""
    from antenna_interfaces.msg import WindDisturbance
    from diagnostic_msgs.msg import DiagnosticStatus
    n, status = _plant_with_diagnostics(closing, {'model': 'rigid'})
    for _ in range(50):
        n._on_wind(WindDisturbance(az_torque_nm=6.6e4, el_torque_nm=5.2e4,
                                   az_dish_moment_nm=1e4, az_velocity_deg_s=0.01))
        n._on_command(VelocityCommand())
        n._tick()
    s = n.last_sample
    # the velocity input alone: 0.01 deg/s (the rigid loop follows it)
    assert abs(s.az_rate_deg_s - 0.01) < 2e-3 and abs(s.el_rate_deg_s) < 1e-6, s
    st, kv = status()
    assert st.level == DiagnosticStatus.WARN and 'wind torques not applied' in st.message, st
    assert int(kv['wind_torques_ignored']) == 50, kv
    # the WARN while they are left out, the total kept after (review-C, 5: it stayed WARN for
    # good, describing a configuration no longer running)
    for _ in range(10):
        n._on_wind(WindDisturbance(az_velocity_deg_s=0.01))
        n._on_command(VelocityCommand())
        n._tick()
    st, kv = status()
    assert st.level == DiagnosticStatus.OK and 'wind torques' not in st.message, st
    assert int(kv['wind_torques_ignored']) == 50, kv


@pytest.mark.parametrize('model', ['rigid', 'dsn34m'])
def test_without_the_velocity_loop_the_gust_velocity_input_is_left_out_and_said(closing, model):
    """Gust model 3 (eq 5.39-5.40, F = s/kd) is defined at a velocity loop's input; without it
    (velocity_loop false) 0.01 deg/s of it grew the rate 0.01 deg/s every second, an
    acceleration (audit helper-185, 1). It is left out, counted (`wind_velocity_ignored`) and
    WARNed with what to use instead: the 34-m takes gust models 1-2 (torques), the rigid
    model no wind."""
    from antenna_interfaces.msg import WindDisturbance
    from diagnostic_msgs.msg import DiagnosticStatus
    n, status = _plant_with_diagnostics(closing, {'model': model, 'velocity_loop': False})
    for _ in range(250):
        n._on_wind(WindDisturbance(az_velocity_deg_s=0.01, el_velocity_deg_s=0.01))
        n._on_command(VelocityCommand())
        n._tick()
    s = n.last_sample
    assert abs(s.az_rate_deg_s) < 1e-9 and abs(s.el_rate_deg_s) < 1e-9, s      # was 0.05
    st, kv = status()
    assert st.level == DiagnosticStatus.WARN and 'velocity input not applied' in st.message, st
    assert int(kv['wind_velocity_ignored']) == 250, kv
    hint = 'takes no wind' if model == 'rigid' else 'gust_model 1 or 2'
    assert hint in st.message, st.message
    if model == 'dsn34m':       # the torques at the drives act
        n._on_wind(WindDisturbance(az_torque_nm=6.6e4))
        for _ in range(50):
            n._on_command(VelocityCommand())
            n._tick()
        assert abs(n.last_sample.az_rate_deg_s) > 1e-6


def test_the_34m_model_takes_the_wind_torques(closing):
    """(the counterpart: the torques are the 34-m's)"""
    from antenna_interfaces.msg import WindDisturbance
    n2, status2 = _plant_with_diagnostics(closing, {'model': 'dsn34m'})
    for _ in range(50):
        n2._on_wind(WindDisturbance(az_torque_nm=6.6e4))
        n2._on_command(VelocityCommand())
        n2._tick()
    assert abs(n2.last_sample.az_rate_deg_s) > 1e-6
    assert 'wind_torques_ignored' not in status2()[1]


def test_an_axis_driven_above_the_rate_limit_is_an_error(closing):
    """With the velocity loop, nothing reported an axis a disturbance drove far above the
    rate limit (audit helper-113): /diagnostics ERROR `overspeed` above 1.25 x
    rate_limit_deg_s, with the measured rate, and `overspeed_ticks`."""
    from antenna_interfaces.msg import WindDisturbance
    from diagnostic_msgs.msg import DiagnosticStatus
    n, status = _plant_with_diagnostics(closing, {'model': 'dsn34m'})
    for _ in range(20):
        n._on_command(VelocityCommand(az_rate_deg_s=0.8))
        n._tick()
    st, kv = status()
    assert kv['overspeed'] == 'none' and st.level < DiagnosticStatus.ERROR, (st.message, kv)
    for _ in range(100):
        n._on_wind(WindDisturbance(el_velocity_deg_s=5.0))
        n._on_command(VelocityCommand())
        n._tick()
    st, kv = status()
    assert st.level == DiagnosticStatus.ERROR and 'overspeed' in st.message, st
    assert kv['overspeed'].startswith('el ') and int(kv['overspeed_ticks']) > 50, kv


@pytest.mark.parametrize('module, cls, name', [
    ('position_controller', 'PositionControllerNode', 'position_controller'),
    ('tlc_lookup', 'TlcLookupNode', 'tlc_lookup'),
    ('trajectory_predict', 'TrajectoryPredictNode', 'trajectory_predict')])
def test_a_launch_name_remap_renames_the_main_node_only(closing, module, cls, name):
    """`ros2 launch` (launch_ros `name=`) passes `-r __node:=<name>`, which renames every node
    of the process: the helper node took the main node's name, two nodes answered its
    parameter requests and `ros2 param get / set` failed at random (audit helper-121). Each
    helper keeps its own name."""
    import importlib
    node_cls = getattr(importlib.import_module(f'antenna_pointing.nodes.{module}'), cls)
    d = InProcessNode(node_cls, name, {'design_worker_at_start': False}
                      if module == 'position_controller' else {},
                      ros_args=('-r', f'__node:={name}'))
    closing(d)
    main, helper = d.node, d.node.servo_node
    assert main.get_name() == name
    assert helper.get_name().startswith('_' + name + '_') and helper.get_name() != name


#: every node class: (module, class, parameters it needs in process)
ALL_NODES = [
    ('velocity_loop_plant', 'VelocityLoopPlantNode', {}),
    ('position_controller', 'PositionControllerNode', {'design_worker_at_start': False}),
    ('trajectory_predict', 'TrajectoryPredictNode', {}),
    ('wind_disturbance', 'WindDisturbanceNode', {}),
    ('rf_sensor', 'RfSensorNode', {}),
    ('tlc_lookup', 'TlcLookupNode', {})]


@pytest.mark.parametrize('module, cls, params', ALL_NODES, ids=[n[0] for n in ALL_NODES])
@pytest.mark.parametrize('renamed', [False, True])
def test_the_diagnostics_status_is_named_as_the_node(closing, module, cls, params, renamed):
    """Review helper-190, 7: the /diagnostics status was named by the module's constant
    NODE_NAME: a node started with `-r __node:=wind_b` still reported `wind_disturbance` (two
    such nodes looked like one). It is the node's name (unchanged at the default names)."""
    import importlib
    node_cls = getattr(importlib.import_module(f'antenna_pointing.nodes.{module}'), cls)
    name = module + '_b' if renamed else module
    d = InProcessNode(node_cls, module, params, ros_args=('-r', f'__node:={name}'))
    closing(d)
    sent = []
    d.node.pub_diag.publish = sent.append
    d.node._diagnostics()
    assert [s.name for s in sent[-1].status] == [name]


#: /diagnostics keys whose values are text (README: every other key parses with float())
TEXT_KEYS = {'mode', 'model', 'controller_type', 'scheduling', 'lockstep_waiting_for',
             'final_limit', 'plant_final_limit', 'soft_limit_clamped', 'overspeed',
             'stow_state', 'stow_reason', 'busy', 'last_error', 'table_file', 'record_file',
             'gc_collections', 'unknown_parameters'}


@pytest.mark.parametrize('module, cls, params', ALL_NODES, ids=[n[0] for n in ALL_NODES])
@pytest.mark.parametrize('lockstep', [False, True])
def test_numeric_diagnostics_parse_as_floats_before_any_input(closing, module, cls, params,
                                                              lockstep):
    """Review helper-190, 8: a value not known yet was '' (rf_sensor's estimate_sigma_*,
    error_slow_rms_mdeg, command_age_s), 'None' / 'none' (position_controller's
    wind_speed_m_s, wind_data_age_s), 'not measured yet' (wind_disturbance's lock-step
    encoder_period_s), and 'nan' elsewhere (encoder_loss_detected_after_ms): now 'nan'
    everywhere, so every numeric key parses with float(); flags are True / False."""
    import importlib
    node_cls = getattr(importlib.import_module(f'antenna_pointing.nodes.{module}'), cls)
    d = InProcessNode(node_cls, module, {**params, 'lockstep': lockstep})
    closing(d)
    sent = []
    d.node.pub_diag.publish = sent.append
    d.node._diagnostics()
    bad = []
    for kv in sent[-1].status[0].values:
        if kv.key in TEXT_KEYS or kv.value in ('True', 'False'):
            continue
        try:
            float(kv.value)
        except ValueError:
            bad.append((kv.key, kv.value))
    assert not bad, bad


def test_the_encoder_says_the_plants_model_rate_and_limits(closing):
    """What position_controller and rf_sensor check themselves against (audit helper-125):
    the model as design_model names it (lmt50m with its LQG velocity loop: lmt50m_lqg), the
    servo rate, the drive limiters (inf with the limits off)."""
    import math
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode, plant_model_name
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'model': 'dsn34m', 'accel_limit_deg_s2': 0.3})
    closing(d)
    n = d.node
    n._tick()
    m = n.last_enc_msg
    assert (m.model, m.servo_rate_hz, m.rate_limit_deg_s, m.accel_limit_deg_s2) == \
        ('dsn34m', 50.0, 0.8, 0.3), m
    assert plant_model_name('lmt50m', 'lqg') == 'lmt50m_lqg'
    assert plant_model_name('lmt50m', 'pi') == 'lmt50m'
    n.set_parameters([Parameter('limits_enabled', value=False)])
    n._tick()
    n._tick()
    assert math.isinf(n.last_enc_msg.rate_limit_deg_s)


def test_lockstep_a_model_switched_while_a_tick_waits_is_said_by_its_re_send(closing):
    """A lock-step plant switched to another model, and back, while its tick waits for an
    answer (a controller of the other model answers nothing): the change went in only at the
    next step, which never came, and every re-send said the other model: the loop froze for
    good (review helper-128). A re-send takes the change in and says it; its readings are the
    tick's."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', {'lockstep': True})
    closing(d)
    n, sent = d.node, []
    n.pub_enc.publish = sent.append
    if not n.lock_started:
        n._begin_lockstep()
    n._publish_tick(n.last_sample)
    first = sent[-1]
    assert first.model == 'dsn34m'
    for model in ('rigid', 'dsn34m'):
        assert n.set_parameters([Parameter('model', value=model)])[0].successful
        n.lock_sent_ns = 0                      # the re-send is due
        n._lockstep_resend()
        assert sent[-1].model == model and sent[-1].tick == first.tick
        assert (sent[-1].az_deg, sent[-1].el_deg, sent[-1].header.stamp) == \
            (first.az_deg, first.el_deg, first.header.stamp)


#: the servo-rate and re-plan timers: (module, class, [(companion node attr or None, callback)])
SERVO_TIMERS = [
    ('velocity_loop_plant', 'VelocityLoopPlantNode',
     [(None, '_tick'), (None, '_publish_inclinometers')]),
    ('trajectory_predict', 'TrajectoryPredictNode',
     [('servo_node', '_tick'), (None, '_replan_check')]),
    ('wind_disturbance', 'WindDisturbanceNode', [(None, '_tick')]),
    ('position_controller', 'PositionControllerNode', [('servo_node', '_watchdog')]),
]


@pytest.mark.parametrize('module, cls, timers', SERVO_TIMERS, ids=[t[0] for t in SERVO_TIMERS])
@pytest.mark.parametrize('lockstep', [False, True])
def test_servo_timers_run_on_the_steady_clock_in_real_time(closing, module, cls, timers,
                                                           lockstep):
    """Audit (helper-126, F1): every servo and re-plan timer was made on the node's default
    clock, the system clock in real time, on which rcl computes the next call: a step back of
    the system clock (NTP, a leap second) silenced the plant's tick, /pointing_command, the
    gusts and the encoder watchdog for the length of the step (3 s: /encoder 3.05 s apart).
    In real time they run on the steady clock; in lock-step on the node's clock (sim time)."""
    import importlib
    from rclpy.clock import ClockType
    node_cls = getattr(importlib.import_module(f'antenna_pointing.nodes.{module}'), cls)
    d = InProcessNode(node_cls, module, {'lockstep': lockstep})
    closing(d)
    want = ClockType.ROS_TIME if lockstep else ClockType.STEADY_TIME
    for attr, name in timers:
        owner = d.node if attr is None else getattr(d.node, attr)
        found = [t for t in owner.timers if t.callback == getattr(d.node, name)]
        if lockstep and not found:
            continue                 # (a servo tick that lock-step replaces by /encoder)
        assert len(found) == 1, (name, [t.callback for t in owner.timers])
        assert found[0].clock.clock_type == want, (name, found[0].clock.clock_type)
    if not lockstep:                 # the lock-step ticks are not timers: nothing to see
        assert all(any(t.callback == getattr(d.node, name) for t in
                       (d.node if attr is None else getattr(d.node, attr)).timers)
                   for attr, name in timers)


def test_a_tick_stalled_across_a_clock_step_shows_in_the_jitter(closing, monkeypatch):
    """Audit (helper-126, F1): the plant measured its tick jitter on the system clock: a
    3-s stall of the tick across a 3-s step back of it showed as a few ms (84 ms under load).
    On the steady clock the stall is the jitter."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', {})
    closing(d)
    n = d.node
    wall, steady = _fake_clocks(n, monkeypatch)
    for _ in range(10):
        n._tick()
        wall[0] += 20_000_000
        steady[0] += 0.02
    assert n.jitter.max_s < 1e-3
    steady[0] += 3.0        # the tick stalled 3 s, while the system clock, stepped back 3 s,
    n._tick()               # read on where it was (wall unchanged)
    assert n.jitter.max_s == pytest.approx(3.0, abs=1e-3)


def test_lockstep_a_re_sent_tick_re_sends_its_drive_state(closing):
    """A re-sent lock-step tick published /encoder and /joint_states again but not
    /drive_state: a reader of the drive (the demo's report) missed the tick's currents."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'lockstep': True, 'friction_enabled': True})
    closing(d)
    n, drives = d.node, []
    assert n.pub_drive is not None
    n.pub_drive.publish = drives.append
    if not n.lock_started:
        n._begin_lockstep()
    n._publish_tick(n.last_sample)
    assert len(drives) == 1
    n.lock_sent_ns = 0
    n._lockstep_resend()
    assert len(drives) == 2 and drives[1] is drives[0]


def test_a_wind_timeout_under_two_servo_periods_is_refused(closing):
    """Audit helper-174, F2: wind_timeout_s 0.01 was taken, and the wind (on its own 50-Hz
    timer) was older than it at every tick: no wind simulated, no word. The node refuses it
    with the reason below two servo periods and keeps the old value."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', {})
    closing(d)
    n = d.node
    for bad in (0.01, 0.039):
        res = n.set_parameters([Parameter('wind_timeout_s', value=bad)])
        assert not res[0].successful, bad
        assert 'two servo periods' in res[0].reason and 'wind_timeout_s' in res[0].reason
    assert n.params.values['wind_timeout_s'] == 2.0
    assert n.set_parameters([Parameter('wind_timeout_s', value=0.04)])[0].successful
    assert n.params.values['wind_timeout_s'] == 0.04


def _lockstep_run(n, ticks: int) -> list:
    """Answer `ticks` lock-step ticks of the in-process plant `n` (one velocity command to
    each); the /inclinometers it published, in order."""
    incl = []
    n.pub_incl.publish = incl.append
    if not n.lock_started:
        n._begin_lockstep()
    for _ in range(ticks):
        n._on_command(VelocityCommand(encoder_stamp=n.last_enc_msg.header.stamp,
                                      az_rate_deg_s=0.1))
    return incl


@pytest.mark.parametrize('rate_hz, every', [(10.0, 5), (15.0, 3), (100.0, 1)])
def test_lockstep_inclinometers_come_every_nth_tick_stamped_with_it(closing, rate_hz, every):
    """Review helper-190, 2: in lock-step /inclinometers came on a sim-time timer driven by
    the plant's own /clock subscription, stamped with whatever sample was latest when it
    fired: spaced 4, 5 or 6 ticks (Counter({5: 70, 6: 4, 4: 4}) at 10 Hz), not deterministic.
    They are published by the servo tick itself, after its sample, on every
    round(servo_rate_hz / inclinometer_rate_hz)-th tick (at least every tick; 15 Hz at 50:
    every 3rd, 16.7 Hz), stamped with that tick and read at its azimuth; no timer."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'lockstep': True, 'track_enabled': True, 'inclinometer_rate_hz': rate_hz})
    closing(d)
    n = d.node
    assert not [t for t in n.timers if t.callback == n._publish_inclinometers]
    enc = []
    publish = n.pub_enc.publish
    n.pub_enc.publish = lambda m: (enc.append(m), publish(m))
    incl = _lockstep_run(n, 200)
    epoch_ns = int(round(n.params.values['lockstep_epoch_s'] * 1e9))
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec - epoch_ns for m in incl]
    # (tick 0 was published as the node was built, before the test's capture)
    assert stamps == [k * every * 20_000_000 for k in range(1, 200 // every + 1)], stamps[:12]
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in enc}
    res = n.params.values['encoder_resolution_deg']
    for m in incl:                  # the azimuth of the tick it is stamped with
        e = by_stamp[(m.header.stamp.sec, m.header.stamp.nanosec)]
        assert abs(m.az_deg - e.az_deg) <= res + 1e-9, (m.az_deg, e.az_deg)
        assert m.header.frame_id == 'alidade'
    # a re-sent tick publishes no inclinometer sample again
    k = len(incl)
    n.lock_sent_ns = 0
    n._lockstep_resend()
    assert len(incl) == k


def test_lockstep_inclinometer_rate_change_keeps_them_on_whole_ticks(closing):
    """An inclinometer_rate_hz change in lock-step goes in at the next tick: from then on
    every round(servo_rate_hz / inclinometer_rate_hz)-th tick (k a multiple of it), no timer."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant',
                      {'lockstep': True, 'track_enabled': True})
    closing(d)
    n = d.node
    _lockstep_run(n, 50)
    assert n.set_parameters([Parameter('inclinometer_rate_hz', value=25.0)])[0].successful
    incl = _lockstep_run(n, 20)
    assert not [t for t in n.timers if t.callback == n._publish_inclinometers]
    epoch_ns = int(round(n.params.values['lockstep_epoch_s'] * 1e9))
    ticks = [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec - epoch_ns) // 20_000_000
             for m in incl]
    assert ticks == list(range(52, 71, 2)), ticks
