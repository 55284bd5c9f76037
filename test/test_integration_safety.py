"""Safety limits through ROS: the antenna stops at the soft limits (not past them), a clamped
command and stale wind data are reported on /diagnostics, unsafe values are refused."""
from __future__ import annotations

import time

import pytest
from antenna_interfaces.msg import EncoderState, WindDisturbance
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from ros_harness import node_status, wait_until

pytestmark = pytest.mark.integration


def controller_status(diags):
    return node_status(diags, 'position_controller')


def test_soft_limits_stale_wind_and_refusals(ros_loop):
    from antenna_interfaces.srv import SetMode
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m', 'initial_az_deg': 268.5,
                                           'initial_el_deg': 88.5})
    # the H-inf overshoots most (23 mdeg past the limits without the braking, test_safety_limits)
    ros_loop.start('position_controller', {'controller_type': 'hinf', 'wind_timeout_s': 0.3})
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 268.5, 'el_deg': 88.5})
    assert wait_until(lambda: len(enc) > 50, 30.0), ros_loop.log('position_controller')
    client = ros_loop.node.create_client(SetMode, '/trajectory_predict/set_mode')
    assert client.wait_for_service(timeout_sec=10.0)
    # sent soon after start-up: trajectory_predict may have no /encoder sample yet and takes
    # the cable-wrap branch nearest its last command (270, not -90: a 1.5-deg slew, not 358)
    fut = client.call_async(SetMode.Request(mode='SLEW', az_deg=270.0, el_deg=90.0))
    assert wait_until(fut.done, 10.0) and fut.result().accepted, fut.result()
    t0 = time.monotonic()
    assert wait_until(lambda: abs(enc.last().az_deg - 270.0) < 2e-4
                      and abs(enc.last().el_deg - 90.0) < 2e-4, 40.0), \
        (enc.last().az_deg, enc.last().el_deg, ros_loop.log('position_controller')[-1500:])
    time.sleep(1.5)
    slew = enc.since(t0)
    assert max(m.az_deg for m in slew) <= 270.0 + 1e-4, max(m.az_deg for m in slew)
    assert max(m.el_deg for m in slew) <= 90.0 + 1e-4, max(m.el_deg for m in slew)
    # a tighter AZ limit: the command is clamped, the antenna backs off to it, WARN says so
    res = ros_loop.set_params('position_controller', {'az_max_deg': 269.8})
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: abs(enc.last().az_deg - 269.8) < 2e-4, 20.0), enc.last()
    assert wait_until(lambda: 'soft limit (az)' in controller_status(diags).message, 3.0), \
        controller_status(diags)
    st = controller_status(diags)
    assert st.level == DiagnosticStatus.WARN
    assert {kv.key: kv.value for kv in st.values}['soft_limit_clamped'] == 'az'
    # the plant's final limit switch backs up a wrong soft limit: a switch at 269.9 and the
    # controller's limit opened to 270.5 (the slew target 270 is past the switch): the plant
    # brakes the antenna at the switch and says so; a command out of it drives it back out
    res = ros_loop.set_params('velocity_loop_plant', {'az_final_limit_max_deg': 269.9})
    assert res[0].successful, res[0].reason
    res = ros_loop.set_params('velocity_loop_plant', {'az_final_limit_min_deg': 300.0})
    assert not res[0].successful and 'must be below' in res[0].reason, res[0].reason
    t_open = time.monotonic()
    res = ros_loop.set_params('position_controller', {'az_max_deg': 270.5})
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: enc.last().az_final_limit == 1, 10.0), enc.last()
    plant_status = lambda: node_status(diags, 'velocity_loop_plant')   # noqa: E731
    assert wait_until(lambda: plant_status() is not None
                      and plant_status().level == DiagnosticStatus.ERROR
                      and 'final limit switch (az+)' in plant_status().message, 3.0), \
        plant_status()
    assert wait_until(lambda: 'final limit switch (az+)' in controller_status(diags).message
                      and controller_status(diags).level == DiagnosticStatus.ERROR, 3.0), \
        controller_status(diags)
    time.sleep(1.0)
    w = enc.since(t_open)
    top = max(m.az_deg for m in w)
    v = max(m.az_rate_deg_s for m in w)              # the rate it reached the switch with
    # stopped within the braking distance at 0.4 deg/s^2 (+ one tick to see the switch and the
    # velocity loop's lag, 34-m: 4 mdeg at 0.8 deg/s)
    assert 269.9 <= top < 269.9 + v * v / 0.8 + v * 0.03 + 2e-3, (top, v)
    res = ros_loop.set_params('position_controller', {'az_max_deg': 269.8})
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: enc.last().az_final_limit == 0
                      and abs(enc.last().az_deg - 269.8) < 2e-3, 20.0), enc.last()
    # a pair crossed in one request: the second value is checked against the first, which is
    # accepted but not applied yet (it used to pass and then stop the plant at its next tick)
    res = ros_loop.set_params('velocity_loop_plant', {'el_final_limit_min_deg': 50.0,
                                                      'el_final_limit_max_deg': 40.0})
    assert res[0].successful and not res[1].successful, [r.reason for r in res]
    assert 'must be below' in res[1].reason, res[1].reason
    # atomically: checked together, none applied
    res = ros_loop.set_params_atomically('velocity_loop_plant', {'el_final_limit_min_deg': -1.0,
                                                                 'el_final_limit_max_deg': -2.0})
    assert not res.successful and 'must be below' in res.reason, res.reason
    res = ros_loop.set_params_atomically('velocity_loop_plant', {'el_final_limit_min_deg': -1.0,
                                                                 'el_final_limit_max_deg': 91.0})
    assert res.successful, res.reason
    n = len(enc)
    time.sleep(0.5)
    assert ros_loop.procs['velocity_loop_plant'].poll() is None and len(enc) - n > 10
    # stale wind data: WARN (and no stow release on them, core test_safety_limits)
    pub = ros_loop.publisher(WindDisturbance, '/wind_disturbance')
    for _ in range(20):
        pub.publish(WindDisturbance(mean_speed_m_s=5.0, gust_model=2))
        time.sleep(0.02)
    assert wait_until(lambda: 'wind data stale' in controller_status(diags).message, 4.0), \
        controller_status(diags)
    # refused with the reason, the old value kept
    for change, word in (({'encoder_timeout_s': 0.005}, '1.25 servo periods'),
                         ({'kp': 1.6}, 'do not stabilize'),
                         # the descriptor's range (rclpy: 'Parameter rate_limit_deg_s out of
                         # range. Min: 1e-06 ...'): the word checked (review helper-191, A4)
                         ({'rate_limit_deg_s': 0.0}, 'out of range')):
        res = ros_loop.set_params('position_controller', change)
        assert not res[0].successful and word in res[0].reason, (change, res[0].reason)
    kept = ros_loop.get_params('position_controller', ['encoder_timeout_s', 'stow_el_deg', 'kp'])
    assert kept == {'encoder_timeout_s': 0.03, 'stow_el_deg': 90.0, 'kp': 0.6}
    assert ros_loop.procs['position_controller'].poll() is None


def test_single_loop_pid_stops_at_the_soft_limit(ros_loop):
    """params/rigid_single_loop.yaml through ROS (Ch. 10: the plant without its velocity loop,
    the PID commanding the drive torque), in lock-step: a fixed target 2 deg beyond the AZ soft
    limit (set to 268 deg) brings the antenna to rest at the limit, not past it, with every
    drive command inside the torque clip and no overspeed trip (before single_loop the same
    loop ran 3.9 deg past the limit, test_safety_limits.test_single_loop_pid_stops_at_the_soft_
    limits). In lock-step
    because single-loop control at 50 Hz has little delay margin: under CI load a controller
    answering 0.34 s late made the real-time loop unstable (real drives run it at 1 kHz)."""
    import yaml
    from antenna_interfaces.msg import VelocityCommand
    from ros_harness import sim_s, start_lockstep_loop
    enc = ros_loop.subscribe(EncoderState, '/encoder', depth=5000)
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command', depth=5000)
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    f = {k.strip('/'): v['ros__parameters']
         for k, v in yaml.safe_load(open('params/rigid_single_loop.yaml')).items()}
    start_lockstep_loop(ros_loop, {
        'position_controller': {**f['position_controller'], 'az_max_deg': 268.0},
        'trajectory_predict': {'profile': 'fixed', 'az_deg': 270.0, 'el_deg': 45.0}},
        {**f['velocity_loop_plant'], 'initial_az_deg': 262.0})
    assert wait_until(lambda: len(enc) > 50, 30.0), ros_loop.log('position_controller')
    # 6 deg at 0.8 deg/s, braking at 0.2 deg/s^2 for the last 1.6 deg: about 12 s of sim time
    assert wait_until(lambda: abs(enc.last().az_deg - 268.0) < 1e-3
                      and sim_s(enc.last()) - sim_s(enc.msgs[0]) > 16.0, 90.0), \
        (enc.last().az_deg, ros_loop.log('position_controller')[-1500:])
    w = list(enc.msgs)
    assert max(m.az_deg for m in w) <= 268.0 + 1e-3, max(m.az_deg for m in w)
    assert max(abs(m.az_rate_deg_s) for m in w) < 0.9
    assert max(abs(c.az_rate_deg_s) for c in cmds.msgs) <= 0.4 + 1e-9
    assert wait_until(lambda: node_status(diags, 'velocity_loop_plant') is not None, 10.0)
    kv = {x.key: x.value for x in node_status(diags, 'velocity_loop_plant').values}
    assert (kv['overspeed'], kv['overspeed_trips']) == ('none', '0'), kv


def test_controller_refuses_a_plant_of_the_other_kind(ros_loop):
    """A rate controller (single_loop false) on a plant run without its velocity loop
    (velocity_loop false: its input is a drive torque) commands nothing: the plant stays
    braked, /diagnostics says ERROR and why. Made the same kind at runtime (`ros2 param set
    velocity_loop_plant velocity_loop true`), the controller starts at the encoder and the
    antenna holds where it is."""
    from antenna_interfaces.msg import ServoState, VelocityCommand
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('velocity_loop_plant', {'model': 'rigid', 'velocity_loop': False,
                                           'initial_az_deg': 10.0, 'initial_el_deg': 45.0})
    ros_loop.start('position_controller', {'design_model': 'rigid'})
    assert wait_until(lambda: controller_status(diags) is not None
                      and controller_status(diags).level == DiagnosticStatus.ERROR, 30.0), \
        ros_loop.log('position_controller')
    st = controller_status(diags)
    kv = {x.key: x.value for x in st.values}
    assert kv['mode'] == 'LOOP_MISMATCH' and 'velocity_loop false' in st.message, st
    time.sleep(1.0)
    assert len(cmds) == 0 and len(servo) == 0          # nothing commanded, no servo tick
    # (the test's own /encoder subscription may be discovered after the controller's)
    assert wait_until(lambda: enc.last() is not None, 10.0), 'no /encoder received'
    assert enc.last().single_loop and enc.last().braking
    assert int({x.key: x.value for x in controller_status(diags).values}[
        'loop_mismatch_samples']) > 20
    res = ros_loop.set_params('velocity_loop_plant', {'velocity_loop': True})
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: len(servo) > 25 and not enc.last().braking, 10.0), \
        ros_loop.log('position_controller')
    assert servo.last().mode == 'HOLD' and abs(enc.last().az_deg - 10.0) < 1e-3
    assert wait_until(lambda: controller_status(diags).level < DiagnosticStatus.ERROR, 5.0), \
        controller_status(diags)
