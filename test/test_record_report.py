"""Record the running loop to MCAP (`antenna-pointing record`, a separate process) and report on it.

plant + controller + trajectory (ramp) as separate processes; `python -m antenna_pointing.record`
records ~5 s like `ros2 bag record -s mcap` would; the file is checked with mcap's own reader
(ROS 2 profile, ros2msg schemas with nested definitions, cdr channels, ~50 Hz loop topics) and
`report` turns it into figures and a summary.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from antenna_interfaces.msg import ServoState

from cli_checks import one_line_error

from ros_harness import wait_until

# the tests that start ROS processes are marked integration one by one; the bad-input tests at
# the end run no ROS process (the record CLI refuses before rclpy.init)
integration = pytest.mark.integration

RAMP = {'profile': 'ramp', 'ramp_az_rate_deg_s': 0.02, 'ramp_el_rate_deg_s': -0.01}


@pytest.fixture
def recording(ros_loop, tmp_path):
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m'})
    ros_loop.start('position_controller', {'kp': 0.6, 'ki': 0.06})
    ros_loop.start('trajectory_predict', RAMP)
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'TRACK', 30.0), \
        ros_loop.log('position_controller')[-2000:]
    time.sleep(6.0)     # the ramp started before the loop tracked: let it be acquired
    path = tmp_path / 'loop.mcap'
    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.record', str(path),
                           '--duration', '5'], env=ros_loop.env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert path.is_file() and 'wrote' in proc.stdout, proc.stdout
    return path


@integration
def test_recording_is_standard_ros2_mcap_and_reports(recording, tmp_path):
    from mcap.reader import make_reader
    with open(recording, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == 'ros2'
    channels = {c.topic: c for c in summary.channels.values()}
    for topic in ('/pointing_command', '/encoder', '/velocity_command', '/servo_state',
                  '/diagnostics', '/joint_states'):
        assert topic in channels, sorted(channels)
    schemas = summary.schemas
    for c in channels.values():
        assert c.message_encoding == 'cdr'
        s = schemas[c.schema_id]
        assert s.encoding == 'ros2msg' and re.fullmatch(r'\w+/msg/\w+', s.name), s
    servo_schema = schemas[channels['/servo_state'].schema_id]
    assert servo_schema.name == 'antenna_interfaces/msg/ServoState'
    text = servo_schema.data.decode()
    assert 'MSG: antenna_interfaces/msg/ServoAxis' in text and 'MSG: std_msgs/msg/Header' in text
    assert 'float64 servo_error_mdeg' in text
    counts = {channels_by_id.topic: n for channels_by_id, n in
              ((summary.channels[cid], n) for cid, n in summary.statistics.channel_message_counts
               .items())}
    # 5 s from the first message at the 50 Hz servo rate (250 messages); per-topic discovery on a
    # busy machine can still start a topic late, so at least 1.5 s worth of each, and the spacing
    # of the recorded messages is the servo period
    for topic in ('/encoder', '/servo_state', '/velocity_command', '/joint_states',
                  '/pointing_command'):
        assert 75 <= counts[topic] <= 280, counts
    assert counts['/diagnostics'] >= 3, counts
    with open(recording, 'rb') as f:
        t_enc = [m.log_time for _, _, m in make_reader(f).iter_messages(topics=['/encoder'])]
    dt_ms = np.median(np.diff(t_enc)) * 1e-6
    assert 15.0 < dt_ms < 25.0, dt_ms          # 50 Hz

    # every message decodes with the schema's type
    from rclpy.serialization import deserialize_message
    from antenna_pointing.record import message_class
    with open(recording, 'rb') as f:
        n = 0
        for schema, channel, message in make_reader(f).iter_messages(topics=['/servo_state']):
            m = deserialize_message(message.data, message_class(schema.name))
            assert m.mode == 'TRACK'
            n += 1
    assert n == counts['/servo_state']

    out = tmp_path / 'report'
    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.report', str(recording),
                           '--out', str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for png in ('servo_error.png', 'error_scatter.png', 'error_spectrum.png', 'limiters.png'):
        assert (out / png).stat().st_size > 5000, png
    summary_txt = (out / 'summary.txt').read_text()
    assert summary_txt == proc.stdout.split('wrote: ')[0]
    rms = {ax: float(v) for ax, v in
           re.findall(r'servo error (AZ|EL): rms ([0-9.]+) mdeg', summary_txt)}
    assert set(rms) == {'AZ', 'EL'}
    assert all(0.0 <= v < 5.0 for v in rms.values()), rms      # the ramp is tracked
    assert re.search(r'/servo_state\s+\d+', summary_txt)


@integration
def test_record_stops_cleanly_on_sigint(ros_loop, tmp_path):
    """Ctrl-C ends the recorder with a complete (readable) file; nothing is published here, so
    it says so and exits 1 (test_record_write_error_and_empty_recording_exit_codes)."""
    from mcap.reader import make_reader
    path = tmp_path / 'sigint.mcap'
    proc = subprocess.Popen([sys.executable, '-m', 'antenna_pointing.record', str(path),
                             '--topics', '/encoder', '/diagnostics'], env=ros_loop.env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_until(path.exists, 20.0)
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1 and 'warning: no message was received' in err, out + err
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert sorted(c.topic for c in summary.channels.values()) == ['/diagnostics', '/encoder']


@integration
def test_record_unknown_topic_is_refused(ros_loop, tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.record',
                           str(tmp_path / 'x.mcap'), '--topics', '/nonsense'], env=ros_loop.env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'unknown topic' in proc.stderr, proc.stderr


# -- bad input (no ROS process): one-line errors, exit 2 ----------------------------------------

class _NoRosNode:
    """Stands in for an rclpy node: the Recorder only subscribes through it."""

    def create_subscription(self, *args, **kwargs):
        return None

    def destroy_subscription(self, sub):
        pass




@pytest.mark.parametrize('duration', ['nan', 'inf', '-1', '0'])
def test_record_refuses_a_bad_duration(tmp_path, capsys, duration):
    from antenna_pointing import record
    path = tmp_path / 'x.mcap'
    assert record.main([str(path), '--duration', duration]) == 2
    one_line_error(capsys, '--duration', 'finite and > 0', 'Ctrl-C')
    assert not path.exists()


def test_record_refuses_a_missing_folder_and_never_creates_it(tmp_path, capsys):
    from antenna_pointing import record
    missing = tmp_path / 'nonexistent_dir'
    assert record.main([str(missing / 'x.mcap'), '--duration', '1']) == 2
    one_line_error(capsys, str(missing), 'does not exist')
    assert record.main([str(tmp_path), '--duration', '1']) == 2
    one_line_error(capsys, 'is a directory')
    with pytest.raises(FileNotFoundError, match='does not exist'):
        record.Recorder(_NoRosNode(), missing / 'x.mcap', ['/servo_state'])
    assert not missing.exists()


def test_record_with_a_mistyped_type_leaves_an_existing_file(tmp_path):
    """The types are looked up before the file is opened: a mistyped one emptied an existing
    recording of that name."""
    from antenna_pointing import record
    path = tmp_path / 'precious.mcap'
    path.write_bytes(b'x' * 1000)
    with pytest.raises(FileNotFoundError, match='std_msgs/msg/Nope'):
        record.Recorder(_NoRosNode(), path, {'/x': 'std_msgs/msg/Nope'})
    assert path.read_bytes() == b'x' * 1000


def test_record_bad_topic_name_is_one_line_error_and_leaves_the_file(tmp_path, capsys):
    """Audit rec-1 (high): '/bad topic' reached create_subscription after the output file was
    opened: a traceback (exit 1) and the recording of that name cut to its 52-byte header.
    rcl's name check now runs first, in parse_topics (before rclpy.init) and in Recorder."""
    from antenna_pointing import record
    path = tmp_path / 'precious.mcap'
    path.write_bytes(b'x' * 1000)
    for bad in ('/bad topic:std_msgs/msg/String', '/1abc:std_msgs/msg/String',
                '/a//b:std_msgs/msg/String'):
        assert record.main([str(path), '--duration', '1', '--topics', bad]) == 2
        one_line_error(capsys, 'invalid topic name', bad.split(':')[0])
        assert path.read_bytes() == b'x' * 1000
    with pytest.raises(ValueError, match="invalid topic name '/bad topic'"):
        record.Recorder(_NoRosNode(), path, {'/bad topic': 'std_msgs/msg/String'})
    assert path.read_bytes() == b'x' * 1000


def test_record_refuses_a_mistyped_type_before_ros_starts(tmp_path, capsys, monkeypatch):
    """The types are looked up with the names, before rclpy.init (the README's one `error:`
    line and exit 2 for bad input; the file of that name untouched)."""
    import rclpy
    from antenna_pointing import record

    def no_init(*a, **k):
        raise AssertionError('ROS started before the topic types were checked')
    monkeypatch.setattr(rclpy, 'init', no_init)
    path = tmp_path / 'precious.mcap'
    path.write_bytes(b'x' * 1000)
    assert record.main([str(path), '--topics', '/x:std_msgs/msg/Nope']) == 2
    one_line_error(capsys, 'no .msg definition for std_msgs/msg/Nope')
    assert path.read_bytes() == b'x' * 1000


def test_record_refuses_an_existing_recording_without_force(tmp_path, capsys):
    """Audit rec-10: `record run1.mcap` run again erased the first run without a word."""
    from antenna_pointing import record
    path = tmp_path / 'run1.mcap'
    path.write_bytes(b'x' * 1000)
    assert record.main([str(path), '--duration', '1']) == 2
    one_line_error(capsys, 'run1.mcap', 'holds 1000 bytes', '--force')
    assert path.read_bytes() == b'x' * 1000
    path.write_bytes(b'')                      # an empty file holds no recording
    assert record.existing_recording_error(path) is None


class _DiskFillsAfter:
    """A file whose disk fills after `limit` bytes (what the Recorder opens, in its place)."""

    def __init__(self, f, limit: int):
        self._f, self._left = f, limit

    def write(self, data):
        if len(data) > self._left:
            import errno
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._left -= len(data)
        return self._f.write(data)

    def __getattr__(self, name):         # tell, flush, close
        return getattr(self._f, name)


def test_recorder_write_error_is_kept_not_raised(tmp_path, monkeypatch):
    """Audit rec-4: a full disk's OSError in a chunk flush (inside a subscription callback) or in
    close() was a traceback; the recorder now stops writing, keeps the error, and closes the
    file; what reached the disk before stays readable. On /dev/full the header fails already:
    an OSError from the constructor (the CLI's one error line), no subscription left behind."""
    import builtins
    import errno
    from antenna_pointing import record, report
    path = tmp_path / 'full.mcap'
    monkeypatch.setattr(record, 'open', lambda p, mode: _DiskFillsAfter(builtins.open(p, mode),
                                                                        15_000), raising=False)
    rec = record.Recorder(_NoRosNode(), path, ['/servo_state'])
    n = 1500                                    # 30 s at 50 Hz: the chunk flushed every 2 s
    for k in range(n):
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        rec.write('/servo_state', m, t_ns=10**18 + k * 20_000_000)
    counts = rec.close()                        # no exception
    assert rec.error is not None and rec.error.errno == errno.ENOSPC
    assert 0 < counts['/servo_state'] < n       # the messages after the failed flush: dropped
    r = report.read_recording(path)             # the flushed chunks before it are there
    assert r.truncated and 0 < len(r['/servo_state'][1]) <= counts['/servo_state']
    monkeypatch.undo()

    class Subs(_NoRosNode):
        made = 0

        def create_subscription(self, *a, **k):
            Subs.made += 1
            return Subs.made

        def destroy_subscription(self, sub):
            Subs.made -= 1
    with pytest.raises(OSError) as exc:
        record.Recorder(Subs(), '/dev/full', ['/servo_state', '/encoder'])
    assert exc.value.errno == errno.ENOSPC and Subs.made == 0


def test_recorder_without_mcap_writer_flush_records_unchunked(tmp_path, monkeypatch):
    """Review rec-4: Writer.flush() is new in mcap (1.6 has it); with an older mcap every
    recording longer than 2 s was an AttributeError out of the subscription callback. Without
    it the recorder writes unchunked (each message to the file at once), so the 2-s flush still
    holds, and ``note`` says why (the CLI and the demo print it)."""
    import mcap.writer
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    monkeypatch.delattr(mcap.writer.Writer, 'flush')        # as an mcap before Writer.flush()
    path = tmp_path / 'old.mcap'
    rec = Recorder(_NoRosNode(), path, ['/servo_state'])
    for k in range(200):                                    # 4 s at 50 Hz: flushed twice
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        rec.write('/servo_state', m, t_ns=10**18 + k * 20_000_000)
    assert rec.error is None
    assert not rec.chunked and 'has no Writer.flush()' in rec.note and 'mcap>=1.6' in rec.note
    killed = tmp_path / 'killed.mcap'
    killed.write_bytes(path.read_bytes())                   # a SIGKILL here
    r = report.read_recording(killed)
    assert r.truncated and len(r['/servo_state'][1]) >= 200 - 2 * 50
    assert rec.close() == {'/servo_state': 200} and rec.error is None
    assert len(report.read_recording(path)['/servo_state'][1]) == 200
    monkeypatch.undo()
    assert Recorder(_NoRosNode(), tmp_path / 'new.mcap', ['/servo_state']).note is None


def test_recorder_fsyncs_at_each_flush(tmp_path, monkeypatch):
    """Review rec-5: "a power loss loses at most 2 s" was promised, but nothing was fsynced
    (mcap's Writer.flush() does not): the chunks waited in the page cache for the kernel's
    writeback, about 30 s. Each 2-s flush fsyncs the file now, after the chunk is written, and
    close() once more; /dev/null (which fsync refuses, EINVAL) records as before. Review rec2-6:
    the file's directory is fsynced once too, at the start (the new entry; a power loss on vfat
    could lose the whole file), and never again."""
    import stat
    from antenna_pointing import record
    synced, dirs = [], []
    real_fsync = os.fsync

    def fsync(fd):
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            dirs.append((st.st_dev, st.st_ino, len(synced)))
        else:
            synced.append(st.st_size)
        real_fsync(fd)
    monkeypatch.setattr(record.os, 'fsync', fsync)
    rec = record.Recorder(_NoRosNode(), tmp_path / 'run.mcap', ['/servo_state'])
    for k in range(1500):                                   # 30 s at 50 Hz
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        rec.write('/servo_state', m, t_ns=10**18 + k * 20_000_000)
        if k == 1499:
            n_flushes = len(synced)
    rec.close()
    assert n_flushes == 14, synced                          # every 2 s of the 29.98 s
    assert synced == sorted(set(synced)) and len(synced) == 15     # each after new data; close
    assert synced[-1] == (tmp_path / 'run.mcap').stat().st_size
    st = tmp_path.stat()
    assert dirs == [(st.st_dev, st.st_ino, 0)], dirs       # its directory, once, at the start
    synced.clear()
    null = record.Recorder(_NoRosNode(), '/dev/null', ['/servo_state'])
    for k in range(200):
        null.write('/servo_state', ServoState(), t_ns=10**18 + k * 20_000_000)
    assert null.close() == {'/servo_state': 200} and null.error is None and synced == []


@pytest.mark.parametrize('code', ['EINVAL', 'EROFS', 'ENOTSUP', 'EIO', 'ENOSPC'])
def test_recorder_goes_on_where_the_filesystem_cannot_fsync(tmp_path, monkeypatch, code):
    """Review rec2-3: a regular file whose filesystem has no fsync (VirtualBox shared folders:
    EINVAL; some network mounts: EROFS, ENOTSUP) stopped the recording at its first 2-s flush,
    as a write error: the rest dropped, no summary, exit 2. Those errors turn the fsync off now,
    with ``fsync_note``, and the recording goes on to a complete file; EIO and ENOSPC from fsync
    (the data did not reach the disk) are write errors still."""
    import errno
    import stat
    from antenna_pointing import record, report
    calls = []

    def fsync(fd):
        if stat.S_ISDIR(os.fstat(fd).st_mode):      # (the directory's: test above)
            return
        calls.append(fd)
        raise OSError(getattr(errno, code), os.strerror(getattr(errno, code)))
    monkeypatch.setattr(record.os, 'fsync', fsync)
    path = tmp_path / 'run.mcap'
    rec = record.Recorder(_NoRosNode(), path, ['/servo_state'])
    for k in range(500):                                    # 10 s at 50 Hz: 4 flushes
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        rec.write('/servo_state', m, t_ns=10**18 + k * 20_000_000)
    counts = rec.close()
    r = report.read_recording(path)
    if code in ('EIO', 'ENOSPC'):
        assert rec.error is not None and rec.error.errno == getattr(errno, code)
        assert counts['/servo_state'] < 500 and rec.fsync_note is None
        return
    assert rec.error is None and counts == {'/servo_state': 500}
    assert not r.truncated and len(r['/servo_state'][1]) == 500
    assert 'cannot fsync' in rec.fsync_note and 'not necessarily the disk' in rec.fsync_note
    assert len(calls) == 1                          # the first flush's: then off


@integration
def test_record_write_error_and_empty_recording_exit_codes(tmp_path):
    """`record /dev/full`: one error line, exit 2 (a traceback, exit 1 before); nothing received:
    a warning and exit 1 (it was exit 0, so `record x && report x` passed on no data). Both give
    up DISCOVERY_GRACE_S + --duration after the start (no publisher here)."""
    from antenna_pointing.record import DISCOVERY_GRACE_S
    runs = {name: subprocess.Popen([sys.executable, '-m', 'antenna_pointing.record', out,
                                    '--duration', '0.1', '--topics', '/encoder'],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for name, out in (('full', '/dev/full'), ('empty', str(tmp_path / 'e.mcap')))}
    res = {name: (p.wait(timeout=DISCOVERY_GRACE_S + 40),) + p.communicate() for name, p in
           runs.items()}
    rc, out, err = res['full']
    assert rc == 2 and 'Traceback' not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and re.fullmatch(r"error: cannot (write recording|record to) "
                                            r"'/dev/full': No space left on device.*",
                                            lines[0]), err
    rc, out, err = res['empty']
    assert rc == 1 and 'wrote' in out and '/encoder 0' in out, out + err
    assert err.startswith('warning: no message was received on any topic'), err


def _small_mcap(path):
    from antenna_pointing.record import Recorder
    rec = Recorder(_NoRosNode(), path, ['/servo_state'])
    for k in range(1, 40):
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        m.az.servo_error_mdeg = 0.1 * k
        rec.write('/servo_state', m, t_ns=k * 20_000_000)
    rec.close()
    return path


def test_report_says_how_many_servo_errors_were_not_finite(tmp_path, capsys):
    """3 finite servo errors of 39: the statistics say they are over 3 ticks (they read as the
    run's); none finite: the report is still written (the scatter plot's NaN limits ended it
    with a misleading "cannot read recording")."""
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    for name, finite in (('few.mcap', 3), ('none.mcap', 0)):
        rec = Recorder(_NoRosNode(), tmp_path / name, ['/servo_state'])
        for k in range(1, 40):
            m = ServoState()
            m.mode, m.ticks = 'TRACK', k
            m.az.servo_error_mdeg = m.el.servo_error_mdeg = 0.1 * k if k <= finite else math.nan
            rec.write('/servo_state', m, t_ns=k * 20_000_000)
        rec.close()
    assert report.main([str(tmp_path / 'few.mcap')]) == 0
    out = capsys.readouterr().out
    assert 'rms 0.2160 mdeg, peak 0.3000 mdeg (over 3 of 39 ticks: 36 not finite' in out, out
    assert report.main([str(tmp_path / 'none.mcap')]) == 0
    out = capsys.readouterr().out
    assert 'servo error AZ: no finite sample in 39 tick(s)' in out, out
    assert (tmp_path / 'none_report' / 'error_scatter.png').stat().st_size > 1000


def test_report_times_a_lockstep_recording_by_its_stamps(tmp_path, capsys):
    """Audit (helper-61, medium): the report timed /servo_state by the recorder's wall clock:
    a lock-step demo at 1.6x real time read 79 Hz for its 50-Hz loop, 40.7 s for 29.7 s, and
    the spectrum's frequencies 1.6x too high. The header stamps (sim time) are used now."""
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    from builtin_interfaces.msg import Time as TimeMsg
    rec = Recorder(_NoRosNode(), tmp_path / 'ls.mcap', ['/servo_state'])
    for k in range(1, 501):
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        ns = 1_000_000_000_000 + k * 20_000_000          # sim time: 50 Hz
        m.header.stamp = TimeMsg(sec=ns // 10**9, nanosec=ns % 10**9)
        rec.write('/servo_state', m, t_ns=k * 12_500_000)  # received at 80 Hz (wall clock)
    rec.close()
    r = report.read_recording(tmp_path / 'ls.mcap')
    s = report.servo_series(r)
    assert s['t'][-1] == pytest.approx(499 * 0.02)
    text = report.summary_text('ls.mcap', r, s)
    assert 'duration: 9.98 s' in text and '(50.00 Hz)' in text, text
    # a message before the clock started (zero stamp) first: placed by its receive time, the
    # rest on the stamps (it had put the whole topic on receive times; review helper-65)
    rec = Recorder(_NoRosNode(), tmp_path / 'ls0.mcap', ['/servo_state'])
    for k in range(0, 501):
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        if k:
            ns = 1_000_000_000_000 + k * 20_000_000
            m.header.stamp = TimeMsg(sec=ns // 10**9, nanosec=ns % 10**9)
        rec.write('/servo_state', m, t_ns=(k + 1) * 12_500_000)
    rec.close()
    r = report.read_recording(tmp_path / 'ls0.mcap')
    s = report.servo_series(r)
    assert s['stamped'] and s['t'][-1] == pytest.approx(499 * 0.02 + 0.0125)
    assert np.all(np.diff(s['t']) > 0)


def test_report_bad_recording_is_a_one_line_error_with_a_reason(tmp_path, capsys):
    from antenna_pointing import report
    (tmp_path / 'empty.mcap').write_bytes(b'')
    (tmp_path / 'SOMEDIR').mkdir()
    good = _small_mcap(tmp_path / 'good.mcap')
    (tmp_path / 'trunc.mcap').write_bytes(good.read_bytes()[:200])
    for name, why in (('empty.mcap', 'empty file'), ('SOMEDIR', 'is a directory'),
                      ('missing.mcap', 'no such file')):
        assert report.main([str(tmp_path / name)]) == 2
        one_line_error(capsys, name, why)
    assert report.main([str(tmp_path / 'trunc.mcap')]) == 2
    line = one_line_error(capsys, 'trunc.mcap')
    assert re.search(r"trunc\.mcap': \S", line), line      # a reason after the colon
    assert not (tmp_path / 'trunc_report').exists()        # no folder left for a bad file


def test_report_refuses_a_bad_out_folder_before_reading(tmp_path, capsys, monkeypatch):
    from antenna_pointing import report
    good = _small_mcap(tmp_path / 'good.mcap')

    def no_read(path):
        raise AssertionError('read the recording before --out was checked')
    monkeypatch.setattr(report, 'read_recording', no_read)
    missing = tmp_path / 'nonexistent_dir'
    assert report.main([str(good), '--out', str(missing / 'r')]) == 2
    one_line_error(capsys, '--out', 'does not exist')
    assert not missing.exists()
    assert report.main([str(good), '--out', str(good)]) == 2
    one_line_error(capsys, '--out', 'not a directory')
    monkeypatch.undo()
    assert report.main([str(good), '--out', str(tmp_path / 'r')]) == 0
    assert (tmp_path / 'r' / 'summary.txt').is_file()


def _stamp(ns):
    from builtin_interfaces.msg import Time as TimeMsg
    return TimeMsg(sec=ns // 10**9, nanosec=ns % 10**9)


def test_report_reads_a_killed_recording_up_to_its_last_flush(tmp_path, capsys):
    """Audit rec-2: a recording whose end is missing (the recorder killed, the disk full) was
    refused whole ("unknown (opcode 19) record has length ..."), and with mcap's 1 MiB chunks a
    killed 60-s recording held no message at all. The file on disk while the recorder runs is
    what a SIGKILL leaves (nothing is buffered in Python between the 2-s flushes): report reads
    it, says it is truncated and how many messages it read, and at most 2 s were lost."""
    from antenna_interfaces.msg import EncoderState
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    path = tmp_path / 'run.mcap'
    rec = Recorder(_NoRosNode(), path, ['/servo_state', '/encoder'])
    n_ticks = 3000                                   # 60 s at 50 Hz
    kept_s = []
    for k in range(1, n_ticks + 1):
        if k % 500 == 0:                             # "killed" after 10, 20, ... 50 s
            r = report.read_recording(path)
            n_read = sum(len(e[1]) for e in r.values())
            assert r.truncated
            kept_s.append((2 * (k - 1) - n_read) / (2 * 50))
        ns = 10**12 + k * 20_000_000
        m = ServoState()
        m.mode, m.ticks, m.header.stamp = 'TRACK', k, _stamp(ns)
        m.az.servo_error_mdeg = m.el.servo_error_mdeg = math.sin(k / 10)
        rec.write('/servo_state', m, t_ns=ns)
        e = EncoderState()
        e.header.stamp = _stamp(ns)
        rec.write('/encoder', e, t_ns=ns + 1000)
    killed = tmp_path / 'killed.mcap'
    killed.write_bytes(path.read_bytes())            # the recorder "killed" here
    rec.close()
    assert report.main([str(killed)]) == 0
    out = capsys.readouterr().out
    got = re.search(r'truncated recording: killed\.mcap ends without its MCAP summary .*?; '
                    r'(\d+) messages read', out)
    assert got, out
    n_read = int(got.group(1))
    lost_s = (2 * n_ticks - n_read) / (2 * 50)       # 2 topics at 50 Hz
    assert 0 < lost_s <= 2.05, lost_s
    assert all(0 <= x <= 2.05 for x in kept_s), kept_s       # seconds lost at each "kill"
    # the loop goes quiet after 1 s: the recorder's idle loop flushes those messages 2 s on
    quiet = Recorder(_NoRosNode(), tmp_path / 'quiet.mcap', ['/servo_state'])
    for k in range(50):
        quiet.write('/servo_state', ServoState(), t_ns=10**18 + k * 20_000_000)
    quiet.flush_if_due(10**18 + 3 * 10**9)
    assert len(report.read_recording(tmp_path / 'quiet.mcap')['/servo_state'][1]) == 50
    quiet.close()
    servo_ticks = int(re.search(r'servo ticks: (\d+) \(50\.00 Hz\)', out).group(1))
    assert servo_ticks >= n_ticks - 101
    assert (tmp_path / 'killed_report' / 'servo_error.png').stat().st_size > 5000


def _servo_run(path, stamps_ns, recv_ns):
    from antenna_pointing.record import Recorder
    rec = Recorder(_NoRosNode(), path, ['/servo_state'])
    for k, (st, rv) in enumerate(zip(stamps_ns, recv_ns)):
        m = ServoState()
        m.mode, m.ticks = 'TRACK', k
        if st:
            m.header.stamp = _stamp(st)
        rec.write('/servo_state', m, t_ns=rv)
    rec.close()
    return path


def test_report_time_base_per_stamp_segment_and_always_said(tmp_path):
    """Audit rec-3: one stamp going back (a lock-step plant restarted) or one zero stamp put the
    whole of /servo_state on the wall-clock receive times, silently: 80 Hz for a 50-Hz loop. The
    stamps are used per monotone segment now, and a "time base" line says which times are used."""
    from antenna_pointing import report
    epoch, wall = 1767225600 * 10**9, 1798100000 * 10**9
    recv = [wall + k * 12_500_000 for k in range(1000)]          # received at 80 Hz
    plain = _servo_run(tmp_path / 'plain.mcap', [epoch + k * 20_000_000 for k in range(1000)],
                       recv)
    restart = _servo_run(tmp_path / 'restart.mcap',
                         [epoch + (k % 500) * 20_000_000 for k in range(1000)], recv)
    zero = _servo_run(tmp_path / 'zero.mcap',
                      [0 if k == 300 else epoch + k * 20_000_000 for k in range(1000)], recv)
    texts = {}
    for p in (plain, restart, zero):
        r = report.read_recording(p)
        s = report.servo_series(r)
        texts[p.stem] = report.summary_text(p, r, s)
        assert s['stamped'] and np.all(np.diff(s['t']) >= 0), p
        assert '(50.00 Hz)' in texts[p.stem], texts[p.stem]
    assert 'time base: /servo_state header stamps\n' in texts['plain']
    assert 'duration: 19.98 s' in texts['plain']
    # two 9.98-s segments of sim time joined by the 12.5-ms receive-time gap
    assert 'duration: 19.97 s' in texts['restart'], texts['restart']
    assert re.search(r'time base: /servo_state header stamps in 2 segment\(s\) \(a stamp went '
                     r'back 1 time', texts['restart']), texts['restart']
    assert re.search(r'time base: /servo_state header stamps in 2 segment\(s\) \(1 zero stamp',
                     texts['zero']), texts['zero']
    # no header at all: the receive times, and said so
    r = report.read_recording(_servo_run(tmp_path / 'nost.mcap', [0] * 100, recv[:100]))
    text = report.summary_text('nost', r, report.servo_series(r))
    assert 'time base: /servo_state receive times (every header stamp is zero)' in text, text
    assert '(80.00 Hz)' in text


def test_report_duration_without_servo_state_is_one_topics_span(tmp_path):
    """Audit rec-5: without /servo_state the duration was max - min over all topics, each on
    its own time base: a lock-step /encoder (sim-time stamps) beside a topic on receive times
    (wall clock) read 3.1e7 s for a 10-s run."""
    from antenna_interfaces.msg import EncoderState
    from std_msgs.msg import String
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    epoch, wall = 1767225600 * 10**9, 1798100000 * 10**9
    rec = Recorder(_NoRosNode(), tmp_path / 'ls.mcap',
                   {'/encoder': 'antenna_interfaces/msg/EncoderState',
                    '/note': 'std_msgs/msg/String'})
    for k in range(500):
        e = EncoderState()
        e.header.stamp = _stamp(epoch + k * 20_000_000)
        rec.write('/encoder', e, t_ns=wall + k * 12_500_000)
        if k % 50 == 0:
            rec.write('/note', String(data='x'), t_ns=wall + k * 12_500_000)
    rec.close()
    r = report.read_recording(tmp_path / 'ls.mcap')
    text = report.summary_text('ls', r, report.servo_series(r))
    assert 'duration: 9.98 s (the longest span of one topic: /encoder)' in text, text
    assert ('time base: each topic its own: /encoder header stamps; /note receive times (no '
            'header stamp)') in text, text


def _servo_summary(path):
    from antenna_pointing import report
    r = report.read_recording(path)
    s = report.servo_series(r)
    return s, report.summary_text(path, r, s)


def test_report_a_stray_stamp_does_not_shift_the_rest(tmp_path):
    """Review rec-1: one stamp out of line (a message delivered 1 s late, a stamp 100 s in the
    past or the future) started a segment, and the next good message went on from it: the rest
    of /servo_state moved by the stray's error, 20.98 s and 47.6 Hz or 119.98 s and 8.3 Hz for a
    19.98-s 50-Hz run. A lone stray is placed by its receive time now, and said so; the tick rate
    is the median step, which 25 lost ticks (a 0.5-s hole, no break) do not lower either."""
    wall = 1798100000 * 10**9
    stamps = [wall + k * 20_000_000 for k in range(1000)]
    recv = [x + 3_000_000 for x in stamps]                       # a real-time loop, 3-ms latency
    cases = {}
    order = sorted(range(1000), key=lambda k: recv[k] if k != 500 else recv[550] + 1000)
    cases['delayed1s'] = ([stamps[k] for k in order], [recv[k] if k != 500 else recv[550] + 1000
                                                       for k in order])
    for name, off_ns in (('past100', -100 * 10**9), ('future100', 100 * 10**9),
                         ('future05', 500_000_000)):
        cases[name] = ([x + off_ns if k == 500 else x for k, x in enumerate(stamps)], recv)
    for name, (st, rv) in cases.items():
        s, text = _servo_summary(_servo_run(tmp_path / f'{name}.mcap', st, rv))
        assert 'duration: 19.98 s' in text and '(50.00 Hz)' in text, (name, text)
        assert re.search(r'time base: /servo_state header stamps; 1 stray stamp\(s\) out of line '
                         r'.* placed by their receive times', text), (name, text)
        assert 'ServoState, 50.0 Hz' in text, (name, text)
        assert np.all(np.diff(s['t']) >= 0), name
        assert s['t'][-1] == pytest.approx(19.98) and s['t'][600] == pytest.approx(12.0), name
    kept = [k for k in range(1000) if not 400 <= k < 425]        # 25 ticks lost: a 0.5-s hole
    s, text = _servo_summary(_servo_run(tmp_path / 'hole.mcap', [stamps[k] for k in kept],
                                        [recv[k] for k in kept]))
    assert 'duration: 19.98 s' in text and 'servo ticks: 975 (50.00 Hz)' in text, text
    assert 'time base: /servo_state header stamps\n' in text, text


def test_report_a_forward_stamp_jump_is_a_segment_break(tmp_path):
    """Review rec-3: a lock-step plant restarted at a later epoch (common.py: the old epoch, a
    later one or an earlier one) keeps the stamps monotone, and the day between the epochs was
    counted as time: 86409.98 s and 0.01 Hz for a 20-s run. A step far beyond the receive-time
    step (FORWARD_BREAK_S + FORWARD_BREAK_RATIO x it, at the topic's speed) starts a segment now;
    a real pause, in the receive times too (the loop stalled 5 s), stays time."""
    from antenna_pointing import report
    epoch, wall = 1767225600 * 10**9, 1798100000 * 10**9
    recv = [wall + k * 12_500_000 for k in range(1000)]          # lock-step at 1.6x real time
    day = 86400 * 10**9
    s, text = _servo_summary(_servo_run(
        tmp_path / 'later.mcap', [epoch + k * 20_000_000 + (day if k >= 500 else 0)
                                  for k in range(1000)], recv))
    assert 'duration: 19.97 s' in text and '(50.00 Hz)' in text, text
    assert re.search(r'time base: /servo_state header stamps in 2 segment\(s\) \(a stamp jumped 1 '
                     r'time\(s\) more than 1 s \+ 10x the usual step ahead', text), text
    assert report.FORWARD_BREAK_S == 1.0 and report.FORWARD_BREAK_RATIO == 10.0
    stall = [wall + k * 20_000_000 + (5 * 10**9 if k >= 500 else 0) for k in range(1000)]
    s, text = _servo_summary(_servo_run(tmp_path / 'stall.mcap', stall,
                                        [x + 3_000_000 for x in stall]))
    assert 'duration: 24.98 s' in text and 'servo ticks: 1000 (50.00 Hz)' in text, text
    assert 'time base: /servo_state header stamps\n' in text, text


def _topic_hz(text, topic):
    """The rate on a topic's "messages per topic" line, and the line."""
    line = next(x for x in text.splitlines() if x.startswith(f'  {topic} '))
    return float(re.search(r', ([0-9.]+) Hz', line).group(1)), line


def test_report_interleaved_stamps_of_several_publishers_are_sorted(tmp_path):
    """Review rec-2: /pointing_correction has two publishers (tlc_lookup and rf_sensor, stamped
    with the encoder tick they answer); with one a tick behind, every second stamp went back and
    started a 2-message segment: 25 Hz for 100 messages a second, and (no /servo_state) twice the
    duration. Review rec2-2: left for the receive times instead, in lock-step (the wall clock,
    here 7.5x real time) it read 750 Hz beside the 50-Hz /servo_state, and with /servo_state
    present nothing said so. The two publishers share one clock: their stamps, sorted, are the
    axis now (100 Hz of sim time); stamps that interleave far apart (two clocks) are left for the
    receive times, and the topic's own line says so."""
    from antenna_interfaces.msg import PointingCorrection
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    epoch, wall = 1767225600 * 10**9, 1798100000 * 10**9
    st = [epoch + k * 20_000_000 for k in range(1000)]
    rv = [wall + k * 20_000_000 * 2 // 15 for k in range(1000)]     # lock-step at 7.5x
    texts = {}
    for name, b_offset in (('oneclock', 0), ('twoclocks', wall - epoch)):
        path = tmp_path / f'{name}.mcap'
        rec = Recorder(_NoRosNode(), path, ['/pointing_correction', '/servo_state'])
        for k in range(1, 1000):
            for stamp_ns, recv_ns in ((st[k], rv[k]), (st[k - 1] + b_offset, rv[k] + 100_000)):
                c = PointingCorrection()
                c.header.stamp = _stamp(stamp_ns)
                rec.write('/pointing_correction', c, t_ns=recv_ns)      # B a tick behind A
            m = ServoState()
            m.mode, m.header.stamp = 'TRACK', _stamp(st[k])
            rec.write('/servo_state', m, t_ns=rv[k])
        rec.close()
        r = report.read_recording(path)
        texts[name] = report.summary_text(path, r, report.servo_series(r))
    text = texts['oneclock']
    hz, line = _topic_hz(text, '/pointing_correction')
    assert hz == pytest.approx(100.0, abs=0.11) and '1998' in line, text
    assert '(stamps sorted: several publishers)' in line, line
    assert _topic_hz(text, '/servo_state')[0] == pytest.approx(50.0), text
    ax = report.time_axis(*report.read_recording(tmp_path / 'oneclock.mcap')
                          ['/pointing_correction'][1:])
    assert ax['interleaved'] and 'header stamps sorted (out of order at' in \
        report.time_base_text('/pointing_correction', ax)
    hz, line = _topic_hz(texts['twoclocks'], '/pointing_correction')
    assert hz == pytest.approx(750.0, rel=0.01), texts['twoclocks']
    assert '(by receive times: stamps out of order)' in line, line


def test_report_lockstep_restarts_are_segments_not_disorder(tmp_path):
    """Review rec2-1: every restart of a lock-step plant (a back-step that starts a long
    segment) was counted as "out of order"; 6 runs of 50 ticks (5 restarts, 1.7 % of the
    messages) put /servo_state on the receive times, the wall clock at 7.5x: 375 Hz for its
    50-Hz loop, and the spectrum's fs with it. A back-step followed by more than
    STRAY_LOOKAHEAD in-order messages is a restart now: 6 segments, 50 Hz."""
    epoch, wall = 1767225600 * 10**9, 1798100000 * 10**9
    st = [epoch + (k % 50) * 20_000_000 for k in range(300)]
    rv = [wall + k * 20_000_000 * 2 // 15 for k in range(300)]     # lock-step at 7.5x
    s, text = _servo_summary(_servo_run(tmp_path / 'restarts.mcap', st, rv))
    assert 'servo ticks: 300 (50.00 Hz)' in text, text
    assert re.search(r'time base: /servo_state header stamps in 6 segment\(s\) \(a stamp went '
                     r'back 5 time', text), text
    assert s['axis']['disorder'] == 0 and s['rate_hz'] == pytest.approx(50.0)


def test_report_a_short_run_of_stray_stamps_does_not_shift_the_rest(tmp_path):
    """Review rec2-5: the stray rule looked one message ahead, so two or three consecutive
    stamps less than 1 s ahead (glitches) were taken as time, and the next good one as a
    restart: 20.48 s or 20.88 s for a 19.98-s run, "a stamp went back". A run of up to
    STRAY_LOOKAHEAD stamps ahead, followed by one in line with the segment before them, is
    strays now. A real step ahead that the run goes on from (0.5 s of ticks lost) stays time,
    and a restart after a few ticks (it goes back behind the segment) stays a restart."""
    wall = 1798100000 * 10**9
    stamps = [wall + k * 20_000_000 for k in range(1000)]
    recv = [x + 3_000_000 for x in stamps]                       # a real-time loop, 3-ms latency
    for run, off_ns in ((2, 500_000_000), (3, 900_000_000), (4, 300_000_000)):
        st = [x + off_ns if 500 <= k < 500 + run else x for k, x in enumerate(stamps)]
        s, text = _servo_summary(_servo_run(tmp_path / f'run{run}.mcap', st, recv))
        assert 'duration: 19.98 s' in text, (run, text)
        assert re.search(rf'time base: /servo_state header stamps; {run} stray stamp\(s\)',
                         text), (run, text)
        assert s['t'][600] == pytest.approx(12.0), run
    st = [x + (500_000_000 if k >= 500 else 0) for k, x in enumerate(stamps)]
    s, text = _servo_summary(_servo_run(tmp_path / 'ahead.mcap', st, recv))
    assert 'duration: 20.48 s' in text and 'time base: /servo_state header stamps\n' in text, text
    st = stamps[:500] + [stamps[0] + k * 20_000_000 for k in range(500)]
    s, text = _servo_summary(_servo_run(tmp_path / 'restart.mcap', st, recv))
    assert re.search(r'in 2 segment\(s\) \(a stamp went back 1 time', text), text


def test_report_a_faster_lockstep_diagnostics_is_not_split(tmp_path):
    """Review rec2-4: /diagnostics is sent by 1-Hz steady-clock timers but stamped in sim time,
    so in lock-step its stamp step is the sim speed x its receive step; against a jump limit of
    1 s + 10x the receive step, every step was a "jump" above about 11x real time (15x: no Hz at
    all), and the burst after a 3-s recorder stall at 7.5x split it too. The limit is 10x the
    topic's usual step now: its median stamp step, or its receive step at its own speed (the
    median stamp / receive step ratio); a restart a day later is still a break."""
    from diagnostic_msgs.msg import DiagnosticArray
    from antenna_pointing import report
    epoch, wall = 1767225600.0, 1798100000.0

    def axis(stamps, recv):
        msgs = []
        for x in stamps:
            d = DiagnosticArray()
            d.header.stamp = _stamp(int(round(x * 1e9)))
            msgs.append(d)
        return report.time_axis(recv, msgs)
    for speed in (12.0, 15.0, 25.0):            # two nodes' 1-Hz timers, 0.4 s apart
        recv = sorted([wall + s for s in range(300)] + [wall + s + 0.4 for s in range(300)])
        ax = axis([epoch + (r - wall) * speed for r in recv], recv)
        assert ax['stamped'] and len(ax['segments']) == 1 and ax['jump'] == 0, speed
        assert ax['t'][-1] - ax['t'][0] == pytest.approx(299.4 * speed), speed
        assert report.axis_rate_hz(ax) == pytest.approx(2.0 / speed, rel=0.01), speed
    # 7.5x, the recorder stalled 3 s: the queued messages received in a burst
    recv = sorted([wall + s for s in range(300)] + [wall + s + 0.4 for s in range(300)])
    stamps = [epoch + (r - wall) * 7.5 for r in recv]
    recv = [wall + 150 + 3 + 1e-4 * k if wall + 150 <= r < wall + 153 else r
            for k, r in enumerate(recv)]
    ax = axis(stamps, recv)
    assert len(ax['segments']) == 1 and ax['jump'] == 0 and ax['stray'] == 0
    assert ax['t'][-1] - ax['t'][0] == pytest.approx(299.4 * 7.5)
    recv = [wall + s for s in range(300)]
    ax = axis([epoch + s * 12.0 + (86400 if s >= 150 else 0) for s in range(300)], recv)
    assert len(ax['segments']) == 2 and ax['jump'] == 1


def test_report_of_a_recording_without_messages_is_an_error(tmp_path, capsys):
    """Audit rec-6: a recording with no message gave exit 0, "duration: 0.00 s" and an empty
    topic list; now an error (exit 2) naming the silent channels, and no report folder. A
    channel without a message beside others is listed with 0."""
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    Recorder(_NoRosNode(), tmp_path / 'empty.mcap', ['/servo_state', '/encoder']).close()
    assert report.main([str(tmp_path / 'empty.mcap')]) == 2
    one_line_error(capsys, "cannot read recording", "empty.mcap': it holds no message",
                   '(channels: /encoder, /servo_state)')
    assert not (tmp_path / 'empty_report').exists()
    rec = Recorder(_NoRosNode(), tmp_path / 'some.mcap', ['/servo_state', '/encoder'])
    for k in range(1, 40):
        rec.write('/servo_state', ServoState(), t_ns=k * 20_000_000)
    rec.close()
    assert report.main([str(tmp_path / 'some.mcap')]) == 0
    assert re.search(r'\n  /encoder +0  antenna_interfaces/msg/EncoderState\n',
                     capsys.readouterr().out)


def test_report_says_servo_state_could_not_be_decoded(tmp_path, capsys):
    """Audit rec-7: /servo_state of a type not installed here (a renamed package) read "no
    /servo_state messages" beside a count of 100 of them."""
    from mcap.writer import Writer
    from rclpy.serialization import serialize_message
    from antenna_pointing import report
    path = tmp_path / 'foreign.mcap'
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        sid = w.register_schema(name='other_pkg/msg/ServoState', encoding='ros2msg', data=b'')
        cid = w.register_channel(topic='/servo_state', message_encoding='cdr', schema_id=sid)
        for k in range(100):
            w.add_message(channel_id=cid, log_time=10**18 + k * 20_000_000, publish_time=0,
                          data=serialize_message(ServoState()))
        w.finish()
    assert report.main([str(path)]) == 0
    out = capsys.readouterr().out
    assert ('/servo_state: 100 messages of type other_pkg/msg/ServoState could not be decoded '
            '(the type is not installed here)') in out, out
    assert 'no /servo_state messages' not in out


def test_report_reads_a_ros2_bag_folder(tmp_path, capsys):
    """The docstring said report reads `ros2 bag record -s mcap` output: that is a folder
    (metadata.yaml, `<name>_0.mcap`, `_1.mcap` when split), and `report BAGDIR` said "is a
    directory". Its .mcap files are read together now."""
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    for part in range(2):
        rec = Recorder(_NoRosNode(), bag / f'bag_{part}.mcap', ['/servo_state'])
        for k in range(100):
            n = part * 100 + k
            m = ServoState()
            m.mode, m.ticks, m.header.stamp = 'TRACK', n, _stamp(10**12 + n * 20_000_000)
            rec.write('/servo_state', m, t_ns=10**18 + n * 20_000_000)
        rec.close()
    assert report.main([str(bag) + '/']) == 0
    out = capsys.readouterr().out
    assert 'servo ticks: 200 (50.00 Hz)' in out and 'duration: 3.98 s' in out, out
    assert (tmp_path / 'bag_report' / 'summary.txt').is_file()


def test_report_labels_a_single_loop_command_as_torque(tmp_path, monkeypatch):
    """Audit rec-11: limiters.png labelled u "velocity command, deg/s" also for a single-loop
    recording (EncoderState.single_loop), where it is a torque command in deg/s^2."""
    import matplotlib.axes
    from antenna_interfaces.msg import EncoderState
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    labels = []
    orig = matplotlib.axes.Axes.set_ylabel
    monkeypatch.setattr(matplotlib.axes.Axes, 'set_ylabel',
                        lambda self, text, *a, **k: (labels.append(text),
                                                     orig(self, text, *a, **k))[1])
    for name, single in (('dual', False), ('single', True)):
        rec = Recorder(_NoRosNode(), tmp_path / f'{name}.mcap', ['/servo_state', '/encoder'])
        for k in range(1, 40):
            rec.write('/servo_state', ServoState(), t_ns=k * 20_000_000)
            rec.write('/encoder', EncoderState(single_loop=single), t_ns=k * 20_000_000 + 1)
        rec.close()
        labels.clear()
        report.make_report(tmp_path / f'{name}.mcap')
        want = ('AZ torque command, deg/s$^2$' if single else 'AZ velocity command, deg/s')
        assert want in labels, labels
        assert ('AZ velocity command, deg/s' in labels) is not single, labels


def test_report_keeps_only_the_stamps_of_topics_it_does_not_plot(tmp_path):
    """Audit rec-8 (in part): every decoded message of every topic was kept (about 1.7 kB each,
    some 2 GB for an hour of the full loop). make_report keeps whole messages of /servo_state
    and /encoder only (the figures'), of the others their stamps: the same summary."""
    from antenna_interfaces.msg import EncoderState, PointingCommand
    from sensor_msgs.msg import JointState
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    path = tmp_path / 'loop.mcap'
    rec = Recorder(_NoRosNode(), path, ['/servo_state', '/encoder', '/pointing_command',
                                        '/joint_states'])
    for k in range(1, 200):
        ns = 10**12 + k * 20_000_000
        for topic, cls in (('/servo_state', ServoState), ('/encoder', EncoderState),
                           ('/pointing_command', PointingCommand),
                           ('/joint_states', JointState)):
            m = cls()
            m.header.stamp = _stamp(0 if (topic == '/joint_states' and k == 50) else ns)
            rec.write(topic, m, t_ns=10**18 + k * 12_500_000)
    rec.close()
    full = report.read_recording(path)
    lean = report.read_recording(path, full_topics={'/servo_state', '/encoder'})
    assert isinstance(lean['/pointing_command'][2][0], report.StampOnly)
    assert isinstance(lean['/servo_state'][2][0], ServoState)
    assert (report.summary_text(path, lean, report.servo_series(lean))
            == report.summary_text(path, full, report.servo_series(full)))


def test_a_report_that_cannot_be_written_says_so(tmp_path, capsys, monkeypatch):
    """Audit helper-197, 4: a write error without a file name (savefig's ENOSPC) was said as
    "cannot read recording"; it is "cannot write the report to ..."."""
    from antenna_pointing import report
    from antenna_pointing.record import Recorder
    rec = Recorder(_NoRosNode(), tmp_path / 'some.mcap', ['/servo_state'])
    for k in range(1, 40):
        rec.write('/servo_state', ServoState(), t_ns=k * 20_000_000)
    rec.close()

    def full(*a, **k):
        raise OSError(28, 'No space left on device')
    monkeypatch.setattr(report, '_figures', full)
    assert report.main([str(tmp_path / 'some.mcap')]) == 2
    one_line_error(capsys, 'cannot write the report to', 'some_report', 'No space left')
