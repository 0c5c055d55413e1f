"""``ewip sim2sim``: every controller of an evaluation config in PyBullet and in MuJoCo, over the same starts."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..evaluation.sim_to_sim import sim_to_sim
from ..statistics.episodes import EvalPlan


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip sim2sim", description="Judge every controller of an evaluation config in "
                                "PyBullet and in MuJoCo (the same URDF) from the same starts: episodes and a table.")
    p.add_argument("--config", default="eval/paper.yaml", help="evaluation YAML (default eval/paper.yaml)")
    p.add_argument("--protocol", choices=("paper", "tracking"), default="paper", help="the rows' protocol label")
    p.add_argument("--starts", type=int, default=8, help="starts per reference (default 8)")
    p.add_argument("--held-out", type=int, default=0, help="held-out references (the tracking protocol's: 12)")
    p.add_argument("--paper", action="store_true", help="with --held-out: the paper trajectory too")
    p.add_argument("--paper-starts", type=int, default=None, help="starts on the paper trajectory (default --starts)")
    p.add_argument("--out", required=True, help="episodes CSV; the table goes beside it (*_table.csv, *_table.md)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    for name in ("starts", "held_out", "paper_starts"):
        v = getattr(args, name)
        if v is not None and not (0 <= v <= 1000 and (v >= 1 or name == "held_out")):
            p.error(f"--{name.replace('_', '-')} must be in [{0 if name == 'held_out' else 1}, 1000], got {v}")
    if not Path(args.config).is_file():
        p.error(f"--config {args.config}: no such file")
    out = Path(args.out)
    if out.exists() and not args.force:
        print(f"ewip sim2sim: {out} exists; pass --force to replace it", file=sys.stderr)
        return 2
    plan = EvalPlan(args.protocol, "shipped", args.starts, args.held_out, paper=args.paper,
                    paper_starts=args.paper_starts)
    print(sim_to_sim(args.config, plan, out))
    print(f"[sim2sim] {out} and {out.with_name(out.stem + '_table.md')}")
    return 0
