"""The E-WIP task on the analytic backend in JAX: N robots as one pure, jittable function.

:class:`JaxEWIPEnv` is the third backend of the one task, on the numpy envs' own definitions, each
written once over an array namespace: the observation, the reward, the fall, the start and the validity
rules (:mod:`ewip_bullet.task`); the reference (the waypoints' interpolation and
:func:`~ewip_bullet.trajectory.waypoint_reference`, at the control instants, held at
:func:`~ewip_bullet.task.control_steps`); the robot's constants, its rolling state and a control step's
physics with the push and the joint clamps (:func:`~ewip_bullet.robots.ewip.analytic.robot_constants`,
:func:`~ewip_bullet.robots.ewip.analytic.rolling_state`, :func:`~ewip_bullet.robots.ewip.analytic.integrate`,
on the sympy model lambdified to ``jax.numpy``); the push's step (:func:`~ewip_bullet.task.control_step_at`)
and the robot bank's draws (:meth:`~ewip_bullet.envs.disturbances.Disturbances.draw_robot`). It takes an
:class:`~ewip_bullet.envs.spec.EnvSpec` (or the keywords that build one, as
:class:`~ewip_bullet.envs.vector.EWIPVectorEnv`) and steps like that env with
``autoreset_mode="same_step"``: a robot whose episode ended starts its next one within the same step,
``info["final_obs"]`` holding its last observation.

The step is written for one robot and vmapped over the batch, as MuJoCo Playground's envs are; each robot
carries its own random key, from which its episodes, its sensor noise and its autoreset are drawn.

Functional, as gymnax / Brax envs are::

    env = JaxEWIPEnv(num_envs=1024, control_dt=0.01, error_history=6)
    state, obs = env.reset(jax.random.key(0))
    state, obs, reward, terminated, truncated, info = jax.jit(env.step)(state, action)

=========================  ==========================================================================
disturbance                how it is drawn here (the definitions are those of the numpy env)
=========================  ==========================================================================
``start_states``           :meth:`StartDistribution.from_uniform` on JAX uniforms, per robot
``reference_sampler``      a bank of ``bank_size`` references drawn once by
                           :meth:`ReferenceFamily.sample` (numpy, from ``bank_seed``), kept as
                           waypoints; each episode picks one, or with ``paper_probability`` the
                           paper trajectory of its robot
``robot_randomization``    a bank of ``bank_size`` robots drawn once as :class:`EWIPParams`
                           (derived constants included); each episode picks one
``push``                   time, magnitude, sign and occurrence drawn per episode, as the numpy env
``observation_noise``      Gaussian noise on the measured state each step; the observation is
                           rebuilt from it by the same :class:`~ewip_bullet.task.Observation`
=========================  ==========================================================================

The banks are the one approximation: a finite sample of the numpy env's distributions (robot
i's reference is drawn for robot i, so their pairing is kept). Arrays take JAX's default float
type: float32, or float64 under ``JAX_ENABLE_X64=1`` (the parity tests use it).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

import numpy as np
from gymnasium import spaces

from .. import schema, task
from ..limits import MAX_BANK, MAX_ROBOTS
from ..robots.ewip.analytic import compiled_model, integrate, robot_constants, rolling_state
from ..robots.ewip.model import param_values
from ..robots.ewip.params import EWIPParams
from ..task import Observation, Reward
from ..trajectory import Trajectory, paper_trajectory, waypoint_reference
from .spec import EnvSpec

__all__ = ["JaxEWIPEnv", "EnvState"]

class EnvState(NamedTuple):
    """The robots' state (a pytree): one robot's leaves, stacked with a leading axis of N by the vmaps."""

    q: Any              # (6,): x, θ, l, ẋ, θ̇, l̇
    phi_offset: Any     # (): φ − x / R_w
    state: Any          # (10,): the last (finite) 10-state
    k: Any              # () int: control steps since the episode's start
    ref: Any            # () int: index into the reference bank
    robot: Any          # () int: index into the robot bank
    obs: Any            # (dim,): the true observation
    obs_noisy: Any      # (dim,): the observation from the noisy measurement (== obs without noise)
    prev_action: Any    # (2,)
    push_k: Any         # () int: the control step of the episode's push (−1: none)
    push_impulse: Any   # ()
    key: Any            # the robot's own random key


def _waypoints(trajectory: Trajectory, width: int) -> np.ndarray:
    """``(width, 3)`` waypoints, padded by holding the last one (1 s apart, so times stay increasing)."""
    w = np.stack([trajectory.times, trajectory.x, trajectory.z], axis=1)
    if len(w) > width:
        raise ValueError(f"a reference of {len(w)} waypoints; the bank holds {width}")
    pad = np.repeat(w[-1:], width - len(w), axis=0)
    pad[:, 0] += np.arange(1, width - len(w) + 1)
    return np.concatenate([w, pad])


class JaxEWIPEnv:
    """N E-WIP robots in JAX (see the module docstring). ``spec`` (an :class:`~ewip_bullet.envs.spec.EnvSpec`)
    or the keyword arguments that build one, as :class:`EWIPVectorEnv`'s; and:

    Args:
        bank_size: robots and references drawn once for ``robot_randomization`` / ``reference_sampler``.
        bank_seed: the numpy seed of those draws.
    """

    #: The reward terms in ``info`` whose episode sums a run logs, and the error whose RMS it keeps.
    reward_terms = task.LOGGED_REWARD_TERMS
    episode_error = "tracking_error_x"
    action_dim = 2

    def __init__(self, num_envs: int = 1, spec: EnvSpec | None = None, *, bank_size: int = 1024, bank_seed: int = 0,
                 **kwargs: Any) -> None:
        import jax.numpy as jnp

        spec = EnvSpec.resolve(spec, kwargs, "JaxEWIPEnv", backend="analytic")
        if spec.backend != "analytic":
            raise ValueError(f"the JAX env runs the analytic model only, got backend={spec.backend!r}")
        bank_size = schema.number(bank_size, "bank_size", integer=True, lo=1, hi=MAX_BANK)
        num_envs = schema.number(num_envs, "num_envs", integer=True, lo=1, hi=MAX_ROBOTS)   # 2.7 robots: refused
        #: The env's settings and disturbances.
        self.env_spec = spec
        self.num_envs = num_envs
        params, trajectory = spec.params, spec.trajectory
        self.params, self.trajectory = params, trajectory
        self.control_dt, self.physics_dt, self.n_substeps = spec.control_dt, spec.physics_dt, spec.n_substeps
        self.max_abs_theta, self.max_abs_x = spec.max_abs_theta, spec.max_abs_x
        self.reward_fn: Reward = spec.reward
        self.observation_builder: Observation = spec.new_observation()
        self.observation_dim = self.observation_builder.dim
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (spec.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_scale = spec.action_scale
        self.action_filter = spec.action_low_pass
        self.start = spec.episode_start()
        d = spec.new_disturbances()
        self.push = ({"impulse": d.push_impulse, "time": d.push_time, "probability": d.push_probability}
                     if d.pushes else None)
        self.noise_std = None if d.noise_std is None else jnp.asarray(d.noise_std)
        self.paper_probability = d.paper_probability

        # The banks: robots, then for each its family reference and its paper trajectory.
        rng = np.random.default_rng(bank_seed)
        n_bank = bank_size if (d.robot_ranges or d.family is not None) else 1
        robots: list[EWIPParams] = []
        refs: list[Trajectory] = []
        for _ in range(n_bank):   # each robot, then its reference: the numpy env's draws, in its order
            robot, _ = d.draw_robot(rng, params)
            robots.append(robot)
            refs.append(d.family.sample(rng, robot) if d.family is not None else trajectory)
        if d.family is not None:
            refs += [paper_trajectory(r) for r in robots]
        self.sampled_references = d.family is not None
        self.bank_robots, self.bank_references = robots, refs
        width = max(len(r.times) for r in refs)
        wp = np.stack([_waypoints(r, width) for r in refs])
        self._wp_t, self._wp_x, self._wp_z = (jnp.asarray(wp[..., i]) for i in range(3))
        self._max_steps = jnp.asarray([task.control_steps(r, self.control_dt) for r in refs])
        self._durations = jnp.asarray([r.duration for r in refs])
        consts = [robot_constants(r) for r in robots]
        self._bank_c = {k: jnp.asarray([c[k] for c in consts]) for k in consts[0]}
        self._bank_pv = jnp.asarray([param_values(r) for r in robots])  # (B, 9)
        self._fns = compiled_model(None, "jax")
        self._scale = jnp.asarray(self.action_scale)

    # ------------------------------------------------------------ one robot
    def _reference_at(self, ref, k):
        """``(x_ref, z_ref)`` and ``(ẋ_ref, ż_ref)`` of bank reference ``ref`` at control step ``k``, as the
        numpy env's table (:func:`ewip_bullet.task.reference_table`): at min(k, max_steps)·control_dt."""
        import jax.numpy as jnp

        t = jnp.minimum(k, self._max_steps[ref]) * self.control_dt
        return waypoint_reference(jnp, t, self._wp_t[ref], self._wp_x[ref], self._wp_z[ref])

    def _ahead(self, ref, k):
        """The preview's x_ref values at step ``k`` (:meth:`Observation.preview_steps`, as the numpy env's)."""
        import jax.numpy as jnp

        if not self.observation_builder.preview:
            return None
        steps = self.observation_builder.preview_steps(k, self._max_steps[ref])
        position, _ = waypoint_reference(jnp, steps * self.control_dt, self._wp_t[ref], self._wp_x[ref],
                                         self._wp_z[ref])
        return position[..., 0]

    def _measure(self, key, state):
        import jax

        if self.noise_std is None:
            return state
        return state + self.noise_std * jax.random.normal(key, state.shape, state.dtype)

    def _new_episode(self, key) -> EnvState:
        """One robot's next episode, drawn from ``key``: robot, reference, start, push (the numpy env's order)."""
        import jax
        import jax.numpy as jnp

        # One threefry call for the whole episode (a CPU step pays per call, and every robot draws its
        # would-be next episode every step): the uniforms, then the robot's next key (and the start's noise
        # key), as a split would derive keys from bits. 24-bit uniforms in [0, 1), exact in float32 and 64.
        n_u = 10 if self.push is not None else 6
        n_key, impl = jax.random.key_data(key).shape[-1], jax.random.key_impl(key)
        bits = jax.random.bits(key, (n_u + n_key * (2 if self.noise_std is not None else 1),), jnp.uint32)
        r = (bits[:n_u] >> 8).astype(jnp.result_type(float)) * 2.0 ** -24
        next_key = jax.random.wrap_key_data(bits[n_u:n_u + n_key], impl=impl)
        n_robots = len(self.bank_robots)
        robot = jnp.minimum(jnp.floor(r[0] * n_robots).astype(jnp.int32), n_robots - 1)
        ref = robot
        if self.sampled_references:
            paper = r[1] < self.paper_probability
            ref = robot + jnp.where(paper, n_robots, 0)
        c = {k: v[robot] for k, v in self._bank_c.items()}
        u, u_l = 2.0 * r[2:5] - 1.0, 2.0 * r[5] - 1.0
        start = self.start.from_uniform(u, u_l, c["radius"], c["l_nominal"], c["l_lo"], c["l_hi"])
        q = jnp.stack([start[0], start[2], start[4], start[5], start[7], start[9]])
        phi_offset = start[3] - start[0] / c["radius"]
        state = rolling_state(jnp, tuple(q), phi_offset, c["radius"])
        push_k, push_impulse = jnp.int32(-1), 0.0 * phi_offset
        if self.push is not None:
            p = self.push
            if p["time"] is not None:
                when = p["time"][0] + (p["time"][1] - p["time"][0]) * r[6]
            else:
                when = 0.5 * self._durations[ref]
            size = p["impulse"][0] + (p["impulse"][1] - p["impulse"][0]) * r[7]
            sign = jnp.where(r[8] < 0.5, 1.0, -1.0)
            happens = r[9] < p["probability"]
            push_k = jnp.where(happens, task.control_step_at(when, self.control_dt), -1)
            push_impulse = size * sign
        k = jnp.int32(0)
        reference, _ = self._reference_at(ref, k)
        ahead = self._ahead(ref, k)
        obs = self.observation_builder.initial(state, reference, ahead)
        obs_noisy = obs if self.noise_std is None else self.observation_builder.initial(
            self._measure(jax.random.wrap_key_data(bits[n_u + n_key:], impl=impl), state), reference, ahead)
        return EnvState(q, phi_offset, state, k, ref, robot, obs, obs_noisy, jnp.zeros(2), push_k, push_impulse,
                        next_key)

    def _step_one(self, s: EnvState, action, any_push):
        """One control step of one robot; ``any_push`` (not per robot) says whether some robot is pushed now:
        then, as :class:`AnalyticSim`, every robot's first physics step runs the model with the bob force."""
        import jax
        import jax.numpy as jnp

        a = jnp.clip(action.astype(s.state.dtype), -1.0, 1.0)
        if self.action_filter is not None:   # as the numpy core: the robot gets the filtered action
            a = self.action_filter(a, s.prev_action)
        c = {k: v[s.robot] for k, v in self._bank_c.items()}
        physical = a * self._scale
        push = jnp.where(s.k == s.push_k, s.push_impulse, 0.0)   # over the first physics step of its control step
        q, invalid = integrate(jnp, self._fns, tuple(self._bank_pv[s.robot]), c, tuple(s.q), physical[0], physical[1],
                               (push, 0.0 * push), any_push, self.physics_dt, self.n_substeps, jnp.bool_(False))
        state = rolling_state(jnp, q, s.phi_offset, c["radius"])
        broken = task.diverged(state)
        state = jnp.where(broken, s.state, state)
        k = s.k + 1
        reference, ref_vel = self._reference_at(s.ref, k)
        reward, terminated, terms, invalid = task.step_outcome(
            self.reward_fn, state, s.state, a, s.prev_action, reference, ref_vel, invalid, broken,
            self.max_abs_theta, self.max_abs_x)
        truncated = ~terminated & (k >= self._max_steps[s.ref])
        ahead = self._ahead(s.ref, k)
        obs = self.observation_builder.advance(s.obs, state, reference, ahead)
        if self.noise_std is None:   # the key moves on only at a reset (the next episode's fold)
            key = k_reset = s.key
            obs_noisy = obs
        else:
            key, k_noise, k_reset = jax.random.split(s.key, 3)
            obs_noisy = self.observation_builder.advance(s.obs_noisy, self._measure(k_noise, state), reference, ahead)
        info = {**terms, "tracking_error_x": reference[0] - state[0], "state": state, "model_invalid": invalid,
                "physics_error": broken, "push": push, "final_obs": obs_noisy.astype(jnp.float32)}
        stepped = EnvState(jnp.stack(q), s.phi_offset, state, k, s.ref, s.robot, obs, obs_noisy, a,
                           s.push_k, s.push_impulse, None)
        # The autoreset (same step): a robot whose episode ended starts its next, drawn from its own key.
        done = terminated | truncated
        fresh = self._new_episode(k_reset)
        key = jax.random.wrap_key_data(jnp.where(done, jax.random.key_data(fresh.key), jax.random.key_data(key)))
        fresh = fresh._replace(key=None)   # None: a key is no array to select (its data is, above)
        new = jax.tree.map(lambda f, o: jnp.where(done, f, o), fresh, stepped)._replace(key=key)
        return new, new.obs_noisy.astype(jnp.float32), reward, terminated, truncated, info

    # ------------------------------------------------------------ the batch
    def reset(self, key):
        """New episodes for all robots: ``(state, obs)``."""
        import jax
        import jax.numpy as jnp

        s = jax.vmap(self._new_episode)(jax.random.split(key, self.num_envs))
        return s, s.obs_noisy.astype(jnp.float32)

    def step(self, s: EnvState, action):
        """One control step of all robots (actions ``(N, 2)`` in [-1, 1], clipped): the one-robot step, vmapped.
        Returns ``(state, obs, reward, terminated, truncated, info)``; ``info`` holds the reward terms,
        ``tracking_error_x``, ``state``, ``model_invalid``, ``physics_error``, ``push`` and ``final_obs``."""
        import jax
        import jax.numpy as jnp

        any_push = jnp.any((s.k == s.push_k) & (s.push_impulse != 0.0))
        return jax.vmap(self._step_one, in_axes=(0, 0, None))(s, action, any_push)
