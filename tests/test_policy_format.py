"""The data-only policy format (issue 13): loading a policy runs no one else's code.

* crafted pickles (a ``vecnormalize.pkl``, an SB3 ``model.zip`` whose ``:serialized:`` field
  unpickles to ``os.system('touch MARKER')``) are refused or ignored: the marker never appears;
* the data-only actor (torch and ONNX) acts as the SB3 model it came from, along real rollouts;
* ``ewip train export`` converts an SB3 folder into the same files as shipped;
* broken folders give errors that name the file.
"""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ewip_bullet.controllers.policy import PickleRefusedError, load_policy

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("ddpg", "ddpg_eh", "ppo", "ppo_eh", "ppo_eh_tracking", "ddpg_eh_tracking")   # the SB3-layout round trips (DDPG, PPO)


def _shipped(variant: str) -> Path:
    folder = ROOT / "policies" / variant
    assert (folder / "policy.json").exists(), f"policies/{variant} is missing"
    return folder


@pytest.fixture(autouse=True)
def _no_trust_from_env(monkeypatch):
    monkeypatch.delenv("EWIP_TRUST_PICKLE", raising=False)


class Payload:
    """Unpickling this runs ``touch <marker>``: what a malicious file would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch '{self.marker}'",)


def _sb3_folder(variant: str, dest: Path) -> Path:
    """The shipped policy in its old layout: an SB3 ``model.zip`` + ``vecnormalize.pkl`` (+ ``policy.json``),
    rebuilt from the data-only files with SB3's own classes (the policy structure SB3 gives the config)."""
    import gymnasium as gym
    import safetensors.torch
    from stable_baselines3 import DDPG, PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    from torch import nn

    src = _shipped(variant)
    meta = json.loads((src / "policy.json").read_text())
    hp = meta["config"][meta["algo"]]
    dim = meta["actor"]["layers"][0]  # 10 + 2 * error_history (+ a reference preview)

    class Spaces(gym.Env):  # only the spaces matter to build the model (and the env is not under test)
        observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(dim, np.float32), {}

        def step(self, action):
            return np.zeros(dim, np.float32), 0.0, False, False, {}

    venv = DummyVecEnv([Spaces])
    if meta["algo"] == "ddpg":
        model = DDPG("MlpPolicy", venv, buffer_size=100, policy_kwargs=hp["policy_kwargs"], device="cpu")
        mods = list(model.policy.actor.mu)
    else:
        model = PPO("MlpPolicy", venv, use_sde=hp.get("use_sde", False), policy_kwargs=hp["policy_kwargs"],
                    device="cpu")
        mods = list(model.policy.mlp_extractor.policy_net) + [model.policy.action_net]
    tensors = safetensors.torch.load_file(str(src / "actor.safetensors"))
    for i, lin in enumerate(m for m in mods if isinstance(m, nn.Linear)):
        lin.weight.data.copy_(tensors[f"{2 * i}.weight"])
        lin.bias.data.copy_(tensors[f"{2 * i}.bias"])
    norm = meta["normalization"]
    vn = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=norm["clip_obs"], epsilon=norm["epsilon"])
    vn.obs_rms.mean = np.array(norm["obs_mean"])
    vn.obs_rms.var = np.array(norm["obs_var"])
    dest.mkdir(parents=True)
    model.save(dest / "model.zip")
    vn.save(str(dest / "vecnormalize.pkl"))
    old_meta = {k: v for k, v in meta.items() if k not in ("format_version", "actor", "normalization", "onnx")}
    (dest / "policy.json").write_text(json.dumps(old_meta, indent=2))
    venv.close()
    return dest


@pytest.fixture(scope="module")
def sb3_folders(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("sb3")
    return {v: _sb3_folder(v, root / v) for v in VARIANTS}


def _craft_zip(genuine: Path, out: Path, marker: Path) -> None:
    """``genuine`` with its ``observation_space`` ':serialized:' field replaced by the payload."""
    with zipfile.ZipFile(genuine) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data":
                fields = json.loads(data)
                assert ":serialized:" in fields["observation_space"]
                fields["observation_space"][":serialized:"] = base64.b64encode(pickle.dumps(Payload(marker))).decode()
                data = json.dumps(fields).encode()
            zout.writestr(item, data)


def _craft_pkl(out: Path, marker: Path) -> None:
    out.write_bytes(pickle.dumps(Payload(marker)))


# ------------------------------------------------------------------------- crafted pickles

def test_the_crafted_files_are_live(tmp_path, sb3_folders):
    """Sanity check of the tests below: loading the crafted files the old way does run the payload."""
    marker = tmp_path / "MARKER"
    _craft_pkl(tmp_path / "vecnormalize.pkl", marker)
    pickle.loads((tmp_path / "vecnormalize.pkl").read_bytes())
    assert marker.exists()
    marker.unlink()
    folder = tmp_path / "old"
    shutil.copytree(sb3_folders["ddpg"], folder)
    _craft_zip(sb3_folders["ddpg"] / "model.zip", folder / "model.zip", marker)
    try:
        load_policy(folder, trust_pickle=True)
    except Exception:
        pass  # SB3 fails on the bogus observation space, after unpickling it
    assert marker.exists()


@pytest.mark.parametrize("backend", ["torch", "onnx"])
def test_crafted_pickles_beside_a_data_only_policy_are_never_opened(tmp_path, sb3_folders, backend):
    marker = tmp_path / "MARKER"
    folder = tmp_path / "ddpg_eh"
    shutil.copytree(_shipped("ddpg_eh"), folder)
    _craft_pkl(folder / "vecnormalize.pkl", marker)
    _craft_zip(sb3_folders["ddpg_eh"] / "model.zip", folder / "model.zip", marker)
    ctrl = load_policy(folder, backend=backend)
    ctrl.reset()
    assert np.all(np.isfinite(ctrl.act(np.r_[0.0, 0.05, 0.01, 0, 0.3, 0, 0, 0, 0, 0], 0.0)))
    assert not marker.exists()


@pytest.mark.parametrize("env", [None, "0", "true"])
def test_crafted_pickles_without_a_data_only_actor_are_refused(tmp_path, sb3_folders, monkeypatch, env):
    if env is not None:
        monkeypatch.setenv("EWIP_TRUST_PICKLE", env)  # only "1" opts in
    marker = tmp_path / "MARKER"
    folder = tmp_path / "old"
    shutil.copytree(sb3_folders["ppo_eh"], folder)
    _craft_pkl(folder / "vecnormalize.pkl", marker)
    _craft_zip(sb3_folders["ppo_eh"] / "model.zip", folder / "model.zip", marker)
    for target in (folder, folder / "policy.json", folder / "model.zip", folder / "vecnormalize.pkl"):
        with pytest.raises(PickleRefusedError) as err:
            load_policy(target)
        msg = str(err.value)
        assert "arbitrary code" in msg and "trust_pickle=True" in msg and "EWIP_TRUST_PICKLE=1" in msg
        assert str(folder) in msg
    # a named pickle is refused even where a data-only actor sits beside it
    shutil.copy(_shipped("ppo_eh") / "actor.safetensors", folder)
    with pytest.raises(PickleRefusedError):
        load_policy(folder / "vecnormalize.pkl")
    assert not marker.exists()


def test_trusted_sb3_folders_load_on_request(sb3_folders, monkeypatch):
    assert load_policy(sb3_folders["ppo"], trust_pickle=True).backend == "sb3"
    monkeypatch.setenv("EWIP_TRUST_PICKLE", "1")
    assert load_policy(sb3_folders["ddpg"]).backend == "sb3"


# ------------------------------------------------------------------------- parity

class _Recorder:
    """A controller that keeps the observations it acted on."""

    def __init__(self, ctrl) -> None:
        self.ctrl, self.obs = ctrl, []
        self.name, self.control_dt = ctrl.name, ctrl.control_dt
        self.trajectory, self.params = ctrl.trajectory, ctrl.params

    def reset(self) -> None:
        self.ctrl.reset()

    def act(self, state, t):
        obs = self.ctrl.observation(state, t)
        self.obs.append(obs)
        return self.ctrl.action(obs)


def _rollout_observations(ctrls, seeds=(0, 1)) -> np.ndarray:
    from ewip_bullet import run_episode
    from ewip_bullet.task import DEFAULT_START

    obs = []
    for ctrl, seed in zip(ctrls, seeds):
        rec = _Recorder(ctrl)
        run_episode(rec, initial_state=DEFAULT_START.sample(np.random.default_rng(seed), ctrl.params))
        obs += rec.obs
    return np.array(obs, dtype=np.float32)


@pytest.mark.parametrize("variant", VARIANTS)
def test_data_only_actor_acts_as_the_sb3_model(variant, sb3_folders):
    """Along rollouts of the SB3 model and of the new loader: the same actions, one observation at a time
    as the controller runs them (torch ≤ 1e-6, ONNX ≤ 1e-5)."""
    sb3 = load_policy(sb3_folders[variant], trust_pickle=True)
    new = load_policy(_shipped(variant))
    onnx = load_policy(_shipped(variant), backend="onnx")
    obs = _rollout_observations([sb3, new])
    assert len(obs) > 400
    a_sb3 = np.array([sb3.policy(o) for o in obs]).reshape(-1, 2)
    a_new = np.array([new.policy(o) for o in obs]).reshape(-1, 2)
    a_onnx = np.array([onnx.policy(o) for o in obs]).reshape(-1, 2)
    d_new, d_onnx = np.abs(a_new - a_sb3).max(), np.abs(a_onnx - a_sb3).max()
    print(f"{variant}: {len(obs)} observations, max |new − sb3| {d_new:.2e}, max |onnx − sb3| {d_onnx:.2e}")
    assert d_new <= 1e-6
    assert d_onnx <= 1e-5
    assert np.abs(onnx.policy(obs) - a_sb3).max() <= 1e-5  # batched too
    scale = max(new.params.tau_max, new.params.f_in_max)
    for o in obs[::50]:  # and so does the scaled action of act()
        np.testing.assert_allclose(new.action(o), sb3.action(o), rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("variant", VARIANTS)
def test_export_converts_an_sb3_folder_into_the_shipped_files(variant, sb3_folders, tmp_path):
    import safetensors.torch
    import torch

    from ewip_bullet.cli.train import export_main as main

    dest = tmp_path / variant
    assert main([str(sb3_folders[variant]), str(dest)]) == 2 and not dest.exists()   # pickles: only on request
    assert main([str(sb3_folders[variant]), str(dest), "--trust-pickle"]) == 0
    assert sorted(p.name for p in dest.iterdir()) == ["actor.safetensors", "policy.json", "policy.onnx"]
    got, want = (json.loads((f / "policy.json").read_text()) for f in (dest, _shipped(variant)))
    for key in ("format_version", "actor", "normalization", "algo", "env_id", "env_kwargs", "error_history",
                "control_dt", "commit"):
        assert got[key] == want[key], key
    a, b = (safetensors.torch.load_file(str(f / "actor.safetensors")) for f in (dest, _shipped(variant)))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# ------------------------------------------------------------------------- errors

@pytest.fixture
def ddpg_eh(tmp_path) -> Path:
    folder = tmp_path / "ddpg_eh"
    shutil.copytree(_shipped("ddpg_eh"), folder)
    return folder


def test_unknown_backend(ddpg_eh):
    with pytest.raises(ValueError, match="unknown backend 'tflite'"):
        load_policy(ddpg_eh, backend="tflite")


@pytest.mark.parametrize("name, backend", [("policy.json", "torch"), ("actor.safetensors", "torch"),
                                           ("policy.onnx", "onnx")])
def test_missing_file_is_named(ddpg_eh, name, backend):
    (ddpg_eh / name).unlink()
    with pytest.raises(FileNotFoundError, match=name):
        load_policy(ddpg_eh, backend=backend)


def test_missing_folder_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_policy(tmp_path / "nowhere")


def test_corrupt_policy_json_is_named(ddpg_eh):
    text = (ddpg_eh / "policy.json").read_text()
    (ddpg_eh / "policy.json").write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match=r"policy\.json: not valid JSON"):
        load_policy(ddpg_eh)


def test_corrupt_weights_are_named(ddpg_eh):
    good = (ddpg_eh / "actor.safetensors").read_bytes()
    (ddpg_eh / "actor.safetensors").write_bytes(b"\x00" * 64)
    with pytest.raises(ValueError, match=r"actor\.safetensors"):
        load_policy(ddpg_eh)
    (ddpg_eh / "actor.safetensors").write_bytes(good)
    (ddpg_eh / "policy.onnx").write_bytes(b"\x00" * 64)
    with pytest.raises(ValueError, match=r"policy\.onnx"):
        load_policy(ddpg_eh, backend="onnx")


def test_observation_size_mismatch_is_named(ddpg_eh):
    meta = json.loads((ddpg_eh / "policy.json").read_text())
    meta["error_history"] = 3  # 16 observations, the actor takes 22
    (ddpg_eh / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"policy\.json: observation-size mismatch"):
        load_policy(ddpg_eh)


def test_weights_or_onnx_of_another_policy_are_named(ddpg_eh):
    shutil.copy(_shipped("ddpg") / "actor.safetensors", ddpg_eh)  # 10 inputs, policy.json says 22
    with pytest.raises(ValueError, match=r"actor\.safetensors: its SHA-256 differs"):
        load_policy(ddpg_eh)
    meta = json.loads((ddpg_eh / "policy.json").read_text())
    del meta["files"], meta["settings_sha256"]  # a folder without hashes: refused unless opted in; shapes still checked
    (ddpg_eh / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"does not record the SHA-256.*ewip policy rehash"):
        load_policy(ddpg_eh)
    with pytest.raises(ValueError, match=r"actor\.safetensors: does not match"):
        load_policy(ddpg_eh, allow_unhashed=True)
    shutil.copy(_shipped("ddpg_eh") / "actor.safetensors", ddpg_eh)
    shutil.copy(_shipped("ddpg") / "policy.onnx", ddpg_eh)
    for backend in ("torch", "onnx"):   # the folder as a whole, whatever the backend
        with pytest.raises(ValueError, match=r"policy\.onnx: observation-size mismatch"):
            load_policy(ddpg_eh, backend=backend, allow_unhashed=True)


def test_an_onnx_graph_of_another_policy_with_the_same_inputs_is_refused(tmp_path):
    """The ONNX graph a robot would run must be the evaluated actor's: the hashes tie them together."""
    folder = tmp_path / "ppo_eh"
    shutil.copytree(_shipped("ppo_eh"), folder)
    shutil.copy(_shipped("ddpg_eh") / "policy.onnx", folder)  # also 22 observations in
    with pytest.raises(ValueError, match=r"policy\.onnx: its SHA-256 differs"):
        load_policy(folder, backend="onnx")
    with pytest.raises(ValueError, match=r"policy\.onnx: its SHA-256 differs"):
        load_policy(folder)  # the folder as a whole, whatever the backend


def test_links_out_of_the_folder_and_non_finite_weights_are_refused(tmp_path):
    import safetensors.torch
    import torch

    folder = tmp_path / "ddpg_eh"
    shutil.copytree(_shipped("ddpg_eh"), folder)
    outside = tmp_path / "elsewhere.onnx"
    shutil.move(folder / "policy.onnx", outside)
    (folder / "policy.onnx").symlink_to(outside)
    with pytest.raises(ValueError, match="link leading out of the policy folder"):
        load_policy(folder)
    (folder / "policy.onnx").unlink()
    shutil.move(outside, folder / "policy.onnx")
    tensors = safetensors.torch.load_file(str(folder / "actor.safetensors"))
    tensors["0.weight"][0, 0] = float("nan")
    safetensors.torch.save_file(tensors, str(folder / "actor.safetensors"))
    meta = json.loads((folder / "policy.json").read_text())
    del meta["files"], meta["settings_sha256"]
    (folder / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="non-finite weights"):
        load_policy(folder, allow_unhashed=True)
    assert torch.isnan(tensors["0.weight"][0, 0])


def test_an_old_policy_json_is_not_taken_for_the_new_format(ddpg_eh):
    meta = json.loads((ddpg_eh / "policy.json").read_text())
    del meta["actor"]
    (ddpg_eh / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"policy\.json: not a data-only policy"):
        load_policy(ddpg_eh)


def test_loading_imports_no_sb3():
    """The data-only path needs neither Stable-Baselines3 nor the training package."""
    import subprocess
    import sys

    code = ("import sys; from ewip_bullet.controllers import load_policy; "
            f"c = load_policy({str(_shipped('ppo_eh'))!r}); o = load_policy({str(_shipped('ppo_eh'))!r}, backend='onnx'); "
            "bad = [m for m in sys.modules if m.startswith(('stable_baselines3', 'ewip_bullet.training', 'cloudpickle'))]; "
            "print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
