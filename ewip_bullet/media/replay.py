"""Frames of recorded rollouts: their logged 10-states rendered through a private EWIPSim.

:class:`StateRenderer` resets a private :class:`~ewip_bullet.robots.ewip.sim.EWIPSim` to each state in
turn and draws it with :class:`~ewip_bullet.media.render.Renderer`; :func:`render_states` does that in
this process. :func:`render_states_parallel` (or a :class:`RenderPool` kept open across calls) splits a
rollout's states into :class:`RenderTask` chunks over a ``spawn`` process pool, every worker with a
StateRenderer of its own for each chunk's settings: the same frames.

This module, not :mod:`~ewip_bullet.media.render`, draws EWIP-Jump-v0's step (``terrain``): the env
renders its frames through ``render``, so ``render`` must not import the env.
"""

from __future__ import annotations

import math
import multiprocessing
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Iterable, Iterator, Sequence

import numpy as np

from ..envs.jump import add_step
from ..robots.ewip.params import EWIPParams
from ..robots.ewip.sim import STATE_DIM, EWIPSim
from .render import CameraConfig, LightConfig, Renderer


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
            add_step(self.sim, terrain)
        self.renderer = Renderer(self.sim, width, height, camera, light, composite)

    def render_state(self, state: Sequence[float], reference_x: float | None = None) -> np.ndarray:
        """Reset the private sim to ``state`` and render it."""
        self.sim.reset(_render_safe(self.params, state))
        return self.renderer.render(reference_x)

    def render_many(self, states: np.ndarray, references: Sequence[float | None] | None = None) -> np.ndarray:
        """Frames ``(n, height, width, 3)`` uint8 of ``n`` states."""
        states = check_states(states)
        refs = check_references(references, len(states))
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


def check_states(states) -> np.ndarray:
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != STATE_DIM:
        raise ValueError(f"states must have shape (n, {STATE_DIM}), got {states.shape}")
    return states


def check_references(references, n: int) -> list[float | None]:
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
    states = check_states(states)
    refs = check_references(references, len(states))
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
        states = check_states(states)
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
