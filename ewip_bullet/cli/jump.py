"""``ewip jump``: the step-climbing task (EWIP-Jump-v0).

    ewip jump tune --out docs/data/jump_tuning.csv          # grid search of the scripted jump's timing
    ewip jump evaluate --out docs/data/jump_episodes.csv    # the baseline (and policies) over heights x seeds
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from ..controllers import LQRController, load_policy
from ..controllers.jump import JumpController
from ..evaluation.jump import evaluate_jump, tune_jump


def _write(rows: list[dict], path: Path, force: bool) -> int:
    if path.exists() and not force:
        print(f"ewip jump: {path} exists; pass --force to replace it", file=sys.stderr)
        return 2
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    print(f"[jump] {len(rows)} rows -> {path}")
    return 0


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"a comma list of numbers, got {text!r}") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip jump", description="The step-climbing task (EWIP-Jump-v0).")
    sub = p.add_subparsers(dest="command", required=True)
    tune = sub.add_parser("tune", help="grid search of the scripted jump's timing (JumpController)")
    tune.add_argument("--trigger-distance", type=_floats, default=[0.0, 0.05, 0.1, 0.15])
    tune.add_argument("--trigger-lead", type=_floats, default=[0.0, 0.15, 0.3])
    tune.add_argument("--push-time", type=_floats, default=[0.1, 0.14, 0.2])
    tune.add_argument("--seeds", type=int, default=2, help="starts per step height")
    eva = sub.add_parser("evaluate", help="the scripted jump, the LQR and policies over step heights x seeds")
    eva.add_argument("--seeds", type=int, default=8, help="starts per step height (env.reset(seed=s))")
    eva.add_argument("--policy", action="append", default=[], metavar="NAME=FOLDER",
                     help="also a policy trained on EWIP-Jump-v0 (repeatable)")
    eva.add_argument("--no-baselines", action="store_true",
                     help="only the --policy folders (not the scripted jump and the LQR)")
    for q in (tune, eva):
        q.add_argument("--heights", type=_floats, default=[0.02, 0.03, 0.04, 0.05], help="step heights [m]")
        q.add_argument("--out", required=True, help="CSV to write")
        q.add_argument("--force", action="store_true", help="replace --out")
    args = p.parse_args(argv)
    if args.seeds < 1 or not all(0 < h <= 0.2 for h in args.heights):
        p.error("--seeds must be >= 1 and every height in (0, 0.2] m")
    out = Path(args.out)
    if out.exists() and not args.force:
        print(f"ewip jump: {out} exists; pass --force to replace it", file=sys.stderr)
        return 2

    if args.command == "tune":
        grid = {"trigger_distance": args.trigger_distance, "trigger_lead": args.trigger_lead,
                "push_time": args.push_time}
        rows = tune_jump(grid, args.heights, range(args.seeds))
        best = rows[0]
        print(f"[jump] best: {', '.join(f'{k}={best[k]:g}' for k in grid)}: success {best['success_rate']:.2f}")
        return _write(rows, out, args.force)
    seeds = range(args.seeds)
    if args.no_baselines and not args.policy:
        p.error("--no-baselines needs at least one --policy")
    rows = []
    if not args.no_baselines:
        rows += evaluate_jump(lambda t: JumpController(edge_x=t.edge_x), args.heights, seeds, name="lqr+jump")
        rows += evaluate_jump(lambda t: LQRController(), args.heights, seeds, name="lqr")
    for item in args.policy:
        name, sep, folder = item.partition("=")
        if not sep:
            p.error(f"--policy takes NAME=FOLDER, got {item!r}")
        rows += evaluate_jump(lambda t, f=folder: load_policy(f, terrain=t), args.heights, seeds, name=name)
    return _write(rows, out, args.force)
