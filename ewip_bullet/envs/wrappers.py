"""Disturbances and randomization as small Gymnasium wrappers of :class:`EWIPEnv`.

The same classes serve ``ewip train`` (a config's ``wrappers:`` list) and ``ewip eval``'s
robustness scenarios, so a policy is trained and judged under the same definitions. The
per-episode ones (robot, reference, push) are thin views of the env's
:class:`~ewip_bullet.envs.disturbances.Disturbances`: they set its parameters, and the env draws
the episode from its ``np_random`` in one fixed order (robot, reference, start, push), as the
batched env does for each robot. A seed passed to ``reset`` fixes the episode, disturbances included.

==========================  ======================================================  ===========================
wrapper                     what it does, per episode or per step                   config name
==========================  ======================================================  ===========================
:class:`ObservationNoise`   Gaussian noise on the measured state; the error         ``observation_noise``
                            history is rebuilt from the noisy measurement
:class:`RandomPush`         one impulse on the bob at a random time, magnitude,     ``push``
                            and sign
:class:`RobotRandomization` any :class:`EWIPParams` field drawn from a range,       ``robot_randomization``
                            relative to the nominal robot; the simulation is
                            rebuilt when the parameters change
:class:`StartStates`        the start state drawn from a                            ``start_states``
                            :class:`~ewip_bullet.task.StartDistribution`
:class:`ReferenceSampler`   a new reference per episode from a                      ``reference_sampler``
                            :class:`~ewip_bullet.trajectory.ReferenceFamily`
:class:`StepRandomization`  EWIP-Jump-v0 only: the step's height and edge           ``step_randomization``
==========================  ======================================================  ===========================

Example::

    env = gymnasium.make("EWIP-EH-v0", control_dt=0.01)
    env = apply_wrappers(env, [{"reference_sampler": {"distance": [0.3, 3.0]}},
                               {"robot_randomization": {"bob_mass": [0.8, 1.2]}},
                               {"push": {"impulse": [0.02, 0.04]}}, {"observation_noise": {}}])

Order matters only in that :class:`ObservationNoise` should come last of those that change
what is observed; the episode's draws do not depend on it.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any, Mapping, Sequence

import gymnasium as gym

from .disturbances import (NOISE_STD, pair, read_observation_noise, read_push, read_reference_sampler,
                           read_robot_randomization, read_start_states)

__all__ = ["ObservationNoise", "RandomPush", "RobotRandomization", "StartStates", "ReferenceSampler",
           "StepRandomization", "WRAPPERS", "apply_wrappers", "NOISE_STD"]

class ObservationNoise(gym.Wrapper):
    """Sensor noise: ``measured = state + scale · std · N(0, 1)`` each control step.

    The observation is rebuilt from the measured state by the env's own
    :class:`~ewip_bullet.task.Observation` definition, so the error history holds the errors
    a robot with noisy sensors would compute. ``info["state"]`` stays the true state and
    ``info["observed_state"]`` is the measurement.

    Args:
        std: per-state standard deviations (10 values, SI units); default :data:`NOISE_STD`.
        scale: multiplies ``std``.
    """

    def __init__(self, env: gym.Env, std: Sequence[float] = NOISE_STD, scale: float = 1.0) -> None:
        super().__init__(env)
        # The env measures and builds the observation of the measurement (one definition for one robot
        # and a batch), from the episode's generator after its draws.
        d = env.unwrapped.disturbances
        read_observation_noise(d, env.unwrapped.params, std, scale)
        self.std = d.noise_std


class RandomPush(gym.Wrapper):
    """One push on the bob per episode: an impulse of random magnitude and sign at a random time.

    The impulse [N·s] is applied over the first physics step of the control step that starts at
    or after the push time (``sim.apply_impulse_to_bob``). ``info["push"]`` is the impulse applied
    at that step (0 elsewhere).

    Args:
        impulse: ``[lo, hi]`` magnitude range [N·s], uniform.
        time: ``[lo, hi]`` push time range [s], uniform; ``None``: the middle of the trajectory.
        probability: chance that an episode has a push at all.
    """

    def __init__(self, env: gym.Env, impulse: Sequence[float] = (0.02, 0.04), time: Sequence[float] | None = None,
                 probability: float = 1.0) -> None:
        super().__init__(env)
        # The env draws the push with the episode and applies it (one definition for one robot and a batch).
        d = env.unwrapped.disturbances
        read_push(d, env.unwrapped.params, impulse, time, probability)
        self.impulse, self.time, self.probability = d.push_impulse, d.push_time, d.push_probability

    @property
    def push_time(self) -> float:
        """This episode's push time [s] (inf: none)."""
        u = self.env.unwrapped
        step = u.last_episode.push_step if u.last_episode is not None else -1
        return step * u.control_dt if step >= 0 else math.inf

    @property
    def push_impulse(self) -> float:
        """This episode's signed impulse [N·s]."""
        episode = self.env.unwrapped.last_episode
        return episode.push_impulse if episode is not None else 0.0


class RobotRandomization(gym.Wrapper):
    """Per-episode robot randomization: each named :class:`EWIPParams` field is drawn uniformly
    from ``[lo, hi]`` times its nominal value (``relative=True``) or from ``[lo, hi]`` itself.

    ``RobotRandomization(env, bob_mass=(0.8, 1.2), ground_friction=(0.7, 1.3))`` is ±20 % bob mass and
    ±30 % friction. A range ``(0.8, 0.8)`` fixes the field (the robustness scenarios do that).
    ``info["params"]`` holds the episode's drawn values.
    """

    def __init__(self, env: gym.Env, relative: bool = True, **ranges: Sequence[float]) -> None:
        super().__init__(env)
        d = env.unwrapped.disturbances   # the env draws the robot with the episode
        read_robot_randomization(d, env.unwrapped.params, relative, **ranges)
        self.ranges = {k: d.robot_ranges[k] for k in ranges}
        self.relative, self.nominal = d.relative, d.nominal_params

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info["params"] = {k: v for k, v in self.env.unwrapped.last_episode.draws.items() if k in self.ranges}
        return obs, info


class StartStates(gym.Wrapper):
    """Episodes start from a :class:`~ewip_bullet.task.StartDistribution` (e.g. exploring starts over
    x, larger θ); ``reset(options={"state": s})`` still sets an exact start.

    It becomes the env's ``start``, so :meth:`EWIPEnv.reset` draws it (times ``reset_noise_scale``,
    ``x_range`` kept) for the episode's own robot, after any :class:`RobotRandomization`.
    Args are those of :class:`~ewip_bullet.task.StartDistribution`: ``theta``, ``theta_dot``, ``x``,
    ``x_range``, ``l``.
    """

    def __init__(self, env: gym.Env, **distribution: Any) -> None:
        super().__init__(env)
        d = env.unwrapped.disturbances
        read_start_states(d, env.unwrapped.params, **distribution)
        self.distribution = env.unwrapped.start = d.start


class ReferenceSampler(gym.Wrapper):
    """A new reference per episode, drawn from a :class:`~ewip_bullet.trajectory.ReferenceFamily`
    (args: its fields ``hold``, ``distance``, ``speed``, ``segments``, ``backward_probability``,
    ``max_abs_x``). The episode lasts the drawn reference's duration. ``info["trajectory"]`` is it.

    Args:
        paper_probability: chance of the paper trajectory itself instead of a draw.
    """

    def __init__(self, env: gym.Env, paper_probability: float = 0.0, **family: Any) -> None:
        super().__init__(env)
        d = env.unwrapped.disturbances   # the env draws the reference with the episode
        read_reference_sampler(d, env.unwrapped.params, paper_probability, **family)
        self.family, self.paper_probability = d.family, d.paper_probability

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info["trajectory"] = self.env.unwrapped.trajectory
        return obs, info


class StepRandomization(gym.Wrapper):
    """``EWIP-Jump-v0`` only: a new step per episode, its height drawn from ``height`` [m] and its edge
    shifted by a draw from ``edge`` [m] from the env's own ``terrain.edge_x``. ``info["terrain"]`` is the
    episode's :class:`~ewip_bullet.envs.jump.StepTerrain`.

    ``StepRandomization(env, height=(0.02, 0.05), edge=(-0.2, 0.2))`` are the issue's ranges (the defaults).
    """

    def __init__(self, env: gym.Env, height: Sequence[float] = (0.02, 0.05), edge: Sequence[float] = (-0.2, 0.2)) -> None:
        super().__init__(env)
        u = env.unwrapped
        if not hasattr(u, "set_terrain"):
            raise ValueError(f"StepRandomization: the env has no step to randomize ({type(u).__name__}); "
                             "it is for EWIP-Jump-v0")
        self.height = pair(height, "StepRandomization: height")
        self.edge = pair(edge, "StepRandomization: edge")
        self.nominal = u.terrain
        for h in self.height:   # the range checked against StepTerrain's, now
            dataclasses.replace(self.nominal, height=h)

    def reset(self, **kwargs):
        u = self.env.unwrapped
        if kwargs.get("seed") is not None:
            _seed_only(u, kwargs["seed"])
            kwargs = {**kwargs, "seed": None}
        rng = u.np_random
        terrain = dataclasses.replace(self.nominal, height=float(rng.uniform(*self.height)),
                                      edge_x=self.nominal.edge_x + float(rng.uniform(*self.edge)))
        u.set_terrain(terrain)
        obs, info = self.env.reset(**kwargs)
        info["terrain"] = terrain
        return obs, info


def _seed_only(env: gym.Env, seed: int) -> None:
    """Seed ``env.np_random`` as ``env.reset(seed=seed)`` would, without resetting (so no draw is spent)."""
    gym.Env.reset(env, seed=seed)


#: Config names of the wrappers (``wrappers:`` in training configs and robustness scenarios).
WRAPPERS: dict[str, type[gym.Wrapper]] = {
    "observation_noise": ObservationNoise,
    "push": RandomPush,
    "robot_randomization": RobotRandomization,
    "start_states": StartStates,
    "reference_sampler": ReferenceSampler,
    "step_randomization": StepRandomization,
}


def check_wrapper_specs(specs: Any, where: str = "wrappers") -> list[tuple[str, dict[str, Any]]]:
    """Validate a ``wrappers:`` list (``[{name: {arg: value}}, …]``) without building anything."""
    if specs is None:
        return []
    if not isinstance(specs, (list, tuple)):
        raise ValueError(f"{where}: expected a list of {{name: {{args}}}}, got {type(specs).__name__}")
    out = []
    for i, spec in enumerate(specs):
        if not (isinstance(spec, Mapping) and len(spec) == 1):
            raise ValueError(f"{where}[{i}]: expected one {{name: {{args}}}} mapping, got {spec!r}")
        (name, args), = spec.items()
        if name not in WRAPPERS:
            raise ValueError(f"{where}[{i}]: unknown wrapper {name!r}; known: {sorted(WRAPPERS)}")
        args = {} if args is None else args
        if not isinstance(args, Mapping):
            raise ValueError(f"{where}[{i}] ({name}): arguments must be a mapping, got {args!r}")
        sig = inspect.signature(WRAPPERS[name].__init__)
        takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
        allowed = {p for p in sig.parameters if p not in ("self", "env")} - {
            p.name for p in sig.parameters.values() if p.kind is p.VAR_KEYWORD}
        unknown = set(args) - allowed
        if unknown and not takes_any:
            raise ValueError(f"{where}[{i}] ({name}): unknown argument(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
        out.append((name, dict(args)))
    return out


def apply_wrappers(env: gym.Env, specs: Any, where: str = "wrappers") -> gym.Env:
    """Wrap ``env`` with each wrapper of a ``wrappers:`` list, in order; errors name the entry."""
    for i, (name, args) in enumerate(check_wrapper_specs(specs, where)):
        try:
            env = WRAPPERS[name](env, **args)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}[{i}] ({name}): {err}") from None
    return env
