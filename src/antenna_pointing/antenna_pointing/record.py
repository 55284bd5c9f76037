"""`antenna-pointing record FILE.mcap [--duration S] [--topics ...] [--force]`: record the loop.

Subscribes to the loop topics (README "Nodes and topics": /pointing_command, /encoder,
/velocity_command, /servo_state, /wind_disturbance, /rf_beam_error, /pointing_correction,
/diagnostics, /joint_states) and writes them to one MCAP file in the standard ROS 2 profile, the
layout of the .mcap file(s) `ros2 bag record -s mcap` writes into its bag folder (beside a
metadata.yaml, which this file has not), so `ros2 bag info/play`, Foxglove and `report` read
it:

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
SIGTERM or after --duration seconds; the data reach the disk (fsync) every FLUSH_INTERVAL_S (2 s),
so a killed recorder or a power loss loses no more (`report` reads such a file up to there); the
file's directory is fsynced once (best effort), and a filesystem that cannot fsync
(FSYNC_UNSUPPORTED) records without it, with a warning.
Topic names and types are checked before the file is opened; an existing non-empty FILE is
refused without --force.
Exit 0 recorded, 1 nothing received (a warning), 2 bad input or a write error (one `error:` line).

Python API (reused by demo.py on its monitor node):

    rec = Recorder(node, 'artifacts/demo.mcap')      # default topics; or topics=[...]
    ...spin the node...
    rec.close()                                       # -> {topic: message count}
    rec.note                                          # None, or a line for the user (old mcap)
    rec.fsync_note                                    # None, or: this filesystem cannot fsync
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import re
import signal
import stat
import sys
import threading
import time
from pathlib import Path

from antenna_pointing.core.files import FSYNC_UNSUPPORTED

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


@functools.lru_cache(maxsize=None)
def message_class(type_name: str):
    """The Python class of a message type: rosidl_runtime_py.utilities.get_message when present,
    else the generated module `pkg.msg` (what get_message imports).

    Cached: without rosidl_runtime_py (the PyPI wheels) the failed import searched sys.path
    again for every message, half of `ident`'s reading time of a recording."""
    full = normalize_type(type_name)
    try:
        from rosidl_runtime_py.utilities import get_message
        return get_message(full)
    except ImportError:
        import importlib
        pkg, _, name = full.split('/')
        return getattr(importlib.import_module(f'{pkg}.msg'), name)


def check_topic_name(topic: str) -> str:
    """`topic` if rcl accepts it as a full topic name, else ValueError with rcl's reason.

    rclpy.validate_full_topic_name is rcl's own check (no rclpy.init, no network); it ran only
    inside create_subscription, after the output file had been opened: '/bad topic' was a
    traceback and a 52-byte file in place of the recording of that name (audit rec-1)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    try:
        validate_full_topic_name(topic)
    except InvalidTopicNameException as exc:
        # its message is 'Invalid topic name: REASON:' then the name and a caret under it
        why = str(exc).splitlines()[0].removeprefix('Invalid topic name: ').rstrip(':')
        raise ValueError(f'invalid topic name {topic!r}: {why}') from None
    return topic


def parse_topics(items) -> dict[str, str]:
    """--topics entries: a known topic name, or `topic:pkg/msg/Type` for any other; every name
    checked (:func:`check_topic_name`) and every type name well-formed, before anything starts."""
    if not items:
        return dict(LOOP_TOPICS)
    out = {}
    for item in items:
        topic, _, typ = item.partition(':')
        topic = topic if topic.startswith('/') else '/' + topic
        check_topic_name(topic)
        if typ:
            out[topic] = normalize_type(typ)
        elif topic in KNOWN_TOPICS:
            out[topic] = KNOWN_TOPICS[topic]
        else:
            raise ValueError(f'unknown topic {topic!r}: give its type as {topic}:pkg/msg/Type '
                             f'(known: {", ".join(KNOWN_TOPICS)})')
    return out


def resolve_types(types) -> tuple[dict[str, str], dict[str, type]]:
    """({type: ros2msg definition}, {type: Python class}) of message type names; a type without
    an installed .msg file is FileNotFoundError, one without a Python class ValueError."""
    definitions = {typ: message_definition(typ) for typ in sorted(set(types))}
    classes = {}
    for typ in definitions:
        try:
            classes[typ] = message_class(typ)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ValueError(f'message type {typ} has a .msg file but no Python class '
                             f'here: {exc}') from None
    return definitions, classes


#: The recorder hands its chunk to the file at least this often (in the messages' log time),
#: and fsyncs it, so a killed recorder (SIGKILL, OOM) or a power loss loses at most about this
#: much: with mcap's default 1 MiB chunks a full-loop recording (about 0.8 kB per 50-Hz tick,
#: 40 kB/s) reached the disk only every 20-25 s, and a killed one of less than that held no
#: message at all (audit rec-2). A 2-s chunk of the full loop is about 80 kB before compression.
#: Without the fsync the chunk waited in the page cache, up to the kernel's writeback interval
#: (about 30 s) after a power loss (review rec-5); measured on ext4 (a virtual disk) the fsync
#: took a median 0.25 ms a flush (100k messages: 245k instead of 350k messages/s in-process,
#: far above any loop rate); a slow SD card takes longer, once every 2 s, within the
#: subscriptions' queue depth.
FLUSH_INTERVAL_S = 2.0
# FSYNC_UNSUPPORTED (core.files): fsync errors that mean "this file cannot be synced", not a
# failed write (review rec2-3): the recorder goes on without the fsync and says so
# (``fsync_note``); core.files.replace_atomically writes without it too.


class Recorder:
    """Records `topics` ({topic: type} or a list of known topic names; default LOOP_TOPICS) seen by
    `node` into an MCAP file at `path` (ROS 2 profile, ros2msg schemas, cdr messages).

    The node's executor delivers the messages; writes are serialized by a lock, so any executor
    works. close() writes the MCAP summary and returns the per-topic message counts.

    Everything that can be refused (topic names, types, the subscriptions) is checked before the
    file is opened, so a refused recorder leaves an existing file of that name as it was. A write
    error (disk full, /dev/full) stops the recording: ``error`` holds it, the messages after it
    are dropped, and close() still closes the file (what reached the disk stays readable: the
    chunks are flushed every FLUSH_INTERVAL_S).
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
        self.topics = {check_topic_name(t): normalize_type(ty) for t, ty in topics.items()}
        # every type's definition and class before the file is opened: a mistyped type emptied
        # an existing recording of that name
        definitions, classes = resolve_types(self.topics.values())
        self.counts = {t: 0 for t in self.topics}
        self.error: OSError | None = None
        self._node = node
        self._lock = threading.Lock()
        self._writer = None              # (a message before the file is open is not recorded)
        self._closed = False
        self._subs = []
        qos = QoSProfile(depth=qos_depth, reliability=ReliabilityPolicy.RELIABLE)
        # the subscriptions before the file too: create_subscription is rcl's last word on a
        # name, and what it refuses must not cost the file
        try:
            for topic, typ in self.topics.items():
                self._subs.append(node.create_subscription(
                    classes[typ], topic, lambda data, t=topic: self._write_raw(t, data), qos,
                    raw=True))
        except Exception as exc:
            self._destroy_subscriptions()
            raise ValueError(f'cannot subscribe: {" ".join(str(exc).split())}') from None
        try:
            self._file = open(self.path, 'wb')
        except OSError:
            self._destroy_subscriptions()
            raise
        # Writer.flush() (finish the open chunk, write it out) is new in mcap: 1.6 has it, and
        # pyproject asks for that; with an older mcap each due flush was an AttributeError out of
        # the subscription callback (review rec-4). Without it the messages are written
        # unchunked (each one to the file at once, no compression: 3.6x the size of a synthetic
        # /servo_state + /encoder run), so the 2-s flush still holds; ``note`` says so.
        self.chunked = callable(getattr(Writer, 'flush', None))
        self.note: str | None = None
        self.fsync_note: str | None = None      # set when the filesystem cannot fsync
        if self.chunked:
            writer = Writer(self._file)
        else:
            import mcap
            writer = Writer(self._file, use_chunking=False)
            self.note = (f'mcap {getattr(mcap, "__version__", "(unknown version)")} has no '
                         'Writer.flush(): recording unchunked and uncompressed, so that the data '
                         f'still reach the file every {FLUSH_INTERVAL_S:g} s (pip install '
                         '"mcap>=1.6" for chunks)')
        # fsync only a regular file: on /dev/null or a pipe it is EINVAL, and nothing to keep
        try:
            self._fsync = stat.S_ISREG(os.fstat(self._file.fileno()).st_mode)
        except (OSError, AttributeError, ValueError):
            self._fsync = False
        schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        try:
            writer.start(profile='ros2', library='antenna_pointing record')
            for topic, typ in self.topics.items():
                if typ not in schemas:
                    schemas[typ] = writer.register_schema(
                        name=typ, encoding='ros2msg', data=definitions[typ].encode())
                self._channels[topic] = writer.register_channel(
                    topic=topic, message_encoding='cdr', schema_id=schemas[typ])
            self._file.flush()      # the MCAP header on disk: a killed recorder's file is MCAP
            self._sync_directory()
        except OSError:             # (/dev/full, a full disk)
            self._destroy_subscriptions()
            try:
                self._file.close()
            except OSError:
                pass
            raise
        self._flushed_ns = None
        self._unflushed = 0             # messages written since the last flush
        with self._lock:
            self._writer = writer

    def _destroy_subscriptions(self) -> None:
        for s in self._subs:
            try:
                self._node.destroy_subscription(s)
            except Exception:   # node already destroyed
                pass
        self._subs = []

    def _write_raw(self, topic: str, data: bytes, t_ns: int | None = None) -> None:
        t_ns = time.time_ns() if t_ns is None else t_ns
        with self._lock:
            if self._closed or self._writer is None or self.error is not None:
                return
            try:
                self._writer.add_message(channel_id=self._channels[topic], log_time=t_ns,
                                         data=bytes(data), publish_time=t_ns,
                                         sequence=self.counts[topic])
                self.counts[topic] += 1
                self._unflushed += 1
                if self._flushed_ns is None:
                    self._flushed_ns = t_ns
                self._flush_if_due(t_ns)
            except OSError as exc:              # disk full, /dev/full, a removed USB disk
                self.error = exc

    def _flush_if_due(self, t_ns: int) -> None:
        """(under the lock) The chunk so far to the file, the OS and the disk (fsync) when
        FLUSH_INTERVAL_S has passed since the last flush and a message is waiting."""
        if self._unflushed and t_ns - self._flushed_ns >= FLUSH_INTERVAL_S * 1e9:
            if self.chunked:
                self._writer.flush()
            else:                               # (unchunked: the messages are written already)
                self._file.flush()
            self._sync()
            self._flushed_ns, self._unflushed = t_ns, 0

    def _sync(self) -> None:
        """fsync the file (a regular one); a filesystem that cannot (:data:`FSYNC_UNSUPPORTED`)
        turns the fsync off, with ``fsync_note``; any other OSError is a write error."""
        if self._fsync:
            try:
                os.fsync(self._file.fileno())
            except OSError as exc:
                if exc.errno not in FSYNC_UNSUPPORTED:
                    raise
                self._fsync = False
                self.fsync_note = (f'this filesystem cannot fsync {str(self.path)!r} '
                                   f'({exc.strerror or exc}): the data reach the file every '
                                   f'{FLUSH_INTERVAL_S:g} s but not necessarily the disk, so a '
                                   'power loss may lose more')

    def _sync_directory(self) -> None:
        """fsync the file's directory once, best effort: fsync(2) of the file alone does not
        make its new directory entry durable, and on a filesystem without a journal covering it
        (vfat or exFAT on an SD card) a power loss could lose the whole new file (review
        rec2-6). A directory that cannot be opened or synced is left as it is."""
        if not self._fsync:
            return
        try:
            fd = os.open(self.path.parent, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(fd)
        except OSError:
            pass
        finally:
            os.close(fd)

    def flush_if_due(self, t_ns: int | None = None) -> None:
        """:meth:`_flush_if_due` at `t_ns` (default: now), for a recorder's idle loop: the last
        messages before the loop went quiet reach the file without waiting for the next one."""
        t_ns = time.time_ns() if t_ns is None else t_ns
        with self._lock:
            if self._closed or self._writer is None or self.error is not None:
                return
            try:
                self._flush_if_due(t_ns)
            except OSError as exc:
                self.error = exc

    def write(self, topic: str, msg, t_ns: int | None = None) -> None:
        """Record an in-process message on one of the recorded topics (serialize_message, CDR)."""
        from rclpy.serialization import serialize_message
        self._write_raw(topic, serialize_message(msg), t_ns)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def close(self) -> dict[str, int]:
        """Stop recording and finish the file (idempotent). A write error, here or before, is
        kept in ``error`` (the file is closed all the same), not raised."""
        with self._lock:
            if self._closed:
                return dict(self.counts)
            self._closed = True
            self._destroy_subscriptions()
            if self.error is None:
                try:
                    self._writer.finish()
                    self._file.flush()
                    self._sync()                # (the summary too survives a power loss)
                except OSError as exc:
                    self.error = exc
            try:
                self._file.close()
            except OSError as exc:              # the buffered rest could not be written
                self.error = self.error or exc
        return dict(self.counts)


#: With --duration and no message at all, the recorder gives up this long after its start
#: plus the duration (the duration counts from the first message): then exit 1 and a warning.
DISCOVERY_GRACE_S = 10.0


def existing_recording_error(path) -> str | None:
    """Why writing `path` would erase data (a non-empty file is there), else None."""
    p = os.fspath(path)
    if os.path.isfile(p) and os.path.getsize(p) > 0:
        return (f'it exists and holds {os.path.getsize(p)} bytes (a recording would be erased); '
                'pass --force to overwrite it')
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog='antenna-pointing record',
        description='record the pointing loop topics to MCAP (ROS 2 profile, readable by ros2 bag '
                    'and Foxglove). Exit 0: recorded; 1: no message arrived (the file holds the '
                    f'channels only; with --duration S it gives up {DISCOVERY_GRACE_S:g} + S s '
                    'after the start); 2: bad input or a write error (one error: line).')
    ap.add_argument('file', type=Path, help='output FILE.mcap (an existing non-empty file is '
                                            'refused unless --force)')
    ap.add_argument('--duration', type=float, default=None,
                    help='seconds to record (finite, > 0), counted from the first message '
                         'received (default: until Ctrl-C)')
    ap.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                    help='topics to record (default: the loop topics ' + ', '.join(LOOP_TOPICS)
                         + '); a known name (also ' + ', '.join(EXTRA_TOPICS)
                         + '), or TOPIC:pkg/msg/Type for any other')
    ap.add_argument('--force', action='store_true',
                    help='overwrite an existing non-empty FILE')
    args = ap.parse_args(argv)
    from antenna_pointing.cli import check_output_file, exc_reason
    try:
        if args.duration is not None and not (math.isfinite(args.duration)
                                              and args.duration > 0):
            raise ValueError(f'--duration must be finite and > 0 seconds (got {args.duration:g});'
                             ' omit it to record until Ctrl-C')
        # before ROS starts; the parent folder must exist (it is not created)
        check_output_file(args.file, 'recording')
        # every topic name and type before ROS starts and before the file is touched
        topics = parse_topics(args.topics)
        try:
            resolve_types(topics.values())
        except FileNotFoundError as exc:
            raise ValueError(str(exc)) from None
        why = None if args.force else existing_recording_error(args.file)
        if why:
            raise ValueError(f'cannot write recording {str(args.file)!r}: {why}')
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
    if rec.note:
        print(f'warning: {rec.note}', file=sys.stderr, flush=True)
    print(f'recording {", ".join(topics)} to {args.file}'
          + (f' for {args.duration:g} s' if args.duration is not None else ' (Ctrl-C to stop)'),
          flush=True)
    # --duration counts from the first message, so that discovery (a second or two on a busy
    # machine) does not eat the window; with nothing arriving it gives up DISCOVERY_GRACE_S later.
    t0 = time.monotonic()
    t_first = None
    fsync_warned = False
    try:
        while not stop.is_set() and rec.error is None:
            if rec.fsync_note and not fsync_warned:     # (said when it happens, once)
                print(f'warning: {rec.fsync_note}', file=sys.stderr, flush=True)
                fsync_warned = True
            now = time.monotonic()
            if t_first is None and rec.total:
                t_first = now
            if args.duration is not None:
                start = t_first if t_first is not None else t0 + DISCOVERY_GRACE_S
                if now - start >= args.duration:
                    break
            ex.spin_once(timeout_sec=0.05)
            rec.flush_if_due()
    finally:
        counts = rec.close()
        for s, h in old.items():
            signal.signal(s, h)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    total = sum(counts.values())
    if rec.fsync_note and not fsync_warned:             # (first found at close())
        print(f'warning: {rec.fsync_note}', file=sys.stderr, flush=True)
    if rec.error is not None:
        # (a traceback from close() before; what reached the disk is readable by `report`)
        print(f'error: cannot write recording {str(args.file)!r}: {exc_reason(rec.error)} '
              f'({total} messages recorded before)', file=sys.stderr)
        return 2
    print(f'wrote {args.file}: {total} messages in '
          f'{time.monotonic() - t0:.1f} s; ' + ', '.join(f'{t} {n}' for t, n in counts.items()),
          flush=True)
    if total == 0:
        # `record x --duration 60 && report x` passed on no data (audit rec-6)
        print('warning: no message was received on any topic (is the loop running, on this '
              'ROS_DOMAIN_ID?); the file holds the channels only', file=sys.stderr)
        return 1
    silent = [t for t, n in counts.items() if n == 0]
    if silent:
        print('warning: no message on ' + ', '.join(silent), file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
