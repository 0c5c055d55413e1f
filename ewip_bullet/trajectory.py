"""Reference trajectories for the wheel centre, as data.

A :class:`Trajectory` is a list of waypoints ``(t, x, z)`` joined by straight
lines (constant velocity between waypoints), held at the last waypoint after the
end. ``PAPER_TRAJECTORY`` is the paper's hold–move–hold task: x = 0 for 3 s,
to x = 2 m over 4 s (0.5 m/s), held for 3 s; z at the wheel radius.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .robots.ewip.params import EWIPParams


@dataclass(frozen=True)
class Trajectory:
    """Piecewise-linear reference ``x_ref(t), z_ref(t)`` through waypoints.

    Args:
        times: waypoint times [s], strictly increasing, starting at 0.
        x: wheel-centre x at each waypoint [m].
        z: wheel-centre height at each waypoint [m].
        name: a label for logs and plots.
    """

    times: tuple[float, ...]
    x: tuple[float, ...]
    z: tuple[float, ...]
    name: str = "trajectory"
    _t: np.ndarray = field(init=False, repr=False, compare=False)
    _x: np.ndarray = field(init=False, repr=False, compare=False)
    _z: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t, x, z = (np.asarray(v, dtype=float).ravel() for v in (self.times, self.x, self.z))
        if not (len(t) == len(x) == len(z)):
            raise ValueError(f"Trajectory: times, x and z must have equal lengths, got {len(t)}, {len(x)}, {len(z)}")
        if len(t) < 2:
            raise ValueError("Trajectory: need at least two waypoints")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            raise ValueError("Trajectory: waypoints must be finite")
        if t[0] != 0.0:
            raise ValueError(f"Trajectory: the first waypoint must be at t = 0, got {t[0]}")
        if np.any(np.diff(t) <= 0):
            raise ValueError("Trajectory: waypoint times must be strictly increasing")
        for name, arr in (("times", t), ("x", x), ("z", z)):
            object.__setattr__(self, name, tuple(float(v) for v in arr))
            object.__setattr__(self, "_" + ("t" if name == "times" else name), arr)
            arr.setflags(write=False)

    @classmethod
    def from_waypoints(cls, waypoints: Sequence[Sequence[float]], name: str = "trajectory") -> "Trajectory":
        """Build from rows ``(t, x, z)``."""
        w = np.asarray(waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3:
            raise ValueError(f"Trajectory.from_waypoints: need rows (t, x, z), got shape {w.shape}")
        return cls(tuple(w[:, 0]), tuple(w[:, 1]), tuple(w[:, 2]), name=name)

    @property
    def duration(self) -> float:
        """Time of the last waypoint [s]."""
        return float(self._t[-1])

    def x_ref(self, t: float | np.ndarray) -> float | np.ndarray:
        """Reference x [m] at time(s) ``t`` (held beyond the ends)."""
        return np.interp(t, self._t, self._x)

    def z_ref(self, t: float | np.ndarray) -> float | np.ndarray:
        """Reference z [m] at time(s) ``t``."""
        return np.interp(t, self._t, self._z)

    def reference(self, t: float) -> np.ndarray:
        """``(x_ref, z_ref)`` at time ``t``."""
        return np.array([np.interp(t, self._t, self._x), np.interp(t, self._t, self._z)])

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Reference ``(ẋ_ref, ż_ref)`` [m/s] at time(s) ``t`` (right-continuous)."""
        return waypoint_velocity(np, np.asarray(t, dtype=float), self._t, self._x, self._z)

    def preview(self, t: float, dt: float, horizon: int) -> np.ndarray:
        """References at ``t + dt, t + 2 dt, …, t + horizon·dt``: array ``(horizon, 2)`` of (x, z)."""
        if horizon < 1 or not dt > 0:
            raise ValueError(f"preview needs horizon >= 1 and dt > 0, got {horizon}, {dt}")
        ts = t + dt * np.arange(1, horizon + 1)
        return np.stack([np.interp(ts, self._t, self._x), np.interp(ts, self._t, self._z)], axis=1)


def waypoint_reference(xp, t, times, x, z):
    """``(x_ref, z_ref)`` and ``(ẋ_ref, ż_ref)``, each ``(…, 2)``, at time(s) ``t`` of the piecewise-linear
    reference through the waypoints ``(times, x, z)`` (1-D arrays), written over the array namespace ``xp``.
    The position is ``np.interp``'s, to the bit (its formula: the segment's slope times the time into it, plus
    the segment's start; held beyond the ends); the velocity is the slope of the segment ``t`` lies in,
    right-continuous, 0 from the last waypoint on. The segment is found by counting the waypoints at or before
    ``t`` (``searchsorted``'s right side): for one jitted robot's few waypoints, one vector compare. The JAX
    env runs this; :meth:`Trajectory.velocity` runs its velocity."""
    t = xp.asarray(t)
    k = xp.clip(xp.sum(times <= t[..., None], axis=-1) - 1, 0, times.shape[-1] - 2)
    dt = times[k + 1] - times[k]
    sx, sz = (x[k + 1] - x[k]) / dt, (z[k + 1] - z[k]) / dt
    into = t - times[k]
    before, after = t < times[0], t >= times[-1]
    px = xp.where(after, x[-1], xp.where(before, x[0], sx * into + x[k]))
    pz = xp.where(after, z[-1], xp.where(before, z[0], sz * into + z[k]))
    moving = ~before & ~after
    vx, vz = xp.where(moving, sx, 0.0), xp.where(moving, sz, 0.0)
    return xp.stack([px, pz], axis=-1), xp.stack([vx, vz], axis=-1)


def waypoint_velocity(xp, t, times, x, z):
    """``(ẋ_ref, ż_ref)`` ``(…, 2)`` at time(s) ``t``: :func:`waypoint_reference`'s velocity."""
    return waypoint_reference(xp, t, times, x, z)[1]


def paper_trajectory(params: EWIPParams = EWIPParams(), hold: float = 3.0, move: float = 4.0,
                     distance: float = 2.0, name: str = "paper") -> Trajectory:
    """The paper's hold–move–hold task (defaults: 3 s, 2 m in 4 s, 3 s), z at the wheel radius."""
    r = params.wheel_radius
    return Trajectory.from_waypoints(
        [(0.0, 0.0, r), (hold, 0.0, r), (hold + move, distance, r), (2 * hold + move, distance, r)], name=name
    )


#: The paper's reference: hold x = 0 for 3 s, move to 2 m over 4 s, hold 3 s.
PAPER_TRAJECTORY = paper_trajectory()


@dataclass(frozen=True)
class ReferenceFamily:
    """A family of hold–move references to draw training and test trajectories from.

    A drawn reference starts with a hold at x = 0, then ``segments`` moves, each followed by a
    hold; each move goes forward or backward (``backward_probability``) by a distance in
    ``distance`` [m] at a speed in ``speed`` [m/s]; each hold lasts a time in ``hold`` [s]. z stays
    at the wheel radius. The paper's trajectory (hold 3 s, 2 m at 0.5 m/s, hold 3 s) is a member of
    the default family. Draws come from the generator passed to :meth:`sample` (an env's
    ``np_random``), so a seed fixes the reference.
    """

    hold: tuple[float, float] = (0.5, 3.0)
    distance: tuple[float, float] = (0.3, 3.0)
    speed: tuple[float, float] = (0.1, 0.8)
    segments: tuple[int, int] = (1, 3)
    backward_probability: float = 0.5
    max_abs_x: float = 3.0

    def __post_init__(self) -> None:
        for name in ("hold", "distance", "speed", "segments"):
            r = getattr(self, name)
            ok = isinstance(r, (tuple, list)) and len(r) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in r)
            if not ok or r[0] > r[1] or r[0] < 0:
                raise ValueError(f"ReferenceFamily.{name} must be (lo, hi) with 0 <= lo <= hi, got {r!r}")
            object.__setattr__(self, name, (type(r[0])(r[0]), type(r[1])(r[1])) if name == "segments"
                               else (float(r[0]), float(r[1])))
        if not all(isinstance(v, int) for v in self.segments) or self.segments[0] < 1:
            raise ValueError(f"ReferenceFamily.segments must be whole numbers >= 1, got {self.segments!r}")
        if self.speed[0] <= 0 or self.distance[0] <= 0:
            raise ValueError("ReferenceFamily: speed and distance must be positive")
        if not 0.0 <= self.backward_probability <= 1.0:
            raise ValueError(f"ReferenceFamily.backward_probability must be in [0, 1], got {self.backward_probability!r}")
        if not self.max_abs_x >= self.distance[0]:
            raise ValueError(f"ReferenceFamily.max_abs_x ({self.max_abs_x}) must be at least distance[0]")

    def sample(self, rng: np.random.Generator, params: EWIPParams = EWIPParams(), name: str = "sampled") -> Trajectory:
        """One reference drawn from ``rng``. A move that would leave |x| ≤ ``max_abs_x`` is turned round
        (and shortened if it still would)."""
        r = params.wheel_radius
        t, x = 0.0, 0.0
        points = [(0.0, 0.0, r)]
        t += rng.uniform(*self.hold)
        points.append((t, x, r))
        for _ in range(int(rng.integers(self.segments[0], self.segments[1] + 1))):
            d = rng.uniform(*self.distance)
            v = rng.uniform(*self.speed)
            sign = -1.0 if rng.uniform() < self.backward_probability else 1.0
            if abs(x + sign * d) > self.max_abs_x:
                sign = -sign  # turn toward the side with room, then shorten the move to fit
            d = min(d, self.max_abs_x - sign * x)
            t, x = t + d / v, x + sign * d
            points.append((t, x, r))
            t += rng.uniform(*self.hold)
            points.append((t, x, r))
        return Trajectory.from_waypoints(points, name=name)
