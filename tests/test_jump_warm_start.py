"""The warm start of PPO on EWIP-Jump-v0: behaviour cloning + DAgger of the scripted jump (config, fit, run)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import ewip_bullet  # noqa: F401  (registers the envs)
from ewip_bullet.schema import load_yaml_file
from ewip_bullet.training.config import ConfigError, load_config, parse_config

CONFIG = Path(__file__).resolve().parents[1] / "train" / "configs" / "ppo_jump_bc.yaml"

#: A warm start small enough for a test: 1 expert episode, 1 DAgger episode, a short PPO rollout.
TINY = {"expert": "jump", "episodes": 1, "dagger_iterations": 1, "dagger_episodes": 1, "epochs": 3,
        "batch_size": 128, "learning_rate": 3e-3, "log_std": -2.5, "value_epochs": 2}


def _config(**warm):
    data = load_yaml_file(CONFIG, extends=True)
    data["ppo"]["warm_start"] = {**TINY, **warm}
    data["ppo"].update(n_timesteps=64, n_steps=64, batch_size=64, n_epochs=1, eval_freq=10_000_000,
                       checkpoint_freq=10_000_000)
    data["ppo"]["policy_kwargs"]["net_arch"] = {"pi": [32, 32], "vf": [32, 32]}
    return data


def test_the_shipped_config_has_a_warm_start():
    cfg = load_config(CONFIG)
    ws = cfg.warm_start
    assert cfg.algo == "ppo" and cfg.env_id == "EWIP-Jump-v0" and ws is not None
    assert ws.expert == "jump" and ws.episodes >= 1 and ws.dagger_iterations >= 1 and ws.log_std <= -1.5
    assert cfg.hyperparams["learning_rate"] <= 1e-4   # PPO only fine-tunes


@pytest.mark.parametrize("bad, match", [
    ({"episods": 3}, r"warm_start.*episods"),
    ({"expert_kwargs": {"push_tim": 0.1}}, r"expert_kwargs.*push_tim"),
    ({"episodes": 0}, r"warm_start\.episodes"),
    ({"beta": 1.5}, r"warm_start\.beta"),
    ({"expert": "mpc"}, r"warm_start\.expert"),
    ({"log_std": "low"}, r"warm_start\.log_std"),
])
def test_a_bad_warm_start_is_refused_naming_the_key(bad, match):
    with pytest.raises(ConfigError, match=match):
        parse_config(_config(**bad))


def test_a_warm_start_needs_ppo_and_the_experts_env():
    data = _config()
    data["ppo"]["env_id"] = "EWIP-EH-v0"
    data["ppo"].pop("wrappers")
    with pytest.raises(ConfigError, match="EWIP-Jump-v0"):
        parse_config(data)
    with pytest.raises(ConfigError, match="not a mapping|must be a mapping"):
        parse_config({"ppo": {**_config()["ppo"], "warm_start": [1, 2]}})


def test_behaviour_cloning_fits_the_expert_and_sets_the_statistics():
    """A tiny run of the fit itself: the policy's mean moves to the expert's labels (the loss falls well
    below that of the untrained network), VecNormalize takes the data's statistics and the log std is set."""
    import functools

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from ewip_bullet.training.env_factory import make_env
    from ewip_bullet.training.warm_start import actor_mean, collect, parse_warm_start, warm_start_ppo

    ws = parse_warm_start({**TINY, "dagger_iterations": 0, "epochs": 20}, "test", "EWIP-Jump-v0", "ppo")
    env_fn = functools.partial(make_env, "EWIP-Jump-v0", {}, [{"step_randomization": {"height": [0.03, 0.03]}}])
    venv = VecNormalize(DummyVecEnv([env_fn]))
    torch.manual_seed(0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu",
                policy_kwargs={"net_arch": {"pi": [32, 32], "vf": [32, 32]}})
    env = env_fn()
    data = collect(env, ws, seed=3)
    env.close()
    assert data["jump"].any() and data["success"] and len(data["obs"]) == len(data["act"])

    def loss(mean, var):
        x = torch.as_tensor(((data["obs"] - mean) / np.sqrt(var + 1e-8)).clip(-10, 10), dtype=torch.float32)
        with torch.no_grad():
            return float(((actor_mean(model.policy, x) - torch.as_tensor(data["act"])) ** 2).sum(-1).mean())

    summary = warm_start_ppo(model, venv, ws, env_fn, seed=3, verbose=0)
    mean, var = venv.obs_rms.mean, venv.obs_rms.var
    after = loss(mean, var)
    model_before = PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": {"pi": [32, 32], "vf": [32, 32]}})
    with torch.no_grad():
        x = torch.as_tensor(((data["obs"] - mean) / np.sqrt(var + 1e-8)).clip(-10, 10), dtype=torch.float32)
        before = float(((actor_mean(model_before.policy, x) - torch.as_tensor(data["act"])) ** 2).sum(-1).mean())
    assert after < 0.3 * before, (before, after)
    # The statistics are those of an expert episode on this step (another start), not VecNormalize's 0/1.
    std = data["obs"].std(0)
    assert np.all(np.abs(mean - data["obs"].mean(0)) <= 0.25 * std + 1e-3), (mean, data["obs"].mean(0))
    assert np.all(var >= ws.var_floor) and abs(mean[0] - data["obs"][:, 0].mean()) < 0.05
    assert venv.obs_rms.count >= 1e5
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), -2.5)
    assert summary["samples"] == len(data["obs"]) and summary["rounds"][0]["success_rate"] == 1.0


def test_ewip_train_warm_starts_and_exports_the_warm_started_policy(tmp_path):
    """``ewip train`` with a warm_start: the run records it, keeps the model in warm_start/, and
    ``export --which warm_start`` gives a data-only policy whose action is the SB3 model's mean."""
    import torch
    from stable_baselines3 import PPO

    from ewip_bullet.controllers import load_policy
    from ewip_bullet.envs.jump import StepTerrain
    from ewip_bullet.training import train
    from ewip_bullet.training.export import export_policy

    cfg = tmp_path / "bc.yaml"
    cfg.write_text(yaml.safe_dump(_config(freeze_normalization=True)))
    out = tmp_path / "run"
    train(cfg, seed=0, out=out, progress_bar=False, verbose=0)
    # freeze_normalization: PPO's steps left the statistics the warm start set.
    stats = [json.loads((out / w / "normalization.json").read_text()) for w in ("warm_start", "final_model")]
    np.testing.assert_array_equal(stats[0]["obs_rms"]["mean"], stats[1]["obs_rms"]["mean"])
    np.testing.assert_array_equal(stats[0]["ret_rms"]["var"], stats[1]["ret_rms"]["var"])
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "finished" and [r["round"] for r in meta["warm_start"]["rounds"]] == [0, 1]
    assert (out / "warm_start" / "model.zip").exists() and (out / "warm_start.csv").exists()
    dest = export_policy(out, tmp_path / "ppo_jump", which="warm_start")
    assert not (dest / "model.zip").exists()
    pm = json.loads((dest / "policy.json").read_text())
    assert pm["model"] == "warm_start" and pm["steps"] == 0 and pm["warm_start"]["expert"] == "jump"
    ctrl = load_policy(dest, terrain=StepTerrain(height=0.04))
    model = PPO.load(out / "warm_start" / "model.zip", device="cpu")
    obs = ctrl.observation(ewip_bullet.task.rest_state(), 0.0)
    with torch.no_grad():
        want = model.policy.get_distribution(torch.as_tensor(ctrl.normalize(obs)[None])).distribution.mean.numpy()[0]
    np.testing.assert_allclose(ctrl.policy(obs), np.clip(want, -1, 1), atol=1e-5)


def test_warm_start_and_init_from_together_are_refused(tmp_path):
    from ewip_bullet.training import train

    cfg = tmp_path / "bc.yaml"
    cfg.write_text(yaml.safe_dump(_config()))
    with pytest.raises(ConfigError, match="init-from"):
        train(cfg, seed=0, out=tmp_path / "run", progress_bar=False, verbose=0, init_from=tmp_path / "nowhere")
    assert not (tmp_path / "run").exists()


ROOT = Path(__file__).resolve().parents[1]


def test_the_shipped_ppo_jump_is_data_only_and_climbs_the_default_step():
    """policies/ppo_jump: the data-only files, trained on EWIP-Jump-v0 with the warm start from a committed
    tree; loaded with load_policy, it climbs the default 4 cm step from env.reset(seed=0)'s start."""
    from ewip_bullet.controllers import load_policy
    from ewip_bullet.evaluation.jump import evaluate_jump

    folder = ROOT / "policies" / "ppo_jump"
    assert sorted(p.name for p in folder.iterdir()) == ["actor.safetensors", "policy.json", "policy.onnx"]
    meta = json.loads((folder / "policy.json").read_text())
    assert meta["env_id"] == "EWIP-Jump-v0" and meta["algo"] == "ppo" and meta["observation_dim"] == 25
    assert meta["config"]["ppo"]["warm_start"]["expert"] == "jump" and meta["warm_start"]["rounds"]
    assert not meta["commit"].endswith("+dirty")
    ctrl = load_policy(folder)
    assert ctrl.terrain.height == 0.04 and ctrl.terrain.edge_x == 1.0
    row, = evaluate_jump(lambda t: load_policy(folder, terrain=t), heights=(0.04,), seeds=[0])
    assert row["success"] and not row["fell"] and row["peak_clearance"] > 0.04, row


def test_jump_evaluate_no_baselines_needs_a_policy(capsys):
    from ewip_bullet.cli.jump import main

    with pytest.raises(SystemExit):
        main(["evaluate", "--no-baselines", "--out", "/nonexistent/x.csv"])
    assert "--no-baselines needs" in capsys.readouterr().err


def test_an_eval_config_gives_a_step_policy_its_terrain(tmp_path):
    """In an eval config with a terrain, a policy trained on EWIP-Jump-v0 observes that step (not its
    default one); a flat-ground policy beside it still loads."""
    from ewip_bullet.evaluation.config import build_controllers, load_eval_config

    text = (ROOT / "eval" / "jump.yaml").read_text().replace("height: 0.04, edge_x: 1.0", "height: 0.03, edge_x: 1.2")
    text = text.replace("controllers:\n", "controllers:\n  - {name: PPO-EH, kind: policy, path: policies/ppo_eh}\n")
    (tmp_path / "jump.yaml").write_text(text)
    config = load_eval_config(tmp_path / "jump.yaml", policy_root=ROOT)
    built = {c.name: c for c in build_controllers(config, config.trajectory)}
    step = built["PPO (BC warm start)"]
    assert step.terrain.height == 0.03 and step.terrain.edge_x == 1.2
    assert built["PPO-EH"].terrain is None
    obs = step.observation(ewip_bullet.task.rest_state(), 0.0)
    np.testing.assert_allclose(obs[-3:-1], [1.2 - ewip_bullet.task.rest_state()[0], 0.03], atol=1e-6)
