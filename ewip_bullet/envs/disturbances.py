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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import EWIPParams
from ..task import StartDistribution
from ..trajectory import ReferenceFamily, Trajectory, paper_trajectory

__all__ = ["Disturbances", "Episode"]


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

    def draw_episode(self, rng: np.random.Generator, params: EWIPParams, trajectory: Trajectory,
                     start: StartDistribution, control_dt: float, fixed_start: np.ndarray | None = None) -> Episode:
        """An episode of a robot whose nominal build is ``params`` (unless the ranges set their own
        nominal) tracking ``trajectory`` (unless a family draws one), starting from ``start`` (or
        ``fixed_start``, which spends no draw)."""
        draws: dict[str, float] = {}
        robot = params
        if self.robot_ranges:
            nominal = self.nominal_params or params
            draws = {k: (getattr(nominal, k) * rng.uniform(lo, hi) if self.relative else rng.uniform(lo, hi))
                     for k, (lo, hi) in self.robot_ranges.items()}
            robot = nominal.replace(**draws)
        if self.family is not None:
            paper = rng.uniform() < self.paper_probability
            trajectory = paper_trajectory(robot) if paper else self.family.sample(rng, robot)
        state = fixed_start if fixed_start is not None else start.sample(rng, robot)
        push_step, impulse = -1, 0.0
        if self.push_impulse is not None:
            when = rng.uniform(*self.push_time) if self.push_time is not None else 0.5 * trajectory.duration
            size, sign = rng.uniform(*self.push_impulse), rng.choice([-1.0, 1.0])
            happens = rng.uniform() < self.push_probability
            push_step = math.ceil(when / control_dt - 1e-9) if happens else -1
            impulse = float(size * sign)
        return Episode(robot, draws, trajectory, state, push_step, impulse)

    @property
    def pushes(self) -> bool:
        return self.push_impulse is not None
