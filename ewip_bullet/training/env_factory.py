"""The envs a training config runs on, for either learner: one training env with its disturbance wrappers,
the evaluation env (the paper trajectory from rest), and what a run records of the env (control period,
history length, sizes). No Stable-Baselines3 here, so the jitted learner's runs do not import it."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..envs.wrappers import apply_wrappers  # importing ..envs registers EWIP-v0 / EWIP-EH-v0 for gym.make
from ..trajectory import PAPER_TRAJECTORY, Trajectory


def with_trajectory(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` with a YAML config's training reference, waypoints ``[[t, x, z], ...]``, as a
    :class:`~ewip_bullet.trajectory.Trajectory`."""
    kwargs = dict(env_kwargs)
    if isinstance(kwargs.get("trajectory"), (list, tuple)):
        kwargs["trajectory"] = Trajectory.from_waypoints(kwargs["trajectory"], name="config")
    return kwargs


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, wrappers: list[dict[str, Any]] | None = None):
    """Create one env with the config's disturbance wrappers (module-level, so SubprocVecEnv
    workers can pickle it)."""
    return apply_wrappers(gym.make(env_id, **with_trajectory(env_kwargs or {})), wrappers)


def make_eval_env(env_id: str, env_kwargs: dict[str, Any] | None = None):
    """The evaluation env: the paper trajectory from rest, no disturbance wrappers
    (:func:`~ewip_bullet.training.runlog.evaluate_paper` adds start noise for its later episodes)."""
    kwargs = dict(env_kwargs or {})
    if env_id.startswith("EWIP"):
        kwargs["trajectory"] = PAPER_TRAJECTORY
        kwargs["reset_noise_scale"] = 0.0
    return make_env(env_id, kwargs)


def env_info(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Control period and error-history length of the env a config trains on."""
    env = make_env(env_id, env_kwargs)
    try:
        u = env.unwrapped
        info = {"observation_dim": int(np.prod(env.observation_space.shape)),
                "action_dim": int(np.prod(env.action_space.shape))}
        for k in ("control_dt", "error_history", "physics_dt"):
            if hasattr(u, k):
                info[k] = float(getattr(u, k)) if k != "error_history" else int(getattr(u, k))
        if "control_dt" not in info and "control_dt" in env_kwargs:
            info["control_dt"] = float(env_kwargs["control_dt"])
        return info
    finally:
        env.close()
