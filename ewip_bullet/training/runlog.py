"""A run's logs, for either learner: the fields of ``episodes.csv`` and ``evaluations.csv``, appending and
trimming them, and the evaluation on the paper trajectory. No Stable-Baselines3 here, so the jitted
learner's runs do not import it."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..task import SUCCESS_TOLERANCE, final_x_error, is_success, rms_x_error

#: Reward terms the env reports in ``info`` each step; episode sums are logged.
REWARD_TERMS = ("cost_theta", "cost_theta_dot", "cost_action", "cost_x_error", "cost_z_error",
                "cost_velocity_error", "cost_total", "reward_alive", "reward_penalty")

EPISODE_FIELDS = ("episode", "timesteps", "wall_s", "return", "length", "terminated", "tracking_rms_x",
                  *REWARD_TERMS)
EVAL_FIELDS = ("timesteps", "episodes", "wall_s", "return", "length", "fell", "final_error_x",
               "tracking_rms_x", "success")


def append_rows(path: Path, fields: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    new = not path.exists() or path.stat().st_size == 0
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerows(rows)
        f.flush()


def truncate_csv(path: Path, keep: Callable[[dict[str, str]], bool]) -> None:
    """Drop the rows of a CSV log that ``keep`` rejects (work after the checkpoint a resume restarts from)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
        fields = rows[0].keys() if rows else None
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        if fields:
            w = csv.DictWriter(f, fieldnames=list(fields))
            w.writeheader()
            w.writerows(r for r in rows if keep(r))
    os.replace(tmp, path)



_append_rows = append_rows


def success_key(res: dict[str, Any]) -> tuple[bool, float]:
    """The order of successful evaluations for ``best_success`` (both learners): ending within half the goal
    tolerance first (a margin against a marginal pass), then the lowest RMS x error."""
    return (abs(res["final_error_x"]) >= 0.5 * SUCCESS_TOLERANCE, res["tracking_rms_x"])


def evaluate_paper(env, act: Callable[[np.ndarray], np.ndarray], eval_episodes: int = 1) -> dict[str, Any]:
    """The training evaluation on the paper trajectory: ``eval_episodes`` deterministic episodes of
    ``act`` (raw observation → action), the first from rest and the others from the env's start noise
    (seeds 1, 2, …). Both learners' runs use it. Returns ``return``, ``length``, ``fell``,
    ``final_error_x``, ``tracking_rms_x`` (means) and ``success`` (every episode succeeded)."""
    u = env.unwrapped
    episodes = []
    for k in range(eval_episodes):
        u.reset_noise_scale = 0.0 if k == 0 else 1.0  # the first from rest, as the paper's runs
        obs, info = env.reset(seed=k)
        total, n, fell = 0.0, 0, False
        errors = [float(info.get("tracking_error_x", math.nan))]   # t = 0 too, as every other table
        while True:
            obs, r, term, trunc, info = env.step(act(obs))
            total += float(r)
            n += 1
            errors.append(float(info.get("tracking_error_x", math.nan)))
            if term or trunc:
                fell = bool(term)
                break
        err = final_x_error(info["state"][0], u.trajectory)
        episodes.append((total, n, rms_x_error(errors), fell, err, is_success(fell, err)))
    total, n, rms, fell, err, ok = (np.mean([e[i] for e in episodes]) for i in range(6))
    return {"return": float(total), "length": int(round(n)), "fell": int(any(e[3] for e in episodes)),
            "final_error_x": float(err), "tracking_rms_x": float(rms), "success": int(all(e[5] for e in episodes))}


