"""`antenna-pointing tune lqg ...`: fine tuning of the LQG weights (Ch. 8.4.3, eq 8.27).

    tune lqg [--axis az|el] [--maxiter N] [--out FILE.yaml] [--constrain TERM>=VALUE ...]
             [--weight TERM=VALUE ...] [--q-i Q] [--q-p Q] [--q-f Q ...]

Minimizes the index of eq 8.27 (:func:`antenna_pointing.core.tuning.fine_tune`, Nelder-Mead on
the log of the weights) on the 34-m design model of the axis
(:func:`antenna_pointing.core.model_prep.design_model_34m`), printing one progress line per
improving evaluation, and writes the ROS parameters of ``/position_controller``
(:func:`antenna_pointing.core.tuning.write_lqg_params_yaml`).  Terms (core.tuning.TERMS):
e_r, e_dmax, e_w, e_o, t_s, f_o, m_h, m_dmax.  ``--constrain t_s<=5 --constrain f_o>=0.8``;
``--weight e_w=1 --weight t_s=0.5`` (default: e_w=1, t_s=1, e_o=0.05).

Weights (--q-i, --q-p, --q-f, --v-u, --weight) must be finite and >= 0, --q-f at most one entry
per flexible mode of the design model; --out is checked (folder exists, not a directory) before
the tuning runs.  `main(argv)` returns the exit code: 0 ok, 2 bad input (reason on stderr), 1 no
stabilizing design found (nothing written). The lead hooks it into
cli.py as the `tune` subcommand (`return tune_cli.main(argv_after_tune)`).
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
                   help="constraint, e.g. t_s<=5 or f_o>=0.8 (repeatable)")
    q.add_argument("--weight", action="append", default=[], metavar="TERM=VALUE",
                   help="index weight of a term (repeatable; default e_w=1, t_s=1, e_o=0.05)")
    q.add_argument("--q-i", type=float, default=3.0, help="initial q_i (Fig. 8.17b: 3)")
    q.add_argument("--q-p", type=float, default=10.0, help="initial q_p (Fig. 8.17b: 10)")
    q.add_argument("--q-f", type=float, nargs="*", default=[5.0], help="initial q_f per mode")
    q.add_argument("--v-u", type=float, default=0.0,
                   help="estimator velocity-input noise v_u, held fixed (eq 8.1; 0 = V = Q)")
    return ap


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a number") from None


def check_lqg_weights(args, n_modes: int | None = None) -> None:
    """The LQG weight options (--q-i, --q-p, --q-f, --v-u): finite and >= 0, and no more
    --q-f entries than the design model has flexible modes (``n_modes``); ValueError."""
    for opt, v in (("--q-i", args.q_i), ("--q-p", args.q_p), ("--v-u", args.v_u)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{opt} must be finite and >= 0 (got {v})")
    if not args.q_f:
        raise ValueError("--q-f needs at least one value (0 for no weight on the flexible "
                         "modes): an empty list is no parameter position_controller can load")
    for i, v in enumerate(args.q_f):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"--q-f must be finite and >= 0 (entry {i + 1} is {v})")
    if n_modes is not None and len(args.q_f) > n_modes:
        raise ValueError(f"--q-f has {len(args.q_f)} entries but the {args.axis.upper()} design "
                         f"model has {n_modes} flexible mode(s): give at most {n_modes} "
                         "(missing entries are 0)")


def parse_constraints(items, terms) -> dict:
    out = {}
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
        out[name] = (op, val)
    return out


def parse_weights(items, terms) -> dict:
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
        out[m.group(1)] = val
    return out


def _fmt_terms(t: dict) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in t.items())


def main(argv=None, out=None) -> int:
    out = out or sys.stdout
    args = build_parser().parse_args(argv)
    from antenna_pointing.cli import check_output_file, exc_reason
    from antenna_pointing.core import tuning
    from antenna_pointing.core.model_prep import design_model_34m
    try:
        cons = parse_constraints(args.constrain, tuning.TERMS)
        iw = parse_weights(args.weight, tuning.TERMS)
        if args.maxiter < 1:
            raise ValueError(f"--maxiter must be >= 1 (got {args.maxiter})")
        check_lqg_weights(args)
        if args.out:
            check_output_file(args.out, "--out")       # before the tuning, not after
        model = design_model_34m(args.axis)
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
                               progress=progress, v_u=args.v_u)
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
    # the best design found is not one that was asked for: a violated constraint or a step
    # response that never settles is reported, and nothing is written
    t = res["terms"]
    unmet = [f"{k} {op} {val:g} (best {t.get(k, math.nan):.4g})" for k, (op, val) in cons.items()
             if not (t.get(k, math.nan) >= val if op == ">=" else t.get(k, math.nan) <= val)]
    unmet += [f"{k} is {v}" for k, v in t.items() if not math.isfinite(v) and k not in cons]
    if unmet:
        print("error: the best design misses: " + "; ".join(unmet)
              + (f"; {args.out} not written" if args.out else "")
              + " (relax the constraints, or try other initial weights or a larger --maxiter)",
              file=sys.stderr)
        return 1
    if args.out:
        try:
            path = tuning.write_lqg_params_yaml(args.out, w, v_u=args.v_u, axis=args.axis)
        except OSError as exc:
            print(f"error: cannot write --out {args.out!r}: {exc_reason(exc)}", file=sys.stderr)
            return 2
        print(f"wrote {path}", file=out)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
