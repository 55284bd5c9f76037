"""Track-level compensation through ROS (Ch. 13): plant with the uneven track, position
controller, a slow azimuth ramp and tlc_lookup with a table built from the same track model.

The table is built by tlc_lookup's ~/build_table service from a simulated 0.05 deg/s slew
recording of the plant's track model (same parameters as the plant node); enabling the table at
runtime (`ros2 param set /tlc_lookup enabled true`) must reduce the TRUE beam error (the
/encoder beam_az/beam_el against /pointing_command); a malformed table is refused with its
reason and the previous table stays.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from antenna_interfaces.msg import EncoderState, PointingCommand, PointingCorrection, ServoState
from antenna_interfaces.srv import LoadFile

from antenna_pointing.core.tlc import TlcTable, write_recording
from antenna_pointing.core.track import TrackModel
from antenna_pointing.nodes.velocity_loop_plant import track_config
from ros_harness import wait_until

pytestmark = pytest.mark.integration

TRACK = {'track_enabled': True, 'track_seed': 3, 'track_unevenness_pp_mm': 1.2,
         'axis_tilt_mdeg': 4.2, 'axis_tilt_phase_deg': 274.5,
         'inclinometer_noise_mdeg': 4.0, 'inclinometer_rate_hz': 10.0}
AZ0, EL0, RATE = 70.0, 50.0, 0.1          # az 70-90 deg: several mdeg of track error at seed 3


def call(loop, service, path, timeout=20.0):
    cli = loop.node.create_client(LoadFile, service)
    try:
        assert cli.wait_for_service(timeout_sec=timeout), f'{service} not available'
        fut = cli.call_async(LoadFile.Request(path=str(path)))
        assert wait_until(fut.done, timeout), f'{service} did not answer'
        return fut.result()
    finally:
        loop.node.destroy_client(cli)


def beam_errors(encs, cmds):
    """True beam error (el, xel) [mdeg] of each encoder sample re the latest command, brought
    to the encoder's time with the command rate."""
    out = []
    t_cmd = [c.header.stamp.sec + 1e-9 * c.header.stamp.nanosec for c in cmds]
    j = 0
    for e in encs:
        te = e.header.stamp.sec + 1e-9 * e.header.stamp.nanosec
        while j + 1 < len(cmds) and t_cmd[j + 1] <= te:
            j += 1
        c = cmds[j]
        if t_cmd[j] > te or te - t_cmd[j] > 0.1:
            continue
        dt = te - t_cmd[j]
        az = c.az_deg + c.az_rate_deg_s * dt
        el = c.el_deg + c.el_rate_deg_s * dt
        out.append((1e3 * (e.beam_el_deg - el),
                    1e3 * (e.beam_az_deg - az) * math.cos(math.radians(el))))
    return np.array(out)


def test_tlc_table_reduces_true_beam_error(ros_loop, tmp_path):
    # the recording a 0.05 deg/s slew over the plant's track would give (2 Hz to keep it small)
    rec_path = tmp_path / 'slew.csv'
    write_recording(str(rec_path), TrackModel(track_config(
        {**TRACK, 'track_file': ''})).simulate_slew(sample_rate_hz=2.0))
    bad = tmp_path / 'bad_table.csv'
    bad.write_text('az_deg,x_mdeg,y_mdeg,z_mdeg\n0,0,0,0\n90,nan,0,0\n180,0,0,0\n270,0,0,0\n')

    enc = ros_loop.subscribe(EncoderState, '/encoder')
    cmd = ros_loop.subscribe(PointingCommand, '/pointing_command')
    corr = ros_loop.subscribe(PointingCorrection, '/pointing_correction')
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m', 'initial_az_deg': AZ0,
                                           'initial_el_deg': EL0, **TRACK})
    ros_loop.start('position_controller', {})
    ros_loop.start('trajectory_predict', {'profile': 'ramp', 'az_deg': AZ0, 'el_deg': EL0,
                                          'ramp_az_rate_deg_s': RATE, 'ramp_el_rate_deg_s': 0.0})
    ros_loop.start('tlc_lookup', {'enabled': False})

    res = call(ros_loop, '/tlc_lookup/build_table', rec_path)
    assert res.success, res.message + ros_loop.log('tlc_lookup')[-2000:]
    assert 'axis tilt' in res.message
    table_file = str(tmp_path / 'slew.tlc.csv')
    table = TlcTable.from_file(table_file)
    assert ros_loop.get_params('tlc_lookup', ['table_file'])['table_file'] == table_file

    # generous: the node processes start slowly on a loaded machine
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 60.0), \
        (f'mode {servo.last().mode if servo.last() else None}; '
         + ros_loop.log('position_controller')[-2000:] + ros_loop.log('velocity_loop_plant')[-1000:])
    time.sleep(8.0)                       # acquisition transient of the moving ramp
    t0 = time.monotonic()
    time.sleep(6.0)
    off = beam_errors(enc.since(t0), cmd.since(t0 - 1.0))
    assert all(m.el_offset_mdeg == 0.0 and m.xel_offset_mdeg == 0.0 for m in corr.since(t0))

    r = ros_loop.set_params('tlc_lookup', {'enabled': True})
    assert r[0].successful, r[0].reason
    time.sleep(8.0)                       # the correction steps in: servo transient
    t1 = time.monotonic()
    time.sleep(6.0)
    on = beam_errors(enc.since(t1), cmd.since(t1 - 1.0))
    assert len(off) > 200 and len(on) > 200
    rms_off = float(np.sqrt(np.mean(np.sum(off ** 2, axis=1))))
    rms_on = float(np.sqrt(np.mean(np.sum(on ** 2, axis=1))))
    print(f'true beam error rms: table off {rms_off:.2f} mdeg, on {rms_on:.2f} mdeg')
    # the size depends on where on the track the ramp is when the window starts (1.5-7 mdeg)
    assert rms_off > 1.5, f'the track must cause a visible beam error ({rms_off:.2f} mdeg)'
    assert rms_on < 0.5 * rms_off, (rms_off, rms_on)

    # the corrections published are the table's, at the encoder position
    m = corr.last()
    e = enc.last()
    assert m.source == 'tlc_lookup'
    c_el, c_xel = table.correction_mdeg(e.az_deg, e.el_deg)
    assert m.el_offset_mdeg == pytest.approx(float(c_el), abs=0.3)
    assert m.xel_offset_mdeg == pytest.approx(float(c_xel), abs=0.3)

    # a malformed table is refused with the reason; the previous table stays in use
    res = call(ros_loop, '/tlc_lookup/load_table', bad)
    assert not res.success and 'NaN' in res.message, res.message
    res = call(ros_loop, '/tlc_lookup/load_table', tmp_path / 'missing.csv')
    assert not res.success and 'cannot read' in res.message, res.message
    r = ros_loop.set_params('tlc_lookup', {'table_file': str(bad)})
    assert not r[0].successful and 'NaN' in r[0].reason
    assert ros_loop.get_params('tlc_lookup', ['table_file'])['table_file'] == table_file
    t2 = time.monotonic()
    time.sleep(1.0)
    after = corr.since(t2)
    assert len(after) > 20
    last, e = after[-1], enc.last()
    c_el, c_xel = table.correction_mdeg(e.az_deg, e.el_deg)
    assert last.el_offset_mdeg == pytest.approx(float(c_el), abs=0.3)
    assert abs(last.el_offset_mdeg) + abs(last.xel_offset_mdeg) > 0.5
    assert ros_loop.procs['tlc_lookup'].poll() is None


def test_plant_publishes_inclinometers_and_records(ros_loop, tmp_path):
    """With track_enabled the plant publishes /inclinometers; tlc_lookup records them."""
    from antenna_interfaces.msg import Inclinometers
    from antenna_pointing.core.tlc import read_recording
    incl = ros_loop.subscribe(Inclinometers, '/inclinometers')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    rec = tmp_path / 'rec.csv'
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m', **TRACK})
    ros_loop.start('tlc_lookup', {'record_file': str(rec)})
    assert wait_until(lambda: len(incl) > 10 and len(enc) > 10, 20.0), \
        ros_loop.log('velocity_loop_plant')[-2000:]

    def lines():            # tlc_lookup starts (and discovers the plant) after this probe does
        return rec.read_text().count('\n') if rec.exists() else 0
    assert wait_until(lambda: lines() >= 15, 20.0), (lines(), ros_loop.log('tlc_lookup')[-2000:])
    r = ros_loop.set_params('tlc_lookup', {'record_file': ''})
    assert r[0].successful
    time.sleep(0.5)
    m = incl.last()
    assert len(m.x_mdeg) == 4 and all(math.isfinite(v) for v in m.x_mdeg)
    data = read_recording(str(rec))
    assert data['x_mdeg'].shape[1] == 4 and len(data['az_deg']) >= 10
    # disabling the track stops the inclinometers; a bad track file is refused
    r = ros_loop.set_params('velocity_loop_plant', {'track_file': str(tmp_path / 'nope.csv')})
    assert not r[0].successful and 'cannot read' in r[0].reason
    r = ros_loop.set_params('velocity_loop_plant', {'track_enabled': False})
    assert r[0].successful
    time.sleep(0.5)
    n = len(incl)
    time.sleep(1.0)
    assert len(incl) == n
