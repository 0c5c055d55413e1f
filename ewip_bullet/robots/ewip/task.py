"""The planar robot's own task definitions: its state, when it has fallen or left the track, when its
simulation has blown up, where it rests and where its episodes start.

:mod:`ewip_bullet.task` (the observation, the reward, the reference table, success) reads them from here;
a second robot brings its own. They work on one robot (a ``(10,)`` state) or a batch (``(N, 10)``), in
numpy or JAX (:func:`ewip_bullet.arrays.array_namespace`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ... import schema
from ...schema import require_known_keys
from ...arrays import array_namespace
from .params import EWIPParams

__all__ = ["STATE_DIM", "FALL_ANGLE", "MAX_ABS_X", "MAX_SPEED", "fell", "out_of_bounds", "diverged", "rest_state",
           "StartDistribution", "DEFAULT_START"]

#: Length of the state ``(x, z, θ, φ, l, ẋ, ż, θ̇, φ̇, l̇)``.
STATE_DIM = 10
#: |θ| [rad] beyond which the robot has fallen: the paper's done signal (eq. 29).
FALL_ANGLE = math.pi / 4
#: |x| [m] beyond which the robot is out of bounds (eq. 29, 32).
MAX_ABS_X = 4.0


def fell(state, max_abs_theta: float = FALL_ANGLE):
    """Whether each state has fallen: |θ| > ``max_abs_theta`` (eq. 29)."""
    if type(state) is np.ndarray and state.ndim == 1:   # one robot: a Python bool
        return abs(state.item(2)) > max_abs_theta
    return array_namespace(state).abs(state[..., 2]) > max_abs_theta


def out_of_bounds(state, max_abs_x: float = MAX_ABS_X):
    """Whether each state has left the track: |x| > ``max_abs_x`` (eq. 29)."""
    if type(state) is np.ndarray and state.ndim == 1:
        return abs(state.item(0)) > max_abs_x
    return array_namespace(state).abs(state[..., 0]) > max_abs_x


#: Speeds no actuator of the robot could produce (|ẋ|, |ż|, |l̇| in m/s; |θ̇|, |φ̇| in rad/s): a state beyond
#: them has blown up (e.g. a start inside the ground flung out by the contact solver), and ends the episode.
MAX_SPEED = {"linear": 50.0, "angular": 500.0}


def diverged(state):
    """Whether each state has blown up: a non-finite value, or a speed beyond :data:`MAX_SPEED`. Every
    backend ends the episode there with ``info["physics_error"]``."""
    xp = array_namespace(state)
    if xp is np and np.ndim(state) == 1:  # one robot on every PyBullet step: the same test on floats, 6x cheaper
        v = state.tolist()
        return not (all(map(math.isfinite, v)) and max(abs(v[5]), abs(v[6]), abs(v[9])) <= MAX_SPEED["linear"]
                    and max(abs(v[7]), abs(v[8])) <= MAX_SPEED["angular"])
    finite = xp.isfinite(state).all(axis=-1)
    linear = xp.maximum(xp.maximum(xp.abs(state[..., 5]), xp.abs(state[..., 6])), xp.abs(state[..., 9]))
    angular = xp.maximum(xp.abs(state[..., 7]), xp.abs(state[..., 8]))
    # Written so that NaN compares as "diverged" too.
    return ~(finite & (linear <= MAX_SPEED["linear"]) & (angular <= MAX_SPEED["angular"]))


def rest_state(params: EWIPParams = EWIPParams(), l: float | None = None) -> np.ndarray:
    """Upright at rest on the ground at x = 0 with link length ``l`` (default: the nominal one)."""
    s = np.zeros(STATE_DIM)
    s[1] = params.wheel_radius
    s[4] = params.link_length_nominal if l is None else float(l)
    return s


@dataclass(frozen=True)
class StartDistribution:
    """Where episodes start: :func:`rest_state` plus uniform perturbations.

    Attributes (amplitudes of the uniform ± perturbation, or ``x_range`` for x):
        theta: θ [rad].
        theta_dot: θ̇ [rad/s].
        x: x [m] around 0 (φ = x / R_w, rolled there); ignored when ``x_range`` is given.
        x_range: ``(lo, hi)``: x ~ U[lo, hi] instead (exploring starts).
        l: link length [m] around the nominal one (clipped to the link's range).
    """

    theta: float = 0.02
    theta_dot: float = 0.05
    x: float = 0.01
    x_range: tuple[float, float] | None = None
    l: float = 0.0

    def __post_init__(self) -> None:
        for f in ("theta", "theta_dot", "x", "l"):
            schema.number(getattr(self, f), f"StartDistribution.{f}", lo=0)
        if self.x_range is not None:
            r = tuple(self.x_range)
            if len(r) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in r) or r[0] > r[1]:
                raise ValueError(f"StartDistribution.x_range must be (lo, hi) with lo <= hi, got {self.x_range!r}")
            object.__setattr__(self, "x_range", (float(r[0]), float(r[1])))

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "start") -> "StartDistribution":
        """Build from a config mapping; unknown keys are errors naming them."""
        require_known_keys(data, (f.name for f in fields(cls)), where)
        try:
            return cls(**data)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: {err}") from None

    def scaled(self, scale: float) -> "StartDistribution":
        """The same distribution with every amplitude times ``scale`` (``x_range`` kept)."""
        return StartDistribution(self.theta * scale, self.theta_dot * scale, self.x * scale, self.x_range,
                                 self.l * scale)

    def sample(self, rng: np.random.Generator, params: EWIPParams = EWIPParams(), n: int | None = None) -> np.ndarray:
        """A start state ``(10,)`` (or ``(n, 10)``) drawn from ``rng``.

        The draws are made in a fixed order (x, θ, θ̇, then l when it varies), so a seed gives the
        same start wherever this is used."""
        shape = () if n is None else (n,)
        u = rng.uniform(-1.0, 1.0, size=shape + (3,))
        u_l = rng.uniform(-1.0, 1.0, size=shape) if self.l > 0 else np.zeros(shape)
        p = params
        return self.from_uniform(u, u_l, p.wheel_radius, p.link_length_nominal, p.link_length_min, p.link_length_max)

    def from_uniform(self, u, u_l, wheel_radius, l_nominal, l_min, l_max):
        """The start state for uniform draws ``u`` ``(..., 3)`` (x, θ, θ̇) and ``u_l`` ``(...)`` (l), each in
        [-1, 1], on a robot of wheel radius ``wheel_radius`` and link range (per robot: scalars or arrays).

        The one definition of the start: :meth:`sample` (numpy) and the JAX env (its own draws) call it."""
        xp = array_namespace(u, u_l, wheel_radius)
        if self.x_range is None:
            x = self.x * u[..., 0]
        else:
            x = self.x_range[0] + (self.x_range[1] - self.x_range[0]) * 0.5 * (u[..., 0] + 1.0)
        l = xp.clip(l_nominal + self.l * u_l, l_min, l_max) if self.l > 0 else l_nominal + 0.0 * x
        zero = 0.0 * x
        return xp.stack([x, wheel_radius + zero, self.theta * u[..., 1], x / wheel_radius, l + zero,
                         zero, zero, self.theta_dot * u[..., 2], zero, zero], axis=-1)


#: The env's own start noise (``reset_noise_scale=1``).
DEFAULT_START = StartDistribution()
