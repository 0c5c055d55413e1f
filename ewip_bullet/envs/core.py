"""The task's one core: the episodes of one robot or a batch, on a physics backend, for every robot.

Every env runs this class. :class:`~ewip_bullet.envs.vector.EWIPVectorEnv` runs it for N planar robots on
arrays with a leading batch axis ``(N, …)``; :class:`~ewip_bullet.envs.ewip_env.EWIPEnv` (the planar robot)
and :class:`~ewip_bullet.envs.ewip2_env.EWIP2VelocityEnv` (the two-wheeled one) run it for one robot, on the
same arrays without that axis (where the planar definitions take their float fast paths: the batch code at
N = 1 costs ~6x more per step than PyBullet's own overhead). What an episode is, is written here once:

- the reference, tabulated at the control instants and held at its end point;
- the episode's draws (robot, reference, start, push: :class:`~.disturbances.Disturbances`) and
  the push at its control step;
- the action's scale, the physics step, the observation and, with sensor noise, the observation of the
  measured state;
- the step's ``info`` entries.

What differs between robots is the robot's :class:`TaskDefinition` (its state and action lengths, what it
tracks, when it has blown up, its validity rules and reward): :class:`ewip_bullet.task.PlanarTracking` for
the planar robot's trajectories, :class:`ewip_bullet.robots.ewip2.task.VelocityTracking` for the two-wheeled
robot's velocity commands, each with its own observation builder.

The envs keep only their API: Gymnasium's single-env types and the simulation's lifetime, or the batch's
autoreset (:class:`EWIPVectorEnv`).

A backend (:class:`Backend`) steps the robots' physics: :class:`ewip_bullet.robots.ewip.analytic.AnalyticSim`
for a batch; :class:`PyBulletBackend` (an :class:`ewip_bullet.robots.ewip.sim.EWIPSim`) or
:class:`AnalyticRobot` (an ``AnalyticSim`` of one) for one robot, as upkie's envs put their
spine, Bullet or mock backends behind one interface (the two-wheeled robot's: :mod:`ewip_bullet.envs.ewip2_env`).
The JAX env (:mod:`ewip_bullet.envs.jax_env`) runs the same :mod:`ewip_bullet.task` definitions inside one
jitted program.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, Sequence

import numpy as np

from .. import task
from ..trajectory import Trajectory
from .disturbances import Disturbances, Episode

__all__ = ["Backend", "TaskDefinition", "PyBulletBackend", "MuJoCoBackend", "AnalyticRobot", "AnalyticBatch",
           "TaskCore"]


class Backend(Protocol):
    """The physics of one robot (arrays without a batch axis) or of N (a leading axis ``N``)."""

    def reset(self, states: np.ndarray, mask: np.ndarray | None = None) -> Any:
        """Set the robots' states (only the ``mask`` rows of a batch)."""

    def step(self, inputs, n_substeps: int) -> None:
        """Hold the physical inputs (one robot: a tuple of floats; a batch: ``(N, inputs)``, e.g. ``(tau, f_in)``
        [N·m, N] for the planar robot) for ``n_substeps`` physics steps."""

    def state(self) -> np.ndarray:
        """The state(s), a new float64 array."""

    def apply_impulse_to_bob(self, impulse) -> None:
        """A horizontal impulse [N·s] on each robot's top mass (the planar bob; the two-wheeled body), over
        the next physics step."""

    def model_invalid(self) -> Any:
        """Whether each robot's model stopped holding in the last step (the analytic no-slip model)."""

    def close(self) -> None:
        """Release the simulation."""


class TaskDefinition(Protocol):
    """A robot's task as the core reads it: what the robot's package defines, and the core does not
    (:class:`ewip_bullet.task.PlanarTracking`, :class:`ewip_bullet.robots.ewip2.task.VelocityTracking`).
    Every method works on one robot (no batch axis) or a batch, in numpy."""

    state_dim: int       # the backend's state length
    action_dim: int      # the normalized action's length
    reference_dim: int   # what is tracked: (x_ref, z_ref); (v, omega, h)
    #: ``info`` names of the tracking errors ``reference − tracked(state)``, in the reference's order.
    error_names: tuple[str, ...]

    def control_steps(self, reference: Any, control_dt: float) -> int:
        """The control steps of an episode on ``reference`` (a trajectory, a command schedule)."""

    def reference_table(self, reference: Any, control_dt: float, rows: int) -> tuple[np.ndarray, np.ndarray]:
        """``reference`` and its rate at t_k = k·control_dt, k < rows: ``(rows, reference_dim)`` each."""

    def tracked(self, state: np.ndarray) -> np.ndarray:
        """What the reference prescribes, read off the state(s): ``(…, reference_dim)``."""

    def diverged(self, state):
        """Whether each state has blown up (non-finite, or speeds no actuator could produce)."""

    def outcome(self, state, prev_state, action, prev_action, reference, ref_velocity, model_invalid, broken):
        """``(reward, terminated, terms, invalid)`` of the step(s): the validity rules and the reward."""


class PyBulletBackend:
    """One robot in PyBullet: an :class:`~ewip_bullet.robots.ewip.sim.EWIPSim` behind :class:`Backend`."""

    def __init__(self, sim) -> None:
        self.sim = sim

    def reset(self, states, mask=None):
        return self.sim.reset(states)

    def step(self, inputs, n_substeps: int) -> None:
        tau, f_in = inputs
        self.sim.step(float(tau), float(f_in), n_substeps)

    def state(self) -> np.ndarray:
        return self.sim.state()

    def apply_impulse_to_bob(self, impulse) -> None:
        self.sim.apply_impulse_to_bob(float(impulse))

    def model_invalid(self) -> bool:
        return False   # PyBullet simulates contact itself: no model assumption can break

    def close(self) -> None:
        self.sim.close()


class MuJoCoBackend(PyBulletBackend):
    """One robot in MuJoCo: a :class:`~ewip_bullet.robots.ewip.mujoco_sim.MuJoCoSim` (the same URDF, the same
    interface as :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`) behind :class:`Backend`."""

    def model_invalid(self) -> bool:
        return False   # MuJoCo simulates contact itself, as PyBullet does


class AnalyticRobot:
    """One robot on the analytic model: an :class:`~ewip_bullet.robots.ewip.analytic.AnalyticSim` of one, without
    its batch axis."""

    def __init__(self, sim) -> None:
        if sim.num_envs != 1:
            raise ValueError(f"AnalyticRobot: a sim of one robot, got num_envs={sim.num_envs}")
        self.sim = sim

    def reset(self, states, mask=None):
        return self.sim.reset(np.asarray(states, dtype=float)[None])[0]

    def step(self, inputs, n_substeps: int) -> None:
        tau, f_in = inputs
        self.sim.step(np.array([tau], dtype=float), np.array([f_in], dtype=float), n_substeps)

    def state(self) -> np.ndarray:
        return self.sim.state()[0]

    def apply_impulse_to_bob(self, impulse) -> None:
        self.sim.apply_impulse_to_bob(np.array([impulse], dtype=float))

    def model_invalid(self) -> bool:
        return bool(self.sim.model_invalid[0])

    def close(self) -> None:
        self.sim.close()


class AnalyticBatch:
    """N robots on the analytic model: :class:`~ewip_bullet.robots.ewip.analytic.AnalyticSim`'s own methods, with
    ``model_invalid`` read as a call, as :class:`Backend` has it."""

    def __init__(self, sim) -> None:
        self.sim = sim
        self.reset, self.state = sim.reset, sim.state
        self.apply_impulse_to_bob, self.close = sim.apply_impulse_to_bob, sim.close

    def step(self, inputs: np.ndarray, n_substeps: int) -> None:
        tau, f_in = inputs.T
        self.sim.step(tau, f_in, n_substeps)

    def model_invalid(self) -> np.ndarray:
        return np.asarray(self.sim.model_invalid, dtype=bool)


class TaskCore:
    """The episodes of ``num_envs`` robots (``None``: one robot, arrays without the batch axis).

    The env sets :attr:`backend`, and a generator for the sensor noise (:attr:`noise_rng`) when
    :attr:`disturbances` has one. An episode starts with :meth:`draw` (its draws, from the robot's
    generator) and :meth:`begin` (after the env has built that robot); :meth:`step` steps the batch.
    """

    def __init__(self, num_envs: int | None, *, definition: TaskDefinition, trajectory: Trajectory, control_dt: float,
                 n_substeps: int, observation: Any, action_scale: Sequence[float],
                 action_filter: "task.ActionFilter | None" = None) -> None:
        """``definition`` is the robot's task (:class:`TaskDefinition`); ``trajectory`` its first reference
        (a :class:`~ewip_bullet.trajectory.Trajectory` for the planar robot, a command schedule for the
        two-wheeled one); ``observation`` its observation builder (``reset``, ``step``, ``current``,
        ``preview``, ``like``); ``action_scale`` the physical input of a normalized action of 1."""
        self.batched = num_envs is not None
        n = int(num_envs) if self.batched else 1
        self.num_envs = n
        self.backend: Backend | None = None
        self.definition = definition
        self.control_dt, self.n_substeps = float(control_dt), int(n_substeps)
        self.observation = observation
        self.scale = np.array(action_scale, dtype=float)
        if self.scale.shape != (definition.action_dim,):
            raise ValueError(f"TaskCore: action_scale needs {definition.action_dim} entries, got {self.scale.shape}")
        self.action_filter = action_filter   # None: the robot gets the action as given
        self.disturbances = Disturbances()   # what the wrappers (or ``disturbances=``) randomize
        self.noise_rng: np.random.Generator | None = None
        self._noisy: Any = None   # the observation of the measured state, with sensor noise
        self.measured: np.ndarray | None = None
        self.trajectories: list[Trajectory] = [trajectory] * n
        dims, n_ref, n_act = definition.state_dim, definition.reference_dim, definition.action_dim
        if self.batched:
            self.rows = np.arange(n)
            self.ref, self.ref_vel = np.zeros((n, 1, n_ref)), np.zeros((n, 1, n_ref))
            self.max_steps = np.ones(n, dtype=np.int64)
            self.k = np.zeros(n, dtype=np.int64)
            self.state, self.prev_action = np.zeros((n, dims)), np.zeros((n, n_act))
            self.push_k, self.push_impulse = np.full(n, -1, dtype=np.int64), np.zeros(n)
        else:
            self.rows = None
            self.max_steps, self.k, self.push_k, self.push_impulse = 1, 0, -1, 0.0
            self.state, self.prev_action = np.zeros(dims), np.zeros(n_act)
        for i in range(n):
            self.set_reference(i, trajectory)

    # ------------------------------------------------------------ reference
    def set_reference(self, i: int, trajectory: Trajectory) -> None:
        """Tabulate robot ``i``'s reference at its control instants t_k = k·control_dt, k = 0 … its last
        step (then held: a batch pads the shorter references with their end point)."""
        definition = self.definition
        steps = definition.control_steps(trajectory, self.control_dt)
        self.trajectories[i] = trajectory
        if not self.batched:
            self.ref, self.ref_vel = definition.reference_table(trajectory, self.control_dt, steps + 1)
            self.max_steps = steps
            return
        if steps + 1 > self.ref.shape[1]:
            grow = steps + 1 - self.ref.shape[1]
            self.ref = np.concatenate([self.ref, np.repeat(self.ref[:, -1:], grow, axis=1)], axis=1)
            self.ref_vel = np.concatenate([self.ref_vel, np.zeros((self.num_envs, grow, definition.reference_dim))],
                                          axis=1)
        self.ref[i], self.ref_vel[i] = definition.reference_table(trajectory, self.control_dt, self.ref.shape[1])
        self.max_steps[i] = steps

    def reference_at(self, k) -> tuple[np.ndarray, np.ndarray]:
        """Each robot's ``(x_ref, z_ref)`` and its velocity at control step(s) ``k`` (clamped at the end)."""
        if not self.batched:
            k = k if k <= self.max_steps else self.max_steps
            return self.ref[k], self.ref_vel[k]
        k = np.minimum(k, self.max_steps)
        return self.ref[self.rows, k], self.ref_vel[self.rows, k]

    def ahead(self):
        """Each robot's reference-preview x values at its current step (None without a preview)."""
        if not self.observation.preview:
            return None
        return self.observation.ahead_from_table(self.ref[..., 0], self.k, self.max_steps)

    # --------------------------------------------------------------- episodes
    def draw(self, rng: np.random.Generator, i: int, params, start, fixed_start=None) -> Episode:
        """Robot ``i``'s next episode, drawn from ``rng`` (:meth:`Disturbances.draw_episode`): ``params``
        is its nominal build, ``start`` the start distribution (``fixed_start`` replaces its draw)."""
        return self.disturbances.draw_episode(rng, params, self.trajectories[i], start, self.control_dt,
                                              fixed_start=fixed_start)

    def begin(self, episodes: dict[int, Episode]) -> None:
        """Start the drawn episodes (robot -> :class:`Episode`) on the backend, whose robots the env has
        built as they were drawn: the references, the pushes, the starts, the first observations."""
        d = self.disturbances
        if not self.batched:
            (ep,) = episodes.values()
            if d.family is not None:
                self.set_reference(0, ep.trajectory)
            self.push_k, self.push_impulse = ep.push_step, ep.push_impulse
            self.backend.reset(ep.start)
            self.state = self.backend.state()
            self.k, self.prev_action = 0, np.zeros(self.definition.action_dim)
            mask = None
        else:
            starts = self.backend.state()
            for i, ep in episodes.items():
                if d.family is not None:
                    self.set_reference(i, ep.trajectory)
                starts[i] = ep.start
                self.push_k[i], self.push_impulse[i] = ep.push_step, ep.push_impulse
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[list(episodes)] = True
            self.backend.reset(starts, mask=mask)
            state = self.backend.state()
            self.state[mask] = state[mask]
            self.prev_action[mask] = 0.0
            self.k[mask] = 0
        ref, _ = self.reference_at(0)
        ahead = self.ahead()
        self.observation.reset(self.state, ref, mask=mask, ahead=ahead)
        if d.noise_std is not None:
            if self._noisy is None:
                self._noisy = self.observation.like()
            measured = self.state + d.noise_std * self.noise_rng.standard_normal(self.state.shape)
            self._noisy.reset(measured, ref, mask=mask, ahead=ahead)
            if mask is None or self.measured is None or mask.all():
                self.measured = measured
            else:
                self.measured[mask] = measured[mask]   # the other robots keep this step's measurement

    def first_info(self) -> dict[str, Any]:
        """``info`` of the episodes' first observations (each robot's, at its step 0)."""
        ref, _ = self.reference_at(0)
        error = ref - self.definition.tracked(self.state)
        info = {"time": 0.0 * self.state[..., 0], "reference": ref,
                **{name: error[..., j] for j, name in enumerate(self.definition.error_names)},
                "state": self.state.copy(), "physics_error": np.zeros(self.state.shape[:-1], dtype=bool),
                "model_invalid": np.zeros(self.state.shape[:-1], dtype=bool)}
        if self.disturbances.noise_std is not None:
            info["observed_state"] = self.measured.copy()
        return info

    @property
    def obs(self) -> np.ndarray:
        """The current observation (float64, the builder's buffer): of the measured state with noise."""
        return (self._noisy if self._noisy is not None and self.disturbances.noise_std is not None
                else self.observation).current

    # ------------------------------------------------------------------ step
    def step(self, action: np.ndarray, skip=None):
        """One control step of every robot under the normalised, clipped ``action`` (``(…, action_dim)``).
        ``skip`` (a batch's bool mask) marks robots whose step is a restart: they get no push. With an
        :attr:`action_filter` the robot (and the reward) gets the filtered action.

        Returns ``(reward, terminated, truncated, info)``; ``info`` holds the reward terms, the
        tracking errors (the definition's ``error_names``; NaN where the physics broke), ``time``, ``reference``, ``action_physical``,
        ``state`` (the last finite one where the physics broke), ``physics_error``, ``model_invalid``
        and, with a push or sensor noise, ``push`` and ``observed_state``.
        """
        backend, d = self.backend, self.disturbances
        pushed = None
        if d.pushes:
            pushed = self.k == self.push_k
            if skip is not None:
                pushed = pushed & ~skip
            if np.any(pushed):   # the episode's push, over the first physics step of this control step
                backend.apply_impulse_to_bob(np.where(pushed, self.push_impulse, 0.0))
        if self.action_filter is not None:   # the robot gets the filtered action; prev_action is the filter's state
            action = self.action_filter(action, self.prev_action)
        physical = action * self.scale
        if not self.batched:
            physical = tuple(physical.tolist())   # one robot: Python floats
        prev = self.state
        backend.step(physical, self.n_substeps)
        self.k = self.k + 1
        state = backend.state()
        ref, ref_vel = self.reference_at(self.k)

        definition = self.definition
        broken = definition.diverged(state)   # NaN, inf, or speeds no actuator could produce
        if not self.batched:
            if broken:
                state = prev   # keep the last finite state (and below, the last observation)
        elif broken.any():
            state[broken] = prev[broken]
        reward, terminated, info, invalid = definition.outcome(
            state, prev, action, self.prev_action, ref, ref_vel, backend.model_invalid(), broken)
        self.prev_action = action
        self.state = state
        ahead = self.ahead()
        self._advance(self.observation, state, ref, ahead, broken)
        noisy = d.noise_std is not None
        if noisy and (self.batched or not broken):
            self.measured = state + d.noise_std * self.noise_rng.standard_normal(state.shape)
            self._advance(self._noisy, self.measured, ref, ahead, broken)
        if not self.batched:   # one robot: Python floats and tuples, as Gymnasium's one-env info has them
            truncated = not terminated and self.k >= self.max_steps
            errors = (math.nan,) * len(ref) if broken else (ref - definition.tracked(state)).tolist()
            ref = tuple(ref.tolist())
        else:
            truncated = ~terminated & (self.k >= self.max_steps)
            error = ref - definition.tracked(state)
            if broken.any():
                error[broken] = np.nan
            errors = [error[..., j] for j in range(error.shape[-1])]
        info.update(zip(definition.error_names, errors))
        info.update(time=self.k * self.control_dt,
                    reference=ref, action_physical=physical, state=state.copy(), physics_error=broken,
                    model_invalid=invalid)
        if noisy:
            info["observed_state"] = self.measured.copy()
        if pushed is not None:
            info["push"] = np.where(pushed, self.push_impulse, 0.0) if self.batched else \
                (self.push_impulse if pushed else 0.0)
        return reward, terminated, truncated, info

    def _advance(self, builder: Any, state, ref, ahead, broken) -> None:
        """Age the observation by one step; where the physics broke it stays the last finite one."""
        if not self.batched:
            if not broken:
                builder.step(state, ref, ahead=ahead)
            return
        keep = builder.current[broken] if broken.any() else None
        builder.step(state, ref, ahead=ahead)
        if keep is not None:
            builder.current[broken] = keep

    def close(self) -> None:
        if self.backend is not None:
            self.backend.close()
