"""A run's summary, for either learner: ``summary.json`` and ``summary.md`` (the paper's Table 2 columns:
sample time, episodes, mean max reward; env steps, wall-clock and the evaluations), and the line
``ewip train`` prints at the end."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from .runfolder import load_json
from .runlog import training_task
from .runstate import write_json_atomic

#: Episodes averaged for the "mean max reward" column (MATLAB RL Toolbox's default
#: ScoreAveragingWindowLength, which the paper's Simulink training most likely used).
SCORE_WINDOW = 5


def mean_max_reward(returns: list[float], window: int = SCORE_WINDOW) -> float:
    """The highest mean return over ``window`` consecutive episodes (nan with no episodes)."""
    r = np.asarray([x for x in returns if math.isfinite(x)], dtype=float)
    if len(r) == 0:
        return math.nan
    w = min(window, len(r))
    c = np.convolve(r, np.ones(w) / w, mode="valid")
    return float(c.max())


def _floats(row: dict[str, str], *keys: str) -> dict[str, float]:
    return {k: float(row[k]) for k in keys}


def _read_csv(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_summary(run_dir: Path) -> dict[str, Any]:
    """Summarise a run folder (Table 2 columns + timing + evaluation results)."""
    run_dir = Path(run_dir)
    meta = load_json(run_dir / "run.json")
    eps = _read_csv(run_dir / "episodes.csv")
    evals = _read_csv(run_dir / "evaluations.csv")
    returns = [float(r["return"]) for r in eps]
    task = training_task(str(meta.get("env_id", "")))
    first = next((e for e in evals if int(e["success"])), None)
    successes = [e for e in evals if int(e["success"])]
    best_success = min(successes, key=lambda e: task.success_key(_floats(e, *task.success_figures)), default=None)
    best_eval = max(evals, key=lambda e: float(e["return"])) if evals else None
    summary = {
        "variant": meta.get("variant"), "algo": meta.get("algo"), "config": meta.get("config_path"),
        "seed": meta.get("seed"),
        "sample_time_s": meta.get("env", {}).get("control_dt"),
        # A run killed without a chance to write run.json (kill -9) is summarised from its logs.
        "episodes": max(int(meta.get("episodes") or 0), len(eps)),
        "mean_max_reward": mean_max_reward(returns),
        "mean_max_reward_window": SCORE_WINDOW,
        "env_steps": max([int(meta.get("num_timesteps") or 0)] + [int(r["timesteps"]) for r in eps[-1:] + evals[-1:]]),
        "wall_clock_min": round(max([float(meta.get("wall_s") or 0.0)]
                                    + [float(r["wall_s"]) for r in eps[-1:] + evals[-1:]]) / 60, 2),
        "best_eval_return": float(best_eval["return"]) if best_eval else None,
        "first_success": None if first is None else {
            "env_steps": int(first["timesteps"]), "episodes": int(first["episodes"]),
            "wall_clock_min": round(float(first["wall_s"]) / 60, 2), **_floats(first, *task.success_figures)},
        "best_success": None if best_success is None else {
            "env_steps": int(best_success["timesteps"]), **_floats(best_success, *task.success_figures)},
        "status": meta.get("status"),
    }
    write_json_atomic(run_dir / "summary.json", summary)
    fs = summary["first_success"]
    lines = [
        f"# {summary['variant']} (seed {summary['seed']})", "",
        "| Sample time [s] | Episodes | Mean max reward | Env steps | Wall-clock [min] | First success (steps / episodes / min) |",
        "|---|---|---|---|---|---|",
        f"| {summary['sample_time_s']} | {summary['episodes']} | {summary['mean_max_reward']:.2f} | "
        f"{summary['env_steps']} | {summary['wall_clock_min']} | "
        + (f"{fs['env_steps']} / {fs['episodes']} / {fs['wall_clock_min']}" if fs else "none") + " |", "",
        f"Mean max reward: the best mean return over {SCORE_WINDOW} consecutive training episodes.",
    ]
    (run_dir / "summary.md").write_text("\n".join(lines) + "\n")
    return summary


def report(summary: dict[str, Any], status: str) -> None:
    """The run's last line on the console."""
    print(f"[train] {status}: {summary['env_steps']} steps, {summary['episodes']} episodes, "
          f"{summary['wall_clock_min']} min; mean max reward {summary['mean_max_reward']:.2f}; "
          f"first success: {summary['first_success']}", flush=True)
