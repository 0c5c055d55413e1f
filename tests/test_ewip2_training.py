"""The two-wheeled velocity task through the training stack: ``ewip train`` on EWIP2-Velocity-EH-v0, its logs,
the data-only policy it ships, and that policy as a controller beside the LQR and the MPC."""

from __future__ import annotations

import csv
import textwrap

import gymnasium as gym
import numpy as np
import pytest

from ewip_bullet.controllers.policy import load_policy
from ewip_bullet.robots.ewip2 import closed_loop
from ewip_bullet.robots.ewip2.commands import command_suite
from ewip_bullet.robots.ewip2.learning import EVAL_FIELDS, VelocityPolicy, evaluate
from ewip_bullet.robots.ewip2.params import EWIP2Params
from ewip_bullet.training.config import ConfigError, load_config
from ewip_bullet.training.trainer import train


def _linear_policy(dim: int, seed: int = 0):
    w = np.random.default_rng(seed).normal(scale=0.05, size=(4, dim))
    return lambda obs: np.tanh(w @ np.asarray(obs, dtype=float))


def test_the_policy_controller_builds_the_envs_observation():
    """Through the suite's speed steps (the LQR driving), the controller's observation of the env's state is the
    env's own, bit for bit."""
    from ewip_bullet.robots.ewip2.control import LQRVelocityController

    env = gym.make("EWIP2-Velocity-EH-v0")
    u = env.unwrapped
    schedule = command_suite(u.params)["steps"]
    controller = VelocityPolicy(_linear_policy(32), {"control_dt": 0.01, "error_history": 6}, commands=schedule)
    driver = LQRVelocityController(schedule, u.params)
    obs, info = env.reset(seed=3, options={"commands": schedule})
    scale = np.asarray(info["action_scale"])
    for _ in range(250):   # past the step at 1 s
        mine = controller.observation(info["state"], info["time"])
        np.testing.assert_array_equal(mine, obs)
        obs, _, terminated, truncated, info = env.step(driver.act(info["state"], info["time"]) / scale)
        assert not (terminated or truncated)
    assert controller.last_command[0] == pytest.approx(0.2)
    env.close()


def test_the_training_evaluation_runs_the_whole_suite():
    controller = VelocityPolicy(_linear_policy(14), {"control_dt": 0.01, "error_history": 0})
    res = evaluate(controller, "EWIP2-Velocity-v0", {})
    assert set(res) == set(EVAL_FIELDS) - {"timesteps", "episodes", "wall_s"}
    assert res["fell"] == 1 and res["success"] == 0   # an untrained policy falls
    assert all(np.isfinite(res[k]) for k in ("rms_v", "rms_omega", "rms_h"))


def test_the_lqr_passes_the_training_evaluation():
    """The evaluation's success is reachable: the LQR, acting through the env as a policy does, meets it."""
    from ewip_bullet.robots.ewip2.control import LQRVelocityController

    res = evaluate(LQRVelocityController(command_suite()["hold"], EWIP2Params()), "EWIP2-Velocity-EH-v0", {})
    assert res["fell"] == 0 and res["success"] == 1
    assert res["rms_v"] < 0.05 and res["rms_omega"] < 0.1 and res["rms_h"] < 0.01
    assert res["length"] == 800


def _config(tmp_path, body: str):
    path = tmp_path / "velocity.yaml"
    path.write_text(textwrap.dedent(body))
    return path


def _train(tmp_path, body: str):
    """Train the config ``body`` into ``tmp_path / "run"``: the run folder, its ``episodes.csv`` rows and header,
    once its one training evaluation is checked to have the velocity task's columns."""
    out = tmp_path / "run"
    train(_config(tmp_path, body), seed=0, out=out, verbose=0)
    with open(out / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == EVAL_FIELDS and len(rows) == 1
    with open(out / "episodes.csv", newline="") as f:
        reader = csv.DictReader(f)
        return out, list(reader), reader.fieldnames


def test_ewip_train_on_the_velocity_task_ships_a_policy(tmp_path):
    out, _, header = _train(tmp_path, """\
        ppo:
          env_id: EWIP2-Velocity-EH-v0
          n_timesteps: 512
          n_steps: 256
          batch_size: 64
          eval_freq: 512
          checkpoint_freq: 100000
          normalize: {norm_obs: true, norm_reward: false}
        """)
    assert "tracking_rms_v" in header and "cost_v_error" in header and "tracking_rms_x" not in header

    torch_ctrl = load_policy(out / "final_model")
    onnx_ctrl = load_policy(out / "final_model", backend="onnx")
    assert isinstance(torch_ctrl, VelocityPolicy) and torch_ctrl.observation_dim == 32
    assert torch_ctrl.normalization is not None
    obs = np.random.default_rng(1).normal(size=32).astype(np.float32)
    np.testing.assert_allclose(torch_ctrl.normalized_action(obs), onnx_ctrl.normalized_action(obs), atol=1e-4)

    run = closed_loop.run(torch_ctrl, 0.3)   # beside the LQR and the MPC, in their runner
    assert run.states.shape == (30, 20) and run.actions.shape == (30, 4)
    with pytest.raises(ValueError, match="EWIP2Params"):
        from ewip_bullet.robots.ewip.params import EWIPParams
        load_policy(out / "final_model", params=EWIPParams())


def test_the_jitted_learner_trains_the_velocity_task_on_the_analytic_model(tmp_path):
    """learner: jax on the robot's JAX env (4 inputs, its reward terms, an incline drawn per episode), evaluated in
    PyBullet on the suite (on inclines drawn as the config's), ships a velocity policy as the SB3 learner does."""
    pytest.importorskip("jax")
    out, episodes, _ = _train(tmp_path, """\
        ppo:
          env_id: EWIP2-Velocity-EH-v0
          learner: jax
          backend: analytic
          n_envs: 4
          n_steps: 16
          batch_size: 32
          n_epochs: 1
          n_timesteps: 128
          eval_freq: 128
          checkpoint_freq: 100000
          env_kwargs: {randomize: {bob_mass: [0.9, 1.1]}, sensor_noise: true,
                       terrain: {families: [slope, side_slope], difficulty: 0.5}}
          normalize: {norm_obs: true, norm_reward: false}
          policy_kwargs: {net_arch: [16, 16], log_std_init: -1.5}
        """)
    assert episodes and "tracking_rms_v" in episodes[0] and "cost_h_error" in episodes[0]
    assert all(np.isfinite(float(e["return"])) and int(e["length"]) >= 1 for e in episodes)
    ctrl = load_policy(out / "final_model")
    assert isinstance(ctrl, VelocityPolicy) and ctrl.observation_dim == 32 and ctrl.normalization is not None
    assert closed_loop.run(ctrl, 0.1).actions.shape == (10, 4)


@pytest.mark.parametrize("extra, message", [
    (["learner: jax", "backend: pybullet"], "learner: sb3 and backend: pybullet, or learner: jax and backend: analytic"),
    (["learner: jax", "backend: analytic", "env_kwargs: {push: {impulse: [0.01, 0.02]}}"], "push: the body push"),
    (["wrappers: [{observation_noise: {std: 0.01}}]"], "wrappers are the planar robot's"),
    (["env_kwargs: {error_history: -1}"], "error_history"),
    (["env_kwargs: {trajectory: [[0, 0, 0.3]]}"], "unknown argument"),
])
def test_velocity_task_configs_are_checked(tmp_path, extra, message):
    lines = ["ppo:", "  env_id: EWIP2-Velocity-v0", "  n_timesteps: 1000", *("  " + line for line in extra)]
    path = tmp_path / "velocity.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_a_planar_policy_is_refused_by_the_two_wheeled_evaluation(tmp_path):
    from ewip_bullet.evaluation.two_wheel_config import build_controllers, load_two_wheel_config

    cfg = tmp_path / "eval.yaml"
    cfg.write_text("robot: ewip2\ncontrollers:\n  - {name: P, kind: policy, options: {path: policies/ppo_eh}}\n"
                   "path: null\n")
    config = load_two_wheel_config(cfg)
    with pytest.raises(ValueError, match="not the two-wheeled velocity task|EWIP2Params"):
        build_controllers(config, EWIP2Params())
    cfg.write_text("robot: ewip2\ncontrollers:\n  - {name: P, kind: policy, options: {folder: x}}\npath: null\n")
    with pytest.raises(ValueError, match="unknown option"):
        load_two_wheel_config(cfg)


def test_the_shipped_velocity_policy_follows_the_suite():
    """policies/ppo_velocity_eh (one PPO seed, docs/two_wheel.md "Learning"): data only, from a committed tree,
    and through the env on the whole command suite it does not fall."""
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "policies" / "ppo_velocity_eh"
    assert sorted(p.name for p in folder.iterdir()) == ["actor.safetensors", "policy.json", "policy.onnx"]
    meta = json.loads((folder / "policy.json").read_text())
    assert meta["env_id"] == "EWIP2-Velocity-EH-v0" and not meta["commit"].endswith("+dirty")
    controller = load_policy(folder)
    assert isinstance(controller, VelocityPolicy) and controller.observation_dim == 32
    res = evaluate(controller, "EWIP2-Velocity-EH-v0", {})
    assert res["fell"] == 0 and res["length"] == 800
    assert res["rms_v"] < 0.15 and res["rms_omega"] < 0.15 and res["rms_h"] < 0.02
