"""The E-WIP task, N robots at once on the analytic backend: a natively vectorized Gymnasium env.

``gymnasium.make_vec("EWIP-EH-v0", num_envs=N, vectorization_mode="vector_entry_point",
backend="analytic", **kwargs)`` returns an :class:`EWIPVectorEnv`. It steps all N robots as
numpy arrays (:class:`ewip_bullet.analytic.AnalyticSim`) and takes :class:`EWIPEnv`'s
arguments. The observation, the reward, the fall and the start are :mod:`ewip_bullet.task`'s,
the very code :class:`EWIPEnv` runs, so a policy sees the same task on either backend.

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
from ..params import EWIPParams
from ..task import DEFAULT_START, STATE_DIM, Observation, Reward, StartDistribution
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .disturbances import Disturbances
from .wrappers import check_wrapper_specs

__all__ = ["EWIPVectorEnv", "make_vector_env"]


class EWIPVectorEnv(VectorEnv):
    """N E-WIP robots on the analytic backend (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        params: EWIPParams = EWIPParams(),
        trajectory: Trajectory = PAPER_TRAJECTORY,
        control_dt: float = 0.05,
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
        **reward_kwargs: Any,
    ) -> None:
        from ..analytic import AnalyticSim
        from .ewip_env import EWIPEnv

        if backend != "analytic":
            raise ValueError(f"the vectorized env runs the analytic backend only, got backend={backend!r}; "
                             "for PyBullet use vectorization_mode='sync' or 'async'")
        if render_mode is not None:
            raise ValueError("the vectorized analytic env does not render; use EWIPEnv (backend='pybullet')")
        num_envs = checks.number(num_envs, "num_envs", integer=True, lo=1)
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
        # and action scale are this env's.
        probe = EWIPEnv(params=params, trajectory=trajectory, control_dt=control_dt, physics_dt=physics_dt,
                        error_history=error_history, reset_noise_scale=reset_noise_scale, start=start,
                        reward=reward, max_abs_theta=max_abs_theta, max_abs_x=max_abs_x, backend="analytic",
                        relative_observation=relative_observation, reference_preview=reference_preview,
                        **reward_kwargs)
        probe.close()
        self.num_envs = int(num_envs)
        self.params = params
        self.trajectory = trajectory
        self.control_dt, self.physics_dt, self.n_substeps = probe.control_dt, probe.physics_dt, probe.n_substeps
        self.error_history = probe.error_history
        self.relative_observation, self.reference_preview = probe.relative_observation, probe.reference_preview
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

        self._parse_disturbances(disturbances)
        obs_options = {"relative": self.relative_observation, "preview": self.reference_preview}
        self.observation_builder = Observation(self.error_history, **obs_options)
        self._noisy = Observation(self.error_history, **obs_options) if self._noise_std is not None else None
        self.sim = AnalyticSim(params, num_envs=self.num_envs, physics_dt=self.physics_dt)

        n = self.num_envs
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self._step_rng = np.random.default_rng()
        self._trajectories: list[Trajectory] = [trajectory] * n
        self._ref = np.zeros((n, 1, 2))
        self._ref_vel = np.zeros((n, 1, 2))
        self._max_steps = np.ones(n, dtype=np.int64)
        self._k = np.zeros(n, dtype=np.int64)
        self._state = np.zeros((n, STATE_DIM))
        self._prev_action = np.zeros((n, 2))
        self._done = np.zeros(n, dtype=bool)
        self._push_k = np.full(n, -1, dtype=np.int64)
        self._push_impulse = np.zeros(n)
        self._measured: np.ndarray | None = None  # the noisy measurement of the last step (observation noise)
        self._rows = np.arange(n)
        for i in range(n):  # the fixed reference; a reference sampler redraws it per episode
            self._set_reference(i, trajectory)

    # ------------------------------------------------------------------ setup
    def _parse_disturbances(self, disturbances: Sequence[dict[str, Any]] | None) -> None:
        """Read ``disturbances`` as the single env's wrappers read them, on a probe: the same checks,
        messages and defaults, and the same :class:`Disturbances` the episodes are drawn from."""
        import gymnasium as gym

        from .ewip_env import EWIPEnv
        from .wrappers import ObservationNoise, apply_wrappers

        specs = check_wrapper_specs(disturbances, "disturbances")
        probe = EWIPEnv(params=self.params, trajectory=self.trajectory, control_dt=self.control_dt,
                        physics_dt=self.physics_dt, error_history=self.error_history, backend="analytic")
        try:
            env = apply_wrappers(probe, [{name: args} for name, args in specs], "disturbances")
        except ValueError:
            probe.close()
            raise
        self._disturbances: Disturbances = probe.disturbances
        self._start_override: StartDistribution | None = (
            probe.start if any(name == "start_states" for name, _ in specs) else None)
        self._noise_std: np.ndarray | None = None
        while isinstance(env, gym.Wrapper):
            if isinstance(env, ObservationNoise):
                self._noise_std = env.std
            env = env.env
        probe.close()

    def _set_reference(self, i: int, trajectory: Trajectory) -> None:
        """Tabulate robot i's reference at its control instants (padded with the held end point)."""
        steps = task.control_steps(trajectory, self.control_dt)
        if steps + 1 > self._ref.shape[1]:
            grow = steps + 1 - self._ref.shape[1]
            self._ref = np.concatenate([self._ref, np.repeat(self._ref[:, -1:], grow, axis=1)], axis=1)
            self._ref_vel = np.concatenate([self._ref_vel, np.zeros((self.num_envs, grow, 2))], axis=1)
        self._ref[i], self._ref_vel[i] = task.reference_table(trajectory, self.control_dt, self._ref.shape[1])
        self._max_steps[i] = steps
        self._trajectories[i] = trajectory

    def _ahead(self):
        """Each robot's reference-preview x values at its current step (None without a preview)."""
        if not self.reference_preview:
            return None
        return self.observation_builder.ahead_from_table(self._ref[:, :, 0], self._k, self._max_steps)

    @property
    def trajectories(self) -> list[Trajectory]:
        """Each robot's current reference."""
        return list(self._trajectories)

    # ------------------------------------------------------------------ reset
    def _reset_rows(self, rows: np.ndarray, starts: np.ndarray | None = None) -> None:
        """Draw a new episode for each robot in ``rows`` from its own generator, in a fixed order: robot,
        reference, start, push (a wrapped single env draws in its wrapping order, so the same seed gives
        other episodes there). ``starts`` ((N, 10)) replaces the start draw (``options["state"]``)."""
        fixed = starts
        starts = self.sim.state() if fixed is None else fixed
        dist = (self._start_override or self.start).scaled(self.reset_noise_scale)
        drawn: dict[int, EWIPParams] = {}
        d = self._disturbances
        for i in rows:
            # One definition of an episode's draws, in its order: robot, reference, start, push.
            ep = d.draw_episode(self._rngs[i], self.params, self._trajectories[i], dist, self.control_dt,
                                fixed_start=None if fixed is None else fixed[i])
            if d.robot_ranges:
                drawn[i] = ep.params
            if d.family is not None:
                self._set_reference(i, ep.trajectory)
            starts[i] = ep.start
            self._push_k[i], self._push_impulse[i] = ep.push_step, ep.push_impulse
        if drawn:  # one call: each set_params re-derives the batch's parameter arrays
            self.sim.set_params(list(drawn), list(drawn.values()))
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[rows] = True
        self.sim.reset(starts, mask=mask)
        state = self.sim.state()
        self._state[mask] = state[mask]
        self._prev_action[mask] = 0.0
        self._k[mask] = 0
        ref0 = self._ref[self._rows, 0]
        ahead0 = self._ahead()
        self.observation_builder.reset(state, ref0, mask=mask, ahead=ahead0)
        if self._noisy is not None:
            measured = state + self._noise_std * self._step_rng.standard_normal(state.shape)
            self._noisy.reset(measured, ref0, mask=mask, ahead=ahead0)
            if self._measured is None or len(rows) == self.num_envs:
                self._measured = measured
            else:
                self._measured[mask] = measured[mask]  # the other robots keep this step's measurement

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if options:
            unknown = set(options) - {"state"}
            if unknown:
                raise ValueError(f"EWIPVectorEnv.reset: unknown option(s) {sorted(unknown)}; the only option is 'state'")
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset: {len(seeds)} seeds for {self.num_envs} envs")
            self._rngs = [np.random.default_rng(s) for s in seeds]
            self._step_rng = np.random.default_rng(None if seeds[0] is None else seeds[0] + 10_000_019)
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
        obs = self._noisy.current if self._noisy is not None else self.observation_builder.current
        return obs.astype(np.float32)

    def _reset_info(self, rows: np.ndarray | None = None) -> dict[str, Any]:
        ref = self._ref[self._rows, 0]
        return {"time": np.zeros(self.num_envs), "reference": ref, "tracking_error_x": ref[:, 0] - self._state[:, 0],
                "tracking_error_z": ref[:, 1] - self._state[:, 1], "state": self._state.copy(),
                "action_scale": np.broadcast_to(self._scale, (self.num_envs, 2)),
                "physics_error": np.zeros(self.num_envs, dtype=bool),
                "model_invalid": np.zeros(self.num_envs, dtype=bool)}

    # ------------------------------------------------------------------- step
    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"EWIPVectorEnv.step: actions must have shape ({self.num_envs}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("EWIPVectorEnv.step: actions must be finite (NaN or inf)")
        a = np.clip(a, -1.0, 1.0)
        restart = self._done.copy() if self.autoreset_mode is AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, bool)
        if self._disturbances.pushes:
            pushed = (self._k == self._push_k) & ~restart
            if pushed.any():
                self.sim.apply_impulse_to_bob(np.where(pushed, self._push_impulse, 0.0))
        else:
            pushed = None
        physical = a * self._scale
        prev = self._state
        self.sim.step(physical[:, 0], physical[:, 1], self.n_substeps)
        self._k += 1
        state = self.sim.state()
        k = np.minimum(self._k, self._max_steps)
        ref, ref_vel = self._ref[self._rows, k], self._ref_vel[self._rows, k]

        broken = task.diverged(state)
        if broken.any():
            state[broken] = prev[broken]  # keep the last finite state, as EWIPEnv keeps its last observation
        reward, terminated, info, invalid = task.step_outcome(
            self.reward_fn, state, prev, a, self._prev_action, ref, ref_vel,
            np.asarray(self.sim.model_invalid, dtype=bool), broken, self.max_abs_theta, self.max_abs_x)
        self._prev_action = a
        truncated = ~terminated & (self._k >= self._max_steps)
        self._state = state
        ahead = self._ahead()
        self.observation_builder.step(state, ref, ahead=ahead)
        if self._noisy is not None:
            self._measured = state + self._noise_std * self._step_rng.standard_normal(state.shape)
            self._noisy.step(self._measured, ref, ahead=ahead)
        info.update(tracking_error_x=ref[:, 0] - state[:, 0], tracking_error_z=ref[:, 1] - state[:, 1],
                    time=self._k * self.control_dt, reference=ref, action_physical=physical,
                    state=state.copy(), physics_error=broken, model_invalid=invalid)
        if self._noisy is not None:
            info["observed_state"] = self._measured.copy()
        if pushed is not None:
            info["push"] = np.where(pushed, self._push_impulse, 0.0)
        info = {key: np.full(self.num_envs, value) if np.ndim(value) == 0 else np.asarray(value)
                for key, value in info.items()}
        terms = [k for k in info if k.startswith("cost_") or k in ("reward_alive", "reward_precision")]
        if broken.any():  # as EWIPEnv._physics_error: NaN errors (step_outcome zeroed the cost terms)
            for key in ("tracking_error_x", "tracking_error_z"):
                info[key] = np.where(broken, np.nan, info[key])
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
                if self._noisy is not None:
                    info["observed_state"] = self._measured.copy()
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
