"""``ewip study``: run a grid of training runs (variants x seeds) on Ray."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..experiments.study import StudyError, check_address, load_study, print_plan, run_study, select_runs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip study", description="Run a grid of training runs (variants x seeds) "
                                "on Ray, locally or on a cluster; finished runs are skipped, killed ones resumed.")
    p.add_argument("study", help="study YAML, e.g. train/studies/smoke.yaml")
    p.add_argument("--out", required=True, help="study folder: runs go to OUT/<variant>/seed_<s>/")
    p.add_argument("--address", default=None, help="an existing Ray cluster ('auto' or host:port); "
                   "default: start a local Ray")
    p.add_argument("--max-concurrent", type=int, default=None,
                   help="at most N runs at once (local Ray: also its CPU count; default: all CPUs)")
    p.add_argument("--only", action="append", default=None, metavar="VARIANT[:SEEDS]",
                   help="run only these runs, in this order (repeatable), e.g. --only ppo_eh:8 --only ddpg:0-2")
    p.add_argument("--dry-run", action="store_true", help="check the study and print the plan; run nothing")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.max_concurrent is not None and args.max_concurrent < 1:
        p.error("--max-concurrent must be >= 1")
    try:
        study = load_study(args.study, args.out)
        only = select_runs(study, args.only) if args.only else None
        if args.address not in (None, "auto") and not args.dry_run:
            check_address(args.address)   # before the study folder is made
    except StudyError as e:
        print(f"ewip study: {e}", file=sys.stderr)
        return 2
    if args.dry_run:
        print_plan(study, only)
        return 0
    try:
        return run_study(study, Path(args.out).resolve(), address=args.address, max_concurrent=args.max_concurrent,
                         only=only)
    except StudyError as e:   # a Ray address that does not answer
        print(f"ewip study: {e}", file=sys.stderr)
        return 2
