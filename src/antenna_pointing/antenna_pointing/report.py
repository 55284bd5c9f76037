"""`antenna-pointing report FILE.mcap [--out DIR]`: book-style figures of a recorded loop run.

Reads an MCAP recording (`record`, demo.py's artifacts/demo.mcap, or the folder `ros2 bag record
-s mcap` writes of the same topics: metadata.yaml and its `<name>_0.mcap`, `_1.mcap`, ... files,
read together; one of them can be given too), deserializes the CDR messages with the Python
classes of their schema names (rclpy.serialization.deserialize_message; the classes from
rosidl_runtime_py get_message when installed, else the generated `pkg.msg` modules) and writes to
DIR (default: next to the file, `<stem>_report/`):

- servo_error.png      command, encoder and servo error e = r - y per axis (Ch. 6.1)
- error_scatter.png    AZ-EL servo-error scatter, as the book's Fig. 6.6 (wind-gust errors)
- error_spectrum.png   power spectral density of the servo error per axis (scipy.signal.welch)
- limiters.png         velocity command u vs uo, and rate / acceleration / CPP limiter activity
                       (Fig. 3.7, Fig. 11.1) with the plant's drive limiter flags from /encoder
- summary.txt          duration, the time base (header stamps or receive times, and why),
                       rms and peak servo error per axis (Ch. 6.1 criteria), messages per
                       topic (every channel, also one without a message); also printed.

The file is read sequentially, so a recording whose end is missing (a killed recorder, a full
disk) is reported up to its last complete chunk, with a "truncated recording" line. A recording
without any message is an error (exit 2), not an empty report.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

SERVO_TOPIC = '/servo_state'
ENCODER_TOPIC = '/encoder'


class Recording(dict):
    """{topic: (type, [log_time_s...], [msg...])} of one recording, and what the reading found:

    - ``channels``: {topic: type} of every channel, also those without a message;
    - ``undecodable``: {topic: type} of the channels whose messages could not be decoded (the
      type is not installed here; their msgs are None);
    - ``truncated``: the file(s) end without the MCAP footer (see :func:`read_recording`);
    - ``notes``: lines for the summary (the truncation, with how many messages were read).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.channels: dict[str, str] = {}
        self.undecodable: dict[str, str] = {}
        self.truncated = False
        self.notes: list[str] = []


def mcap_files(path) -> list[Path]:
    """The MCAP files of a recording: `path` itself, or of a folder (what `ros2 bag record -s
    mcap` writes: metadata.yaml and `<name>_0.mcap`, `<name>_1.mcap`, ... when split) its .mcap
    files in split order. A folder without one: ValueError."""
    path = Path(path)
    if not path.is_dir():
        return [path]
    files = [f for f in path.iterdir() if f.suffix == '.mcap' and f.is_file()]
    if not files:
        raise ValueError(f'cannot read recording {str(path)!r}: is a directory without a .mcap '
                         'file (a ros2 bag folder holds them)')

    def split_index(f: Path):
        tail = f.stem.rpartition('_')[2]
        return (int(tail) if tail.isdigit() else -1, f.name)
    return sorted(files, key=split_index)


def _read_records(path: Path, file_no: int, rows: list, channels: dict, schemas: dict
                  ) -> str | None:
    """The schemas, channels and messages of one MCAP file, in file order: messages appended to
    `rows` as (log_time_ns, file_no, channel_id, data), channels and schemas keyed by
    (file_no, id). Returns None, or the note that the file's end is missing.

    Read sequentially (mcap's StreamReader, no seek to the summary): a file whose end is missing
    (the recorder killed, the disk full, still recording) gives every message of its complete
    chunks; the seeking reader refused the whole file with a cryptic record-length error (audit
    rec-2). A file that is not MCAP (no MCAP header) is still an error."""
    from mcap.records import Channel, Footer, Header, Message, Schema
    from mcap.stream_reader import StreamReader
    header, n0 = False, len(rows)
    with open(path, 'rb') as f:
        try:
            for r in StreamReader(f).records:
                if isinstance(r, Message):
                    rows.append((r.log_time, file_no, r.channel_id, r.data))
                elif isinstance(r, Channel):
                    channels.setdefault((file_no, r.id), r)
                elif isinstance(r, Schema):
                    schemas.setdefault((file_no, r.id), r)
                elif isinstance(r, Header):
                    header = True
                elif isinstance(r, Footer):
                    return None
        except Exception as exc:
            from mcap.exceptions import InvalidMagic
            from antenna_pointing.cli import exc_reason
            if isinstance(exc, InvalidMagic):   # not an MCAP file: one error line, as before
                raise
            if not header:          # (it read "unpack requires a buffer of 8 bytes")
                raise ValueError('truncated before the end of its MCAP header '
                                 f'({exc_reason(exc)})') from None
            why = exc_reason(exc)
        else:
            why = 'no footer'
    return (f'truncated recording: {path.name} ends without its MCAP summary (the recorder was '
            f'killed, the disk filled, or it is still recording); {len(rows) - n0} messages '
            f'read, up to its last complete chunk ({why})')


class _Time(NamedTuple):
    sec: int
    nanosec: int


class _Header(NamedTuple):
    stamp: _Time


class StampOnly(NamedTuple):
    """What :func:`read_recording` keeps of a message whose topic is not in ``full_topics``:
    its header stamp (``header.stamp.sec`` / ``.nanosec`` as in the message), or header None
    when it has none."""
    header: _Header | None


def _stamp_only(msg) -> StampOnly:
    st = getattr(getattr(msg, 'header', None), 'stamp', None)
    return StampOnly(None if st is None else _Header(_Time(st.sec, st.nanosec)))


def read_recording(path, full_topics=None) -> Recording:
    """Messages of an MCAP file (or of a `ros2 bag` folder's .mcap files, :func:`mcap_files`):
    a :class:`Recording`, {topic: (type, [log_time_s...], [msg...])} in log-time order.

    A channel whose type cannot be imported is counted but not decoded (msgs None; listed in
    ``undecodable``). A file whose end is missing is read up to there (``truncated``, ``notes``).
    With ``full_topics`` (a set of topics), the messages of the other topics are kept as their
    :class:`StampOnly` (the summary needs only their times): every decoded message of every
    topic kept took about 1.7 kB a message, 2 GB for an hour of the full loop (audit rec-8).
    """
    from rclpy.serialization import deserialize_message
    from antenna_pointing.record import message_class
    out = Recording()
    rows: list = []
    channels: dict = {}
    schemas: dict = {}
    for k, f in enumerate(mcap_files(path)):
        note = _read_records(f, k, rows, channels, schemas)
        if note:
            out.truncated = True
            out.notes.append(note)
    rows.sort(key=lambda r: r[0])           # stable: the file order within one log time
    info = {}
    for (k, cid), ch in channels.items():
        sch = schemas.get((k, ch.schema_id))
        typ = sch.name if sch is not None else ''
        out.channels.setdefault(ch.topic, typ)
        info[(k, cid)] = (ch.topic, typ, ch.message_encoding)
    classes: dict[tuple, object] = {}
    for t_ns, k, cid, data in rows:
        topic, typ, enc = info.get((k, cid), (f'(channel {cid})', '', ''))
        entry = out.setdefault(topic, (typ, [], []))
        if (typ, enc) not in classes:
            try:
                classes[(typ, enc)] = message_class(typ) if enc == 'cdr' else None
            except Exception:
                classes[(typ, enc)] = None
        cls = classes[(typ, enc)]
        entry[1].append(t_ns * 1e-9)
        msg = deserialize_message(data, cls) if cls is not None else None
        if msg is not None and full_topics is not None and topic not in full_topics:
            msg = _stamp_only(msg)
        entry[2].append(msg)
        if cls is None:
            out.undecodable[topic] = typ or '(no schema)'
    return out


#: A stamp step larger than FORWARD_BREAK_S + FORWARD_BREAK_RATIO x the topic's usual step is a
#: break (a new segment), not time: a lock-step plant restarted at a later epoch keeps the stamps
#: monotone, and its day-long jump read 86409.98 s and 0.01 Hz for a 20-s run (review rec-3).
#: The usual step is the larger of the topic's median stamp step and its receive-time step times
#: its speed (the median ratio of stamp step to receive step, at least 1): /diagnostics is sent
#: by 1-Hz steady-clock timers but stamped in sim time, so in lock-step its stamp steps are the
#: sim speed x its receive steps, and against 10x the receive step alone every one of them was a
#: "jump" above about 11x real time, and the burst after a 3-s recorder stall at 7.5x (review
#: rec2-4). A real pause (the loop stalled 5 s) moves the receive times as much and stays time;
#: the ratio leaves room for a run that lost some messages.
FORWARD_BREAK_S = 1.0
FORWARD_BREAK_RATIO = 10.0
#: How many messages after one whose stamp is out of line with its segment are looked at for one
#: in line again: those between are strays (a message delivered late, a glitched stamp), placed
#: by their receive times, and the segment goes on. A stray that started a segment of its own
#: moved the rest of the topic by its error: one stamp 100 s off read 119.98 s and 8.3 Hz for a
#: 19.98-s 50-Hz run (review rec-1). A run of up to this many stamps ahead (less than the jump
#: limit) followed by one in line with the segment before them, and going on, is strays too:
#: looked at one message ahead only, two stamps 0.5 s ahead were taken as time and the next
#: message as a restart (review rec2-5). A restart stays out of line for much longer than this,
#: and goes back behind the segment, not into it. A back-step that starts a segment of more than
#: this many messages is a restart; a shorter one is the interleaving pattern.
STRAY_LOOKAHEAD = 5
#: Stamps out of order (strays, and back-steps that start a segment of at most STRAY_LOOKAHEAD
#: messages) at more than OUT_OF_ORDER_MIN messages and more than OUT_OF_ORDER_FRACTION of them:
#: the topic's stamps interleave (several publishers, e.g. tlc_lookup and rf_sensor on
#: /pointing_correction one tick apart); as segments it read a quarter of its rate and twice its
#: duration (review rec-2). A restart (a back-step followed by a long segment) is not disorder:
#: counted as one, 6 lock-step runs of 50 ticks put /servo_state on the wall clock, 375 Hz for
#: its 50-Hz loop (review rec2-1).
OUT_OF_ORDER_MIN = 3
OUT_OF_ORDER_FRACTION = 0.01
#: Interleaved stamps no more than this far behind the latest one before them share one clock:
#: the topic's axis is then its stamps sorted (in lock-step, sim time). On the receive times
#: instead (the wall clock in lock-step) /pointing_correction read 750 Hz beside the 50-Hz
#: /servo_state, and nothing said so (review rec2-2). Stamps further apart (a publisher on
#: another clock, glitches), or interleaving with restarts or zero stamps, leave the receive
#: times, said on the topic's own line too.
INTERLEAVE_MAX_S = 1.0


def _receive_axis(times, why: str, **counts) -> dict:
    ax = {'t': list(times), 'stamped': False, 'segments': [], 'back': 0, 'jump': 0,
          'stray': 0, 'zero': 0, 'disorder': 0, 'interleaved': False, 'why': why}
    ax.update(counts)
    return ax


def time_axis(times, msgs) -> dict:
    """A topic's time axis from its header stamps, per segment.

    Returns {'t': [s...], 'stamped': bool, 'segments': [(first, last) index of each stamped
    segment], 'back': how often a stamp went back for good, 'jump': how often it jumped forward
    far beyond the topic's usual step (:data:`FORWARD_BREAK_S`), 'stray': how many stamps were
    out of line with the messages around them (:data:`STRAY_LOOKAHEAD`), 'zero': how many zero
    stamps after the first non-zero one, 'disorder': how many stamps were out of order (strays
    and short back-step segments), 'interleaved': whether the axis is the stamps sorted, 'why':
    why the receive times are used (when not stamped)}.

    A stamp that goes back and stays back (a lock-step plant restarted: sim time starts again),
    one that jumps forward far beyond the usual step (a restart at a later epoch) or a zero
    stamp (a publisher before its clock) ends a segment; the next stamped message starts a new
    one. Within a segment the stamps are the times; a stray stamp, a segment, and a
    zero-stamped message are joined to what comes before by the receive-time gap (all that is
    known there), so the axis never goes back. One such stamp had put the whole topic on the
    receive times, silently: a restarted lock-step run read 80 Hz for its 50-Hz loop (audit
    rec-3). Zero stamps before the first non-zero one are placed before it by their receive
    times (review helper-65). Stamps out of order often (:data:`OUT_OF_ORDER_MIN`) are
    interleaved publishers: sorted, they are the axis when they keep close
    (:data:`INTERLEAVE_MAX_S`). The receive times are the axis when a message has no header
    stamp, every stamp is zero, or the stamps are out of order often and not close.
    """
    times = list(times)
    stamps: list[float | None] = []
    for m in msgs:
        st = getattr(getattr(m, 'header', None), 'stamp', None)
        if st is None:
            return _receive_axis(times, 'no header stamp' if msgs else 'no message')
        x = st.sec + 1e-9 * st.nanosec
        stamps.append(x if x > 0.0 else None)
    lead = next((i for i, v in enumerate(stamps) if v is not None), None)
    if lead is None:
        return _receive_axis(times, 'every header stamp is zero' if msgs else 'no message')
    n = len(stamps)
    # the topic's usual step (FORWARD_BREAK_S): its median stamp step, and its speed
    pairs = [(stamps[b] - stamps[b - 1], times[b] - times[b - 1]) for b in range(1, n)
             if stamps[b] is not None and stamps[b - 1] is not None]
    steps = [d for d, _ in pairs if d > 0.0]
    median_step = float(np.median(steps)) if steps else 0.0
    ratios = [d / r for d, r in pairs if d > 0.0 and r > 0.0]
    speed = max(float(np.median(ratios)), 1.0) if ratios else 1.0

    def in_line(a: int, b: int) -> bool:
        """b's stamp goes on from a's: not back, and no jump far beyond the usual step."""
        d_s = stamps[b] - stamps[a]
        return 0.0 <= d_s <= FORWARD_BREAK_S + FORWARD_BREAK_RATIO * max(
            speed * max(times[b] - times[a], 0.0), median_step)

    # next_break[i]: the first message after i whose stamp does not go on from the one before
    next_break = [n] * (n + 1)
    for b in range(n - 1, 0, -1):
        ok = stamps[b] is not None and stamps[b - 1] is not None and in_line(b - 1, b)
        next_break[b - 1] = next_break[b] if ok else b

    def back_in_line(j: int, i: int) -> int | None:
        """The first message after i (up to STRAY_LOOKAHEAD, no zero stamp between) whose stamp
        goes on from j's."""
        for k in range(i + 1, min(i + 1 + STRAY_LOOKAHEAD, n)):
            if stamps[k] is None:
                return None
            if in_line(j, k):
                return k
        return None

    def after_run_ahead(j: int, i: int) -> int:
        """i, in line with j, and up to STRAY_LOOKAHEAD-1 messages after it ahead of the segment:
        the first message after them when it goes on from j (not from them) and the message
        after it goes on from it, else i (i is no stray)."""
        m = next_break[i]
        if (m - i > STRAY_LOOKAHEAD or m >= n or stamps[m] is None or not in_line(j, m)
                or in_line(i, m)):
            return i
        if m + 1 < n and (stamps[m + 1] is None or not in_line(m, m + 1)):
            return i
        return m

    t = [stamps[lead] - (times[lead] - times[i]) for i in range(lead)]
    segments: list[list[int]] = []
    kinds: list[str] = []                   # how each segment started
    back = jump = stray = zero = 0
    j = None                    # the last message timed by its stamp, in the current segment
    seg_stamp0 = seg_t0 = 0.0
    i = lead
    while i < n:
        x = stamps[i]
        if x is None:                               # a zero stamp: placed by receive time
            zero += 1
            j = None
            t.append(t[-1] + max(times[i] - times[i - 1], 0.0))
            i += 1
            continue
        k = None
        if j is not None:
            k = after_run_ahead(j, i) if in_line(j, i) else back_in_line(j, i)
        if k == i:                                  # goes on in its segment
            t.append(seg_t0 + (x - seg_stamp0))
            segments[-1][1] = i
            j = i
            i += 1
        elif k is not None:                         # strays i..k-1: by their receive times
            t_k = seg_t0 + (stamps[k] - seg_stamp0)
            for m in range(i, k):
                t.append(min(max(t[-1], t[j] + times[m] - times[j]), t_k))
            stray += k - i
            i = k
        else:                                       # the first, or a new segment
            kind = 'first' if i == lead else 'zero'
            if j is not None:
                if x < stamps[j]:
                    back += 1
                    kind = 'back'
                else:
                    jump += 1
                    kind = 'jump'
            v = x if i == lead else t[-1] + max(times[i] - times[i - 1], 0.0)
            seg_t0, seg_stamp0 = v, x
            t.append(v)
            segments.append([i, i])
            kinds.append(kind)
            j = i
            i += 1
    short_back = sum(1 for (a, b), kind in zip(segments, kinds)
                     if kind == 'back' and b - a + 1 <= STRAY_LOOKAHEAD)
    disorder = stray + short_back
    counts = {'back': back, 'jump': jump, 'stray': stray, 'zero': zero, 'disorder': disorder}
    if disorder > OUT_OF_ORDER_MIN and disorder > OUT_OF_ORDER_FRACTION * n:
        lag, top = 0.0, stamps[lead]
        for x in stamps[lead:]:
            if x is not None:
                lag, top = max(lag, top - x), max(top, x)
        if (lead == 0 and zero == 0 and jump == 0 and back == short_back
                and lag <= INTERLEAVE_MAX_S):
            return {'t': sorted(stamps), 'stamped': True, 'segments': [(0, n - 1)], 'why': '',
                    'interleaved': True, **counts}
        return _receive_axis(times, f'the header stamps are out of order at {disorder} of {n} '
                             'messages and not within '
                             f'{INTERLEAVE_MAX_S:g} s of each other (several clocks, restarts '
                             'or glitches?)', **counts)
    return {'t': t, 'stamped': True, 'segments': [tuple(s) for s in segments], 'why': '',
            'interleaved': False, **counts}


def axis_rate_hz(ax: dict) -> float:
    """Messages per second of a :func:`time_axis`: over the stamped segments only (the
    receive-time joins between them are no sample spacing), else over the whole axis. A count
    over a span, not a median step: a topic with several publishers (/diagnostics, one a node)
    has steps of any length between theirs."""
    t = ax['t']
    if ax['stamped']:
        n = sum(b - a for a, b in ax['segments'])
        span = sum(t[b] - t[a] for a, b in ax['segments'])
    else:
        n, span = len(t) - 1, (t[-1] - t[0]) if t else 0.0
    return n / span if n > 0 and span > 0 else math.nan


def axis_tick_rate_hz(ax: dict) -> float:
    """The tick rate of a one-publisher periodic topic (/servo_state): 1 / the median step of
    its axis within the stamped segments (else of the whole axis), what the spectrum's fs is
    too; a stray stamp, a join or a pause the segments missed does not move it. No step > 0 in
    the median: :func:`axis_rate_hz`."""
    t = np.asarray(ax['t'], dtype=float)
    if ax['stamped']:
        steps = np.concatenate([np.diff(t[a:b + 1]) for a, b in ax['segments']] or [[]])
    else:
        steps = np.diff(t)
    dt = float(np.median(steps)) if steps.size else 0.0
    return 1.0 / dt if dt > 0 else axis_rate_hz(ax)


def time_base_text(topic: str, ax: dict) -> str:
    """The summary's "time base:" words for one topic's axis."""
    if not ax['stamped']:
        return f'{topic} receive times ({ax["why"]})'
    if ax.get('interleaved'):
        return (f'{topic} header stamps sorted (out of order at {ax["disorder"]} of '
                f'{len(ax["t"])} messages: several publishers whose stamps interleave, on one '
                'clock)')
    n = len(ax['segments'])
    text = f'{topic} header stamps'
    if n > 1 or ax['zero']:
        why = []
        if ax['back']:
            why.append(f'a stamp went back {ax["back"]} time(s), e.g. a restarted lock-step '
                       'plant')
        if ax['jump']:
            why.append(f'a stamp jumped {ax["jump"]} time(s) more than {FORWARD_BREAK_S:g} s + '
                       f'{FORWARD_BREAK_RATIO:g}x the usual step ahead, e.g. a lock-step '
                       'plant restarted at a later epoch')
        if ax['zero']:
            why.append(f'{ax["zero"]} zero stamp(s)')
        text += f' in {n} segment(s) ({"; ".join(why)}; joined by the receive times)'
    if ax['stray']:
        text += (f'; {ax["stray"]} stray stamp(s) out of line with the messages around them '
                 '(a late message, a glitch) placed by their receive times')
    return text


def servo_series(rec: dict) -> dict[str, np.ndarray]:
    """Arrays from /servo_state: t (s from the first sample, :func:`time_axis`) and per-axis
    fields; also the axis itself ('axis'), its 'rate_hz' (:func:`axis_tick_rate_hz`) and
    'single_loop' (the /encoder flag: velocity_command_deg_s is then a torque command in
    deg/s^2)."""
    if SERVO_TOPIC not in rec:
        return {}
    _, times, msgs = rec[SERVO_TOPIC]
    pairs = [(t, m) for t, m in zip(times, msgs) if m is not None]
    if not pairs:
        return {}
    ax = time_axis([t for t, _ in pairs], [m for _, m in pairs])
    pairs = list(zip(ax['t'], [m for _, m in pairs]))
    t0 = pairs[0][0]
    s = {'t': np.array([t - t0 for t, _ in pairs]),
         'mode': [m.mode for _, m in pairs]}
    for name in ('az', 'el'):
        for f in ('command_deg', 'encoder_deg', 'servo_error_mdeg', 'velocity_command_deg_s',
                  'velocity_command_unlimited_deg_s', 'rate_limited', 'accel_limited',
                  'cpp_limited'):
            s[f'{name}_{f}'] = np.array([float(getattr(getattr(m, name), f)) for _, m in pairs])
    s['t0'] = t0
    s['stamped'] = ax['stamped']
    s['axis'] = ax
    s['rate_hz'] = axis_tick_rate_hz(ax)
    enc = [m for m in rec.get(ENCODER_TOPIC, (None, [], []))[2] if m is not None]
    s['single_loop'] = bool(enc) and any(getattr(m, 'single_loop', False) for m in enc)
    return s


def error_stats(err_mdeg: np.ndarray) -> tuple[float, float]:
    """rms and peak (max |e|) of a servo error series (Ch. 6.1)."""
    e = np.asarray(err_mdeg, dtype=float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return math.nan, math.nan
    return float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))


def _error_line(label: str, err_mdeg) -> str:
    """``servo error AZ: rms .. mdeg, peak .. mdeg``, saying over how many ticks when some were
    not finite (dropped from the statistics), and that there are none when none is."""
    e = np.asarray(err_mdeg, dtype=float)
    n_ok = int(np.count_nonzero(np.isfinite(e)))
    if n_ok == 0:
        return f'servo error {label}: no finite sample in {e.size} tick(s)'
    rms, pk = error_stats(e)
    line = f'servo error {label}: rms {rms:.4f} mdeg, peak {pk:.4f} mdeg'
    if n_ok < e.size:
        line += f' (over {n_ok} of {e.size} ticks: {e.size - n_ok} not finite, left out)'
    return line


def summary_text(path, rec: dict, s: dict) -> str:
    lines = [f'recording: {path}']
    lines += list(getattr(rec, 'notes', []))
    axes = {}
    for topic, (_, ts, ms) in rec.items():
        ok = [(t, m) for t, m in zip(ts, ms) if m is not None]
        axes[topic] = (time_axis([t for t, _ in ok], [m for _, m in ok]) if ok else
                       _receive_axis(ts, 'not decoded'))
    if s:       # the servo's own time (sim time in lock-step)
        dur = float(s['t'][-1]) if len(s['t']) else 0.0
        lines.append(f'duration: {dur:.2f} s')
        lines.append('time base: ' + time_base_text(SERVO_TOPIC, s['axis']))
    else:
        # each topic on its own base (stamps in sim time, receive times on the wall clock):
        # max - min over all of them read 3.1e7 s for a 10-s lock-step run (audit rec-5)
        spans = {t: (a['t'][-1] - a['t'][0]) if len(a['t']) > 1 else 0.0
                 for t, a in axes.items()}
        longest = max(spans, key=spans.get) if spans else None
        dur = spans[longest] if longest else 0.0
        lines.append(f'duration: {dur:.2f} s' + (f' (the longest span of one topic: {longest})'
                                                 if longest else ''))
        lines.append('time base: each topic its own: ' + '; '.join(
            time_base_text(t, axes[t]) for t in sorted(axes)) if axes else
            'time base: none (no message)')
    if s:
        n = len(s['t'])
        rate = s['rate_hz']
        lines.append(f'servo ticks: {n} ({rate:.2f} Hz)' if math.isfinite(rate) else
                     f'servo ticks: {n} (no rate: a single tick or no time span)')
        for ax in ('az', 'el'):
            lines.append(_error_line(ax.upper(), s[f'{ax}_servo_error_mdeg']))
        track = np.array([m == 'TRACK' for m in s['mode']])
        if track.any() and not track.all():
            for ax in ('az', 'el'):
                lines.append(_error_line(f'{ax.upper()} (TRACK only)',
                                         s[f'{ax}_servo_error_mdeg'][track]))
        for ax in ('az', 'el'):
            frac = {k: float(np.mean(s[f'{ax}_{k}'])) for k in
                    ('rate_limited', 'accel_limited', 'cpp_limited')}
            lines.append(f'limiters {ax.upper()}: ' + ', '.join(
                f'{k} {100 * v:.1f}%' for k, v in frac.items()))
    elif SERVO_TOPIC in getattr(rec, 'undecodable', {}):
        # (it read "no /servo_state messages" beside a count of them; audit rec-7)
        lines.append(f'{SERVO_TOPIC}: {len(rec[SERVO_TOPIC][1])} messages of type '
                     f'{rec.undecodable[SERVO_TOPIC]} could not be decoded (the type is not '
                     'installed here): no servo error statistics')
    else:
        lines.append(f'no {SERVO_TOPIC} messages: no servo error statistics')
    lines.append('messages per topic:')
    channels = dict(getattr(rec, 'channels', {}))
    channels.update({t: e[0] for t, e in rec.items()})
    for topic in sorted(channels):
        typ = channels[topic]
        ts = axes[topic]['t'] if topic in axes else []
        hz = ''
        if topic in axes:
            r = axis_rate_hz(axes[topic])
            hz = f', {r:.1f} Hz' if math.isfinite(r) else ''
        note = ' (not decoded)' if topic in getattr(rec, 'undecodable', {}) else ''
        if topic in axes and axes[topic]['disorder'] and not axes[topic]['stamped']:
            # (beside /servo_state's sim-time rates a wall-clock one said nothing; review rec2-2)
            note += ' (by receive times: stamps out of order)'
        elif topic in axes and axes[topic].get('interleaved'):
            note += ' (stamps sorted: several publishers)'
        lines.append(f'  {topic:24s} {len(ts):7d}  {typ}{hz}{note}')
    return '\n'.join(lines) + '\n'


def _figures(rec: dict, s: dict, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from scipy.signal import welch
    written = []
    if not s:
        return written
    t = s['t']

    # command / position / servo error per axis (Ch. 6.1)
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for j, name in enumerate(('az', 'el')):
        ax[0, j].plot(t, s[f'{name}_command_deg'], label='command r')
        ax[0, j].plot(t, s[f'{name}_encoder_deg'], '--', label='encoder y')
        ax[0, j].set_ylabel(f'{name.upper()} position, deg')
        ax[0, j].legend(fontsize=8)
        ax[1, j].plot(t, s[f'{name}_servo_error_mdeg'], lw=0.8)
        ax[1, j].set_ylabel(f'{name.upper()} servo error, mdeg')
        ax[1, j].set_xlabel('time, s')
        for a in ax[:, j]:
            a.grid(True, alpha=0.3)
    fig.suptitle('command, encoder and servo error e = r - y')
    fig.tight_layout()
    written.append(out / 'servo_error.png')
    fig.savefig(written[-1], dpi=90)
    plt.close(fig)

    # AZ-EL servo error scatter (Fig. 6.6)
    fig, a = plt.subplots(figsize=(6, 6))
    e_az, e_el = s['az_servo_error_mdeg'], s['el_servo_error_mdeg']
    a.plot(e_az, e_el, '.', ms=2)
    both = np.abs(np.r_[e_az, e_el])
    both = both[np.isfinite(both)]            # none finite: an empty plot, not a crash
    lim = max(float(np.max(both)) if both.size else 1.0, 1e-6) * 1.1
    a.set_xlim(-lim, lim)
    a.set_ylim(-lim, lim)
    a.set_aspect('equal')
    a.axhline(0, color='k', lw=0.5)
    a.axvline(0, color='k', lw=0.5)
    a.set_xlabel('AZ servo error, mdeg')
    a.set_ylabel('EL servo error, mdeg')
    a.set_title('servo error, EL vs AZ (cf. Fig. 6.6)')
    a.grid(True, alpha=0.3)
    fig.tight_layout()
    written.append(out / 'error_scatter.png')
    fig.savefig(written[-1], dpi=90)
    plt.close(fig)

    # servo error spectrum (Welch)
    fig, a = plt.subplots(figsize=(8, 5))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.02
    fs = 1.0 / dt if dt > 0 else 50.0
    for name in ('az', 'el'):
        e = s[f'{name}_servo_error_mdeg']
        e = e[np.isfinite(e)]
        if len(e) >= 16:
            f, p = welch(e - np.mean(e), fs=fs, nperseg=min(len(e), 512))
            a.loglog(f[1:], p[1:], label=name.upper())
    a.set_xlabel('frequency, Hz')
    a.set_ylabel('PSD of servo error, mdeg$^2$/Hz')
    a.set_title(f'servo error spectrum (Welch, fs = {fs:.1f} Hz)')
    a.grid(True, which='both', alpha=0.3)
    a.legend()
    fig.tight_layout()
    written.append(out / 'error_spectrum.png')
    fig.savefig(written[-1], dpi=90)
    plt.close(fig)

    # limiter activity (Fig. 3.7 rate/accel limiters, Fig. 11.1 CPP)
    enc = None
    if ENCODER_TOPIC in rec:
        _, et, em = rec[ENCODER_TOPIC]
        pairs = [(x, m) for x, m in zip(et, em) if m is not None]
        ax_e = time_axis([x for x, _ in pairs], [m for _, m in pairs])
        te, stamped = ax_e['t'], ax_e['stamped']
        pairs = list(zip(te, [m for _, m in pairs]))
        if pairs and stamped == s.get('stamped', False):
            # (on one time base with the servo only: a topic on receive times beside one on
            # stamps was 3.1e7 s off in the figure; review helper-64)
            enc = (np.array([x - s['t0'] for x, _ in pairs]), pairs)
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for j, name in enumerate(('az', 'el')):
        ax[0, j].plot(t, s[f'{name}_velocity_command_unlimited_deg_s'], label='uo (unlimited)')
        ax[0, j].plot(t, s[f'{name}_velocity_command_deg_s'], '--', label='u (limited)')
        # single loop (no velocity loop, Ch. 10): u is a torque command at unit inertia
        # (ServoAxis.msg), not a velocity
        ax[0, j].set_ylabel(f'{name.upper()} torque command, deg/s$^2$' if s['single_loop']
                            else f'{name.upper()} velocity command, deg/s')
        ax[0, j].legend(fontsize=8)
        flags = [('rate_limited', 'controller rate limit'),
                 ('accel_limited', 'controller accel limit'), ('cpp_limited', 'CPP limit')]
        for k, (f, lbl) in enumerate(flags):
            ax[1, j].step(t, s[f'{name}_{f}'] * 0.8 + 1.0 * k, where='post', label=lbl)
        if enc is not None:
            te, pairs = enc
            for k, f in enumerate(('rate_limited', 'accel_limited')):
                v = np.array([float(getattr(m, f'{name}_{f}')) for _, m in pairs])
                ax[1, j].step(te, v * 0.8 + 3.0 + k, where='post', label=f'drive {f}')
        ax[1, j].set_yticks([])
        ax[1, j].set_ylabel('limiter active')
        ax[1, j].set_xlabel('time, s')
        ax[1, j].legend(fontsize=7, loc='upper right')
        for a in ax[:, j]:
            a.grid(True, alpha=0.3)
    fig.suptitle('limiter activity (Fig. 3.7, Fig. 11.1)')
    fig.tight_layout()
    written.append(out / 'limiters.png')
    fig.savefig(written[-1], dpi=90)
    plt.close(fig)
    return written


class EmptyRecording(ValueError):
    """A recording with no message (nothing was received, or its end is missing)."""


def default_out(path, out=None) -> Path:
    """The output folder: `out`, else `<stem>_report` next to the recording."""
    path = Path(path)
    if out:
        return Path(out)
    path = Path(os.path.normpath(path))     # a bag folder given as 'bag/': bag_report
    return path.with_name(path.stem + '_report')


def make_report(path, out=None) -> tuple[str, list[Path]]:
    """Read `path`, write the figures and summary.txt to `out`; returns (summary, files)."""
    path = Path(path)
    out = default_out(path, out)
    rec = read_recording(path, full_topics={SERVO_TOPIC, ENCODER_TOPIC})   # (what _figures uses)
    if not any(len(e[1]) for e in rec.values()):
        # an empty run is no report: exit 0 and "duration: 0.00 s" let
        # `record x && report x` pass on no data (audit rec-6)
        why = [('channels: ' + ', '.join(sorted(rec.channels))) if rec.channels else
               'no channel'] + rec.notes
        raise EmptyRecording(f'cannot read recording {str(path)!r}: it holds no message '
                             f'({"; ".join(why)})')
    s = servo_series(rec)
    text = summary_text(path, rec, s)
    try:
        out.mkdir(exist_ok=True)
        files = _figures(rec, s, out)
        (out / 'summary.txt').write_text(text)
    except OSError as exc:
        from antenna_pointing.cli import exc_reason
        # a write error, whether or not it names a file (savefig's ENOSPC names none: it was
        # said as "cannot read recording": audit helper-197, 4)
        raise ReportWriteError(f'cannot write the report to {str(out)!r}: '
                               f'{exc_reason(exc)}') from exc
    files.append(out / 'summary.txt')
    return text, files


class ReportWriteError(Exception):
    """The report's figures or summary could not be written to its folder."""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='antenna-pointing report',
                                 description='figures and a summary of an MCAP recording')
    ap.add_argument('file', type=Path,
                    help='FILE.mcap (from antenna-pointing record or the demo), or the folder '
                         '`ros2 bag record -s mcap` writes (its .mcap files, split ones too); a '
                         'file whose end is missing (a killed recorder) is read up to there')
    ap.add_argument('--out', type=Path, default=None,
                    help='output folder, created (its parent must exist; default: '
                         '<FILE stem>_report next to FILE)')
    args = ap.parse_args(argv)
    from antenna_pointing.cli import check_input_file, check_output_dir, exc_reason
    try:
        if args.file.is_dir():
            for f in mcap_files(args.file):
                check_input_file(f, 'recording')
        else:
            check_input_file(args.file, 'recording')
        # the folder itself is created, a missing parent is not (a typo must not make trees)
        check_output_dir(default_out(args.file, args.out),
                         '--out' if args.out else 'report folder')
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        text, files = make_report(args.file, args.out)
    except (EmptyRecording, ReportWriteError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except Exception as exc:   # a foreign or damaged file: say so, no traceback
        # (a write error is ReportWriteError, from make_report's writing alone)
        print(f'error: cannot read recording {str(args.file)!r}: {exc_reason(exc)}',
              file=sys.stderr)
        return 2
    print(text, end='')
    print('wrote: ' + ', '.join(str(f) for f in files))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
