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
from ros_harness import sim_s, stable_count, stamped_between, start_lockstep_loop, wait_until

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

    # in lock-step (sim time, ~5x real time: the 28 sim s of transients and windows cost ~6 s);
    # the controller's tick waits for the table's correction too (deterministic). The services
    # and parameters are answered in real time all the same
    enc = ros_loop.subscribe(EncoderState, '/encoder', depth=4000)
    cmd = ros_loop.subscribe(PointingCommand, '/pointing_command', depth=4000)
    corr = ros_loop.subscribe(PointingCorrection, '/pointing_correction', depth=4000)
    servo = ros_loop.subscribe(ServoState, '/servo_state', depth=4000)
    ros_loop.start('tlc_lookup', {'enabled': False, 'lockstep': True})
    res = call(ros_loop, '/tlc_lookup/build_table', rec_path)
    assert res.success, res.message + ros_loop.log('tlc_lookup')[-2000:]
    assert 'axis tilt' in res.message
    table_file = str(tmp_path / 'slew.tlc.csv')
    table = TlcTable.from_file(table_file)
    assert ros_loop.get_params('tlc_lookup', ['table_file'])['table_file'] == table_file
    start_lockstep_loop(ros_loop, {
        'position_controller': {},
        'trajectory_predict': {'profile': 'ramp', 'az_deg': AZ0, 'el_deg': EL0,
                               'ramp_az_rate_deg_s': RATE, 'ramp_el_rate_deg_s': 0.0}},
        {'model': 'dsn34m', 'initial_az_deg': AZ0, 'initial_el_deg': EL0, **TRACK},
        already_started=('tlc_lookup',))

    # generous: the node processes start slowly on a loaded machine
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 60.0), \
        (f'mode {servo.last().mode if servo.last() else None}; '
         + ros_loop.log('position_controller')[-2000:] + ros_loop.log('velocity_loop_plant')[-1000:])
    t0 = sim_s(servo.last()) + 8.0        # after the acquisition transient of the moving ramp
    assert wait_until(lambda: sim_s(enc.last()) >= t0 + 6.0, 60.0)
    off = beam_errors(stamped_between(enc, t0, t0 + 6.0), stamped_between(cmd, t0 - 1.0, t0 + 6.0))
    assert all(m.el_offset_mdeg == 0.0 and m.xel_offset_mdeg == 0.0
               for m in stamped_between(corr, t0, t0 + 6.0))

    r = ros_loop.set_params('tlc_lookup', {'enabled': True})
    assert r[0].successful, r[0].reason
    t1 = sim_s(servo.last()) + 8.0        # the correction steps in: servo transient
    assert wait_until(lambda: sim_s(enc.last()) >= t1 + 6.0, 60.0)
    on = beam_errors(stamped_between(enc, t1, t1 + 6.0), stamped_between(cmd, t1 - 1.0, t1 + 6.0))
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
    # disabling the track fades it out over TRACK_FADE_S, then the inclinometers stop; a bad
    # track file is refused
    from antenna_pointing.nodes.velocity_loop_plant import TRACK_FADE_S
    r = ros_loop.set_params('velocity_loop_plant', {'track_file': str(tmp_path / 'nope.csv')})
    assert not r[0].successful and 'cannot read' in r[0].reason
    def level(msgs):            # mean |x| of the inclinometers (they are noisy)
        return float(np.mean([abs(v) for m in msgs for v in m.x_mdeg]))
    full = level(list(incl.msgs)[-20:])
    r = ros_loop.set_params('velocity_loop_plant', {'track_enabled': False})
    assert r[0].successful
    t_off = time.monotonic()
    time.sleep(0.6 * TRACK_FADE_S)
    assert level(incl.since(t_off + 0.4 * TRACK_FADE_S)) < 0.9 * full       # fading
    # the fade counts plant ticks: under load it may take longer than TRACK_FADE_S of wall time
    n = stable_count(lambda: len(incl), timeout=3 * TRACK_FADE_S, hold_s=1.0)
    time.sleep(1.0)
    assert len(incl) == n and level([incl.last()]) < 0.1 * full


class EncoderFeed:
    """The probe publishes /encoder at 50 Hz from a thread (no plant needed): a slow azimuth
    ramp at EL0, so tlc_lookup answers every sample with a correction."""

    def __init__(self, loop, az0=AZ0, rate_deg_s=1.0, hz=50.0):
        import threading
        self.pub = loop.publisher(EncoderState, '/encoder')
        self.loop, self.az0, self.rate, self.dt = loop, az0, rate_deg_s, 1.0 / hz
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        t0 = time.monotonic()
        k = 0
        while not self.stop.is_set():
            m = EncoderState()
            m.header.stamp = self.loop.node.get_clock().now().to_msg()
            m.tick = k
            m.az_deg = m.beam_az_deg = (self.az0 + self.rate * k * self.dt) % 360.0
            m.el_deg = m.beam_el_deg = EL0
            self.pub.publish(m)
            k += 1
            time.sleep(max(0.0, t0 + k * self.dt - time.monotonic()))

    def close(self):
        self.stop.set()
        self.thread.join(2.0)


def max_gap_s(rec, t_from, t_to):
    """Longest interval (s, receive time) between messages of `rec` within [t_from, t_to]."""
    with rec.lock:
        ts = [t for t in rec.times if t_from <= t <= t_to]
    edges = [t_from] + ts + [t_to]
    return max(b - a for a, b in zip(edges, edges[1:]))


def diag_of(diags, key, node='tlc_lookup'):
    for arr in reversed(diags.msgs):
        for s in arr.status:
            if s.name == node:
                if key is None:
                    return s
                for kv in s.values:
                    if kv.key == key:
                        return kv.value
    return None


def test_large_build_keeps_corrections_flowing_and_bad_requests_refused(ros_loop, tmp_path):
    """An 11-MB recording (~1 s of parsing) is built while /pointing_correction keeps coming at
    the servo rate (no gap > 0.5 s; before the fix: one gap as long as the parse) and
    /diagnostics goes on; the new table is swapped in whole. An empty ~/load_table path, a
    table beyond the size limit, a record_file that is a directory or has no directory are
    refused with the reason (counted), the loaded table and the old record_file stay."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from antenna_pointing.core.tlc import MAX_TABLE_FILE_BYTES, build_table, read_recording
    az = np.arange(0.0, 360.0, 5.0)
    small = tmp_path / 'small.tlc.csv'
    TlcTable(az, 0 * az + 2.0, 0 * az + 3.0, 0 * az).to_file(str(small))
    rec = TrackModel(track_config({**TRACK, 'track_file': ''})).simulate_slew(
        sample_rate_hz=16.0)                                  # 115 000 rows
    big = tmp_path / 'big_slew.csv'
    write_recording(str(big), rec)
    size_mb = big.stat().st_size / 1e6
    assert size_mb > 10.0, size_mb
    back = read_recording(str(big))                          # what the node reads
    want = build_table(back['az_deg'], back['x_mdeg'], back['y_mdeg']).table

    corr = ros_loop.subscribe(PointingCorrection, '/pointing_correction', depth=1000)
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics', depth=1000)
    ros_loop.start('tlc_lookup', {'table_file': str(small)})
    feed = EncoderFeed(ros_loop, rate_deg_s=0.0)
    try:
        assert wait_until(lambda: len(corr) > 50, 30.0), ros_loop.log('tlc_lookup')[-2000:]
        assert corr.last().el_offset_mdeg == pytest.approx(-2.0)
        time.sleep(1.0)

        t0 = time.monotonic()
        res = call(ros_loop, '/tlc_lookup/build_table', big, timeout=60.0)
        t1 = time.monotonic()
        assert res.success, res.message + ros_loop.log('tlc_lookup')[-2000:]
        time.sleep(0.5)
        gap = max_gap_s(corr, t0, t1 + 0.3)
        print(f'build_table of a {size_mb:.1f}-MB recording: {t1 - t0:.2f} s, longest '
              f'/pointing_correction gap {gap:.3f} s')
        assert gap < 0.5, f'corrections stopped for {gap:.2f} s during the {t1 - t0:.2f}-s build'
        assert max_gap_s(diags, t0, t1 + 0.3) < 2.5
        # the built table is in use (swapped in at a tick: each message is one table's)
        c_el, c_xel = (float(c) for c in want.correction_mdeg(AZ0, EL0))
        built = corr.since(t1 + 0.3)
        assert built and all(c.el_offset_mdeg == pytest.approx(c_el, abs=1e-3)
                             and c.xel_offset_mdeg == pytest.approx(c_xel, abs=1e-3)
                             for c in built), (c_el, c_xel, built[-1:])
        during = corr.since(t0)
        assert all(c.el_offset_mdeg == pytest.approx(-2.0)
                   or c.el_offset_mdeg == pytest.approx(c_el, abs=1e-3) for c in during)
        table_file = ros_loop.get_params('tlc_lookup', ['table_file'])['table_file']
        assert table_file == str(tmp_path / 'big_slew.tlc.csv')

        # an empty path is refused with the core's reason and counted; the table stays
        before = corr.last()
        res = call(ros_loop, '/tlc_lookup/load_table', '')
        assert not res.success and 'no TLC table file given' in res.message, res.message
        r = ros_loop.set_params('tlc_lookup', {'table_file': ''})
        assert not r[0].successful and 'no TLC table file given' in r[0].reason
        assert ros_loop.get_params('tlc_lookup', ['table_file'])['table_file'] == table_file
        # a table beyond the size limit is refused before it is read
        huge = tmp_path / 'huge.csv'
        with open(huge, 'wb') as f:
            f.write(b'az_deg,x_mdeg,y_mdeg,z_mdeg\n')
            f.truncate(MAX_TABLE_FILE_BYTES + 1)
        res = call(ros_loop, '/tlc_lookup/load_table', huge)
        assert not res.success and 'limit' in res.message, res.message
        t2 = time.monotonic()
        time.sleep(0.5)
        after = corr.since(t2)
        assert len(after) > 10 and all(c.el_offset_mdeg == pytest.approx(c_el, abs=1e-3)
                                       for c in after), (before, after[-1:])

        # record_file: a directory, a missing directory: refused, the old value stays
        for bad, word in ((str(tmp_path), 'directory'),
                          (str(tmp_path / 'no_such_dir' / 'rec.csv'), 'does not exist')):
            r = ros_loop.set_params('tlc_lookup', {'record_file': bad})
            assert not r[0].successful and word in r[0].reason, (bad, r[0].reason)
        assert ros_loop.get_params('tlc_lookup', ['record_file'])['record_file'] == ''
        assert wait_until(lambda: diag_of(diags, 'refused/tlc_lookup/load_table') == '2', 3.0), \
            diag_of(diags, 'refused/tlc_lookup/load_table')
        # a refused ~/load_table is a refused request, not also a rejected parameter: the
        # three rejected parameters are the three set_params above
        assert wait_until(lambda: diag_of(diags, 'rejected_parameters') == '3', 3.0), \
            diag_of(diags, 'rejected_parameters')
        st = diag_of(diags, None)
        assert st.level == DiagnosticStatus.OK and diag_of(diags, 'recording') == 'False', st
        assert ros_loop.procs['tlc_lookup'].poll() is None
    finally:
        feed.close()
