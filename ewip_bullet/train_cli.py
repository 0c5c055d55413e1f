"""``ewip train``: train an RL agent from a YAML config, or export a run's model.

    ewip train CONFIG --seed 0 --out runs/NAME [--n-envs N] [--total-timesteps N] [--resume] [--init-from DIR]
               [--max-minutes M] [--[no-]stop-on-success] [--progress-bar | --no-progress-bar]
    ewip train export RUN_DIR policies/VARIANT [--which best_success|first_success|best_model|final_model]
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "export":
        from .training.export import main as export_main

        return export_main(argv[1:])
    p = argparse.ArgumentParser(
        prog="ewip train", usage="ewip train CONFIG --out RUN [options]\n       ewip train export RUN DEST [--which ...]",
        description="Train an RL agent (DDPG/PPO) from a YAML config, or export a trained run as a policy folder.",
        epilog="subcommands:\n  export RUN DEST   write a run's model as a data-only policy folder "
               "(see 'ewip train export --help')",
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

    from .training.config import ConfigError
    from .training.trainer import train

    try:
        train(args.config, seed=args.seed, out=args.out, n_envs=args.n_envs, total_timesteps=args.total_timesteps,
              resume=args.resume, progress_bar=args.progress_bar, max_minutes=args.max_minutes,
              stop_on_success=args.stop_on_success, init_from=args.init_from)
    except (ConfigError, FileExistsError) as e:
        print(f"ewip train: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
