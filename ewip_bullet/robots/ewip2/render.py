"""Chase-camera frames and MP4s of the two-wheeled robot, from recorded 20-states.

:class:`ChaseRenderer` owns a private :class:`~.sim.EWIP2Sim` (headless, never stepped): each frame resets it
to a recorded state and renders it with PyBullet's TinyRenderer, from a camera behind the robot that turns
with its heading ψ, as a chase camera in a driving game does. The ground carries the planar renderer's
checker, and a path (x–y waypoints, e.g. the figure eight a path follower drives) is drawn on it as a
band of flat visual-only boxes, so the world's physics is the same with or without them.

A 640×480 frame takes ~80–120 ms of CPU (TinyRenderer fills every pixel of a 3D view: the planar renderer's
compositing relies on a camera that only slides along x, which a chase camera does not).
"""

from __future__ import annotations

import math
import os
import tempfile
from typing import Sequence

import numpy as np
import pybullet

from ...media.render import SKY_HORIZON, SKY_TOP, write_ground_texture
from ...media.video import FPS, VideoWriter, frame_indices, overlay_text
from .params import EWIP2Params
from .sim import STATE_DIM, STATE_NAMES, EWIP2Sim
from .terrain import ground_height, put_on

__all__ = ["ChaseCamera", "ChaseRenderer", "write_chase_video"]

PATH_RGBA = (0.95, 0.55, 0.1, 1.0)
_PATH_HALF_WIDTH = 0.012  # [m]: a 2.4 cm band, a few pixels wide at the chase distance
_EMPTY_DEPTH = 0.999999  # TinyRenderer's depth buffer is 1 where nothing was drawn
_THETA_DRAWN = math.pi / 2 - 1e-3  # EWIP2Sim refuses |θ| = π/2: a fallen robot is drawn just short of flat


class ChaseCamera:
    """Where the camera sits: ``distance`` [m] behind the wheel midpoint along the heading, ``height`` [m]
    above the ground, looking at a point ``look_height`` [m] up, with a vertical field of view ``fov`` [deg]."""

    def __init__(self, distance: float = 1.4, height: float = 0.75, look_height: float = 0.25,
                 fov: float = 50.0) -> None:
        for name, value in (("distance", distance), ("height", height), ("look_height", look_height),
                            ("fov", fov)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ChaseCamera {name} must be a positive finite number, got {value!r}")
        if fov >= 170:
            raise ValueError(f"ChaseCamera fov must be below 170 deg, got {fov!r}")
        self.distance, self.height, self.look_height, self.fov = map(float, (distance, height, look_height, fov))

    def view(self, x: float, y: float, psi: float, ground: float = 0.0) -> list[float]:
        """PyBullet's view matrix for a robot at (x, y) heading ψ, on ground at height ``ground`` [m]."""
        eye = [x - self.distance * math.cos(psi), y - self.distance * math.sin(psi), ground + self.height]
        return pybullet.computeViewMatrix(eye, [x, y, ground + self.look_height], [0, 0, 1])


class ChaseRenderer:
    """Render recorded 20-states (``EWIP2Sim``'s table) of one robot through a private sim it owns.

    Args:
        params: the robot drawn.
        path_xy: optional waypoints ``(n, 2)`` [m] drawn on the ground as a polyline.
        width, height: frame size [px] (even: the videos are yuv420p).
        camera: a :class:`ChaseCamera`.
        terrain: the ground (:mod:`.terrain`; default: flat), drawn in place of the checkered plane; the camera
            keeps its height above the ground under the robot.
    """

    def __init__(self, params: EWIP2Params = EWIP2Params(), path_xy: np.ndarray | None = None,
                 width: int = 640, height: int = 480, camera: ChaseCamera | None = None, terrain=None) -> None:
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 16 or value % 2:
                raise ValueError(f"{name} must be an even integer >= 16 [px], got {value!r}")
        self.width, self.height = int(width), int(height)
        self.camera = camera if camera is not None else ChaseCamera()
        if not isinstance(self.camera, ChaseCamera):
            raise TypeError(f"camera must be a ChaseCamera, got {type(camera).__name__}")
        self.params = params
        self._sim = EWIP2Sim(params)
        self._projection = pybullet.computeProjectionMatrixFOV(self.camera.fov, self.width / self.height, 0.02, 30.0)
        cid = self._sim.client_id
        self.terrain = terrain
        if terrain is not None:
            put_on(self._sim, terrain)
        with tempfile.TemporaryDirectory(prefix="ewip2_render_") as tmp:
            texture = pybullet.loadTexture(write_ground_texture(tmp), physicsClientId=cid)
        for body in getattr(self._sim, "terrain_ids", [self._sim.ground_id]):
            pybullet.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1],
                                       physicsClientId=cid)
        if path_xy is not None:
            _draw_path(cid, _check_path(path_xy))
        top, horizon = np.array(SKY_TOP, dtype=float), np.array(SKY_HORIZON, dtype=float)
        rows = np.linspace(0.0, 1.0, self.height)[:, None, None]
        self._sky = np.broadcast_to(top + rows * (horizon - top), (self.height, self.width, 3)).astype(np.uint8)

    def render_state(self, state: Sequence[float]) -> np.ndarray:
        """One RGB frame ``(height, width, 3)`` uint8 of the robot in ``state``."""
        s = _drawable(self.params, _check_state(state))
        self._sim.reset(s)
        x, y, psi = s[0], s[1], s[3]
        ground = 0.0 if self.terrain is None else ground_height(self.terrain, x, y)
        _, _, rgba, depth, _ = pybullet.getCameraImage(
            self.width, self.height, viewMatrix=self.camera.view(x, y, psi, ground), projectionMatrix=self._projection,
            renderer=pybullet.ER_TINY_RENDERER, shadow=0, physicsClientId=self._sim.client_id)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3].copy()
        # TinyRenderer leaves the sky grey: paint the planar renderer's gradient where nothing was drawn.
        empty = np.asarray(depth).reshape(self.height, self.width, 1) >= _EMPTY_DEPTH
        np.copyto(rgb, np.broadcast_to(self._sky, rgb.shape), where=empty)
        return rgb

    def close(self) -> None:
        self._sim.close()

    def __enter__(self) -> "ChaseRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_chase_video(path: str | os.PathLike, t: Sequence[float], states: np.ndarray,
                      params: EWIP2Params = EWIP2Params(), path_xy: np.ndarray | None = None,
                      label: str | None = None, fps: float = FPS, width: int = 640, height: int = 480,
                      camera: ChaseCamera | None = None, terrain=None) -> int:
    """Write a chase-camera MP4 of a recorded run (times ``t`` [s], states ``(n, 20)``), resampled to ``fps``
    (frame k shows the sample nearest ``t[0] + k / fps``), with ``label`` and the time drawn on it, on ``terrain``
    (default: flat ground).

    Returns the number of frames written.
    """
    t = np.asarray(t, dtype=float)
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != STATE_DIM:
        raise ValueError(f"states must have shape (n, {STATE_DIM}), got {states.shape}")
    if t.shape != (len(states),):
        raise ValueError(f"t must have one time per state ({len(states)}), got shape {t.shape}")
    if len(t) == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("t must be a non-empty, finite, non-decreasing sequence of times [s]")
    times, idx = frame_indices(t, fps)
    with ChaseRenderer(params, path_xy, width, height, camera, terrain) as renderer, \
            VideoWriter(path, fps=fps, width=width, height=height) as writer:
        for k, i in enumerate(idx):
            frame = renderer.render_state(states[i])
            lines = [label, f"t = {times[k]:5.2f} s"]
            writer.write(overlay_text(frame, lines))
        return writer.frames_written


# ----------------------------------------------------------------- helpers
def _check_state(state: Sequence[float]) -> np.ndarray:
    s = np.asarray(state, dtype=float)
    if s.shape != (STATE_DIM,):
        raise ValueError(f"state must have shape ({STATE_DIM},) (EWIP2Sim's table), got {s.shape}")
    if not np.all(np.isfinite(s)):
        bad = [STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(s))]
        raise ValueError(f"state must be finite to be drawn, got non-finite {', '.join(bad)}")
    return s


def _drawable(params: EWIP2Params, s: np.ndarray) -> np.ndarray:
    """The state clipped into what EWIP2Sim.reset accepts (only drawn: a fallen robot lies nearly flat)."""
    s = s.copy()
    side = params.side
    s[4] = np.clip(s[4], -_THETA_DRAWN, _THETA_DRAWN)
    s[5] = np.clip(s[5], -math.pi, math.pi)
    s[8:10] = np.clip(s[8:10], side.link_length_min, side.link_length_max)
    return s


def _check_path(path_xy) -> np.ndarray:
    p = np.asarray(path_xy, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise ValueError(f"path_xy must be at least 2 waypoints of shape (n, 2) [m], got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("path_xy must be finite")
    return p


def _draw_path(cid: int, p: np.ndarray) -> None:
    """The polyline as flat boxes lying on the ground, visual only (no collision shape, no mass)."""
    a, b = p[:-1], p[1:]
    length = np.hypot(*(b - a).T)
    keep = length > 1e-6
    a, b, length = a[keep], b[keep], length[keep]
    # One multibody of many visual boxes would be cheaper, but PyBullet caps a visual-shape array's size:
    # chunks of 16 segments each (more segfaults, pybullet 3.2.7).
    for start in range(0, len(a), 16):
        sl = slice(start, start + 16)
        mids = (a[sl] + b[sl]) / 2
        yaws = np.arctan2(*(b[sl] - a[sl]).T[::-1])
        shape = pybullet.createVisualShapeArray(
            shapeTypes=[pybullet.GEOM_BOX] * len(mids),
            halfExtents=[[l / 2 + _PATH_HALF_WIDTH, _PATH_HALF_WIDTH, 0.0005] for l in length[sl]],
            visualFramePositions=[[m[0], m[1], 0.0006] for m in mids],
            visualFrameOrientations=[pybullet.getQuaternionFromEuler([0, 0, yaw]) for yaw in yaws],
            rgbaColors=[list(PATH_RGBA)] * len(mids), physicsClientId=cid)
        pybullet.createMultiBody(baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=shape,
                                 physicsClientId=cid)
