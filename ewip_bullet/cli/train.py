"""``ewip train``: train an RL agent from a YAML config, or export a run's model.

    ewip train CONFIG --seed 0 --out runs/NAME [--n-envs N] [--total-timesteps N] [--resume] [--init-from DIR]
               [--max-minutes M] [--[no-]stop-on-success] [--progress-bar | --no-progress-bar]
    ewip train export RUN_DIR policies/VARIANT [--which best_success|first_success|best_model|final_model]
    ewip train report --runs RUN ... [--policies policies]    # the tables of docs/training.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "export":
        return export_main(argv[1:])
    if argv and argv[0] == "report":
        return report_main(argv[1:])
    p = argparse.ArgumentParser(
        prog="ewip train", usage="ewip train CONFIG --out RUN [options]\n       ewip train export RUN DEST [--which ...]",
        description="Train an RL agent (DDPG/PPO) from a YAML config, or export a trained run as a policy folder.",
        epilog="subcommands:\n  export RUN DEST   write a run's model as a data-only policy folder "
               "(see 'ewip train export --help')\n  report            the tables of docs/training.md",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="YAML config, e.g. train/configs/ddpg_eh.yaml")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run folder (e.g. runs/ddpg_eh_s0)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (overrides the config)")
    p.add_argument("--total-timesteps", type=int, default=None, help="env steps (overrides n_timesteps)")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    p.add_argument("--init-from", default=None, metavar="RUN_OR_POLICY",
                   help="start the actor (and observation statistics) from a policy folder or a run folder, "
                        "e.g. to fine-tune in PyBullet a policy trained on the analytic backend")
    p.add_argument("--max-minutes", type=float, default=None, help="stop after this much total wall-clock time")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow unpickling (can run code from the file): needed to --resume a Stable-Baselines3 run "
                        "(its checkpoint's model.zip) or to --init-from an older run; EWIP_TRUST_PICKLE=1 does the same")
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--stop-on-success", dest="stop_on_success", action="store_true", default=None,
                      help="stop at the first evaluation that completes the paper trajectory (overrides the config)")
    stop.add_argument("--no-stop-on-success", dest="stop_on_success", action="store_false",
                      help="keep training after a success (e.g. a --resume to improve tracking)")
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress-bar", dest="progress_bar", action="store_true", default=None)
    bar.add_argument("--no-progress-bar", dest="progress_bar", action="store_false")
    args = p.parse_args(argv)
    if args.resume and args.init_from:
        p.error("--init-from starts a new run; it cannot be combined with --resume")
    for flag, value in (("--n-envs", args.n_envs), ("--total-timesteps", args.total_timesteps)):
        if value is not None and value < 1:
            p.error(f"{flag} must be at least 1, got {value}")
    if args.max_minutes is not None and not args.max_minutes > 0:
        p.error(f"--max-minutes must be positive, got {args.max_minutes}")

    # After parsing: --help and a usage error load no training code (the runner, PyBullet).
    from ..controllers.policy import PickleRefusedError
    from ..records.folder_lock import FolderBusyError
    from ..training.config import ConfigError
    from ..training.trainer import train

    try:
        train(args.config, seed=args.seed, out=args.out, n_envs=args.n_envs, total_timesteps=args.total_timesteps,
              resume=args.resume, progress_bar=args.progress_bar, max_minutes=args.max_minutes,
              stop_on_success=args.stop_on_success, init_from=args.init_from, trust_pickle=args.trust_pickle)
    except (ConfigError, FileExistsError, PickleRefusedError, FolderBusyError) as e:
        print(f"ewip train: {e}", file=sys.stderr)
        return 2
    return 0


def export_main(argv: list[str] | None = None) -> int:
    from ..training.export import CHOICES, export_policy

    p = argparse.ArgumentParser(prog="ewip train export", description="Copy a run's model into policies/<variant>/")
    p.add_argument("run_dir")
    p.add_argument("dest", help="e.g. policies/ddpg_eh")
    p.add_argument("--which", choices=CHOICES, default="best_success")
    p.add_argument("--fallback", action="store_true", help="try the other models when --which is missing")
    p.add_argument("--force", action="store_true", help="replace DEST if it already holds files (e.g. a shipped policy)")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow unpickling a model saved only as Stable-Baselines3 files (an older run, an old-layout "
                        "policy folder): it can run code from the file; EWIP_TRUST_PICKLE=1 does the same")
    args = p.parse_args(argv)
    dest = Path(args.dest)
    if not Path(args.run_dir).exists():
        print(f"export: {args.run_dir}: no such run or policy folder", file=sys.stderr)
        return 2
    if dest.exists() and not dest.is_dir():
        print(f"export: {dest} is a file, not a folder (a policy is a folder)", file=sys.stderr)
        return 2
    if dest.exists() and any(dest.iterdir()) and not args.force:
        print(f"export: {dest} already exists and is not empty (a shipped policy?); pass --force to replace it",
              file=sys.stderr)
        return 2
    try:
        out = export_policy(args.run_dir, args.dest, args.which, fallback=args.fallback,
                            trust_pickle=args.trust_pickle)
    except (FileNotFoundError, ValueError) as e:
        print(f"export: {e}", file=sys.stderr)
        return 2
    print(f"exported {args.run_dir} -> {out}")
    return 0


def report_main(argv: list[str] | None = None) -> int:
    from ..training.report import policies_table, runs_table

    p = argparse.ArgumentParser(prog="ewip train report", description="The tables of docs/training.md: training runs and the shipped policies")
    p.add_argument("--runs", nargs="*", default=[])
    p.add_argument("--policies", default=None)
    args = p.parse_args(argv)
    if args.runs:
        print(runs_table([Path(r) for r in args.runs]))
        print()
    if args.policies:
        print(policies_table(Path(args.policies)))
    return 0
