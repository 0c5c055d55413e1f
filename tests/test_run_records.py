"""A run's record tells the truth: settings are checked for types and values before a run folder exists,
and a run that raises is recorded as failed (a study then resumes it instead of skipping it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from ewip_bullet.study import DONE_STATUSES
from ewip_bullet.training.config import ConfigError, parse_config
from ewip_bullet.training.trainer import train


def _ppo(**over) -> dict:
    body = {"env_id": "EWIP-v0", "env_kwargs": {"control_dt": 0.05}, "n_timesteps": 64, "n_steps": 32,
            "batch_size": 32, "n_epochs": 1, "eval_freq": 10_000, "checkpoint_freq": 10_000,
            "policy_kwargs": {"net_arch": [8]}}
    body.update(over)
    return {"ppo": body}


@pytest.mark.parametrize("over, key", [({"gamma": "high"}, "gamma"), ({"gamma": 1.5}, "gamma"),
                                       ({"learning_rate": -1e-3}, "learning_rate"), ({"n_steps": 2.5}, "n_steps"),
                                       ({"use_sde": "yes"}, "use_sde"), ({"env_id": "CartPole-v1"}, "E-WIP"),
                                       ({"policy_kwargs": {"net_arch": [64, -1]}}, "net_arch"),
                                       ({"clip_range": 0}, "clip_range")])
def test_sb3_settings_are_checked_for_types_and_values(over, key):
    with pytest.raises(ConfigError, match=key):
        parse_config(_ppo(**over))


def test_a_run_that_raises_is_recorded_failed(tmp_path, monkeypatch):
    from ewip_bullet.training import callbacks

    def boom(self):
        raise RuntimeError("the learner blew up")

    monkeypatch.setattr(callbacks.EpisodeLogger, "_on_step", boom)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(_ppo()))
    with pytest.raises(RuntimeError, match="blew up"):
        train(cfg, seed=0, out=tmp_path / "run", progress_bar=False, verbose=0)
    meta = json.loads((tmp_path / "run" / "run.json").read_text())
    assert meta["status"] == "failed" and meta["status"] not in DONE_STATUSES
    assert "the learner blew up" in meta["error"]


def test_settings_sb3_refuses_leave_no_run_folder(tmp_path):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(_ppo(batch_size=1)))  # SB3: "batch_size must be greater than 1"
    with pytest.raises(ConfigError, match="Stable-Baselines3 refused"):
        train(cfg, seed=0, out=tmp_path / "run", progress_bar=False, verbose=0)
    assert not Path(tmp_path / "run").exists()


def test_a_run_outside_the_checkout_records_the_codes_commit(tmp_path):
    """A study's runs may live outside the repository: the commit recorded is the one of the code."""
    from ewip_bullet.training import trainer

    package = Path(trainer.__file__).resolve().parent
    assert trainer.code_commit(tmp_path / "cfg.yaml") == trainer.git_commit(package)
    if (package.parent / ".git").exists():
        assert trainer.code_commit(tmp_path / "cfg.yaml") != "unknown"


# --------------------------------------------------------------------------- inputs as data, no overwrites

def _md5(path: Path) -> str:
    import hashlib

    return hashlib.md5(Path(path).read_bytes()).hexdigest()


def test_yaml_with_a_key_given_twice_is_refused(tmp_path):
    from ewip_bullet.training.config import load_config

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("ppo:\n  env_id: EWIP-v0\n  n_timesteps: 64\n  gamma: 0.9\n  gamma: 0.99\n")
    with pytest.raises(ConfigError, match="'gamma' appears twice"):
        load_config(cfg)


@pytest.mark.parametrize("column, value, match", [("success", "5", "success must be 0 or 1"),
                                                  ("rms_x_error", "-0.2", "rms_x_error must be finite"),
                                                  ("energy", "nan", "energy must be finite")])
def test_episode_tables_are_checked_as_data(tmp_path, column, value, match):
    from ewip_bullet.cli.stats import main

    src = Path(__file__).resolve().parents[1] / "docs" / "data" / "paper_baselines_episodes.csv"
    lines = src.read_text().splitlines()
    header = lines[0].split(",")
    row = lines[1].split(",")
    row[header.index(column)] = value
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], ",".join(row)] + lines[2:]) + "\n")
    out = tmp_path / "stats.csv"
    assert main([str(bad), "--out", str(out), "--figure", str(tmp_path / "f.png"), "--reps", "100"]) == 2
    assert not out.exists()
    dup = tmp_path / "dup.csv"
    dup.write_text("\n".join(lines + [lines[1]]) + "\n")
    assert main([str(dup), "--out", str(out), "--figure", str(tmp_path / "f.png"), "--reps", "100"]) == 2
    header_only = tmp_path / "empty.csv"
    header_only.write_text(lines[0] + "\n")
    assert main([str(header_only), "--out", str(out), "--figure", str(tmp_path / "f.png"), "--reps", "100"]) == 2


def test_stats_and_export_refuse_to_overwrite_without_force(tmp_path, capsys):
    from ewip_bullet.cli.stats import main as stats
    from ewip_bullet.cli.train import export_main as export

    root = Path(__file__).resolve().parents[1]
    out, fig = tmp_path / "stats.csv", tmp_path / "f.png"
    out.write_text("precious\n")
    before = _md5(out)
    table = str(root / "docs" / "data" / "paper_baselines_episodes.csv")
    assert stats([table, "--out", str(out), "--figure", str(fig), "--reps", "100"]) == 2
    assert _md5(out) == before and "--force" in capsys.readouterr().err
    assert stats([table, "--out", str(out), "--figure", str(fig), "--reps", "100", "--force"]) == 0
    assert _md5(out) != before

    dest = tmp_path / "ppo_eh"
    import shutil

    shutil.copytree(root / "policies" / "ppo_eh", dest)
    sums = {p.name: _md5(p) for p in dest.iterdir()}
    assert export([str(root / "policies" / "ddpg_eh"), str(dest)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert {p.name: _md5(p) for p in dest.iterdir()} == sums


# --------------------------------------------------------------------------- impossible states, blow-ups

def test_reset_refuses_states_the_robot_cannot_be_in():
    import numpy as np

    from ewip_bullet.envs import EWIPEnv
    from ewip_bullet.task import rest_state

    env = EWIPEnv()
    try:
        s = rest_state()
        s[1] -= 5.0  # the wheel 5 m under the ground
        with pytest.raises(ValueError, match="below the ground"):
            env.reset(options={"state": s})
        s = rest_state()
        s[5] = 400.0
        with pytest.raises(ValueError, match="speeds beyond"):
            env.reset(options={"state": s})
        s = rest_state()
        s[1] += 0.05  # airborne is a state the robot can be in (a jump)
        env.reset(options={"state": s})
        assert np.isfinite(env.step(np.zeros(2, np.float32))[0]).all()
    finally:
        env.close()


@pytest.mark.parametrize("backend", ["pybullet", "analytic"])
def test_a_blow_up_ends_the_episode_with_physics_error(backend):
    import numpy as np

    from ewip_bullet.envs import EWIPEnv

    env = EWIPEnv(backend=backend, control_dt=0.01)
    try:
        env.reset(seed=0)
        env.unwrapped.sim.apply_impulse_to_bob(5000.0)  # far beyond anything the motors could do
        _, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        assert terminated and not truncated and info["physics_error"] and reward == -100.0
    finally:
        env.close()


def test_the_vector_env_flags_a_blow_up_per_robot():
    import numpy as np

    from ewip_bullet.envs.vector import EWIPVectorEnv

    env = EWIPVectorEnv(3, control_dt=0.01, autoreset_mode="same_step")
    env.reset(seed=0)
    env.sim.apply_impulse_to_bob(np.array([0.0, 5000.0, 0.0]))
    _, _, terminated, _, info = env.step(np.zeros((3, 2)))
    assert info["physics_error"].tolist() == [False, True, False] and terminated.tolist() == [False, True, False]


# --------------------------------------------------------------------------- resume

def _trained_run(tmp_path, **over):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(_ppo(n_timesteps=128, checkpoint_freq=32, **over)))
    out = tmp_path / "run"
    train(cfg, seed=0, out=out, progress_bar=False, verbose=0)
    return cfg, out


def test_resume_with_another_config_is_refused_before_anything_changes(tmp_path):
    cfg, out = _trained_run(tmp_path)
    before = {p.name: _md5(p) for p in out.iterdir() if p.is_file() and p.name != ".lock"}   # the lock names its holder
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(_ppo(n_timesteps=128, checkpoint_freq=32, gamma=0.9)))
    with pytest.raises(ConfigError, match="another config"):
        train(other, seed=0, out=out, resume=True, total_timesteps=256, progress_bar=False, verbose=0)
    assert {p.name: _md5(p) for p in out.iterdir() if p.is_file() and p.name != ".lock"} == before


def test_resume_falls_back_past_a_truncated_checkpoint(tmp_path, capsys):
    from ewip_bullet.training.checkpoint import latest_checkpoint

    cfg, out = _trained_run(tmp_path)
    steps = sorted(p.name for p in (out / "checkpoints").glob("step_*"))
    assert len(steps) == 2
    newest = out / "checkpoints" / steps[-1] / "model.zip"
    newest.write_bytes(newest.read_bytes()[: len(newest.read_bytes()) // 2])  # cut short
    assert latest_checkpoint(out).name == steps[0]
    assert "falling back" in capsys.readouterr().out
    summary = train(cfg, seed=0, out=out, resume=True, total_timesteps=192, progress_bar=False, verbose=0,
                    trust_pickle=True)   # an SB3 checkpoint's model.zip
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "finished" and summary["env_steps"] >= 192
    assert meta["segments"][-1]["from_steps"] == int(steps[0][len("step_"):])


def test_cli_errors_are_one_line_before_any_work():
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "-m", "ewip_bullet.cli", "eval", "--out", "/proc/forbidden/results"],
                         capture_output=True, text=True, cwd=root, timeout=300)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "cannot write the results folder /proc/forbidden/results" in res.stderr
    assert "rollout" not in res.stdout  # refused before the first rollout


def test_claims_refuse_to_overwrite_without_force(tmp_path, capsys):
    from ewip_bullet.cli import claims

    out = tmp_path / "claims.md"
    out.write_text("precious\n")
    before = _md5(out)
    root = Path(__file__).resolve().parents[1]
    args = ["--episodes", str(root / "docs/data/shipped_episodes.csv"), "--similarity",
            str(root / "docs/data/torque_map_similarity.csv"), "--first-success", str(root / "docs/data/first_success.csv"),
            "--out", str(out), "--reps", "100"]
    assert claims.main(args) == 2 and "--force" in capsys.readouterr().err and _md5(out) == before
    assert claims.main(args + ["--force"]) == 0 and _md5(out) != before


def test_the_remaining_probes(tmp_path):
    """What the first probe sweep still let through: env_kwargs the env refuses leave no run folder; a PPO
    batch larger than its rollout; success with a fall; observation_dim against the actor; an airborne start
    on the analytic backend (whose wheel rolls on the ground)."""
    import json as _json
    import shutil

    import numpy as np

    from ewip_bullet.controllers import load_policy
    from ewip_bullet.envs import EWIPEnv
    from ewip_bullet.statistics import read_episodes
    from ewip_bullet.task import rest_state

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(_ppo(env_kwargs={"control_dt": -0.05})))
    with pytest.raises(ConfigError, match="control_dt"):
        train(cfg, seed=0, out=tmp_path / "run", progress_bar=False, verbose=0)
    assert not (tmp_path / "run").exists()
    with pytest.raises(ConfigError, match="larger than a rollout"):
        parse_config(_ppo(batch_size=64))  # n_steps 32 x 1 env

    root = Path(__file__).resolve().parents[1]
    lines = (root / "docs/data/paper_baselines_episodes.csv").read_text().splitlines()
    header, row = lines[0].split(","), lines[1].split(",")
    row[header.index("success")], row[header.index("fell")] = "1", "1"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], ",".join(row)]) + "\n")
    with pytest.raises(ValueError, match="fell is no success"):
        read_episodes([bad])

    folder = tmp_path / "p"
    shutil.copytree(root / "policies" / "ppo_eh", folder)
    meta = _json.loads((folder / "policy.json").read_text())
    meta["observation_dim"] = 10
    (folder / "policy.json").write_text(_json.dumps(meta))
    with pytest.raises(ValueError, match="observation_dim"):
        load_policy(folder)

    env = EWIPEnv(backend="analytic")
    s = rest_state()
    s[1] += 2.0
    with pytest.raises(ValueError, match="rolls on the ground"):
        env.reset(options={"state": s})
    env.close()
    assert np.isfinite(s).all()


def test_diverged_one_robot_is_the_batch_definition():
    import numpy as np

    from ewip_bullet import task

    rng = np.random.default_rng(0)
    states = rng.standard_normal((400, 10)) * rng.choice([1.0, 30.0, 300.0], size=(400, 10))
    states[::37, 3] = np.nan
    states[::41, 7] = np.inf
    batch = task.diverged(states)
    assert batch.any() and not batch.all()
    assert [bool(task.diverged(s)) for s in states] == batch.tolist()


# --------------------------------------------------------------------------- the second sweep's holes

_TINY_EVAL = ("trajectory: {hold: 0.1, move: 0.2, distance: 0.1}\ncontrollers:\n  - {name: LQR, kind: lqr}\n"
              "video: {enabled: false}\nheatmaps: {enabled: false}\n")


def test_eval_force_replaces_only_its_own_results(tmp_path, monkeypatch, capsys):
    from ewip_bullet.cli.eval import main as eval_main

    config = tmp_path / "tiny.yaml"
    config.write_text(_TINY_EVAL)
    notes = tmp_path / "notes"                      # a folder of anything else
    notes.mkdir()
    (notes / "thesis.tex").write_text("years of work")
    assert eval_main(["--config", str(config), "--out", str(notes), "--force"]) == 2
    assert "not ewip eval results" in capsys.readouterr().err and (notes / "thesis.tex").exists()
    link = tmp_path / "link"
    link.symlink_to(notes)
    assert eval_main(["--config", str(config), "--out", str(link), "--force"]) == 2
    assert "is a link" in capsys.readouterr().err and link.is_symlink()
    monkeypatch.chdir(notes)
    assert eval_main(["--config", str(config), "--out", "."]) == 2
    assert "current folder" in capsys.readouterr().err and (notes / "thesis.tex").exists()
    assert eval_main(["--config", str(config), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / ".ewip_eval").exists()              # marked as ewip eval's own
    assert eval_main(["--config", str(config), "--out", str(tmp_path / "r"), "--force"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    for bad in (["--duration", "inf"], ["--duration", "1e9"]):
        with pytest.raises(SystemExit):
            eval_main(["--config", str(config), "--out", str(tmp_path / "d")] + bad)
    assert not (tmp_path / "d").exists()


def test_controller_names_that_make_one_file_name_are_refused(tmp_path):
    from ewip_bullet import evaluation as ev

    config = tmp_path / "c.yaml"
    config.write_text("controllers:\n  - {name: MPC (preview), kind: mpc}\n  - {name: MPC preview, kind: mpc}\n")
    with pytest.raises(ValueError, match="same file name"):
        ev.load_eval_config(config)


def test_stats_never_writes_over_its_input_or_half_its_outputs(tmp_path, capsys):
    from ewip_bullet.cli.stats import main as stats

    table = tmp_path / "t.csv"
    table.write_text((Path(__file__).resolve().parents[1] / "docs" / "data" / "paper_baselines_episodes.csv").read_text())
    before = _md5(table)
    assert stats([str(table), "--out", str(table), "--figure", str(tmp_path / "f.png"), "--force"]) == 2
    assert "both read and written" in capsys.readouterr().err and _md5(table) == before
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = tmp_path / "o.csv"
    assert stats([str(table), "--out", str(out), "--figure", str(blocker / "f.png")]) == 2
    assert "cannot write" in capsys.readouterr().err and not out.exists()


def test_claims_and_study_refuse_meaningless_arguments(tmp_path, capsys):
    from ewip_bullet.cli.claims import main as claims
    from ewip_bullet.study import StudyError, load_study, select_runs

    with pytest.raises(SystemExit):
        claims(["--reps", "0"])
    assert "--reps must be >= 100" in capsys.readouterr().err
    study = load_study(Path(__file__).resolve().parents[1] / "train" / "studies" / "smoke.yaml", tmp_path)
    with pytest.raises(StudyError, match="empty"):
        select_runs(study, ["ppo:2-0"])


def test_yaml_merge_keys_read_and_duplicates_still_refused():
    from ewip_bullet._validate import load_yaml

    assert load_yaml("base: &b {gamma: 0.9, n: 1}\nppo: {<<: *b, n: 2}\n", "x")["ppo"] == {"gamma": 0.9, "n": 2}
    with pytest.raises(ValueError, match="appears twice"):
        load_yaml("ppo: {<<: {n: 1}, gamma: 0.9, gamma: 0.8}\n", "x")


@pytest.mark.parametrize("edit", ["normalization", "activation", "normalize"])
def test_a_policy_json_edited_since_it_was_saved_is_refused(tmp_path, edit):
    """The settings of policy.json (normalisation, actor, observation) are covered by a hash too: editing them
    would make the torch backend act otherwise than the ONNX graph."""
    import json
    import shutil

    from ewip_bullet.controllers import load_policy

    dest = tmp_path / "p"
    shutil.copytree(Path(__file__).resolve().parents[1] / "policies" / "ppo_eh", dest)
    meta = json.loads((dest / "policy.json").read_text())
    if edit == "normalization":
        meta["normalization"]["obs_mean"][2] += 100.0
    elif edit == "activation":
        meta["actor"]["activation"] = "relu" if meta["actor"]["activation"] != "relu" else "tanh"
    else:
        meta["normalize"] = False
    (dest / "policy.json").write_text(json.dumps(meta))
    for backend in ("torch", "onnx"):
        with pytest.raises(ValueError, match="settings_sha256"):
            load_policy(dest, backend=backend)


def test_an_analytic_start_under_the_ground_is_named_as_such():
    from ewip_bullet import EWIPEnv
    from ewip_bullet.task import rest_state

    env = EWIPEnv(backend="analytic")
    state = rest_state()
    state[1] -= 5.0
    with pytest.raises(ValueError, match="below the ground"):
        env.reset(options={"state": state})
    env.close()
