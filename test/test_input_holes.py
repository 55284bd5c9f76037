"""Holes an input audit found (2026-12-15) through which an input, or an accepted parameter
set, crashed a node or was not refused with the old value kept; each test reproduces one on
the old code and holds the mended behaviour.

Core-level where the faulty logic lives in the core; ROS-level (through ros_harness,
`integration`) where it lives in a node.
"""
from __future__ import annotations

import math
import time

import pytest

from antenna_pointing.core import rf
from antenna_pointing.core.model_prep import design_model_builtin
from antenna_pointing.core.switching import ControllerBank

from ros_harness import wait_until

integration = pytest.mark.integration


# -- (1) rf_sensor: the nonlinear monopulse detector divides by an underflowed sum pattern ------
@pytest.mark.parametrize('el_err_mdeg, xel_err_mdeg', [(400.0, 0.0), (0.0, -1000.0),
                                                      (3.0e5, 2.0e5), (30.0, 0.0)])
def test_nonlinear_monopulse_out_of_lock_gives_no_measurement(el_err_mdeg, xel_err_mdeg):
    """rf.MonopulseDetector.measure (nonlinear, Fig. 12.9b): ``g = exp(-mu theta^2/(2 h^2))``
    underflowed to 0.0 beyond ~23 beamwidths (394 mdeg at the Ka-band 17 mdeg) and
    ``ratio = diff / g`` raised ZeroDivisionError, in rf_sensor's /encoder callback on every
    slew. Now: with the sum channel below the 30-dB null leakage (theta > 1.58 h = 27 mdeg)
    the detector is out of lock and gives NaN (no measurement, after the 0.1-s delay), and the
    RF integrator holds its correction."""
    det = rf.MonopulseDetector(0.02, detector='nonlinear', noise_mdeg=0.0, delay_s=0.1,
                               beamwidth_mdeg=17.0, snr_db=200.0, null_depth_db=30.0)
    rfc = rf.RfBeamController(0.02, k=1.0)
    rfc.el_mdeg, rfc.xel_mdeg = 0.5, -0.25
    for _ in range(10):                       # through the 0.1-s delay line
        el, xel, power = det.step(el_err_mdeg, xel_err_mdeg)
        rfc.step(el, xel)
    assert math.isnan(el) and math.isnan(xel) and math.isfinite(power)
    assert (rfc.el_mdeg, rfc.xel_mdeg) == (0.5, -0.25)
    # inside 1.58 beamwidths the detector measures (the saturated tanh of Fig. 12.9b)
    el, xel = det.measure(25.0, 0.0)
    assert 0.0 < el < 25.0 and xel == pytest.approx(0.0, abs=1e-6)


@integration
def test_rf_sensor_nonlinear_monopulse_survives_a_slew(ros_loop):
    """The same hole through ROS: rf_sensor in nonlinear monopulse mode, a pointing command
    0.5 deg above the beam (the antenna still slewing there): the node must stay up and keep
    publishing /pointing_correction (it dies at the first encoder sample)."""
    from antenna_interfaces.msg import EncoderState, PointingCommand, PointingCorrection
    from diagnostic_msgs.msg import DiagnosticArray
    corr = ros_loop.subscribe(PointingCorrection, '/pointing_correction')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    proc = ros_loop.start('rf_sensor', {'mode': 'monopulse', 'monopulse_detector': 'nonlinear'})
    pub_cmd = ros_loop.publisher(PointingCommand, '/pointing_command')
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    assert wait_until(lambda: pub_cmd.get_subscription_count() > 0
                      and pub_enc.get_subscription_count() > 0, 30.0), ros_loop.log('rf_sensor')
    for k in range(125):                      # 2.5 s: 2 diagnostics at 1 Hz inside
        now = ros_loop.node.get_clock().now().to_msg()
        cmd = PointingCommand(az_deg=10.0, el_deg=45.5, mode='SLEW')
        cmd.header.stamp = now
        pub_cmd.publish(cmd)
        enc = EncoderState(tick=k, az_deg=10.0, el_deg=45.0, beam_az_deg=10.0, beam_el_deg=45.0)
        enc.header.stamp = now
        pub_enc.publish(enc)
        time.sleep(0.02)
    assert wait_until(lambda: len(corr) >= 30, 5.0) or proc.poll() is not None
    assert proc.poll() is None, 'rf_sensor died:\n' + ros_loop.log('rf_sensor')[-2000:]
    assert len(corr) >= 30, len(corr)
    # out of lock: the correction holds (at zero) and /diagnostics says so
    assert all(c.el_offset_mdeg == 0.0 and c.xel_offset_mdeg == 0.0 for c in corr.msgs)

    # (1 Hz; once the commands stop, the status turns to 'pointing commands stale')
    def out_of_lock():
        return [st for arr in list(diags.msgs) for st in arr.status
                if st.name == 'rf_sensor' and 'out of lock' in st.message]
    assert out_of_lock(), [st.message for arr in diags.msgs for st in arr.status]
    assert all(int({kv.key: kv.value for kv in st.values}['out_of_lock_ticks']) > 0
               for st in out_of_lock())


# -- (2) position_controller: a PI gain set never checked at start, installed at a switch ------
def _controller_values(**overrides) -> dict:
    from antenna_pointing.nodes import position_controller as pc
    v = {s.name: s.default for s in pc.ALL_PARAMS}
    v.update(overrides)
    return v


@pytest.mark.parametrize('start_type, model, kp, ki', [('pid', 'rigid', 0.6, 0.5),
                                                       ('lqg', 'dsn34m', 0.3, 0.06)])
def test_pi_gains_not_valid_at_start_never_raise_at_the_switch_to_pi(start_type, model, kp, ki):
    """ControllerBank checks the PI gains (eq 7.10 guard) only when a PI key changes: a
    controller started as pid/lqg/hinf with ki > 0.25 kp^2 (e.g. kp 0.3 with the default ki
    0.06, or kp 0.6, ki 0.5) starts, `controller_type pi` is then accepted by `validate`, and
    `apply` -- run by the node inside the /encoder callback -- raises ValueError: the
    position_controller dies at the next encoder sample. Either the start or the switch must
    be refused with the reason; an accepted switch must apply."""
    values = _controller_values(controller_type=start_type, design_model=model, kp=kp, ki=ki)
    dt = 1.0 / values['servo_rate_hz']
    factory = lambda axis: design_model_builtin(model, axis, dt)      # noqa: E731
    with pytest.raises(ValueError, match='eq 7.10'):     # the start is refused with the reason
        ControllerBank(dt, values, factory)
    # the switch itself checks the PI set too (a bank whose PI set was valid at start, handed
    # a candidate whose PI set is not)
    good = dict(values, kp=2.0, ki=0.5)
    bank = ControllerBank(dt, good, factory)
    reason, _ = bank.validate(dict(values, controller_type='pi'), {'controller_type': 'pi'})
    assert reason is not None and 'eq 7.10' in reason
    assert bank.kind == start_type


# -- (3) position_controller: stow parameters checked one request at a time --------------------
@integration
def test_crossed_stow_speeds_in_two_requests_refused_or_survived(ros_loop):
    """position_controller._validate checks stow changes against the WindStow's applied
    parameters, not against changes accepted earlier and still pending (applied at the next
    encoder tick): `stow_release_wind_speed_m_s 18` (below the stow 20: accepted) and then
    `stow_wind_speed_m_s 16` (above the applied release 15: accepted) leave release >= stow,
    which validate_stow forbids, and WindStow.set_params raises ValueError in the encoder
    callback: the node dies at the next /encoder sample. The second request must be refused
    (the old value kept), and the node must keep answering the encoder."""
    from antenna_interfaces.msg import EncoderState, VelocityCommand
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    proc = ros_loop.start('position_controller', {})
    # no /encoder yet: accepted changes stay pending (as between two ticks of a running loop)
    r1 = ros_loop.set_params('position_controller', {'stow_release_wind_speed_m_s': 18.0},
                             timeout=30.0)
    assert r1[0].successful, r1[0].reason
    r2 = ros_loop.set_params('position_controller', {'stow_wind_speed_m_s': 16.0})
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    assert wait_until(lambda: pub_enc.get_subscription_count() > 0, 20.0)
    for _ in range(25):
        pub_enc.publish(EncoderState(az_deg=1.0, el_deg=45.0))
        time.sleep(0.02)
    time.sleep(0.5)
    alive = proc.poll() is None
    log = ros_loop.log('position_controller')
    assert not r2[0].successful, ('release 18 >= stow 16 accepted; node '
                                  + ('alive' if alive else 'died:\n' + log[-2000:]))
    assert alive, 'position_controller died:\n' + log[-2000:]
    assert len(cmds) >= 10


# -- (4) velocity_loop_plant: servo rate and internal rate accepted apart, fatal together -------
@integration
@pytest.mark.parametrize('servo_rate_hz, internal_rate_hz', [(30.0, 1000.0), (30.0, 900.0)])
def test_plant_servo_rate_not_a_divisor_of_internal_rate(ros_loop, servo_rate_hz,
                                                         internal_rate_hz):
    """servo_rate_hz (1..1000) and internal_rate_hz (50..20000) are each valid, but the plant
    steps 1/servo_rate_hz per tick in whole internal steps: with the default internal_rate_hz
    1000, servo_rate_hz 30 (the book's sampling of the identification test) or 300 started and
    then died in its first timer tick with a traceback. Now the start is refused with the
    reason and a rate that works (exit code 2); 30 Hz with internal_rate_hz 900 runs."""
    from antenna_interfaces.msg import EncoderState
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    proc = ros_loop.start('velocity_loop_plant', {'servo_rate_hz': servo_rate_hz,
                                                  'internal_rate_hz': internal_rate_hz})
    wait_until(lambda: proc.poll() is not None or len(enc) >= 20, 30.0)
    log = ros_loop.log('velocity_loop_plant')
    if (internal_rate_hz / servo_rate_hz).is_integer():
        assert proc.poll() is None and len(enc) >= 20, log[-2000:]
        return
    assert wait_until(lambda: proc.poll() is not None, 10.0), 'the start must be refused'
    assert proc.returncode == 2 and 'cannot start' in log, \
        f'exit code {proc.returncode}:\n{log[-2000:]}'
    assert 'not a whole multiple of servo_rate_hz' in log and 'Traceback' not in log, log


# -- (5) trajectory_predict: a refused ~/load_predicts still switches the profile ---------------
@integration
def test_refused_load_predicts_keeps_what_is_commanded(ros_loop, tmp_path):
    """_on_load_predicts sets predicts_file and profile with one set_parameters call, which
    rclpy applies parameter by parameter: a bad path is refused, but `profile predicts` is then
    accepted with the predicts_file already held, so the refused request switches the antenna
    from what it was commanded (here: STOW) to that older predicts table. The response says
    refused; the mode and the commanded position must stay."""
    from antenna_interfaces.msg import PointingCommand
    from antenna_interfaces.srv import LoadFile, SetMode
    good = tmp_path / 'pass.csv'
    good.write_text('time_s,az_deg,el_deg\n' + ''.join(
        f'{t},{30 + 0.01 * t},{20 + 0.005 * t}\n' for t in range(0, 400, 10)))
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command')
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 1.0, 'el_deg': 40.0,
                                          'predicts_file': str(good)})
    assert wait_until(lambda: len(cmds) > 5, 30.0), ros_loop.log('trajectory_predict')

    def call(srv_type, name, req):
        client = ros_loop.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=10.0)
            fut = client.call_async(req)
            assert wait_until(fut.done, 30.0)
            return fut.result()
        finally:
            ros_loop.node.destroy_client(client)
    r = call(SetMode, '/trajectory_predict/set_mode', SetMode.Request(mode='STOW'))
    assert r.accepted, r.reason
    assert wait_until(lambda: cmds.last().mode == 'STOW', 5.0)
    res = call(LoadFile, '/trajectory_predict/load_predicts',
               LoadFile.Request(path=str(tmp_path / 'missing.csv')))
    assert not res.success and 'missing.csv' in res.message, res.message
    time.sleep(0.5)
    m = cmds.last()
    assert (m.mode, m.source) == ('STOW', 'fixed'), \
        f'a refused load_predicts switched to {m.mode} {m.source} (az {m.az_deg:.2f}, ' \
        f'el {m.el_deg:.2f})'
    assert m.el_deg == pytest.approx(90.0)
    assert ros_loop.get_params('trajectory_predict', ['profile'])['profile'] == 'fixed'


# -- (6) velocity_loop_plant: lockstep_epoch_s beyond the int32 seconds of builtin_interfaces/Time
@integration
def test_lockstep_epoch_beyond_int32_seconds_refused(ros_loop):
    """lockstep_epoch_s was accepted up to 4.0e9 s, but builtin_interfaces/Time.sec is an int32
    (up to 2147483647 s, 2038-01-19): an epoch of 3e9 s wrapped the /clock and /encoder stamps
    to sec = -1294967296 and the plant died at start in its own /clock handler ("Seconds value
    must not be negative", exit code 1). Now the range ends at 2.1e9 s and the start is refused
    with the reason (exit code 2)."""
    from antenna_interfaces.msg import EncoderState
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    proc = ros_loop.start('velocity_loop_plant', {'lockstep': True, 'lockstep_epoch_s': 3.0e9})
    assert wait_until(lambda: proc.poll() is not None, 30.0), 'the start must be refused'
    log = ros_loop.log('velocity_loop_plant')
    assert proc.returncode == 2 and 'lockstep_epoch_s' in log, \
        f'exit code {proc.returncode}:\n{log[-2000:]}'
    assert 'Traceback' not in log and len(enc) == 0, log[-2000:]


# -- (7) position_controller: every /pointing_correction source name was summed ------------------
@integration
def test_correction_sources_are_bounded(ros_loop):
    """Each /pointing_correction is bounded by max_correction_mdeg, but every distinct `source`
    string became a new entry of the sum, so a publisher cycling source names could add up an
    unbounded correction (and the table only shrank while tracking). Now at most 8 live sources
    are summed; a 9th is dropped and counted on /diagnostics."""
    from antenna_interfaces.msg import (EncoderState, PointingCommand, PointingCorrection,
                                        ServoState)
    from diagnostic_msgs.msg import DiagnosticArray
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('position_controller', {})
    pub_cmd = ros_loop.publisher(PointingCommand, '/pointing_command')
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    pub_corr = ros_loop.publisher(PointingCorrection, '/pointing_correction')
    assert wait_until(lambda: pub_enc.get_subscription_count() > 0
                      and pub_corr.get_subscription_count() > 0, 30.0)
    for k in range(100):
        now = ros_loop.node.get_clock().now().to_msg()
        cmd = PointingCommand(az_deg=10.0, el_deg=45.0, mode='TRACK')
        cmd.header.stamp = now
        pub_cmd.publish(cmd)
        for i in range(10):
            c = PointingCorrection(source=f'src{i}', el_offset_mdeg=100.0)
            c.header.stamp = now
            pub_corr.publish(c)
        enc = EncoderState(tick=k, az_deg=10.0, el_deg=45.0)
        enc.header.stamp = now
        pub_enc.publish(enc)
        time.sleep(0.02)
    tracked = [m for m in servo.since(0.0) if m.mode == 'TRACK']
    assert tracked, [m.mode for m in servo.msgs][-5:]
    assert max(m.el.command_deg for m in tracked) == pytest.approx(45.8, abs=1e-9)

    def dropped():
        for arr in reversed(diags.msgs):
            for st in arr.status:
                if st.name == 'position_controller':
                    return {kv.key: kv.value for kv in st.values}.get(
                        'dropped/pointing_correction')
        return None
    assert wait_until(lambda: dropped() not in (None, '0'), 5.0), dropped()
