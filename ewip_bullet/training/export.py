"""Export a run's trained model into a shipped policy folder (``policies/<variant>/``).

    python -m ewip_bullet.training.export RUN_DIR policies/VARIANT [--which best_success]
    ewip train export RUN_DIR policies/VARIANT [--which ...]

Copies ``model.zip`` (and ``vecnormalize.pkl``) of the chosen model and writes
``policy.json``: algorithm, env id/kwargs, control period, error-history length,
the config, seed, env steps / episodes / wall-clock at which that model was saved,
the run's totals, its evaluation on the paper trajectory and the git commit.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from .callbacks import write_json_atomic

#: Models a run saves, in the order tried when the requested one is missing.
CHOICES = ("best_success", "first_success", "best_model", "final_model")
_STATE_KEY = {"best_success": "best_success", "first_success": "first_success", "best_model": "best_eval"}


def export_policy(run_dir: str | Path, dest: str | Path, which: str = "best_success",
                  variant: str | None = None, fallback: bool = False) -> Path:
    """Copy model ``which`` of ``run_dir`` into ``dest`` with a ``policy.json``; returns ``dest``."""
    run_dir, dest = Path(run_dir), Path(dest)
    if which not in CHOICES:
        raise ValueError(f"which must be one of {CHOICES}, got {which!r}")
    order = [which] + ([c for c in CHOICES if c != which] if fallback else [])
    chosen = next((c for c in order if (run_dir / c / "model.zip").exists()), None)
    if chosen is None:
        raise FileNotFoundError(f"{run_dir} has no {' / '.join(order)} model")
    run = json.loads((run_dir / "run.json").read_text())
    env = run.get("env", {})
    evaluation: dict[str, Any] | None = run.get(_STATE_KEY.get(chosen, ""), None)
    if evaluation is None and chosen in _STATE_KEY:
        # A run still going (or killed): its latest checkpoint holds the evaluations so far.
        from .checkpoint import latest_checkpoint

        ckpt = latest_checkpoint(run_dir)
        if ckpt is not None:
            evaluation = json.loads((ckpt / "state.json").read_text()).get(_STATE_KEY[chosen])
    meta = {
        "variant": variant or dest.name,
        "algo": run["algo"],
        "env_id": run["env_id"],
        "env_kwargs": run.get("env_kwargs", {}),
        "control_dt": env.get("control_dt", run.get("env_kwargs", {}).get("control_dt")),
        "physics_dt": env.get("physics_dt", 1e-3),
        "error_history": env.get("error_history", 0),
        "observation_dim": env.get("observation_dim"),
        "normalize": (run_dir / chosen / "vecnormalize.pkl").exists(),
        "model": chosen,
        "seed": run["seed"],
        "steps": evaluation["timesteps"] if evaluation else run.get("num_timesteps"),
        "episodes": evaluation["episodes"] if evaluation else run.get("episodes"),
        "wall_clock_s": evaluation["wall_s"] if evaluation else run.get("wall_s"),
        "evaluation": evaluation,
        "run": {"dir": str(run_dir), "config_path": run.get("config_path"), "status": run.get("status"),
                "total_steps": run.get("num_timesteps"), "total_episodes": run.get("episodes"),
                "total_wall_clock_s": run.get("wall_s"), "n_envs": run.get("n_envs")},
        "commit": run.get("git_commit"),
        "config": run.get("config"),
    }
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("model.zip", "vecnormalize.pkl"):
        (dest / name).unlink(missing_ok=True)
        src = run_dir / chosen / name
        if src.exists():
            shutil.copyfile(src, dest / name)
    write_json_atomic(dest / "policy.json", meta)
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip train export", description="Copy a run's model into policies/<variant>/")
    p.add_argument("run_dir")
    p.add_argument("dest", help="e.g. policies/ddpg_eh")
    p.add_argument("--which", choices=CHOICES, default="best_success")
    p.add_argument("--fallback", action="store_true", help="try the other models when --which is missing")
    args = p.parse_args(argv)
    try:
        out = export_policy(args.run_dir, args.dest, args.which, fallback=args.fallback)
    except (FileNotFoundError, ValueError) as e:
        print(f"export: {e}", file=sys.stderr)
        return 2
    print(f"exported {args.run_dir} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
