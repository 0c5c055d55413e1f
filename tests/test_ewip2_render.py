"""The two-wheeled robot's chase-camera frames and videos (ewip_bullet.robots.ewip2.render)."""

import math

import numpy as np
import pytest

from ewip_bullet.robots.ewip2 import EWIP2Params, rest_state
from ewip_bullet.robots.ewip2.render import ChaseCamera, ChaseRenderer, write_chase_video

W, H = 160, 120


def _red(frame):
    """Pixels of the red bobs."""
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 150) & (g < 80) & (b < 80)))


def _orange(frame):
    """Pixels of the path band."""
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 200) & (g > 100) & (g < 180) & (b < 80)))


def test_the_camera_follows_the_robot_and_draws_the_path_only_when_given():
    line = np.array([[-1.0, 0.0], [3.0, 0.0]])
    with ChaseRenderer(path_xy=line, width=W, height=H) as with_path, ChaseRenderer(width=W, height=H) as bare:
        here = rest_state()
        there = here.copy()
        there[[0, 1, 3]] = 2.0, -1.5, math.pi / 3  # elsewhere, turned: the chase camera keeps it in view
        for s in (here, there):
            assert _red(bare.render_state(s)) > 20
        assert _orange(with_path.render_state(here)) > 20
        assert _orange(bare.render_state(here)) == 0


def test_a_fallen_robot_is_drawn_not_refused():
    s = rest_state()
    s[4] = 2.5  # past flat: EWIP2Sim would refuse it, a recording of a fall may hold it
    with ChaseRenderer(width=W, height=H) as r:
        assert r.render_state(s).shape == (H, W, 3)


def test_bad_input_is_refused_naming_it():
    with pytest.raises(ValueError, match="shape"):
        ChaseRenderer(width=W, height=H).render_state(np.zeros(10))
    bad = rest_state()
    bad[13] = np.nan
    with ChaseRenderer(width=W, height=H) as r, pytest.raises(ValueError, match="psi_dot"):
        r.render_state(bad)
    with pytest.raises(ValueError, match="path_xy"):
        ChaseRenderer(path_xy=[[0.0, 0.0]], width=W, height=H)
    with pytest.raises(ValueError, match="width"):
        ChaseRenderer(width=161, height=H)
    with pytest.raises(ValueError, match="distance"):
        ChaseCamera(distance=-1.0)


def test_a_chase_video_has_one_frame_per_frame_period(tmp_path):
    t = np.arange(0.0, 0.5 + 1e-9, 0.01)
    states = np.repeat(rest_state()[None], len(t), axis=0)
    states[:, 0] = 0.2 * t  # driving forward
    out = tmp_path / "chase.mp4"
    n = write_chase_video(out, t, states, EWIP2Params(), label="test", fps=30, width=W, height=H)
    assert n == 15 and out.stat().st_size > 1000
    with pytest.raises(ValueError, match="one time per state"):
        write_chase_video(tmp_path / "x.mp4", t[:-1], states, width=W, height=H)
