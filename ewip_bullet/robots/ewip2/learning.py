"""A learned policy of the velocity task as a controller, and the task's training evaluation.

:class:`VelocityPolicy` puts a policy trained on ``EWIP2-Velocity-v0`` / ``-EH-v0`` behind the two-wheeled
controllers' interface (``commands``, ``reset()``, ``act(state, t)``, ``last_command``), so that it runs in
:func:`.closed_loop.run` beside the LQR and the MPC: it builds the env's observation from the 20-state and the
command (:class:`.task.VelocityObservation`, the one definition) and scales its normalised action to the four
inputs as the env does.

:func:`evaluate` is what a training run (``ewip train``) logs for this task: the policy on every schedule of
:func:`.commands.command_suite`, in the training env's settings, from rest (and, past the first round, from the
env's start noise). A round succeeds when nothing falls and the suite's RMS errors are within :data:`SUCCESS_RMS`,
the model-based controllers' targets.
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from .commands import COMMAND_NAMES, CommandSchedule, command_suite
from .params import EWIP2Params
from .sim import STATE_DIM
from .task import COST_TERMS, VelocityObservation

__all__ = ["VelocityPolicy", "evaluate", "success_key", "EVAL_FIELDS", "EPISODE_ERROR", "REWARD_TERMS",
           "SUCCESS_RMS", "ACTION_DIM"]

#: The inputs a policy outputs (normalised): τ_L, τ_R, F_L, F_R.
ACTION_DIM = 4
#: The suite's RMS errors of (v [m/s], ω [rad/s], h [m]) within which a training evaluation succeeds: the LQR's
#: and the MPC's targets (docs/two_wheel.md).
SUCCESS_RMS = {"v": 0.05, "omega": 0.1, "h": 0.01}
#: The reward terms the env reports each step (the episode log keeps their sums).
REWARD_TERMS = (*(f"cost_{t}" for t in COST_TERMS), "cost_total", "cost_saturated", "reward_alive", "reward_penalty")
#: The per-step error whose RMS the episode log keeps: the forward-speed error.
EPISODE_ERROR = "command_error_v"
#: ``evaluations.csv``'s columns for this task.
EVAL_FIELDS = ("timesteps", "episodes", "wall_s", "return", "length", "fell", "rms_v", "rms_omega", "rms_h",
               "success")


class VelocityPolicy:
    """A trained velocity-task policy behind the two-wheeled controllers' interface.

    Args:
        policy: ``policy(obs) -> action``, the raw observation to the normalised action (its normalisation
            inside, as :class:`ewip_bullet.controllers.policy.TorchPolicy` has it).
        meta: the policy folder's ``policy.json`` (``control_dt``, ``error_history``, ``env_id``).
        normalization: the observation statistics the policy applies (kept for reading; ``policy`` applies them).
        commands: the command source, ``commands(t, state) -> (v, omega, h)`` (default: the suite's ``hold``).
        params: the robot (scales the action to N·m and N).

    ``act`` must be called once per control step, as :func:`.closed_loop.run` does: each call ages the history.
    """

    def __init__(self, policy: Callable[[np.ndarray], Any], meta: dict[str, Any], normalization: Any = None,
                 commands=None, params: EWIP2Params = EWIP2Params(), name: str | None = None,
                 backend: str = "torch") -> None:
        if not isinstance(params, EWIP2Params):
            raise TypeError(f"params must be an EWIP2Params, got {type(params).__name__}")
        self.policy, self.meta, self.normalization, self.backend = policy, meta, normalization, backend
        self.model = policy
        self.params = params
        self.control_dt = float(meta["control_dt"])
        self.error_history = int(meta.get("error_history", 0))
        self.name = name or meta.get("variant", "policy")
        self.commands = command_suite(params)["hold"] if commands is None else commands
        self._obs = VelocityObservation(self.error_history)
        side = params.side
        self._scale = np.array([side.tau_max, side.tau_max, side.f_in_max, side.f_in_max])
        self._fresh = True
        self.last_command: tuple[float, float, float] | None = None

    @property
    def observation_dim(self) -> int:
        return self._obs.dim

    def reset(self) -> None:
        self._fresh = True
        self.last_command = None

    def observation(self, state: np.ndarray, t: float) -> np.ndarray:
        """The policy's observation at ``(state, t)`` (ages the command-error history; float32, unnormalised)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_DIM,):
            raise ValueError(f"state must be a two-wheeled {STATE_DIM}-state, got shape {state.shape}")
        command = np.array([float(c) for c in self.commands(t, state)], dtype=float)
        self.last_command = tuple(command.tolist())
        obs = self._obs.reset(state, command) if self._fresh else self._obs.step(state, command)
        self._fresh = False
        return obs.astype(np.float32)   # a copy: the builder reuses its buffer

    def normalized_action(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action in [-1, 1]^4 for a raw observation."""
        return np.clip(np.asarray(self.policy(obs), dtype=float).ravel(), -1.0, 1.0)

    def act(self, state: np.ndarray, t: float) -> np.ndarray:
        """``(tau_l, tau_r, f_in_l, f_in_r)`` [N·m, N] at ``(state, t)``."""
        return self.normalized_action(self.observation(state, t)) * self._scale


#: The env's arguments that only shape training (the evaluation runs the command suite on the nominal robot).
TRAINING_ONLY = ("commands", "reset_noise_scale", "push", "randomize", "sensor_noise")


def evaluate(controller: VelocityPolicy, env_id: str, env_kwargs: dict[str, Any], rounds: int = 1) -> dict[str, Any]:
    """The training evaluation: ``rounds`` passes over :func:`.commands.command_suite` in ``env_id`` with the
    config's ``env_kwargs`` (the reward, the bounds, the terrain at its configured difficulty; not the training's
    disturbances: the nominal robot, unpushed and measured without noise, and no curriculum), the first from
    rest, the later ones from the env's start noise (seeds 1, 2, …). The controller acts on the env's own state
    each step.

    Returns ``return`` and ``length`` (per episode, means), ``fell`` (any episode ended early), ``rms_v``,
    ``rms_omega``, ``rms_h`` (over every step of every episode) and ``success`` (no fall and the RMS errors within
    :data:`SUCCESS_RMS`)."""
    kwargs = {k: v for k, v in env_kwargs.items() if k not in TRAINING_ONLY}
    if isinstance(kwargs.get("terrain"), dict):   # drawn terrains at the configured difficulty, not a curriculum's
        kwargs["terrain"] = {k: v for k, v in kwargs["terrain"].items() if k != "curriculum"}
    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    suite = command_suite(u.params)
    returns, lengths, errors, fell = [], [], [], False
    try:
        for r in range(rounds):
            u.reset_noise_scale = 0.0 if r == 0 else 1.0
            for schedule in suite.values():
                total, n, err, ended = _episode(env, controller, schedule, seed=r)
                returns.append(total)
                lengths.append(n)
                errors.append(err)
                fell = fell or ended
    finally:
        env.close()
    err = np.vstack(errors)
    rms = {name: float(np.sqrt(np.mean(err[:, k] ** 2))) for k, name in enumerate(COMMAND_NAMES)}
    ok = not fell and all(rms[name] <= SUCCESS_RMS[name] for name in COMMAND_NAMES)
    return {"return": float(np.mean(returns)), "length": int(round(float(np.mean(lengths)))), "fell": int(fell),
            **{f"rms_{name}": rms[name] for name in COMMAND_NAMES}, "success": int(ok)}


def _episode(env, controller: VelocityPolicy, schedule: CommandSchedule, seed: int):
    """One episode of ``schedule``: its return, length, the (v, ω, h) errors of each step and whether it ended
    before the schedule did (a fall, a blow-up)."""
    _, info = env.reset(seed=seed, options={"commands": schedule})
    controller.commands = schedule
    controller.reset()
    scale = np.asarray(info["action_scale"], dtype=float)
    total, n, rows, terminated = 0.0, 0, [], False
    truncated = False
    while not (terminated or truncated):
        action = controller.act(info["state"], info["time"]) / scale
        _, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        n += 1
        rows.append([info[f"command_error_{name}"] for name in COMMAND_NAMES])
    err = np.array(rows, dtype=float)
    if not np.all(np.isfinite(err)):   # a blown-up step has no error: count it as the worst the run had
        err = np.where(np.isfinite(err), err, np.nanmax(np.abs(err), axis=0, initial=0.0))
    return total, n, err, bool(terminated)


def success_key(res: dict[str, Any]) -> tuple[float, ...]:
    """The order of successful evaluations (best first): the forward-speed RMS, then the yaw rate's."""
    return (float(res["rms_v"]), float(res["rms_omega"]))

