"""Headless rendering of the E-WIP with PyBullet's TinyRenderer.

:class:`Renderer` draws one frame of a live :class:`~ewip_bullet.sim.EWIPSim`: a
side-on camera (looking along +y at the x–z plane) that follows the robot in x, a
checkered ground so that motion reads, and a translucent green marker at the
reference x. Everything it adds to the sim's world is visual only (no collision
shape, no mass), so the physics is the same with or without a renderer.

Recorded rollouts are rendered from their logged 10-states: :func:`render_states`
resets a private EWIPSim to each state in turn, and :func:`render_states_parallel`
(or a :class:`RenderPool` kept open across calls) splits the frames into chunks
over a ``spawn`` process pool in which every worker owns its own EWIPSim.

TinyRenderer is a CPU rasteriser whose cost grows with the pixels it fills: a full
640×480 frame takes 70–110 ms of CPU without shadows (about twice that with). So by
default a frame is *composited* from TinyRenderer images of the same scene:

- the backdrop (ground and sky) is rendered once, wider than the frame, in a private
  sim with the robot parked out of view. A camera that moves along x shifts each
  image row of a flat ground by its own amount (the row's depth fixes it), and the
  checker repeats every 2 squares, so the backdrop of any camera x is that image with
  each row shifted (``cv2.remap``): ~4 ms;
- the robot and the reference marker are rendered by TinyRenderer in small windows
  of the frame (an off-axis frustum, so each window's pixels are the full frame's):
  ~10 ms together.

A composited frame differs from a full render only by sub-pixel resampling of the
checker's edges (mean |difference| ~0.2 of 255, tested). Scenes with more bodies than
the ground, the robot and the marker are rendered whole, as is ``composite=False``.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import tempfile
import weakref
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Iterable, Iterator, Sequence

import cv2
import numpy as np
import pybullet

from .params import EWIPParams
from .sim import STATE_DIM, EWIPSim

#: Ground checker colours (RGB, 0–255) and the size of one square [m].
GROUND_COLORS = ((222, 222, 216), (178, 186, 198))
GROUND_SQUARE = 0.25
#: Sky colours (RGB, 0–255) at the top of the image and at the horizon.
SKY_TOP = (150, 185, 225)
SKY_HORIZON = (225, 235, 245)
#: Reference-marker colour (RGBA, 0–1): translucent green.
MARKER_RGBA = (0.10, 0.75, 0.25, 0.55)

_MARKER_Y = 0.12  # [m] behind the robot's plane, so the robot is drawn in front of it
_MARKER_HEIGHT = 0.8  # [m]
_EMPTY_DEPTH = 0.999999  # TinyRenderer's depth buffer is 1 where nothing was drawn
_FAR_AWAY = 1.0e4  # [m] where the marker is parked when there is no reference


@dataclass(frozen=True)
class CameraConfig:
    """Where the side-on camera looks from.

    Attributes:
        distance: camera distance from the robot's plane, along −y [m].
        height: camera eye height [m].
        target_height: height of the point looked at [m].
        fov: vertical field of view [deg].
        near, far: clip planes [m].
        resolution_scale: render at this fraction of the output size and scale the
            image up (0.75 takes about 45 % less time, a little softer); 1 by default.
    """

    distance: float = 2.0
    height: float = 0.62
    target_height: float = 0.30
    fov: float = 40.0
    near: float = 0.05
    far: float = 30.0
    resolution_scale: float = 1.0


@dataclass(frozen=True)
class LightConfig:
    """TinyRenderer lighting (see ``pybullet.getCameraImage``)."""

    direction: tuple[float, float, float] = (-1.0, -2.5, 3.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.55
    diffuse: float = 0.55
    specular: float = 0.15
    shadow: bool = False
    """Shadows double the cost of a TinyRenderer frame; off by default."""


#: The marker body of each sim that has been drawn (scene objects are per sim).
_SCENES: "weakref.WeakKeyDictionary[EWIPSim, int]" = weakref.WeakKeyDictionary()


class Renderer:
    """Render frames of a live :class:`EWIPSim` with TinyRenderer.

    Args:
        sim: the simulation to draw; the renderer uses its client (``sim.client_id``).
        width, height: image size [px].
        camera: camera placement; the camera follows the robot's x unless
            :meth:`render` is given ``camera_x``.
        light: lighting.
        composite: compose frames from a cached backdrop and TinyRenderer windows
            around the robot and the marker (the module's docstring); ``False``
            renders every frame whole. Same scene, 5–8× faster.

    On the first :meth:`render` of a sim, its ground gets a checker texture (its
    visual only) and a reference marker is added; the marker is a visual-only
    body (no collision shape, no mass), shared by all renderers of that sim.
    """

    def __init__(self, sim: EWIPSim, width: int = 640, height: int = 480,
                 camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig(),
                 composite: bool = True) -> None:
        if not isinstance(sim, EWIPSim):
            raise TypeError(f"sim must be an EWIPSim, got {type(sim).__name__}")
        width, height = int(width), int(height)
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ValueError(f"image size must be within 16..4096 px, got {width}×{height}")
        self.sim = sim
        self.width, self.height = width, height
        self.camera, self.light = camera, light
        if not 0.1 <= camera.resolution_scale <= 1.0:
            raise ValueError(f"camera.resolution_scale must be in [0.1, 1], got {camera.resolution_scale!r}")
        self._render_size = (max(16, round(width * camera.resolution_scale)),
                             max(16, round(height * camera.resolution_scale)))
        self._cid = sim.client_id
        self._marker_id: int | None = None
        self.composite = bool(composite)
        rw, rh = self._render_size
        self._camera_model = _CameraModel(camera, rw, rh)
        self._projection = self._camera_model.projection(0, rw, 0, rh)
        self._backdrop: _Backdrop | None = None

    # ------------------------------------------------------------ the scene
    def _ensure_scene(self) -> None:
        if self._marker_id is not None:
            return
        # The scene is made once per sim and shared by all its renderers.
        scene = _SCENES.get(self.sim)
        if scene is None:
            scene = _SCENES[self.sim] = _make_scene(self.sim)
        self._marker_id = scene
        # The sky, painted where nothing was drawn: a vertical gradient, cheaper
        # than a backdrop body (a large triangle costs TinyRenderer ~10 ms).
        rw, rh = self._render_size
        top, bottom = np.array(SKY_TOP, dtype=float), np.array(SKY_HORIZON, dtype=float)
        w = np.linspace(0.0, 1.0, rh)[:, None]
        self._sky = np.ascontiguousarray(np.broadcast_to(
            ((1 - w) * top + w * bottom).astype(np.uint8)[:, None, :], (rh, rw, 3)))

    def _place_marker(self, reference_x: float | None) -> None:
        x = _FAR_AWAY if reference_x is None or not math.isfinite(reference_x) else float(reference_x)
        pybullet.resetBasePositionAndOrientation(self._marker_id, [x, _MARKER_Y, 0], [0, 0, 0, 1],
                                                 physicsClientId=self._cid)

    # ------------------------------------------------------------ rendering
    def render(self, reference_x: float | None = None, camera_x: float | None = None) -> np.ndarray:
        """One RGB frame ``(height, width, 3)`` uint8 of the sim's current state.

        Args:
            reference_x: where to draw the reference marker [m]; ``None`` hides it.
            camera_x: the x the camera centres on [m]; the robot's x by default.
        """
        self._ensure_scene()
        self._place_marker(reference_x)
        if camera_x is None:
            camera_x = float(self.sim.state()[0])
        rw, rh = self._render_size
        # Shadows fall outside the windows, and other bodies are not in the backdrop: render those whole.
        if (self.composite and not self.light.shadow
                and pybullet.getNumBodies(physicsClientId=self._cid) == 3):  # ground, robot, marker
            rgb = self._render_composite(camera_x, reference_x)
        else:
            rgb = self._shot(camera_x, 0, rw, 0, rh)
        if (rw, rh) != (self.width, self.height):
            rgb = cv2.resize(rgb, (self.width, self.height), interpolation=cv2.INTER_LINEAR)
        return rgb


    def _shot(self, camera_x: float, c0: int, c1: int, r0: int, r1: int, cid: int | None = None,
              sky: np.ndarray | None = None) -> np.ndarray:
        """TinyRenderer's RGB image of the window ``[r0, r1) x [c0, c1)`` of the frame (pixels; the
        frame may be extended past its width), the sky painted where nothing was drawn."""
        cid = self._cid if cid is None else cid
        cam, light = self.camera, self.light
        view = pybullet.computeViewMatrix(
            cameraEyePosition=[camera_x, -cam.distance, cam.height],
            cameraTargetPosition=[camera_x, 0.0, cam.target_height],
            cameraUpVector=[0, 0, 1], physicsClientId=cid)
        w, h = c1 - c0, r1 - r0
        _, _, rgba, depth, _ = pybullet.getCameraImage(
            w, h, view, self._camera_model.projection(c0, c1, r0, r1),
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=int(light.shadow),
            lightDirection=list(light.direction), lightColor=list(light.color),
            lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse,
            lightSpecularCoeff=light.specular,
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
            physicsClientId=cid)
        rgb = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)
        sky = self._sky[r0:r1, :1] if sky is None else sky
        np.copyto(rgb, np.broadcast_to(sky, rgb.shape), where=np.asarray(depth).reshape(h, w, 1) >= _EMPTY_DEPTH)
        return rgb

    def _render_composite(self, camera_x: float, reference_x: float | None) -> np.ndarray:
        if self._backdrop is None:
            self._backdrop = _Backdrop.render(self)
        rgb = self._backdrop.at(camera_x)
        cm = self._camera_model
        boxes = [cm.pixel_box(_robot_corners(self.sim), camera_x)]
        if reference_x is not None and math.isfinite(reference_x):
            boxes.append(cm.pixel_box(_marker_corners(float(reference_x)), camera_x))
        for c0, c1, r0, r1 in _merge_boxes([b for b in boxes if b is not None]):
            rgb[r0:r1, c0:c1] = self._shot(camera_x, c0, c1, r0, r1)
        return rgb


class _CameraModel:
    """The side-on camera's pinhole geometry: frusta of pixel windows, and world points to pixels."""

    def __init__(self, camera: CameraConfig, width: int, height: int) -> None:
        self.camera, self.width, self.height = camera, width, height
        self.top = camera.near * math.tan(math.radians(camera.fov) / 2)   # frustum half-height at near
        self.right = self.top * width / height
        self.focal = (height / 2) / math.tan(math.radians(camera.fov) / 2)   # [px]
        # Camera axes: right = +x; forward and up in the y-z plane (the camera neither yaws nor rolls).
        dy, dz = camera.distance, camera.target_height - camera.height
        n = math.hypot(dy, dz)
        self.forward = np.array([0.0, dy / n, dz / n])
        self.up = np.array([0.0, -dz / n, dy / n])

    def projection(self, c0: int, c1: int, r0: int, r1: int) -> list[float]:
        """The projection matrix of pixel columns [c0, c1) and rows [r0, r1) (row 0 at the top)."""
        sx, sy = 2 * self.right / self.width, 2 * self.top / self.height
        return list(pybullet.computeProjectionMatrix(
            -self.right + sx * c0, -self.right + sx * c1, self.top - sy * r1, self.top - sy * r0,
            self.camera.near, self.camera.far))

    def row_depth(self) -> np.ndarray:
        """Each row's eye depth of the ground plane z = 0 [m] (inf where the row sees no ground)."""
        y_ndc = 1.0 - 2.0 * (np.arange(self.height) + 0.5) / self.height
        down = self.forward[2] + y_ndc * (self.top / self.camera.near) * self.up[2]  # ray's z per unit depth
        with np.errstate(divide="ignore"):
            depth = np.where(down < 0, -self.camera.height / down, np.inf)
        return np.where(depth < self.camera.far, depth, np.inf)

    def pixel_box(self, points: np.ndarray, camera_x: float, margin: int = 4) -> tuple[int, int, int, int] | None:
        """The pixel window ``(c0, c1, r0, r1)`` that holds ``points`` (world, ``(n, 3)``), clipped to the
        frame; ``None`` when it is empty or a point lies behind the camera."""
        eye = np.array([camera_x, -self.camera.distance, self.camera.height])
        d = points - eye
        depth = d @ self.forward
        if np.any(depth <= self.camera.near):
            return (0, self.width, 0, self.height)   # too close to reason about: the whole frame
        u = self.width / 2 + self.focal * d[:, 0] / depth
        v = self.height / 2 - self.focal * (d @ self.up) / depth
        c0, c1 = max(0, int(math.floor(u.min())) - margin), min(self.width, int(math.ceil(u.max())) + margin)
        r0, r1 = max(0, int(math.floor(v.min())) - margin), min(self.height, int(math.ceil(v.max())) + margin)
        return (c0, c1, r0, r1) if c1 > c0 and r1 > r0 else None


class _Backdrop:
    """Ground and sky, rendered once from x = 0 and wider than the frame, shifted row by row to any x."""

    def __init__(self, image: np.ndarray, shift_per_m: np.ndarray, period: np.ndarray, width: int) -> None:
        self.image, self.shift_per_m, self.period, self.width = image, shift_per_m, period, width
        h = image.shape[0]
        self._cols = np.arange(width, dtype=np.float32)[None, :]
        self._rows = np.repeat(np.arange(h, dtype=np.float32)[:, None], width, axis=1)

    @classmethod
    def render(cls, renderer: "Renderer") -> "_Backdrop":
        cm = renderer._camera_model
        depth = cm.row_depth()
        ground = np.isfinite(depth)
        shift_per_m = np.where(ground, cm.focal / np.where(ground, depth, 1.0), 0.0)   # [px / m]
        period = np.where(ground, 2 * GROUND_SQUARE * shift_per_m, 1.0)   # the checker's repeat [px]
        extra = int(math.ceil(period.max())) + 2
        backdrop = EWIPSim(renderer.sim.params)   # a private world: the robot parked out of view
        try:
            _make_scene(backdrop)
            parked = np.zeros(STATE_DIM)
            parked[:2] = (_FAR_AWAY, renderer.sim.params.wheel_radius)
            parked[4] = renderer.sim.params.link_length_min
            backdrop.reset(parked)
            image = renderer._shot(0.0, 0, cm.width + extra, 0, cm.height, cid=backdrop.client_id,
                                   sky=renderer._sky[:, :1])
        finally:
            backdrop.close()
        return cls(image, shift_per_m, period, cm.width)

    def at(self, camera_x: float) -> np.ndarray:
        """The backdrop seen from ``camera_x`` [m]: ``(height, width, 3)`` uint8."""
        shift = np.mod(self.shift_per_m * camera_x, self.period).astype(np.float32)
        return cv2.remap(self.image, self._cols + shift[:, None], self._rows, cv2.INTER_LINEAR)


def _robot_corners(sim: EWIPSim) -> np.ndarray:
    """Points that bound the robot as drawn (world, ``(n, 3)``): the wheel's and the bob's boxes, and the
    rod, which is visual only (no collision box), from the axle through the bob to its full length."""
    c, rid, links, p = sim.client_id, sim.robot_id, sim.link_ids, sim.params
    wheel = np.array(pybullet.getAABB(rid, links["wheel"], physicsClientId=c))
    bob = np.array(pybullet.getAABB(rid, links["bob"], physicsClientId=c))
    axle, bob_centre = wheel.mean(axis=0), bob.mean(axis=0)
    along = bob_centre - axle
    rod_end = axle + along * (p.rod_length / max(float(np.linalg.norm(along)), 1e-9))
    pad = p.rod_radius + 0.01
    ends = np.array([[e[0] + dx, e[1] + dy, e[2] + dz] for e in (axle, rod_end)
                     for dx in (-pad, pad) for dy in (-pad, pad) for dz in (-pad, pad)])
    boxes = [np.array([(x, y, z) for x in b[:, 0] for y in b[:, 1] for z in b[:, 2]]) for b in (wheel, bob)]
    return np.concatenate([ends, *boxes])


def _marker_corners(x: float) -> np.ndarray:
    """The corners of the reference marker's box (post and foot; see :func:`_make_scene`)."""
    return np.array([(x + dx, y, z) for dx in (-0.02, 0.02) for y in (-0.25, 0.25)
                     for z in (0.0, _MARKER_HEIGHT)])


def _merge_boxes(boxes: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Pixel windows, two merged into one where that adds little area (one render costs less than two)."""
    if len(boxes) == 2:
        (a0, a1, b0, b1), (c0, c1, d0, d1) = boxes
        union = (min(a0, c0), max(a1, c1), min(b0, d0), max(b1, d1))
        area = lambda q: (q[1] - q[0]) * (q[3] - q[2])  # noqa: E731
        if area(union) <= 1.25 * (area(boxes[0]) + area(boxes[1])):
            return [union]
    return boxes


def _make_scene(sim: EWIPSim) -> int:
    """Retexture the sim's ground and add the reference marker; returns the marker's body id."""
    cid = sim.client_id
    # The sim's ground is a collision-only plane, which TinyRenderer draws with a
    # default 1 m checker; give it a finer, calmer checker (its visual only).
    with tempfile.TemporaryDirectory(prefix="ewip_render_") as tmp:
        texture_id = pybullet.loadTexture(_write_ground_texture(tmp), physicsClientId=cid)
    pybullet.changeVisualShape(sim.ground_id, -1, textureUniqueId=texture_id, rgbaColor=[1, 1, 1, 1],
                               physicsClientId=cid)
    # The marker: a thin vertical post behind the robot with a flat foot on the ground.
    post = [0.008, 0.008, _MARKER_HEIGHT / 2]
    foot = [0.02, 0.25, 0.002]
    marker = pybullet.createVisualShapeArray(
        shapeTypes=[pybullet.GEOM_BOX, pybullet.GEOM_BOX],
        halfExtents=[post, foot],
        visualFramePositions=[[0, 0, _MARKER_HEIGHT / 2], [0, -_MARKER_Y, 0.003]],
        rgbaColors=[list(MARKER_RGBA), list(MARKER_RGBA)],
        physicsClientId=cid,
    )
    # Visual only: no collision shape, no mass.
    return pybullet.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=marker,
        basePosition=[_FAR_AWAY, _MARKER_Y, 0], physicsClientId=cid)


def _write_ground_texture(folder: str) -> str:
    """Write the ground's checker PNG into ``folder`` and return its path.

    The plane TinyRenderer draws repeats its texture every 2 m, so an 8×8 checker
    gives squares of :data:`GROUND_SQUARE` = 0.25 m.
    """
    n, tile = 8, 16
    light, dark = (np.array(c, dtype=np.uint8)[::-1] for c in GROUND_COLORS)  # cv2 writes BGR
    i, j = np.indices((n * tile, n * tile)) // tile
    image = np.where(((i + j) % 2 == 0)[..., None], light, dark).astype(np.uint8)
    path = os.path.join(folder, "checker.png")
    if not cv2.imwrite(path, image):
        raise RuntimeError(f"could not write the ground texture {path}")
    return path


# ---------------------------------------------------------------- recorded states
def _render_safe(params: EWIPParams, state: np.ndarray) -> np.ndarray:
    """A state :meth:`EWIPSim.reset` accepts: finite and inside the joint limits (only drawn)."""
    s = np.nan_to_num(np.asarray(state, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    s[2] = np.clip(s[2], -np.pi / 2, np.pi / 2)
    s[4] = np.clip(s[4], params.link_length_min, params.link_length_max)
    return s


class StateRenderer:
    """Renders recorded 10-states through a private :class:`EWIPSim` it owns."""

    def __init__(self, params: EWIPParams = EWIPParams(), width: int = 640, height: int = 480,
                 camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig(),
                 composite: bool = True, terrain=None) -> None:
        self.params = params
        self.sim = EWIPSim(params)
        if terrain is not None:  # EWIP-Jump-v0's step, drawn where the robot met it
            from .envs.jump import add_step

            add_step(self.sim, terrain)
        self.renderer = Renderer(self.sim, width, height, camera, light, composite)

    def render_state(self, state: Sequence[float], reference_x: float | None = None) -> np.ndarray:
        """Reset the private sim to ``state`` and render it."""
        self.sim.reset(_render_safe(self.params, state))
        return self.renderer.render(reference_x)

    def render_many(self, states: np.ndarray, references: Sequence[float | None] | None = None) -> np.ndarray:
        """Frames ``(n, height, width, 3)`` uint8 of ``n`` states."""
        states = _check_states(states)
        refs = _check_references(references, len(states))
        out = np.empty((len(states), self.renderer.height, self.renderer.width, 3), dtype=np.uint8)
        for k, state in enumerate(states):
            out[k] = self.render_state(state, refs[k])
        return out

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> "StateRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_states(states) -> np.ndarray:
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != STATE_DIM:
        raise ValueError(f"states must have shape (n, {STATE_DIM}), got {states.shape}")
    return states


def _check_references(references, n: int) -> list[float | None]:
    """References as one ``float | None`` per frame (accepts ``None``, (n,) or (n, 2) arrays of x[, z])."""
    if references is None:
        return [None] * n
    refs = np.asarray(references, dtype=float)
    if refs.ndim == 2:
        refs = refs[:, 0]
    if refs.shape != (n,):
        raise ValueError(f"references must have one x per state ({n}), got shape {np.shape(references)}")
    return [float(r) if np.isfinite(r) else None for r in refs]


def render_states(params: EWIPParams, states, references=None, width: int = 640, height: int = 480,
                  camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig()) -> np.ndarray:
    """Render recorded 10-states in this process: frames ``(n, height, width, 3)`` uint8.

    Args:
        params: the robot (its shapes are drawn).
        states: ``(n, 10)`` states, one frame each.
        references: reference x per state [m] — ``None``, ``(n,)`` or ``(n, 2)`` (x, z).
    """
    with StateRenderer(params, width, height, camera, light) as r:
        return r.render_many(states, references)


# ---------------------------------------------------------------- process pool
@dataclass(frozen=True)
class RenderTask:
    """A chunk of states to render in one worker."""

    params: EWIPParams
    states: np.ndarray
    references: tuple[float | None, ...]
    width: int = 640
    height: int = 480
    camera: CameraConfig = CameraConfig()
    light: LightConfig = LightConfig()
    terrain: object = None   # a StepTerrain: EWIP-Jump-v0's step, drawn


_WORKER_RENDERERS: dict[tuple, StateRenderer] = {}


def _run_task(task: RenderTask) -> np.ndarray:
    """Render one task with this process's cached :class:`StateRenderer` for its settings."""
    key = (task.params, task.width, task.height, task.camera, task.light, task.terrain)
    renderer = _WORKER_RENDERERS.get(key)
    if renderer is None:
        if len(_WORKER_RENDERERS) >= 4:  # a handful of configurations at most; drop the oldest
            _WORKER_RENDERERS.pop(next(iter(_WORKER_RENDERERS))).close()
        renderer = _WORKER_RENDERERS[key] = StateRenderer(task.params, task.width, task.height,
                                                          task.camera, task.light, terrain=task.terrain)
    return renderer.render_many(task.states, list(task.references))


def _warm_up() -> None:
    """A worker's first task: nothing, once the modules it renders with are imported."""


def _close_worker_renderers() -> None:
    while _WORKER_RENDERERS:
        _WORKER_RENDERERS.popitem()[1].close()


def make_tasks(params: EWIPParams, states, references=None, width: int = 640, height: int = 480,
               chunk_size: int = 16, camera: CameraConfig = CameraConfig(),
               light: LightConfig = LightConfig()) -> list[RenderTask]:
    """Split a recorded rollout into :class:`RenderTask` chunks of ``chunk_size`` frames."""
    states = _check_states(states)
    refs = _check_references(references, len(states))
    chunk_size = max(1, int(chunk_size))
    return [RenderTask(params, states[k:k + chunk_size], tuple(refs[k:k + chunk_size]), int(width), int(height),
                       camera, light)
            for k in range(0, len(states), chunk_size)]


class RenderPool:
    """A ``spawn`` process pool of renderers; each worker owns its own EWIPSim.

    With ``workers <= 1`` it renders in this process instead (same results).
    Keep one open to render several rollouts without paying the start-up
    (a second or two per worker) each time::

        with RenderPool(2) as pool:
            frames = pool.render(params, states, references)

    As with any ``spawn`` pool, a script that uses it must guard its entry point
    with ``if __name__ == "__main__":``; a worker that cannot start raises
    ``BrokenProcessPool`` rather than hanging.
    """

    def __init__(self, workers: int = 2) -> None:
        self.workers = max(1, int(workers))
        self._pool: ProcessPoolExecutor | None = None
        if self.workers > 1:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def start(self) -> "RenderPool":
        """Start the workers now (each imports the renderer, a second or two) rather than at the first
        render, so that they start while the caller does other work; returns the pool."""
        if self._pool is not None:
            for future in [self._pool.submit(_warm_up) for _ in range(self.workers)]:
                future.add_done_callback(lambda f: f.exception())  # a failed start shows at the first render
        return self

    def imap(self, tasks: Iterable[RenderTask]) -> Iterator[np.ndarray]:
        """Render tasks, yielding each task's frames ``(n, H, W, 3)`` in order.

        At most two tasks per worker are in flight, so memory stays bounded
        however slowly the caller consumes the frames.
        """
        if self._pool is None:
            try:
                for task in tasks:
                    yield _run_task(task)
            finally:
                _close_worker_renderers()
            return
        window: deque = deque()
        try:
            for task in tasks:
                window.append(self._pool.submit(_run_task, task))
                if len(window) >= 2 * self.workers:
                    yield window.popleft().result()
            while window:
                yield window.popleft().result()
        finally:
            for future in window:
                future.cancel()

    def render(self, params: EWIPParams, states, references=None, width: int = 640, height: int = 480,
               chunk_size: int | None = None, camera: CameraConfig = CameraConfig(),
               light: LightConfig = LightConfig()) -> np.ndarray:
        """Frames ``(n, height, width, 3)`` uint8 of recorded states, split over the workers."""
        states = _check_states(states)
        if chunk_size is None:
            chunk_size = default_chunk_size(len(states), self.workers)
        tasks = make_tasks(params, states, references, width, height, chunk_size, camera, light)
        out = np.empty((len(states), int(height), int(width), 3), dtype=np.uint8)
        k = 0
        for frames in self.imap(tasks):
            out[k:k + len(frames)] = frames
            k += len(frames)
        return out

    def close(self, cancel: bool = False) -> None:
        """Shut the workers down (idempotent)."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.shutdown(wait=True, cancel_futures=cancel)

    def __enter__(self) -> "RenderPool":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(cancel=exc_type is not None)


def default_chunk_size(n_frames: int, workers: int) -> int:
    """About four chunks per worker, at most 30 frames each (balance vs. per-task overhead)."""
    return max(1, min(30, math.ceil(n_frames / (4 * max(1, workers)))))


def render_states_parallel(params: EWIPParams, states, references=None, width: int = 640, height: int = 480,
                           workers: int = 2, chunk_size: int | None = None,
                           camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig()) -> np.ndarray:
    """Like :func:`render_states`, over a ``spawn`` pool of ``workers`` processes (same frames)."""
    with RenderPool(workers) as pool:
        return pool.render(params, states, references, width, height, chunk_size, camera, light)
