"""A run folder's record, for either learner: which folders ``--out`` may be, opening a run (or resuming
it: the checks, the checkpoint, the logs trimmed to it) and closing it (``run.json``'s final status).

See :mod:`ewip_bullet.training.trainer` for the folder's layout.
"""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..controllers.policy import pickle_refused, trusted
from ..records.folder_lock import LOCK_NAME
from .checkpoint import latest_checkpoint
from .config import ConfigError, TrainConfig
from .env_factory import env_info as read_env_info
from .runlog import truncate_csv
from .runstate import RunState, write_json_atomic

#: What other tools put in a run folder before its run starts: a study's or a tune trial's log and lock.
_BEFORE_THE_RUN = ("study.log", "tune.log", ".tune.lock", LOCK_NAME)


def git_commit(where: str | Path = ".") -> str:
    """HEAD of the git checkout holding ``where`` (the config file; ``+dirty`` when tracked files
    changed), or ``"unknown"`` outside one."""
    folder = Path(where).resolve()
    folder = folder if folder.is_dir() else folder.parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=folder,
                               capture_output=True, text=True).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def code_commit(config_path: str | Path) -> str:
    """The commit of the code that trains: the checkout holding this package (an editable install or a
    worktree), else the one holding the config. A study's run folders may live outside any checkout."""
    here = git_commit(Path(__file__).resolve().parent)
    return here if here != "unknown" else git_commit(config_path)


def now() -> str:
    """The current UTC time, as ``run.json`` records it."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def load_json(path: Path) -> dict[str, Any]:
    """A JSON file's object, or ``{}`` where the file does not exist."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        return {}


def check_run_folder(out: Path, config_path: str | Path) -> None:
    """``--out`` must be a new or empty folder, a run folder (``run.json``), or one holding only what a study
    or a tune puts there before its run starts (the config trained among it): never a folder of other files."""
    if not out.exists():
        return
    if not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a run folder")
    if (out / "run.json").exists():
        return
    own = set(_BEFORE_THE_RUN)
    if Path(config_path).resolve().parent == out.resolve():
        own.add(Path(config_path).name)
    others = sorted(p.name for p in out.iterdir() if p.name not in own)
    if others:
        raise ConfigError(f"--out {out} is not a run folder (no run.json) and holds other files "
                          f"({', '.join(others[:5])}{', ...' if len(others) > 5 else ''}); give a new or empty folder")


@dataclass
class OpenedRun:
    """What :func:`open_run` found and wrote: ``run.json``'s contents (``meta``), the counters carried across
    checkpoints (``state``), the checkpoint resumed (or None), its env steps, the segment number (one per
    start or resume) and the env's control period, history length and sizes (``env_info``)."""

    meta: dict[str, Any]
    state: RunState
    ckpt: Path | None
    done_steps: int
    segment: int
    env_info: dict[str, Any]


def _check_resume(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path) -> None:
    """A resume must give the run's config and seed."""
    recorded = load_json(out / "run.json")
    before = recorded.get("config")
    if before is not None and before != cfg.to_dict():
        raise ConfigError(f"--resume {out}: the run was trained from another config than {config_path} "
                          f"(compare {out / 'config.yaml'}); resume it with that one or choose another --out")
    if recorded.get("seed") is not None and int(recorded["seed"]) != int(seed):
        raise ConfigError(f"--resume {out}: the run was trained with --seed {recorded['seed']}, not {seed}; "
                          f"resume it with --seed {recorded['seed']} or choose another --out")


def _resume_from(out: Path, ckpt: Path | None) -> tuple[dict[str, Any], RunState, int, int]:
    """``(meta, state, done_steps, segment)`` of the run resumed from ``ckpt``; the logs written after it are
    trimmed (that work is redone). With no checkpoint: a new run, its old logs removed."""
    if ckpt is None:
        for name in ("episodes.csv", "evaluations.csv"):
            (out / name).unlink(missing_ok=True)
        return {}, RunState(), 0, 1
    meta = load_json(out / "run.json")
    st = load_json(ckpt / "state.json")
    state = RunState.from_dict(st)
    done_steps = int(st["num_timesteps"])
    truncate_csv(out / "episodes.csv", lambda r: int(r["episode"]) <= state.episodes)
    truncate_csv(out / "evaluations.csv", lambda r: int(r["timesteps"]) <= done_steps)
    print(f"[resume] from {ckpt.name}: {done_steps} steps, {state.episodes} episodes, "
          f"{state.wall_s / 60:.1f} min", flush=True)
    return meta, state, done_steps, len(meta.get("segments", [])) + 1


def open_run(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, resume: bool,
             trust_pickle: bool = False) -> OpenedRun:
    """Start or resume the run folder ``out`` (either learner): find the checkpoint to resume, trim the
    logs written after it, write ``run.json`` (status ``running``) and ``config.yaml``. A resume must give
    the run's config and seed, and a Stable-Baselines3 checkpoint (a pickle) is resumed only when trusted;
    all checked before anything in the folder changes."""
    if not resume and (out / "run.json").exists():
        raise FileExistsError(f"{out} already holds a run; use --resume to continue it or choose another --out")
    if resume and (out / "run.json").exists():
        _check_resume(cfg, config_path, seed, out)
    try:  # the env's own checks of env_kwargs, before the run folder exists
        env_info = read_env_info(cfg.env_id, cfg.env_kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{config_path}: {cfg.algo}: env_kwargs: {err}") from None
    ckpt = latest_checkpoint(out) if resume else None
    if ckpt is not None and (ckpt / "model.zip").exists() and not trusted(trust_pickle):
        raise pickle_refused(ckpt / "model.zip", " to resume a Stable-Baselines3 run (its optimiser and counters)")
    out.mkdir(parents=True, exist_ok=True)
    if resume and ckpt is None:
        print(f"[resume] no checkpoint in {out}: starting a new run", flush=True)
    meta, state, done_steps, segment = _resume_from(out, ckpt) if resume else ({}, RunState(), 0, 1)

    meta.update({
        "variant": meta.get("variant", Path(config_path).stem), "algo": cfg.algo, "learner": cfg.learner,
        "config_path": str(config_path), "config": cfg.to_dict(), "env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs,
        "env": env_info, "seed": int(seed), "n_envs": cfg.n_envs, "n_timesteps": cfg.n_timesteps,
        "git_commit": meta.get("git_commit", code_commit(config_path)), "python": sys.version.split()[0],
        "started": meta.get("started", now()), "status": "running",
    })
    meta.setdefault("segments", []).append({"started": now(), "from_steps": done_steps,
                                            "git_commit": code_commit(config_path)})
    meta.update({"num_timesteps": done_steps, "episodes": state.episodes, "wall_s": state.wall_s})
    write_json_atomic(out / "run.json", meta)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return OpenedRun(meta, state, ckpt, done_steps, segment, env_info)


def close_run(out: Path, meta: dict[str, Any], state: RunState, num_timesteps: int, status: str) -> None:
    """Write the run's final ``run.json`` (either learner)."""
    meta.update({"num_timesteps": int(num_timesteps), "episodes": state.episodes, "wall_s": state.wall_s,
                 "ended": now(), "status": status, "first_success": state.first_success,
                 "best_eval": state.best_eval, "best_success": state.best_success})
    meta["segments"][-1].update({"ended": now(), "to_steps": int(num_timesteps)})
    write_json_atomic(out / "run.json", meta)
