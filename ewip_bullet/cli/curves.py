"""``ewip curves``: learning curves over seeds (IQM, 95 % CIs against env steps) from a study's training evaluations."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..limits import MAX_BOOTSTRAP_REPS
from ..statistics.curves import (
    CURVE_STAT_FIELDS,
    SUMMARY_FIELDS,
    collect_evaluations,
    curve_summary,
    default_metrics,
    learning_curves,
    plot_learning_curves,
    read_evaluations,
)
from ..statistics.tables import write_table


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip curves", description=(
        "Learning curves over seeds: each variant's training evaluation (the paper trajectory, every eval_freq "
        "env steps) as the IQM over seeds with its 95 %% stratified-bootstrap CI per env step, a summary per pair "
        "(last evaluation, curve mean, P(better), steps with disjoint CIs) and a figure. With --collect, first "
        "read a study's runs into the evaluation table given."))
    p.add_argument("table", help="the evaluation table (one row per run x evaluation), read or (--collect) written")
    p.add_argument("--collect", metavar="STUDY_DIR", default=None,
                   help="read this 'ewip study' folder's finished runs' evaluations.csv into TABLE first")
    p.add_argument("--pair", action="append", required=True, metavar="BASE:VARIANT",
                   help="two variants drawn in one row of panels and compared (repeatable), e.g. ppo_eh_sb3:ppo_eh_jax")
    p.add_argument("--metrics", nargs="+", default=None,
                   help="evaluation columns to draw (default: return, the task's RMS tracking error, success)")
    p.add_argument("--out", required=True, help="the curves CSV (variant, metric, env steps, IQM, CI)")
    p.add_argument("--summary", default=None, help="also write the per-pair summary CSV here")
    p.add_argument("--figure", required=True, help="the figure (PNG)")
    p.add_argument("--window", type=int, default=1,
                   help="draw (and write in --out) each seed's trailing mean over its last N evaluations (default 1: "
                        "the evaluations as they are); the --summary is of the raw evaluations")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    args = p.parse_args(argv)
    if not 100 <= args.reps <= MAX_BOOTSTRAP_REPS:
        p.error(f"--reps must be in [100, {MAX_BOOTSTRAP_REPS}]")
    pairs = []
    for item in args.pair:
        base, sep, variant = item.partition(":")
        if not sep or not base or not variant or base == variant:
            p.error(f"--pair takes BASE:VARIANT (two different variants), got {item!r}")
        pairs.append((base, variant))
    outputs = [args.out, args.figure] + ([args.summary] if args.summary else []) + ([args.table] if args.collect else [])
    existing = [o for o in outputs if Path(o).exists()]
    if existing and not args.force:
        print(f"ewip curves: would replace {', '.join(existing)}; pass --force to regenerate them", file=sys.stderr)
        return 2
    try:
        if args.collect:
            rows = collect_evaluations(args.collect)
            write_table(rows, Path(args.table), list(rows[0]))
            print(f"[curves] {len(rows)} evaluations of {len({(r['variant'], r['seed']) for r in rows})} runs -> {args.table}")
        rows = read_evaluations(args.table)
        if args.metrics is None:
            args.metrics = default_metrics(rows)
        wanted = {v for pair in pairs for v in pair}
        curves = learning_curves([r for r in rows if r["variant"] in wanted], args.metrics, reps=args.reps,
                                 window=args.window)
        summary = curve_summary(rows, pairs, args.metrics, reps=args.reps)
    except (FileNotFoundError, ValueError) as err:
        print(f"ewip curves: {err}", file=sys.stderr)
        return 2
    write_table(curves, Path(args.out), CURVE_STAT_FIELDS)
    if args.summary:
        write_table(summary, Path(args.summary), SUMMARY_FIELDS)
    plot_learning_curves(curves, Path(args.figure), pairs, args.metrics)
    for r in summary:
        p_text = "" if r["p_better"] == "" else (f"  P(better than {r['base']}) = {r['p_better']:.2f} "
                                                 f"[{r['p_ci_low']:.2f}, {r['p_ci_high']:.2f}]")
        print(f"{r['variant']:16s} {r['metric']:15s} {r['statistic']:10s} n={r['n_seeds']} IQM {r['iqm']:.4g} "
              f"[{r['ci_low']:.4g}, {r['ci_high']:.4g}]{p_text}"
              + (f"  CIs apart at {r['points_apart']}/{r['points']} steps" if r["variant"] != r["base"] else ""))
    print(f"[curves] {args.out}, {args.figure}" + (f", {args.summary}" if args.summary else ""))
    return 0
