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

TinyRenderer is a CPU rasteriser: a 640×480 frame takes 50–75 ms of CPU without
shadows (about twice that with), so shadows are off by default.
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

    On the first :meth:`render` of a sim, its ground gets a checker texture (its
    visual only) and a reference marker is added; the marker is a visual-only
    body (no collision shape, no mass), shared by all renderers of that sim.
    """

    def __init__(self, sim: EWIPSim, width: int = 640, height: int = 480,
                 camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig()) -> None:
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
        self._projection = pybullet.computeProjectionMatrixFOV(
            camera.fov, width / height, camera.near, camera.far, physicsClientId=self._cid)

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
        cam, light = self.camera, self.light
        view = pybullet.computeViewMatrix(
            cameraEyePosition=[camera_x, -cam.distance, cam.height],
            cameraTargetPosition=[camera_x, 0.0, cam.target_height],
            cameraUpVector=[0, 0, 1], physicsClientId=self._cid)
        rw, rh = self._render_size
        _, _, rgba, depth, _ = pybullet.getCameraImage(
            rw, rh, view, self._projection,
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=int(light.shadow),
            lightDirection=list(light.direction), lightColor=list(light.color),
            lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse,
            lightSpecularCoeff=light.specular,
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self._cid)
        rgb = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(rh, rw, 4), cv2.COLOR_RGBA2RGB)
        np.copyto(rgb, self._sky, where=np.asarray(depth).reshape(rh, rw, 1) >= _EMPTY_DEPTH)
        if (rw, rh) != (self.width, self.height):
            rgb = cv2.resize(rgb, (self.width, self.height), interpolation=cv2.INTER_LINEAR)
        return rgb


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
                 camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig()) -> None:
        self.params = params
        self.sim = EWIPSim(params)
        self.renderer = Renderer(self.sim, width, height, camera, light)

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


_WORKER_RENDERERS: dict[tuple, StateRenderer] = {}


def _run_task(task: RenderTask) -> np.ndarray:
    """Render one task with this process's cached :class:`StateRenderer` for its settings."""
    key = (task.params, task.width, task.height, task.camera, task.light)
    renderer = _WORKER_RENDERERS.get(key)
    if renderer is None:
        if len(_WORKER_RENDERERS) >= 4:  # a handful of configurations at most; drop the oldest
            _WORKER_RENDERERS.pop(next(iter(_WORKER_RENDERERS))).close()
        renderer = _WORKER_RENDERERS[key] = StateRenderer(task.params, task.width, task.height,
                                                          task.camera, task.light)
    return renderer.render_many(task.states, list(task.references))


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
