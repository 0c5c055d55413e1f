"""The jitted learner (``learner: jax``): its configs, the export's parity with the learner's own forward
pass, and ``ewip train`` / ``--resume`` / ``--init-from`` / ``ewip train export`` end to end on tiny runs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

from ewip_bullet.controllers import load_policy  # noqa: E402
from ewip_bullet.envs.jax_env import JaxEWIPEnv  # noqa: E402
from ewip_bullet.training.config import ConfigError, parse_config  # noqa: E402
from ewip_bullet.training.jax.offpolicy import OffPolicy, OffPolicySettings  # noqa: E402
from ewip_bullet.training.jax.ppo import PPO, PPOSettings  # noqa: E402
from ewip_bullet.training.jax.trainer import save_actor  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("algo", ["ppo", "ddpg", "sac"])
def test_export_matches_the_learners_forward_pass(tmp_path, algo):
    """The shipped folder (torch and ONNX backends) acts as the learner's own deterministic actor, with
    the observation statistics folded in, to 1e-5."""
    env = JaxEWIPEnv(4, control_dt=0.05, error_history=6)
    if algo == "ppo":
        learner = PPO(env, PPOSettings(n_steps=8, batch_size=32, norm_obs=True, pi_arch=(32, 16)))
    else:
        learner = OffPolicy(env, OffPolicySettings(algo=algo, buffer_size=64, net_arch=(32, 16), norm_obs=True))
    st = learner.init(jax.random.key(1))
    rng = np.random.default_rng(0)
    obs = (rng.standard_normal((256, env.observation_dim)) * np.r_[[1.0, 0.01, 0.1, 10, 0.05], np.ones(17)]).astype(np.float32)
    st = st._replace(obs_stats=st.obs_stats.update(jnp.asarray(obs[:128]) * 1.5 + 0.3))
    # Non-trivial weights: the init's output layer is near zero for PPO.
    st = st._replace(actor=jax.tree.map(lambda a: a + 0.3 * jax.random.normal(jax.random.key(2), a.shape), st.actor))
    save_actor(tmp_path / "p", learner, st, {"algo": algo, "learner": "jax", "env_id": "EWIP-EH-v0", "env_kwargs": {},
                                             "control_dt": 0.05, "error_history": 6})
    want = np.asarray(learner.policy_mean(learner.actor_layers(st), st.obs_stats, jnp.asarray(obs)))
    assert np.abs(want).max() > 0.1 and np.abs(want).max() <= 1.0
    for backend in ("torch", "onnx"):
        got = load_policy(tmp_path / "p", backend=backend).policy(obs)
        assert np.abs(got - want).max() <= 1e-5, (backend, np.abs(got - want).max())


def _config(algo: str, **over) -> dict:
    body = {"learner": "jax", "env_id": "EWIP-EH-v0", "env_kwargs": {"control_dt": 0.05}, "backend": "analytic",
            "n_envs": 8, "n_timesteps": 512, "eval_freq": 256, "checkpoint_freq": 256, "normalize": {"norm_obs": True},
            "policy_kwargs": {"net_arch": [16, 16] if algo != "ppo" else {"pi": [16], "vf": [16]}}}
    if algo == "ppo":
        body.update(n_steps=16, batch_size=64, n_epochs=2)
        body["policy_kwargs"]["log_std_init"] = -1.5
    else:
        body.update(buffer_size=1024, learning_starts=64, batch_size=32, gradient_steps=1)
        if algo != "sac":
            body.update(noise_type="normal", noise_std=0.1)
    body.update(over)
    return {algo: body}


def test_config_checks_types_values_and_the_backend():
    parse_config(_config("ppo"))
    parse_config(_config("td3"))
    parse_config(_config("sac"))
    bad = [({"gamma": "high"}, "gamma"), ({"backend": "pybullet"}, "backend: analytic"),
           ({"use_sde": True}, "use_sde"), ({"env_id": "CartPole-v1"}, "E-WIP"), ({"n_steps": 0}, "n_steps"),
           ({"clip_range": -1}, "clip_range"), ({"learner": "tf"}, "learner"), ({"target_policy_noise": 0.2}, "unknown key")]
    for over, match in bad:
        with pytest.raises(ConfigError, match=match):
            parse_config(_config("ppo", **over))
    with pytest.raises(ConfigError, match="policy_delay"):
        parse_config(_config("ddpg", policy_delay=2))
    with pytest.raises(ConfigError, match="ent_coef"):
        parse_config(_config("sac", ent_coef=0.1))
    with pytest.raises(ConfigError, match="a2c"):
        parse_config({"a2c": {"env_id": "EWIP-EH-v0", "n_timesteps": 10, "learner": "jax", "backend": "analytic"}})
    sb3_td3 = parse_config({"td3": {"env_id": "EWIP-EH-v0", "n_timesteps": 10}})   # both learners train TD3
    assert (sb3_td3.algo, sb3_td3.learner) == ("td3", "sb3")


def _ewip(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "ewip_bullet.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_train_resume_export_init_from(tmp_path, algo):
    cfg = tmp_path / f"{algo}_fast.yaml"
    cfg.write_text(yaml.safe_dump(_config(algo)))
    run = tmp_path / "run"
    res = _ewip("train", cfg, "--out", run, "--seed", 3)
    assert res.returncode == 0, res.stderr[-2000:]
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "finished" and meta["learner"] == "jax" and meta["num_timesteps"] >= 512
    rows = (run / "episodes.csv").read_text().splitlines()
    assert len(rows) - 1 == meta["episodes"] >= 1
    assert len((run / "evaluations.csv").read_text().splitlines()) - 1 == 2   # at 256 and 512 steps, in PyBullet
    ctrl = load_policy(run / "final_model")
    assert ctrl.policy(np.zeros((1, 22), np.float32)).shape == (1, 2)

    # --resume continues from the last checkpoint: the counters go on, a second segment is recorded.
    res = _ewip("train", cfg, "--out", run, "--seed", 3, "--resume", "--total-timesteps", 1024)
    assert res.returncode == 0, res.stderr[-2000:]
    meta = json.loads((run / "run.json").read_text())
    assert meta["num_timesteps"] >= 1024 and [s["from_steps"] for s in meta["segments"]][1] >= 512
    assert len((run / "episodes.csv").read_text().splitlines()) - 1 == meta["episodes"]
    if algo != "ppo":
        return  # export and init-from are the learner's, not the algorithm's: once is enough

    # ewip train export writes the shipped format with the run's provenance.
    dest = tmp_path / "policy"
    res = _ewip("train", "export", run, dest, "--which", "final_model")
    assert res.returncode == 0, res.stderr[-2000:]
    shipped = json.loads((dest / "policy.json").read_text())
    assert shipped["learner"] == "jax" and shipped["algo"] == algo and shipped["seed"] == 3
    obs = np.random.default_rng(0).standard_normal((5, 22)).astype(np.float32)
    np.testing.assert_allclose(load_policy(dest).policy(obs), load_policy(run / "final_model").policy(obs), atol=1e-6)

    # --init-from a policy folder: a new run starts from its actor.
    res = _ewip("train", cfg, "--out", tmp_path / "run2", "--init-from", dest, "--total-timesteps", 8)
    assert res.returncode == 0, res.stderr[-2000:]
    assert json.loads((tmp_path / "run2" / "run.json").read_text())["init_from"]["path"] == str(dest)


def test_a_refused_config_leaves_no_run_folder(tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(_config("ppo", n_steps=15)))  # 15 x 8 robots is no multiple of batch 64
    res = _ewip("train", cfg, "--out", tmp_path / "run")
    assert res.returncode == 2 and "batch_size" in res.stderr
    assert not (tmp_path / "run").exists()


def test_shipped_fast_configs_match_their_analytic_twins():
    """ppo_eh_fast / ddpg_eh_fast train the same task, env settings and network as the SB3 configs."""
    from ewip_bullet.training.config import load_config

    for fast, twin in (("ppo_eh_fast", "ppo_eh_analytic"), ("ddpg_eh_fast", "ddpg_eh_analytic")):
        a, b = load_config(ROOT / f"train/configs/{fast}.yaml"), load_config(ROOT / f"train/configs/{twin}.yaml")
        assert a.learner == "jax" and b.learner == "sb3"
        for field in ("env_id", "env_kwargs", "n_envs", "wrappers", "normalize", "backend"):
            assert getattr(a, field) == getattr(b, field), field
        assert a.hyperparams["policy_kwargs"]["net_arch"] == b.hyperparams["policy_kwargs"]["net_arch"]
