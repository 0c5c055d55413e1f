"""Path following for the two-wheeled robot: pure pursuit over x–y waypoints, giving the velocity command (v, ω).

:class:`PurePursuit` is a command source (:mod:`.commands`): each call finds the goal point on the path one lookahead
distance L ahead of the robot (the wheel centres' midpoint) and steers along the circular arc through it, tangent to
the heading ψ: with α the goal's bearing from the heading, the arc's curvature is κ = 2 sin α / L and the yaw rate
ω = v κ. The speed v is constant along the path (ramped up from rest over ``ramp_time``), stopping at the end of an
open path. :func:`figure_eight` gives the lemniscate of Gerono as closed waypoints; :func:`cross_track_error` is the
distance from the path, the follower's metric.
"""

from __future__ import annotations

import math

import numpy as np

from .commands import Command, CommandLimits
from .params import EWIP2Params
from .sim import STATE_NAMES, rest_state

__all__ = ["PurePursuit", "figure_eight", "cross_track_error", "start_state"]

_I = {name: i for i, name in enumerate(STATE_NAMES)}


def figure_eight(size: float = 1.0, points: int = 400) -> np.ndarray:
    """A figure eight, the lemniscate of Gerono ``(a sin s, a sin s cos s)``, s ∈ [0, 2π), as ``points`` closed
    waypoints (N, 2) [m] (the last joins the first). It crosses itself at the origin, where it starts heading 45°
    left of +x; its lobes' tips at x = ±a have the tightest radius, a [m] = ``size``."""
    if not (isinstance(size, (int, float)) and math.isfinite(size) and size > 0):
        raise ValueError(f"size must be a finite number > 0 m, got {size!r}")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 8:
        raise ValueError(f"points must be an integer >= 8, got {points!r}")
    s = np.linspace(0.0, 2 * np.pi, int(points), endpoint=False)
    return np.column_stack([size * np.sin(s), size * np.sin(s) * np.cos(s)])


def _check_waypoints(waypoints) -> np.ndarray:
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[1] != 2 or len(w) < 2:
        raise ValueError(f"waypoints must be (N, 2) x-y points [m] with N >= 2, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("waypoints must be finite")
    if np.any(np.linalg.norm(np.diff(w, axis=0), axis=1) == 0):
        raise ValueError("waypoints must not repeat a point (a segment of zero length)")
    return w


def _segments(waypoints: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Segment starts and their vectors: (M, 2) each (closed: the last joins the first)."""
    ends = np.roll(waypoints, -1, axis=0) if closed else waypoints[1:]
    starts = waypoints if closed else waypoints[:-1]
    return starts, ends - starts


def cross_track_error(waypoints, points, closed: bool = True) -> np.ndarray:
    """Distance [m] from each of ``points`` (K, 2) to the path through ``waypoints`` (the nearest segment)."""
    w, p = _check_waypoints(waypoints), np.atleast_2d(np.asarray(points, dtype=float))
    starts, vectors = _segments(w, closed)
    rel = p[:, None, :] - starts[None, :, :]  # (K, M, 2)
    u = np.clip(np.einsum("kmi,mi->km", rel, vectors) / np.einsum("mi,mi->m", vectors, vectors), 0.0, 1.0)
    nearest = starts[None] + u[..., None] * vectors[None]
    return np.linalg.norm(p[:, None, :] - nearest, axis=2).min(axis=1)


def start_state(waypoints, params: EWIP2Params = EWIP2Params(), h: float | None = None) -> np.ndarray:
    """The 20-state at rest on the first waypoint, heading along the first segment, both legs at ``h`` [m]."""
    w = _check_waypoints(waypoints)
    s = rest_state(params, h, h)
    s[_I["x"]], s[_I["y"]] = w[0]
    s[_I["psi"]] = math.atan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0])
    return s


class PurePursuit:
    """Pure pursuit over x–y waypoints: a command source ``(t, state) -> Command(v, omega, h)``.

    Args:
        waypoints: (N, 2) x–y points [m], in the order to follow.
        speed: the forward speed v along the path [m/s].
        lookahead: the lookahead distance L [m]: shorter follows tighter, longer steers smoother.
        height: the body height h [m] (default: the legs' nominal length).
        closed: the path is a loop (the last waypoint joins the first) and is followed for ever; an open path ends
            at its last waypoint, where v and ω drop to 0.
        ramp_time: v rises from 0 to ``speed`` over this time [s] from t = 0 (from rest, as a joystick would).
        params: the robot (its commanded height range); limits: the commands allowed (ω is clipped to them).

    The follower keeps its progress along the path (so that where a path crosses itself, as a figure eight does,
    it keeps to its own branch): :meth:`reset` before each run (the controllers' ``reset`` does).
    """

    def __init__(self, waypoints, speed: float = 0.4, lookahead: float = 0.25, height: float | None = None,
                 closed: bool = True, ramp_time: float = 1.0, params: EWIP2Params = EWIP2Params(),
                 limits: CommandLimits = CommandLimits()) -> None:
        self.waypoints = _check_waypoints(waypoints)
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and 0 < speed <= limits.v_max):
            raise ValueError(f"speed must be in (0, {limits.v_max:g}] m/s, got {speed!r}")
        if not (isinstance(lookahead, (int, float)) and math.isfinite(lookahead) and lookahead > 0):
            raise ValueError(f"lookahead must be a finite number > 0 m, got {lookahead!r}")
        if not (isinstance(ramp_time, (int, float)) and math.isfinite(ramp_time) and ramp_time >= 0):
            raise ValueError(f"ramp_time must be a finite number >= 0 s, got {ramp_time!r}")
        lo, hi = limits.height_range(params)
        height = params.side.link_length_nominal if height is None else height
        if not (isinstance(height, (int, float)) and lo <= height <= hi):
            raise ValueError(f"height must be in [{lo:g}, {hi:g}] m, got {height!r}")
        self.speed, self.lookahead, self.height = float(speed), float(lookahead), float(height)
        self.closed = bool(closed)
        self.ramp_time, self.omega_max = float(ramp_time), limits.omega_max
        self._starts, self._vectors = _segments(self.waypoints, self.closed)
        self._lengths = np.linalg.norm(self._vectors, axis=1)
        self.reset()

    def reset(self) -> None:
        """Start again from the path's beginning."""
        self._segment = 0  # the segment of the robot's nearest point, advanced as it goes
        self.finished = False
        self.last_goal: np.ndarray | None = None

    def _nearest(self, p: np.ndarray) -> tuple[int, float]:
        """The nearest point to ``p`` on the segments from the current one to two lookaheads ahead (on the whole
        path if none is within a lookahead): (segment, fraction along it)."""
        m = len(self._lengths)
        window, reach, k = [], 0.0, self._segment
        while reach < 2 * self.lookahead + self._lengths[k] and len(window) < m:
            window.append(k)
            reach += self._lengths[k]
            if k + 1 == m and not self.closed:
                break
            k = (k + 1) % m
        k, u, distance = self._nearest_among(p, np.array(window))
        if distance > self.lookahead:  # displaced off its stretch of path: look along the whole path
            k, u, _ = self._nearest_among(p, np.arange(m))
        return k, u

    def _nearest_among(self, p: np.ndarray, idx: np.ndarray) -> tuple[int, float, float]:
        rel = p - self._starts[idx]
        u = np.clip(np.einsum("mi,mi->m", rel, self._vectors[idx]) / self._lengths[idx] ** 2, 0.0, 1.0)
        dist = np.linalg.norm(rel - u[:, None] * self._vectors[idx], axis=1)
        j = int(np.argmin(dist))
        return int(idx[j]), float(u[j]), float(dist[j])

    def goal(self, p: np.ndarray) -> np.ndarray:
        """The goal point: the first point of the path beyond the robot's nearest, one lookahead from ``p`` [m]."""
        k, u = self._nearest(p)
        self._segment = k
        nearest = self._starts[k] + u * self._vectors[k]
        if np.linalg.norm(nearest - p) >= self.lookahead:  # off the path by more than L: head back to it
            return nearest
        m = len(self._lengths)
        for _ in range(m):
            a = self._starts[k] + u * self._vectors[k]
            d = self._vectors[k] * (1 - u)
            # Where |a + s d − p| = L for s in [0, 1], the larger root (the far side of the circle round p).
            f = a - p
            qa, qb, qc = d @ d, 2 * f @ d, f @ f - self.lookahead**2
            disc = qb * qb - 4 * qa * qc
            if qa > 0 and disc >= 0:  # (qa = 0: the nearest point is the segment's end)
                s = (-qb + math.sqrt(disc)) / (2 * qa)
                if 0.0 <= s <= 1.0:
                    return a + s * d
            if k + 1 == m and not self.closed:
                self.finished = bool(np.linalg.norm(self.waypoints[-1] - p) < self.lookahead)
                return self.waypoints[-1].copy()
            k, u = (k + 1) % m, 0.0
        return self._starts[k].copy()  # the whole loop within L of the robot

    def __call__(self, t: float, state: np.ndarray) -> Command:
        state = np.asarray(state, dtype=float)
        p = state[[_I["x"], _I["y"]]]
        goal = self.goal(p)
        self.last_goal = goal
        if self.finished:
            return Command(0.0, 0.0, self.height)
        v = self.speed * (min(1.0, t / self.ramp_time) if self.ramp_time > 0 else 1.0)
        to_goal = goal - p
        distance = float(np.linalg.norm(to_goal))
        alpha = math.atan2(to_goal[1], to_goal[0]) - state[_I["psi"]]
        curvature = 2 * math.sin(alpha) / max(distance, 1e-9)
        omega = float(np.clip(v * curvature, -self.omega_max, self.omega_max))
        return Command(v, omega, self.height)
