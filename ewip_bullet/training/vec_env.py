"""A thin adapter from :class:`~ewip_bullet.envs.vector.EWIPVectorEnv` to Stable-Baselines3's ``VecEnv``.

SB3 expects same-step autoreset, a list of per-env ``info`` dicts with ``terminal_observation``
and ``TimeLimit.truncated`` at episode ends, and (through ``VecMonitor``) ``info["episode"]``.
The adapter asks the vector env for ``autoreset_mode="same_step"`` and builds only the info
entries the training callbacks read, so that the per-step Python work stays small next to the
batched physics. ``VecNormalize`` and ``VecMonitor`` wrap it as any ``VecEnv``.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ..envs.vector import EWIPVectorEnv
from .runlog import REWARD_TERMS

__all__ = ["SB3VecEnv", "INFO_KEYS"]

#: Per-step info entries passed on to SB3 (the episode logger's reward terms and tracking error).
INFO_KEYS = (*REWARD_TERMS, "tracking_error_x", "model_invalid")


class SB3VecEnv(VecEnv):
    """``SB3VecEnv(EWIPVectorEnv(num_envs=N, autoreset_mode="same_step", ...))`` as an SB3 ``VecEnv``."""

    def __init__(self, env: EWIPVectorEnv) -> None:
        if not isinstance(env, EWIPVectorEnv):
            raise TypeError(f"SB3VecEnv wraps an EWIPVectorEnv, got {type(env).__name__}")
        if env.autoreset_mode.name != "SAME_STEP":
            raise ValueError("SB3VecEnv needs an EWIPVectorEnv built with autoreset_mode='same_step'")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        columns = {k: info[k] for k in INFO_KEYS if k in info}
        infos: list[dict[str, Any]] = [{k: v[i] for k, v in columns.items()} for i in range(self.num_envs)]
        done = terminated | truncated
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    # VecEnv's attribute and method plumbing: one process, one object for all envs.
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
