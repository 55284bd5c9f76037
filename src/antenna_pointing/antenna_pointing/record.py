"""`antenna-pointing record FILE.mcap [--duration S] [--topics ...]`: record the pointing loop.

Subscribes to the loop topics (README "Nodes and topics": /pointing_command, /encoder,
/velocity_command, /servo_state, /wind_disturbance, /rf_beam_error, /pointing_correction,
/diagnostics, /joint_states) and writes them to an MCAP file in the standard ROS 2 profile, the
layout `ros2 bag record -s mcap` writes, so `ros2 bag info/play`, Foxglove and `report` read it:

- profile 'ros2'; one schema per message type, named `pkg/msg/Type`, encoding 'ros2msg', data =
  the complete message definition (the type's .msg text, then every nested type, e.g.
  antenna_interfaces/msg/ServoAxis, std_msgs/msg/Header, builtin_interfaces/msg/Time, each after
  a line of 80 '=' and `MSG: pkg/msg/Type`; rosbag2 docs/message_definition_encoding.md);
- message encoding 'cdr': the serialized message exactly as received (subscriptions with
  raw=True deliver the CDR bytes rclpy.serialization.serialize_message would produce, without a
  deserialize / serialize round trip per message); `Recorder.write(topic, msg)` serializes with
  rclpy.serialization.serialize_message for messages built in-process.

The .msg files come from the installed share directories (ament_index_python
get_package_share_directory, else <prefix>/share/<pkg> of the Python prefix and of
AMENT_PREFIX_PATH). The recording stops cleanly (the MCAP summary and footer written) on SIGINT,
SIGTERM or after --duration seconds.

Python API (reused by demo.py on its monitor node):

    rec = Recorder(node, 'artifacts/demo.mcap')      # default topics; or topics=[...]
    ...spin the node...
    rec.close()                                       # -> {topic: message count}
"""
from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

#: The loop topics and their types (README, "Nodes and topics").
LOOP_TOPICS: dict[str, str] = {
    '/pointing_command': 'antenna_interfaces/msg/PointingCommand',
    '/encoder': 'antenna_interfaces/msg/EncoderState',
    '/velocity_command': 'antenna_interfaces/msg/VelocityCommand',
    '/servo_state': 'antenna_interfaces/msg/ServoState',
    '/wind_disturbance': 'antenna_interfaces/msg/WindDisturbance',
    '/rf_beam_error': 'antenna_interfaces/msg/RfBeamError',
    '/pointing_correction': 'antenna_interfaces/msg/PointingCorrection',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/joint_states': 'sensor_msgs/msg/JointState',
}
#: Further topics of the suite that can be named with --topics.
EXTRA_TOPICS: dict[str, str] = {
    '/inclinometers': 'antenna_interfaces/msg/Inclinometers',
    '/drive_state': 'antenna_interfaces/msg/DriveState',
}
KNOWN_TOPICS = {**LOOP_TOPICS, **EXTRA_TOPICS}

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
DELIMITER = '=' * 80


def normalize_type(type_name: str) -> str:
    """'pkg/Type' or 'pkg/msg/Type' -> 'pkg/msg/Type'."""
    parts = type_name.strip().split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and parts[1] == 'msg':
        return type_name.strip()
    raise ValueError(f'not a message type name: {type_name!r} (expected pkg/msg/Type)')


def share_dirs(package: str) -> list[Path]:
    """Candidate share directories of `package`: the ament index first, then install prefixes."""
    out = []
    try:
        from ament_index_python.packages import get_package_share_directory
        out.append(Path(get_package_share_directory(package)))
    except Exception:   # no AMENT_PREFIX_PATH (pip-installed venv) or package not indexed
        pass
    prefixes = [sys.prefix] + [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(
        os.pathsep) if p]
    out += [Path(p) / 'share' / package for p in prefixes]
    return out


def msg_file_text(type_name: str) -> str:
    """The installed .msg text of a message type ('pkg/msg/Type')."""
    pkg, _, name = normalize_type(type_name).split('/')
    tried = []
    for d in share_dirs(pkg):
        f = d / 'msg' / f'{name}.msg'
        if f.is_file():
            return f.read_text()
        tried.append(str(f))
    raise FileNotFoundError(f'no .msg definition for {type_name} (tried: {", ".join(tried)})')


_BASE_TYPE = re.compile(r'^([A-Za-z0-9_/]+)')


def field_types(msg_text: str, package: str) -> list[str]:
    """Non-primitive field types ('pkg/msg/Type') referenced by a .msg text, in order."""
    deps = []
    for line in msg_text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        m = _BASE_TYPE.match(line.split()[0])
        if not m:
            continue
        base = m.group(1)
        if base in PRIMITIVES:
            continue
        full = normalize_type(base) if '/' in base else f'{package}/msg/{base}'
        if full not in deps:
            deps.append(full)
    return deps


def message_definition(type_name: str) -> str:
    """Complete 'ros2msg' definition of a type: its .msg text, then each nested type once."""
    top = normalize_type(type_name)
    texts = {top: msg_file_text(top)}
    order = []
    stack = list(reversed(field_types(texts[top], top.split('/')[0])))
    while stack:
        t = stack.pop()
        if t in texts:
            continue
        texts[t] = msg_file_text(t)
        order.append(t)
        stack += list(reversed(field_types(texts[t], t.split('/')[0])))
    parts = [texts[top].rstrip('\n')]
    for t in order:
        parts.append(f'{DELIMITER}\nMSG: {t}\n{texts[t].rstrip(chr(10))}')
    return '\n'.join(parts) + '\n'


def message_class(type_name: str):
    """The Python class of a message type: rosidl_runtime_py.utilities.get_message when present,
    else the generated module `pkg.msg` (what get_message imports)."""
    full = normalize_type(type_name)
    try:
        from rosidl_runtime_py.utilities import get_message
        return get_message(full)
    except ImportError:
        import importlib
        pkg, _, name = full.split('/')
        return getattr(importlib.import_module(f'{pkg}.msg'), name)


def parse_topics(items) -> dict[str, str]:
    """--topics entries: a known topic name, or `topic:pkg/msg/Type` for any other."""
    if not items:
        return dict(LOOP_TOPICS)
    out = {}
    for item in items:
        topic, _, typ = item.partition(':')
        topic = topic if topic.startswith('/') else '/' + topic
        if typ:
            out[topic] = normalize_type(typ)
        elif topic in KNOWN_TOPICS:
            out[topic] = KNOWN_TOPICS[topic]
        else:
            raise ValueError(f'unknown topic {topic!r}: give its type as {topic}:pkg/msg/Type '
                             f'(known: {", ".join(KNOWN_TOPICS)})')
    return out


class Recorder:
    """Records `topics` ({topic: type} or a list of known topic names; default LOOP_TOPICS) seen by
    `node` into an MCAP file at `path` (ROS 2 profile, ros2msg schemas, cdr messages).

    The node's executor delivers the messages; writes are serialized by a lock, so any executor
    works. close() writes the MCAP summary and returns the per-topic message counts.
    """

    def __init__(self, node, path, topics=None, qos_depth: int = 1000):
        from mcap.writer import Writer
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        if topics is None:
            topics = dict(LOOP_TOPICS)
        elif not isinstance(topics, dict):
            topics = parse_topics(list(topics))
        self.path = Path(path)
        if not self.path.parent.is_dir():      # never create directories (a typo, /x/...)
            raise FileNotFoundError(f'directory {str(self.path.parent)!r} does not exist')
        self.topics = {t: normalize_type(ty) for t, ty in topics.items()}
        # every type's definition and class before the file is opened: a mistyped type emptied
        # an existing recording of that name
        definitions = {typ: message_definition(typ) for typ in set(self.topics.values())}
        classes = {typ: message_class(typ) for typ in definitions}
        self.counts = {t: 0 for t in self.topics}
        self._node = node
        self._lock = threading.Lock()
        self._file = open(self.path, 'wb')
        self._writer = Writer(self._file)
        self._writer.start(profile='ros2', library='antenna_pointing record')
        self._closed = False
        schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._subs = []
        qos = QoSProfile(depth=qos_depth, reliability=ReliabilityPolicy.RELIABLE)
        for topic, typ in self.topics.items():
            if typ not in schemas:
                schemas[typ] = self._writer.register_schema(
                    name=typ, encoding='ros2msg', data=definitions[typ].encode())
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=schemas[typ])
            cls = classes[typ]
            self._subs.append(node.create_subscription(
                cls, topic, lambda data, t=topic: self._write_raw(t, data), qos, raw=True))

    def _write_raw(self, topic: str, data: bytes, t_ns: int | None = None) -> None:
        t_ns = time.time_ns() if t_ns is None else t_ns
        with self._lock:
            if self._closed:
                return
            self._writer.add_message(channel_id=self._channels[topic], log_time=t_ns,
                                     data=bytes(data), publish_time=t_ns,
                                     sequence=self.counts[topic])
            self.counts[topic] += 1

    def write(self, topic: str, msg, t_ns: int | None = None) -> None:
        """Record an in-process message on one of the recorded topics (serialize_message, CDR)."""
        from rclpy.serialization import serialize_message
        self._write_raw(topic, serialize_message(msg), t_ns)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def close(self) -> dict[str, int]:
        """Stop recording and finish the file (idempotent)."""
        with self._lock:
            if self._closed:
                return dict(self.counts)
            self._closed = True
            for s in self._subs:
                try:
                    self._node.destroy_subscription(s)
                except Exception:   # node already destroyed
                    pass
            self._writer.finish()
            self._file.close()
        return dict(self.counts)


DISCOVERY_GRACE_S = 10.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='antenna-pointing record',
                                 description='record the pointing loop topics to MCAP (ROS 2 '
                                             'profile, readable by ros2 bag and Foxglove)')
    ap.add_argument('file', type=Path, help='output FILE.mcap')
    ap.add_argument('--duration', type=float, default=None,
                    help='seconds to record (finite, > 0), counted from the first message '
                         'received (default: until Ctrl-C)')
    ap.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                    help='topics to record (default: the loop topics); TOPIC:pkg/msg/Type '
                         'for a topic outside ' + ', '.join(KNOWN_TOPICS))
    args = ap.parse_args(argv)
    from antenna_pointing.cli import check_output_file, exc_reason
    try:
        if args.duration is not None and not (math.isfinite(args.duration)
                                              and args.duration > 0):
            raise ValueError(f'--duration must be finite and > 0 seconds (got {args.duration:g});'
                             ' omit it to record until Ctrl-C')
        # before ROS starts; the parent folder must exist (it is not created)
        check_output_file(args.file, 'recording')
        topics = parse_topics(args.topics)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2

    import rclpy
    from antenna_pointing.nodes.common import make_executor
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('antenna_pointing_recorder')
    try:
        rec = Recorder(node, args.file, topics)
    except (ValueError, OSError) as exc:
        reason = exc_reason(exc) if isinstance(exc, OSError) and exc.strerror else exc
        print(f'error: cannot record to {str(args.file)!r}: {reason}', file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    ex = make_executor()
    ex.add_node(node)
    print(f'recording {", ".join(topics)} to {args.file}'
          + (f' for {args.duration:g} s' if args.duration is not None else ' (Ctrl-C to stop)'),
          flush=True)
    # --duration counts from the first message, so that discovery (a second or two on a busy
    # machine) does not eat the window; with nothing arriving it gives up DISCOVERY_GRACE_S later.
    t0 = time.monotonic()
    t_first = None
    try:
        while not stop.is_set():
            now = time.monotonic()
            if t_first is None and rec.total:
                t_first = now
            if args.duration is not None:
                start = t_first if t_first is not None else t0 + DISCOVERY_GRACE_S
                if now - start >= args.duration:
                    break
            ex.spin_once(timeout_sec=0.05)
    finally:
        counts = rec.close()
        for s, h in old.items():
            signal.signal(s, h)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'wrote {args.file}: {sum(counts.values())} messages in '
          f'{time.monotonic() - t0:.1f} s; ' + ', '.join(f'{t} {n}' for t, n in counts.items()),
          flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
