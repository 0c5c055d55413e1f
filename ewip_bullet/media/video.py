"""MP4 videos of rollouts: encoding, text overlays, side-by-side grids.

Files are MP4s that browsers play: H.264 (``libx264``, pixel format yuv420p,
``+faststart``) through PyAV, or, when PyAV or its H.264 encoder is missing,
VP9 (``vp09``) through OpenCV. :func:`video_backend` says which one is used.

A rollout is rendered from its logged states (see :mod:`ewip_bullet.media.render`),
resampled to the video rate: frame ``k`` shows the logged sample nearest to
``t[0] + k / fps``, and a log spanning ``T`` seconds gives ``round(T · fps)``
frames. The expensive part is the rendering (~50–120 ms a 640×480 frame), so:

* :func:`write_rollout_videos` renders every controller's frames once and writes
  each controller's video *and* the side-by-side video in one streaming pass
  (memory stays bounded: a few chunks of frames at a time). Use it in evaluations.
* :func:`write_rollout_video` is the one-video convenience; :class:`VideoWriter`,
  :func:`overlay_text` and :func:`side_by_side` are the pieces.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from contextlib import ExitStack
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np

from ..robots.ewip.params import EWIPParams
from .render import CameraConfig, LightConfig
from .replay import RenderPool, RenderTask, check_states

FPS = 30
WIDTH, HEIGHT = 640, 480
#: H.264 encoders tried in order through PyAV.
_H264_ENCODERS = ("libx264", "h264", "libopenh264")


class VideoError(RuntimeError):
    """No working video encoder, or the encoder failed."""


# ---------------------------------------------------------------- backends
def _pyav_encoder() -> str | None:
    try:  # PyAV (~0.5 s to import) only when a video is written; without it OpenCV's VP9 writes them
        import av
    except ImportError:
        return None
    available = getattr(av, "codecs_available", set())
    for name in _H264_ENCODERS:
        if name not in available:
            continue
        try:
            codec = av.codec.Codec(name, "w")
        except Exception:
            continue
        if "yuv420p" in {f.name for f in (codec.video_formats or [])} or not codec.video_formats:
            return name
    return None


def _opencv_vp9_works() -> bool:
    with tempfile.TemporaryDirectory(prefix="ewip_vp9_") as tmp:
        w = cv2.VideoWriter(os.path.join(tmp, "probe.mp4"), cv2.VideoWriter_fourcc(*"vp09"), FPS, (64, 48))
        ok = w.isOpened()
        w.release()
    return ok


_BACKEND: tuple[str, str] | None = None


def video_backend() -> tuple[str, str]:
    """``(library, codec)`` used to write MP4s: ``("pyav", "libx264")`` or ``("opencv", "vp09")``.

    Raises :class:`VideoError` when neither PyAV with an H.264 encoder nor
    OpenCV with VP9 is available.
    """
    global _BACKEND
    if _BACKEND is None:
        encoder = _pyav_encoder()
        if encoder is not None:
            _BACKEND = ("pyav", encoder)
        elif _opencv_vp9_works():
            _BACKEND = ("opencv", "vp09")
        else:
            raise VideoError(
                "cannot write MP4 videos: need PyAV with an H.264 encoder (pip install av) "
                "or OpenCV built with FFmpeg's VP9 encoder (pip install opencv-python-headless)")
    return _BACKEND


def _check_output_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"video path must end in .mp4, got {str(path)!r}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise FileNotFoundError(f"cannot write video {str(path)!r}: directory {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise NotADirectoryError(f"cannot write video {str(path)!r}: {str(parent)!r} is not a directory")
    if path.is_dir():
        raise IsADirectoryError(f"cannot write video {str(path)!r}: it is a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"cannot write video {str(path)!r}: directory {str(parent)!r} is not writable")
    return path


class VideoWriter:
    """Write RGB frames to an MP4 file (H.264/yuv420p via PyAV, else VP9 via OpenCV).

    Args:
        path: the ``.mp4`` file; its directory must exist and be writable.
        fps: frames per second.
        width, height: frame size [px]; taken from the first frame when omitted.
            Both must be even (yuv420p).
        backend: ``"pyav"`` or ``"opencv"`` to force one; the best available by default.
        crf, preset: x264 quality (lower crf is better) and speed.

    Use as a context manager; :meth:`write` takes ``(height, width, 3)`` uint8 RGB.
    """

    def __init__(self, path: str | os.PathLike, fps: float = FPS, width: int | None = None,
                 height: int | None = None, backend: str | None = None, crf: int = 23,
                 preset: str = "veryfast") -> None:
        self.path = _check_output_path(path)
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.fps = fps
        if backend is None:
            self.backend, self.codec = video_backend()
        elif backend == "pyav":
            encoder = _pyav_encoder()
            if encoder is None:
                raise VideoError("PyAV with an H.264 encoder is not available (pip install av)")
            self.backend, self.codec = "pyav", encoder
        elif backend == "opencv":
            if not _opencv_vp9_works():
                raise VideoError("OpenCV cannot write VP9 in MP4 here")
            self.backend, self.codec = "opencv", "vp09"
        else:
            raise ValueError(f"backend must be 'pyav', 'opencv' or None, got {backend!r}")
        self.crf, self.preset = int(crf), str(preset)
        self.width, self.height = width, height
        self.frames_written = 0
        self._container = self._stream = self._cv_writer = None
        self._closed = False
        if width is not None and height is not None:
            self._open(int(width), int(height))

    def _open(self, width: int, height: int) -> None:
        if width % 2 or height % 2 or width < 2 or height < 2:
            raise ValueError(f"video frame size must be even (yuv420p), got {width}×{height}")
        self.width, self.height = width, height
        if self.backend == "pyav":
            import av  # as in _pyav_encoder: only when a video is written

            try:
                self._container = av.open(str(self.path), mode="w", format="mp4",
                                          container_options={"movflags": "+faststart"})
            except OSError as e:
                raise OSError(f"cannot write video {str(self.path)!r}: {e}") from e
            try:
                x264 = {"crf": str(self.crf), "preset": self.preset}
                stream = self._container.add_stream(self.codec, rate=_fps_fraction(self.fps),
                                                    options=x264 if self.codec in ("libx264", "h264") else {})
                stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
                self._stream = stream
            except Exception as e:
                self._container.close()
                raise VideoError(f"could not set up the {self.codec} encoder for {str(self.path)!r}: {e}") from e
        else:
            self._cv_writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"vp09"), float(self.fps),
                                              (width, height))
            if not self._cv_writer.isOpened():
                raise VideoError(f"OpenCV could not open {str(self.path)!r} for writing VP9")

    def write(self, frame: np.ndarray) -> None:
        """Append one ``(height, width, 3)`` uint8 RGB frame."""
        if self._closed:
            raise ValueError("VideoWriter is closed")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frame must be (H, W, 3) uint8 RGB, got {frame.shape} {frame.dtype}")
        if self._container is None and self._cv_writer is None:
            self._open(frame.shape[1], frame.shape[0])
        if frame.shape[:2] != (self.height, self.width):
            raise ValueError(f"frame size {frame.shape[1]}×{frame.shape[0]} differs from the video's "
                             f"{self.width}×{self.height}")
        if self.backend == "pyav":
            import av  # as in _pyav_encoder: only when a video is written

            vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
            for packet in self._stream.encode(vf):
                self._container.mux(packet)
        else:
            self._cv_writer.write(np.ascontiguousarray(frame[:, :, ::-1]))
        self.frames_written += 1

    def close(self) -> None:
        """Flush the encoder and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._container is not None:
            try:
                for packet in self._stream.encode(None):
                    self._container.mux(packet)
            finally:
                self._container.close()
        if self._cv_writer is not None:
            self._cv_writer.release()

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _fps_fraction(fps: float):
    return Fraction(fps).limit_denominator(1001)


# ---------------------------------------------------------------- drawing
def overlay_text(frame: np.ndarray, lines: Sequence[str], origin: tuple[int, int] = (8, 8),
                 scale: float | None = None, color: tuple[int, int, int] = (255, 255, 255),
                 background: tuple[int, int, int] = (20, 20, 28), alpha: float = 0.65) -> np.ndarray:
    """A copy of ``frame`` (RGB) with ``lines`` of text on a dark translucent box at ``origin``.

    ``scale`` is the font scale (by default proportional to the frame height:
    0.55 at 480 px).
    """
    out = np.array(frame, dtype=np.uint8, copy=True)
    lines = [str(s) for s in lines if s is not None and str(s) != ""]
    if not lines:
        return out
    h, w = out.shape[:2]
    if scale is None:
        scale = max(0.3, 0.55 * h / 480)
    font = cv2.FONT_HERSHEY_SIMPLEX
    thickness = 1 if scale < 0.7 else 2
    sizes = [cv2.getTextSize(s, font, scale, thickness) for s in lines]
    line_h = max(sz[1] + base for sz, base in sizes)
    gap = max(2, int(round(0.35 * line_h)))
    pad = max(3, int(round(0.4 * line_h)))
    box_w = max(sz[0] for sz, _ in sizes) + 2 * pad
    box_h = len(lines) * line_h + (len(lines) - 1) * gap + 2 * pad
    x0, y0 = int(origin[0]), int(origin[1])
    x1, y1 = min(w, x0 + box_w), min(h, y0 + box_h)
    if x1 > x0 and y1 > y0:
        region = out[y0:y1, x0:x1].astype(np.float32)
        region = (1 - alpha) * region + alpha * np.asarray(background, dtype=np.float32)
        out[y0:y1, x0:x1] = region.astype(np.uint8)
    y = y0 + pad
    for s, (sz, base) in zip(lines, sizes):
        y += sz[1]
        cv2.putText(out, s, (x0 + pad, y), font, scale, tuple(int(c) for c in color), thickness, cv2.LINE_AA)
        y += base + gap + (line_h - sz[1] - base)
    return out


def _even(n: float) -> int:
    return max(2, int(n) // 2 * 2)


def grid_shape(n: int, cols: int | None = None) -> tuple[int, int]:
    """``(rows, cols)`` of the side-by-side grid for ``n`` tiles (at most 3 columns by default)."""
    if n < 1:
        raise ValueError("need at least one tile")
    cols = min(n, 3) if cols is None else max(1, min(int(cols), n))
    return math.ceil(n / cols), cols


def tile_size(n: int, frame_size: tuple[int, int] = (WIDTH, HEIGHT), max_width: int = 1280,
              cols: int | None = None) -> tuple[int, int]:
    """``(width, height)`` of one tile: frames scaled down (never up) to fit ``max_width``, even."""
    _, cols = grid_shape(n, cols)
    fw, fh = frame_size
    w = min(fw, max_width // cols)
    return _even(w), _even(w * fh / fw)


def side_by_side(frames: Sequence[np.ndarray], labels: Sequence[str] | None = None, cols: int | None = None,
                 max_width: int = 1280, tile: tuple[int, int] | None = None,
                 background: tuple[int, int, int] = (30, 30, 36)) -> np.ndarray:
    """Tile frames of several controllers into one RGB frame (a grid, even dimensions).

    Each frame is scaled to the tile size (by default so the grid is at most
    ``max_width`` wide; 6 frames of 640×480 give a 3×2 grid of 426×320 tiles,
    1278×640) and, when ``labels`` are given, labelled in its top-left corner.
    Labels may be strings or lists of lines.
    """
    if len(frames) == 0:
        raise ValueError("side_by_side needs at least one frame")
    if labels is not None and len(labels) != len(frames):
        raise ValueError(f"got {len(labels)} labels for {len(frames)} frames")
    rows, cols = grid_shape(len(frames), cols)
    fh, fw = np.asarray(frames[0]).shape[:2]
    tw, th = tile if tile is not None else tile_size(len(frames), (fw, fh), max_width, cols)
    out = np.empty((rows * th, cols * tw, 3), dtype=np.uint8)
    out[:] = background
    for i, frame in enumerate(frames):
        frame = np.asarray(frame, dtype=np.uint8)
        if frame.shape[:2] != (th, tw):
            frame = cv2.resize(frame, (tw, th), interpolation=cv2.INTER_AREA)
        if labels is not None and labels[i] is not None:
            lines = [labels[i]] if isinstance(labels[i], str) else list(labels[i])
            frame = overlay_text(frame, lines, origin=(4, 4))
        r, c = divmod(i, cols)
        out[r * th:(r + 1) * th, c * tw:(c + 1) * tw] = frame
    # A thin dark line between tiles.
    for c in range(1, cols):
        out[:, c * tw - 1:c * tw + 1] = background
    for r in range(1, rows):
        out[r * th - 1:r * th + 1, :] = background
    return out


# ---------------------------------------------------------------- rollouts
@dataclass
class Rollout:
    """A logged rollout to render.

    Attributes:
        name: the controller's name, drawn on the video and used for its file name.
        t: the log's times [s], shape ``(n,)``, non-decreasing.
        states: the logged 10-states, shape ``(n, 10)``.
        references: reference x per sample — ``None``, ``(n,)``, ``(n, 2)`` (x, z) —
            or a :class:`~ewip_bullet.trajectory.Trajectory` / callable ``t -> x``.
        params: the robot drawn (the call's ``params`` when ``None``).
    """

    name: str
    t: np.ndarray
    states: np.ndarray
    references: object = None
    params: EWIPParams | None = None
    _frame_times: np.ndarray = field(init=False, repr=False)
    _frame_states: np.ndarray = field(init=False, repr=False)
    _frame_refs: list = field(init=False, repr=False)

    @classmethod
    def of(cls, r) -> "Rollout":
        """A :class:`Rollout` from itself or a tuple ``(name, t, states, references[, params])``."""
        if isinstance(r, Rollout):
            return r
        if isinstance(r, (tuple, list)) and len(r) in (3, 4, 5):
            return cls(*r)
        raise TypeError("a rollout must be a Rollout or a tuple (name, t, states, references[, params])")

    def resample(self, fps: float) -> None:
        """Pick the logged sample nearest to each video frame time."""
        t = np.asarray(self.t, dtype=float).ravel()
        states = check_states(self.states)
        if len(t) != len(states) or len(t) == 0:
            raise ValueError(f"rollout {self.name!r}: t has {len(t)} samples but states has {len(states)}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise ValueError(f"rollout {self.name!r}: t must be finite and non-decreasing")
        times, idx = frame_indices(t, fps)
        self._frame_times = times
        self._frame_states = states[idx]
        self._frame_refs = _references_at(self.references, t, idx, times, self.name)

    @property
    def n_frames(self) -> int:
        return len(self._frame_times)


def frame_indices(t: np.ndarray, fps: float = FPS) -> tuple[np.ndarray, np.ndarray]:
    """Video frame times ``t[0] + k / fps`` (``round((t[-1] - t[0]) · fps)`` frames, at least one)
    and, for each, the index of the nearest logged sample."""
    t = np.asarray(t, dtype=float).ravel()
    n = max(1, int(round((t[-1] - t[0]) * fps)))
    times = t[0] + np.arange(n) / fps
    j = np.clip(np.searchsorted(t, times), 1, max(1, len(t) - 1))
    if len(t) == 1:
        return times, np.zeros(n, dtype=int)
    left_closer = (times - t[j - 1]) <= (t[j] - times)
    return times, np.where(left_closer, j - 1, j)


def _references_at(references, t, idx, times, name) -> list[float | None]:
    if references is None:
        return [None] * len(idx)
    if hasattr(references, "x_ref"):
        xs = np.asarray(references.x_ref(times), dtype=float)
    elif callable(references):
        xs = np.asarray([references(tk) for tk in times], dtype=float)
        if xs.ndim == 2:
            xs = xs[:, 0]
    else:
        refs = np.asarray(references, dtype=float)
        if refs.ndim == 2:
            refs = refs[:, 0]
        if refs.shape != (len(t),):
            raise ValueError(f"rollout {name!r}: references must have one x per logged sample ({len(t)}), "
                             f"got shape {np.shape(references)}")
        xs = refs[idx]
    return [float(x) if np.isfinite(x) else None for x in np.ravel(xs)]


def slugify(name: str) -> str:
    """A file-name-safe version of a controller's name."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._")
    return slug or "rollout"


def _rollout_lines(r: Rollout, k: int, ended: bool = False) -> list[str]:
    t = r._frame_times[k]
    ref = r._frame_refs[k]
    x = r._frame_states[k, 0]
    lines = [r.name + ("  (ended)" if ended else ""), f"t = {t:5.2f} s"]
    lines.append(f"x_ref = {ref:+.2f} m   x = {x:+.2f} m" if ref is not None else f"x = {x:+.2f} m")
    return lines


@dataclass
class VideoPaths:
    """What :func:`write_rollout_videos` wrote."""

    individual: dict[str, Path]
    side_by_side: Path | None
    frames_rendered: int
    codec: str


def write_rollout_videos(out_dir: str | os.PathLike | None, params: EWIPParams, rollouts: Sequence,
                         side_by_side_name: str | None = "side_by_side.mp4", individual: bool = True,
                         fps: float = FPS, width: int = WIDTH, height: int = HEIGHT, workers: int = 2,
                         chunk_size: int = 10, max_grid_width: int = 1280,
                         camera: CameraConfig = CameraConfig(), light: LightConfig = LightConfig(),
                         paths: Sequence[str | os.PathLike] | None = None,
                         side_by_side_path: str | os.PathLike | None = None,
                         pool: RenderPool | None = None,
                         progress: Callable[[int, int], None] | None = None, terrain=None) -> VideoPaths:
    """Render each rollout once and write its video and the side-by-side video, in one pass.

    Args:
        out_dir: folder for the files (must exist): ``<slug(name)>.mp4`` per
            rollout and ``side_by_side_name``. Ignored for files given by ``paths`` /
            ``side_by_side_path``.
        params: the robot drawn (a rollout's own ``params`` overrides it).
        rollouts: :class:`Rollout` objects or tuples ``(name, t, states, references)``.
        side_by_side_name: the grid video's file name; ``None`` writes none.
        individual: write one video per rollout.
        workers: render processes (``spawn`` pool); 1 renders in this process.
        pool: an open :class:`RenderPool` to use instead of starting one.
        progress: called as ``progress(frames_rendered, frames_total)`` after each chunk.
        terrain: EWIP-Jump-v0's step (a ``StepTerrain``), drawn in every frame.

    A rollout shorter than the others holds its last frame in the grid, marked
    "(ended)"; its own video stops at its end.
    """
    rollouts = [Rollout.of(r) for r in rollouts]
    if not rollouts:
        raise ValueError("no rollouts to write")
    for r in rollouts:
        r.resample(fps)
    ind_paths, grid_path = _output_paths(out_dir, rollouts, paths, individual, side_by_side_name,
                                         side_by_side_path)
    n_max = max(r.n_frames for r in rollouts)
    total = sum(r.n_frames for r in rollouts)
    tile = tile_size(len(rollouts), (width, height), max_grid_width)
    chunk_size = max(1, int(chunk_size))
    tasks, owners = [], []  # chunk after chunk of frames, each rollout's in turn: the grid fills in order
    for k0 in range(0, n_max, chunk_size):
        for i, r in enumerate(rollouts):
            if k0 < r.n_frames:
                k1 = min(k0 + chunk_size, r.n_frames)
                tasks.append(RenderTask(r.params or params, r._frame_states[k0:k1], tuple(r._frame_refs[k0:k1]),
                                        int(width), int(height), camera, light, terrain))
                owners.append((i, k0, k1))

    with ExitStack() as stack:
        writers = [stack.enter_context(VideoWriter(p, fps=fps, width=width, height=height)) for p in ind_paths]
        grid_writer = (stack.enter_context(VideoWriter(grid_path, fps=fps)) if grid_path is not None else None)
        if pool is None:
            pool = stack.enter_context(RenderPool(workers))
        last_tile: list[np.ndarray | None] = [None] * len(rollouts)
        pending: dict[int, dict[int, np.ndarray]] = {}
        done = 0
        results = pool.imap(tasks)
        for (i, k0, k1), frames in zip(owners, results):
            r = rollouts[i]
            if writers:
                for j, frame in enumerate(frames):
                    writers[i].write(overlay_text(frame, _rollout_lines(r, k0 + j)))
            if grid_writer is not None:
                pending.setdefault(k0, {})[i] = np.stack(
                    [cv2.resize(f, tile, interpolation=cv2.INTER_LINEAR) for f in frames])
                expected = [m for m, q in enumerate(rollouts) if k0 < q.n_frames]
                if all(m in pending[k0] for m in expected):
                    _write_grid_frames(grid_writer, rollouts, pending.pop(k0), range(k0, min(k0 + chunk_size, n_max)),
                                       last_tile, tile)
            done += len(frames)
            if progress is not None:
                progress(done, total)
    codec = (writers[0] if writers else grid_writer).codec
    return VideoPaths(dict(zip([r.name for r in rollouts], ind_paths)), grid_path, done, codec)


def _output_paths(out_dir, rollouts: list[Rollout], paths, individual: bool, side_by_side_name,
                  side_by_side_path) -> tuple[list[Path], Path | None]:
    """The individual videos' paths (``<slug(name)>.mp4``, numbered where names repeat) and the grid's."""
    out = Path(out_dir) if out_dir is not None else None
    if paths is not None:
        if len(paths) != len(rollouts):
            raise ValueError(f"got {len(paths)} paths for {len(rollouts)} rollouts")
        ind_paths = [Path(p) for p in paths]
    elif individual:
        if out is None:
            raise ValueError("out_dir is needed to name the individual videos")
        names = [slugify(r.name) for r in rollouts]
        seen: dict[str, int] = {}
        ind_paths = []
        for s in names:
            seen[s] = seen.get(s, 0) + 1
            ind_paths.append(out / (s + (f"_{seen[s]}" if names.count(s) > 1 else "") + ".mp4"))
    else:
        ind_paths = []
    if side_by_side_path is not None:
        grid_path = Path(side_by_side_path)
    elif side_by_side_name is not None:
        if out is None:
            raise ValueError("out_dir is needed to name the side-by-side video")
        grid_path = out / side_by_side_name
    else:
        grid_path = None
    if not ind_paths and grid_path is None:
        raise ValueError("nothing to write: no individual videos and no side-by-side video")
    return ind_paths, grid_path


def _write_grid_frames(grid_writer: VideoWriter, rollouts: list[Rollout], chunk: dict[int, np.ndarray],
                       frames: range, last_tile: list, tile: tuple[int, int]) -> None:
    """Write the grid's ``frames`` from one chunk of every rollout's tiles (``chunk[i]``: rollout i's); a
    rollout that has ended holds its last tile, marked "(ended)"."""
    k0 = frames.start
    for k in frames:
        tiles, labels = [], []
        for m, q in enumerate(rollouts):
            if m in chunk and k - k0 < len(chunk[m]):
                tiles.append(chunk[m][k - k0])
                labels.append(_rollout_lines(q, k))
                last_tile[m] = chunk[m][-1]
            else:
                tiles.append(last_tile[m])
                labels.append(_rollout_lines(q, q.n_frames - 1, ended=True))
        grid_writer.write(side_by_side(tiles, labels, tile=tile))


def write_rollout_video(path: str | os.PathLike, params: EWIPParams, t, states, references=None,
                        name: str = "", fps: float = FPS, width: int = WIDTH, height: int = HEIGHT,
                        workers: int = 2, **kwargs) -> Path:
    """Render one logged rollout at ``fps`` and write it, with time, name and reference drawn in."""
    result = write_rollout_videos(None, params, [Rollout(name, t, states, references)], side_by_side_name=None,
                                  paths=[path], fps=fps, width=width, height=height, workers=workers, **kwargs)
    return result.individual[name]
