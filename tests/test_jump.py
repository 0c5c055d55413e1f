"""EWIP-Jump-v0: the step, its observation and episode end, the scripted jump, the randomization, the video."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import ewip_bullet  # noqa: F401  (registers the envs)
from ewip_bullet.controllers import LQRController
from ewip_bullet.controllers.jump import JumpController
from ewip_bullet.envs.jump import STEP_RGBA, EWIPJumpEnv, StepTerrain
from ewip_bullet.envs.wrappers import StepRandomization, apply_wrappers
from ewip_bullet.evaluation.jump import jump_metrics
from ewip_bullet.runner import run_episode
from ewip_bullet.task import DEFAULT_START, rest_state


def test_the_env_and_its_observation():
    env = gymnasium.make("EWIP-Jump-v0")
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    assert isinstance(u, EWIPJumpEnv) and obs.shape == (25,) and env.observation_space.contains(obs)
    state = info["state"]
    np.testing.assert_allclose(obs[-3:], [1.0 - state[0], 0.04, state[1] - u.params.wheel_radius], atol=1e-6)
    assert not info["on_upper_level"]
    from gymnasium.utils.env_checker import check_env

    check_env(u, skip_render_check=True)
    env.close()


def test_analytic_and_impossible_states_are_refused():
    with pytest.raises(ValueError, match="PyBullet only"):
        gymnasium.make("EWIP-Jump-v0", backend="analytic")
    with pytest.raises(ValueError, match="height"):
        EWIPJumpEnv(terrain={"height": -0.01})
    with pytest.raises(ValueError, match="unknown key"):
        EWIPJumpEnv(terrain={"hieght": 0.03})
    env = EWIPJumpEnv()
    inside = rest_state()
    inside[0] = 1.3   # on the upper level, but at the lower level's height: inside the box
    with pytest.raises(ValueError, match="inside the step"):
        env.reset(options={"state": inside})
    on_top = inside.copy()
    on_top[1] += 0.04
    assert env.reset(options={"state": on_top})[1]["on_upper_level"]
    env.close()


def test_the_lqr_stalls_at_the_face_and_the_scripted_jump_climbs():
    terrain = StepTerrain(height=0.04)
    stuck = run_episode(LQRController(), initial_state=DEFAULT_START, seed=0, terrain=terrain)
    row = jump_metrics(stuck, terrain)
    assert row["stalled"] and not row["success"] and stuck.state[-1, 0] < terrain.edge_x
    climb = run_episode(JumpController(edge_x=terrain.edge_x), initial_state=DEFAULT_START, seed=0, terrain=terrain)
    row = jump_metrics(climb, terrain)
    assert row["success"] and not row["fell"] and row["peak_clearance"] > terrain.height
    assert row["landing_abs_theta"] < 0.2 and row["final_x_error"] < 0.1


def test_the_envs_success_is_climbing_and_arriving():
    env = EWIPJumpEnv(terrain={"height": 0.03})
    controller = JumpController(edge_x=1.0)
    obs, info = env.reset(seed=1)
    controller.reset()
    scale = np.array(env.action_scale)
    k = 0
    while True:
        action = np.asarray(controller.act(info["state"], k * env.control_dt)) / scale
        obs, _, terminated, truncated, info = env.step(action.astype(np.float32))
        k += 1
        if terminated or truncated:
            break
    assert truncated and info["is_success"] and info["on_upper_level"]
    env.close()


def test_step_randomization_draws_a_step_per_episode():
    env = apply_wrappers(EWIPJumpEnv(), [{"step_randomization": {"height": [0.02, 0.05], "edge": [-0.2, 0.2]}}])
    drawn = []
    for seed in (0, 1, 2, 0):
        _, info = env.reset(seed=seed)
        t = info["terrain"]
        assert 0.02 <= t.height <= 0.05 and 0.8 <= t.edge_x <= 1.2
        assert env.unwrapped.terrain == t
        drawn.append(t)
    assert drawn[0] == drawn[3] and len({d.height for d in drawn[:3]}) == 3   # seeded, and drawn anew
    obs, _ = env.reset(seed=3)
    assert obs[-2] == pytest.approx(env.unwrapped.terrain.height)
    env.close()
    with pytest.raises(ValueError, match="EWIP-Jump-v0"):
        StepRandomization(gymnasium.make("EWIP-v0"))


def test_the_video_shows_the_step():
    from ewip_bullet.media.replay import StateRenderer

    state = rest_state()
    state[0] = 0.8
    with StateRenderer(width=160, height=120) as flat, StateRenderer(width=160, height=120,
                                                                     terrain=StepTerrain()) as step:
        a, b = flat.render_state(state), step.render_state(state)
    colour = np.array(STEP_RGBA[:3]) * 255
    near = lambda f: (np.abs(f.astype(float) - colour).max(axis=2) < 40).sum()  # noqa: E731
    assert near(b) > 50 + near(a)


def test_a_tiny_ppo_run_on_the_step_exports_a_policy_that_sees_the_step(tmp_path):
    """ppo_jump.yaml trains (a few rollouts), exports data-only, and loads as a controller whose observation
    is the env's, step entries included; torch and ONNX agree."""
    from pathlib import Path

    from ewip_bullet.controllers import load_policy
    from ewip_bullet.training.export import export_policy
    from ewip_bullet.training.trainer import train

    config = Path(__file__).resolve().parents[1] / "train" / "configs" / "ppo_jump.yaml"
    run = tmp_path / "run"
    train(config, seed=0, out=run, total_timesteps=512, n_envs=1, progress_bar=False)
    dest = export_policy(run, tmp_path / "ppo_jump", "final_model")
    terrain = StepTerrain(height=0.03, edge_x=1.1)
    torch_policy = load_policy(dest, terrain=terrain)
    onnx_policy = load_policy(dest, backend="onnx", terrain=terrain)
    env = EWIPJumpEnv(terrain=terrain)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(torch_policy.observation(info["state"], 0.0), obs, atol=1e-5)
    np.testing.assert_allclose(torch_policy.act(info["state"], 0.0), onnx_policy.act(info["state"], 0.0), atol=1e-4)
    env.close()
    with pytest.raises(ValueError, match="terrain= is for policies trained on EWIP-Jump-v0"):
        load_policy(Path(__file__).resolve().parents[1] / "policies" / "ppo_eh", terrain=terrain)
