"""`antenna-pointing tune lqg ...`: fine tuning of the LQG weights (Ch. 8.4.3, eq 8.27).

    tune lqg [--axis az|el] [--maxiter N] [--out FILE.yaml] [--constrain TERM>=VALUE ...]
             [--weight TERM=VALUE ...] [--q-i Q] [--q-p Q] [--q-f Q ...] [--v-u V]
             [--wind-scale-deg-s S]

Minimizes the index of eq 8.27 (:func:`antenna_pointing.core.tuning.fine_tune`, Nelder-Mead on
the log of the weights) on the design model ``dsn34m`` of the axis at 50 Hz, 45 deg EL (the
34-m velocity loop, :func:`antenna_pointing.core.model_prep.design_model_builtin`, what
position_controller builds with ``design_model: dsn34m``, ``servo_rate_hz: 50``), printing one
progress line per improving evaluation, and writes the ROS parameters of
``/position_controller`` (:func:`antenna_pointing.core.tuning.write_lqg_params_yaml`),
``design_model`` and ``servo_rate_hz`` included.  Terms (core.tuning.TERMS):
e_r, e_dmax, e_w, e_o, t_s, f_o, m_h, m_dmax.  ``--constrain t_s<=5 --constrain f_o>=0.8``
(a term may have a lower and an upper bound; one of each); ``--weight e_w=1 --weight t_s=0.5``
(default: e_w=1, t_s=1, e_o=0.05; each term once).

``e_w`` is a surrogate of the book's item 3 (rms error in 24 km/h gusts, mdeg): the rms servo
error (mdeg) for a Davenport-shaped gust of ``--wind-scale-deg-s`` rms (default 1e-3 deg/s) at
the velocity input, an arbitrary scale, so a book figure (e.g. ``e_w<=0.9``) is not comparable.

Weights (--q-i, --q-p, --q-f) must be finite and in [0, 1e9], --v-u in [0, 1e12] (the ranges of
position_controller's parameters; the tuning keeps the weights there too); a start weight of 0
is held at 0 and not tuned (--q-i 0: no integral action; --q-f 0: no weight on that mode);
--q-f at most one entry per flexible mode of the design model; --out is checked (folder exists,
not a directory) before the tuning runs, and replaced atomically (a failed write leaves the old
file whole: audit helper-161, M3).  `main(argv)` returns the exit code: 0 ok, 2 bad input
(reason on stderr), 1 no stabilizing design found or the best misses a constraint or has a
non-finite term (nothing written).  cli.py runs it as the `tune` subcommand.
"""
from __future__ import annotations

import argparse
import math
import re
import sys

DEFAULT_INDEX_WEIGHTS = {"e_w": 1.0, "t_s": 1.0, "e_o": 0.05}
_CONSTRAINT = re.compile(r"^\s*([a-z_]+)\s*(<=|>=)\s*([-+0-9.eE]+)\s*$")
_WEIGHT = re.compile(r"^\s*([a-z_]+)\s*=\s*([-+0-9.eE]+)\s*$")


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    ap = ap or argparse.ArgumentParser(prog="antenna-pointing tune",
                                       description="Controller tuning (Ch. 8.4.3).")
    sub = ap.add_subparsers(dest="tune_command", required=True)
    q = sub.add_parser("lqg", help="fine-tune the LQG weights (eq 8.27)")
    q.add_argument("--axis", choices=("az", "el"), default="az")
    q.add_argument("--maxiter", type=int, default=60, help="max index evaluations")
    q.add_argument("--out", help="write the /position_controller params YAML here")
    q.add_argument("--constrain", action="append", default=[], metavar="TERM>=VALUE",
                   help="constraint, e.g. t_s<=5 or f_o>=0.8 (repeatable; per term at most "
                        "one <= and one >=)")
    q.add_argument("--weight", action="append", default=[], metavar="TERM=VALUE",
                   help="index weight of a term (repeatable, each term once; default e_w=1, "
                        "t_s=1, e_o=0.05). e_w is a SURROGATE, arbitrary scale: the rms error "
                        "(mdeg) for a Davenport-shaped velocity-input gust of "
                        "--wind-scale-deg-s rms, not the book's mdeg in 24 km/h gusts")
    q.add_argument("--q-i", type=float, default=3.0,
                   help="initial q_i (Fig. 8.17b: 3), in [0, 1e9]; 0 = held at 0, no integral")
    q.add_argument("--q-p", type=float, default=10.0,
                   help="initial q_p (Fig. 8.17b: 10), in [0, 1e9]; 0 = held at 0")
    q.add_argument("--q-f", type=float, nargs="*", default=[5.0],
                   help="initial q_f per mode, each in [0, 1e9]; 0 = held at 0 (not tuned)")
    q.add_argument("--v-u", type=float, default=0.0,
                   help="estimator velocity-input noise v_u, held fixed (eq 8.1; 0 = V = Q), "
                        "in [0, 1e12]; shared by the axes: an --axis el file does not write it")
    q.add_argument("--wind-scale-deg-s", type=float, default=1e-3,
                   help="rms (deg/s) of the surrogate velocity-input gust of e_w (arbitrary "
                        "scale, default 1e-3)")
    return ap


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a number") from None


def check_lqg_weights(args, n_modes: int | None = None) -> None:
    """The LQG weight options (--q-i, --q-p, --q-f, --v-u): finite and inside the ranges of
    position_controller's parameters (:func:`antenna_pointing.core.tuning.param_reason`:
    [0, 1e9], v_u [0, 1e12]; audit helper-76, H1: --v-u 1e13 was written, a file the node
    refuses), and no more --q-f entries than the design model has flexible modes
    (``n_modes``); ValueError, naming the option."""
    from antenna_pointing.core.tuning import param_reason
    for opt, v, key in (("--q-i", args.q_i, "lqg_q_i"), ("--q-p", args.q_p, "lqg_q_p"),
                        ("--q-f", args.q_f, "lqg_q_f"), ("--v-u", args.v_u, "lqg_v_u")):
        reason = param_reason(key, v)
        if reason:
            raise ValueError(f"{opt}: {reason}")
    if n_modes is not None and len(args.q_f) > n_modes:
        raise ValueError(f"--q-f has {len(args.q_f)} entries but the {args.axis.upper()} design "
                         f"model has {n_modes} flexible mode(s): give at most {n_modes} "
                         "(missing entries are 0)")
    ws = args.wind_scale_deg_s
    if not (math.isfinite(ws) and ws > 0):
        raise ValueError(f"--wind-scale-deg-s must be finite and > 0 (got {ws})")


def parse_constraints(items, terms) -> dict:
    """``TERM<=VALUE`` / ``TERM>=VALUE`` items as ``{term: [(op, value), ...]}``: a term may
    have one bound of each kind (audit helper-76, M3: a dict of one (op, value) per term kept
    the last of ``t_s<=5 t_s>=1``, the upper bound dropped silently); the same bound twice is
    refused (ValueError)."""
    out: dict = {}
    for s in items:
        m = _CONSTRAINT.match(s)
        if not m:
            raise ValueError(f"bad constraint {s!r} (use TERM>=VALUE or TERM<=VALUE)")
        name, op = m.group(1), m.group(2)
        if name not in terms:
            raise ValueError(f"unknown term {name!r} in {s!r} (valid: {', '.join(terms)})")
        val = _number(m.group(3), f"--constrain {s!r}")
        if not math.isfinite(val):
            raise ValueError(f"--constrain {s!r}: the value must be finite (got {val})")
        for op2, val2 in out.get(name, []):
            if op2 == op:
                raise ValueError(f"--constrain {s!r}: {name} {op} is given twice ({val2:g} and "
                                 f"{val:g}); give one")
        out.setdefault(name, []).append((op, val))
    return out


def parse_weights(items, terms) -> dict:
    """``TERM=VALUE`` items as ``{term: weight}`` (default :data:`DEFAULT_INDEX_WEIGHTS`); a term
    given twice is refused (audit helper-76, M3: the last one was kept silently)."""
    if not items:
        return dict(DEFAULT_INDEX_WEIGHTS)
    out = {}
    for s in items:
        m = _WEIGHT.match(s)
        if not m:
            raise ValueError(f"bad weight {s!r} (use TERM=VALUE)")
        if m.group(1) not in terms:
            raise ValueError(f"unknown term {m.group(1)!r} (valid: {', '.join(terms)})")
        val = _number(m.group(2), f"--weight {s!r}")
        if not (math.isfinite(val) and val >= 0):
            raise ValueError(f"--weight {s!r}: the weight must be finite and >= 0 (got {val})")
        if m.group(1) in out:
            raise ValueError(f"--weight {s!r}: {m.group(1)} is given twice "
                             f"({out[m.group(1)]:g} and {val:g}); give one")
        out[m.group(1)] = val
    return out


def _fmt_terms(t: dict) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in t.items())


#: the design model the CLI tunes on (a name of position_controller's ``design_model``)
TUNE_DESIGN_MODEL = "dsn34m"


def main(argv=None, out=None) -> int:
    out = out or sys.stdout
    args = build_parser().parse_args(argv)
    from antenna_pointing.cli import check_output_file, check_output_suffix, exc_reason
    from antenna_pointing.core import tuning
    from antenna_pointing.core.model_prep import SERVO_DT_S, design_model_builtin
    try:
        cons = parse_constraints(args.constrain, tuning.TERMS)
        iw = parse_weights(args.weight, tuning.TERMS)
        reason = tuning.index_spec_reason(iw, cons)
        if reason:
            raise ValueError(f"--constrain / --weight: {reason}")
        if args.maxiter < 1:
            raise ValueError(f"--maxiter must be >= 1 (got {args.maxiter})")
        check_lqg_weights(args)
        if args.out:
            # a parameter YAML: another suffix was overwritten without a word (a 7-MB
            # inclinometer recording given by mistake: audit helper-197, 10)
            check_output_file(args.out, "--out")       # before the tuning, not after
            check_output_suffix(args.out, "--out", "the parameter file", (".yaml", ".yml"))
        model = design_model_builtin(TUNE_DESIGN_MODEL, args.axis, SERVO_DT_S)
        check_lqg_weights(args, len(model.mode_sizes or ()))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    q0 = dict(q_i=args.q_i, q_p=args.q_p, q_f=tuple(args.q_f))

    def progress(i, w, val, terms):
        qf = ", ".join(f"{q:.4g}" for q in w["q_f"])
        print(f"[{i:3d}] index {val:.6g}  q_i {w['q_i']:.4g} q_p {w['q_p']:.4g} q_f [{qf}]  "
              f"{_fmt_terms(terms)}", file=out, flush=True)

    try:
        res = tuning.fine_tune(model, q0, iw, cons or None, maxiter=args.maxiter,
                               progress=progress, v_u=args.v_u,
                               wind_scale_deg_s=args.wind_scale_deg_s)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    w = res["weights"]
    print(f"best after {res['evaluations']} evaluations: index {res['index']:.6g}, "
          f"q_i {w['q_i']:.6g}, q_p {w['q_p']:.6g}, q_f {list(w['q_f'])}", file=out)
    if not math.isfinite(res["index"]):
        print(f"error: no stabilizing LQG design in {res['evaluations']} evaluation(s) from "
              "these initial weights" + (f"; {args.out} not written" if args.out else "")
              + " (try other --q-i/--q-p/--q-f or a larger --maxiter)", file=sys.stderr)
        return 1
    # the best design found is not one that was asked for: a violated constraint (every bound
    # of a term), or any term that is not finite, weighted, constrained or neither (a step
    # response that never settles, t_s inf; a bandwidth above Nyquist, f_o inf), is reported,
    # and nothing is written
    t = res["terms"]
    unmet = tuning.constraints_unmet(t, cons)
    unmet += [f"{k} is {v}" for k, v in t.items() if not math.isfinite(v) and k not in cons]
    if unmet:
        print("error: the best design misses: " + "; ".join(unmet)
              + (f"; {args.out} not written" if args.out else "")
              + " (relax the constraints, or try other initial weights or a larger --maxiter)",
              file=sys.stderr)
        return 1
    if args.out:
        note = (f"tuned by `tune lqg --axis {args.axis}` on design_model {TUNE_DESIGN_MODEL} "
                f"({args.axis.upper()}, 45 deg EL, {model.nstates} states) at "
                f"{1.0 / SERVO_DT_S:g} Hz: index {res['index']:.6g}; {_fmt_terms(t)}")
        try:
            path = tuning.write_lqg_params_yaml(
                args.out, w, v_u=args.v_u, axis=args.axis, design_model=TUNE_DESIGN_MODEL,
                servo_rate_hz=1.0 / SERVO_DT_S, comments=[note])
        except OSError as exc:
            print(f"error: cannot write --out {args.out!r}: {exc_reason(exc)}", file=sys.stderr)
            return 2
        except ValueError as exc:       # (a value outside the node's ranges: not written)
            print(f"error: --out {args.out!r} not written: {exc}", file=sys.stderr)
            return 1
        print(f"wrote {path}", file=out)
        if args.axis == "el":
            print(f"note: lqg_r, lqg_w, lqg_v_u ({args.v_u:g}) are shared by the axes and not "
                  "written to an EL file: the AZ file (or the node's defaults) must hold the "
                  "values this run was tuned with", file=out)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
