"""Rendering (TinyRenderer) and MP4 writing: shapes, marker, physics untouched, decodable videos."""

from __future__ import annotations

import os

import av
import cv2
import numpy as np
import pybullet
import pytest

from ewip_bullet import PAPER_TRAJECTORY, EWIPParams, EWIPSim
from ewip_bullet.media.render import Renderer
from ewip_bullet.media.replay import render_states, render_states_parallel
from ewip_bullet.media.video import (
    Rollout,
    VideoWriter,
    frame_indices,
    overlay_text,
    side_by_side,
    video_backend,
    write_rollout_video,
    write_rollout_videos,
)

P = EWIPParams()
W, H = 320, 240


def synthetic_rollout(duration: float = 1.0, dt: float = 0.01, phase: float = 0.0):
    """A plausible-looking log: follows the paper's reference, swaying and extending."""
    t = np.round(np.arange(0.0, duration + 1e-9, dt), 9)
    s = np.zeros((len(t), 10))
    s[:, 0] = PAPER_TRAJECTORY.x_ref(t + 3.0)  # in the moving phase
    s[:, 1] = P.wheel_radius
    s[:, 2] = 0.25 * np.sin(4 * t + phase)
    s[:, 3] = s[:, 0] / P.wheel_radius
    s[:, 4] = P.link_length_nominal + 0.1 * np.sin(3 * t)
    return t, s


def decode(path):
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), path
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def codec_name(path) -> str:
    with av.open(str(path)) as container:
        return container.streams.video[0].codec_context.name


@pytest.fixture(scope="module")
def sim():
    with EWIPSim(P) as s:
        state = s.rest_state()
        state[2] = 0.2
        s.reset(state)
        yield s


def test_render_shape_and_content(sim):
    frame = Renderer(sim, W, H).render(reference_x=0.3)
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    colours = np.unique(frame.reshape(-1, 3), axis=0)
    assert len(colours) > 50  # ground, sky, robot: far from one colour
    # The robot's red bob is drawn.
    red = (frame[..., 0] > 150) & (frame[..., 1] < 90) & (frame[..., 2] < 90)
    assert red.sum() > 20


def test_default_size_is_640x480(sim):
    assert Renderer(sim).render().shape == (480, 640, 3)


def test_reference_marker_moves(sim):
    r = Renderer(sim, W, H)
    a, b, none = r.render(0.2), r.render(-0.3), r.render(None)
    assert np.abs(a.astype(int) - b).sum() > 0
    assert np.abs(a.astype(int) - none).sum() > 0
    green = lambda f: (f[..., 1] > 140) & (f[..., 0] < 110) & (f[..., 2] < 130)  # noqa: E731
    cols_a, cols_b = np.flatnonzero(green(a).any(axis=0)), np.flatnonzero(green(b).any(axis=0))
    assert green(none).sum() == 0 and len(cols_a) and len(cols_b)
    assert cols_a.mean() > cols_b.mean()  # +x is to the right of the image


def _fall_and_push(s: EWIPSim, renderer: Renderer | None) -> np.ndarray:
    state = s.rest_state()
    state[2], state[7] = 0.4, 0.5
    s.reset(state)
    out = []
    for k in range(400):  # 0.4 s: it topples and the bob reaches the ground
        if renderer is not None and k % 100 == 0:
            x = s.state()[0]
            renderer.render(reference_x=x + 0.3)  # the marker where the bob falls
        s.step(0.05 * np.sin(k / 50), 1.0)
        out.append(s.state())
    return np.array(out)


def test_renderer_does_not_change_physics():
    with EWIPSim(P) as plain, EWIPSim(P) as drawn:
        n_bodies = pybullet.getNumBodies(physicsClientId=drawn.client_id)
        renderer = Renderer(drawn, 160, 120)
        renderer.render(0.0)
        added = range(n_bodies, pybullet.getNumBodies(physicsClientId=drawn.client_id))
        assert len(added) >= 1  # the marker
        for body in added:  # visual only: nothing to collide with
            assert pybullet.getCollisionShapeData(pybullet.getBodyUniqueId(body, physicsClientId=drawn.client_id),
                                                  -1, physicsClientId=drawn.client_id) == ()
        a = _fall_and_push(plain, None)
        b = _fall_and_push(drawn, renderer)
        assert np.array_equal(a, b)
        # And the rollout did reach the marker's region (the bob fell forward).
        assert a[-1, 2] > 1.0


@pytest.mark.parametrize("x, theta, l, ref", [
    (0.0, 0.0, 0.30, 0.3),       # the backdrop's own camera x: no shift
    (0.37, 0.4, 0.45, 0.2),      # the marker behind the robot: one window
    (1.23, -0.6, 0.25, None),    # no marker
    (2.0, 1.4, 0.50, 2.6),       # lying down, the marker on its own window
    (-3.71, 0.1, 0.35, -3.3),    # far from the origin, the checker shifted many periods
])
def test_composited_frame_is_the_full_render(x, theta, l, ref):
    """The default frame (backdrop shifted row by row + TinyRenderer windows) against TinyRenderer's whole
    frame of the same scene: the same picture, up to sub-pixel resampling of the checker's edges."""
    with EWIPSim(P) as s:
        state = s.rest_state(l)
        state[0], state[2] = x, theta
        s.reset(state)
        full = Renderer(s, 320, 240, composite=False).render(ref).astype(int)
        comp = Renderer(s, 320, 240).render(ref).astype(int)
    diff = np.abs(full - comp).max(axis=2)
    assert diff.mean() < 1.0 and (diff > 30).mean() < 0.01, (diff.mean(), (diff > 30).mean())
    # The robot and the marker themselves are TinyRenderer's pixels exactly (the checker's edges aside).
    red = (full[..., 0] > 150) & (full[..., 1] < 90) & (full[..., 2] < 90)
    assert red.sum() > 20 and (diff[red] == 0).mean() > 0.97


def test_a_scene_with_other_bodies_is_rendered_whole(sim):
    """A body the backdrop does not hold (a step, an obstacle) is drawn: such frames are rendered whole."""
    with EWIPSim(P) as s:
        s.reset(s.rest_state())
        r = Renderer(s, 160, 120)
        before = r.render(None)
        box = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=[0.1, 0.1, 0.1], rgbaColor=[0, 0, 1, 1],
                                         physicsClientId=s.client_id)
        pybullet.createMultiBody(0, -1, box, basePosition=[0.5, 0, 0.1], physicsClientId=s.client_id)
        after = r.render(None)
        full = Renderer(s, 160, 120, composite=False).render(None)
    blue = lambda f: (f[..., 2] > 150) & (f[..., 0] < 80) & (f[..., 1] < 80)  # noqa: E731
    assert blue(before).sum() == 0 and blue(after).sum() > 50 and np.array_equal(after, full)


def test_render_states_serial_and_parallel_agree():
    t, s = synthetic_rollout(0.2, dt=0.05)
    refs = PAPER_TRAJECTORY.x_ref(t + 3.0)
    serial = render_states(P, s, refs, 160, 120)
    parallel = render_states_parallel(P, s, refs, 160, 120, workers=2, chunk_size=2)
    assert serial.shape == (len(s), 120, 160, 3)
    assert np.array_equal(serial, parallel)
    assert np.abs(serial[0].astype(int) - serial[-1]).sum() > 0


def test_frame_indices():
    t = np.linspace(0.0, 1.0, 101)
    times, idx = frame_indices(t, 30)
    assert len(times) == 30 and idx[0] == 0
    np.testing.assert_allclose(t[idx], times, atol=0.005)
    assert len(frame_indices(np.arange(0.0, 1.0, 0.01), 30)[0]) == 30
    assert len(frame_indices(np.array([0.0]), 30)[0]) == 1


def test_write_rollout_video_decodes(tmp_path):
    t, s = synthetic_rollout(1.0)
    path = write_rollout_video(tmp_path / "mpc.mp4", P, t, s, PAPER_TRAJECTORY.x_ref(t + 3.0), name="MPC",
                               width=W, height=H, workers=1)
    frames = decode(path)
    assert len(frames) == 30
    assert frames[0].shape == (H, W, 3)
    # The README promises H.264: PyAV is a dependency, so the VP9 fallback must not be what runs.
    assert codec_name(path) == "h264"
    assert video_backend()[0] == "pyav"


def test_individual_and_side_by_side_in_one_pass(tmp_path):
    rollouts = [("MPC", *synthetic_rollout(0.5)), ("LQR", *synthetic_rollout(0.5, phase=1.0)),
                ("RL policy", *synthetic_rollout(0.3, phase=2.0))]
    rollouts = [Rollout(name, t, s, PAPER_TRAJECTORY.x_ref) for name, t, s in rollouts]
    seen = []
    out = write_rollout_videos(tmp_path, P, rollouts, width=160, height=120, workers=2,
                               progress=lambda done, total: seen.append((done, total)))
    assert out.frames_rendered == 15 + 15 + 9 == seen[-1][0] == seen[-1][1]
    assert set(out.individual) == {"MPC", "LQR", "RL policy"}
    assert out.individual["RL policy"].name == "RL_policy.mp4"
    assert len(decode(out.individual["MPC"])) == 15
    assert len(decode(out.individual["RL policy"])) == 9
    grid = decode(out.side_by_side)
    assert len(grid) == 15 and grid[0].shape == (120, 480, 3)
    assert codec_name(out.side_by_side) == codec_name(out.individual["MPC"]) == "h264"


def test_opencv_vp9_fallback(tmp_path):
    path = tmp_path / "vp9.mp4"
    rng = np.random.default_rng(0)
    with VideoWriter(path, backend="opencv") as w:
        for _ in range(10):
            w.write(rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
    frames = decode(path)
    assert len(frames) == 10 and frames[0].shape == (H, W, 3)
    assert codec_name(path) == "vp9"


def test_bad_paths_give_clear_errors(tmp_path):
    frame = np.zeros((H, W, 3), np.uint8)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        VideoWriter(tmp_path / "missing" / "v.mp4")
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError, match="not a directory"):
        VideoWriter(tmp_path / "file" / "v.mp4")
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(IsADirectoryError):
        VideoWriter(tmp_path / "dir.mp4")
    with pytest.raises(ValueError, match=r"\.mp4"):
        VideoWriter(tmp_path / "v.avi")
    with pytest.raises(ValueError, match="even"):
        VideoWriter(tmp_path / "odd.mp4").write(np.zeros((H + 1, W, 3), np.uint8))
    t, s = synthetic_rollout(0.1)
    with pytest.raises(FileNotFoundError, match="missing"):
        write_rollout_video(tmp_path / "missing" / "v.mp4", P, t, s, None, "x", width=W, height=H, workers=1)
    if hasattr(os, "geteuid") and os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        try:
            with pytest.raises(PermissionError, match="not writable"):
                VideoWriter(locked / "v.mp4").write(frame)
        finally:
            locked.chmod(0o700)


def test_overlay_and_grid():
    frame = np.full((H, W, 3), 200, np.uint8)
    out = overlay_text(frame, ["t = 1.00 s", "MPC", "x_ref = 0.50 m"])
    assert out.shape == frame.shape and np.any(out != frame) and np.array_equal(frame, np.full_like(frame, 200))
    assert out[5:40, 10:60].mean() < 150  # dark box behind the text
    grid = side_by_side([frame] * 6, labels=[f"c{i}" for i in range(6)])
    assert grid.shape == (480, 960, 3)
    big = side_by_side([np.zeros((480, 640, 3), np.uint8)] * 6)
    assert big.shape[1] <= 1280 and big.shape[0] % 2 == 0 and big.shape[1] % 2 == 0
    assert side_by_side([frame] * 4).shape == (480, 960, 3)  # 3 columns, 2 rows
