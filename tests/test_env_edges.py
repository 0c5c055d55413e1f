"""The envs' edges (issue 31, section 7): each planted, and refused with a message (or honoured) as documented."""

import os
import subprocess
import sys

import numpy as np
import pytest

from ewip_bullet import EWIPEnv
from ewip_bullet.task import rest_state


def test_a_jump_step_whose_edge_is_behind_the_start_is_refused():
    from ewip_bullet.envs.jump import EWIPJumpEnv

    env = EWIPJumpEnv(terrain={"edge_x": -0.5})
    try:
        with pytest.raises(ValueError, match=r"the wheel starts inside the step .* put the edge ahead of the start"):
            env.reset(seed=0)
        env.set_terrain({"edge_x": 1.0})    # the same env with the step ahead: an ordinary start on the ground
        _, info = env.reset(seed=0)
        assert info["state"][1] == pytest.approx(env.params.wheel_radius, abs=1e-3)
        assert abs(env.step(np.zeros(2, np.float32))[4]["state"][1] - env.params.wheel_radius) < 0.01
    finally:
        env.close()


def test_an_analytic_start_that_slips_is_refused_and_pybullet_keeps_it():
    slipping = rest_state()
    slipping[5] = 1.0                                   # x_dot = 1 m/s with phi_dot = 0: the wheel slides
    analytic = EWIPEnv(backend="analytic")
    pybullet = EWIPEnv()
    try:
        with pytest.raises(ValueError, match=r"phi_dot=0.0 with x_dot=1.0: the analytic model's wheel rolls without "
                                             r"slipping \(phi_dot = x_dot / wheel_radius = 10 rad/s\)"):
            analytic.reset(options={"state": slipping})
        assert pybullet.reset(options={"state": slipping})[1]["state"][8] == 0.0
        rolling = slipping.copy()
        rolling[8] = 1.0 / analytic.params.wheel_radius
        assert analytic.reset(options={"state": rolling})[1]["state"][8] == pytest.approx(rolling[8])
    finally:
        analytic.close()
        pybullet.close()


def test_the_vector_env_refuses_a_slipping_start_and_steps_after_close():
    from ewip_bullet.envs.vector import EWIPVectorEnv

    env = EWIPVectorEnv(2)
    slipping = rest_state()
    slipping[5] = 1.0
    with pytest.raises(ValueError, match=r"options\['state'\] \(robot 0\): phi_dot=0.0 with x_dot=1.0"):
        env.reset(options={"state": slipping})
    env.reset(seed=0)
    env.step(np.zeros((2, 2)))
    env.close()
    with pytest.raises(RuntimeError, match="EWIPVectorEnv.step: the env is closed"):
        env.step(np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match="EWIPVectorEnv.reset: the env is closed"):
        env.reset(seed=0)


@pytest.mark.parametrize("n", [2.7, 0, -1, "4"])
def test_the_jax_env_refuses_a_robot_count_that_is_no_positive_integer(n):
    from ewip_bullet.envs.jax_env import JaxEWIPEnv

    with pytest.raises(ValueError, match=rf"num_envs must be an integer in \[1, \d+\], got {n!r}"):
        JaxEWIPEnv(n)
    assert JaxEWIPEnv(2.0).num_envs == 2


def test_human_rendering_on_a_headless_machine_raises_instead_of_exiting():
    # In a fresh process: were PyBullet's GUI tried, it would end the process, not raise.
    script = ("import gymnasium, ewip_bullet\n"
              "try:\n"
              "    gymnasium.make('EWIP-v0', render_mode='human')\n"
              "except RuntimeError as err:\n"
              "    print('RuntimeError:', err)\n")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "RuntimeError: PyBullet's GUI (render_mode='human') needs a display and DISPLAY is not set" in res.stdout
