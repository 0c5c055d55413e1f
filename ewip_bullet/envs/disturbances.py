"""The per-episode disturbances, written once for one robot and for a batch.

An env holds one :class:`Disturbances`; the Gymnasium wrappers of :mod:`ewip_bullet.envs.wrappers`
(``robot_randomization``, ``reference_sampler``, ``push``, ``observation_noise``) only set its
parameters, the env's core (:class:`~ewip_bullet.envs.core.TaskCore`) draws and applies them, and the batched
:class:`~ewip_bullet.envs.vector.EWIPVectorEnv` reads its ``disturbances=`` into one the same way.
:meth:`Disturbances.draw_episode` then draws an episode from a robot's generator in one fixed order,
whatever order the wrappers were applied in:

1. the robot (each randomized ``EWIPParams`` field);
2. the reference (for that robot);
3. the start (for that robot);
4. the push (its time, its size and sign, whether it happens; all three always drawn, so the other
   draws do not depend on the probability).

So ``EWIPEnv(...)`` wrapped and reset with seed ``s`` and robot 0 of ``EWIPVectorEnv(1, ...)`` reset
with seed ``s`` meet the same episode, in either backend (``tests/test_vector_env.py`` checks it).
Sensor noise (``noise_std``) is drawn each step, after the episode's draws: by a single env from the
episode's generator, by the batch from one generator seeded with its first robot's seed (one draw for
all robots, rather than N).

The readers (:data:`READERS`, one per config name) check a disturbance's arguments and set them on a
``Disturbances``: the wrappers of :mod:`ewip_bullet.envs.wrappers` call them on their env's, and
:class:`~ewip_bullet.envs.spec.EnvSpec` calls them on its own, so that ``disturbances=[...]`` is
checked, with the wrappers' messages, without building an env.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..schema import require_known_keys
from ..robots.ewip.params import EWIPParams
from ..task import STATE_DIM, StartDistribution, control_step_at
from ..trajectory import ReferenceFamily, Trajectory, paper_trajectory

__all__ = ["Disturbances", "Episode", "READERS", "NOISE_STD"]

#: Default sensor-noise standard deviations of the 10-state (x, z, θ, φ, l, then the rates), in SI units.
NOISE_STD = (0.002, 0.0005, 0.005, 0.01, 0.002, 0.01, 0.005, 0.02, 0.05, 0.01)


@dataclass(frozen=True)
class Episode:
    """One episode's draws: the robot (and the drawn fields), the reference, the start, and the push
    (the control step it comes at, -1 for none, and its signed impulse [N·s])."""

    params: EWIPParams
    draws: dict[str, float]
    trajectory: Trajectory
    start: np.ndarray
    push_step: int
    push_impulse: float


@dataclass
class Disturbances:
    """What varies from episode to episode (the module docstring). Empty: nothing does, but the start."""

    #: ``EWIPParams`` field -> (lo, hi); with ``relative`` the draw scales the nominal value.
    robot_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    relative: bool = True
    nominal_params: EWIPParams | None = None
    #: The reference family, and the chance of the paper's trajectory instead of a draw.
    family: ReferenceFamily | None = None
    paper_probability: float = 0.0
    #: The push: impulse (lo, hi) [N·s], time (lo, hi) [s] or None (the reference's middle), probability.
    push_impulse: tuple[float, float] | None = None
    push_time: tuple[float, float] | None = None
    push_probability: float = 1.0
    #: Sensor noise: the standard deviations [SI] of the measured 10-state, drawn each step (None: none).
    noise_std: np.ndarray | None = None
    #: The start distribution a ``start_states`` disturbance sets (None: the env's own ``start``).
    start: StartDistribution | None = None

    def draw_episode(self, rng: np.random.Generator, params: EWIPParams, trajectory: Trajectory,
                     start: StartDistribution, control_dt: float, fixed_start: np.ndarray | None = None) -> Episode:
        """An episode of a robot whose nominal build is ``params`` (unless the ranges set their own
        nominal) tracking ``trajectory`` (unless a family draws one), starting from ``start`` (or
        ``fixed_start``, which spends no draw)."""
        robot, draws = self.draw_robot(rng, params)
        if self.family is not None:
            paper = rng.uniform() < self.paper_probability
            trajectory = paper_trajectory(robot) if paper else self.family.sample(rng, robot)
        state = fixed_start if fixed_start is not None else start.sample(rng, robot)
        push_step, impulse = -1, 0.0
        if self.push_impulse is not None:
            when = rng.uniform(*self.push_time) if self.push_time is not None else 0.5 * trajectory.duration
            size, sign = rng.uniform(*self.push_impulse), rng.choice([-1.0, 1.0])
            happens = rng.uniform() < self.push_probability
            push_step = control_step_at(when, control_dt) if happens else -1
            impulse = float(size * sign)
        return Episode(robot, draws, trajectory, state, push_step, impulse)

    def draw_robot(self, rng: np.random.Generator, params: EWIPParams) -> tuple[EWIPParams, dict[str, float]]:
        """The episode's robot, drawn from ``rng`` (each randomized field in turn), and the drawn values;
        ``params`` unchanged, without ranges. The JAX env's robot bank is drawn by this too."""
        if not self.robot_ranges:
            return params, {}
        nominal = self.nominal_params or params
        draws = {k: (getattr(nominal, k) * rng.uniform(lo, hi) if self.relative else rng.uniform(lo, hi))
                 for k, (lo, hi) in self.robot_ranges.items()}
        return nominal.replace(**draws), draws

    @property
    def pushes(self) -> bool:
        return self.push_impulse is not None


# ----------------------------------------------------------------- readers
def pair(value: Any, name: str, positive: bool = False) -> tuple[float, float]:
    """``[lo, hi]`` as two floats with lo <= hi (and lo >= 0 if ``positive``), or a ValueError naming ``name``."""
    ok = isinstance(value, (list, tuple)) and len(value) == 2 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or value[0] > value[1] or (positive and value[0] < 0):
        raise ValueError(f"{name} must be [lo, hi] with lo <= hi{' and lo >= 0' if positive else ''}, got {value!r}")
    return float(value[0]), float(value[1])


def read_observation_noise(d: Disturbances, params: EWIPParams, std: Sequence[float] = NOISE_STD,
                           scale: float = 1.0) -> None:
    """Sensor noise of standard deviations ``scale · std`` (10 values, SI units)."""
    std = np.asarray(std, dtype=float)
    if std.shape != (STATE_DIM,) or not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValueError(f"ObservationNoise: std must be 10 non-negative numbers, got {std.tolist()}")
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale >= 0):
        raise ValueError(f"ObservationNoise: scale must be a non-negative number, got {scale!r}")
    d.noise_std = std * float(scale)


def read_push(d: Disturbances, params: EWIPParams, impulse: Sequence[float] = (0.02, 0.04),
              time: Sequence[float] | None = None, probability: float = 1.0) -> None:
    """One push per episode: impulse [N·s] and time [s] ranges (None: the reference's middle), probability."""
    impulse = pair(impulse, "RandomPush: impulse", positive=True)
    time = None if time is None else pair(time, "RandomPush: time", positive=True)
    if not (isinstance(probability, (int, float)) and 0.0 <= probability <= 1.0):
        raise ValueError(f"RandomPush: probability must be in [0, 1], got {probability!r}")
    d.push_impulse, d.push_time, d.push_probability = impulse, time, float(probability)


def read_robot_randomization(d: Disturbances, params: EWIPParams, relative: bool = True,
                             **ranges: Sequence[float]) -> None:
    """``EWIPParams`` fields drawn from ranges, relative to the nominal robot ``params`` or absolute."""
    if not ranges:
        raise ValueError("RobotRandomization: name at least one EWIPParams field with a range")
    known = {f.name for f in dataclasses.fields(EWIPParams)}
    unknown = set(ranges) - known
    if unknown:
        raise ValueError(f"RobotRandomization: unknown EWIPParams field(s) {sorted(unknown)}")
    checked = {k: pair(v, f"RobotRandomization: {k}") for k, v in ranges.items()}
    relative = bool(relative)
    # The largest draw builds a valid robot: EWIPParams checks the ranges now, not at the first reset.
    params.replace(**{k: getattr(params, k) * hi if relative else hi for k, (_, hi) in checked.items()})
    if d.robot_ranges and d.relative != relative:
        raise ValueError("RobotRandomization: two randomizations, one relative and one not; use one")
    d.robot_ranges.update(checked)
    d.relative, d.nominal_params = relative, params


def read_start_states(d: Disturbances, params: EWIPParams, **distribution: Any) -> None:
    """Episodes start from this :class:`~ewip_bullet.task.StartDistribution`."""
    d.start = StartDistribution.from_dict(distribution, "StartStates")


def read_reference_sampler(d: Disturbances, params: EWIPParams, paper_probability: float = 0.0,
                           **family: Any) -> None:
    """A reference per episode from a :class:`~ewip_bullet.trajectory.ReferenceFamily`, or with
    ``paper_probability`` the paper's."""
    require_known_keys(family, (f.name for f in dataclasses.fields(ReferenceFamily)), "ReferenceSampler")
    try:
        sampled = ReferenceFamily(**{k: tuple(v) if isinstance(v, list) else v for k, v in family.items()})
    except (TypeError, ValueError) as err:
        raise ValueError(f"ReferenceSampler: {err}") from None
    if not (isinstance(paper_probability, (int, float)) and 0.0 <= paper_probability <= 1.0):
        raise ValueError(f"ReferenceSampler: paper_probability must be in [0, 1], got {paper_probability!r}")
    d.family, d.paper_probability = sampled, float(paper_probability)


#: Config name -> the reader that checks its arguments and sets them on a ``Disturbances``.
READERS: dict[str, Callable[..., None]] = {
    "observation_noise": read_observation_noise,
    "push": read_push,
    "robot_randomization": read_robot_randomization,
    "start_states": read_start_states,
    "reference_sampler": read_reference_sampler,
}
