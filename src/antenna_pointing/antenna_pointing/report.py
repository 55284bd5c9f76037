"""`antenna-pointing report FILE.mcap [--out DIR]`: book-style figures of a recorded loop run.

Reads an MCAP recording (`record`, demo.py's artifacts/demo.mcap, or `ros2 bag record -s mcap`
of the same topics), deserializes the CDR messages with the Python classes of their schema names
(rclpy.serialization.deserialize_message; the classes from rosidl_runtime_py get_message when
installed, else the generated `pkg.msg` modules) and writes to DIR (default: next to the file,
`<stem>_report/`):

- servo_error.png      command, encoder and servo error e = r - y per axis (Ch. 6.1)
- error_scatter.png    AZ-EL servo-error scatter, as the book's Fig. 6.6 (wind-gust errors)
- error_spectrum.png   power spectral density of the servo error per axis (scipy.signal.welch)
- limiters.png         velocity command u vs uo, and rate / acceleration / CPP limiter activity
                       (Fig. 3.7, Fig. 11.1) with the plant's drive limiter flags from /encoder
- summary.txt          duration, rms and peak servo error per axis (Ch. 6.1 criteria),
                       messages per topic; also printed.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

SERVO_TOPIC = '/servo_state'
ENCODER_TOPIC = '/encoder'


def read_recording(path) -> dict:
    """Messages of an MCAP file: {topic: (type, [log_time_s...], [msg...])}.

    A channel whose type cannot be imported is counted but not decoded (msgs None).
    """
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from antenna_pointing.record import message_class
    out: dict[str, list] = {}
    classes: dict[str, object] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            name = schema.name if schema is not None else ''
            entry = out.setdefault(channel.topic, [name, [], []])
            if name not in classes:
                try:
                    classes[name] = (message_class(name)
                                     if channel.message_encoding == 'cdr' else None)
                except Exception:
                    classes[name] = None
            cls = classes[name]
            entry[1].append(message.log_time * 1e-9)
            entry[2].append(deserialize_message(message.data, cls) if cls is not None else None)
    return {t: (e[0], e[1], e[2]) for t, e in out.items()}


def message_times(times, msgs) -> list[float]:
    """The times of a topic's messages: their header stamps when every decoded message has a
    non-zero one and they do not go back, else the recorder's receive times ``times``. A
    lock-step recording runs in sim time: timed by the wall clock its 50-Hz servo read 79 Hz
    and its spectrum 1.6x too high in frequency (audit helper-61); ``identify`` used the stamps
    already."""
    return time_base(times, msgs)[0]


def time_base(times, msgs) -> tuple[list[float], bool]:
    """``(times, stamped)``: :func:`message_times`, and whether they are the stamps."""
    stamps = header_stamps(msgs, times)
    return (list(times), False) if stamps is None else (stamps, True)


def header_stamps(msgs, times=None) -> list[float] | None:
    """The messages' header stamps (s), or None when one has none, a zero one after the first
    stamped one, or one that goes back (then the receive times are the time base:
    :func:`message_times`). Zero-stamped messages before the first stamped one (a node
    publishing before its clock starts) are placed by their receive times ``times`` before
    it; one zero stamp there had put the whole topic on receive times (review helper-65)."""
    stamps: list[float | None] = []
    last = None
    for m in msgs:
        st = getattr(getattr(m, 'header', None), 'stamp', None)
        if st is None:
            return None
        x = st.sec + 1e-9 * st.nanosec
        if x <= 0.0:
            if last is not None or times is None:
                return None
            stamps.append(None)
            continue
        if last is not None and x < last:
            return None
        stamps.append(x)
        last = x
    lead = next((i for i, v in enumerate(stamps) if v is not None), None)
    if lead is None:
        return None if stamps else []
    for i in range(lead):
        stamps[i] = stamps[lead] - (times[lead] - times[i])
    return stamps


def servo_series(rec: dict) -> dict[str, np.ndarray]:
    """Arrays from /servo_state: t (s from the first sample, :func:`message_times`) and
    per-axis fields."""
    if SERVO_TOPIC not in rec:
        return {}
    _, times, msgs = rec[SERVO_TOPIC]
    pairs = [(t, m) for t, m in zip(times, msgs) if m is not None]
    tt, stamped = time_base([t for t, _ in pairs], [m for _, m in pairs])
    pairs = list(zip(tt, [m for _, m in pairs]))
    if not pairs:
        return {}
    t0 = pairs[0][0]
    s = {'t': np.array([t - t0 for t, _ in pairs]),
         'mode': [m.mode for _, m in pairs]}
    for ax in ('az', 'el'):
        for f in ('command_deg', 'encoder_deg', 'servo_error_mdeg', 'velocity_command_deg_s',
                  'velocity_command_unlimited_deg_s', 'rate_limited', 'accel_limited',
                  'cpp_limited'):
            s[f'{ax}_{f}'] = np.array([float(getattr(getattr(m, ax), f)) for _, m in pairs])
    s['t0'] = t0
    s['stamped'] = stamped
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
    spans = {}
    for topic, (_, ts, ms) in rec.items():
        ok = [(t, m) for t, m in zip(ts, ms) if m is not None]
        tt = message_times([t for t, _ in ok], [m for _, m in ok]) if ok else list(ts)
        spans[topic] = tt
    if s:       # the servo's own time (sim time in lock-step)
        dur = float(s['t'][-1]) if len(s['t']) else 0.0
    else:
        all_t = [t for ts in spans.values() for t in ts]
        dur = (max(all_t) - min(all_t)) if all_t else 0.0
    lines.append(f'duration: {dur:.2f} s')
    if s:
        n = len(s['t'])
        rate = (n - 1) / s['t'][-1] if n > 1 and s['t'][-1] > 0 else math.nan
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
    else:
        lines.append(f'no {SERVO_TOPIC} messages: no servo error statistics')
    lines.append('messages per topic:')
    for topic in sorted(rec):
        typ, ts = rec[topic][0], spans[topic]
        span = ts[-1] - ts[0] if len(ts) > 1 else 0.0
        hz = f', {(len(ts) - 1) / span:.1f} Hz' if span > 0 else ''
        lines.append(f'  {topic:24s} {len(ts):7d}  {typ}{hz}')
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
        te, stamped = time_base([x for x, _ in pairs], [m for _, m in pairs])
        pairs = list(zip(te, [m for _, m in pairs]))
        if pairs and stamped == s.get('stamped', False):
            # (on one time base with the servo only: a topic on receive times beside one on
            # stamps was 3.1e7 s off in the figure; review helper-64)
            enc = (np.array([x - s['t0'] for x, _ in pairs]), pairs)
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for j, name in enumerate(('az', 'el')):
        ax[0, j].plot(t, s[f'{name}_velocity_command_unlimited_deg_s'], label='uo (unlimited)')
        ax[0, j].plot(t, s[f'{name}_velocity_command_deg_s'], '--', label='u (limited)')
        ax[0, j].set_ylabel(f'{name.upper()} velocity command, deg/s')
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


def default_out(path, out=None) -> Path:
    """The output folder: `out`, else `<stem>_report` next to the recording."""
    path = Path(path)
    return Path(out) if out else path.with_name(path.stem + '_report')


def make_report(path, out=None) -> tuple[str, list[Path]]:
    """Read `path`, write the figures and summary.txt to `out`; returns (summary, files)."""
    path = Path(path)
    out = default_out(path, out)
    rec = read_recording(path)
    out.mkdir(exist_ok=True)
    s = servo_series(rec)
    text = summary_text(path, rec, s)
    files = _figures(rec, s, out)
    (out / 'summary.txt').write_text(text)
    files.append(out / 'summary.txt')
    return text, files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='antenna-pointing report',
                                 description='figures and a summary of an MCAP recording')
    ap.add_argument('file', type=Path, help='FILE.mcap (from antenna-pointing record or the demo)')
    ap.add_argument('--out', type=Path, default=None,
                    help='output folder (default: <FILE stem>_report next to the file)')
    args = ap.parse_args(argv)
    from antenna_pointing.cli import check_input_file, check_output_dir, exc_reason
    try:
        check_input_file(args.file, 'recording')
        # the folder itself is created, a missing parent is not (a typo must not make trees)
        check_output_dir(default_out(args.file, args.out),
                         '--out' if args.out else 'report folder')
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        text, files = make_report(args.file, args.out)
    except Exception as exc:   # a truncated or foreign file: say so, no traceback
        written = getattr(exc, 'filename', None)
        if isinstance(exc, OSError) and written and Path(written) != args.file:
            # writing the figures (the folder removed meanwhile, disk full, ...)
            print(f'error: cannot write the report to {written!r}: {exc_reason(exc)}',
                  file=sys.stderr)
        else:
            print(f'error: cannot read recording {str(args.file)!r}: {exc_reason(exc)}',
                  file=sys.stderr)
        return 2
    print(text, end='')
    print('wrote: ' + ', '.join(str(f) for f in files))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
