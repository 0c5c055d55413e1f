"""The two-wheeled robot's velocity task: what :class:`~ewip_bullet.envs.core.TaskCore` needs of it.

The robot follows a velocity command ``(v, omega, h)`` (:mod:`.commands`) while it balances with its body
level. This module defines, once, for :mod:`ewip_bullet.envs.ewip2_env`:

============================  =========================================================================
name                          definition
============================  =========================================================================
:func:`tracked`               ``(v, omega, h)`` read off 20-states: forward speed, yaw rate, mean leg
:func:`fell`                  |θ| > :data:`FALL_ANGLE` or |roll| > :data:`FALL_ROLL`
:func:`diverged`              a non-finite state, or speeds beyond :data:`MAX_SPEED`
:class:`VelocityObservation`  the sensors (IMU, wheel speeds, legs), the command, the command errors
:class:`VelocityReward`       the per-step reward and its terms
:class:`StartDistribution`    upright at rest, nominal legs, plus uniform θ, θ̇ perturbations
:class:`VelocityTracking`     all of it as the core's :class:`~ewip_bullet.envs.core.TaskDefinition`
============================  =========================================================================

They work on one robot (a ``(20,)`` state) or a batch (``(N, 20)``), in numpy or ``jax.numpy`` (the JAX env,
:mod:`ewip_bullet.envs.jax_ewip2_env`, runs these very definitions).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any
import numpy as np

from ... import schema
from ...arrays import array_namespace
from ...schema import require_known_keys
from ...task import ObservationBuffer, control_step_at
from .commands import CommandSchedule
from .params import EWIP2Params
from .sim import STATE_DIM, STATE_NAMES, rest_state
from .terrain import start_state as terrain_start

__all__ = ["FALL_ANGLE", "FALL_ROLL", "MAX_SPEED", "SENSOR_NAMES", "sensor_noise_std", "tracked", "fell", "diverged",
           "VelocityObservation", "VelocityReward", "StartDistribution", "DEFAULT_START", "VelocityTracking"]

_I = {name: i for i, name in enumerate(STATE_NAMES)}
#: |θ| [rad] beyond which the robot has fallen: the two-wheeled evaluation's since its first runs
#: (:data:`.closed_loop.FALL_PITCH` is this), a little past the planar robot's π/4.
FALL_ANGLE = 0.8
#: |roll| [rad] beyond which it has tipped over sideways: a wheel is then well off the ground (the legs'
#: whole travel gives at most atan(0.25 / 0.3) = 0.69 rad standing on both wheels).
FALL_ROLL = math.pi / 4
#: Speeds no actuator of the robot could produce (linear [m/s], angular [rad/s]), as the planar robot's.
MAX_SPEED = {"linear": 50.0, "angular": 500.0}
_LINEAR = [_I[n] for n in ("x_dot", "y_dot", "z_dot", "l_l_dot", "l_r_dot")]
_ANGULAR = [_I[n] for n in ("psi_dot", "theta_dot", "roll_dot", "phi_l_dot", "phi_r_dot")]
#: What the robot's own sensors give, the observation's first entries: the IMU's pitch and roll and their
#: rates and its yaw rate, the wheels' rolling rates (encoder plus pitch rate), the legs and their rates.
SENSOR_NAMES = ("theta", "roll", "theta_dot", "roll_dot", "psi_dot", "phi_l_dot", "phi_r_dot", "l_l", "l_r",
                "l_l_dot", "l_r_dot")
_SENSORS = np.array([_I[n] for n in SENSOR_NAMES])
#: Each entry of the 20-state measured as which entry of the planar robot's 10-state (x, z, θ, φ, l and
#: their rates): each side's wheel and leg as the planar robot's, the yaw and roll as the IMU's pitch.
_PLANAR_SENSOR = {"x": 0, "y": 0, "z": 1, "psi": 2, "theta": 2, "roll": 2, "phi_l": 3, "phi_r": 3, "l_l": 4,
                  "l_r": 4}


def sensor_noise_std(planar_std) -> np.ndarray:
    """The 20-state's sensor-noise standard deviations from the planar robot's 10 (``NOISE_STD``'s order):
    each side's wheel and leg measured as the planar robot's, the IMU's yaw and roll as its pitch."""
    planar_std = np.asarray(planar_std, dtype=float)
    index = [_PLANAR_SENSOR[n] for n in STATE_NAMES[:10]]
    return np.concatenate([planar_std[index], planar_std[[i + 5 for i in index]]])


def _one_numpy(state) -> bool:
    """One robot's numpy state: the definitions then take Python floats (~10x cheaper than arrays of one)."""
    return type(state) is np.ndarray and state.ndim == 1


def tracked(state: np.ndarray) -> np.ndarray:
    """``(v, omega, h)`` of each 20-state: the wheel midpoint's speed along the heading ψ [m/s], the yaw rate
    [rad/s] and the mean leg length [m] (:func:`ewip_bullet.robots.ewip2.control.measured`'s reading)."""
    if type(state) is np.ndarray and state.ndim == 1:   # one robot (every env step): floats, ~10x cheaper
        x = state.tolist()
        psi = x[_I["psi"]]
        return np.array([x[_I["x_dot"]] * math.cos(psi) + x[_I["y_dot"]] * math.sin(psi), x[_I["psi_dot"]],
                         0.5 * (x[_I["l_l"]] + x[_I["l_r"]])])
    xp = array_namespace(state)
    psi = state[..., _I["psi"]]
    v = state[..., _I["x_dot"]] * xp.cos(psi) + state[..., _I["y_dot"]] * xp.sin(psi)
    h = 0.5 * (state[..., _I["l_l"]] + state[..., _I["l_r"]])
    return xp.stack([v, state[..., _I["psi_dot"]], h], axis=-1)


def fell(state, max_abs_theta: float = FALL_ANGLE, max_abs_roll: float = FALL_ROLL):
    """Whether each state has fallen: |θ| > ``max_abs_theta`` or |roll| > ``max_abs_roll``."""
    if _one_numpy(state):
        return abs(state.item(_I["theta"])) > max_abs_theta or abs(state.item(_I["roll"])) > max_abs_roll
    xp = array_namespace(state)
    return (xp.abs(state[..., _I["theta"]]) > max_abs_theta) | (xp.abs(state[..., _I["roll"]]) > max_abs_roll)


def diverged(state):
    """Whether each state has blown up: a non-finite value, or a speed beyond :data:`MAX_SPEED`."""
    if type(state) is np.ndarray and state.ndim == 1:   # one robot: the same test on floats
        x = state.tolist()
        return not (all(map(math.isfinite, x)) and max(abs(x[i]) for i in _LINEAR) <= MAX_SPEED["linear"]
                    and max(abs(x[i]) for i in _ANGULAR) <= MAX_SPEED["angular"])
    xp = array_namespace(state)
    finite = xp.isfinite(state).all(axis=-1)
    with np.errstate(invalid="ignore"):
        linear = xp.abs(state[..., _LINEAR]).max(axis=-1) <= MAX_SPEED["linear"]
        angular = xp.abs(state[..., _ANGULAR]).max(axis=-1) <= MAX_SPEED["angular"]
    return ~(finite & linear & angular)


class VelocityObservation(ObservationBuffer):
    """What a policy sees: :data:`SENSOR_NAMES` (11), the command ``(v, omega, h)`` (3), then
    ``error_history`` triples ``(v_cmd − v, omega_cmd − omega, h_cmd − h)``, most recent first (the paper's
    EH carried over; on reset the history is filled with the current error). Position and heading are not
    observed: no sensor on the robot gives them, and the task does not depend on them.

    The builder keeps its own float64 buffer (``current``): :class:`ewip_bullet.task.ObservationBuffer`'s, as the
    planar :class:`ewip_bullet.task.Observation` does; the reference is the command."""

    preview = ()   # no reference preview: the core asks
    state_dim, reference_dim = STATE_DIM, 3

    def __init__(self, error_history: int = 0) -> None:
        if isinstance(error_history, bool) or not isinstance(error_history, (int, np.integer)) or error_history < 0:
            raise ValueError(f"error_history must be a non-negative integer, got {error_history!r}")
        self.error_history = int(error_history)
        self.dim = len(SENSOR_NAMES) + 3 + 3 * self.error_history
        self._buf: np.ndarray | None = None

    def like(self) -> "VelocityObservation":
        return VelocityObservation(self.error_history)

    def ahead_from_table(self, *_):   # the core's preview hook: none
        return None

    def _build(self, state, command, history):
        return array_namespace(state).concatenate([state[..., _SENSORS], command, history], axis=-1)

    def initial(self, state, command, ahead=None):
        e = command - tracked(state)
        return self._build(state, command, array_namespace(state).concatenate([e] * self.error_history, axis=-1)
                           if self.error_history else state[..., :0])

    def advance(self, previous, state, command, ahead=None):
        n = len(SENSOR_NAMES) + 3
        e = command - tracked(state)
        history = array_namespace(state).concatenate([e, previous[..., n:self.dim - 3]], axis=-1) \
            if self.error_history else state[..., :0]
        return self._build(state, command, history)


#: The reward's cost terms, each reported in ``info`` as ``cost_<term>``.
COST_TERMS = ("v_error", "omega_error", "h_error", "roll", "theta_dot", "action")


@dataclass(frozen=True)
class VelocityReward:
    """The per-step reward of the velocity task, in the planar default's form::

        cost = vw·|v_cmd − v| + ωw·|ω_cmd − ω| + hw·|h_cmd − h| + rw·|roll| + θ̇w·θ̇² + aw·Σ|a_i|
        reward = alive − alive·tanh(cost / alive) + penalty        (saturate_cost=True)
        reward = alive − cost + penalty                            (saturate_cost=False)

    ``penalty`` is ``−fall_penalty`` on a fall (:func:`fell`); a blown-up state gets ``−fall_penalty`` and no
    cost terms. The weights make 0.1 m/s of speed error, 0.2 rad/s of yaw-rate error, 1 cm of height and
    0.05 rad of roll each cost about a third of the alive bonus.
    """

    v_error_weight: float = 1.0
    omega_error_weight: float = 0.5
    h_error_weight: float = 10.0
    roll_weight: float = 2.0
    theta_dot_weight: float = 0.01
    action_weight: float = 0.01
    alive_bonus: float = 0.3
    fall_penalty: float = 50.0
    saturate_cost: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "saturate_cost":
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"reward saturate_cost must be true or false, got {v!r}")
            else:
                schema.number(v, f"reward {f.name}", lo=0)
        if self.saturate_cost and not self.alive_bonus > 0:
            raise ValueError("reward saturate_cost=True needs alive_bonus > 0 (the cost saturates at alive_bonus)")

    @classmethod
    def from_spec(cls, spec: "dict | VelocityReward | None" = None) -> "VelocityReward":
        """A reward from an env's ``reward=``: ``None`` (the defaults), a mapping of fields, or a reward."""
        if spec is None or isinstance(spec, cls):
            return spec or cls()
        if not isinstance(spec, dict):
            raise ValueError(f"reward must be a mapping of VelocityReward fields, got {spec!r}")
        require_known_keys(spec, {f.name for f in fields(cls)}, "reward")
        return cls(**spec)

    def __call__(self, state, action, command, did_fall):
        """``(reward, terms)`` of the step that led to ``state``; ``reward == reward_alive − cost_saturated +
        reward_penalty``."""
        if _one_numpy(state):   # one robot: the same reward on Python floats, as Gymnasium's one-env info has them
            return self._one(state, action, command, did_fall)
        xp = array_namespace(state)
        e = command - tracked(state)
        costs = {"v_error": self.v_error_weight * xp.abs(e[..., 0]),
                 "omega_error": self.omega_error_weight * xp.abs(e[..., 1]),
                 "h_error": self.h_error_weight * xp.abs(e[..., 2]),
                 "roll": self.roll_weight * xp.abs(state[..., _I["roll"]]),
                 "theta_dot": self.theta_dot_weight * state[..., _I["theta_dot"]] ** 2,
                 "action": self.action_weight * xp.abs(action).sum(axis=-1)}
        total = sum(costs.values())
        bonus = self.alive_bonus
        saturated = bonus * xp.tanh(total / bonus) if self.saturate_cost else total
        penalty = xp.where(did_fall, -self.fall_penalty, 0.0)
        terms = {f"cost_{k}": v for k, v in costs.items()}
        terms.update(cost_total=total, cost_saturated=saturated, reward_alive=bonus + 0.0 * total,
                     reward_penalty=penalty)
        return bonus - saturated + penalty, terms

    def _one(self, state, action, command, did_fall):
        (ev, ew, eh), x = (np.asarray(command) - tracked(state)).tolist(), state.tolist()
        costs = {"v_error": self.v_error_weight * abs(ev), "omega_error": self.omega_error_weight * abs(ew),
                 "h_error": self.h_error_weight * abs(eh), "roll": self.roll_weight * abs(x[_I["roll"]]),
                 "theta_dot": self.theta_dot_weight * x[_I["theta_dot"]] ** 2,
                 "action": self.action_weight * sum(map(abs, np.asarray(action).tolist()))}
        total = sum(costs.values())
        bonus = self.alive_bonus
        saturated = bonus * math.tanh(total / bonus) if self.saturate_cost else total
        penalty = -self.fall_penalty if did_fall else 0.0
        terms = {f"cost_{k}": v for k, v in costs.items()}
        terms.update(cost_total=total, cost_saturated=saturated, reward_alive=bonus, reward_penalty=penalty)
        return bonus - saturated + penalty, terms


@dataclass(frozen=True)
class StartDistribution:
    """Where episodes start: at rest at the origin facing +x with nominal legs (:func:`~.sim.rest_state`; on a
    ``terrain``, :func:`.terrain.start_state`, resting on it), plus uniform ± perturbations of θ [rad] and θ̇
    [rad/s], as the planar robot's."""

    theta: float = 0.02
    theta_dot: float = 0.05
    terrain: Any = None   # a terrain spec of :mod:`.terrain`; None: the flat ground

    def __post_init__(self) -> None:
        for name in ("theta", "theta_dot"):
            schema.number(getattr(self, name), f"start {name}", lo=0)

    def scaled(self, factor: float) -> "StartDistribution":
        return dataclasses.replace(self, theta=self.theta * factor, theta_dot=self.theta_dot * factor)

    def on(self, terrain) -> "StartDistribution":
        """The same perturbations about the rest state on ``terrain``."""
        return dataclasses.replace(self, terrain=terrain)

    def sample(self, rng: np.random.Generator, params: EWIP2Params) -> np.ndarray:
        s = rest_state(params) if self.terrain is None else terrain_start(self.terrain, params)
        s[_I["theta"]] = rng.uniform(-self.theta, self.theta)
        s[_I["theta_dot"]] = rng.uniform(-self.theta_dot, self.theta_dot)
        return s


DEFAULT_START = StartDistribution()


class VelocityTracking:
    """The velocity task as :class:`~ewip_bullet.envs.core.TaskCore` reads it: the reference is the command
    ``(v, omega, h)`` of a :class:`~.commands.CommandSchedule`, tabulated at the control instants (its rate is
    not rewarded: zeros)."""

    state_dim = STATE_DIM
    action_dim = 4
    reference_dim = 3
    error_names = ("command_error_v", "command_error_omega", "command_error_h")

    def __init__(self, reward: VelocityReward = VelocityReward(), max_abs_theta: float = FALL_ANGLE,
                 max_abs_roll: float = FALL_ROLL) -> None:
        self.reward = reward
        self.max_abs_theta = schema.number(max_abs_theta, "max_abs_theta", lo=0.0, lo_open=True)
        self.max_abs_roll = schema.number(max_abs_roll, "max_abs_roll", lo=0.0, lo_open=True)

    @staticmethod
    def control_steps(schedule: CommandSchedule, control_dt: float) -> int:
        return max(1, control_step_at(schedule.duration, control_dt))

    @staticmethod
    def reference_table(schedule: CommandSchedule, control_dt: float, rows: int) -> tuple[np.ndarray, np.ndarray]:
        table = np.array([schedule(k * control_dt) for k in range(rows)], dtype=float)
        return table, np.zeros_like(table)

    tracked = staticmethod(tracked)
    diverged = staticmethod(diverged)

    def outcome(self, state, prev_state, action, prev_action, reference, ref_velocity, model_invalid, broken):
        """``(reward, terminated, terms, invalid)``: a fall, a blown-up state or an invalid model (the analytic
        model's slip, :mod:`.analytic`; never in PyBullet or MuJoCo) ends the episode, each with the fall penalty,
        as the planar task's rules (:func:`ewip_bullet.task.step_outcome`): no policy learns traction the engines
        do not have, nor a slip as an exit cheaper than a fall (without the penalty, PPO on the JAX env ended
        nine in ten episodes by a slip within ~1 s; docs/two_wheel.md)."""
        did_fall = fell(state, self.max_abs_theta, self.max_abs_roll)
        if not _one_numpy(state):
            did_fall = did_fall | (array_namespace(state).asarray(model_invalid, dtype=bool) & ~broken)
        elif model_invalid and not broken:
            did_fall = True
        reward, terms = self.reward(state, action, reference, did_fall)
        if _one_numpy(state):
            invalid = bool(model_invalid) and not broken
            if broken:
                terms = {k: 0.0 for k in terms}
                terms["reward_penalty"] = reward = -self.reward.fall_penalty
            return reward, bool(did_fall or invalid or broken), terms, invalid
        xp = array_namespace(state)
        invalid = xp.asarray(model_invalid, dtype=bool) & ~broken
        reward = xp.where(broken, -self.reward.fall_penalty, reward)
        terms = {k: xp.where(broken, 0.0, v) for k, v in terms.items()}
        terms["reward_penalty"] = xp.where(broken, -self.reward.fall_penalty, terms["reward_penalty"])
        return reward, did_fall | invalid | broken, terms, invalid
