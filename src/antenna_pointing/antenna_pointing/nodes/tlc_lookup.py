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

Topics
  sub /encoder              antenna_interfaces/EncoderState        az/el (deg) at the servo rate
  sub /inclinometers        antenna_interfaces/Inclinometers       recorded when record_file set
  pub /pointing_correction  antenna_interfaces/PointingCorrection  source 'tlc_lookup', mdeg
  pub /diagnostics          diagnostic_msgs/DiagnosticArray        1 Hz
Services
  ~/load_table   antenna_interfaces/LoadFile  load a table CSV (az_deg,x_mdeg,y_mdeg,z_mdeg);
                 a bad file is refused with the reason, the previous table stays
  ~/build_table  antenna_interfaces/LoadFile  path of a slew recording (CSV or .npz): builds the
                 table (zero-phase smoothing, axis-tilt removal, eq 13.1-13.15), writes it to
                 `<recording without extension>.tlc.csv` and loads it; the message gives the
                 table path and the estimated azimuth-axis tilt
Parameters
  enabled (bool), table_file (string; setting it loads the table, refused if bad),
  record_file (string), max_el_deg (no correction above this elevation)
"""
from __future__ import annotations

import os

from antenna_interfaces.msg import EncoderState, Inclinometers, PointingCorrection
from antenna_interfaces.srv import LoadFile
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core.tlc import (RECORDING_COLUMNS, TlcTable, build_table,
                                       read_recording)
from antenna_pointing.nodes.common import (LOCKSTEP_PARAM, SANE_AZ_DEG, SCHEDULING_PARAMS,
                                           all_finite, aux_encoder_qos, DiagnosticState,
                                           InputGuard, LockstepGate,
                                           ParameterBridge, ParamSpec, position_reject_reason,
                                           publish_diagnostics, run_node, stamp_to_ns, stamp_to_s,
                                           StartupError, ThreadScheduling, use_sim_time)

NODE_NAME = 'tlc_lookup'
#: An inclinometer tilt beyond this is a sensor fault, not a track (the 34-m: about 0.01 deg).
MAX_TILT_MDEG = 10_000.0
SOURCE = 'tlc_lookup'

PARAMS = [
    LOCKSTEP_PARAM,
    ParamSpec('enabled', True, 'Apply the TLC table (Ch. 13): publish -X in elevation and '
              '+Y sin(EL) in cross-elevation; false publishes zero offsets.'),
    ParamSpec('table_file', '', 'TLC table CSV (az_deg,x_mdeg,y_mdeg,z_mdeg); setting it loads '
              'the table (a bad file is refused with its reason, the old table stays).'),
    ParamSpec('record_file', '', 'Record /inclinometers to this CSV while non-empty (t_s, az_deg, '
              'x1..x4_mdeg, y1..y4_mdeg); set empty to stop and close it.'),
    ParamSpec('max_el_deg', 89.0, 'No correction above this elevation (xel/cos(EL) grows '
              'without bound towards the zenith).', min=0.0, max=90.0),
]


#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = PARAMS + SCHEDULING_PARAMS

class TlcLookupNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self.table: TlcTable | None = None
        self.table_path = ''
        self.last_error = ''
        self._candidate: TlcTable | None = None
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        if v['table_file']:
            try:
                self.table = TlcTable.from_file(v['table_file'])
                self.table_path = v['table_file']
            except ValueError as exc:
                raise StartupError(str(exc)) from exc
        self._candidate = None
        self.record = None               # open file while recording
        self.recorded = 0
        self.published = 0
        self.guard = InputGuard(self)
        if v['record_file']:
            reason = self._open_record(v['record_file'])
            if reason:
                raise StartupError(reason)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub = self.create_publisher(PointingCorrection, 'pointing_correction', qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(EncoderState, 'encoder', self._on_encoder, aux_encoder_qos())
        self.lockstep = v['lockstep']
        if self.lockstep:
            use_sim_time(self)
            self.gate = LockstepGate(())      # a re-sent tick is not answered twice
        self.create_subscription(Inclinometers, 'inclinometers', self._on_inclinometers, 50)
        self.create_service(LoadFile, '~/load_table', self._on_load_table)
        self.create_service(LoadFile, '~/build_table', self._on_build_table)
        self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(f'TLC lookup, table {self.table_path or "(none)"}, '
                               f'enabled={v["enabled"]}')

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        if 'table_file' in changes and hasattr(self, 'pub'):
            path = changes['table_file']
            self._candidate = None
            if path:
                try:
                    self._candidate = TlcTable.from_file(path)
                except ValueError as exc:
                    self.last_error = str(exc)
                    return str(exc)
        if 'record_file' in changes and changes['record_file'] and hasattr(self, 'pub'):
            d = os.path.dirname(os.path.abspath(changes['record_file']))
            if not os.path.isdir(d) or not os.access(d, os.W_OK):
                return f'record_file: directory {d} does not exist or is not writable'
        return None

    def _apply_params(self) -> None:
        changes = self.params.take_pending()
        if 'table_file' in changes:
            self.table = self._candidate            # None when table_file set to ''
            self._candidate = None
            self.table_path = changes['table_file']
            self.get_logger().info(f'TLC table {self.table_path or "(none)"} loaded')
        if 'record_file' in changes:
            self._close_record()
            if changes['record_file']:
                reason = self._open_record(changes['record_file'])
                if reason:
                    self.last_error = reason
                    self.get_logger().error(reason)
        if 'enabled' in changes:
            self.get_logger().info(f'TLC table {"enabled" if changes["enabled"] else "disabled"}')

    # -- recording --------------------------------------------------------------------------
    def _open_record(self, path: str) -> str | None:
        try:
            # line-buffered: each row is on disk as it comes (10 Hz), so a recording survives a
            # crash of the node and can be watched while it grows
            self.record = open(path, 'w', newline='', buffering=1)
        except OSError as exc:
            return f'cannot open record_file {path}: {exc.strerror or exc}'
        self.record.write('# inclinometer slew recording (Gawronski Ch. 13.2) by tlc_lookup: '
                          'one row per antenna_interfaces/Inclinometers message; mdeg\n')
        self.record.write(','.join(RECORDING_COLUMNS) + '\n')
        self.recorded = 0
        self.get_logger().info(f'recording inclinometers to {path}')
        return None

    def _close_record(self) -> None:
        if self.record is not None:
            self.record.close()
            self.get_logger().info(f'recording closed: {self.recorded} samples')
            self.record = None

    def _on_inclinometers(self, msg: Inclinometers) -> None:
        vals = (msg.az_deg, *msg.x_mdeg, *msg.y_mdeg)
        if not all_finite(*vals):
            self.guard.drop('/inclinometers', 'non-finite value')
            return
        if abs(msg.az_deg) > SANE_AZ_DEG or max(map(abs, vals[1:])) > MAX_TILT_MDEG:
            self.guard.drop('/inclinometers', f'azimuth or tilt out of range (tilt beyond '
                            f'{MAX_TILT_MDEG:g} mdeg)')
            return
        if self.record is None:
            return
        t = stamp_to_s(msg.header.stamp)
        self.record.write(','.join(f'{v:.6f}' for v in (t, *vals)) + '\n')
        self.recorded += 1

    # -- services ---------------------------------------------------------------------------
    def _load(self, path: str) -> tuple[bool, str]:
        result = self.set_parameters([Parameter('table_file', value=path)])[0]
        if result.successful:
            self._apply_params()
            return True, f'loaded TLC table {path}'
        return False, result.reason

    def _on_load_table(self, request, response):
        response.success, response.message = self._load(request.path)
        if not response.success:
            self.guard.refuse('/tlc_lookup/load_table', response.message)
        return response

    def _on_build_table(self, request, response):
        path = request.path
        try:
            rec = read_recording(path)
            built = build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'],
                                source=os.path.basename(path))
            out = os.path.splitext(path)[0] + '.tlc.csv'
            built.table.to_file(out)
        except Exception as exc:    # noqa: BLE001 -- any bad file is refused, never a crash
            self.last_error = str(exc)
            response.success, response.message = False, f'cannot build table: {exc}'
            self.guard.refuse('/tlc_lookup/build_table', response.message)
            return response
        ok, msg = self._load(out)
        if not ok:
            self.guard.refuse('/tlc_lookup/build_table', msg)
        response.success = ok
        response.message = (f'{msg}; axis tilt a = {built.tilt.amplitude_mdeg:.3f} mdeg, '
                            f'phi = {built.tilt.phase_deg:.2f} deg' if ok else msg)
        return response

    # -- servo rate -------------------------------------------------------------------------
    def _on_encoder(self, msg: EncoderState) -> None:
        reason = position_reject_reason(msg.az_deg, msg.el_deg)
        if reason:
            self.guard.drop('/encoder', reason)
            return
        if self.lockstep:
            self.gate.offer(stamp_to_ns(msg.header.stamp), lambda: self._correct(msg),
                            repeat=lambda: self.pub.publish(self.last_msg))
        else:
            self._correct(msg)

    def _correct(self, msg: EncoderState) -> None:
        self._apply_params()
        v = self.params.values
        out = PointingCorrection()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'antenna'
        out.source = SOURCE
        if v['enabled'] and self.table is not None and msg.el_deg <= v['max_el_deg']:
            d_el, d_xel = self.table.correction_mdeg(msg.az_deg, msg.el_deg)
            out.el_offset_mdeg, out.xel_offset_mdeg = float(d_el), float(d_xel)
        self.pub.publish(out)
        self.last_msg = out
        self.published += 1

    def _diagnostics(self) -> None:
        v = self.params.values
        if self.table is None:
            st = DiagnosticState(DiagnosticStatus.WARN, 'no TLC table loaded')
        elif not v['enabled']:
            st = DiagnosticState(DiagnosticStatus.OK, 'TLC table loaded, disabled')
        else:
            st = DiagnosticState(DiagnosticStatus.OK, 'TLC table applied')
        st.values = {'table_file': self.table_path, 'enabled': v['enabled'],
                     'published': self.published, 'recording': self.record is not None,
                     'recorded': self.recorded, 'last_error': self.last_error}
        publish_diagnostics(self, self.pub_diag, NODE_NAME, st, self.guard, self.params)

    def destroy_node(self):
        self._close_record()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(TlcLookupNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
