"""tlc_lookup's node logic, in process: the real TlcLookupNode, its parameter and input
callbacks called directly by the test, on a ROS domain of its own."""
from __future__ import annotations

import os

import pytest
from antenna_interfaces.msg import EncoderState, Inclinometers
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration


class Driver:
    """The node, an /encoder tick (the node applies its parameters there) and rows of
    /inclinometers."""

    def __init__(self, closing):
        from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
        d = InProcessNode(TlcLookupNode, 'tlc_lookup', {})
        closing(d)
        self.n = d.node

    def record(self, path: str) -> None:
        assert self.n.set_parameters([Parameter('record_file', value=path)])[0].successful
        e = EncoderState(az_deg=10.0, el_deg=45.0)
        e.header.stamp.sec = 1
        self.n._on_encoder(e)

    def rows(self, k0: int, k1: int) -> None:
        for i in range(k0, k1):
            m = Inclinometers(az_deg=i * 0.1)
            m.header.stamp.sec = i + 1
            self.n._on_inclinometers(m)


def data_rows(path: str) -> int:
    return sum(1 for ln in open(path) if ln.strip() and not ln.startswith(('#', 't_s')))


def test_setting_the_recorded_file_again_keeps_the_recording(closing, tmp_path):
    """Audit (helper-67, medium): record_file set again to the file being recorded (a repeated
    param set, a params-file reload) reopened it for writing at the next tick: 100 rows became
    0, without a word. The recording goes on."""
    d = Driver(closing)
    rec = str(tmp_path / 'slew.csv')
    d.record(rec)
    d.rows(0, 100)
    assert d.n.recorded == 100
    d.record(rec)
    d.rows(100, 110)
    assert d.n.recorded == 110
    d.record('')
    assert data_rows(rec) == 110


def test_setting_the_path_of_a_renamed_recording_opens_a_new_one(closing, tmp_path):
    """Review (helper-68): with the same-path rule, a recording renamed away kept being written
    under its new name when its old path was set again; nothing was created at the path."""
    d = Driver(closing)
    rec = str(tmp_path / 'slew.csv')
    d.record(rec)
    d.rows(0, 20)
    os.rename(rec, rec + '.old')
    d.record(rec)
    d.rows(20, 25)
    d.record('')
    assert data_rows(rec) == 5 and data_rows(rec + '.old') == 20


def test_a_finished_recording_is_not_erased_by_setting_its_path_again(closing, tmp_path):
    """Audit helper-87: after a stop, record_file set to the same path again (or the node
    restarted with its params file naming it) reopened the file for writing: a finished
    recording, 45 500 bytes, became its 200-byte header. Refused now, with the reason; the
    recording is kept, and a new name records."""
    import rclpy
    from antenna_pointing.nodes.common import StartupError
    from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
    d = Driver(closing)
    rec = str(tmp_path / 'slew.csv')
    d.record(rec)
    d.rows(0, 50)
    d.record('')
    r = d.n.set_parameters([Parameter('record_file', value=rec)])[0]
    assert not r.successful and 'holds a recording' in r.reason, r.reason
    assert data_rows(rec) == 50
    d.record(str(tmp_path / 'slew2.csv'))
    d.rows(50, 55)
    d.record('')
    assert data_rows(str(tmp_path / 'slew2.csv')) == 5


def test_a_node_started_with_a_finished_recording_as_record_file_keeps_it(closing, tmp_path):
    """Audit helper-87: tlc_lookup restarted with its params file still naming the recording
    wiped it (7201 rows to the header) before anything could read it. The recording is
    refused, the file kept; the node starts all the same, its table applied, not recording,
    an ERROR on /diagnostics with the reason (review helper-88: refused at start, the station
    had no TLC correction)."""
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticStatus
    from antenna_pointing.core.tlc import TlcTable, write_recording
    from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
    rec = str(tmp_path / 'slew_done.csv')
    write_recording(rec, {'az_deg': np.arange(100) * 0.1, 'x_mdeg': np.zeros((100, 4)),
                          'y_mdeg': np.zeros((100, 4))})
    size = os.path.getsize(rec)
    az = np.arange(0.0, 360.0, 10.0)
    table = str(tmp_path / 't.tlc.csv')
    TlcTable(az, np.full_like(az, 2.0), np.zeros_like(az), np.zeros_like(az)).to_file(table)
    d = InProcessNode(TlcLookupNode, 'tlc_lookup', {'record_file': rec, 'table_file': table})
    closing(d)
    n = d.node
    assert n.record is None and n.table is not None
    assert os.path.getsize(rec) == size and data_rows(rec) == 100
    out = []
    n.pub_diag.publish = out.append
    n._diagnostics()
    st = next(s for s in out[-1].status if s.name == 'tlc_lookup')
    assert st.level == DiagnosticStatus.ERROR and 'holds a recording' in st.message, st.message


def test_a_table_built_with_warnings_says_so_in_the_answer_and_on_diagnostics(closing, tmp_path):
    """Audit helper-87: ~/build_table loaded a table worse than none (a sample every 1.9 deg)
    and answered only with the tilt. The answer carries the build's warnings, and so does
    /diagnostics (WARN) for as long as that table is applied."""
    from antenna_interfaces.srv import LoadFile
    from diagnostic_msgs.msg import DiagnosticStatus
    from antenna_pointing.core.tlc import write_recording
    from antenna_pointing.core.track import TrackConfig, TrackModel
    d = Driver(closing)
    tm = TrackModel(TrackConfig(track_seed=3, inclinometer_noise_mdeg=4.0, noise_seed=5))
    rec = str(tmp_path / 'sparse.csv')
    write_recording(rec, tm.simulate_slew(rate_deg_s=1.9, sample_rate_hz=1))
    resp = d.n._on_build_table(LoadFile.Request(path=rec), LoadFile.Response())
    assert resp.success and 'WARNING: too few samples' in resp.message, resp.message
    e = EncoderState(az_deg=10.0, el_deg=45.0)
    e.header.stamp.sec = 1
    d.n._on_encoder(e)                           # the table swapped in at the tick
    out = []
    d.n.pub_diag.publish = out.append
    d.n._diagnostics()
    st = next(s for s in out[-1].status if s.name == 'tlc_lookup')
    assert st.level == DiagnosticStatus.WARN and 'built with warnings' in st.message, st.message
    assert {k.key: k.value for k in st.values}['table_warnings'] == '1'


def test_a_recording_past_the_build_limit_is_a_warning(closing, tmp_path, monkeypatch):
    """Audit helper-87: a recording over the 32 MiB a build reads was found out only when
    ~/build_table refused it, after the 2-h slew; /diagnostics says so as it passes."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from antenna_pointing.core import tlc
    monkeypatch.setattr(tlc, "MAX_RECORDING_FILE_BYTES", 5000)
    d = Driver(closing)
    d.record(str(tmp_path / 'slew.csv'))
    out = []
    d.n.pub_diag.publish = out.append

    def status():
        d.n._diagnostics()
        return next(s for s in out[-1].status if s.name == 'tlc_lookup')
    d.rows(0, 10)
    assert 'build reads' not in status().message
    d.rows(10, 100)
    st = status()
    assert st.level == DiagnosticStatus.WARN and 'a table build reads' in st.message, st.message


def test_build_table_checks_the_table_path_before_the_build(closing, tmp_path):
    """Audit helper-133, F1: ~/build_table wrote `<recording>.tlc.csv` without a check, as
    `tlc build` checks it (check_output_file): a table path that cannot be written is refused
    with its reason before the recording is read and built."""
    from antenna_interfaces.srv import LoadFile
    from antenna_pointing.core.tlc import write_recording
    from antenna_pointing.core.track import TrackConfig, TrackModel
    d = Driver(closing)
    rec = str(tmp_path / 'slew.csv')
    write_recording(rec, TrackModel(TrackConfig(track_seed=3)).simulate_slew(sample_rate_hz=1))
    os.mkdir(tmp_path / 'slew.tlc.csv')
    resp = d.n._on_build_table(LoadFile.Request(path=rec), LoadFile.Response())
    assert not resp.success
    assert "cannot write table" in resp.message and 'is a directory' in resp.message, \
        resp.message
    assert d.n.guard.refused['/tlc_lookup/build_table'] == 1


def _status(node, out):
    node._diagnostics()
    return next(s for s in out[-1].status if s.name == 'tlc_lookup')


def _steady_clock(monkeypatch, t0=1000.0):
    """tlc_lookup's time.monotonic, set by the test: [t]."""
    import types
    from antenna_pointing.nodes import tlc_lookup
    now = [t0]
    monkeypatch.setattr(tlc_lookup, 'time', types.SimpleNamespace(monotonic=lambda: now[0]),
                        raising=False)
    return now


def test_silent_encoder_and_inclinometers_are_warnings(closing, tmp_path, monkeypatch):
    """Audit helper-133, F3: in real time /diagnostics stayed OK "TLC table applied" while
    /encoder was silent (no correction published: the controller dropped the last one after
    its correction_timeout_s), and a recording that got no /inclinometers stayed OK, `recorded`
    frozen, until ~/build_table refused it after the slew. WARN after 1 s without /encoder, and
    while recording after a few inclinometer periods (here 0.1 s: 1 s at least) without one,
    naming the likely cause (the plant's track_enabled false); OK again when they come back."""
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticStatus
    from antenna_pointing.core.tlc import TlcTable
    from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
    now = _steady_clock(monkeypatch)
    az = np.arange(0.0, 360.0, 10.0)
    table = str(tmp_path / 't.tlc.csv')
    TlcTable(az, np.full_like(az, 2.0), np.zeros_like(az), np.zeros_like(az)).to_file(table)
    d = InProcessNode(TlcLookupNode, 'tlc_lookup', {'table_file': table,
                                                    'record_file': str(tmp_path / 'slew.csv')})
    closing(d)
    n = d.node
    out = []
    n.pub_diag.publish = out.append
    k = [0]

    def run(seconds, encoder=True, incl=True):
        for _ in range(int(round(seconds / 0.1))):
            k[0] += 1
            now[0] += 0.1
            if encoder:
                e = EncoderState(az_deg=10.0 + 0.001 * k[0], el_deg=45.0, tick=k[0])
                e.header.stamp.sec, e.header.stamp.nanosec = 1 + k[0] // 10, k[0] % 10 * 10**8
                n._on_encoder(e)
            if incl:
                m = Inclinometers(az_deg=10.0 + 0.001 * k[0])
                m.header.stamp.sec = k[0]
                n._on_inclinometers(m)
    run(2.0)
    st = _status(n, out)
    assert st.level == DiagnosticStatus.OK and st.message == 'TLC table applied', st.message
    now[0] += 0.9                                   # within both limits
    assert _status(n, out).level == DiagnosticStatus.OK
    now[0] += 0.6                                   # 1.5 s of silence
    st = _status(n, out)
    assert st.level == DiagnosticStatus.WARN, st.message
    assert 'no /encoder for 1.5 s: no corrections published' in st.message, st.message
    assert 'no /inclinometers for 1.5 s while recording' in st.message, st.message
    assert 'track_enabled false' in st.message, st.message
    run(0.5, incl=False)                            # the encoder back, the inclinometers not
    st = _status(n, out)
    assert st.level == DiagnosticStatus.WARN and 'no /encoder' not in st.message, st.message
    assert 'no /inclinometers for 2.0 s' in st.message, st.message
    run(0.5)
    st = _status(n, out)
    assert st.level == DiagnosticStatus.OK and st.message == 'TLC table applied', st.message
    # not recording: silent inclinometers are nothing to report
    assert n.set_parameters([Parameter('record_file', value='')])[0].successful
    run(0.1, incl=False)
    run(3.0, incl=False)
    assert n.record is None and _status(n, out).level == DiagnosticStatus.OK


def test_a_recording_that_never_gets_inclinometers_is_a_warning(closing, tmp_path, monkeypatch):
    """Audit helper-133, F3: with none seen (the plant's track_enabled false from the start)
    the period is unknown; the WARN comes a little after the plant's slowest inclinometer
    period (0.1 Hz), not before."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from antenna_pointing.nodes import tlc_lookup
    now = _steady_clock(monkeypatch)
    d = Driver(closing)
    out = []
    d.n.pub_diag.publish = out.append
    d.record(str(tmp_path / 'slew.csv'))
    for k in range(1, 131):                    # 13 s of /encoder at 10 Hz, no /inclinometers
        now[0] += 0.1
        e = EncoderState(az_deg=10.0, el_deg=45.0, tick=k)
        e.header.stamp.sec = 1 + k
        d.n._on_encoder(e)
        if k == 100:
            assert 'no /inclinometers' not in _status(d.n, out).message
    st = _status(d.n, out)
    assert st.level == DiagnosticStatus.WARN and 'no /inclinometers for 13.0 s' in st.message, \
        st.message
    assert '(0 rows)' in st.message, st.message
    assert 10.0 < tlc_lookup.INCLINOMETERS_FIRST_WARN_S < 13.0


def _lockstep_recording(closing, tmp_path, monkeypatch):
    """A lock-step tlc_lookup recording, its table applied, on a fake steady clock (the gate's
    idle time too); (node, clock [t], diagnostics list, tick(k) -> the /encoder stamp)."""
    import types
    import time as real_time
    import numpy as np
    from antenna_pointing.core.tlc import TlcTable
    from antenna_pointing.nodes import common
    from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
    now = _steady_clock(monkeypatch)
    fake = types.SimpleNamespace(**{k: getattr(real_time, k) for k in dir(real_time)
                                    if not k.startswith('__')})
    fake.monotonic = lambda: now[0]
    monkeypatch.setattr(common, 'time', fake)
    monkeypatch.setattr(common, 'clock_publishers', lambda node: 1)   # (no plant: no /clock)
    az = np.arange(0.0, 360.0, 10.0)
    table = str(tmp_path / 't.tlc.csv')
    TlcTable(az, np.full_like(az, 2.0), np.zeros_like(az), np.zeros_like(az)).to_file(table)
    d = InProcessNode(TlcLookupNode, 'tlc_lookup', {'lockstep': True, 'table_file': table,
                                                    'record_file': str(tmp_path / 'slew.csv')})
    closing(d)
    out = []
    d.node.pub_diag.publish = out.append
    return d.node, now, out


def _lockstep_run(n, now, k, ticks, servo_hz, speed, incl_every=None, out=None):
    """`ticks` /encoder ticks from tick k[0] at `servo_hz` of sim time, `speed` x real time on
    the wall clock, /inclinometers stamped with every `incl_every`-th tick (none: silent);
    a /diagnostics report every wall second into `out`: the messages."""
    msgs = []
    next_diag = now[0] + 1.0
    for _ in range(ticks):
        k[0] += 1
        now[0] += 1.0 / servo_hz / speed
        t_ns = 1_767_225_600 * 10**9 + k[0] * 10**9 // servo_hz
        e = EncoderState(az_deg=10.0 + 1e-4 * k[0], el_deg=45.0, tick=k[0])
        e.header.stamp.sec, e.header.stamp.nanosec = divmod(t_ns, 10**9)
        n._on_encoder(e)
        if incl_every and k[0] % incl_every == 0:
            m = Inclinometers(az_deg=10.0 + 1e-4 * k[0])
            m.header.stamp = e.header.stamp        # (the plant's: its sample's stamp)
            n._on_inclinometers(m)
        if out is not None and now[0] >= next_diag:
            next_diag += 1.0
            msgs.append(_status(n, out).message)
    return msgs


def test_lockstep_inclinometer_silence_is_judged_in_sim_time(closing, tmp_path, monkeypatch):
    """Review helper-146, F2: in lock-step the plant's inclinometer timer runs on sim time,
    but the silence was judged on the wall clock: at 0.5x real time, 0.1-Hz inclinometers (one
    every 20 wall s, every one on time) WARNed "no /inclinometers for 12.0 s ... track_enabled
    false?" in 24 of 60 reports. Judged in sim time (the messages' stamps against the newest
    worked tick's): none; a real silence, 5 sim periods, still WARNs, in sim seconds."""
    n, now, out = _lockstep_recording(closing, tmp_path, monkeypatch)
    k = [0]
    msgs = _lockstep_run(n, now, k, 1500, servo_hz=50, speed=0.5, incl_every=500, out=out)
    assert len(msgs) >= 59 and n.recorded == 3
    assert not [m for m in msgs if 'no /inclinometers' in m], msgs
    assert n.incl_period_s == pytest.approx(10.0)
    # the plant's track_enabled false: 5 periods (50 sim s) without one, then a WARN
    _lockstep_run(n, now, k, 2400, servo_hz=50, speed=0.5)      # 48 s of sim time
    assert 'no /inclinometers' not in _status(n, out).message
    _lockstep_run(n, now, k, 150, servo_hz=50, speed=0.5)       # 51 s
    st = _status(n, out)
    assert 'no /inclinometers for 51.0 s of sim time while recording' in st.message, st.message


def test_a_standing_lockstep_loop_is_not_blamed_on_the_inclinometers(closing, tmp_path,
                                                                    monkeypatch):
    """Review helper-146, F2: at 2.5x real time with 10-Hz inclinometers (0.04 wall s apart)
    the limit was its 1-s minimum on the wall clock, and a loop that stood 1.5 s (under the
    gate's 2-s idle WARN) WARNed "no /inclinometers ... is velocity_loop_plant's track_enabled
    false?": the loop stood, not the plant. No sim time passes while it stands: no WARN; once
    the ticks go on without inclinometers, 1 s of sim time (5 periods of 0.1 s) gives it."""
    from diagnostic_msgs.msg import DiagnosticStatus
    n, now, out = _lockstep_recording(closing, tmp_path, monkeypatch)
    k = [0]
    msgs = _lockstep_run(n, now, k, 625, servo_hz=50, speed=2.5, incl_every=5, out=out)
    assert msgs and all(m == 'TLC table applied' for m in msgs), msgs
    now[0] += 1.5                                   # the loop stands 1.5 s
    st = _status(n, out)
    assert n.gate.idle_s() == pytest.approx(1.5)
    assert st.level == DiagnosticStatus.OK and st.message == 'TLC table applied', st.message
    _lockstep_run(n, now, k, 45, servo_hz=50, speed=2.5)        # 0.9 s of sim time without
    assert _status(n, out).level == DiagnosticStatus.OK
    _lockstep_run(n, now, k, 30, servo_hz=50, speed=2.5)        # 1.5 s
    st = _status(n, out)
    assert st.level == DiagnosticStatus.WARN, st.message
    assert 'no /inclinometers for 1.5 s of sim time' in st.message, st.message
    _lockstep_run(n, now, k, 5, servo_hz=50, speed=2.5, incl_every=5)
    st = _status(n, out)
    assert st.level == DiagnosticStatus.OK and st.message == 'TLC table applied', st.message


def test_a_gap_over_the_slowest_period_forgets_the_inclinometer_period(closing, tmp_path,
                                                                      monkeypatch):
    """Review helper-146, F2 (real time): the inclinometer rate lowered from 10 Hz to 0.1 Hz
    while recording (intervals of 10.05 s, just over the 10-s slowest period) kept the 0.1-s
    period: every interval WARNed from 1 s on, 9 s of every 10. A gap over 10 s forgets the
    period: the 12-s limit of none known applies until a period is seen again."""
    from antenna_pointing.nodes import tlc_lookup
    now = _steady_clock(monkeypatch)
    d = Driver(closing)
    out = []
    d.n.pub_diag.publish = out.append
    d.record(str(tmp_path / 'slew.csv'))
    k = [0]

    def run(seconds, incl_every_s=None, dt=0.05):
        """/encoder at 20 Hz for `seconds`, an /inclinometers message every incl_every_s."""
        t_incl = 0.0
        for _ in range(int(round(seconds / dt))):
            k[0] += 1
            now[0] += dt
            e = EncoderState(az_deg=10.0, el_deg=45.0, tick=k[0])
            e.header.stamp.sec, e.header.stamp.nanosec = 1 + k[0] // 20, k[0] % 20 * 50_000_000
            d.n._on_encoder(e)
            t_incl += dt
            if incl_every_s is not None and t_incl >= incl_every_s - 1e-9:
                t_incl = 0.0
                m = Inclinometers(az_deg=10.0)
                m.header.stamp.sec = k[0]
                d.n._on_inclinometers(m)
    run(2.0, incl_every_s=0.1)                       # 10 Hz
    assert d.n.incl_period_s == pytest.approx(0.1)
    run(10.05, incl_every_s=10.05)                   # lowered: the first 10.05-s interval
    for _ in range(2):
        run(5.0)                                     # 5 s into an interval
        st = _status(d.n, out)                       # (WARN "no TLC table loaded": none)
        assert 'no /inclinometers' not in st.message, st.message
        run(5.05, incl_every_s=5.05)
    assert d.n.incl_period_s is None and tlc_lookup.INCLINOMETERS_SLOWEST_PERIOD_S < 10.05
    # a period seen again (10 Hz) counts again: 1.5 s without one WARNs
    run(1.0, incl_every_s=0.1)
    assert d.n.incl_period_s == pytest.approx(0.1)
    run(1.5)
    assert 'no /inclinometers for 1.5 s while recording' in _status(d.n, out).message
