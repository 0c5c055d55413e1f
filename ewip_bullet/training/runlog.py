"""A run's logs, for either learner: the fields of ``episodes.csv`` and ``evaluations.csv``, appending and
trimming them, and the evaluation on the paper trajectory (the runner's episodes and the evaluation's
metrics, as every other table). No Stable-Baselines3 here, so the jitted learner's runs do not import it."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..envs import ENV_IDS, EWIP2_ENV_IDS, JUMP_ENV_ID, JUMP_ENV_KWARGS
from ..evaluation.metrics import metrics
from ..robots.ewip2 import learning as velocity
from ..runner import run_episode
from ..task import LOGGED_REWARD_TERMS, SUCCESS_TOLERANCE, control_steps, is_success
from ..trajectory import PAPER_TRAJECTORY
from .env_factory import make_eval_env

#: Reward terms the env reports in ``info`` each step; episode sums are logged.
REWARD_TERMS = LOGGED_REWARD_TERMS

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



def success_key(res: dict[str, Any]) -> tuple[bool, float]:
    """The order of successful evaluations for ``best_success`` (both learners): ending within half the goal
    tolerance first (a margin against a marginal pass), then the lowest RMS x error."""
    return (abs(res["final_error_x"]) >= 0.5 * SUCCESS_TOLERANCE, res["tracking_rms_x"])


#: The eval env's settings that the run sets itself (the controller's period, the physics step, the engine, the
#: terrain, the paper trajectory, its start) or that the policy applies (its action filter, as it ran in training).
_SET_BY_THE_RUN = ("control_dt", "physics_dt", "backend", "terrain", "trajectory", "reset_noise_scale",
                   "action_filter", "render_mode")


def evaluation_starts(env_id: str, env_kwargs: dict[str, Any], eval_episodes: int) -> tuple[list[np.ndarray], Any]:
    """The starts of a training evaluation, the eval env's own draws: from rest, then from its start noise
    (seeds 1, 2, …); and the eval env itself (closed), whose settings the runs share."""
    env = make_eval_env(env_id, env_kwargs)
    try:
        u = env.unwrapped
        starts = []
        for k in range(eval_episodes):
            u.reset_noise_scale = 0.0 if k == 0 else 1.0  # the first from rest, as the paper's runs
            env.reset(seed=k)
            starts.append(np.array(u.last_episode.start, dtype=float))
        return starts, u
    finally:
        env.close()


def evaluate_paper(controller, env_id: str, env_kwargs: dict[str, Any], eval_episodes: int = 1) -> dict[str, Any]:
    """The training evaluation on the paper trajectory (both learners): ``eval_episodes`` runs of the
    deterministic ``controller`` (a :class:`~ewip_bullet.controllers.policy.PolicyController`) through
    :func:`~ewip_bullet.runner.run_episode` in the config's env (its ``env_kwargs``: the reward, the bounds),
    from :func:`evaluation_starts`, with :func:`~ewip_bullet.evaluation.metrics.metrics`' figures. Returns
    ``return`` (the env's rewards summed), ``length`` (steps), ``fell`` (the env ended the episode: a fall, a
    blow-up, a stall, past the bound on |x|), ``final_error_x``, ``tracking_rms_x`` (means) and ``success``
    (every episode succeeded)."""
    starts, u = evaluation_starts(env_id, env_kwargs, eval_episodes)
    registered = {**ENV_IDS, JUMP_ENV_ID: JUMP_ENV_KWARGS}.get(env_id, {})   # gym.make's defaults of the id
    options = {k: v for k, v in {**registered, **env_kwargs}.items() if k not in _SET_BY_THE_RUN}
    options["max_abs_x"] = u.max_abs_x   # the training env's bound, which the runner leaves out by default
    dt = float(controller.control_dt)
    steps = control_steps(PAPER_TRAJECTORY, dt)  # the env's episode, in whole steps
    duration = None if steps == round(PAPER_TRAJECTORY.duration / dt) else steps * dt
    episodes = []
    for k, start in enumerate(starts):
        log = run_episode(controller, PAPER_TRAJECTORY, initial_state=start, seed=k, duration=duration,
                          physics_dt=u.physics_dt, backend=u.backend, terrain=getattr(u, "terrain", None),
                          env_options=options)
        row = metrics(log)
        fell = bool(log.fell or log.info.get("stalled") or log.info.get("terminated"))
        # A step that blew up has no tracking error: the episode's RMS is undefined.
        rms = math.nan if "physics_error" in log.info else row["rms_x_error"]
        total = 0.0
        for r in log.rewards:   # in step order, as the return accumulates
            total += float(r)
        episodes.append((total, len(log.rewards), rms, fell, row["final_x_error"],
                         is_success(fell, row["final_x_error"])))
    total, n, rms, fell, err, ok = (np.mean([e[i] for e in episodes]) for i in range(6))
    return {"return": float(total), "length": int(round(n)), "fell": int(any(e[3] for e in episodes)),
            "final_error_x": float(err), "tracking_rms_x": float(rms), "success": int(all(e[5] for e in episodes))}


@dataclass(frozen=True)
class TrainingTask:
    """What a training run logs and judges of its env's task, for either learner: the reward terms the env
    reports (their episode sums go to ``episodes.csv``, with the RMS of ``episode_error`` as ``episode_rms``),
    the columns of ``evaluations.csv``, the evaluation (``evaluate(controller, env_id, env_kwargs,
    eval_episodes)``), the order of successful evaluations and the figures a summary keeps of one."""

    reward_terms: tuple[str, ...]
    episode_error: str
    episode_rms: str
    eval_fields: tuple[str, ...]
    evaluate: Callable[..., dict[str, Any]]
    success_key: Callable[[dict[str, Any]], tuple]
    success_figures: tuple[str, ...]

    @property
    def episode_fields(self) -> tuple[str, ...]:
        return ("episode", "timesteps", "wall_s", "return", "length", "terminated", self.episode_rms,
                *self.reward_terms)


#: The planar robot's tasks (EWIP-v0, EWIP-EH-v0, EWIP-Jump-v0): the paper trajectory.
PLANAR_TASK = TrainingTask(REWARD_TERMS, "tracking_error_x", "tracking_rms_x", EVAL_FIELDS, evaluate_paper,
                           success_key, ("tracking_rms_x", "final_error_x"))
#: The two-wheeled robot's velocity task (EWIP2-Velocity-v0, -EH-v0): the command suite.
VELOCITY_TASK = TrainingTask(velocity.REWARD_TERMS, velocity.EPISODE_ERROR, "tracking_rms_v", velocity.EVAL_FIELDS,
                             velocity.evaluate, velocity.success_key, ("rms_v", "rms_omega", "rms_h"))


def training_task(env_id: str) -> TrainingTask:
    """The :class:`TrainingTask` of a config's ``env_id``."""
    return VELOCITY_TASK if env_id in EWIP2_ENV_IDS else PLANAR_TASK
