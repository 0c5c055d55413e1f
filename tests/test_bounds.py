"""Names and sizes are bounded before any work starts (issue 31, sections 6 and 8): each probe plants the name,
the size or the address, and checks the exit code and that the message names the key and the limit."""

import json
import shutil
import socket
import time
from pathlib import Path

import pytest
import yaml

from ewip_bullet.cli import main as ewip
from ewip_bullet.schema import load_yaml_file
from ewip_bullet.limits import MAX_BANK, MAX_BOOTSTRAP_REPS, MAX_LAYER_UNITS, MAX_ROBOTS, MAX_VIDEO_SIDE

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "train" / "configs"

#: A "billion laughs": nine aliases of nine aliases ..., 10^9 strings once expanded, in ten lines.
LAUGHS = "\n".join(['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]'] + [
    f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]) + "\n"


def _config(tmp_path: Path, base: str, **settings) -> Path:
    data = load_yaml_file(CONFIGS / base, extends=True)   # the base resolved
    (algo, body), = data.items()
    body.update(settings)
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _study(tmp_path: Path, variant: str) -> Path:
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump({"seeds": 1, "variants": {variant: {"config": str(CONFIGS / "ppo.yaml")}}}))
    return path


# --------------------------------------------------------------------------- names

@pytest.mark.parametrize("name", ["..", ".", ".hidden", "x" * 300])
def test_a_variant_name_that_is_no_safe_folder_name_fails_at_dry_run(tmp_path, capsys, name):
    out = tmp_path / "studies" / "out"
    assert ewip(["study", str(_study(tmp_path, name)), "--out", str(out), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "variant name" in err and "1-64 letters, digits" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["study.yaml"]


def test_a_variant_name_of_letters_digits_dots_and_dashes_plans(tmp_path, capsys):
    assert ewip(["study", str(_study(tmp_path, "ppo_v1.2-b")), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    assert "ppo_v1.2-b/seed_0" in capsys.readouterr().out


# --------------------------------------------------------------------------- sizes

def test_n_envs_is_bounded_in_a_training_config(tmp_path, capsys):
    out = tmp_path / "run"
    t0 = time.monotonic()
    assert ewip(["train", str(_config(tmp_path, "ppo_eh_fast.yaml", n_envs=1e8)), "--seed", "0", "--out", str(out)]) == 2
    assert time.monotonic() - t0 < 30
    assert f"n_envs must be an integer in [1, {MAX_ROBOTS}], got 100000000.0" in capsys.readouterr().err
    assert not out.exists()


def test_bank_size_and_robots_of_the_jax_env_are_bounded():
    from ewip_bullet.envs.jax_env import JaxEWIPEnv

    t0 = time.monotonic()
    with pytest.raises(ValueError, match=rf"bank_size must be an integer in \[1, {MAX_BANK}\], got 1000000000.0"):
        JaxEWIPEnv(4, bank_size=1e9, disturbances=[{"robot_randomization": {"bob_mass": [0.8, 1.2]}}])
    with pytest.raises(ValueError, match=rf"num_envs must be an integer in \[1, {MAX_ROBOTS}\], got 100000000"):
        JaxEWIPEnv(100_000_000)
    assert time.monotonic() - t0 < 10


def test_bank_size_in_a_training_config_fails_before_training(tmp_path, capsys):
    config = _config(tmp_path, "ppo_eh_fast.yaml", n_timesteps=1000,
                     env_kwargs={"control_dt": 0.01, "bank_size": 1e9},
                     wrappers=[{"robot_randomization": {"bob_mass": [0.8, 1.2]}}])
    t0 = time.monotonic()
    assert ewip(["train", str(config), "--seed", "0", "--out", str(tmp_path / "run")]) != 0
    assert time.monotonic() - t0 < 60
    assert f"bank_size must be an integer in [1, {MAX_BANK}]" in capsys.readouterr().err


@pytest.mark.parametrize("reps", [str(MAX_BOOTSTRAP_REPS + 1), "1000000000"])
@pytest.mark.parametrize("command", ["stats", "claims"])
def test_bootstrap_replications_are_bounded(tmp_path, capsys, command, reps):
    episodes = str(ROOT / "docs/data/shipped_episodes.csv")
    args = ([episodes, "--out", str(tmp_path / "s.csv"), "--figure", str(tmp_path / "s.png")] if command == "stats"
            else ["--episodes", episodes, "--out", str(tmp_path / "c.md")])
    with pytest.raises(SystemExit) as stop:
        ewip([command, *args, "--reps", reps])
    assert stop.value.code == 2
    assert str(MAX_BOOTSTRAP_REPS) in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_huge_video_is_refused_before_the_rollouts(tmp_path, capsys):
    config = tmp_path / "eval.yaml"
    config.write_text("trajectory: {hold: 0.2, move: 0.5, distance: 0.2}\ncontrollers:\n  - {name: LQR, kind: lqr}\n"
                      "video: {width: 100000, height: 100000}\n")
    out = tmp_path / "eval"
    t0 = time.monotonic()
    assert ewip(["eval", "--config", str(config), "--out", str(out)]) == 2
    assert time.monotonic() - t0 < 30
    assert f"video.width 100000 is over the limit of {MAX_VIDEO_SIDE} pixels" in capsys.readouterr().err
    assert not out.exists()


def test_a_huge_layer_in_a_training_config_is_refused(tmp_path):
    from ewip_bullet.training.config import ConfigError, load_config

    for base in ("ppo_eh.yaml", "ppo_eh_fast.yaml"):   # the SB3 learner and the jitted one
        config = _config(tmp_path, base, policy_kwargs={"net_arch": [64, 2_000_000_000]})
        with pytest.raises(ConfigError, match=rf"net_arch: a layer of 2000000000 units is over the limit of "
                                              rf"{MAX_LAYER_UNITS}"):
            load_config(config)


def test_a_huge_layer_in_a_policy_folder_is_refused_before_any_allocation(tmp_path):
    from ewip_bullet.controllers.policy import load_policy

    folder = tmp_path / "policy"
    shutil.copytree(ROOT / "policies/ppo_eh", folder)
    meta = json.loads((folder / "policy.json").read_text())
    meta["actor"]["layers"] = [22, 2_000_000_000, 2]    # 176 GB of float32 weights, were it built
    (folder / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=rf"a layer of 2000000000 units is over the limit of {MAX_LAYER_UNITS}"):
        load_policy(folder)


# --------------------------------------------------------------------------- YAML

@pytest.mark.parametrize("command", ["train", "study", "eval"])
def test_a_billion_laughs_yaml_is_refused_at_once(tmp_path, capsys, command):
    path = tmp_path / "laughs.yaml"
    path.write_text(LAUGHS)
    args = {"train": ["train", str(path), "--seed", "0", "--out", str(tmp_path / "run")],
            "study": ["study", str(path), "--out", str(tmp_path / "out"), "--dry-run"],
            "eval": ["eval", "--config", str(path), "--out", str(tmp_path / "eval")]}[command]
    t0 = time.monotonic()
    assert ewip(args) == 2
    assert time.monotonic() - t0 < 10
    err = capsys.readouterr().err
    assert str(path) in err and "over 100000 nodes with its aliases expanded" in err


def test_a_yaml_over_its_size_limit_and_a_recursive_alias_are_refused():
    from ewip_bullet.schema import MAX_YAML_BYTES, load_yaml

    with pytest.raises(ValueError, match=rf"big.yaml: {MAX_YAML_BYTES + 9} characters of YAML, over the limit"):
        load_yaml("a: " + "x" * (MAX_YAML_BYTES + 6), "big.yaml")
    with pytest.raises(ValueError, match="loop.yaml: an alias refers to a node that contains it"):
        load_yaml("a: &a [1, *a]\n", "loop.yaml")
    assert load_yaml("base: &b {lr: 1}\nppo: {<<: *b, gamma: 0.9}\nalso: *b\n", "ok.yaml") == {
        "base": {"lr": 1}, "ppo": {"lr": 1, "gamma": 0.9}, "also": {"lr": 1}}   # ordinary aliases still read


# --------------------------------------------------------------------------- the Ray address

def test_a_dead_address_fails_within_30_s_naming_it_and_leaves_no_folder(tmp_path, capsys, monkeypatch):
    import tempfile

    with socket.socket() as s:      # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    out = tmp_path / "out"
    t0 = time.monotonic()
    assert ewip(["study", str(ROOT / "train/studies/smoke.yaml"), "--out", str(out),
                 "--address", f"127.0.0.1:{port}"]) == 2
    assert time.monotonic() - t0 < 30
    assert f"--address 127.0.0.1:{port}: no Ray cluster answers there" in capsys.readouterr().err
    assert not out.exists() and list(temp.iterdir()) == []
    assert ewip(["study", str(ROOT / "train/studies/smoke.yaml"), "--out", str(out), "--address", "nohost"]) == 2
    assert "--address 'nohost': give 'auto' or host:port" in capsys.readouterr().err
