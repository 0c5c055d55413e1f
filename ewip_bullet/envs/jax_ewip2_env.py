"""The two-wheeled robot's velocity task on its analytic model in JAX: N robots as one pure, jittable function,
for the jitted learners.

:class:`JaxEWIP2Env` is the velocity env (:class:`~ewip_bullet.envs.ewip2_env.EWIP2VelocityEnv`) on the robot's
analytic model instead of PyBullet, on the numpy env's own definitions: the observation, the reward, the fall and
the blow-up tests (:mod:`ewip_bullet.robots.ewip2.task`, written over an array namespace), the command schedules
tabulated at the control instants (:meth:`~ewip_bullet.robots.ewip2.task.VelocityTracking.reference_table`) and
the physics step (:mod:`ewip_bullet.robots.ewip2.analytic`, on :mod:`ewip_bullet.robots.ewip2.model`'s one
derivation lambdified to ``jax.numpy``). The env's arguments are the numpy env's, read and checked by it, and it
steps like a vector env with ``autoreset_mode="same_step"``: a robot whose episode ended starts its next within
the same step, ``info["final_obs"]`` holding its last observation. The step is written for one robot and vmapped.

=========================  ==========================================================================
argument                   here
=========================  ==========================================================================
``commands``               a family: a bank of ``bank_size`` schedules drawn once (numpy, ``bank_seed``),
                           robot i's for robot i; a fixed schedule: that one
``randomize``              a bank of ``bank_size`` robots drawn once, as the numpy env draws them
``sensor_noise``           Gaussian noise on the measured 20-state each step, as the numpy env's
``reset_noise_scale``,     as the numpy env's (uniform θ, θ̇ about the rest on nominal legs)
``start``
``terrain``                a ``Slope`` or ``SideSlope``, or ``{families, difficulty}`` of ``slope`` and
                           ``side_slope``: an incline per episode, drawn as :func:`.terrain.draw` draws
                           it (``|angle|`` uniform in [0, difficulty · 10°], either sign); the model on
                           the incline's frame, its state turned into the world's. Rough ground, a step
                           and a curriculum: refused
``push``                   refused: the body push is PyBullet's
=========================  ==========================================================================

What the model holds and where it stops holding (flat ground, both wheels down, a wheel's traction against μ
times its static load: ``info["model_invalid"]``, which ends the episode as a fall does) is
:mod:`ewip_bullet.robots.ewip2.analytic`'s. Arrays take JAX's default float type (float32, or float64 under
``JAX_ENABLE_X64=1``)::

    env = JaxEWIP2Env(num_envs=256, error_history=6)
    state, obs = env.reset(jax.random.key(0))
    state, obs, reward, terminated, truncated, info = jax.jit(env.step)(state, action)
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .. import schema
from ..limits import MAX_BANK, MAX_ROBOTS
from ..robots.ewip2 import analytic, model
from ..robots.ewip2.commands import CommandFamily
from ..robots.ewip2.learning import REWARD_TERMS
from ..robots.ewip2.sim import STATE_NAMES
from ..robots.ewip2.task import VelocityTracking

__all__ = ["JaxEWIP2Env", "EnvState2", "REFUSED"]

_THETA, _THETA_DOT = STATE_NAMES.index("theta"), STATE_NAMES.index("theta_dot")
#: The velocity env's arguments this env refuses, and why.
REFUSED = {"push": "the body push is PyBullet's", "backend": "the JAX env runs the analytic model"}
#: The terrains the model holds: planes (the model is written in the incline's frame: :mod:`.analytic`).
INCLINES = ("slope", "side_slope")


class EnvState2(NamedTuple):
    """The robots' state (a pytree): one robot's leaves, stacked with a leading axis of N by the vmaps."""

    y: Any              # (16,): the model's coordinates and speeds, in the incline's frame
    state: Any          # (20,): the last (finite) 20-state, in the world's (as PyBullet reports it)
    incline: Any        # (2,): the episode's ground slope (a_x, a_y) [rad]
    k: Any              # () int: control steps since the episode's start
    ref: Any            # () int: index into the command bank
    robot: Any          # () int: index into the robot bank
    obs: Any            # (dim,): the true observation
    obs_noisy: Any      # (dim,): the observation from the noisy measurement (== obs without noise)
    key: Any            # the robot's own random key


class JaxEWIP2Env:
    """N two-wheeled robots on the velocity task in JAX (the module docstring).

    Args:
        num_envs: robots N.
        bank_size: robots and command schedules drawn once for ``randomize`` / a command family.
        bank_seed: the numpy seed of those draws.
        **kwargs: the velocity env's arguments (:class:`~ewip_bullet.envs.ewip2_env.EWIP2VelocityEnv`).
    """

    #: The reward terms in ``info`` (the episode log keeps their sums) and the error whose RMS it keeps.
    reward_terms = REWARD_TERMS
    episode_error = "command_error_v"
    action_dim = 4

    def __init__(self, num_envs: int = 1, *, bank_size: int = 256, bank_seed: int = 0, **kwargs: Any) -> None:
        import jax.numpy as jnp

        from .ewip2_env import EWIP2VelocityEnv

        for name, why in REFUSED.items():
            if kwargs.get(name) is not None:
                raise ValueError(f"JaxEWIP2Env: {name}: {why} (train it with learner: sb3, backend: pybullet)")
        self.num_envs = schema.number(num_envs, "num_envs", integer=True, lo=1, hi=MAX_ROBOTS)
        bank_size = schema.number(bank_size, "bank_size", integer=True, lo=1, hi=MAX_BANK)
        numpy_env = EWIP2VelocityEnv(**kwargs)   # reads and checks every argument, as for PyBullet training
        try:
            self._read(numpy_env, bank_size, bank_seed)
        finally:
            numpy_env.close()
        self._fns = analytic.functions("jax")
        self._scale = jnp.asarray(self.action_scale)

    def _read(self, env, bank_size: int, bank_seed: int) -> None:
        import jax.numpy as jnp

        self.params, self.control_dt, self.physics_dt = env.params, env.control_dt, env.physics_dt
        self.n_substeps = env.n_substeps
        self.observation_builder = env.observation_builder
        self.observation_dim = self.observation_builder.dim
        self.definition: VelocityTracking = env.core.definition
        self.action_scale = tuple(float(a) for a in env.action_scale)
        start = env.start.scaled(env.reset_noise_scale)
        self._start_spread = (start.theta, start.theta_dot)
        d = env.core.disturbances
        self.noise_std = None if d.noise_std is None else jnp.asarray(d.noise_std)
        self._read_terrain(env.terrain_spec)
        family = d.family if isinstance(d.family, CommandFamily) else None
        draws = env.robot_draws
        rng = np.random.default_rng(bank_seed)
        n_bank = bank_size if (draws is not None or family is not None) else 1
        robots, schedules = [], []
        for _ in range(n_bank):   # each robot, then its schedule: the numpy env's order of draws
            robot = self.params
            if draws is not None:
                side, _ = draws.draw_robot(rng, self.params.side)
                robot = self.params.replace(side=side)
            robots.append(robot)
            schedules.append(family.sample(rng, robot) if family is not None else env.core.trajectories[0])
        self.bank_robots, self.bank_commands = robots, schedules
        steps = [VelocityTracking.control_steps(s, self.control_dt) for s in schedules]
        rows = max(steps) + 1
        # Each schedule tabulated at its control instants, then held (the core's table, padded with its end).
        tables = np.stack([np.concatenate([t, np.repeat(t[-1:], rows - len(t), axis=0)]) for t in
                           (VelocityTracking.reference_table(s, self.control_dt, n + 1)[0]
                            for s, n in zip(schedules, steps))])
        self._commands = jnp.asarray(tables)
        self._max_steps = jnp.asarray(steps)
        consts = [analytic.constants(r) for r in robots]
        self._bank_values = jnp.asarray([c["values"] for c in consts])
        self._bank_c = {k: jnp.asarray([c[k] for c in consts]) for k in consts[0] if k != "values"}

    def _read_terrain(self, spec) -> None:
        """The numpy env's ``terrain`` (read and checked by it) as this env's inclines: a fixed one (or level
        ground), or the families' draw per episode (:data:`INCLINES` only)."""
        from ..robots.ewip2 import terrain

        #: Level ground (None), a fixed ``(a_x, a_y)``, or ``{"families": (...), "difficulty": d}``.
        self.terrain = None
        if spec is None or isinstance(spec, terrain.Flat):
            return
        if isinstance(spec, dict):
            if spec["curriculum"] is not None:
                raise ValueError("JaxEWIP2Env: terrain curriculum: the JAX env draws its inclines at one difficulty "
                                 "(train a curriculum with learner: sb3, backend: pybullet)")
            bad = [f for f in spec["families"] if f not in INCLINES]
            if bad:
                raise ValueError(f"JaxEWIP2Env: terrain families {bad}: the analytic model holds planes only "
                                 f"({', '.join(INCLINES)}); rough ground and the step are PyBullet's")
            self.terrain = {"families": tuple(spec["families"]), "difficulty": float(spec["difficulty"])}
            return
        if isinstance(spec, terrain.Slope):
            self.terrain = (spec.angle, 0.0)
        elif isinstance(spec, terrain.SideSlope):
            self.terrain = (0.0, spec.angle)
        else:
            raise ValueError(f"JaxEWIP2Env: terrain {type(spec).__name__}: the analytic model holds planes only "
                             f"(Flat, Slope, SideSlope); rough ground and the step are PyBullet's")

    def _draw_incline(self, key):
        """The episode's ground slope ``(a_x, a_y)``: :meth:`_read_terrain`'s fixed one, or a family's draw."""
        import jax
        import jax.numpy as jnp

        from ..robots.ewip2.terrain import MAX_SLOPE

        if not isinstance(self.terrain, dict):
            return jnp.asarray(self.terrain or (0.0, 0.0), dtype=jnp.result_type(float))
        families = self.terrain["families"]
        r = jax.random.uniform(key, (3,))
        family = jnp.minimum(jnp.floor(r[0] * len(families)).astype(jnp.int32), len(families) - 1)
        angle = jnp.where(r[1] < 0.5, 1.0, -1.0) * r[2] * self.terrain["difficulty"] * MAX_SLOPE
        axis = jnp.asarray([INCLINES.index(f) for f in families])[family]   # 0: along x, 1: along y
        return jnp.where(axis == 0, jnp.stack([angle, 0.0 * angle]), jnp.stack([0.0 * angle, angle]))

    # ------------------------------------------------------------ one robot
    def _constants(self, robot, incline):
        """Robot ``robot``'s constants on ``incline``: gravity's components in the incline's frame, and the normal
        loads (the grip, the scrub's friction) scaled as :func:`.analytic.constants` scales them."""
        import jax.numpy as jnp

        c = {k: v[robot] for k, v in self._bank_c.items()}
        values = [self._bank_values[robot][i] for i in range(self._bank_values.shape[1])]
        if self.terrain is not None:   # the bank's are level ground's
            k = model.GRAVITY_INDEX
            g = values[k]
            values[k:] = model.incline_gravity(jnp, g, incline[0], incline[1])
            load = values[k] / g
            c["grip"], c["scrub_limit"] = c["grip"] * load, c["scrub_limit"] * load
        c["values"] = tuple(values)
        return c

    def _world(self, y, c, incline):
        import jax.numpy as jnp

        plane = analytic.state_of(jnp, y, c)
        if self.terrain is None:
            return plane
        return analytic.world_state(jnp, plane, analytic.incline_rotation(jnp, incline[0], incline[1]))

    def _measure(self, key, state):
        import jax

        return state + self.noise_std * jax.random.normal(key, state.shape, state.dtype)

    def _new_episode(self, key) -> EnvState2:
        """One robot's next episode, drawn from ``key``: robot (and its schedule), then the start."""
        import jax
        import jax.numpy as jnp

        key, k_pick, k_start, k_noise, k_ground = jax.random.split(key, 5)
        n_bank = len(self.bank_robots)
        robot = jax.random.randint(k_pick, (), 0, n_bank)
        incline = self._draw_incline(k_ground)
        c = self._constants(robot, incline)
        u = jax.random.uniform(k_start, (2,), minval=-1.0, maxval=1.0)
        theta, theta_dot = u[0] * self._start_spread[0], u[1] * self._start_spread[1]
        zero = 0.0 * theta
        nominal = zero + self.params.side.link_length_nominal
        # At rest on nominal legs square to the ground, the legs upright in the world (as :func:`.terrain.start_state`:
        # pitched a_x in the incline's frame), then pitched θ at θ̇; the wheels not turning (each wheel joint α = −θ).
        pitch = theta + incline[0]
        q = jnp.stack([zero, zero, zero, pitch, -pitch, -pitch, nominal, nominal])
        y = analytic.rolling_coordinates(jnp, self._fns, c["values"], q, jnp.stack([zero, zero, theta_dot, zero, zero]))
        state = self._world(y, c, incline)
        command = self._commands[robot, 0]
        obs = self.observation_builder.initial(state, command)
        obs_noisy = obs if self.noise_std is None else self.observation_builder.initial(
            self._measure(k_noise, state), command)
        return EnvState2(y, state, incline, jnp.int32(0), robot, robot, obs, obs_noisy, key)

    def _step_one(self, s: EnvState2, action):
        import jax
        import jax.numpy as jnp

        a = jnp.clip(action.astype(s.state.dtype), -1.0, 1.0)
        c = self._constants(s.robot, s.incline)
        y, invalid = analytic.integrate(jnp, self._fns, c, s.y, a * self._scale, self.physics_dt, self.n_substeps)
        state = self._world(y, c, s.incline)
        definition = self.definition
        broken = definition.diverged(state)
        state = jnp.where(broken, s.state, state)
        y = jnp.where(broken, s.y, y)
        k = s.k + 1
        command = self._commands[s.ref, jnp.minimum(k, self._max_steps[s.ref])]
        reward, terminated, terms, invalid = definition.outcome(state, s.state, a, None, command, None, invalid,
                                                                broken)
        truncated = ~terminated & (k >= self._max_steps[s.ref])
        obs = self.observation_builder.advance(s.obs, state, command)
        if self.noise_std is None:
            key = k_reset = s.key
            obs_noisy = obs
        else:
            key, k_noise, k_reset = jax.random.split(s.key, 3)
            obs_noisy = self.observation_builder.advance(s.obs_noisy, self._measure(k_noise, state), command)
        obs = jnp.where(broken, s.obs, obs)
        obs_noisy = jnp.where(broken, s.obs_noisy, obs_noisy)
        error = command - definition.tracked(state)
        info = {**terms, **{name: jnp.where(broken, jnp.nan, error[j]) for j, name in enumerate(definition.error_names)},
                "state": state, "model_invalid": invalid, "physics_error": broken,
                "final_obs": obs_noisy.astype(jnp.float32)}
        stepped = EnvState2(y, state, s.incline, k, s.ref, s.robot, obs, obs_noisy, key)
        # The autoreset (same step): a robot whose episode ended starts its next, drawn from its own key.
        done = terminated | truncated
        fresh = self._new_episode(k_reset)
        new_key = jax.random.wrap_key_data(jnp.where(done, jax.random.key_data(fresh.key), jax.random.key_data(key)))
        new = jax.tree.map(lambda f, o: jnp.where(done, f, o), fresh._replace(key=None), stepped._replace(key=None))
        new = new._replace(key=new_key)
        return new, new.obs_noisy.astype(jnp.float32), reward, terminated, truncated, info

    # ------------------------------------------------------------ the batch
    def reset(self, key):
        """New episodes for all robots: ``(state, obs)``."""
        import jax
        import jax.numpy as jnp

        s = jax.vmap(self._new_episode)(jax.random.split(key, self.num_envs))
        return s, s.obs_noisy.astype(jnp.float32)

    def step(self, s: EnvState2, action):
        """One control step of all robots (actions ``(N, 4)`` in [-1, 1], clipped): the one-robot step, vmapped.
        Returns ``(state, obs, reward, terminated, truncated, info)``; ``info`` holds the reward terms, the command
        errors, ``state``, ``model_invalid``, ``physics_error`` and ``final_obs``."""
        import jax

        return jax.vmap(self._step_one)(s, action)
