"""Issue 31, items 1-4: no code from a folder you were handed, provenance that cannot drift, nothing deleted
that the tool did not write, one writer at a time. Each test plants the fault and checks the exit code, the
message, the md5s of what must survive and, where a pickle is planted, that its payload never ran."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

from ewip_bullet.cli.train import export_main
from ewip_bullet.cli.train import main as train_main

ROOT = Path(__file__).resolve().parents[1]
LOCK = ".lock"


@pytest.fixture(autouse=True)
def _no_trust_from_env(monkeypatch):
    monkeypatch.delenv("EWIP_TRUST_PICKLE", raising=False)


class Payload:
    """Unpickling this runs ``touch <marker>``: what a hostile file would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch '{self.marker}'",)


def _md5s(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.md5(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != LOCK}


def _plant_pickles(model_dir: Path, marker: Path) -> None:
    """A ``vecnormalize.pkl`` and a ``model.zip`` whose ':serialized:' observation space run the payload."""
    (model_dir / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload(marker)))
    genuine = model_dir / "model.zip"
    crafted = model_dir / "crafted.zip"
    with zipfile.ZipFile(genuine) as zin, zipfile.ZipFile(crafted, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data":
                fields = json.loads(data)
                fields["observation_space"][":serialized:"] = base64.b64encode(pickle.dumps(Payload(marker))).decode()
                data = json.dumps(fields).encode()
            zout.writestr(item, data)
    crafted.replace(genuine)


def _old_layout(run: Path, marker: Path) -> None:
    """``run`` as an SB3 run from before the data-only models (model.zip + vecnormalize.pkl), hostile."""
    for model_dir in [p.parent for p in run.glob("*/model.zip") if p.parent.name != "checkpoints"]:
        for name in ("policy.json", "actor.safetensors", "policy.onnx", "normalization.json"):
            (model_dir / name).unlink(missing_ok=True)
        _plant_pickles(model_dir, marker)


def _ppo(**over) -> dict:
    body = {"env_id": "EWIP-v0", "env_kwargs": {"control_dt": 0.05}, "n_timesteps": 64, "n_steps": 32,
            "batch_size": 32, "n_epochs": 1, "eval_freq": 32, "checkpoint_freq": 32, "normalize": True,
            "policy_kwargs": {"net_arch": [8]}}
    body.update(over)
    return {"ppo": body}


@pytest.fixture(scope="module")
def sb3_run(tmp_path_factory) -> tuple[Path, Path]:
    """A tiny normalised SB3 PPO run (config, run folder), trained once; tests copy it before changing it."""
    from ewip_bullet.training.trainer import train

    root = tmp_path_factory.mktemp("sb3_run")
    cfg = root / "ppo.yaml"
    cfg.write_text(yaml.safe_dump(_ppo()))
    train(cfg, seed=0, out=root / "run", progress_bar=False, verbose=0)
    return cfg, root / "run"


def _copy(run: Path, dest: Path) -> Path:
    shutil.copytree(run, dest)
    return dest


# --------------------------------------------------------------------------- 1. no pickle without the opt-in

def test_the_planted_pickles_are_live(sb3_run, tmp_path):
    """Sanity check of the tests below: loading the planted files the old way does run the payload."""
    from stable_baselines3 import PPO

    _, run = sb3_run
    marker = tmp_path / "MARKER"
    folder = shutil.copytree(run / "final_model", tmp_path / "model")
    _plant_pickles(folder, marker)
    pickle.loads((folder / "vecnormalize.pkl").read_bytes())
    assert marker.exists()
    marker.unlink()
    with pytest.raises(Exception):
        PPO.load(folder / "model.zip", device="cpu")   # fails on the bogus space, after unpickling it
    assert marker.exists()


def test_a_run_folder_holds_no_pickle_but_model_zip(sb3_run):
    _, run = sb3_run
    assert not list(run.rglob("*.pkl"))
    for model_dir in ("final_model", "best_model"):
        assert {"policy.json", "actor.safetensors", "policy.onnx", "normalization.json"} <= {
            p.name for p in (run / model_dir).iterdir()}


def test_init_from_export_and_stats_read_a_run_without_unpickling(sb3_run, tmp_path, capsys):
    """Hostile pickles beside the data-only models are never opened: --init-from, export and stats work."""
    from ewip_bullet.cli.stats import main as stats_main

    cfg, run = sb3_run
    marker = tmp_path / "MARKER"
    study = tmp_path / "study"
    handed = _copy(run, study / "ppo" / "seed_0")
    for model_dir in ("final_model", "best_model"):
        _plant_pickles(handed / model_dir, marker)
    assert train_main([str(cfg), "--out", str(tmp_path / "new"), "--init-from", str(handed),
                       "--total-timesteps", "32", "--no-progress-bar"]) == 0
    assert export_main([str(handed), str(tmp_path / "exported"), "--which", "final_model"]) == 0
    assert stats_main([str(tmp_path / "episodes.csv"), "--evaluate", str(study), "--which", "final_model",
                       "--starts", "1", "--out", str(tmp_path / "stats.csv"), "--figure", str(tmp_path / "stats.png"),
                       "--reps", "100"]) == 0
    assert not marker.exists()


@pytest.mark.parametrize("path", ["init_from", "export_run", "export_policy_folder", "stats"])
def test_pickles_of_an_older_run_are_refused_without_the_opt_in(sb3_run, tmp_path, capsys, path):
    from ewip_bullet.cli.stats import main as stats_main

    cfg, run = sb3_run
    marker = tmp_path / "MARKER"
    handed = _copy(run, tmp_path / "study" / "ppo" / "seed_0")
    _old_layout(handed, marker)
    before = _md5s(handed)
    if path == "init_from":
        rc = train_main([str(cfg), "--out", str(tmp_path / "new"), "--init-from", str(handed), "--no-progress-bar"])
        assert not (tmp_path / "new").exists()
    elif path == "export_run":
        rc = export_main([str(handed), str(tmp_path / "dest"), "--which", "final_model"])
    elif path == "export_policy_folder":  # the old shipped layout: policy.json + model.zip + vecnormalize.pkl
        folder = handed / "final_model"
        (folder / "policy.json").write_text(json.dumps({"algo": "ppo", "env_id": "EWIP-v0", "control_dt": 0.05}))
        before = _md5s(handed)
        rc = export_main([str(folder), str(tmp_path / "dest")])
    else:
        rc = stats_main([str(tmp_path / "episodes.csv"), "--evaluate", str(tmp_path / "study"), "--which",
                         "final_model", "--starts", "1", "--out", str(tmp_path / "stats.csv"), "--figure",
                         str(tmp_path / "stats.png"), "--reps", "100"])
    err = capsys.readouterr().err
    assert rc == 2 and "refusing to load a pickle-based file" in err and "--trust-pickle" in err
    assert "EWIP_TRUST_PICKLE=1" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists() and not (tmp_path / "dest").exists() and _md5s(handed) == before


def test_resuming_an_sb3_run_needs_the_opt_in(sb3_run, tmp_path, capsys):
    from ewip_bullet.training.checkpoint import latest_checkpoint, manifest

    cfg, run = sb3_run
    marker = tmp_path / "MARKER"
    handed = _copy(run, tmp_path / "run")
    ckpt = latest_checkpoint(handed)
    _plant_pickles(ckpt, marker)   # and the manifest made to match, as a careful forger would
    state = json.loads((ckpt / "state.json").read_text())
    (ckpt / "state.json").write_text(json.dumps({**state, "files": manifest(ckpt)}))
    before = _md5s(handed)
    assert train_main([str(cfg), "--out", str(handed), "--resume", "--total-timesteps", "96",
                       "--no-progress-bar"]) == 2
    err = capsys.readouterr().err
    assert "model.zip: refusing to load a pickle-based file" in err and "to resume a Stable-Baselines3 run" in err
    assert "--trust-pickle" in err and not marker.exists() and _md5s(handed) == before
    # the run's own checkpoint resumes with the opt-in, its statistics read as data
    good = _copy(run, tmp_path / "good")
    assert train_main([str(cfg), "--out", str(good), "--resume", "--total-timesteps", "96", "--trust-pickle",
                       "--no-progress-bar"]) == 0
    assert json.loads((good / "run.json").read_text())["num_timesteps"] >= 96 and not list(good.rglob("*.pkl"))


# --------------------------------------------------------------------------- 2. provenance

def test_resume_with_another_seed_is_refused_before_anything_changes(sb3_run, tmp_path, capsys):
    cfg, run = sb3_run
    handed = _copy(run, tmp_path / "run")
    before = _md5s(handed)
    assert train_main([str(cfg), "--out", str(handed), "--resume", "--seed", "1", "--trust-pickle",
                       "--no-progress-bar"]) == 2
    err = capsys.readouterr().err
    assert "trained with --seed 0, not 1" in err and _md5s(handed) == before


def test_export_of_a_changed_actor_is_refused_and_leaves_the_good_policy(sb3_run, tmp_path, capsys):
    _, run = sb3_run
    handed = _copy(run, tmp_path / "run")
    dest = tmp_path / "policy"
    assert export_main([str(handed), str(dest), "--which", "final_model"]) == 0
    good = _md5s(dest)
    weights = handed / "final_model" / "actor.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 1   # one bit of the last weight
    weights.write_bytes(bytes(data))
    assert export_main([str(handed), str(dest), "--which", "final_model", "--force"]) == 2
    assert "actor.safetensors: its SHA-256 differs" in capsys.readouterr().err and _md5s(dest) == good


def _unhashed(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    meta = json.loads((dest / "policy.json").read_text())
    del meta["files"], meta["settings_sha256"]
    (dest / "policy.json").write_text(json.dumps(meta, indent=2))
    return dest


def test_a_folder_without_hashes_with_another_policys_graph_is_refused(tmp_path, capsys):
    from ewip_bullet.cli.policy import main as policy_main
    from ewip_bullet.controllers import load_policy

    folder = _unhashed(ROOT / "policies" / "ppo_eh", tmp_path / "ppo_eh")
    shutil.copy(ROOT / "policies" / "ddpg_eh" / "policy.onnx", folder)  # the same 22 observations in
    before = _md5s(folder)
    with pytest.raises(ValueError, match="does not record the SHA-256.*ewip policy rehash"):
        load_policy(folder)
    for backend in ("torch", "onnx"):
        with pytest.raises(ValueError, match=r"actor\.safetensors and policy\.onnx disagree"):
            load_policy(folder, backend=backend, allow_unhashed=True)
    assert policy_main(["rehash", str(folder)]) == 2
    assert "disagree" in capsys.readouterr().err and _md5s(folder) == before


def test_policy_rehash_records_what_it_trusts_once(tmp_path, capsys):
    from ewip_bullet.cli.policy import main as policy_main
    from ewip_bullet.controllers import load_policy

    folder = _unhashed(ROOT / "policies" / "ppo_eh", tmp_path / "ppo_eh")
    assert policy_main(["rehash", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "trusting what it holds now" in out and "actor.safetensors: sha256" in out and "act alike" in out
    assert load_policy(folder).backend == "torch"
    assert policy_main(["rehash", str(folder)]) == 2
    assert "nothing to rehash" in capsys.readouterr().err
    meta = json.loads((folder / "policy.json").read_text())
    del meta["settings_sha256"]                           # a half-hashed folder whose weights changed since
    (folder / "policy.json").write_text(json.dumps(meta))
    shutil.copy(ROOT / "policies" / "ppo_eh_tracking" / "actor.safetensors", folder)
    before = _md5s(folder)
    assert policy_main(["rehash", str(folder)]) == 2
    assert "actor.safetensors: its SHA-256 differs" in capsys.readouterr().err and _md5s(folder) == before


# --------------------------------------------------------------------------- 3. --force and foreign files

_TINY_EVAL = ("trajectory: {hold: 0.1, move: 0.2, distance: 0.1}\ncontrollers:\n  - {name: LQR, kind: lqr}\n"
              "video: {enabled: false}\nheatmaps: {enabled: false}\n")


def test_eval_force_never_deletes_a_file_it_did_not_write(tmp_path, capsys):
    from ewip_bullet.cli.eval import main as eval_main

    config = tmp_path / "tiny.yaml"
    config.write_text(_TINY_EVAL)
    mixed = tmp_path / "mixed"   # earlier results' name, with a thesis beside them
    mixed.mkdir()
    (mixed / "metrics.csv").write_text("controller\nLQR\n")
    (mixed / "thesis.tex").write_text("years of work")
    before = _md5s(mixed)
    assert eval_main(["--config", str(config), "--out", str(mixed), "--force"]) == 2
    assert "not ewip eval results" in capsys.readouterr().err and _md5s(mixed) == before
    out = tmp_path / "r"
    assert eval_main(["--config", str(config), "--out", str(out)]) == 0
    (out / "NOTES.md").write_text("what I saw")
    (out / "figs").mkdir(exist_ok=True)
    (out / "figs" / "mine.png").write_bytes(b"\x89PNG")
    mine = {k: v for k, v in _md5s(out).items() if k in ("NOTES.md", "figs/mine.png")}
    assert eval_main(["--config", str(config), "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert "did not write (NOTES.md, figs/mine.png)" in err and "--force replaces only its own" in err
    assert {k: v for k, v in _md5s(out).items() if k in mine} == mine
    (out / "NOTES.md").unlink()
    shutil.rmtree(out / "figs")
    assert eval_main(["--config", str(config), "--out", str(out), "--force"]) == 0


def test_train_out_refuses_a_folder_of_other_files(tmp_path, capsys):
    cfg = tmp_path / "ppo.yaml"
    cfg.write_text(yaml.safe_dump(_ppo()))
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "thesis.tex").write_text("years of work")
    before = _md5s(notes)
    for extra in ([], ["--resume"]):
        assert train_main([str(cfg), "--out", str(notes), "--no-progress-bar"] + extra) == 2
        assert "not a run folder (no run.json) and holds other files (thesis.tex)" in capsys.readouterr().err
    assert _md5s(notes) == before and sorted(p.name for p in notes.iterdir()) == ["thesis.tex"]


def test_mpc_out_replaces_only_its_own_results_and_only_with_force(tmp_path, capsys):
    from ewip_bullet.cli.mpc import main as mpc_main

    out = tmp_path / "mpc"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    (out / "mpc.png").write_bytes(b"my own figure")    # a file of the name ewip mpc would write
    assert mpc_main(["--controller", "lqr", "--out", str(out)]) == 0
    first = _md5s(out)
    assert mpc_main(["--controller", "lqr", "--out", str(out)]) == 2
    assert "holds earlier results (lqr.npz, lqr.png); pass --force" in capsys.readouterr().err
    assert _md5s(out) == first
    assert mpc_main(["--controller", "mpc", "--out", str(out), "--force"]) == 2
    assert "mpc.png not written by ewip mpc" in capsys.readouterr().err and _md5s(out) == first
    assert mpc_main(["--controller", "lqr", "--out", str(out), "--force"]) == 0
    after = _md5s(out)
    for name in ("thesis.tex", "mpc.png"):
        assert after[name] == first[name]


# --------------------------------------------------------------------------- 4. one writer per folder

def test_a_second_resume_of_a_run_in_use_is_refused(sb3_run, tmp_path, capsys):
    from ewip_bullet.records.folder_lock import lock_folder

    cfg, run = sb3_run
    handed = _copy(run, tmp_path / "run")
    before = _md5s(handed)
    with lock_folder(handed, "ewip train (the first --resume)"):
        assert train_main([str(cfg), "--out", str(handed), "--resume", "--total-timesteps", "96", "--trust-pickle",
                           "--no-progress-bar"]) == 2
    err = capsys.readouterr().err
    assert f"{handed} is in use by ewip train (the first --resume) (pid {os.getpid()}" in err
    assert _md5s(handed) == before


def test_a_second_study_on_one_out_is_refused(tmp_path):
    from ewip_bullet.records.folder_lock import lock_folder
    from ewip_bullet.experiments.study import StudyError, load_study, run_study

    spec = {"seeds": 1, "variants": {"ppo": {"config": str(ROOT / "train" / "configs" / "ppo.yaml")}}}
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    out.mkdir()
    study = load_study(tmp_path / "study.yaml", out)
    with lock_folder(out, "ewip study (the first)"):
        with pytest.raises(StudyError, match=r"out is in use by ewip study \(the first\)"):
            run_study(study, out)
    assert sorted(p.name for p in out.iterdir()) == [LOCK]   # no run started, no summary written


def test_a_second_eval_on_one_out_is_refused_and_the_first_completes(tmp_path, capsys):
    from ewip_bullet.cli.eval import main as eval_main

    slow = tmp_path / "slow.yaml"   # long enough a rollout for the second to start while it runs
    slow.write_text(_TINY_EVAL.replace("move: 0.2", "move: 40.0"))
    out = tmp_path / "r"
    first = subprocess.Popen([sys.executable, "-m", "ewip_bullet.cli", "eval", "--config", str(slow), "--out",
                              str(out)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in first.stdout:   # the lock is held before the first rollout starts
            if "rollout 1/1" in line:
                break
        assert first.poll() is None, "the first eval ended before the second could start"
        assert eval_main(["--config", str(slow), "--out", str(out), "--force"]) == 2
        assert f"{out} is in use by ewip eval --out {out}" in capsys.readouterr().err
        first.stdout.read()
        assert first.wait(timeout=300) == 0
    finally:
        if first.poll() is None:
            first.kill()
    assert (out / "metrics.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []   # no lock left behind
