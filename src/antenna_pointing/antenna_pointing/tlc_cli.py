"""`antenna-pointing tlc ...`: track-level compensation tools (Ch. 13).

    tlc build RECORDING [-o TABLE] [--cutoff CYCLES_PER_DEG] [--step DEG]
        Build a TLC table from an inclinometer slew recording and write it (default:
        RECORDING without extension + '.tlc.csv'). Prints the estimated azimuth-axis tilt.
    tlc simulate-slew OUT [--seed N] [--noise MDEG] [--rate-hz HZ] [--force]
        Write a simulated 0.05 deg/s slew recording of the model track (core.track). An OUT
        that holds a recording already is refused unless --force (as `record` does); the file
        is replaced atomically (the old one stays whole until the new one is complete).

Recording format (core.tlc): CSV with '#' comment lines and the header
t_s,az_deg,x1_mdeg,x2_mdeg,x3_mdeg,x4_mdeg,y1_mdeg,y2_mdeg,y3_mdeg,y4_mdeg -- one row per
antenna_interfaces/Inclinometers message, as the tlc_lookup node records it (parameter
record_file) -- or .npz with arrays az_deg (n,), x_mdeg (n, 4), y_mdeg (n, 4) [, t_s].
Table format: CSV az_deg,x_mdeg,y_mdeg,z_mdeg (mdeg, az 0..360) with '#' header comments.

`main(argv)` returns the exit code: 0 ok, 2 bad input (reason on stderr). The lead hooks it into
cli.py as the `tlc` subcommand (`return tlc_cli.main(argv_after_tlc)`).
"""
from __future__ import annotations

import argparse
import os
import sys

from antenna_pointing.core import tlc as _tlc
from antenna_pointing.core.track import TrackConfig, TrackModel


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    ap = ap or argparse.ArgumentParser(prog='antenna-pointing tlc',
                                       description='Track-level compensation tables (Ch. 13).')
    sub = ap.add_subparsers(dest='tlc_command', required=True)
    b = sub.add_parser('build', help='build a TLC table from an inclinometer slew recording')
    b.add_argument('recording', help='CSV or .npz recording (format: see module doc)')
    b.add_argument('-o', '--output', help='table file (default RECORDING.tlc.csv)')
    b.add_argument('--cutoff', type=float, default=_tlc.DEFAULT_CUTOFF_CYCLES_PER_DEG,
                   help='zero-phase smoothing cut-off, cycles per deg, from 3 cycles per '
                        'revolution (0.00833) to below the grid Nyquist (default %(default)s)')
    b.add_argument('--step', type=float, default=0.25, help='table azimuth step, deg')
    s = sub.add_parser('simulate-slew', help='write a simulated slew recording')
    s.add_argument('output', help='CSV or .npz file')
    s.add_argument('--seed', type=int, default=0)
    s.add_argument('--noise', type=float, default=4.0, help='inclinometer noise, mdeg 1 sigma')
    s.add_argument('--rate-hz', type=float, default=10.0, help='inclinometer sample rate')
    s.add_argument('--force', action='store_true',
                   help='overwrite an OUT that holds a recording already (refused without it)')
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from antenna_pointing.cli import check_output_file, check_positive
    try:
        if args.tlc_command == 'build':
            # the table is always smoothed (Fig. 13.5): a cut-off <= 0 would silently turn the
            # filter off while the table header still claimed a Butterworth cut-off
            check_positive('--cutoff', args.cutoff)
            check_positive('--step', args.step)
            # (1e-7 asked for 3.6e9 rows: out of memory; below the 0.05-deg processing grid a
            # step adds no information, and at 0.001 the table, 14 MB, was over the 8 MiB a
            # table may have: audit helper-87)
            if args.step < _tlc.GRID_STEP_DEG:
                raise ValueError(f'--step must be >= {_tlc.GRID_STEP_DEG:g} deg, the processing '
                                 f'grid (got {args.step:g})')
            out = args.output or os.path.splitext(args.recording)[0] + '.tlc.csv'
            check_output_file(out, '--output' if args.output else 'table',
                              inputs=[args.recording])
            rec = _tlc.read_recording(args.recording)
            built = _tlc.build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'],
                                     cutoff_cycles_per_deg=args.cutoff,
                                     table_step_deg=args.step,
                                     source=os.path.basename(args.recording))
            # (copied in place, not renamed over: a bind mount, a read-only directory, hard
            # links; said, review helper-146, F1)
            in_place = built.table.to_file(out)
            if in_place:
                print(f'WARNING: {in_place}', file=sys.stderr)
            print(f'wrote {out}: {len(built.table.az_deg)} rows; azimuth axis tilt '
                  f'a = {built.tilt.amplitude_mdeg:.3f} mdeg, phi = {built.tilt.phase_deg:.2f} deg'
                  f'; revolution means removed X {built.removed_mean_mdeg[0]:.3f}, Y '
                  f'{built.removed_mean_mdeg[1]:.3f}, Z {built.removed_mean_mdeg[2]:.3f} mdeg; '
                  'predicted noise X '
                  + ('at least ' if built.samples_per_value_min < _tlc.MIN_SAMPLES_PER_VALUE
                     else '')
                  + f'{built.sigma_mdeg[0]:.3g}, Y {built.sigma_mdeg[1]:.3g} mdeg')
            for w in built.warnings:
                print(f'WARNING: {w}', file=sys.stderr)
            return 0
        if args.tlc_command == 'simulate-slew':
            check_output_file(args.output, 'output')
            if not 0 < args.rate_hz <= 1000.0:    # (1e9 Hz: out of memory)
                raise ValueError(f'--rate-hz must be in (0, 1000] (got {args.rate_hz:g})')
            # (at most 120 bytes a CSV row, 99 at the default noise, 105 at 40 mdeg: a
            # recording `build` reads, at most 32 MiB; 50 Hz wrote 36 MB that `build` refused:
            # audit helper-87, review helper-88)
            rows = 360.0 / 0.05 * args.rate_hz
            if not args.output.endswith('.npz') and rows * 120 > _tlc.MAX_RECORDING_FILE_BYTES:
                top = _tlc.MAX_RECORDING_FILE_BYTES / 120 / (360.0 / 0.05)
                raise ValueError(f'--rate-hz {args.rate_hz:g}: the 2-h slew would be a CSV of '
                                 f'up to {rows * 120 / 2**20:.0f} MiB, more than `build` reads '
                                 f'({_tlc.MAX_RECORDING_FILE_BYTES / 2**20:.0f} MiB); at most '
                                 f'{top:.0f} Hz, or write .npz')
            # a real 2-h station slew was replaced by a simulated one, exit 0, where `record`
            # and tlc_lookup's record_file refuse to erase a recording (audit helper-161, L4)
            held = _tlc._data_bytes(args.output)
            if held and not args.force:
                raise ValueError(f'cannot write output {args.output!r}: it exists and holds '
                                 f'{held} bytes (a recording would be erased); pass --force '
                                 'to overwrite it')
            model = TrackModel(TrackConfig(track_seed=args.seed, inclinometer_noise_mdeg=args.noise,
                                           noise_seed=args.seed))
            rec = model.simulate_slew(sample_rate_hz=args.rate_hz)
            _tlc.write_recording(args.output, rec)
            print(f'wrote {args.output}: {len(rec["az_deg"])} samples')
            return 0
    except (ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    return 2  # pragma: no cover


if __name__ == '__main__':
    raise SystemExit(main())
