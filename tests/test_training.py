"""Training infrastructure: strict configs, the split-learning-rate DDPG, short smoke
runs of each algorithm (logs, evaluation, checkpoints, summary), the policy loader's
observation, reproducibility, and ``--resume`` after ``kill -9``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from ewip_bullet.training.config import ConfigError, load_config, parse_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "train" / "configs"


def _small(algo: str, **overrides) -> dict:
    """A tiny config on the real env: runs in seconds."""
    if algo in ("ddpg", "td3", "sac"):
        body = {"env_id": "EWIP-EH-v0", "env_kwargs": {"control_dt": 0.05}, "n_timesteps": 400,
                "buffer_size": 10_000, "learning_starts": 100, "batch_size": 32,
                "normalize": {"norm_obs": True, "norm_reward": False},
                "policy_kwargs": {"net_arch": [32, 32]}, "eval_freq": 200, "checkpoint_freq": 200}
        body.update({"learning_rate_actor": 1e-5, "learning_rate_critic": 1e-4} if algo == "ddpg" else
                    {"learning_rate": 1e-4})
        if algo != "sac":   # SAC explores with its own policy
            body.update({"noise_type": "normal", "noise_std": 0.1})
    else:
        body = {"env_id": "EWIP-v0", "env_kwargs": {"control_dt": 0.05}, "n_timesteps": 256,
                "n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "learning_rate": 1e-4,
                "policy_kwargs": {"net_arch": [32, 32], "activation_fn": "tanh"},
                "eval_freq": 128, "checkpoint_freq": 128}
    body.update(overrides)
    return {algo: body}


def _write(tmp_path: Path, data: dict, name: str = "cfg.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


# ----------------------------------------------------------------------------- configs
SHIPPED_CONFIGS = sorted(CONFIGS.glob("*.yaml"))


def test_the_paper_and_tuned_configs_are_shipped():
    names = {p.stem for p in SHIPPED_CONFIGS}
    assert {"ddpg", "ddpg_eh", "ppo", "ppo_eh", "ddpg_tuned", "ddpg_eh_tuned", "ppo_tuned", "ppo_eh_tuned"} <= names


@pytest.mark.parametrize("path", SHIPPED_CONFIGS, ids=lambda p: p.stem)
def test_shipped_configs_load(path):
    name = path.stem
    cfg = load_config(path)
    assert cfg.env_id == ("EWIP-Jump-v0" if "jump" in name else "EWIP2-Velocity-EH-v0" if "velocity" in name
                          else "EWIP-EH-v0" if "_eh" in name else "EWIP-v0")
    # The paper's discount, except where a tracking config documents its own horizon (>= 1 s).
    if "tracking" in name and name != "ppo_eh_tracking":
        horizon = cfg.env_kwargs["control_dt"] / (1.0 - cfg.hyperparams["gamma"])
        assert cfg.hyperparams["gamma"] != 0.99 and 1.0 <= horizon <= 5.0
    else:
        assert cfg.hyperparams["gamma"] == 0.99
    if cfg.algo in ("ddpg", "td3", "sac") and "velocity" not in name:   # at the paper's DDPG period
        assert cfg.env_kwargs["control_dt"] == 0.05
        assert cfg.hyperparams["buffer_size"] == 1_000_000
    else:
        assert cfg.env_kwargs["control_dt"] == 0.01


@pytest.mark.parametrize("name", ["ddpg", "ddpg_eh", "ppo", "ppo_eh"])
def test_paper_configs_hold_the_paper_settings(name):
    cfg = load_config(CONFIGS / f"{name}.yaml")
    hp = cfg.hyperparams
    if cfg.algo == "ddpg":
        assert (hp["learning_rate_actor"], hp["learning_rate_critic"]) == (1e-5, 1e-4)
    else:
        assert hp["learning_rate"] == 1e-4


def test_unknown_key_is_an_error_naming_it():
    data = _small("ddpg", learning_rate_critc=1e-3)
    with pytest.raises(ConfigError, match="learning_rate_critc"):
        parse_config(data)
    with pytest.raises(ConfigError, match="n_epochs"):
        parse_config(_small("ddpg", n_epochs=3))          # a PPO key in a DDPG config
    with pytest.raises(ConfigError, match="learning_rate_actor"):
        parse_config(_small("ppo", learning_rate_actor=1e-3))
    with pytest.raises(ConfigError, match="noise_type is for DDPG/TD3"):
        parse_config(_small("sac", noise_type="normal"))   # SAC explores with its own policy
    with pytest.raises(ConfigError, match="a2c"):
        parse_config({"a2c": {"env_id": "EWIP-v0", "n_timesteps": 10}})
    with pytest.raises(ConfigError, match="exactly one top-level key"):
        parse_config({"ddpg": {}, "ppo": {}})
    with pytest.raises(ConfigError, match="bogus"):
        parse_config(_small("ppo", normalize={"bogus": 1}))
    with pytest.raises(ConfigError, match="env_id"):
        parse_config({"ppo": {"n_timesteps": 10}})


def test_unknown_key_in_a_file_names_the_file(tmp_path):
    p = _write(tmp_path, _small("ppo", n_step=3))
    with pytest.raises(ConfigError, match=r"cfg\.yaml.*'n_step'"):
        load_config(p)


# ------------------------------------------------------------------- split-lr DDPG
def test_split_lr_ddpg_sets_the_two_learning_rates():
    from ewip_bullet.training.ddpg import SplitLRDDPG

    model = SplitLRDDPG("MlpPolicy", "Pendulum-v1", learning_rate_actor=1e-5, learning_rate_critic=1e-4,
                        learning_starts=20, batch_size=16, buffer_size=1000,
                        policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    lrs = lambda: (model.actor.optimizer.param_groups[0]["lr"], model.critic.optimizer.param_groups[0]["lr"])
    assert lrs() == (1e-5, 1e-4)
    # Spoil both; a training step must set each optimiser back to its own rate
    # (plain SB3 DDPG would put the single learning_rate on both).
    for opt in (model.actor.optimizer, model.critic.optimizer):
        opt.param_groups[0]["lr"] = 0.5
    model.learn(60)
    assert lrs() == (1e-5, 1e-4)
    with pytest.raises(TypeError):
        SplitLRDDPG("MlpPolicy", "Pendulum-v1", learning_rate=1e-3)


# --------------------------------------------------------------------- smoke runs
@pytest.mark.parametrize("algo", ["ddpg", "ppo", "sac", "td3"])
def test_smoke_run_writes_logs_checkpoints_and_summary(tmp_path, algo):
    from ewip_bullet.training.trainer import train

    cfg = _write(tmp_path, _small(algo))
    out = tmp_path / "run"
    summary = train(cfg, seed=1, out=out, progress_bar=False, verbose=0)
    run = json.loads((out / "run.json").read_text())
    for key in ("config", "git_commit", "seed", "num_timesteps", "episodes", "wall_s", "env"):
        assert key in run
    assert run["status"] == "finished" and run["seed"] == 1
    assert run["num_timesteps"] >= _small(algo)[algo]["n_timesteps"]
    assert run["env"]["control_dt"] == 0.05
    for key in ("sample_time_s", "episodes", "mean_max_reward"):
        assert key in summary
    assert summary["episodes"] == run["episodes"] > 0
    header = (out / "episodes.csv").read_text().splitlines()[0].split(",")
    for col in ("return", "length", "tracking_rms_x", "cost_theta", "cost_x_error", "reward_penalty"):
        assert col in header
    assert len((out / "episodes.csv").read_text().splitlines()) == run["episodes"] + 1
    assert len((out / "evaluations.csv").read_text().splitlines()) >= 2
    assert (out / "best_model" / "model.zip").exists() and (out / "final_model" / "model.zip").exists()
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    ckdir = out / "checkpoints" / ck["checkpoint"]
    assert (ckdir / "model.zip").exists() and (ckdir / "state.json").exists()
    if algo != "ppo":
        assert (ckdir / "replay_buffer.npz").exists() and (ckdir / "normalization.json").exists()
    # no pickle but model.zip: the statistics as data, and each saved model's actor as a data-only policy
    assert not list(out.rglob("*.pkl")) and (out / "final_model" / "policy.json").exists()
    assert list((out / "logs").rglob("events.out.tfevents*")) and list((out / "logs").rglob("progress.csv"))
    assert (out / "summary.md").read_text().count("|") > 10
    with pytest.raises(FileExistsError):
        train(cfg, seed=1, out=out, progress_bar=False, verbose=0)


def test_exported_policy_builds_the_env_observation(tmp_path):
    """load_policy's observation (incl. error history and normalisation) is the env's, step by step."""
    import gymnasium as gym

    from ewip_bullet.controllers import load_policy
    from ewip_bullet.training.export import export_policy
    from ewip_bullet.training.trainer import train

    out = tmp_path / "run"
    train(_write(tmp_path, _small("ddpg", n_timesteps=300)), seed=0, out=out, progress_bar=False, verbose=0)
    ctrl = load_policy(export_policy(out, tmp_path / "ddpg_eh", which="final_model"))
    assert ctrl.control_dt == 0.05 and ctrl.error_history == 6
    env = gym.make("EWIP-EH-v0", control_dt=0.05, reset_noise_scale=0.0)
    obs, info = env.reset(seed=0)
    ctrl.reset()
    for k in range(15):  # more steps than the 6-step history: the oldest entries drop out
        mine = ctrl.observation(info["state"], k * ctrl.control_dt)
        np.testing.assert_allclose(mine, obs, atol=1e-6)
        a, _ = ctrl.model.predict(ctrl.normalize(obs), deterministic=True)
        obs, _, term, _, info = env.step(a * np.array([0.01, 0.01]))  # small: stay up for 15 steps
        assert not term
    meta = json.loads((tmp_path / "ddpg_eh" / "policy.json").read_text())
    for key in ("config", "seed", "steps", "episodes", "wall_clock_s", "commit"):
        assert key in meta
    env.close()


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_sb3_off_policy_actor_exports_as_its_deterministic_action(tmp_path, algo):
    """SB3's SAC (tanh of the squashed Gaussian's mean) and TD3 ship as data-only actors that act as
    ``model.predict(deterministic=True)`` does, on observations the model never saw."""
    from stable_baselines3 import SAC, TD3

    from ewip_bullet.controllers import load_policy
    from ewip_bullet.training.trainer import train

    out = tmp_path / "run"
    train(_write(tmp_path, _small(algo, n_timesteps=300)), seed=0, out=out, progress_bar=False, verbose=0)
    model = {"sac": SAC, "td3": TD3}[algo].load(out / "final_model" / "model.zip", device="cpu")
    ctrl = load_policy(out / "final_model")
    assert json.loads((out / "final_model" / "policy.json").read_text())["actor"]["output"] == "tanh"
    # Normalised observations, as both act on them (the statistics are the env's, outside the model).
    obs = np.random.default_rng(0).normal(0.0, 2.0, (64, model.observation_space.shape[0])).astype(np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    got, _ = ctrl.model.predict(obs)
    np.testing.assert_allclose(got, expected, atol=1e-5)
    assert np.abs(expected).max() > 1e-3   # a live actor, not zeros


def test_same_seed_same_run(tmp_path):
    from ewip_bullet.training.trainer import train

    cfg = _write(tmp_path, _small("ddpg", n_timesteps=250, eval_freq=1000, checkpoint_freq=1000))
    rows = []
    for i in range(2):
        train(cfg, seed=3, out=tmp_path / f"r{i}", progress_bar=False, verbose=0)
        lines = (tmp_path / f"r{i}" / "episodes.csv").read_text().splitlines()
        rows.append([ln.split(",")[3:] for ln in lines])  # drop episode/timesteps/wall-clock columns
    assert rows[0] == rows[1]


# ------------------------------------------------------------------ resume after kill -9
def test_resume_after_kill_9(tmp_path):
    from ewip_bullet.training.checkpoint import latest_checkpoint
    from ewip_bullet.training.trainer import train

    # No gradient updates before learning_starts: env steps only, so checkpoints come fast.
    cfg = _write(tmp_path, _small("ddpg", n_timesteps=100_000, learning_starts=100_000,
                                  checkpoint_freq=300, eval_freq=100_000))
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ewip_bullet.cli", "train", str(cfg), "--seed", "0",
                             "--out", str(out), "--no-progress-bar"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            ck = latest_checkpoint(out)
            if ck is not None and json.loads((ck / "state.json").read_text())["num_timesteps"] >= 600:
                break
            assert proc.poll() is None, "training exited early"
            time.sleep(0.2)
        else:
            pytest.fail("no checkpoint within 90 s")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    ck = latest_checkpoint(out)
    state = json.loads((ck / "state.json").read_text())
    steps, episodes = state["num_timesteps"], state["episodes"]
    assert steps >= 600 and steps % 300 == 0
    # SB3 calls callbacks just before storing the step's transition: the checkpoint has all but that one.
    with np.load(ck / "replay_buffer.npz") as buf:
        assert steps - 1 <= buf["observations"].shape[0] <= steps

    total = steps + 300
    summary = train(cfg, seed=0, out=out, total_timesteps=total, resume=True, progress_bar=False, verbose=0,
                    trust_pickle=True)
    run = json.loads((out / "run.json").read_text())
    assert run["segments"][-1]["from_steps"] == steps          # lost less than one checkpoint interval
    assert run["num_timesteps"] == total and run["status"] == "finished"
    assert summary["episodes"] == run["episodes"] >= episodes
    assert run["wall_s"] >= state["wall_s"]
    # The episode log holds the checkpoint's episodes plus the new ones, numbered on.
    lines = (out / "episodes.csv").read_text().splitlines()[1:]
    assert [int(ln.split(",")[0]) for ln in lines] == list(range(1, run["episodes"] + 1))
    ck2 = latest_checkpoint(out)
    with np.load(ck2 / "replay_buffer.npz") as buf:
        assert total - 2 <= buf["observations"].shape[0] <= total  # restored, then grown


def test_every_command_parses_in_the_cli_package(capsys):
    """``ewip --help`` lists every command, and each answers its own --help from ewip_bullet/cli/."""
    from ewip_bullet.cli import COMMANDS, main

    assert main(["--help"]) == 0
    listed = capsys.readouterr().out
    for name, (module, _, _) in COMMANDS.items():
        assert name in listed and module.startswith("ewip_bullet.cli.")
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0 and f"ewip {name}" in capsys.readouterr().out
    assert main(["nope"]) == 2 and "unknown command 'nope'" in capsys.readouterr().err


def test_exploring_starts_wrapper():
    from ewip_bullet.training.env_factory import make_env

    cfg = parse_config(_small("ppo", start_x_range=[0.5, 1.5]))
    assert cfg.wrappers == [{"start_states": {"x_range": [0.5, 1.5]}}]  # exploring starts are a wrapper
    env = make_env("EWIP-v0", {"control_dt": 0.05}, cfg.wrappers)
    xs = [env.reset(seed=0)[0][0]] + [env.reset()[0][0] for _ in range(5)]
    assert all(0.5 <= x <= 1.5 for x in xs) and len(set(np.round(xs, 6))) == 6
    obs, info = env.reset(seed=0)
    assert obs[3] == pytest.approx(obs[0] / 0.1, rel=1e-5)  # wheel angle rolled to x
    env.close()
    with pytest.raises(ConfigError, match="start_x_range"):
        parse_config(_small("ppo", start_x_range=[2.0, 1.0]))
    with pytest.raises(ConfigError, match="wrappers\\[0\\].*earthquake"):
        parse_config(_small("ppo", wrappers=[{"earthquake": {}}]))
    with pytest.raises(ConfigError, match="push.*unknown argument.*strength"):
        parse_config(_small("ppo", wrappers=[{"push": {"strength": 1}}]))
    with pytest.raises(ConfigError, match="backend"):
        parse_config(_small("ppo", backend="mujoco"))
    # A training reference given as waypoints; evaluation stays on the paper's trajectory.
    from ewip_bullet.training.env_factory import make_eval_env
    from ewip_bullet.trajectory import PAPER_TRAJECTORY

    kw = {"control_dt": 0.05, "trajectory": [[0.0, 0.0, 0.1], [4.0, 2.0, 0.1], [10.0, 2.0, 0.1]]}
    env = make_env("EWIP-v0", kw)
    assert env.unwrapped.trajectory.x_ref(4.0) == 2.0
    env.close()
    env = make_eval_env("EWIP-v0", kw)
    assert env.unwrapped.trajectory == PAPER_TRAJECTORY and env.unwrapped.reset_noise_scale == 0.0
    env.close()


def test_resume_restores_the_trained_weights_and_replay_buffer(tmp_path):
    """Resuming continues from the checkpoint's learned networks, not from a fresh initialisation."""
    import torch
    from stable_baselines3 import DDPG

    from ewip_bullet.training.checkpoint import latest_checkpoint
    from ewip_bullet.training.trainer import train

    # Checkpoints at steps 200 and 400 (both kept); gradient updates start after step 200,
    # so the first holds the initial networks and the second the trained ones.
    cfg = _write(tmp_path, _small("ddpg", n_timesteps=400, learning_starts=200, checkpoint_freq=200,
                                  eval_freq=100_000))
    out = tmp_path / "run"
    train(cfg, seed=0, out=out, total_timesteps=400, progress_bar=False, verbose=0)
    ck = latest_checkpoint(out)
    assert ck.name == "step_0000000400"
    before = DDPG.load(out / "checkpoints" / "step_0000000200" / "model.zip", device="cpu").policy.state_dict()
    trained = DDPG.load(ck / "model.zip", device="cpu").policy.state_dict()
    assert before.keys() == trained.keys()
    for net in ("actor.", "critic."):  # updates happened to both networks of this model
        assert any(not torch.equal(before[k], trained[k]) for k in before if k.startswith(net)), net

    # Resume at the checkpoint's own step count: nothing left to train, so the networks must come back exactly.
    train(cfg, seed=0, out=out, total_timesteps=400, resume=True, progress_bar=False, verbose=0, trust_pickle=True)
    final = DDPG.load(out / "final_model" / "model.zip", device="cpu").policy.state_dict()
    for key, value in trained.items():
        assert torch.equal(value, final[key]), key


def test_init_from_a_policy_copies_the_actor_and_its_statistics(tmp_path):
    """--init-from: a new run starts from a shipped actor (the fine-tuning path from the analytic backend)."""
    import torch

    from ewip_bullet.controllers import load_policy
    from ewip_bullet.training.trainer import train

    shipped = Path(__file__).resolve().parent.parent / "policies" / "ppo_eh"
    cfg = _small("ppo", n_timesteps=64, n_steps=32, batch_size=32, eval_freq=10_000, checkpoint_freq=10_000,
                 policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}}, learning_rate=0.0,
                 normalize={"norm_obs": True, "norm_reward": False})
    cfg["ppo"]["env_kwargs"] = {"control_dt": 0.01}
    cfg["ppo"]["env_id"] = "EWIP-EH-v0"
    out = tmp_path / "run"
    train(_write(tmp_path, cfg), seed=0, out=out, progress_bar=False, verbose=0, init_from=shipped)
    assert json.loads((out / "run.json").read_text())["init_from"]["path"] == str(shipped)
    # learning_rate 0: the final model is still the shipped actor (and its observation statistics)
    src = load_policy(shipped)
    from stable_baselines3 import PPO

    model = PPO.load(out / "final_model" / "model.zip", device="cpu")
    obs = np.random.default_rng(0).normal(size=(5, 22)).astype(np.float32)
    with torch.no_grad():
        mine = model.policy.get_distribution(torch.as_tensor(src.normalize(obs))).distribution.mean.numpy()
    np.testing.assert_allclose(np.clip(mine, -1, 1), src.policy(obs), atol=1e-5)
    wrong = _small("ppo", n_timesteps=64, n_steps=32, batch_size=32, policy_kwargs={"net_arch": [16]},
                   normalize={"norm_obs": True, "norm_reward": False})
    wrong["ppo"]["env_id"], wrong["ppo"]["env_kwargs"] = "EWIP-EH-v0", {"control_dt": 0.01}
    with pytest.raises(ConfigError, match="do not match"):
        train(_write(tmp_path, wrong, "wrong.yaml"), seed=0, out=tmp_path / "run2", progress_bar=False, verbose=0,
              init_from=shipped)
    assert not (tmp_path / "run2").exists()  # no half-made run left behind
    raw = _small("ppo", n_timesteps=64, n_steps=32, batch_size=32, normalize=False,
                 policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}})
    raw["ppo"]["env_id"], raw["ppo"]["env_kwargs"] = "EWIP-EH-v0", {"control_dt": 0.01}
    with pytest.raises(ConfigError, match="normalisation"):
        train(_write(tmp_path, raw, "raw.yaml"), seed=0, out=tmp_path / "run3", progress_bar=False, verbose=0,
              init_from=shipped)
