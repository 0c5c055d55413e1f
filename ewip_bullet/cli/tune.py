"""``ewip tune``: hyperparameter search on Ray Tune (Optuna's TPE, ASHA pruning); rerun to resume."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..experiments.study import StudyError, check_address
from ..experiments.space import TuneError
from ..experiments.tune import run_tune
from ..experiments.tune_report import print_plan, write_best, write_report
from ..experiments.tune_spec import load_tune


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip tune", description="Search each variant's hyperparameters on Ray Tune "
                                "with Optuna's TPE sampler and ASHA pruning over env steps; every trial is an "
                                "ordinary training run. Rerun the same command to resume.")
    p.add_argument("tune", help="tune YAML, e.g. train/tunes/paper_tuned.yaml")
    p.add_argument("--out", required=True, help="tune folder: trials.csv, summary.csv, figures, trial runs")
    p.add_argument("--only", action="append", default=None, metavar="VARIANT",
                   help="tune only these variants (repeatable)")
    p.add_argument("--address", default=None, help="an existing Ray cluster; default: start a local Ray")
    p.add_argument("--max-concurrent", type=int, default=1, help="trials at once (default 1)")
    p.add_argument("--history", default=None, metavar="TRIALS_CSV",
                   help="start an empty --out from a committed trials table (e.g. after a move to another machine)")
    p.add_argument("--write-best", default=None, metavar="FOLDER",
                   help="write each variant's best judged trial as a training config FOLDER/<variant>.yaml")
    p.add_argument("--force", action="store_true", help="with --write-best: replace configs written before")
    p.add_argument("--report", action="store_true", help="rewrite summary.csv and the figures from trials.csv; "
                   "train nothing")
    p.add_argument("--dry-run", action="store_true", help="check the tune and its spaces, print the plan")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.max_concurrent < 1:
        p.error("--max-concurrent must be >= 1")
    try:
        tune = load_tune(args.tune, args.out)
        unknown = [v for v in args.only or () if v not in {x.name for x in tune.variants}]
        if unknown:
            raise TuneError(f"--only {unknown[0]!r}: no such variant in {args.tune} "
                            f"(its variants: {', '.join(v.name for v in tune.variants)})")
        if args.history is not None and not Path(args.history).is_file():
            raise TuneError(f"--history {args.history}: no such file")
        if args.address and args.address != "auto" and not (args.dry_run or args.report or args.write_best):
            check_address(args.address)   # before the tune folder is made
        if args.dry_run:
            print_plan(tune)
            return 0
        if args.report or args.write_best:
            if not (tune.out / "trials.csv").is_file():
                raise TuneError(f"{tune.out / 'trials.csv'} not found: run the tune first")
            summary, figures, page = write_report(tune)
            print(f"[tune] {summary}" + "".join(f"\n[tune] {f}" for f in figures))
            for path in write_best(tune, Path(args.write_best), args.force) if args.write_best else ():
                print(f"[tune] best config: {path}")
            print(f"[tune] results: {page}")
            return 0
        return run_tune(tune, only=args.only, address=args.address, max_concurrent=args.max_concurrent,
                        history=Path(args.history) if args.history else None)
    except StudyError as e:   # TuneError too: a bad tune file, space, folder or address
        print(f"ewip tune: {e}", file=sys.stderr)
        return 2
