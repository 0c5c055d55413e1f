"""Headless rendering of the E-WIP with PyBullet's TinyRenderer.

:class:`Renderer` draws one frame of a live :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`: a
side-on camera (looking along +y at the x–z plane) that follows the robot in x, a
checkered ground so that motion reads, and a translucent green marker at the
reference x. Everything it adds to the sim's world is visual only (no collision
shape, no mass), so the physics is the same with or without a renderer.

Recorded rollouts are rendered from their logged 10-states by :mod:`ewip_bullet.media.replay`,
which resets a private EWIPSim to each state in turn, in this process or over a process pool.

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
import os
import tempfile
import weakref
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet

from ..robots.ewip.sim import STATE_DIM, EWIPSim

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
        texture_id = pybullet.loadTexture(write_ground_texture(tmp), physicsClientId=cid)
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


def write_ground_texture(folder: str) -> str:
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
