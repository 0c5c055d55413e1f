"""``ewip study``: strict study files, the skip/resume plan, and the smoke study end to end on Ray."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml

from ewip_bullet.cli.study import main
from ewip_bullet.experiments.study import (StudyError, load_study, parse_seeds, plan_action, select_runs, train_command)

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "train" / "studies"
CONFIGS = ROOT / "train" / "configs"


def _study(tmp_path: Path, data: dict, name: str = "study.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _ok(**extra) -> dict:
    return {"seeds": 2, "variants": {"ppo": {"config": str(CONFIGS / "ppo.yaml")}}, **extra}


def _rows(path: Path) -> dict[tuple[str, int], dict[str, str]]:
    with open(path, newline="") as f:
        return {(r["variant"], int(r["seed"])): r for r in csv.DictReader(f)}


@pytest.mark.parametrize("path", sorted(STUDIES.glob("*.yaml")), ids=lambda p: p.name)
def test_every_study_file_plans(path: Path, tmp_path: Path, capsys) -> None:
    assert main([str(path), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    assert "new" in capsys.readouterr().out
    assert not (tmp_path / "out").exists()   # a dry run writes nothing


def test_variant_seeds_override_the_studys(tmp_path: Path) -> None:
    spec = _ok(seeds=4)
    spec["variants"]["ddpg"] = {"config": str(CONFIGS / "ddpg.yaml"), "seeds": 2}
    runs = load_study(_study(tmp_path, spec), tmp_path / "out").runs
    assert [(r.variant, r.seed) for r in runs] == [("ppo", s) for s in range(4)] + [("ddpg", 0), ("ddpg", 1)]
    assert len({r.run_dir for r in runs}) == 6 and all(r.run_dir.parent.name == r.variant for r in runs)


def test_seeds() -> None:
    assert parse_seeds(3, "s") == [0, 1, 2]
    assert parse_seeds([4, 7], "s") == [4, 7]
    for bad in (0, True, [], [1, 1], [1, "2"], [-1], "3", 2.0):
        with pytest.raises(StudyError, match="seeds"):
            parse_seeds(bad, "s")


@pytest.mark.parametrize("data, match", [
    (_ok(sedes=3), r"study.yaml: unknown key\(s\) \['sedes'\]"),
    ({"seeds": 1, "variants": {"ppo": {"config": str(CONFIGS / "ppo.yaml"), "seed": 1}}},
     r"variants\.ppo: unknown key\(s\) \['seed'\]"),
    (_ok(seeds="ten"), r"study.yaml: seeds must be an integer or a list, got 'ten'"),
    (_ok(num_cpus=True), r"study.yaml: num_cpus must be a number > 0, got True"),
    (_ok(num_cpus=0), r"num_cpus must be a number > 0, got 0"),
    ({"seeds": 1}, r"missing required key\(s\) \['variants'\]"),
    ({"seeds": 1, "variants": {"ppo": {"config": "nope/missing.yaml"}}}, r"variants\.ppo: config file not found: .*missing\.yaml"),
    ({"seeds": 1, "variants": {"ppo": {}}}, r"variants\.ppo: missing required key\(s\) \['config'\]"),
    ({"seeds": 1, "variants": {"ppo": {"config": 3}}}, r"variants\.ppo\.config must be a non-empty string, got 3"),
    ({"seeds": 1, "variants": {"a b": {"config": str(CONFIGS / "ppo.yaml")}}}, r"variant name 'a b'"),
    ({"variants": {"ppo": {"config": str(CONFIGS / "ppo.yaml")}}}, r"variants\.ppo: no seeds"),
    ({"seeds": 1, "variants": {"ppo": {"config": str(CONFIGS / "ppo.yaml"),
                                       "overrides": {"ppo": {"n_step": 64}}}}}, r"variants\.ppo.*'n_step'"),
    ({"seeds": 1, "variants": {"ppo": {"config": str(CONFIGS / "ppo.yaml"),
                                       "overrides": {"ddpg": {"n_timesteps": 5}}}}}, r"variants\.ppo.*one top-level key"),
    (_ok(overrides={"n_timesteps": 5}), r"overrides: keys are algorithms"),
    ({"seeds": 1, "variants": {"ppo": {"config": str(CONFIGS / "ppo.yaml"),   # checked by the env spec, no env
                                       "overrides": {"ppo": {"env_kwargs": {"no_such_kwarg": 1}}}}}},
     r"variants\.ppo.*env_kwargs: unknown reward term\(s\) \['no_such_kwarg'\]"),
    ("just a string", r"a study is a mapping"),
])
def test_invalid_studies(tmp_path: Path, data, match: str) -> None:
    with pytest.raises(StudyError, match=match):
        load_study(_study(tmp_path, data), tmp_path / "out")


def test_overrides_merge(tmp_path: Path) -> None:
    data = {"seeds": [3], "overrides": {"ppo": {"n_timesteps": 100, "env_kwargs": {"x_error_weight": 0.5}}},
            "variants": {"v": {"config": str(CONFIGS / "ppo.yaml"), "overrides": {"ppo": {"n_timesteps": 200}}}}}
    (run,) = load_study(_study(tmp_path, data), tmp_path / "out").runs
    body = run.merged["ppo"]
    assert body["n_timesteps"] == 200                                          # the variant's wins
    assert body["env_kwargs"] == {"control_dt": 0.01, "x_error_weight": 0.5}   # mappings merge
    assert body["n_steps"] == 512                                              # the rest is the config's
    assert run.run_dir == (tmp_path / "out" / "v" / "seed_3").resolve()
    assert run.overrides == {"ppo": {"n_timesteps": 200, "env_kwargs": {"x_error_weight": 0.5}}}


def _fake_run_folder(run, status: str | None, checkpoint: bool = False) -> None:
    """The state a run folder is left in: finished, or killed (status running, checkpoints)."""
    run.run_dir.mkdir(parents=True)
    run.merged_path.write_text(yaml.safe_dump(run.merged))
    if status is not None:
        (run.run_dir / "run.json").write_text(json.dumps({"status": status}))
    if checkpoint:
        (run.run_dir / "checkpoints" / "step_100").mkdir(parents=True)


def test_plan_skips_finished_and_resumes_killed(tmp_path: Path) -> None:
    path = _study(tmp_path, _ok(seeds=5))
    runs = load_study(path, tmp_path / "out").runs
    assert [r.action for r in runs] == ["new"] * 5
    _fake_run_folder(runs[0], "finished")
    _fake_run_folder(runs[1], "stopped")            # stop_on_success: done too
    _fake_run_folder(runs[2], "running", checkpoint=True)   # killed -9
    _fake_run_folder(runs[3], "interrupted", checkpoint=True)
    _fake_run_folder(runs[4], None)                 # folder made, training never started
    runs = load_study(path, tmp_path / "out").runs
    assert [r.action for r in runs] == ["skip", "skip", "resume", "resume", "new"]
    assert "--resume" in train_command(runs[2], "python") and "--resume" not in train_command(runs[4], "python")


def test_only_selects_runs_in_its_order(tmp_path: Path, capsys) -> None:
    spec = _ok(seeds=4)
    spec["variants"]["ddpg"] = {"config": str(CONFIGS / "ddpg.yaml"), "seeds": [0, 5]}
    path = _study(tmp_path, spec)
    study = load_study(path, tmp_path / "out")
    picked = [(study.runs[i].variant, study.runs[i].seed) for i in select_runs(study, ["ddpg:5", "ppo:3,0-1"])]
    assert picked == [("ddpg", 5), ("ppo", 3), ("ppo", 0), ("ppo", 1)]
    assert [study.runs[i].seed for i in select_runs(study, ["ddpg", "ddpg:0"])] == [0, 5]   # once each
    for bad, match in ((["sac"], "no variant 'sac'"), (["ppo:7"], "no seed 7"), (["ppo:a-b"], "comma list")):
        with pytest.raises(StudyError, match=match):
            select_runs(study, bad)
    assert main([str(path), "--out", str(tmp_path / "out"), "--dry-run", "--only", "ddpg:5"]) == 0
    out = capsys.readouterr().out
    assert "--only selects 1" in out and "ddpg/seed_5" in out and "ppo/seed_0" not in out
    assert main([str(path), "--out", str(tmp_path / "out"), "--dry-run", "--only", "nope"]) == 2
    assert "no variant 'nope'" in capsys.readouterr().err


def test_plan_refuses_a_folder_of_another_config(tmp_path: Path) -> None:
    (run,) = load_study(_study(tmp_path, _ok(seeds=1)), tmp_path / "out").runs
    _fake_run_folder(run, "running", checkpoint=True)
    changed = _ok(seeds=1)
    changed["variants"]["ppo"]["overrides"] = {"ppo": {"n_timesteps": 1000}}
    with pytest.raises(StudyError, match="different config"):
        load_study(_study(tmp_path, changed), tmp_path / "out")
    assert plan_action(run) == "resume"


def _study_cli(*args: str) -> tuple[int, str]:
    """``ewip study`` in a fresh process, as a user runs it: Ray forks its workers, which must not
    happen in a process where another test has started JAX's threads (a deadlock JAX warns of)."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "ewip_bullet.cli", "study", *args], capture_output=True, text=True,
                         timeout=900)
    return res.returncode, res.stdout + res.stderr


def test_smoke_study_end_to_end(tmp_path: Path, monkeypatch) -> None:
    """The smoke study plus a broken variant on a local Ray (2 CPUs): the broken run fails alone and
    the study exits 1; a rerun skips the finished run and resumes the one marked killed."""
    spec = yaml.safe_load((STUDIES / "smoke.yaml").read_text())
    for var in spec["variants"].values():
        var["config"] = str((STUDIES / var["config"]).resolve())
    # A setting only Stable-Baselines3 refuses, when the run builds its model (a bad env kwarg is refused
    # earlier, when the study loads: test_invalid_studies).
    spec["variants"]["broken"] = {"config": str(CONFIGS / "ppo.yaml"),
                                  "overrides": {"ppo": {"n_timesteps": 10, "batch_size": 1}}}
    out = tmp_path / "study"
    rc, output = _study_cli(str(_study(tmp_path, spec)), "--out", str(out), "--max-concurrent", "2")
    assert rc == 1, output
    rows = _rows(out / "summary.csv")
    assert set(rows) == {("ppo", 0), ("ddpg_eh", 0), ("broken", 0)}
    for key, steps in ((("ppo", 0), 256), (("ddpg_eh", 0), 300)):
        r = rows[key]
        assert (r["status"], r["action"], int(r["env_steps"])) == ("finished", "new", steps), r
        assert r["success"] in ("0", "1") and float(r["rms_x_error"]) >= 0 and float(r["minutes"]) > 0
        assert (Path(r["run_dir"]) / f"{key[0]}.yaml").exists()   # the merged config it trained from
    broken = rows[("broken", 0)]
    assert broken["status"] == "failed" and "Stable-Baselines3 refused" in Path(broken["log"]).read_text()
    record = json.loads((out / "study.json").read_text())
    assert record["n_failed"] == 1 and record["ray_address"] and record["started"] <= record["ended"]
    assert "3/3" in output

    # Simulate a kill of the PPO run: run.json says running, its checkpoints are there.
    meta_path = out / "ppo" / "seed_0" / "run.json"
    meta = json.loads(meta_path.read_text())
    meta["status"] = "running"
    meta_path.write_text(json.dumps(meta))
    monkeypatch.setenv("EWIP_TRUST_PICKLE", "1")   # resuming an SB3 run loads its checkpoint's model.zip
    rc, output = _study_cli(str(STUDIES / "smoke.yaml"), "--out", str(out), "--max-concurrent", "2")
    assert rc == 0, output
    rows = _rows(out / "summary.csv")
    assert set(rows) == {("ppo", 0), ("ddpg_eh", 0)}
    assert (rows[("ppo", 0)]["action"], rows[("ppo", 0)]["status"]) == ("resume", "finished")
    assert (rows[("ddpg_eh", 0)]["action"], rows[("ddpg_eh", 0)]["status"]) == ("skip", "finished")
    assert "--resume" in (out / "ppo" / "seed_0" / "study.log").read_text()
    assert (out / "ddpg_eh" / "seed_0" / "study.log").read_text().count("===") == 1   # not run again

    # Its runs evaluated (ewip stats --evaluate): once per run, plan and model; a rerun reads them back.
    from ewip_bullet.statistics import EvalPlan, evaluate_study

    plan = EvalPlan("paper", "tuned", n_starts=2)
    first = evaluate_study(out, plan, which="final_model")
    assert sorted((r["variant"], r["seed"], r["evaluation"]) for r in first) == \
        [("ddpg_eh", 0, "paper_trajectory")] * 2 + [("ppo", 0, "paper_trajectory")] * 2
    caches = sorted(out.glob("*/seed_0/evaluation_*.csv"))
    assert len(caches) == 2
    stamp = [c.stat().st_mtime_ns for c in caches]
    again = evaluate_study(out, plan, which="final_model")
    assert [c.stat().st_mtime_ns for c in caches] == stamp  # not evaluated again
    assert [float(r["rms_x_error"]) for r in again] == pytest.approx([float(r["rms_x_error"]) for r in first],
                                                                   rel=1e-5)  # the tables keep 6 digits
    assert len(list(out.glob("*/seed_0/evaluation_*.csv"))) == 2
    evaluate_study(out, EvalPlan("paper", "tuned", n_starts=1), which="final_model")
    assert len(list(out.glob("*/seed_0/evaluation_*.csv"))) == 4  # another plan: evaluated anew

    # The median seed shipped, with why it was picked.
    from ewip_bullet.controllers import load_policy
    from ewip_bullet.statistics import ship_median_seed

    assert ship_median_seed(out, first, "ppo", tmp_path / "shipped", which="final_model") == 0
    meta = json.loads((tmp_path / "shipped" / "policy.json").read_text())
    assert meta["selection"]["seed"] == 0 and meta["selection"]["results"]["paper_trajectory"]["episodes"] == 2
    assert [r["seed"] for r in meta["selection"]["ranking"]] == [0]
    assert sorted(p.name for p in (tmp_path / "shipped").iterdir()) == ["actor.safetensors", "policy.json",
                                                                          "policy.onnx"]
    assert load_policy(tmp_path / "shipped").error_history == 0
    with pytest.raises(ValueError, match="no episodes"):
        ship_median_seed(out, first, "ppo_eh", tmp_path / "none")
    with pytest.raises(ValueError, match="not a policy folder"):  # a typo must not delete a folder of policies
        ship_median_seed(out, first, "ppo", tmp_path, which="final_model")
    with pytest.raises(ValueError, match="config paper"):
        evaluate_study(out, EvalPlan("paper", "paper", n_starts=1))


def test_a_local_ray_has_the_cpus_of_its_concurrent_runs(tmp_path: Path) -> None:
    """``num_cpus: 2`` with ``--max-concurrent 1`` (the jump study): the local Ray must hold 2 CPUs, or the
    run would wait forever for resources it can never get.

    In a fresh interpreter: Ray forks its processes, and a fork of this one, where JAX's threads may already
    run (another test's), can deadlock."""
    import subprocess
    import sys

    script = ("import shutil, tempfile, ray\n"
              "from ewip_bullet.experiments.study import init_ray\n"
              "temp = tempfile.mkdtemp(prefix='ewip-ray-')\n"   # short: Ray's socket paths must fit in 107 bytes
              "init_ray(None, 1, temp, cpus_per_run=2)\n"
              "try:\n"
              "    print('CPU', ray.cluster_resources()['CPU'])\n"
              "finally:\n"
              "    ray.shutdown()\n"
              "    shutil.rmtree(temp, ignore_errors=True)\n")
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "CPU 2.0" in res.stdout
