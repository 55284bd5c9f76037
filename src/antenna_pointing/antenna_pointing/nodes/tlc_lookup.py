"""tlc_lookup: the track-level compensation look-up table (Ch. 13) as a ROS 2 node.

Thin adapter over `core.tlc.TlcTable`: at every /encoder sample (the servo rate) it looks the
table up at the encoder azimuth and elevation and publishes the correction that cancels the
predicted beam error dEL = X (eq 13.16), dXEL = -Y sin(EL) (eq 13.18):

    el_offset_mdeg = -X(az),  xel_offset_mdeg = +Y(az) sin(EL),  az_offset_mdeg = 0

(the position controller adds el_offset to the elevation command and xel_offset/cos(EL) to the
azimuth command, so the beam lands on the target). The Z column of the table is not used: the
azimuth encoder sees the alidade twist and the azimuth servo removes it (Fig. 13.11). With
`enabled` false, or no table loaded, it publishes zero offsets (so the controller drops the
correction at once instead of after its correction timeout).

It can also record the inclinometers during a slew (parameter `record_file`: non-empty starts
recording every /inclinometers message to that CSV, format of `core.tlc` -- t_s, az_deg,
x1..x4_mdeg, y1..y4_mdeg; empty stops and closes the file) and build a table from a recording.
A `record_file` that is a directory or another non-regular file, whose directory does not exist,
that cannot be opened for writing or that holds a recording already (it would be erased) is
refused with the reason (the old value stays); given at start, the node starts without
recording and /diagnostics reports ERROR with the reason (the table is applied as ever); a
write that fails later (disk full) ends the recording and /diagnostics reports ERROR.

Loading and building run off the servo thread: the node's servo entities (the /encoder
subscription, /pointing_correction, /diagnostics) are on a second node spun by the main thread
(`run_node`'s `servo_node`), the parameters and services on the node itself, spun by a thread of
their own. A table (up to `core.tlc.MAX_TABLE_FILE_BYTES`, 8 MiB) or a recording (up to
`MAX_RECORDING_FILE_BYTES`, 32 MiB: a 23-MB recording takes about 2 s) is parsed there while the
corrections go on at the servo rate with the old table; the new table is swapped in whole at the
next /encoder tick. The service answers when the table is accepted (or refused); /diagnostics
shows `busy` meanwhile.

Topics
  sub /encoder              antenna_interfaces/EncoderState        az/el (deg) at the servo rate
  sub /inclinometers        antenna_interfaces/Inclinometers       recorded when record_file set
  pub /pointing_correction  antenna_interfaces/PointingCorrection  source 'tlc_lookup', mdeg
  pub /diagnostics          diagnostic_msgs/DiagnosticArray        1 Hz
Services
  ~/load_table   antenna_interfaces/LoadFile  load a table CSV (az_deg,x_mdeg,y_mdeg,z_mdeg);
                 a bad file or an empty path is refused with the reason (counted on
                 /diagnostics, `refused/tlc_lookup/load_table`), the previous table stays. To
                 stop applying the table set `enabled` false.
  ~/build_table  antenna_interfaces/LoadFile  path of a slew recording (CSV or .npz): builds the
                 table (zero-phase smoothing, axis-tilt removal, eq 13.1-13.15), writes it to
                 `<recording without extension>.tlc.csv` (checked before the build; written
                 to a temporary file and renamed over it, so a failed write keeps the old
                 table; a table that cannot be renamed over, a bind-mounted file, a writable
                 file in a directory that is not, a file with hard links, gets the complete
                 new table copied in place, with a WARNING in the message and the log) and
                 loads it; the message gives the
                 table path, the estimated azimuth-axis tilt, the revolution means removed,
                 the predicted noise and the build's warnings
Parameters
  enabled (bool), table_file (string; setting it loads the table, refused if bad or empty),
  record_file (string), max_el_deg (no cross-elevation correction within 90 - max_el_deg of
  the zenith, on either side of it; faded over the 2 deg before)
"""
from __future__ import annotations

import os
import threading
import time

from antenna_interfaces.msg import EncoderState, Inclinometers, PointingCorrection
from antenna_interfaces.srv import LoadFile
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.cli import check_output_file
from antenna_pointing.core.tlc import (MAX_RECORDING_FILE_BYTES, RecordingWriter, TlcTable,
                                       build_table, read_recording)
from antenna_pointing.nodes.common import guard_sim_time, helper_node
from antenna_pointing.nodes.common import diagnostics_timer
from antenna_pointing.nodes.common import (dropped_stale_sample, offer_encoder,
                                           LOCKSTEP_PARAM, SANE_AZ_DEG, SCHEDULING_PARAMS,
                                           all_finite, aux_encoder_qos, DiagnosticState,
                                           InputGuard, LockstepGate,
                                           ParameterBridge, ParamSpec, position_reject_reason,
                                           publish_diagnostics, run_node, stamp_to_s,
                                           StartupError, ThreadScheduling, use_sim_time)

NODE_NAME = 'tlc_lookup'
#: An inclinometer tilt beyond this is a sensor fault, not a track (the 34-m: about 0.01 deg).
MAX_TILT_MDEG = 10_000.0
SOURCE = 'tlc_lookup'
#: In real time, /diagnostics WARNs after this long (steady clock) without an /encoder sample:
#: no correction is published, and the controller drops the last one after its
#: correction_timeout_s while the report said "TLC table applied" (audit helper-133, F3). (In
#: lock-step the gate's idle WARN says it: common.publish_diagnostics.)
ENCODER_SILENT_WARN_S = 1.0
#: While recording, /diagnostics WARNs after this many inclinometer periods (the interval
#: between the last two /inclinometers messages) without one, and at least
#: INCLINOMETERS_SILENT_MIN_S: a recording that gets none stayed OK, `recorded` frozen, and was
#: found out after the 2-h slew, when ~/build_table said it was too short (audit helper-133).
#: In real time on the steady clock; in lock-step in sim time, the messages' stamps against
#: the newest worked /encoder tick's (the plant publishes them from its servo tick): on the
#: wall clock a loop at 0.5x real time with 0.1-Hz inclinometers WARNed between messages that
#: all came on time, and one that stood 1-2 s blamed the plant's track_enabled; a loop that
#: stands advances no sim time, and the gate's idle WARN says it (review helper-146, F2).
INCLINOMETERS_SILENT_PERIODS = 5.0
INCLINOMETERS_SILENT_MIN_S = 1.0
#: The slowest inclinometer period the plant has (velocity_loop_plant inclinometer_rate_hz at
#: its minimum, 0.1 Hz): a longer interval is a silence, not a period, and forgets the period
#: measured before it (kept, the 0.1-s period of 10 Hz made the 10-s intervals after the rate
#: was lowered to 0.1 Hz WARN 9 s of every 10: review helper-146, F2). With no period seen
#: (none came since the start: the plant's track_enabled false) the WARN comes after
#: INCLINOMETERS_FIRST_WARN_S, a little more than that slowest period.
INCLINOMETERS_SLOWEST_PERIOD_S = 10.0
INCLINOMETERS_FIRST_WARN_S = INCLINOMETERS_SLOWEST_PERIOD_S + 2.0

PARAMS = [
    LOCKSTEP_PARAM,
    ParamSpec('enabled', True, 'Apply the TLC table (Ch. 13): publish -X in elevation and '
              '+Y sin(EL) in cross-elevation; false publishes zero offsets.'),
    ParamSpec('table_file', '', 'TLC table CSV (az_deg,x_mdeg,y_mdeg,z_mdeg, at most 8 MiB); '
              'setting it loads the table off the servo thread and swaps it in at the next tick '
              '(a bad file or an empty path is refused with its reason, the old table stays; '
              'enabled false stops applying it; an empty path with none set is no change).',
              acts_when_set=True),
    ParamSpec('record_file', '', 'Record /inclinometers to this CSV while non-empty (t_s, az_deg, '
              'x1..x4_mdeg, y1..y4_mdeg); set empty to stop and close it. A directory, a '
              'non-regular file, a missing directory, a file that cannot be opened for '
              'writing and a file that holds a recording already (it would be erased) are '
              'refused with the reason (given at start: the node starts, not recording, '
              'ERROR on /diagnostics); a later write failure is an ERROR on '
              '/diagnostics. The node applies it at its next /encoder tick (it runs on the '
              'encoder): rows are written from then on; set again to the file being '
              'recorded, the recording goes on.',
              acts_when_set=True),
    ParamSpec('max_el_deg', 89.0, 'No cross-elevation correction within 90 - max_el_deg of '
              'the zenith (xel/cos(EL) grows without bound there), on both sides of it (over '
              'the top, EL above 90, the same): it fades linearly to zero over the 2 deg '
              'before (no step in the azimuth command); the elevation correction holds at '
              'every elevation.', min=0.0, max=90.0),
]



#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = PARAMS + SCHEDULING_PARAMS

class TlcLookupNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self._started = False
        self.table: TlcTable | None = None
        self.table_path = ''
        self.last_error = ''
        self.busy = ''                   # what a service / parameter callback is loading
        self._lock = threading.Lock()
        self._candidates: dict[str, TlcTable] = {}     # accepted tables awaiting their tick
        self._record_candidates: dict[str, RecordingWriter] = {}
        self.record: RecordingWriter | None = None     # open while recording
        self._last_record: RecordingWriter | None = None
        self.record_error = ''
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        if v['table_file']:
            try:
                self.table = TlcTable.from_file(v['table_file'])
                self.table_path = v['table_file']
            except ValueError as exc:
                raise StartupError(str(exc)) from exc
        self.published = 0
        # input ages on the steady clock (time.monotonic, as the gate's idle time: a step of
        # the system clock changes nothing), for /diagnostics (audit helper-133, F3)
        self._start_s = time.monotonic()
        self.encoder_rx_s: float | None = None       # last accepted /encoder sample
        self.incl_rx_s: float | None = None          # last accepted /inclinometers message
        self.incl_period_s: float | None = None      # interval between the last two (sim s
        #                                              in lock-step)
        self.record_since_s = self._start_s          # the current recording began
        # lock-step: sim time (stamps, s) of the newest worked /encoder tick, of the last
        # accepted /inclinometers message and of the tick the recording began at (review
        # helper-146, F2); None: none yet (the recording's: from its first worked tick)
        self.tick_sim_s: float | None = None
        self.incl_stamp_s: float | None = None
        self.record_since_sim_s: float | None = None
        self.guard = InputGuard(self)
        if v['record_file']:
            try:
                self.record = self._last_record = self._open_record(v['record_file'])
            except ValueError as exc:
                # a bad record_file does not cost the node its table: it starts without
                # recording, an ERROR on /diagnostics (review helper-88: restarted with its
                # params file naming a finished recording, it refused to start)
                self.record_error = self.last_error = f'{exc}; not recording'
                self.get_logger().error(self.record_error)
        # the servo entities on a node of their own, spun by run_node's main thread: a table
        # being parsed in a service or parameter callback (this node, its own thread) does not
        # hold up the corrections
        self.servo_node = helper_node('_' + NODE_NAME + '_servo')
        guard_sim_time(self.servo_node, self.params.values['lockstep'])
        sn = self.servo_node
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub = sn.create_publisher(PointingCorrection, 'pointing_correction', qos)
        self.pub_diag = sn.create_publisher(DiagnosticArray, 'diagnostics', 10)
        sn.create_subscription(EncoderState, 'encoder', self._on_encoder, aux_encoder_qos())
        self.lockstep = v['lockstep']
        if self.lockstep:
            use_sim_time(self, sn)
            self.gate = LockstepGate(())      # a re-sent tick is not answered twice
        sn.create_subscription(Inclinometers, 'inclinometers', self._on_inclinometers, 50)
        self.create_service(LoadFile, '~/load_table', self._on_load_table)
        self.create_service(LoadFile, '~/build_table', self._on_build_table)
        diagnostics_timer(sn, self._diagnostics)
        self._started = True
        self.get_logger().info(f'TLC lookup, table {self.table_path or "(none)"}, '
                               f'enabled={v["enabled"]}')

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        """On-set check (the parameter thread): a table is parsed and a record file opened
        here, so that a bad one is refused with its reason; both are handed to the next tick."""
        if not self._started:
            return None               # start-up: checked in __init__
        table = writer = None
        if 'table_file' in changes:
            path = changes['table_file']
            try:
                if not path and self.params.values['table_file']:
                    raise ValueError('table_file: no TLC table file given (to stop applying '
                                     'the table set enabled false)')
                if path:    # ('' at '': no table, none to load, no change: `ros2 param load`
                    #         of the node's own dump was refused; audit helper-174, F3)
                    busy, self.busy = self.busy, self.busy or f'loading {path}'  # (audit: '')
                    try:
                        table = TlcTable.from_file(path)
                    finally:
                        self.busy = busy
            except ValueError as exc:
                self.last_error = str(exc)
                return str(exc)
        if 'record_file' in changes and changes['record_file']:
            path = changes['record_file']
            current = self.record
            if current is not None and current.is_file(path):
                pass          # the file being recorded: it goes on (reopened, it was wiped)
            else:
                try:
                    writer = self._open_record(path)
                except ValueError as exc:
                    self.last_error = str(exc)
                    return str(exc)
        # the last check passed: the bridge queues `changes` for the next tick
        with self._lock:
            if table is not None:     # supersedes one not yet swapped in
                self._candidates = {changes['table_file']: table}
            if 'record_file' in changes:
                for w in self._record_candidates.values():    # superseded before its tick
                    w.close()
                self._record_candidates = {} if writer is None else {writer.path: writer}
        return None

    def _apply_params(self) -> None:
        """At a tick (servo thread): swap in what the parameter thread accepted."""
        changes = self.params.take_pending()
        if not changes:
            return
        with self._lock:
            table = self._candidates.pop(changes.get('table_file'), None)
            writer = self._record_candidates.pop(changes.get('record_file'), None)
        if 'table_file' in changes and table is not None:
            self.table = table                 # one reference: the tick sees old or new
            self.table_path = changes['table_file']
            self.get_logger().info(f'TLC table {self.table_path} loaded')
        path = changes.get('record_file')
        if path and writer is None and self.record is not None and self.record.is_file(path):
            # the file being recorded set again (a repeated param set, a params-file reload):
            # the recording goes on; it was reopened for writing and wiped, 100 rows to 0,
            # without a word (audit helper-67). The very file: one renamed or deleted since
            # is not it, and the path is opened anew (review helper-68)
            changes = {k: v for k, v in changes.items() if k != 'record_file'}
        if 'record_file' in changes:
            self._close_record()
            self.record_error = ''
            path = changes['record_file']
            if writer is None and path:
                try:                        # the same file again (or a candidate lost)
                    writer = self._open_record(path)
                except ValueError as exc:   # e.g. its directory went away meanwhile
                    self.record_error = self.last_error = str(exc)
                    self.get_logger().error(str(exc))
            if writer is not None:
                self.record = self._last_record = writer
                self.record_since_s = time.monotonic()
                self.record_since_sim_s = self.tick_sim_s
                self.get_logger().info(f'recording inclinometers to {writer.path}')
        if 'enabled' in changes:
            self.get_logger().info(f'TLC table {"enabled" if changes["enabled"] else "disabled"}')

    # -- recording --------------------------------------------------------------------------
    def _open_record(self, path: str) -> RecordingWriter:
        return RecordingWriter(path, 'inclinometer slew recording (Gawronski Ch. 13.2) by '
                               'tlc_lookup: one row per antenna_interfaces/Inclinometers '
                               'message; mdeg')

    def _close_record(self) -> None:
        rec, self.record = self.record, None
        if rec is not None:
            rec.close()
            self.get_logger().info(f'recording closed: {rec.rows} samples')

    def _on_inclinometers(self, msg: Inclinometers) -> None:
        vals = (msg.az_deg, *msg.x_mdeg, *msg.y_mdeg)
        if not all_finite(*vals):
            self.guard.drop('/inclinometers', 'non-finite value')
            return
        if abs(msg.az_deg) > SANE_AZ_DEG or max(map(abs, vals[1:])) > MAX_TILT_MDEG:
            self.guard.drop('/inclinometers', f'azimuth or tilt out of range (tilt beyond '
                            f'{MAX_TILT_MDEG:g} mdeg)')
            return
        now = time.monotonic()
        if self.lockstep:
            # (sim time: the sample stamp the plant gives its inclinometers; a re-sent message,
            # the same stamp, is no period, an earlier one a plant that started over)
            t = stamp_to_s(msg.header.stamp)
            if self.incl_stamp_s is None or t != self.incl_stamp_s:
                gap = None if self.incl_stamp_s is None else t - self.incl_stamp_s
                if gap is not None:
                    self.incl_period_s = gap if 0.0 < gap <= INCLINOMETERS_SLOWEST_PERIOD_S \
                        else None
                self.incl_stamp_s = t
        elif self.incl_rx_s is not None:
            gap = now - self.incl_rx_s
            self.incl_period_s = gap if gap <= INCLINOMETERS_SLOWEST_PERIOD_S else None
        self.incl_rx_s = now
        rec = self.record
        if rec is None:
            return
        if not rec.write_row(stamp_to_s(msg.header.stamp), msg.az_deg, msg.x_mdeg, msg.y_mdeg):
            self.record_error = self.last_error = rec.error
            self.record = None
            self.get_logger().error(rec.error)

    @property
    def recorded(self) -> int:
        """Rows of the current recording (of the last one once it is closed)."""
        rec = self._last_record
        return rec.rows if rec is not None else 0

    # -- services (the parameter thread) ------------------------------------------------------
    def _load(self, path: str) -> tuple[bool, str]:
        self.params.counting_rejections = False    # a refusal counts as a refused request
        try:
            result = self.set_parameters([Parameter('table_file', value=path)])[0]
        finally:
            self.params.counting_rejections = True
        if result.successful:
            return True, f'loaded TLC table {path} (applied from the next tick)'
        return False, result.reason

    def _on_load_table(self, request, response):
        path = request.path
        self.busy = f'loading {path}'
        try:
            response.success, response.message = self._load(path)
        finally:
            self.busy = ''
        if not response.success:
            self.guard.refuse('/tlc_lookup/load_table', response.message)
        return response

    def _on_build_table(self, request, response):
        path = request.path
        self.busy = f'building a table from {path}'
        try:
            try:
                out = os.path.splitext(path)[0] + '.tlc.csv'
                # before the work, as `tlc build` does: a table path that is a directory, in a
                # directory that cannot be written or that is the recording itself is refused
                # with its reason, not after the build (audit helper-133)
                check_output_file(out, 'table', inputs=[path])
                rec = read_recording(path)
                built = build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'],
                                    source=os.path.basename(path))
                # atomic: a failed write keeps the old table; a table that cannot be renamed
                # over is copied in place, complete, and said (review helper-146, F1)
                in_place = built.table.to_file(out)
                if in_place:
                    self.get_logger().warning(in_place)
            except Exception as exc:    # noqa: BLE001 -- any bad file is refused, never a crash
                self.last_error = str(exc)
                response.success, response.message = False, f'cannot build table: {exc}'
                self.guard.refuse('/tlc_lookup/build_table', response.message)
                return response
            ok, msg = self._load(out)
        finally:
            self.busy = ''
        if not ok:
            self.guard.refuse('/tlc_lookup/build_table', msg)
        response.success = ok
        response.message = (f'{msg}; axis tilt a = {built.tilt.amplitude_mdeg:.3f} mdeg, '
                            f'phi = {built.tilt.phase_deg:.2f} deg; revolution means removed '
                            f'X {built.removed_mean_mdeg[0]:.3f}, Y '
                            f'{built.removed_mean_mdeg[1]:.3f} mdeg; predicted noise X '
                            f'{built.sigma_mdeg[0]:.3g}, Y {built.sigma_mdeg[1]:.3g} mdeg'
                            + ''.join(f'; WARNING: {w}' for w in built.warnings)
                            + (f'; WARNING: {in_place}' if in_place else '')
                            if ok else msg)
        return response

    # -- servo rate (the main thread) --------------------------------------------------------
    def _on_encoder(self, msg: EncoderState) -> None:
        reason = position_reject_reason(msg.az_deg, msg.el_deg)
        if reason:
            self.guard.drop('/encoder', reason)
            return
        if dropped_stale_sample(self, msg):
            return
        self.encoder_rx_s = time.monotonic()
        if self.lockstep:
            offer_encoder(self, msg, lambda: self._correct(msg),
                          repeat=lambda: self.pub.publish(self.last_msg))
        else:
            self._correct(msg)

    def _correct(self, msg: EncoderState) -> None:
        if self.lockstep:
            self._tick_sim_time(stamp_to_s(msg.header.stamp))
        self._apply_params()
        v = self.params.values
        table = self.table
        out = PointingCorrection()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'antenna'
        out.source = SOURCE
        if v['enabled'] and table is not None:
            d_el, d_xel = table.correction_mdeg(msg.az_deg, msg.el_deg, v['max_el_deg'])
            out.el_offset_mdeg, out.xel_offset_mdeg = float(d_el), float(d_xel)
        self.pub.publish(out)
        self.last_msg = out
        self.published += 1

    def _tick_sim_time(self, t_s: float) -> None:
        """Lock-step: the worked tick's sim time, the clock of the inclinometer silence."""
        if self.tick_sim_s is not None and t_s < self.tick_sim_s:
            # the plant started over: the silence counts from its new run
            self.record_since_sim_s = t_s
            if self.incl_stamp_s is not None and self.incl_stamp_s > t_s:
                self.incl_stamp_s = self.incl_period_s = None
        self.tick_sim_s = t_s
        if self.record_since_sim_s is None:
            self.record_since_sim_s = t_s

    def _diagnostics(self) -> None:
        v = self.params.values
        if self.record_error:
            st = DiagnosticState(DiagnosticStatus.ERROR, self.record_error)
        elif self.table is None:
            st = DiagnosticState(DiagnosticStatus.WARN, 'no TLC table loaded')
        elif not v['enabled']:
            st = DiagnosticState(DiagnosticStatus.OK, 'TLC table loaded, disabled')
        else:
            st = DiagnosticState(DiagnosticStatus.OK, 'TLC table applied')
        # what the build found doubtful travels with the table (its WARNING comments)
        doubts = [c for c in (self.table.comments if self.table is not None else [])
                  if c.startswith('WARNING:')]
        rec = self.record
        if rec is not None and rec.too_big_to_build:
            # (found out after the 2-h slew, when ~/build_table refused it: audit helper-87)
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.message += (f'; the recording {rec.path} is over the '
                           f'{MAX_RECORDING_FILE_BYTES / 2**20:.0f} MiB a table build reads: '
                           'stop it and record at a lower inclinometer rate')
        if doubts:
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.message += '; the table was built with warnings: ' + ' '.join(
                c[len('WARNING:'):].strip() for c in doubts)
        silent = self._silent_inputs()
        if silent:
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.message += '; ' + '; '.join(silent)
        busy = self.busy
        if busy:
            st.message += f'; {busy}'
        st.values = {'table_file': self.table_path, 'enabled': v['enabled'],
                     'published': self.published, 'recording': self.record is not None,
                     'record_file': self.record.path if self.record is not None else '',
                     'recorded': self.recorded, 'busy': busy, 'last_error': self.last_error,
                     'table_warnings': len(doubts)}
        publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)

    def _silent_inputs(self) -> list[str]:
        """What /diagnostics WARNs of the inputs: in real time (steady clock) no /encoder for
        ENCODER_SILENT_WARN_S (no correction published); while recording, no /inclinometers
        for a few of their periods (audit helper-133, F3), in lock-step in sim time (review
        helper-146, F2)."""
        now = time.monotonic()
        out = []
        if not self.lockstep:
            since = self.encoder_rx_s if self.encoder_rx_s is not None else self._start_s
            if now - since > ENCODER_SILENT_WARN_S:
                out.append(f'no /encoder for {now - since:.1f} s'
                           + (' (none yet)' if self.encoder_rx_s is None else '')
                           + ': no corrections published')
        rec = self.record
        if rec is None:
            return out
        if self.lockstep:
            # sim time: a loop that stands (no tick worked) advances none and WARNs nothing
            # here, the gate's idle WARN says it (review helper-146, F2)
            now, since, unit = self.tick_sim_s, self.record_since_sim_s, ' of sim time'
            if now is None or since is None:
                return out
            last = since if self.incl_stamp_s is None else max(self.incl_stamp_s, since)
        else:
            since, unit = self.record_since_s, ''
            last = since if self.incl_rx_s is None else max(self.incl_rx_s, since)
        limit = (INCLINOMETERS_FIRST_WARN_S if self.incl_period_s is None else
                 max(INCLINOMETERS_SILENT_MIN_S,
                     INCLINOMETERS_SILENT_PERIODS * self.incl_period_s))
        if now - last > limit:
            out.append(f'no /inclinometers for {now - last:.1f} s{unit} while recording to '
                       f'{rec.path} ({self.recorded} rows): is velocity_loop_plant\'s '
                       'track_enabled false (it publishes none then)?')
        return out

    def destroy_node(self):
        self._close_record()
        with self._lock:
            for w in self._record_candidates.values():
                w.close()
            self._record_candidates = {}
        if getattr(self, 'servo_node', None) is not None:
            self.servo_node.destroy_node()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(TlcLookupNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
