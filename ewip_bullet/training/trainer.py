"""``ewip train``'s entry: one training run of a config, by its learner (Stable-Baselines3, :mod:`.sb3`, or
the jitted one, :mod:`.jax.trainer`), in the run harness (:mod:`.harness`) that both share.

Run folder layout::

    run.json              config, git commit, seed, steps, episodes, wall-clock, status
    summary.json / .md    the paper's Table 2 columns (sample time, episodes, mean max reward) and more
    config.yaml           the config as given
    episodes.csv          one row per training episode (return, length, tracking error, reward terms)
    evaluations.csv       one row per evaluation on the paper trajectory
    logs/segment_<k>/     SB3 progress.csv + TensorBoard events (one segment per start/resume)
    checkpoints/          atomic checkpoints (see checkpoint.py), latest.json
    best_model/ first_success/ best_success/ final_model/   model.zip (+ normalization.json) and the actor as a
                          data-only policy (policy.json, actor.safetensors, policy.onnx)
    .lock                 held while a process trains the run (one writer per run folder)

Nothing here unpickles a file unless the caller opts in (``trust_pickle``, ``EWIP_TRUST_PICKLE=1``): only
resuming a Stable-Baselines3 run needs it (its checkpoint's ``model.zip`` holds cloudpickled entries), and
runs written before the normalisation statistics were kept as data.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from ..controllers.policy import PickleRefusedError
from ..records.folder_lock import LOCK_NAME, lock_folder
from .config import ConfigError, load_config
from .harness import RunOptions
from .runfolder import check_run_folder


def train(config_path: str | Path, seed: int, out: str | Path, n_envs: int | None = None,
          total_timesteps: int | None = None, resume: bool = False, progress_bar: bool | None = None,
          max_minutes: float | None = None, verbose: int = 1,
          stop_on_success: bool | None = None, init_from: str | Path | None = None,
          trust_pickle: bool = False) -> dict[str, Any]:
    """Train one variant; returns the run summary. See the module docstring for the outputs.

    A config with ``learner: jax`` trains with the jitted learner (:mod:`ewip_bullet.training.jax`)
    into the same run folder layout. One process at a time trains a run folder (its ``.lock``);
    ``trust_pickle`` allows resuming a Stable-Baselines3 checkpoint and reading an older run's pickles."""
    cfg = load_config(config_path)
    if n_envs is not None:
        cfg.n_envs = int(n_envs)
    if total_timesteps is not None:
        cfg.n_timesteps = int(total_timesteps)
    if stop_on_success is not None:
        cfg.stop_on_success = bool(stop_on_success)
    options = RunOptions(resume=resume, init_from=init_from, trust_pickle=trust_pickle, max_minutes=max_minutes,
                         verbose=verbose, progress_bar=progress_bar)
    out = Path(out)
    check_run_folder(out, config_path)
    fresh = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    lock = lock_folder(out, f"ewip train {out}")
    try:
        # Each learner's module imports its own heavy library (jax; torch and Stable-Baselines3) only here.
        if cfg.learner == "jax":
            from .jax.trainer import train_jax as train_with
        else:
            from .sb3 import train_sb3 as train_with
        return train_with(cfg, config_path, seed, out, options)
    except (ConfigError, PickleRefusedError):
        if fresh:  # no half-made run folder: a corrected rerun must not need --resume
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        lock.release()
        if fresh and out.is_dir() and [p.name for p in out.iterdir()] == [LOCK_NAME]:
            shutil.rmtree(out, ignore_errors=True)
