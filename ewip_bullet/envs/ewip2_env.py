"""The two-wheeled robot's velocity task as a Gymnasium environment: upkie's base-velocity interface, with the
body height added.

## Description

The two-wheeled extendable robot (:mod:`ewip_bullet.robots.ewip2`: a body on two prismatic legs, a wheel at
the end of each) balances with its body level while it follows a velocity command ``(v, omega, h)``: a forward
speed, a yaw rate and a body height (:mod:`ewip_bullet.robots.ewip2.commands`), as a joystick gives them. By
default each episode draws its command schedule from a :class:`~ewip_bullet.robots.ewip2.commands.CommandFamily`
(holds, steps, ramps, turns in place and S-curves, changing mid-episode); ``commands=`` fixes one. The physics
is PyBullet (:class:`~ewip_bullet.robots.ewip2.sim.EWIP2Sim`, 1 kHz) or MuJoCo (the same URDF); the agent acts
every ``control_dt`` (0.01 s, the controllers' 100 Hz) and the action is held in between.

The task runs on the project's one core (:class:`~ewip_bullet.envs.core.TaskCore`), as the planar env does;
what is this robot's own (its 20-state, the command it tracks, its fall, its reward and observation) is
:mod:`ewip_bullet.robots.ewip2.task`'s.

==========================  ===============  ==========  ====================================
id                          error_history    obs size    meaning
==========================  ===============  ==========  ====================================
``EWIP2-Velocity-v0``       0                14          sensors and the command
``EWIP2-Velocity-EH-v0``    6                32          + 6 command-error triples (the EH)
==========================  ===============  ==========  ====================================

## Action Space

``Box(-1, 1, (4,), float32)``, mapped linearly to the actuator limits (``info["action_scale"]``); outside
[-1, 1] clipped; a NaN or infinite action raises ``ValueError``.

===  ==============================================  =====
Num  Action (physical value = a · its limit)         Unit
===  ==============================================  =====
0    ``tau_l``, left wheel torque (wheel ↔ body)      N·m
1    ``tau_r``, right wheel torque                    N·m
2    ``f_in_l``, left leg force (> 0 extends)         N
3    ``f_in_r``, right leg force                      N
===  ==============================================  =====

## Observation Space

``Box(-inf, inf, (14 + 3·error_history,), float32)``: what the robot's own sensors give (no position, no
heading), then the command, then the command errors, most recent first (SI units).

=========  ==============================================================  =====
Num        Observation                                                     Unit
=========  ==============================================================  =====
0, 1       ``theta``, ``roll``: the IMU's pitch and roll                   rad
2, 3       ``theta_dot``, ``roll_dot``                                     rad/s
4          ``psi_dot``, the IMU's yaw rate                                 rad/s
5, 6       ``phi_l_dot``, ``phi_r_dot``, the wheels' rolling rates         rad/s
7, 8       ``l_l``, ``l_r``, leg lengths                                   m
9, 10      ``l_l_dot``, ``l_r_dot``                                        m/s
11–13      the command ``v``, ``omega``, ``h``                             m/s, rad/s, m
14+3k …    ``v_cmd − v``, ``omega_cmd − omega``, ``h_cmd − h``, k steps ago
=========  ==============================================================  =====

## Rewards

:class:`~ewip_bullet.robots.ewip2.task.VelocityReward`, in the planar default's saturated form::

    cost = vw·|e_v| + ωw·|e_ω| + hw·|e_h| + rw·|roll| + θ̇w·θ̇² + aw·Σ|a_i|
    reward = alive − alive·tanh(cost / alive) + penalty

Every term is in ``info``: ``cost_v_error``, ``cost_omega_error``, ``cost_h_error``, ``cost_roll``,
``cost_theta_dot``, ``cost_action``, ``cost_total``, ``cost_saturated``, ``reward_alive`` and
``reward_penalty`` (``reward == reward_alive − cost_saturated + reward_penalty``). Also ``command_error_v``,
``command_error_omega``, ``command_error_h``, ``time`` [s], ``reference`` (the command), ``action_physical``,
``action_scale``, ``state`` (the 20-state), ``physics_error`` and ``model_invalid``.

## Starting State

Upright at rest at the origin facing +x with nominal legs (on a terrain, resting on it:
:func:`~ewip_bullet.robots.ewip2.terrain.start_state`), plus uniform θ ± 0.02 rad and θ̇ ± 0.05 rad/s (times
``reset_noise_scale``). A drawn terrain is drawn first, then the core's draws (robot, commands, start, push); a robot drawn by
``randomize`` rebuilds the simulation when it differs from the last episode's. ``reset(options={"state": s})`` sets a 20-state (checked: finite, within the joint
limits, speeds within :data:`~ewip_bullet.robots.ewip2.task.MAX_SPEED`); ``options={"commands": schedule}``
sets this episode's command schedule.

## Episode End

- **Termination**: a fall, |θ| > ``max_abs_theta`` (π/4) or |roll| > ``max_abs_roll`` (π/4), with
  ``−fall_penalty``; or a blown-up state (``info["physics_error"]``, the same penalty; the next reset rebuilds
  the simulation).
- **Truncation**: the schedule ends (8 s for the family's: 800 steps).

## Arguments

==========================  ============================  ==================================================
argument                    default                       meaning
==========================  ============================  ==================================================
``params``                  ``EWIP2Params()``             the robot
``commands``                ``None``                      ``None`` (a ``CommandFamily()`` draw per episode),
                                                          a mapping of ``CommandFamily`` fields, a
                                                          ``CommandFamily``, a ``CommandSchedule``, or a
                                                          :func:`~ewip_bullet.robots.ewip2.commands.command_suite`
                                                          name (``"steps"``, ``"s_curve"``, …)
``control_dt``              0.01                          control period [s], a multiple of ``physics_dt``
``physics_dt``              1e-3                          physics step [s]
``error_history``           0                             command-error triples observed
``reward``                  ``None``                      a mapping of ``VelocityReward`` fields
``start``                   ``DEFAULT_START``             a ``StartDistribution``
``reset_noise_scale``       1.0                           scales the start perturbations
``max_abs_theta``           π/4                           fall threshold in pitch [rad]
``max_abs_roll``            π/4                           fall threshold in roll [rad]
``push``                    ``None``                      ``{impulse: [lo, hi] N·s, time: [lo, hi] s,
                                                          probability: p}``: a push on the body along its
                                                          heading, either sign (PyBullet only)
``randomize``               ``None``                      a robot per episode: each side's ``EWIPParams``
                                                          fields drawn from relative ranges, as the planar
                                                          ``robot_randomization`` (``{bob_mass: [0.8, 1.2],
                                                          ground_friction: [0.7, 1.3]}``); the actuator
                                                          limits, the action's scale, are not drawn
``sensor_noise``            ``None``                      Gaussian noise on the measured 20-state each step:
                                                          ``true`` or ``{scale: s, std: [10 values]}``, the
                                                          planar robot's ``observation_noise`` per side
                                                          (:func:`~ewip_bullet.robots.ewip2.task.sensor_noise_std`)
``terrain``                 ``None``                      the ground (PyBullet only): ``None`` (flat), a
                                                          :mod:`~ewip_bullet.robots.ewip2.terrain` spec
                                                          (``Slope(angle)``, ``Step(height, distance)``, …),
                                                          or ``{families: [slope, …], difficulty: d}`` to
                                                          draw one per episode (:func:`terrain.draw`); with
                                                          ``curriculum: {step, rms_v}`` the difficulty starts
                                                          at ``d`` and moves by ``step`` after each episode
                                                          (below)
``backend``                 ``"pybullet"``                ``"pybullet"`` or ``"mujoco"``
``render_mode``             ``None``                      ``None`` or ``"rgb_array"`` (the chase camera)
==========================  ============================  ==================================================

## Terrain curriculum

As legged_gym's game-inspired curriculum, per env: after an episode that fell the next is drawn ``step`` easier
(default 0.1), after one that ran to its end with an RMS speed error within ``rms_v`` (default 0.15 m/s, the
terrain evaluation's success) ``step`` harder, within [0, 1]; an episode cut short by a reset changes nothing.
``info["terrain_difficulty"]`` at each reset is the difficulty it was drawn at.

## Version History

- v0: first version.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import schema
from ..robots.ewip2 import task as ewip2_task
from ..robots.ewip2 import terrain
from ..robots.ewip2.commands import CommandFamily, CommandSchedule, check_command, command_suite
from ..robots.ewip2.params import EWIP2Params
from ..robots.ewip2.sim import EWIP2Sim, check_state
from .core import TaskCore
from .disturbances import Disturbances, pair, read_observation_noise, read_robot_randomization

__all__ = ["EWIP2VelocityEnv", "EWIP2Backend"]

_BACKENDS = ("pybullet", "mujoco")
_KWARGS = ("params", "commands", "control_dt", "physics_dt", "error_history", "reward", "start",
           "reset_noise_scale", "max_abs_theta", "max_abs_roll", "push", "randomize", "sensor_noise", "terrain",
           "backend")
#: The fields ``randomize`` may not draw: the actuator limits are the action's scale (fixed at construction).
_FIXED_FIELDS = ("tau_max", "f_in_max")


class EWIP2Backend:
    """One two-wheeled robot (:class:`~ewip_bullet.robots.ewip2.sim.EWIP2Sim` or its MuJoCo twin) behind
    :class:`~ewip_bullet.envs.core.Backend`."""

    def __init__(self, sim) -> None:
        self.sim = sim

    def reset(self, state, mask=None):
        return self.sim.reset(state)

    def step(self, inputs, n_substeps: int) -> None:
        self.sim.step(inputs, n_substeps)

    def state(self) -> np.ndarray:
        return self.sim.state()

    def apply_impulse_to_bob(self, impulse) -> None:
        self.sim.apply_impulse_to_body(float(impulse))

    def model_invalid(self) -> bool:
        return False   # both engines simulate contact themselves: no model assumption can break

    def close(self) -> None:
        self.sim.close()


def _commands(value: Any, params: EWIP2Params) -> CommandSchedule | CommandFamily:
    """The ``commands=`` argument read: a fixed schedule, or a family to draw one from per episode."""
    if value is None:
        return CommandFamily()
    if isinstance(value, (CommandSchedule, CommandFamily)):
        return value
    if isinstance(value, str):
        suite = command_suite(params)
        if value not in suite:
            raise ValueError(f"commands={value!r}: not a command family of command_suite ({', '.join(suite)})")
        return suite[value]
    if isinstance(value, dict):
        known = {"duration", "lead_in", "segment", "v_max", "omega_max", "h_span", "ramp_rates", "kinds"}
        schema.require_known_keys(value, known, "commands")
        value = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
        return CommandFamily(**value)
    raise ValueError(f"commands must be None, a CommandFamily (or a mapping of its fields), a CommandSchedule or a "
                     f"command_suite name, got {value!r}")


class EWIP2VelocityEnv(gym.Env):
    """The two-wheeled robot's velocity task (the module docstring has the spaces, reward and episode end)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, *, render_mode: str | None = None, **kwargs: Any) -> None:
        unknown = sorted(set(kwargs) - set(_KWARGS))
        if unknown:
            raise ValueError(f"EWIP2VelocityEnv: unknown argument(s) {unknown}; the arguments are {list(_KWARGS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        params = kwargs.get("params", EWIP2Params())
        if not isinstance(params, EWIP2Params):
            raise ValueError(f"params must be an EWIP2Params, got {type(params).__name__}")
        self.params = params
        self.backend = kwargs.get("backend", "pybullet")
        if self.backend not in _BACKENDS:
            raise ValueError(f"backend must be one of {_BACKENDS}, got {self.backend!r}")
        self.physics_dt = schema.number(kwargs.get("physics_dt", 1e-3), "physics_dt", lo=0.0, lo_open=True)
        self.control_dt = schema.number(kwargs.get("control_dt", 0.01), "control_dt", lo=0.0, lo_open=True)
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"control_dt={self.control_dt} must be a positive integer multiple of "
                             f"physics_dt={self.physics_dt}")
        self.n_substeps = int(round(ratio))
        self.error_history = kwargs.get("error_history", 0)
        self.observation_builder = ewip2_task.VelocityObservation(self.error_history)
        reward = ewip2_task.VelocityReward.from_spec(kwargs.get("reward"))
        definition = ewip2_task.VelocityTracking(reward, kwargs.get("max_abs_theta", ewip2_task.FALL_ANGLE),
                                                 kwargs.get("max_abs_roll", ewip2_task.FALL_ROLL))
        self.start = kwargs.get("start", ewip2_task.DEFAULT_START)
        if not isinstance(self.start, ewip2_task.StartDistribution):
            raise ValueError(f"start must be an ewip2 StartDistribution, got {self.start!r}")
        self.reset_noise_scale = schema.number(kwargs.get("reset_noise_scale", 1.0), "reset_noise_scale", lo=0.0)
        commands = _commands(kwargs.get("commands"), params)
        disturbances = Disturbances()
        if isinstance(commands, CommandFamily):
            disturbances.family = commands   # drawn per episode in the core's one order (robot, commands, start, push)
            first = commands.sample(np.random.default_rng(0), params)
        else:
            first = commands
        self._check_schedule(first)
        push = kwargs.get("push")
        if push is not None:
            if self.backend != "pybullet":
                raise ValueError("push: the body push is PyBullet's (backend='pybullet')")
            if not isinstance(push, dict):
                raise ValueError(f"push must be a mapping {{impulse, time, probability}}, got {push!r}")
            schema.require_known_keys(push, {"impulse", "time", "probability"}, "push")
            disturbances.push_impulse = pair(push.get("impulse"), "push impulse", positive=True)
            if push.get("time") is not None:
                disturbances.push_time = pair(push["time"], "push time", positive=True)
            disturbances.push_probability = schema.number(push.get("probability", 1.0), "push probability",
                                                          lo=0.0, hi=1.0)
        #: ``randomize``'s draws (:meth:`~ewip_bullet.envs.disturbances.Disturbances.draw_robot`), or None.
        self.robot_draws = self._randomize_arg(kwargs.get("randomize"))
        if kwargs.get("sensor_noise") is not None:
            disturbances.noise_std = self._sensor_noise_arg(kwargs["sensor_noise"])
        #: This episode's robot: ``params``, or with ``randomize`` the episode's draw.
        self.robot = params
        self.terrain_spec = self._terrain_arg(kwargs.get("terrain"))
        self.terrain = None if isinstance(self.terrain_spec, dict) else self.terrain_spec
        #: The difficulty the next drawn terrain is drawn at (moved by a terrain curriculum).
        self.difficulty = self.terrain_spec["difficulty"] if isinstance(self.terrain_spec, dict) else None
        # What a terrain curriculum judges an episode by (None without one: the step keeps no tally).
        self._curriculum = self.terrain_spec["curriculum"] if isinstance(self.terrain_spec, dict) else None
        self._episode = {"steps": 0, "v_sq": 0.0, "fell": False, "ended": False}
        side = params.side
        self.action_scale = (side.tau_max, side.tau_max, side.f_in_max, side.f_in_max)
        self.core = TaskCore(None, definition=definition, trajectory=first, control_dt=self.control_dt,
                             n_substeps=self.n_substeps, observation=self.observation_builder,
                             action_scale=self.action_scale)
        self.core.disturbances = disturbances
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.control_dt}
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.observation_builder.dim,), np.float32)
        self._renderer = None
        self._broken = False
        self._sim = self._make_sim()
        self.core.backend = EWIP2Backend(self._sim)

    # ----------------------------------------------------------------- helpers
    def _make_sim(self):
        if self.backend == "mujoco":
            from ..robots.ewip2.mujoco_sim import EWIP2MuJoCoSim  # mujoco is optional

            return EWIP2MuJoCoSim(self.robot, physics_dt=self.physics_dt)
        sim = EWIP2Sim(self.robot, physics_dt=self.physics_dt)
        if self.terrain is not None:
            terrain.put_on(sim, self.terrain)
        return sim

    def _randomize_arg(self, value) -> Disturbances | None:
        """``randomize=`` read (each side's fields, relative ranges) into the draws of :meth:`Disturbances.draw_robot`."""
        if value is None:
            return None
        if not isinstance(value, dict) or not value:
            raise ValueError(f"randomize must be a mapping of EWIPParams fields to [lo, hi] factors, got {value!r}")
        fixed = sorted(set(value) & set(_FIXED_FIELDS))
        if fixed:
            raise ValueError(f"randomize: {fixed} are the action's scale and stay the nominal robot's")
        draws = Disturbances()
        try:
            read_robot_randomization(draws, self.params.side, relative=True, **value)
            self.params.replace(side=self.params.side.replace(   # the largest draw builds a valid robot too
                **{k: getattr(self.params.side, k) * hi for k, (_, hi) in draws.robot_ranges.items()}))
        except (TypeError, ValueError) as err:
            raise ValueError(f"randomize: {err}") from None
        return draws

    def _sensor_noise_arg(self, value) -> np.ndarray:
        """``sensor_noise=`` read: the 20-state's standard deviations."""
        if value is True:
            value = {}
        if not isinstance(value, dict):
            raise ValueError(f"sensor_noise must be true or a mapping {{scale, std}}, got {value!r}")
        schema.require_known_keys(value, {"scale", "std"}, "sensor_noise")
        planar = Disturbances()
        try:
            read_observation_noise(planar, self.params.side, **value)
        except (TypeError, ValueError) as err:
            raise ValueError(f"sensor_noise: {err}") from None
        return ewip2_task.sensor_noise_std(planar.noise_std)

    def _terrain_arg(self, value):
        """``terrain=`` read: None, a fixed spec, or ``{families, difficulty}`` to draw from per episode."""
        if value is None:
            return None
        if self.backend != "pybullet":
            raise ValueError("terrain: the terrains are PyBullet's (backend='pybullet')")
        if isinstance(value, dict):
            schema.require_known_keys(value, {"families", "difficulty", "curriculum"}, "terrain")
            families = tuple(value.get("families", tuple(terrain.FAMILIES)))
            unknown = [f for f in families if f not in terrain.FAMILIES]
            if unknown or not families:
                raise ValueError(f"terrain families must be a non-empty list of {sorted(terrain.FAMILIES)}, "
                                 f"got {list(families)!r}")
            difficulty = schema.number(value.get("difficulty", 1.0), "terrain difficulty", lo=0.0, hi=1.0)
            return {"families": families, "difficulty": difficulty,
                    "curriculum": self._curriculum_arg(value.get("curriculum"))}
        if not isinstance(value, (terrain.Flat, terrain.Slope, terrain.SideSlope, terrain.Rough, terrain.Step)):
            raise ValueError(f"terrain must be None, a terrain spec (Flat, Slope, SideSlope, Rough, Step) or "
                             f"{{families, difficulty}}, got {value!r}")
        return value

    @staticmethod
    def _curriculum_arg(value) -> dict | None:
        """``terrain.curriculum`` read: None/false, true (the defaults) or ``{step, rms_v}``."""
        if value is None or value is False:
            return None
        if value is True:
            value = {}
        if not isinstance(value, dict):
            raise ValueError(f"terrain curriculum must be true or a mapping {{step, rms_v}}, got {value!r}")
        schema.require_known_keys(value, {"step", "rms_v"}, "terrain curriculum")
        return {"step": schema.number(value.get("step", 0.1), "terrain curriculum step", lo=0.0, lo_open=True, hi=1.0),
                "rms_v": schema.number(value.get("rms_v", 0.15), "terrain curriculum rms_v", lo=0.0, lo_open=True)}

    def _advance_curriculum(self) -> None:
        """Move the drawn terrain's difficulty by the last episode's outcome (the module docstring)."""
        last = self._episode
        if last["steps"] == 0 or not (last["fell"] or last["ended"]):
            return   # no episode yet, or one cut short by a reset
        rms_v = math.sqrt(last["v_sq"] / last["steps"])
        step = self._curriculum["step"]
        if last["fell"]:
            self.difficulty = max(0.0, self.difficulty - step)
        elif rms_v <= self._curriculum["rms_v"]:
            self.difficulty = min(1.0, self.difficulty + step)

    def _check_schedule(self, schedule: CommandSchedule) -> None:
        for row in schedule.knots:   # every command one the robot can be given
            check_command(row[1:], self.params)

    @property
    def commands(self) -> CommandSchedule:
        """This episode's command schedule."""
        return self.core.trajectories[0]

    @property
    def sim(self):
        if self._sim is None:
            raise RuntimeError("this EWIP2VelocityEnv is closed")
        return self._sim

    def _check_state(self, state) -> np.ndarray:
        try:
            s = check_state(state, self.params)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"options['state']: {exc}") from None
        if ewip2_task.diverged(s):
            raise ValueError(f"options['state']: speeds beyond what the robot can reach "
                             f"({ewip2_task.MAX_SPEED}): {s[10:]}")
        return s

    # ------------------------------------------------------------------- reset
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self._sim is None:
            raise RuntimeError("this EWIP2VelocityEnv is closed")
        options = {} if options is None else options
        unknown = set(options) - {"state", "commands"}
        if unknown:
            raise ValueError(f"EWIP2VelocityEnv.reset: unknown option(s) {sorted(unknown)}; the options are "
                             f"'state' and 'commands'")
        fixed = options.get("state")
        if fixed is not None:
            fixed = self._check_state(fixed)
        core = self.core
        if options.get("commands") is not None:
            schedule = options["commands"]
            if not isinstance(schedule, CommandSchedule):
                raise ValueError(f"options['commands'] must be a CommandSchedule, got {type(schedule).__name__}")
            self._check_schedule(schedule)
        core.noise_rng = self.np_random
        if isinstance(self.terrain_spec, dict):   # this episode's ground, drawn before the core's draws
            if self._curriculum is not None:
                self._advance_curriculum()
            self.terrain = terrain.draw(self.np_random, self.difficulty, self.terrain_spec["families"])
            terrain.put_on(self._sim, self.terrain)
        start = self.start.scaled(self.reset_noise_scale).on(self.terrain)
        robot = self.params
        if self.robot_draws is not None:   # the core's first draw, the robot (its own draws none)
            side, _ = self.robot_draws.draw_robot(self.np_random, self.params.side)
            robot = self.params.replace(side=side)
        if robot != self.robot:   # another build: a new world at the next rebuild below
            self.robot, self._broken = robot, True
        episode = core.draw(self.np_random, 0, robot, start, fixed_start=fixed)
        if options.get("commands") is not None:   # this episode's: the family's draw is spent all the same
            episode = dataclasses.replace(episode, trajectory=options["commands"])
            core.set_reference(0, episode.trajectory)
        if self._broken:   # after a blown-up state, a fresh world rather than the engine's caches
            self._sim.close()
            self._sim = self._make_sim()
            core.backend = EWIP2Backend(self._sim)
            self._broken = False
        core.begin({0: episode})
        first = core.first_info()
        info = {k: (float(v) if np.ndim(v) == 0 and k not in ("physics_error", "model_invalid") else v)
                for k, v in first.items()}
        info.update(reference=tuple(float(r) for r in first["reference"]), physics_error=False, model_invalid=False,
                    action_scale=self.action_scale)
        if self.difficulty is not None:
            info["terrain_difficulty"] = self.difficulty
        self._episode = {"steps": 0, "v_sq": 0.0, "fell": False, "ended": False}
        return core.obs.astype(np.float32), info

    # -------------------------------------------------------------------- step
    def step(self, action):
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"EWIP2VelocityEnv.step: action must be 4 numbers, got {action!r}: {exc}") from None
        if a.shape != (4,):
            raise ValueError(f"EWIP2VelocityEnv.step: action must have shape (4,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"EWIP2VelocityEnv.step: action must be finite, got {action!r} (NaN or inf)")
        if self._sim is None:
            raise RuntimeError("this EWIP2VelocityEnv is closed")
        reward, terminated, truncated, info = self.core.step(np.clip(a, -1.0, 1.0))
        if info["physics_error"]:
            self._broken = True
        info["action_scale"] = self.action_scale
        if self._curriculum is not None:   # the episode's tally, for the curriculum's next draw
            ep = self._episode
            ep["steps"] += 1
            ep["v_sq"] += float(info["command_error_v"]) ** 2
            ep["fell"] = ep["fell"] or bool(terminated)
            ep["ended"] = ep["ended"] or bool(truncated)
        return self.core.obs.astype(np.float32), float(reward), bool(terminated), bool(truncated), info

    # ------------------------------------------------------------------ render
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("EWIP2VelocityEnv.render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is not None and (self._renderer.terrain is not self.terrain
                                           or self._renderer.params != self.robot):   # a new ground or robot
            self._renderer.close()
            self._renderer = None
        if self._renderer is None:
            from ..robots.ewip2.render import ChaseRenderer  # lazy: only when a frame is asked for

            self._renderer = ChaseRenderer(self.robot, terrain=self.terrain)
        return self._renderer.render_state(self.core.state)

    def close(self) -> None:
        """Release the renderer and the physics client (idempotent)."""
        renderer, self._renderer = self._renderer, None
        if renderer is not None:
            renderer.close()
        sim, self._sim = self._sim, None
        if sim is not None:
            sim.close()

