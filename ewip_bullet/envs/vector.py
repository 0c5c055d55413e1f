"""The E-WIP task, N robots at once on the analytic backend: a natively vectorized Gymnasium env.

``gymnasium.make_vec("EWIP-EH-v0", num_envs=N, vectorization_mode="vector_entry_point",
backend="analytic", **kwargs)`` returns an :class:`EWIPVectorEnv`. It steps all N robots as
numpy arrays (:class:`ewip_bullet.analytic.AnalyticSim`) and takes :class:`EWIPEnv`'s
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
from gymnasium.vector import AutoresetMode, VectorEnv

from .. import checks, task
from ..limits import MAX_ROBOTS
from ..params import EWIPParams
from ..task import DEFAULT_START, STATE_DIM, Reward, StartDistribution
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .core import AnalyticBatch, TaskCore
from .disturbances import Episode
from .wrappers import apply_wrappers, check_wrapper_specs

__all__ = ["EWIPVectorEnv", "make_vector_env"]


class EWIPVectorEnv(VectorEnv):
    """N E-WIP robots on the analytic backend (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        params: EWIPParams = EWIPParams(),
        trajectory: Trajectory = PAPER_TRAJECTORY,
        control_dt: float = task.DEFAULT_CONTROL_DT,
        physics_dt: float = 1e-3,
        error_history: int = 0,
        reset_noise_scale: float = 1.0,
        start: StartDistribution = DEFAULT_START,
        reward: "str | dict | task.Reward" = "default",
        max_abs_theta: float = task.FALL_ANGLE,
        max_abs_x: float = task.MAX_ABS_X,
        backend: str = "analytic",
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        disturbances: Sequence[dict[str, Any]] | None = None,
        render_mode: str | None = None,
        relative_observation: bool = False,
        reference_preview: Sequence[int] = (),
        integral_error: bool = False,
        action_filter: float = 0.0,
        **reward_kwargs: Any,
    ) -> None:
        from ..analytic import AnalyticSim
        from .ewip_env import EWIPEnv

        if backend != "analytic":
            raise ValueError(f"the vectorized env runs the analytic backend only, got backend={backend!r}; "
                             "for PyBullet use vectorization_mode='sync' or 'async'")
        if render_mode is not None:
            raise ValueError("the vectorized analytic env does not render; use EWIPEnv (backend='pybullet')")
        num_envs = checks.number(num_envs, "num_envs", integer=True, lo=1, hi=MAX_ROBOTS)
        aliases = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        try:
            self.autoreset_mode = AutoresetMode(aliases.get(autoreset_mode, autoreset_mode))
        except ValueError:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                             f"got {autoreset_mode!r}") from None
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode {self.autoreset_mode.value!r} is not supported (next_step or same_step)")
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        # One single env checks every argument the two share, with the same messages; its spaces
        # and action scale are this env's. The single env's wrappers then read ``disturbances`` on it:
        # the same checks, messages and defaults, into the same Disturbances the episodes are drawn from.
        probe = EWIPEnv(params=params, trajectory=trajectory, control_dt=control_dt, physics_dt=physics_dt,
                        error_history=error_history, reset_noise_scale=reset_noise_scale, start=start,
                        reward=reward, max_abs_theta=max_abs_theta, max_abs_x=max_abs_x, backend="analytic",
                        relative_observation=relative_observation, reference_preview=reference_preview,
                        integral_error=integral_error, action_filter=action_filter, **reward_kwargs)
        try:
            specs = check_wrapper_specs(disturbances, "disturbances")
            apply_wrappers(probe, [{name: args} for name, args in specs], "disturbances")
        finally:
            probe.close()
        self._start_override: StartDistribution | None = (
            probe.start if any(name == "start_states" for name, _ in specs) else None)
        self.num_envs = int(num_envs)
        self.params = params
        self.trajectory = trajectory
        self.control_dt, self.physics_dt, self.n_substeps = probe.control_dt, probe.physics_dt, probe.n_substeps
        self.error_history = probe.error_history
        self.relative_observation, self.reference_preview = probe.relative_observation, probe.reference_preview
        self.integral_error = probe.integral_error
        self.action_filter = probe.action_filter
        self.reset_noise_scale = probe.reset_noise_scale
        self.start = start
        self.max_abs_theta, self.max_abs_x = probe.max_abs_theta, probe.max_abs_x
        self.reward_fn: Reward = probe.reward_fn
        self.action_scale = probe.action_scale
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._scale = np.array(self.action_scale)

        # The task is the batched core's (the code EWIPEnv runs for one robot), here for N on the analytic model.
        self.core = TaskCore(self.num_envs, trajectory=trajectory, control_dt=self.control_dt,
                             n_substeps=self.n_substeps, observation=probe.observation_builder,
                             reward=self.reward_fn, max_abs_theta=self.max_abs_theta, max_abs_x=self.max_abs_x,
                             action_scale=self.action_scale, action_filter=self.action_filter)
        self.observation_builder = self.core.observation
        self.core.disturbances = probe.disturbances
        self.sim = AnalyticSim(params, num_envs=self.num_envs, physics_dt=self.physics_dt)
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
    def _draw(self, i: int, start: StartDistribution, fixed_start: np.ndarray | None) -> Episode:
        """Robot ``i``'s next episode, from its own generator."""
        return self.core.draw(self._rngs[i], i, self.params, start, fixed_start=fixed_start)

    def _reset_rows(self, rows: np.ndarray, starts: np.ndarray | None = None) -> None:
        """Draw a new episode for each robot in ``rows`` from its own generator, in the one order of
        :class:`Disturbances` (robot, reference, start, push), and start it. ``starts`` ((N, 10))
        replaces the start draw (``options["state"]``)."""
        dist = (self._start_override or self.start).scaled(self.reset_noise_scale)
        episodes = {int(i): self._draw(int(i), dist, None if starts is None else starts[i]) for i in rows}
        if starts is not None:   # a given start is refused, not changed, where the no-slip model cannot hold it
            from ..analytic import check_rolling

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
