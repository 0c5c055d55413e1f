"""The E-WIP task, N robots at once on the analytic backend: a natively vectorized Gymnasium env.

``gymnasium.make_vec("EWIP-EH-v0", num_envs=N, vectorization_mode="vector_entry_point",
backend="analytic", **kwargs)`` returns an :class:`EWIPVectorEnv`. It steps all N robots as
numpy arrays (:class:`ewip_bullet.robots.ewip.analytic.AnalyticSim`) and takes :class:`EWIPEnv`'s
arguments. The task is :class:`~ewip_bullet.envs.core.TaskCore`'s, the very code :class:`EWIPEnv`
runs for one robot, so a policy sees the same task on either env and either backend; this class
adds only the batch's API (spaces, seeds per robot, autoreset).

Episode end and autoreset are those of Gymnasium's ``SyncVectorEnv`` over :class:`EWIPEnv`:
termination by a fall, |x| out of bounds, non-finite physics or ``info["model_invalid"]`` (the
no-slip model stopped holding: the friction it needs exceeds μ·N, or N ≤ 0); truncation when
the reference ends; by default ``autoreset_mode=NEXT_STEP`` (the step after an episode's last
one resets it and returns its first observation with reward 0). ``autoreset_mode="same_step"``
resets within the same step and puts the last observation in ``info["final_obs"]`` (what SB3
needs; :class:`ewip_bullet.training.vec_env.SB3VecEnv` uses it). Unlike Gymnasium's
``SyncVectorEnv`` there, the top-level ``info`` stays that of the step that ended (its reward
terms are what training logs) and ``info["final_info"]`` holds only the final ``state``.

``info`` holds the same keys as :class:`EWIPEnv`'s, each an array over the robots.

Disturbances (``disturbances=[...]``, the config names of :mod:`ewip_bullet.envs.wrappers`:
``reference_sampler``, ``start_states``, ``robot_randomization``, ``push``, ``observation_noise``)
are read by those very wrappers into one :class:`~ewip_bullet.envs.disturbances.Disturbances`, and
each robot's episode is drawn from its own generator by its one definition: robot ``i`` reset with
seed ``s + i`` meets the episode a single ``EWIPEnv`` with those wrappers meets with seed ``s``.
Per-step sensor noise comes from one generator seeded with the first robot's seed.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from .. import schema, task
from ..limits import MAX_ROBOTS
from ..robots.ewip.analytic import AnalyticSim, check_rolling
from ..task import STATE_DIM, Reward, StartDistribution
from ..trajectory import Trajectory
from .core import AnalyticBatch, TaskCore
from .disturbances import Episode
from .spec import EnvSpec

__all__ = ["EWIPVectorEnv", "make_vector_env"]


class EWIPVectorEnv(VectorEnv):
    """N E-WIP robots on the analytic backend (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, spec: EnvSpec | None = None, *,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        """``spec`` (an :class:`~ewip_bullet.envs.spec.EnvSpec`, disturbances included), or :class:`EWIPEnv`'s
        keyword arguments and ``disturbances=[...]`` that build one (``backend`` defaults to ``"analytic"``)."""
        spec = EnvSpec.resolve(spec, kwargs, "EWIPVectorEnv", backend="analytic")
        if spec.backend != "analytic":
            raise ValueError(f"the vectorized env runs the analytic backend only, got backend={spec.backend!r}; "
                             "for PyBullet use vectorization_mode='sync' or 'async'")
        if render_mode is not None:
            raise ValueError("the vectorized analytic env does not render; use EWIPEnv (backend='pybullet')")
        num_envs = schema.number(num_envs, "num_envs", integer=True, lo=1, hi=MAX_ROBOTS)
        aliases = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        try:
            self.autoreset_mode = AutoresetMode(aliases.get(autoreset_mode, autoreset_mode))
        except ValueError:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                             f"got {autoreset_mode!r}") from None
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode {self.autoreset_mode.value!r} is not supported (next_step or same_step)")
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        #: The env's settings and disturbances.
        self.env_spec = spec
        self.num_envs = int(num_envs)
        self.params, self.trajectory, self.start = spec.params, spec.trajectory, spec.start
        self.control_dt, self.physics_dt, self.n_substeps = spec.control_dt, spec.physics_dt, spec.n_substeps
        self.error_history = spec.error_history
        self.relative_observation, self.reference_preview = spec.relative_observation, spec.reference_preview
        self.integral_error = spec.integral_error
        self.action_filter = spec.action_low_pass
        self.reset_noise_scale = spec.reset_noise_scale
        self.max_abs_theta, self.max_abs_x = spec.max_abs_theta, spec.max_abs_x
        self.reward_fn: Reward = spec.reward
        self.action_scale = spec.action_scale
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (spec.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._scale = np.array(self.action_scale)
        self._episode_start = spec.episode_start()   # each reset draws from it (a start_states disturbance's)

        # The task is the batched core's (the code EWIPEnv runs for one robot), here for N on the analytic model.
        definition = task.PlanarTracking(self.reward_fn, self.max_abs_theta, self.max_abs_x)
        self.core = TaskCore(self.num_envs, definition=definition, trajectory=spec.trajectory,
                             control_dt=self.control_dt, n_substeps=self.n_substeps,
                             observation=spec.new_observation(), action_scale=self.action_scale,
                             action_filter=self.action_filter)
        self.observation_builder = self.core.observation
        self.core.disturbances = spec.new_disturbances()
        self.sim = AnalyticSim(spec.params, num_envs=self.num_envs, physics_dt=self.physics_dt)
        self.core.backend = AnalyticBatch(self.sim)

        n = self.num_envs
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self.core.noise_rng = np.random.default_rng()   # sensor noise: one generator for the batch
        self._done = np.zeros(n, dtype=bool)
        self._rows = np.arange(n)

    # ------------------------------------------------------------------ setup
    @property
    def trajectories(self) -> list[Trajectory]:
        """Each robot's current reference."""
        return list(self.core.trajectories)

    # ------------------------------------------------------------------ reset
    def draw_episode(self, i: int, start: StartDistribution, fixed_start: np.ndarray | None) -> Episode:
        """Robot ``i``'s next episode, from its own generator (a subclass may replay given episodes: the JAX
        env's parity test does)."""
        return self.core.draw(self._rngs[i], i, self.params, start, fixed_start=fixed_start)

    def _reset_rows(self, rows: np.ndarray, starts: np.ndarray | None = None) -> None:
        """Draw a new episode for each robot in ``rows`` from its own generator, in the one order of
        :class:`Disturbances` (robot, reference, start, push), and start it. ``starts`` ((N, 10))
        replaces the start draw (``options["state"]``)."""
        episodes = {int(i): self.draw_episode(int(i), self._episode_start, None if starts is None else starts[i]) for i in rows}
        if starts is not None:   # a given start is refused, not changed, where the no-slip model cannot hold it
            for i, ep in episodes.items():
                check_rolling(ep.start, ep.params.wheel_radius, f"options['state'] (robot {i})")
        if self.core.disturbances.robot_ranges:   # one call: each set_params re-derives the batch's arrays
            self.sim.set_params(list(episodes), [ep.params for ep in episodes.values()])
        self.core.begin(episodes)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if self.closed:
            raise RuntimeError("EWIPVectorEnv.reset: the env is closed")
        if options:
            unknown = set(options) - {"state"}
            if unknown:
                raise ValueError(f"EWIPVectorEnv.reset: unknown option(s) {sorted(unknown)}; the only option is 'state'")
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset: {len(seeds)} seeds for {self.num_envs} envs")
            self._rngs = [np.random.default_rng(s) for s in seeds]
            self.core.noise_rng = np.random.default_rng(None if seeds[0] is None else seeds[0] + 10_000_019)
        starts = None
        if options and options.get("state") is not None:
            try:
                starts = np.broadcast_to(np.asarray(options["state"], dtype=float), (self.num_envs, STATE_DIM)).copy()
            except ValueError:
                raise ValueError(f"options['state'] must be a (10,) state or one per robot, ({self.num_envs}, 10); "
                                 f"got shape {np.shape(options['state'])}") from None
        self._reset_rows(self._rows, starts)
        self._done[:] = False
        return self._observation(), self._reset_info(self._rows)

    def _observation(self) -> np.ndarray:
        return self.core.obs.astype(np.float32)

    def _reset_info(self, rows: np.ndarray | None = None) -> dict[str, Any]:
        info = self.core.first_info()
        info["time"] = np.zeros(self.num_envs)
        info["action_scale"] = np.broadcast_to(self._scale, (self.num_envs, 2))
        return info

    # ------------------------------------------------------------------- step
    def step(self, actions):
        if self.closed:
            raise RuntimeError("EWIPVectorEnv.step: the env is closed")
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"EWIPVectorEnv.step: actions must have shape ({self.num_envs}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("EWIPVectorEnv.step: actions must be finite (NaN or inf)")
        a = np.clip(a, -1.0, 1.0)
        restart = self._done.copy() if self.autoreset_mode is AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, bool)
        reward, terminated, truncated, info = self.core.step(a, skip=restart)
        info = {key: np.full(self.num_envs, value) if np.ndim(value) == 0 else np.asarray(value)
                for key, value in info.items()}
        terms = [k for k in info if k.startswith("cost_") or k in ("reward_alive", "reward_precision")]
        done = terminated | truncated

        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            if restart.any():
                rows = np.flatnonzero(restart)
                self._reset_rows(rows)
                reward = np.where(restart, 0.0, reward)
                terminated, truncated = terminated & ~restart, truncated & ~restart
                done = done & ~restart
                # A restarting row reports its reset, as SyncVectorEnv does: the reset's info, no reward terms.
                fresh = self._reset_info(rows)
                for key in ("state", "tracking_error_x", "tracking_error_z", "reference"):
                    info[key] = np.where(restart[:, None] if info[key].ndim == 2 else restart, fresh[key], info[key])
                info["time"] = np.where(restart, 0.0, info["time"])
                for key in (*terms, "reward_penalty", "push"):
                    if key in info:
                        info[key] = np.where(restart, 0.0, info[key])
                for key in ("physics_error", "model_invalid"):
                    info[key] = info[key] & ~restart
                info["action_physical"] = np.where(restart[:, None], 0.0, info["action_physical"])
                if "observed_state" in info:
                    info["observed_state"] = self.core.measured.copy()
            self._done = done
            obs = self._observation()
        else:
            obs = self._observation()
            if done.any():
                info["final_obs"] = obs.copy()
                info["final_info"] = {"state": info["state"].copy()}
                info["_final_obs"] = done.copy()
                self._reset_rows(np.flatnonzero(done))
                obs = self._observation()
        info["action_scale"] = np.broadcast_to(self._scale, (self.num_envs, 2))
        return obs, reward.astype(np.float64), terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        self.sim.close()


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> EWIPVectorEnv:
    """The ``vector_entry_point`` of ``EWIP-v0`` and ``EWIP-EH-v0``."""
    kwargs.setdefault("backend", "analytic")
    return EWIPVectorEnv(num_envs=num_envs, **kwargs)
