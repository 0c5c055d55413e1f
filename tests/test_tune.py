"""``ewip tune``: search spaces, the trials table, resuming (TPE and ASHA told the ended trials), and one
small tune end to end on Ray in its own process."""

from __future__ import annotations

import csv
import fcntl
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ewip_bullet.schema import load_yaml_file
from ewip_bullet.training.config import parse_config
from ewip_bullet.experiments.space import TuneError, parse_space, trial_config
from ewip_bullet.experiments.trials import TRIAL_FIELDS, read_trials, write_trials
from ewip_bullet.experiments.tune import asha_scheduler, score_of, tpe_searcher
from ewip_bullet.experiments.tune_report import importances, tuning_figure, write_best
from ewip_bullet.experiments.tune_spec import load_tune

ROOT = Path(__file__).resolve().parents[1]
PPO_CONFIG = ROOT / "train" / "configs" / "ppo_eh_tuned_fast.yaml"


def _tune_file(tmp_path: Path, space: dict, trials: int = 2, overrides: dict | None = None) -> Path:
    (tmp_path / "space.yaml").write_text(yaml.safe_dump({"ppo": space}))
    spec = {"name": "t", "trials": trials, "judge": {"starts": 1},
            "variants": {"ppo_eh": {"config": str(PPO_CONFIG), "space": "space.yaml",
                                    "overrides": overrides or {}}}}
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


SMALL_SPACE = {"learning_rate": {"log_uniform": [1e-4, 1e-3]}, "n_epochs": {"choice": [1, 2]},
               "policy_kwargs.net_arch": {"choice": {"tiny": {"pi": [8], "vf": [8]}, "small": {"pi": [16], "vf": [16]}}},
               "env_kwargs.saturate_cost": {"choice": [True, False]}}


@pytest.mark.parametrize("spec, message", [
    ({"lr": {"normal": [0, 1]}}, "give one of"),
    ({"learning_rate": {"log_uniform": [0, 1e-3]}}, "must be a number > 0"),
    ({"learning_rate": {"uniform": [1e-3, 1e-4]}}, "needs low < high"),
    ({"n_epochs": {"choice": [1, 1]}}, "duplicates"),
    ({"n_epochs": {"choice": [[1, 2]]}}, "list of scalars or a mapping"),
    ({"a..b": {"choice": [1]}}, "is not a key path"),
])
def test_a_bad_space_is_refused_naming_the_setting(spec, message) -> None:
    with pytest.raises(TuneError, match=message):
        parse_space({"ppo": spec}, "space.yaml")


def test_a_point_becomes_a_config_with_labels_replaced_by_their_values() -> None:
    algo, dims = parse_space({"ppo": SMALL_SPACE}, "space.yaml")
    base = load_yaml_file(PPO_CONFIG, extends=True)
    point = {"learning_rate": 2e-4, "n_epochs": "2", "policy_kwargs.net_arch": "tiny", "env_kwargs.saturate_cost": "false"}
    cfg = trial_config(base, dims, point)
    body = cfg["ppo"]
    assert algo == "ppo" and body["learning_rate"] == 2e-4 and body["n_epochs"] == 2
    assert body["policy_kwargs"]["net_arch"] == {"pi": [8], "vf": [8]}
    assert body["policy_kwargs"]["log_std_init"] == base["ppo"]["policy_kwargs"]["log_std_init"]  # kept
    assert body["env_kwargs"] == {"control_dt": 0.01, "saturate_cost": False}
    assert base["ppo"]["n_epochs"] == 10                                                           # base untouched
    parse_config(cfg)


def test_a_space_that_samples_a_refused_config_is_refused_before_any_trial(tmp_path: Path) -> None:
    # 64 robots x 32 steps = 2048 per rollout: a batch of 4096 cannot be drawn from it.
    path = _tune_file(tmp_path, {"batch_size": {"choice": [256, 4096]}})
    with pytest.raises(TuneError, match="batch_size 4096 is larger than a rollout"):
        load_tune(path, tmp_path / "out")


def test_a_space_for_another_algorithm_is_refused(tmp_path: Path) -> None:
    path = _tune_file(tmp_path, {})
    (tmp_path / "space.yaml").write_text(yaml.safe_dump({"sac": {"tau": {"uniform": [0.001, 0.01]}}}))
    with pytest.raises(TuneError, match="the space .* is for sac, the config for ppo"):
        load_tune(path, tmp_path / "out")


@pytest.mark.parametrize("name", ["..", ".", "a/b", "x" * 65, ""])
def test_a_variant_name_must_be_a_safe_folder_name(tmp_path: Path, name: str) -> None:
    path = _tune_file(tmp_path, SMALL_SPACE)
    spec = yaml.safe_load(path.read_text())
    spec["variants"] = {name: spec["variants"]["ppo_eh"]}
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(TuneError, match="variant name"):
        load_tune(path, tmp_path / "out")


def _row(trial: int, status: str, score: float | None, results, settings) -> dict:
    return {"variant": "ppo_eh", "trial": trial, "status": status, "run_dir": f"ppo_eh/{trial}", "env_steps": 100,
            "score": score, "success": 0.0, "rms_x_error": 0.5, "judged": status == "complete", "minutes": 1.0,
            "settings": settings, "results": results}


def test_the_trials_table_reads_back_what_was_written(tmp_path: Path) -> None:
    rows = [_row(0, "complete", 0.5, [(10, -1.0), (30, 0.25)], {"learning_rate": 3e-4, "n_epochs": "2"}),
            _row(1, "running", None, [], {"learning_rate": 1.234567890123e-4, "n_epochs": "1"})]
    write_trials(tmp_path / "trials.csv", rows)
    back = read_trials(tmp_path / "trials.csv")
    assert back[0]["results"] == [(10, -1.0), (30, 0.25)] and back[0]["judged"] is True
    assert back[1]["settings"]["learning_rate"] == 1.234567890123e-4   # settings exact: a relaunch finds its run
    assert back[1]["score"] is None


def test_a_damaged_trials_table_names_its_line(tmp_path: Path) -> None:
    path = tmp_path / "trials.csv"
    write_trials(path, [_row(0, "complete", 0.5, [], {"n_epochs": "2"})])
    path.write_text(path.read_text().replace("complete", "done"))
    with pytest.raises(TuneError, match="line 2: status 'done'"):
        read_trials(path)
    path.write_text("a,b\n1,2\n")
    with pytest.raises(TuneError, match="not a trials table"):
        read_trials(path)


def test_falling_scores_below_standing_still() -> None:
    standing = score_of(success=0, rms=1.1, fell=0)
    falling_at_once = score_of(success=0, rms=0.01, fell=1)
    late_success = score_of(success=1, rms=0.6, fell=0)
    assert falling_at_once < standing < late_success


def test_a_resumed_search_enqueues_the_unfinished_trials_first(tmp_path: Path) -> None:
    path = _tune_file(tmp_path, SMALL_SPACE, trials=4)
    tune = load_tune(path, tmp_path / "out")
    variant = tune.variants[0]
    ended = [_row(k, "complete", 0.1 * k, [(variant.budget // 9, -1.0)],
                  {"learning_rate": 1e-4 * (k + 1), "n_epochs": "1", "policy_kwargs.net_arch": "tiny",
                   "env_kwargs.saturate_cost": "true"}) for k in range(3)]
    unfinished = [_row(3, "running", None, [], {"learning_rate": 5e-4, "n_epochs": "2",
                                                "policy_kwargs.net_arch": "small", "env_kwargs.saturate_cost": "false"})]
    searcher = tpe_searcher(tune, variant, ended, unfinished)
    assert searcher.suggest("first") == unfinished[0]["settings"]
    assert searcher.suggest("second") != unfinished[0]["settings"]


def test_a_resumed_asha_prunes_against_the_rung_scores_of_ended_trials(tmp_path: Path) -> None:
    from types import SimpleNamespace

    path = _tune_file(tmp_path, SMALL_SPACE, trials=4)
    tune = load_tune(path, tmp_path / "out")
    variant = tune.variants[0]
    rung = int(round(variant.budget / 9))
    history = [_row(k, "complete", 0.5, [(rung, 0.5 + 0.1 * k)], {}) for k in range(3)]
    asha = asha_scheduler(tune, variant, history)
    weak, strong = SimpleNamespace(trial_id="weak"), SimpleNamespace(trial_id="strong")
    for t in (weak, strong):
        asha.on_trial_add(None, t)
    assert asha.on_trial_result(None, weak, {"env_steps": rung, "score": -1.0}) == "STOP"
    assert asha.on_trial_result(None, strong, {"env_steps": rung, "score": 1.0}) == "CONTINUE"
    # Without the history the weak trial would have been the rung's first and gone on.
    fresh = asha_scheduler(tune, variant, [])
    fresh.on_trial_add(None, weak)
    assert fresh.on_trial_result(None, weak, {"env_steps": rung, "score": -1.0}) == "CONTINUE"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ewip_bullet.cli", "tune", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def test_a_tune_folder_in_use_is_refused_naming_its_holder(tmp_path: Path) -> None:
    path = _tune_file(tmp_path, SMALL_SPACE)
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".lock", "w") as holder:
        holder.write("ewip tune (pid 4242, started today)")
        holder.flush()
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)
        res = _cli(str(path), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 2 and "in use by ewip tune (pid 4242" in res.stderr


@pytest.mark.slow
def test_a_small_tune_runs_resumes_and_writes_its_best_config(tmp_path: Path) -> None:
    overrides = {"ppo": {"n_timesteps": 8192, "n_envs": 64, "n_steps": 32, "batch_size": 1024,
                         "eval_freq": 4096, "checkpoint_freq": 4096, "env_kwargs": {"control_dt": 0.05}}}
    path = _tune_file(tmp_path, {**SMALL_SPACE, "policy_kwargs.net_arch": {"choice": {"tiny": {"pi": [8], "vf": [8]}}}},
                      trials=2, overrides=overrides)
    out = tmp_path / "out"
    res = _cli(str(path), "--out", str(out), "--max-concurrent", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    rows = read_trials(out / "trials.csv")
    assert [r["trial"] for r in rows] == [0, 1] and all(r["status"] in ("complete", "pruned") for r in rows)
    with open(out / "trials.csv", newline="") as f:
        assert tuple(csv.DictReader(f).fieldnames) == TRIAL_FIELDS
    done = [r for r in rows if r["status"] == "complete"]
    assert done and all(r["judged"] and (tmp_path / r["run_dir"] / "judgement.csv").is_file() for r in done)
    assert all(r["results"] and r["results"][0][0] == 4096 for r in rows)   # every training evaluation reported
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert summary[0]["trials"] == "2" and int(summary[0]["step_allowance"]) == 2 * 8192
    assert (out / "ppo_eh.png").is_file() and json.loads((out / "tune.json").read_text())["sampler_seed"] == 0

    again = _cli(str(path), "--out", str(out), cwd=tmp_path)                     # nothing left: nothing trained
    assert again.returncode == 0 and "2 of 2 trials ended" in again.stdout
    assert read_trials(out / "trials.csv") == rows

    best = _cli(str(path), "--out", str(out), "--write-best", str(tmp_path / "best"), cwd=tmp_path)
    assert best.returncode == 0, best.stderr
    text = (tmp_path / "best" / "ppo_eh.yaml").read_text()
    assert text.startswith("# The best of 2 trials") and parse_config(yaml.safe_load(text))
    with pytest.raises(TuneError, match="pass --force"):
        write_best(load_tune(path, out), tmp_path / "best")


def test_a_dead_address_is_refused_naming_it_before_the_folder_is_made(tmp_path: Path) -> None:
    path = _tune_file(tmp_path, SMALL_SPACE)
    res = _cli(str(path), "--out", str(tmp_path / "out"), "--address", "127.0.0.1:9", cwd=tmp_path)
    assert res.returncode == 2 and "--address 127.0.0.1:9" in res.stderr
    assert not (tmp_path / "out").exists()


def test_the_importances_and_the_figure_come_from_the_ended_trials(tmp_path: Path) -> None:

    path = _tune_file(tmp_path, SMALL_SPACE, trials=6)
    variant = load_tune(path, tmp_path / "out").variants[0]
    rows = [_row(k, "complete" if k % 2 else "pruned", float(k), [(100, float(k))],
                 {"learning_rate": 1e-4 * (k + 1), "n_epochs": str(1 + k % 2), "policy_kwargs.net_arch": "tiny",
                  "env_kwargs.saturate_cost": "true"}) for k in range(6)]
    imp = importances(variant, rows)
    assert set(imp) == {d.key for d in variant.dims} and sum(imp.values()) == pytest.approx(1.0)
    assert imp["learning_rate"] == max(imp.values())       # the score rises with it alone
    assert importances(variant, rows[:3]) == {}             # too few to say
    assert tuning_figure(variant, rows, tmp_path / "f.png").stat().st_size > 10_000
