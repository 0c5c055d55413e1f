"""Trained RL policies (SB3 DDPG/PPO) as controllers with the common interface.

A shipped policy is a folder (``policies/<variant>/``) holding

* ``model.zip`` — the Stable-Baselines3 model;
* ``vecnormalize.pkl`` — observation normalisation statistics, when the run used them;
* ``policy.json`` — how it was made: algorithm, env id and kwargs (control period,
  error-history length), config, seed, env steps, episodes, wall-clock time, commit.

:func:`load_policy` turns such a folder into a :class:`PolicyController`, which
builds the observation the policy was trained on from the state and its own
trajectory — the 10-state followed by ``error_history`` pairs ``(x_ref − x, z_ref − z)``
of the last control steps, most recent first, the history filled with the current
error at the first call after :meth:`~PolicyController.reset`, exactly as
:class:`ewip_bullet.envs.EWIPEnv` does — and returns the deterministic action
scaled to physical units ``(tau, f_in)``.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ..params import EWIPParams
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .base import Controller

__all__ = ["PolicyController", "load_policy"]


class PolicyController(Controller):
    """A trained SB3 policy behind ``reset()`` / ``act(state, t)``.

    ``act`` must be called once per control step (every ``control_dt``), as
    :func:`ewip_bullet.runner.run_episode` does: each call ages the error history.
    """

    def __init__(self, model: Any, meta: dict[str, Any], obs_rms: tuple[np.ndarray, np.ndarray] | None = None,
                 clip_obs: float = 10.0, epsilon: float = 1e-8, trajectory: Trajectory = PAPER_TRAJECTORY,
                 params: EWIPParams = EWIPParams(), name: str | None = None) -> None:
        super().__init__(trajectory=trajectory, params=params, control_dt=float(meta["control_dt"]))
        self.model = model
        self.meta = meta
        self.name = name or meta.get("variant", "policy")
        self.error_history = int(meta.get("error_history", 0))
        self._obs_rms = obs_rms
        self._clip_obs = float(clip_obs)
        self._eps = float(epsilon)
        self._hist: np.ndarray | None = None
        self._scale = np.array([params.tau_max, params.f_in_max])

    def reset(self) -> None:
        self._hist = None

    def observation(self, state: np.ndarray, t: float) -> np.ndarray:
        """The policy's observation at ``(state, t)`` (updates the error history; float32, unnormalised)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (10,):
            raise ValueError(f"state must have shape (10,), got {state.shape}")
        if self.error_history == 0:
            return state.astype(np.float32)
        e = np.array([float(self.trajectory.x_ref(t)) - state[0], float(self.trajectory.z_ref(t)) - state[1]])
        if self._hist is None:
            self._hist = np.tile(e, (self.error_history, 1))
        else:
            self._hist[1:] = self._hist[:-1].copy()
            self._hist[0] = e
        return np.concatenate([state, self._hist.ravel()]).astype(np.float32)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Apply the training run's VecNormalize statistics (identity when it had none)."""
        if self._obs_rms is None:
            return obs
        mean, var = self._obs_rms
        return np.clip((obs - mean) / np.sqrt(var + self._eps), -self._clip_obs, self._clip_obs).astype(np.float32)

    def act(self, state: np.ndarray, t: float) -> tuple[float, float]:
        obs = self.normalize(self.observation(state, t))
        action, _ = self.model.predict(obs, deterministic=True)
        a = np.clip(np.asarray(action, dtype=float).ravel(), -1.0, 1.0) * self._scale
        return float(a[0]), float(a[1])


def load_policy(path: str | Path, trajectory: Trajectory = PAPER_TRAJECTORY,
                params: EWIPParams = EWIPParams()) -> PolicyController:
    """Load a policy folder (``model.zip``, optional ``vecnormalize.pkl``, ``policy.json``) as a controller.

    Args:
        path: the folder, or its ``policy.json`` / ``model.zip``.
        trajectory: the reference to track (the paper's, which the policies were trained on, by default).
        params: the robot (scales the normalised action to N·m and N).
    """
    path = Path(path)
    folder = path.parent if path.is_file() else path
    meta_path = folder / "policy.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"no policy.json in {folder}")
    meta = json.loads(meta_path.read_text())
    for key in ("algo", "control_dt"):
        if key not in meta:
            raise ValueError(f"{meta_path}: missing {key!r}")

    from ..training.config import algorithm_class

    model = algorithm_class(meta["algo"]).load(folder / "model.zip", device="cpu", print_system_info=False)
    expected = 10 + 2 * int(meta.get("error_history", 0))
    got = int(np.prod(model.observation_space.shape))
    if got != expected:
        raise ValueError(f"{folder}: the model observes {got} values, policy.json implies {expected}")
    obs_rms, clip_obs, eps = None, 10.0, 1e-8
    vn = folder / "vecnormalize.pkl"
    if vn.exists():
        with open(vn, "rb") as f:
            norm = pickle.load(f)
        if getattr(norm, "norm_obs", True):
            obs_rms = (np.asarray(norm.obs_rms.mean, dtype=np.float64), np.asarray(norm.obs_rms.var, dtype=np.float64))
        clip_obs, eps = float(norm.clip_obs), float(norm.epsilon)
    return PolicyController(model, meta, obs_rms, clip_obs, eps, trajectory=trajectory, params=params)
