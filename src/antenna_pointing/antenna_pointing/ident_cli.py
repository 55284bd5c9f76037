"""`antenna-pointing ident ...`: velocity-loop identification from white-noise tests (Ch. 3).

    identify RECORDING.mcap|.npz|.csv [--axis el] [--test N] [--out MODEL.npz] [--order 40] [--reduce 14] [--plots DIR]
             [--markov okid|fft] [--diameter 34] [--sv-tol 1e-8]
    simulate-test OUT.npz|OUT.csv [--axis el] [--wind-kmh 12] [--duration 600]
             [--rate 30] [--amplitude 0.01] [--closed-loop] [--el 45] [--seed 0]

``identify`` runs :func:`antenna_pointing.core.ident.identify` (spectral estimate eq 3.1-3.5,
OKID/ERA eq 3.13, balanced truncation Ch. 4.4), prints progress and metrics, writes the design
model (load with ``position_controller design_model:=file design_model_file_el:=MODEL.npz``)
and, with ``--plots``, PNGs: ``fig3_4_frf.png`` (magnitude/phase of the velocity loop from the
data), ``fig3_5_coherence.png``, ``fig3_8_identified.png`` (identified model vs data and, for
simulated recordings, the plant's analytic model).  ``simulate-test`` produces a recording
with the core plant (no ROS).

``--order`` / ``--reduce`` are upper bounds: the ERA order stops where the Hankel singular
values fall below ``--sv-tol`` of the largest (0: exactly ``--order``), and the reduction drops
states that carry nothing (a rigid antenna: 2 states).  ``--axis`` is the tested axis: for an
.mcap it picks the axis, for .npz/.csv it names the design model's axis and a recording whose
``config`` says it tested the other axis is refused (its case ignored).  ``--test N``: an
.mcap holding several tests (runs of ``IDENT`` ticks) is refused with their list unless N
picks one; a test interrupted (a stamp step above 1.5 servo periods: an encoder loss) is
refused, as are dropped messages.  Memory: OKID's least squares is kept, about,
within ``core.ident.MAX_OKID_LSQ_BYTES`` (128 MiB): a longer recording's equations are reduced
block by block (a tall-skinny QR; every sample is used), a rate whose 5-s OKID horizon alone needs more
(above ~330 Hz) is refused with the reason; warnings (the model far from the data, a lossy
reduction, no flexible mode) go to stderr.

`main(argv)` returns the exit code: 0 ok, 2 bad input (reason on stderr: an unreadable, empty
or foreign recording, an output path whose folder does not exist -- checked before the work,
an axis mismatch, out of memory).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    ap = ap or argparse.ArgumentParser(prog="antenna-pointing ident",
                                       description="White-noise test identification (Ch. 3).")
    sub = ap.add_subparsers(dest="ident_command", required=True)
    p = sub.add_parser("identify", help="identify a velocity-loop model from a recording")
    p.add_argument("recording", help="recording .mcap (antenna-pointing record of a "
                   "position_controller ident_mode test) or .npz/.csv (core.ident.Recording)")
    p.add_argument("--axis", choices=("az", "el"), default=None,
                   help="the tested axis: .mcap: picks it (default: the one with the larger "
                   "input); .npz/.csv: the design model's axis, refused if the recording's "
                   "config names the other one")
    p.add_argument("--test", type=int, default=None, metavar="N",
                   help=".mcap holding several white-noise tests (runs of IDENT ticks): the "
                   "N-th, 1-based (refused without it when there are several)")
    p.add_argument("--out", default=None, help="design model file (.npz/.json)")
    p.add_argument("--order", type=int, default=40,
                   help="largest identified order (eq 3.13)")
    p.add_argument("--reduce", type=int, default=14,
                   help="largest number of states after reduction (Ch. 4.4)")
    p.add_argument("--sv-tol", type=float, default=None,
                   help="ERA order: keep Hankel singular values above this fraction of the "
                   "largest (default core.ident.HANKEL_SV_TOL = 1e-8; 0 = exactly --order)")
    p.add_argument("--plots", default=None, help="directory for PNG plots")
    p.add_argument("--markov", choices=("okid", "fft"), default="okid")
    p.add_argument("--diameter", type=float, default=34.0, help="antenna diameter m (eq 3.14)")
    s = sub.add_parser("simulate-test", help="simulate a white-noise test (no ROS)")
    s.add_argument("out", help="output recording (.npz or .csv)")
    s.add_argument("--axis", choices=("az", "el"), default="el")
    s.add_argument("--wind-kmh", type=float, default=12.0)
    s.add_argument("--duration", type=float, default=600.0, help="test length s")
    s.add_argument("--rate", type=float, default=30.0, help="sampling rate Hz")
    s.add_argument("--amplitude", type=float, default=0.01,
                   help="noise std deg/s (below the book's 5 %% of the rate limit, Ch. 3.1.2: "
                   "the 0.4 deg/s^2 acceleration limit allows about 0.013 deg/s a sample at "
                   "30 Hz; README)")
    s.add_argument("--closed-loop", action="store_true", help="Fig. 3.3 configuration")
    s.add_argument("--el", type=float, default=45.0, help="elevation deg")
    s.add_argument("--seed", type=int, default=0)
    return ap


def _plots(res, rec, outdir: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from antenna_pointing.core import ident

    outdir.mkdir(exist_ok=True)          # the folder only: its parent was checked up front
    est = res.estimate
    f = est.f_hz[1:]
    dt = 1.0 / rec.rate_hz
    zf = (np.exp(2j * np.pi * f * dt) - 1.0) / dt       # position -> velocity (forward diff.)
    paths = []
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].loglog(f, np.abs(est.G_velocity[1:]))
    ax[0].set_ylabel("magnitude")
    ax[1].semilogx(f, np.degrees(np.unwrap(np.angle(est.G_velocity[1:]))))
    ax[1].set_ylabel("phase, deg")
    ax[1].set_xlabel("frequency, Hz")
    ax[0].set_title("Fig. 3.4: velocity-loop transfer function from the test data")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    paths.append(outdir / "fig3_4_frf.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, a = plt.subplots(figsize=(7, 3.5))
    a.semilogx(f, est.coherence[1:])
    a.set_ylim(0, 1.05)
    a.set_xlabel("frequency, Hz")
    a.set_ylabel("coherence")
    a.set_title("Fig. 3.5: coherence (eq 3.5)")
    a.grid(True, which="both", alpha=0.3)
    paths.append(outdir / "fig3_5_coherence.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, a = plt.subplots(figsize=(7, 4))
    a.loglog(f, np.abs(est.G_velocity[1:]), "--", label="from data")
    a.loglog(f, np.abs(ident.discrete_frf(res.reduced, f, dt) * zf),
             label=f"identified, {res.reduced.nstates} states")
    cfg = rec.config
    if cfg.get("plant_model") == "dsn34m" and cfg.get("axis") in ("az", "el"):
        from antenna_pointing.core.plant import PlantConfig
        pc = PlantConfig(limits_enabled=False,
                         az_elevation_dependent=bool(cfg.get("az_elevation_dependent", False)))
        true = ident.true_axis_model(cfg["axis"], float(cfg.get("el_deg", 45.0)), pc)
        a.loglog(f, np.abs(ident.discrete_frf(true, f, dt) * zf), ":", label="analytic (plant)")
    a.set_xlabel("frequency, Hz")
    a.set_ylabel("magnitude")
    a.set_title("Fig. 3.8: identified model vs test data")
    a.legend()
    a.grid(True, which="both", alpha=0.3)
    paths.append(outdir / "fig3_8_identified.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def recording_from_mcap(path, axis: str | None = None, test: int | None = None):
    """The white-noise test in a ROS 2 MCAP recording (``antenna-pointing record``) as a
    :class:`~antenna_pointing.core.ident.Recording`.

    Reads /servo_state (one message per servo tick: the velocity command sent, incl. the test
    signal, and the encoder), keeps the ticks of mode ``IDENT`` (the test running), and takes
    the axis with the larger input variance unless ``axis`` is given.  Sample time = servo tick
    count times the servo period (the least-squares slope of the stamps,
    :func:`servo_period_s`), or the plant's ``servo_rate_hz`` on /encoder while the test
    ran, when that is recorded and agrees within 1 %.  Refused with the reason: a gap in the
    tick count (dropped messages); the stamps offset from the tick line by more than a servo
    period from some tick on (the test interrupted, e.g. by an encoder loss: no servo state is
    published then and the tick count stops, so the two stretches would be spliced; audit
    helper-135, M1), or back (a clock step back), judged from the offset, not from one long
    step, which scheduling jitter gives too (:func:`stamp_interruption_reason`, review
    helper-143, F2, F3); a period that disagrees (by more than 1 %) with the plant's
    ``servo_rate_hz`` on the /encoder messages of the test's time span (else the last one
    before it; review helper-143, F4), when that is recorded; a recording without
    /servo_state or without a test.

    ``test``: a recording can hold several tests (``ident_mode`` set again, e.g. AZ at several
    elevations, Ch. 3.2.4): runs of ``IDENT`` ticks separated by other modes.  With more than
    one, ``test`` (1-based, in recording order) picks one; without it the recording is refused
    with the list of tests (audit helper-135, L4: it was refused as "dropped messages")."""
    from antenna_pointing.core import ident
    from mcap.reader import make_reader
    from antenna_pointing.cli import check_input_file, exc_reason
    path = Path(check_input_file(path, "recording"))
    from rclpy.serialization import deserialize_message
    from antenna_pointing.record import message_class
    runs, prev_ident = [], False           # one dict of lists per run of IDENT ticks
    plant_rates = []                       # (log time ns, servo_rate_hz) of each /encoder
    seen_topics = set()
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            seen_topics = {c.topic for c in reader.get_summary().channels.values()}
            if "/servo_state" not in seen_topics:
                raise ValueError(f"{path}: no /servo_state in the recording (topics "
                                 f"{sorted(seen_topics)}); record it with antenna-pointing "
                                 "record FILE.mcap")
            topics = ["/servo_state"] + (["/encoder"] if "/encoder" in seen_topics else [])
            for schema, channel, message in reader.iter_messages(topics=topics):
                m = deserialize_message(message.data, message_class(schema.name))
                if channel.topic == "/encoder":
                    rate = float(getattr(m, "servo_rate_hz", 0.0) or 0.0)
                    if rate > 0.0:
                        plant_rates.append((int(message.log_time), rate))
                    continue
                if m.mode != "IDENT":
                    prev_ident = False
                    continue
                if not prev_ident:
                    runs.append({"ticks": [], "stamps": [], "u": {"az": [], "el": []},
                                 "y": {"az": [], "el": []}, "log_ns": [int(message.log_time)] * 2})
                prev_ident = True
                r = runs[-1]
                r["log_ns"][1] = int(message.log_time)
                r["ticks"].append(m.ticks)
                r["stamps"].append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
                for ax in ("az", "el"):
                    a = getattr(m, ax)
                    r["u"][ax].append(a.velocity_command_deg_s)
                    r["y"][ax].append(a.encoder_deg)
    except ValueError:
        raise
    except Exception as exc:       # not an MCAP file, truncated, ...
        raise ValueError(f"{path}: cannot read as MCAP: {exc_reason(exc)}") from exc
    runs = [r for r in runs if len(r["ticks"]) >= 2] or runs
    if not runs or len(runs[0]["ticks"]) < 2:
        raise ValueError(f"{path}: no white-noise test in the recording (no /servo_state in "
                         "mode IDENT: set position_controller ident_mode while recording)")
    if test is not None and not (isinstance(test, int) and 1 <= test <= len(runs)):
        raise ValueError(f"{path}: --test {test} asked for, but the recording holds "
                         f"{len(runs)} test(s) (1..{len(runs)})")
    if len(runs) > 1 and test is None:
        spans = ", ".join(f"{k + 1}: ticks {r['ticks'][0]}-{r['ticks'][-1]}"
                          for k, r in enumerate(runs))
        raise ValueError(f"{path}: {len(runs)} white-noise tests in the recording ({spans}): "
                         "pick one with --test N (or record one test per file)")
    r = runs[(test or 1) - 1]
    ticks, stamps, u, y = r["ticks"], r["stamps"], r["u"], r["y"]
    ticks = np.asarray(ticks)
    steps = np.diff(ticks)
    if np.any(steps < 1):
        raise ValueError(f"{path}: servo ticks out of order or repeated in the test (two "
                         "controllers on /servo_state?)")
    gaps = int(np.sum(steps - 1))
    if gaps:
        k = int(np.argmax(steps))
        raise ValueError(f"{path}: {gaps} servo ticks missing from the test (dropped messages: "
                         f"{int(np.sum(steps > 1))} gap(s), the longest {int(steps[k]) - 1} "
                         f"ticks after tick {int(ticks[k])}): the spectra need every sample")
    stamps_s = 1e-9 * (np.asarray(stamps) - stamps[0])       # ns near 1.8e18
    reason = stamp_interruption_reason(ticks, stamps_s)
    if reason:
        raise ValueError(f"{path}: {reason}")
    dt = servo_period_s(ticks, stamps_s)
    if not dt > 0:
        raise ValueError(f"{path}: time stamps do not advance")
    # review helper-143, F4: the plant's rate while this test ran (its /encoder messages
    # logged within the test's span, else the last one before it), not every /encoder of the
    # file: with tests at two servo rates in one recording each was refused for the other's
    t0, t1 = r["log_ns"]
    before = [x for t, x in plant_rates if t < t0]        # (read in log-time order)
    rates = {x for t, x in plant_rates if t0 <= t <= t1} or set(before[-1:])
    for rate in sorted(rates):
        if abs(rate * dt - 1.0) > 0.01:
            raise ValueError(f"{path}: the test's stamps give a servo rate of {1.0 / dt:.4g} Hz, "
                             f"but the plant on /encoder reports servo_rate_hz {rate:g}: the "
                             "stamps are not one per servo tick (a clock jump, sim time "
                             "paused?)")
    if len(rates) == 1:
        # review helper-143, F3: the plant's own rate, within 1 % of the stamps' (the
        # stamps carry the controller's scheduling jitter; the plant's timer is the rate)
        dt = 1.0 / next(iter(rates))
    if axis is None:
        axis = max(("az", "el"), key=lambda ax: float(np.std(u[ax])))
    t = (ticks - ticks[0]) * dt
    cfg = {"source": str(path), "axis": axis, "servo_ticks": int(len(ticks))}
    if len(runs) > 1:
        cfg["test"] = int(test)
    return ident.Recording(t, np.asarray(u[axis]), np.asarray(y[axis]), 1.0 / dt, cfg)


#: the lower envelope of the stamp residuals: a running minimum over this many ticks on either
#: side of each step, at least (:func:`stamp_interruption_reason`) ...
STAMP_ENVELOPE_TICKS = 12
#: ... and over at least this long, s (a burst of queued samples shorter than this passes)
STAMP_ENVELOPE_S = 0.1


def stamp_envelope_ticks(period_s: float) -> int:
    """The width of the stamps' lower envelope on either side of a step, ticks, at the servo
    period ``period_s``: the more of :data:`STAMP_ENVELOPE_TICKS` and :data:`STAMP_ENVELOPE_S`
    (12 ticks at 50 and 100 Hz, 20 at 200 Hz, 100 at 1 kHz)."""
    return max(STAMP_ENVELOPE_TICKS, int(math.ceil(STAMP_ENVELOPE_S / period_s - 1e-9)))


def stamp_interruption_reason(ticks, stamps_s) -> str | None:
    """Why the stamps ``stamps_s`` (s) of the consecutive servo ``ticks`` of one test show it
    interrupted, else None: an outage or a clock step, told from scheduling jitter by its
    offset.  Outside lock-step a /servo_state stamp is the controller's publish time, so one
    late callback gives one long stamp step and the next stamp is back on the tick line; that
    step (above 1.5 servo periods) was refused, and one 5-ms hiccup threw a 5-minute 200-Hz
    test away (review helper-143, F2).  An outage (no servo state while the encoder is lost:
    the tick count stops, the clock does not; audit helper-135, M1) or a forward clock step
    shifts every later stamp by its length.  A stall of the controller's executor is not one:
    the samples queued meanwhile (/encoder is RELIABLE, depth 10) are worked in a burst after
    it, every tick present, and the stamps come back to the tick line; a running median of the
    residual over +-5 ticks stepped by several periods with a burst of 6 or more and refused a
    complete test (30 ms at 200 Hz, 7 ms at 1 kHz; review helper-154, F2).  The stamps are
    processed in order and can only be late, never early, so the lower edge of the residual
    against the tick line (the median step the period) is judged: its minimum over the
    :func:`stamp_envelope_ticks` ticks after each step less that over the ticks up to it (a
    burst shorter than that, at least 12 ticks and 0.1 s, keeps on-line stamps on both sides,
    and drops out).  A jump of more than a servo period in it is refused, forward as an
    interruption, backward as the clock stepped back (accepted, a -1.5 s step read a 50-Hz
    test as 50.38 Hz: review helper-143, F3); so is a stamp more than a period before the one
    before it, and one stamp step longer than the envelope's width plus a period (no burst
    the envelope passes follows so long a stall; it catches a long outage at an end too).
    A step below a servo period biases the least-squares rate by under 1.5 periods over the
    test's length (3e-4 over 5000 ticks).  (Within the envelope's width of either end of the
    test only the long step and the step back are judged: an offset there is not told from
    late stamps.)"""
    from numpy.lib.stride_tricks import sliding_window_view
    ticks = np.asarray(ticks)
    s = np.asarray(stamps_s, float)
    ds = np.diff(s)
    if len(ds) == 0:
        return None
    period = float(np.median(ds))
    if not period > 0:
        return "the stamps do not advance"
    if np.any(ds < -period):        # (also within a few ticks of an end; less is harmless)
        k = int(np.argmin(ds))
        return (f"the clock stepped back by {-ds[k]:.3g} s after tick {int(ticks[k])} (a "
                "stamp more than a servo period before the one before it: a step of the "
                "system clock?): the servo rate read from the stamps would be off; repeat "
                "the test")
    width = stamp_envelope_ticks(period)
    resid = s - (ticks - ticks[0]) * period
    inf = np.full(width - 1, np.inf)
    # up_to[i]: the minimum over ticks i-width+1 .. i; after[i]: over i .. i+width-1 (the
    # ends: the ticks there are)
    up_to = sliding_window_view(np.concatenate([inf, resid]), width).min(axis=1)
    after = sliding_window_view(np.concatenate([resid, inf]), width).min(axis=1)
    jump = after[1:] - up_to[:-1]           # at step k, between ticks k and k + 1
    # judged only with the full width on both sides: within it of an end, one late stamp (the
    # last callback late) or a burst read as an offset; there the long-step rule below
    jump[:width - 1] = 0.0
    jump[len(jump) - width + 1:] = 0.0
    n = int(np.sum(np.abs(jump) > period))
    k = int(np.argmax(np.abs(jump)))
    if abs(jump[k]) <= period:
        k = int(np.argmax(ds))
        if ds[k] <= (width + 1) * period:
            return None
        jump_s, where = ds[k] - period, "the stamps after it"
    else:
        jump_s, where = float(jump[k]), "every later stamp"
    if jump_s < 0:
        # (the envelope steps down up to its width before the step back: the shortest step)
        k += int(np.argmin(ds[k:k + width + 1]))
        return (f"the clock stepped back by {-jump_s:.3g} s near tick {int(ticks[k])} (the "
                f"stamps against the ticks at {period:.4g} s a tick; {n} offset jump(s) above "
                "a servo period): the servo rate read from the stamps would be off; repeat "
                "the test")
    # the longest step near the jump (an outage is one step: "3.02 s after tick 400")
    lo, hi = max(0, k - width), min(len(ds), k + width + 1)
    j = lo + int(np.argmax(ds[lo:hi]))
    return (f"the test was interrupted for {ds[j]:.3g} s after tick {int(ticks[j])} ({where} "
            f"{jump_s:.3g} s off the tick line at {period:.4g} s a tick; {n} such offset "
            "jump(s) above a servo period; an encoder loss, no servo state being published "
            "without encoder samples, or a clock step): the stretches before and after would "
            "be spliced, and the spectra need every sample; repeat the test")


def servo_period_s(ticks, stamps) -> float:
    """The servo period from the message stamps: the least-squares slope of stamp over tick
    (the timer's jitter averages out), snapped to the nearer of a rate rounded to 0.01 Hz and
    a period rounded to 1 us when within 1e-4 of it (so 30 Hz reads 30 Hz, not 30.03 as a
    period rounded to 0.1 ms did, and 0.03 s stays 0.03 s).  Zero or negative when the stamps
    do not advance."""
    k = np.asarray(ticks, float) - float(ticks[0])
    s = np.asarray(stamps, float) - float(stamps[0])
    if k[-1] <= 0:
        return 0.0
    kc = k - k.mean()
    kk = float(np.dot(kc, kc))
    dt = float(np.dot(kc, s - s.mean()) / kk)
    if not dt > 0:
        return dt
    # the servo period is a round rate (30 Hz: a timer of 33 333 333 ns) or a round period
    # (0.03 s): the nearer of the two snaps when the fit cannot tell them from it (within 4
    # standard errors of the slope, at least 1e-7; snapping the rate alone made an exact
    # 0.03 s 0.030003, and a fixed 1e-4 snapped a jittered short record to any round period)
    res = (s - s.mean()) - dt * kc
    se = math.sqrt(float(np.dot(res, res)) / max(len(k) - 2, 1) / kk)
    cands = [c for c in (1.0 / round(1.0 / dt, 2) if round(1.0 / dt, 2) > 0 else None,
                         round(dt, 6) if round(dt, 6) > 0 else None) if c is not None]
    best = min(cands, key=lambda c: abs(c - dt)) if cands else dt
    return best if abs(best - dt) <= max(4.0 * se, 1e-7 * dt) else dt


RECORDING_SUFFIXES = (".mcap", ".npz", ".csv")


def load_recording(path, axis: str | None = None, test: int | None = None):
    """A recording by its suffix (.mcap, .npz, .csv) as a core.ident.Recording; ValueError
    with the reason (not a regular file, empty, not the format its suffix says, ...).
    ``test``: which test of an .mcap holding several (:func:`recording_from_mcap`); refused for
    .npz/.csv (one test per file)."""
    import zipfile
    from antenna_pointing.cli import check_input_file, exc_reason
    from antenna_pointing.core import ident
    path = Path(check_input_file(path, "recording"))
    suffix = path.suffix
    if suffix not in RECORDING_SUFFIXES:
        raise ValueError(f"cannot read recording {str(path)!r}: unsupported format "
                         f"{suffix or '(no extension)'} (use {', '.join(RECORDING_SUFFIXES)})")
    if suffix == ".mcap":
        return recording_from_mcap(path, axis, test)
    if test is not None:
        raise ValueError(f"--test {test}: {str(path)!r} is a {suffix} recording, which holds "
                         "one test (--test picks one of an .mcap)")
    if suffix == ".npz" and not zipfile.is_zipfile(path):
        raise ValueError(f"cannot read recording {str(path)!r}: not an .npz archive, or a "
                         "truncated one (numpy savez: a zip of arrays t, u, y, rate_hz)")
    try:
        return ident.Recording.load(path)
    except UnicodeDecodeError as exc:
        raise ValueError(f"cannot read recording {str(path)!r}: not UTF-8 text ({exc.reason} "
                         f"at byte {exc.start})") from None
    except ValueError as exc:
        msg = exc_reason(exc)
        raise ValueError(msg if str(path) in msg else
                         f"cannot read recording {str(path)!r}: {msg}") from None
    except (OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ValueError(f"cannot read recording {str(path)!r}: {exc_reason(exc)}") from None


def _design_model_path(out) -> Path:
    """Where core.model_prep.save_design_model writes ``--out``: .npz/.json, else + .npz."""
    p = Path(out)
    return p if p.suffix in (".npz", ".json") else p.with_suffix(".npz")


def _recording_path(out) -> Path:
    """Where core.ident.Recording.save writes: .csv, .npz, else + .npz."""
    p = Path(out)
    return p if p.suffix in (".csv", ".npz") else p.with_suffix(".npz")


def _identify(a) -> int:
    from antenna_pointing.cli import check_output_dir, check_output_file, check_output_suffix
    from antenna_pointing.core import ident
    # output paths first: refused before the identification, not after it
    if a.out:
        check_output_suffix(a.out, "--out", "a design model", (".npz", ".json"),
                            bare_ok=True)
        check_output_file(a.out, "--out", inputs=[a.recording])
        check_output_file(_design_model_path(a.out), "--out", inputs=[a.recording])
    if a.plots:
        check_output_dir(a.plots, "--plots")
    print(f"loading {a.recording}")
    rec = load_recording(a.recording, a.axis, a.test)
    reason = ident.validate_recording(rec, okid_order=a.order if a.markov == "okid" else None)
    if reason:
        raise ValueError(f"bad recording: {reason}")
    # normalised as core.ident.identify does (audit helper-135, L3: "EL" was refused for
    # --axis el, a message that contradicted itself)
    rec_axis = str(rec.config.get("axis", "") or "").strip().lower()
    if a.axis and rec_axis and rec_axis != a.axis:
        # audit helper-80, L2: --axis was ignored for .npz/.csv
        raise ValueError(f"--axis {a.axis} given, but {a.recording} is a test of "
                         f"{str(rec_axis).upper()} (config axis {rec_axis!r})")
    print(f"  {len(rec.t)} samples at {rec.rate_hz} Hz ({len(rec.t) / rec.rate_hz:.0f} s), "
          f"config {rec.config}")
    sv_tol = ident.HANKEL_SV_TOL if a.sv_tol is None else a.sv_tol
    print(f"identifying: spectral estimate, OKID/ERA order <= {a.order}, reduction to <= "
          f"{a.reduce}")
    res = ident.identify(rec, order=a.order, reduce=a.reduce, markov=a.markov,
                         out_path=a.out, diameter_m=a.diameter, axis=a.axis, sv_tol=sv_tol)
    m = res.metrics
    print(f"  coherence mean 0.06-6 Hz: {m['coherence_mean']:.3f}")
    print(f"  max |identified - data| where coherence > 0.8: {m['tf_error_db_max']:.2f} dB "
          f"(fit, same spectral window: {m['fit_error_db_max']:.2f} dB)")
    for w in m.get('warnings', []):
        print(f"  WARNING: {w}", file=sys.stderr)
    print(f"  states: ERA order {m['era_order']}, identified {m['n_states_identified']}, "
          f"reduced {m['n_states_reduced']}, "
          f"design model {res.design_model.nstates} (dt {res.design_model.dt_s} s)")
    modes = ", ".join(f"{fz:.3f} Hz/{z:.3f}" for fz, z in ident.flexible_modes(res.reduced))
    print(f"  flexible modes (freq/zeta): {modes}")
    e = m["eq3_14"]
    if e is None:
        print("  fundamental: no lightly damped mode identified (no eq 3.14 check)")
    else:
        print(f"  fundamental {e['fundamental_hz']:.3f} Hz vs eq 3.14 {e['eq3_14_hz']:.3f} Hz "
              f"for {e['diameter_m']:.0f} m: "
              f"{'stiffer' if e['stiffer_than_average'] else 'softer'} than average")
    if a.out:
        print(f"wrote design model {m['design_model_path']}")
    if a.plots:
        for p in _plots(res, rec, Path(a.plots)):
            print(f"wrote {p}")
    return 0


def _simulate(a) -> int:
    from antenna_pointing.cli import check_output_file, check_output_suffix
    from antenna_pointing.core import ident
    check_output_suffix(a.out, "output", "a recording", (".npz", ".csv"), bare_ok=True)
    if a.seed < 0:         # (numpy's "expected non-negative integer" named no option)
        raise ValueError(f"--seed must be an integer >= 0 (got {a.seed})")
    check_output_file(a.out, "output")
    check_output_file(_recording_path(a.out), "output")
    print(f"simulating {a.duration:.0f} s {'closed' if a.closed_loop else 'open'}-loop "
          f"white-noise test of {a.axis.upper()} at {a.rate} Hz, wind {a.wind_kmh} km/h")
    rec = ident.white_noise_test(a.axis, a.duration, a.rate, a.amplitude,
                                 closed_loop=a.closed_loop, wind_kmh=a.wind_kmh, seed=a.seed,
                                 el_deg=a.el)
    print(f"wrote {rec.save(a.out)} ({len(rec.t)} samples)")
    return 0


def main(argv=None) -> int:
    ap = build_parser()
    try:
        a = ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return _identify(a) if a.ident_command == "identify" else _simulate(a)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:            # audit helper-80, M2: a reason, not a traceback
        from antenna_pointing.core import ident
        print(f"error: out of memory identifying {getattr(a, 'recording', '')!s} (OKID is "
              f"kept within {ident.MAX_OKID_LSQ_BYTES / 2**20:.0f} MiB; the spectra and ERA "
              "need memory in proportion to the recording: use a shorter one)", file=sys.stderr)
        return 2
    except OSError as exc:          # e.g. the output folder removed or full during the run
        from antenna_pointing.cli import exc_reason
        where = f"{exc.filename!r}: " if exc.filename else ""
        print(f"error: {where}{exc_reason(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
