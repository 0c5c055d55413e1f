"""The E-WIP task on the analytic backend in JAX: N robots as one pure, jittable function.

:class:`JaxEWIPEnv` is the third backend of the one task: the observation, the reward, the fall,
the start and the validity rules are :mod:`ewip_bullet.task`'s own functions (written over an
array namespace), and the dynamics are :func:`ewip_bullet.analytic.substep` on the sympy model
lambdified to ``jax.numpy`` (:func:`ewip_bullet.analytic._compiled`). It takes
:class:`~ewip_bullet.envs.vector.EWIPVectorEnv`'s arguments (checked by building one) and steps like
it with ``autoreset_mode="same_step"``: a robot whose episode ended starts its next one within the
same step, ``info["final_obs"]`` holding its last observation.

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

from .. import checks, task
from ..limits import MAX_BANK, MAX_ROBOTS
from ..analytic import _THETA_LIMIT, _compiled, substep
from ..model import _param_values
from ..params import EWIPParams
from ..task import Observation, Reward
from ..trajectory import PAPER_TRAJECTORY, Trajectory, paper_trajectory

__all__ = ["JaxEWIPEnv", "EnvState"]

class EnvState(NamedTuple):
    """The batch's state (a pytree; every leaf has N rows)."""

    q: Any              # (N, 6): x, θ, l, ẋ, θ̇, l̇
    phi_offset: Any     # (N,): φ − x / R_w
    state: Any          # (N, 10): the last (finite) 10-state
    k: Any              # (N,) int: control steps since the episode's start
    ref: Any            # (N,) int: index into the reference bank
    robot: Any          # (N,) int: index into the robot bank
    obs: Any            # (N, dim): the true observation
    obs_noisy: Any      # (N, dim): the observation from the noisy measurement (== obs without noise)
    prev_action: Any    # (N, 2)
    push_k: Any         # (N,) int: the control step of the episode's push (−1: none)
    push_impulse: Any   # (N,)
    key: Any


def _robot_constants(p: EWIPParams) -> dict[str, float]:
    return {"radius": p.wheel_radius, "mu": p.ground_friction, "l_lo": p.link_length_min, "l_hi": p.link_length_max,
            "g_total": p.total_mass * p.gravity, "m_p": p.bob_mass, "c_r": 0.5 * p.rod_mass * p.rod_length,
            "friction_acc": p.wheel_inertia / p.wheel_radius ** 2, "tau_max": p.tau_max, "f_in_max": p.f_in_max,
            "l_nominal": p.link_length_nominal}


def _waypoints(trajectory: Trajectory, width: int) -> np.ndarray:
    """``(width, 3)`` waypoints, padded by holding the last one (1 s apart, so times stay increasing)."""
    w = np.stack([trajectory.times, trajectory.x, trajectory.z], axis=1)
    if len(w) > width:
        raise ValueError(f"a reference of {len(w)} waypoints; the bank holds {width}")
    pad = np.repeat(w[-1:], width - len(w), axis=0)
    pad[:, 0] += np.arange(1, width - len(w) + 1)
    return np.concatenate([w, pad])


class JaxEWIPEnv:
    """N E-WIP robots in JAX (see the module docstring). Arguments are :class:`EWIPVectorEnv`'s, plus:

    Args:
        bank_size: robots and references drawn once for ``robot_randomization`` / ``reference_sampler``.
        bank_seed: the numpy seed of those draws.
    """

    def __init__(self, num_envs: int = 1, *, params: EWIPParams = EWIPParams(), trajectory: Trajectory = PAPER_TRAJECTORY,
                 disturbances: Sequence[dict[str, Any]] | None = None, bank_size: int = 1024, bank_seed: int = 0,
                 **kwargs: Any) -> None:
        import jax.numpy as jnp

        from .vector import EWIPVectorEnv

        bank_size = checks.number(bank_size, "bank_size", integer=True, lo=1, hi=MAX_BANK)
        num_envs = checks.number(num_envs, "num_envs", integer=True, lo=1, hi=MAX_ROBOTS)   # 2.7 robots: refused
        # The numpy vector env checks every argument, with its messages, and parses the disturbances.
        probe = EWIPVectorEnv(1, params=params, trajectory=trajectory, disturbances=disturbances, **kwargs)
        self.num_envs = num_envs
        self.params, self.trajectory = params, trajectory
        self.control_dt, self.physics_dt, self.n_substeps = probe.control_dt, probe.physics_dt, probe.n_substeps
        self.max_abs_theta, self.max_abs_x = probe.max_abs_theta, probe.max_abs_x
        self.reward_fn: Reward = probe.reward_fn
        self.observation_builder: Observation = probe.observation_builder
        self.observation_dim = self.observation_builder.dim
        self.single_observation_space, self.single_action_space = probe.single_observation_space, probe.single_action_space
        self.action_scale = probe.action_scale
        self.action_filter = probe.action_filter
        self.start = (probe._start_override or probe.start).scaled(probe.reset_noise_scale)
        d = probe.core.disturbances   # the disturbances, as the single env's wrappers read them
        self.push = ({"impulse": d.push_impulse, "time": d.push_time, "probability": d.push_probability}
                     if d.pushes else None)
        self.noise_std = None if d.noise_std is None else jnp.asarray(d.noise_std)
        family, self.paper_probability = d.family, d.paper_probability
        ranges, relative = d.robot_ranges, d.relative
        probe.close()

        # The banks: robots, then for each its family reference and its paper trajectory.
        rng = np.random.default_rng(bank_seed)
        n_bank = bank_size if (ranges or family is not None) else 1
        robots: list[EWIPParams] = []
        refs: list[Trajectory] = []
        for _ in range(n_bank):
            robot = params
            if ranges:
                robot = params.replace(**{k: (getattr(params, k) * rng.uniform(lo, hi) if relative else rng.uniform(lo, hi))
                                          for k, (lo, hi) in ranges.items()})
            robots.append(robot)
            refs.append(family.sample(rng, robot) if family is not None else trajectory)
        if family is not None:
            refs += [paper_trajectory(r) for r in robots]
        self.sampled_references = family is not None
        self.bank_robots, self.bank_references = robots, refs
        width = max(len(r.times) for r in refs)
        wp = np.stack([_waypoints(r, width) for r in refs])
        self._wp_t, self._wp_x, self._wp_z = (jnp.asarray(wp[..., i]) for i in range(3))
        self._durations = jnp.asarray([r.duration for r in refs])
        self._max_steps = jnp.asarray([max(1, math.ceil(r.duration / self.control_dt - 1e-9)) for r in refs])
        consts = [_robot_constants(r) for r in robots]
        self._bank_c = {k: jnp.asarray([c[k] for c in consts]) for k in consts[0]}
        self._bank_pv = jnp.asarray([_param_values(r) for r in robots]).T  # (9, B)
        self._fns = _compiled(None, "jax")
        self._scale = jnp.asarray(self.action_scale)
        self._preview = jnp.asarray(self.observation_builder.preview, dtype=jnp.int32)

    # ------------------------------------------------------------ references
    def _reference_at(self, ref, k):
        """``(x_ref, z_ref)`` and ``(ẋ_ref, ż_ref)`` of bank references ``ref`` at control steps ``k`` ((N,) each),
        as the numpy env's table: x_ref(min(k, max_steps)·control_dt)."""
        import jax
        import jax.numpy as jnp

        k = jnp.minimum(k, self._max_steps[ref])
        t = k * self.control_dt
        ts, xs, zs = self._wp_t[ref], self._wp_x[ref], self._wp_z[ref]
        interp = jax.vmap(jnp.interp)
        reference = jnp.stack([interp(t, ts, xs), interp(t, ts, zs)], axis=-1)
        # Trajectory.velocity: right-continuous slope, 0 from the last waypoint on.
        seg = jnp.clip(jax.vmap(lambda a, v: jnp.searchsorted(a, v, side="right"))(ts, t) - 1, 0, ts.shape[1] - 2)
        take = lambda a, i: jnp.take_along_axis(a, i[:, None], axis=1)[:, 0]  # noqa: E731
        dt = take(ts, seg + 1) - take(ts, seg)
        moving = t < self._durations[ref]
        vx = jnp.where(moving, (take(xs, seg + 1) - take(xs, seg)) / dt, 0.0)
        vz = jnp.where(moving, (take(zs, seg + 1) - take(zs, seg)) / dt, 0.0)
        return reference, jnp.stack([vx, vz], axis=-1)

    def _ahead(self, ref, k):
        """The preview: x_ref at min(k + p, max_steps), as ``Observation.ahead_from_table``."""
        import jax
        import jax.numpy as jnp

        if not self.observation_builder.preview:
            return None
        idx = jnp.minimum(k[:, None] + self._preview, self._max_steps[ref][:, None])
        return jax.vmap(jnp.interp)(idx * self.control_dt, self._wp_t[ref], self._wp_x[ref])

    # ------------------------------------------------------------------ reset
    def _state10(self, q, phi_offset, radius):
        import jax.numpy as jnp

        x, th, l, xd, thd, ld = q
        zero = 0.0 * x
        return jnp.stack([x, radius + zero, th, x / radius + phi_offset, l, xd, zero, thd, xd / radius, ld], axis=-1)

    def _measure(self, key, state):
        import jax

        if self.noise_std is None:
            return state
        return state + self.noise_std * jax.random.normal(key, state.shape, state.dtype)

    def _new_episodes(self, key) -> EnvState:
        """A fresh episode for every robot, each drawn from its own part of ``key``."""
        import jax
        import jax.numpy as jnp

        n = self.num_envs
        keys = jax.random.split(key, 8)
        robot = jax.random.randint(keys[0], (n,), 0, len(self.bank_robots))
        ref = robot
        if self.sampled_references:
            paper = jax.random.uniform(keys[1], (n,)) < self.paper_probability
            ref = robot + jnp.where(paper, len(self.bank_robots), 0)
        c = {k: v[robot] for k, v in self._bank_c.items()}
        u = jax.random.uniform(keys[2], (n, 3), minval=-1.0, maxval=1.0)
        u_l = jax.random.uniform(keys[3], (n,), minval=-1.0, maxval=1.0)
        s = self.start.from_uniform(u, u_l, c["radius"], c["l_nominal"], c["l_lo"], c["l_hi"])
        q = (s[:, 0], s[:, 2], s[:, 4], s[:, 5], s[:, 7], s[:, 9])
        phi_offset = s[:, 3] - s[:, 0] / c["radius"]
        state = self._state10(q, phi_offset, c["radius"])
        k = jnp.zeros(n, dtype=jnp.int32)
        push_k, push_impulse = -jnp.ones(n, dtype=jnp.int32), jnp.zeros(n)
        if self.push is not None:
            p = self.push
            if p["time"] is not None:
                when = jax.random.uniform(keys[4], (n,), minval=p["time"][0], maxval=p["time"][1])
            else:
                when = 0.5 * self._durations[ref]
            size = jax.random.uniform(keys[5], (n,), minval=p["impulse"][0], maxval=p["impulse"][1])
            sign = jnp.where(jax.random.bernoulli(keys[6], 0.5, (n,)), 1.0, -1.0)
            happens = jax.random.uniform(keys[7], (n,)) < p["probability"]
            push_k = jnp.where(happens, jnp.ceil(when / self.control_dt - 1e-9).astype(jnp.int32), -1)
            push_impulse = size * sign
        reference, _ = self._reference_at(ref, k)
        ahead = self._ahead(ref, k)
        obs = self.observation_builder.initial(state, reference, ahead)
        obs_noisy = self.observation_builder.initial(self._measure(keys[7], state), reference, ahead) \
            if self.noise_std is not None else obs
        return EnvState(jnp.stack(q, axis=1), phi_offset, state, k, ref, robot, obs, obs_noisy, jnp.zeros((n, 2)),
                        push_k, push_impulse, None)

    def reset(self, key):
        """New episodes for all robots: ``(state, obs)``."""
        import jax
        import jax.numpy as jnp

        key, sub = jax.random.split(key)
        s = self._new_episodes(sub)._replace(key=key)
        return s, s.obs_noisy.astype(jnp.float32)

    # ------------------------------------------------------------------- step
    def step(self, s: EnvState, action):
        """One control step of all robots (actions ``(N, 2)`` in [-1, 1], clipped). Returns
        ``(state, obs, reward, terminated, truncated, info)``; ``info`` holds the reward terms,
        ``tracking_error_x``, ``state``, ``model_invalid``, ``physics_error`` and ``final_obs``."""
        import jax
        import jax.numpy as jnp

        a = jnp.clip(action.astype(s.state.dtype), -1.0, 1.0)
        if self.action_filter is not None:   # as the numpy core: the robot gets the filtered action
            a = self.action_filter(a, s.prev_action)
        c = {k: v[s.robot] for k, v in self._bank_c.items()}
        pv = tuple(self._bank_pv[:, s.robot])
        physical = a * self._scale
        tau = jnp.clip(physical[:, 0], -c["tau_max"], c["tau_max"])
        f_in = jnp.clip(physical[:, 1], -c["f_in_max"], c["f_in_max"])
        dt = self.physics_dt
        # The push: an impulse over the first physics step of its control step.
        push = jnp.where(s.k == s.push_k, s.push_impulse, 0.0)
        q0 = tuple(s.q.T)
        # As AnalyticSim: the model with the bob force for the whole batch only on a step with a push.
        q, invalid = jax.lax.cond(
            jnp.any(push != 0.0),
            lambda: substep(jnp, self._fns, pv, c, q0, tau, f_in, (push / dt, 0.0 * push), dt),
            lambda: substep(jnp, self._fns, pv, c, q0, tau, f_in, None, dt))

        def body(_, carry):
            q, invalid = carry
            q, bad = substep(jnp, self._fns, pv, c, q, tau, f_in, None, dt)
            return q, invalid | bad

        q, invalid = jax.lax.fori_loop(1, self.n_substeps, body, (q, invalid))
        x, th, l, xd, thd, ld = q
        q = (x, jnp.clip(th, -_THETA_LIMIT, _THETA_LIMIT), jnp.clip(l, c["l_lo"], c["l_hi"]), xd, thd, ld)
        state = self._state10(q, s.phi_offset, c["radius"])
        broken = task.diverged(state)
        state = jnp.where(broken[:, None], s.state, state)
        k = s.k + 1
        reference, ref_vel = self._reference_at(s.ref, k)
        reward, terminated, terms, invalid = task.step_outcome(
            self.reward_fn, state, s.state, a, s.prev_action, reference, ref_vel, invalid, broken,
            self.max_abs_theta, self.max_abs_x)
        truncated = ~terminated & (k >= self._max_steps[s.ref])
        ahead = self._ahead(s.ref, k)
        obs = self.observation_builder.advance(s.obs, state, reference, ahead)
        key, k_noise, k_reset = jax.random.split(s.key, 3)
        if self.noise_std is not None:
            measured = self._measure(k_noise, state)
            obs_noisy = self.observation_builder.advance(s.obs_noisy, measured, reference, ahead)
        else:
            obs_noisy = obs
        done = terminated | truncated
        info = {**terms, "tracking_error_x": reference[:, 0] - state[:, 0], "state": state,
                "model_invalid": invalid, "physics_error": broken, "push": push,
                "final_obs": obs_noisy.astype(jnp.float32)}
        stepped = EnvState(jnp.stack(q, axis=1), s.phi_offset, state, k, s.ref, s.robot, obs, obs_noisy, a,
                           s.push_k, s.push_impulse, None)
        fresh = self._new_episodes(k_reset)
        new = jax.tree.map(lambda f, o: jnp.where(done.reshape(done.shape + (1,) * (o.ndim - 1)), f, o), fresh, stepped)
        new = new._replace(key=key)
        return new, new.obs_noisy.astype(jnp.float32), reward, terminated, truncated, info
