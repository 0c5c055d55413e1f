"""A run's record tells the truth: settings are checked for types and values before a run folder exists,
and a run that raises is recorded as failed (a study then resumes it instead of skipping it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from ewip_bullet.experiments.study import DONE_STATUSES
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
    from ewip_bullet.training import runfolder

    package = Path(runfolder.__file__).resolve().parent
    assert runfolder.code_commit(tmp_path / "cfg.yaml") == runfolder.git_commit(package)
    if (package.parent / ".git").exists():
        assert runfolder.code_commit(tmp_path / "cfg.yaml") != "unknown"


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


def _stats_args(table: Path, tmp_path: Path) -> list[str]:
    return [str(table), "--out", str(tmp_path / "stats.csv"), "--figure", str(tmp_path / "f.png"), "--reps", "100"]


def _episode_lines() -> list[str]:
    return (Path(__file__).resolve().parents[1] / "docs" / "data" / "paper_baselines_episodes.csv").read_text().splitlines()


@pytest.mark.parametrize("column, value", [("success", "5"), ("rms_x_error", "-0.2"), ("energy", "nan")])
def test_an_episode_table_with_a_value_out_of_range_is_refused(tmp_path, column, value):
    from ewip_bullet.cli.stats import main

    lines = _episode_lines()
    header, row = lines[0].split(","), lines[1].split(",")
    row[header.index(column)] = value
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], ",".join(row)] + lines[2:]) + "\n")
    assert main(_stats_args(bad, tmp_path)) == 2
    assert not (tmp_path / "stats.csv").exists()


def test_an_episode_table_with_a_row_given_twice_is_refused(tmp_path):
    from ewip_bullet.cli.stats import main

    lines = _episode_lines()
    dup = tmp_path / "dup.csv"
    dup.write_text("\n".join(lines + [lines[1]]) + "\n")
    assert main(_stats_args(dup, tmp_path)) == 2
    assert not (tmp_path / "stats.csv").exists()


def test_an_episode_table_without_rows_is_refused(tmp_path):
    from ewip_bullet.cli.stats import main

    header_only = tmp_path / "empty.csv"
    header_only.write_text(_episode_lines()[0] + "\n")
    assert main(_stats_args(header_only, tmp_path)) == 2
    assert not (tmp_path / "stats.csv").exists()


def test_stats_refuses_to_overwrite_without_force(tmp_path, capsys):
    from ewip_bullet.cli.stats import main as stats

    root = Path(__file__).resolve().parents[1]
    out, fig = tmp_path / "stats.csv", tmp_path / "f.png"
    out.write_text("precious\n")
    before = _md5(out)
    table = str(root / "docs" / "data" / "paper_baselines_episodes.csv")
    assert stats([table, "--out", str(out), "--figure", str(fig), "--reps", "100"]) == 2
    assert _md5(out) == before and "--force" in capsys.readouterr().err
    assert stats([table, "--out", str(out), "--figure", str(fig), "--reps", "100", "--force"]) == 0
    assert _md5(out) != before


def test_export_refuses_to_overwrite_a_policy_folder_without_force(tmp_path, capsys):
    import shutil

    from ewip_bullet.cli.train import export_main as export

    root = Path(__file__).resolve().parents[1]
    dest = tmp_path / "ppo_eh"
    shutil.copytree(root / "policies" / "ppo_eh", dest)
    sums = {p.name: _md5(p) for p in dest.iterdir()}
    assert export([str(root / "policies" / "ddpg_eh"), str(dest)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert {p.name: _md5(p) for p in dest.iterdir()} == sums


# --------------------------------------------------------------------------- impossible states, blow-ups

@pytest.mark.parametrize("index, change, match", [(1, -5.0, "below the ground"), (5, 400.0, "speeds beyond")])
def test_reset_refuses_states_the_robot_cannot_be_in(index, change, match):
    from ewip_bullet.envs import EWIPEnv
    from ewip_bullet.task import rest_state

    env = EWIPEnv()
    try:
        s = rest_state()
        s[index] += change  # the wheel 5 m under the ground; a speed no motor gives
        with pytest.raises(ValueError, match=match):
            env.reset(options={"state": s})
    finally:
        env.close()


def test_reset_accepts_an_airborne_start():
    """Airborne is a state the robot can be in (a jump)."""
    import numpy as np

    from ewip_bullet.envs import EWIPEnv
    from ewip_bullet.task import rest_state

    env = EWIPEnv()
    try:
        s = rest_state()
        s[1] += 0.05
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


def test_env_kwargs_the_env_refuses_leave_no_run_folder(tmp_path):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(_ppo(env_kwargs={"control_dt": -0.05})))
    with pytest.raises(ConfigError, match="control_dt"):
        train(cfg, seed=0, out=tmp_path / "run", progress_bar=False, verbose=0)
    assert not (tmp_path / "run").exists()


def test_a_ppo_batch_larger_than_its_rollout_is_refused():
    with pytest.raises(ConfigError, match="larger than a rollout"):
        parse_config(_ppo(batch_size=64))  # n_steps 32 x 1 env


def test_an_episode_that_fell_is_no_success(tmp_path):
    from ewip_bullet.statistics import read_episodes

    lines = _episode_lines()
    header, row = lines[0].split(","), lines[1].split(",")
    row[header.index("success")], row[header.index("fell")] = "1", "1"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], ",".join(row)]) + "\n")
    with pytest.raises(ValueError, match="fell is no success"):
        read_episodes([bad])


def test_a_policy_whose_observation_dim_differs_from_its_actor_is_refused(tmp_path):
    import shutil

    from ewip_bullet.controllers import load_policy

    folder = tmp_path / "p"
    shutil.copytree(Path(__file__).resolve().parents[1] / "policies" / "ppo_eh", folder)
    meta = json.loads((folder / "policy.json").read_text())
    meta["observation_dim"] = 10
    (folder / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="observation_dim"):
        load_policy(folder)


def test_an_airborne_start_on_the_analytic_backend_is_refused():
    """The analytic backend's wheel rolls on the ground."""
    from ewip_bullet.envs import EWIPEnv
    from ewip_bullet.task import rest_state

    env = EWIPEnv(backend="analytic")
    s = rest_state()
    s[1] += 2.0
    with pytest.raises(ValueError, match="rolls on the ground"):
        env.reset(options={"state": s})
    env.close()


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


def _tiny_eval(tmp_path: Path) -> Path:
    config = tmp_path / "tiny.yaml"
    config.write_text(_TINY_EVAL)
    return config


def _notes(tmp_path: Path) -> Path:
    notes = tmp_path / "notes"                      # a folder of anything else
    notes.mkdir()
    (notes / "thesis.tex").write_text("years of work")
    return notes


def test_eval_force_refuses_a_folder_that_is_not_its_results(tmp_path, capsys):
    from ewip_bullet.cli.eval import main as eval_main

    config, notes = _tiny_eval(tmp_path), _notes(tmp_path)
    assert eval_main(["--config", str(config), "--out", str(notes), "--force"]) == 2
    assert "not ewip eval results" in capsys.readouterr().err and (notes / "thesis.tex").exists()


def test_eval_force_refuses_a_link(tmp_path, capsys):
    from ewip_bullet.cli.eval import main as eval_main

    config, notes = _tiny_eval(tmp_path), _notes(tmp_path)
    link = tmp_path / "link"
    link.symlink_to(notes)
    assert eval_main(["--config", str(config), "--out", str(link), "--force"]) == 2
    assert "is a link" in capsys.readouterr().err and link.is_symlink()


def test_eval_refuses_the_current_folder(tmp_path, monkeypatch, capsys):
    from ewip_bullet.cli.eval import main as eval_main

    config, notes = _tiny_eval(tmp_path), _notes(tmp_path)
    monkeypatch.chdir(notes)
    assert eval_main(["--config", str(config), "--out", "."]) == 2
    assert "current folder" in capsys.readouterr().err and (notes / "thesis.tex").exists()


def test_eval_force_replaces_its_own_results(tmp_path):
    from ewip_bullet.cli.eval import main as eval_main

    config = _tiny_eval(tmp_path)
    assert eval_main(["--config", str(config), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / ".ewip_eval").exists()              # marked as ewip eval's own
    assert eval_main(["--config", str(config), "--out", str(tmp_path / "r"), "--force"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


@pytest.mark.parametrize("duration", ["inf", "1e9"])
def test_eval_refuses_a_meaningless_duration_before_any_work(tmp_path, duration):
    from ewip_bullet.cli.eval import main as eval_main

    with pytest.raises(SystemExit):
        eval_main(["--config", str(_tiny_eval(tmp_path)), "--out", str(tmp_path / "d"), "--duration", duration])
    assert not (tmp_path / "d").exists()


def test_controller_names_that_make_one_file_name_are_refused(tmp_path):
    from ewip_bullet import evaluation as ev

    config = tmp_path / "c.yaml"
    config.write_text("controllers:\n  - {name: MPC (preview), kind: mpc}\n  - {name: MPC preview, kind: mpc}\n")
    with pytest.raises(ValueError, match="same file name"):
        ev.load_eval_config(config)


def _episode_table(tmp_path: Path) -> Path:
    table = tmp_path / "t.csv"
    table.write_text("\n".join(_episode_lines()) + "\n")
    return table


def test_stats_never_writes_over_its_input(tmp_path, capsys):
    from ewip_bullet.cli.stats import main as stats

    table = _episode_table(tmp_path)
    before = _md5(table)
    assert stats([str(table), "--out", str(table), "--figure", str(tmp_path / "f.png"), "--force"]) == 2
    assert "both read and written" in capsys.readouterr().err and _md5(table) == before


def test_stats_writes_no_table_when_its_figure_cannot_be_written(tmp_path, capsys):
    from ewip_bullet.cli.stats import main as stats

    table = _episode_table(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = tmp_path / "o.csv"
    assert stats([str(table), "--out", str(out), "--figure", str(blocker / "f.png")]) == 2
    assert "cannot write" in capsys.readouterr().err and not out.exists()


def test_claims_refuse_too_few_bootstrap_repetitions(capsys):
    from ewip_bullet.cli.claims import main as claims

    with pytest.raises(SystemExit):
        claims(["--reps", "0"])
    assert "--reps must be >= 100" in capsys.readouterr().err


def test_a_study_selection_that_selects_nothing_is_refused(tmp_path):
    from ewip_bullet.experiments.study import StudyError, load_study, select_runs

    study = load_study(Path(__file__).resolve().parents[1] / "train" / "studies" / "smoke.yaml", tmp_path)
    with pytest.raises(StudyError, match="empty"):
        select_runs(study, ["ppo:2-0"])


def test_yaml_merge_keys_are_read():
    from ewip_bullet.schema import load_yaml

    assert load_yaml("base: &b {gamma: 0.9, n: 1}\nppo: {<<: *b, n: 2}\n", "x")["ppo"] == {"gamma": 0.9, "n": 2}


def test_a_key_given_twice_beside_a_merge_key_is_refused():
    from ewip_bullet.schema import load_yaml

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
