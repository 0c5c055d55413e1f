"""``ewip claims``: the paper's claims table from the committed results."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..evaluation.claims import (
    MPC_PAPER,
    RL,
    STUDY_NAMES,
    Evidence,
    claims_table,
    evidence_basis,
    first_success_from_summary,
    read_csv,
    write_claims,
)
from ..limits import MAX_BOOTSTRAP_REPS
from ..statistics import read_episodes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip claims", description="The paper's claims table from committed results.")
    p.add_argument("--episodes", default="docs/data/shipped_episodes.csv")
    p.add_argument("--rl-episodes", nargs="+", default=None,
                   help="take the RL variants' episodes from these tables instead (e.g. a multi-seed study's; its "
                        "variants ddpg, ddpg_eh, ppo, ppo_eh are read as DDPG, DDPG-EH, PPO, PPO-EH)")
    p.add_argument("--rl-config", default="tuned", choices=("tuned", "paper"),
                   help="with --rl-episodes: the hyperparameter configuration whose rows are read (default tuned)")
    p.add_argument("--similarity", default="docs/data/torque_map_similarity.csv")
    p.add_argument("--first-success", default="docs/data/first_success.csv",
                   help="the training cost per variant: a first_success.csv, or an 'ewip study' summary.csv "
                        "(its first_success_steps per run, summarised over seeds)")
    p.add_argument("--out", default="docs/data/claims.md")
    p.add_argument("--reps", type=int, default=2000)
    p.add_argument("--force", action="store_true", help="replace existing outputs (the default is the committed table)")
    args = p.parse_args(argv)
    if args.reps < 100:
        p.error(f"--reps must be >= 100 (bootstrap replications), got {args.reps}")
    if args.reps > MAX_BOOTSTRAP_REPS:
        p.error(f"--reps {args.reps} is over the limit of {MAX_BOOTSTRAP_REPS} bootstrap replications")
    try:
        episodes = read_episodes([args.episodes])
        if args.rl_episodes is not None:
            rl = [{**r, "variant": STUDY_NAMES.get(r["variant"], r["variant"])} for r in read_episodes(args.rl_episodes)
                  if r["config"] == args.rl_config and r["evaluation"] == "paper_trajectory"]
            episodes = [r for r in episodes if r["variant"] not in RL] + [r for r in rl if r["variant"] in RL]
        first = read_csv(Path(args.first_success))
        if first and "first_success_steps" in first[0]:
            first = first_success_from_summary(first, suffix="" if args.rl_config == "tuned" else "_paper")
        ev = Evidence(episodes, read_csv(Path(args.similarity)), first, reps=args.reps)
        rows = claims_table(ev)
    except (FileNotFoundError, ValueError, KeyError) as err:
        print(f"ewip claims: {err}", file=sys.stderr)
        return 2
    existing = [str(q) for q in (Path(args.out).with_suffix(".csv"), Path(args.out).with_suffix(".md")) if q.exists()]
    if existing and not args.force:
        print(f"ewip claims: would replace {', '.join(existing)}; pass --force to regenerate them", file=sys.stderr)
        return 2
    print(write_claims(rows, Path(args.out), evidence_basis(ev, (*RL, MPC_PAPER))))
    return 0
