"""Atomic checkpoints: everything a run needs to continue after ``kill -9``.

A checkpoint is a folder ``checkpoints/step_<N>/`` holding

* ``model.zip`` — the SB3 model (weights, optimiser states, counters; :mod:`.sb3`), or ``learner.npz`` — the
  jitted learner's state (:mod:`.jax.trainer`);
* ``replay_buffer.npz`` — the filled part of the replay buffer (off-policy only);
* ``normalization.json`` — the observation/return normalisation statistics (if used), as data
  (:mod:`.normstats`; checkpoints of older runs hold SB3's pickled ``vecnormalize.pkl``);
* ``state.json`` — env steps, episodes, wall-clock time, best evaluations.

It is written as ``step_<N>.tmp/`` and renamed into place only when complete, and
``checkpoints/latest.json`` (replaced atomically with ``os.replace``) names the
newest complete one; a kill at any moment leaves the previous checkpoint usable.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .runstate import RunState, write_json_atomic

_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def replace_folder(folder: Path, write_files: Callable[[Path], None]) -> Path:
    """Write ``folder`` whole or not at all: ``write_files`` fills ``<folder>.tmp``, which then takes
    ``folder``'s place (a saved model, either learner)."""
    folder = Path(folder)
    tmp = folder.with_name(folder.name + ".tmp")
    old = folder.with_name(folder.name + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    write_files(tmp)
    if folder.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(folder, old)
    os.replace(tmp, folder)
    shutil.rmtree(old, ignore_errors=True)
    return folder


def save_replay_buffer(buffer, path: Path) -> None:
    """Save the filled rows of an SB3 ``ReplayBuffer`` (uncompressed ``.npz``)."""
    size = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {k: getattr(buffer, k)[:size] for k in _BUFFER_ARRAYS if getattr(buffer, k, None) is not None}
    with open(path, "wb") as f:
        np.savez(f, pos=np.int64(buffer.pos), full=np.bool_(buffer.full), **arrays)
        f.flush()
        os.fsync(f.fileno())


def load_replay_buffer(buffer, path: Path) -> None:
    """Fill an SB3 ``ReplayBuffer`` (same size and shapes) from :func:`save_replay_buffer`'s file."""
    with np.load(path) as data:
        for k in _BUFFER_ARRAYS:
            if k in data and getattr(buffer, k, None) is not None:
                arr = data[k]
                target = getattr(buffer, k)
                if arr.shape[1:] != target.shape[1:]:
                    raise ValueError(f"replay buffer {k}: saved shape {arr.shape[1:]} != model's {target.shape[1:]}")
                target[: len(arr)] = arr
        buffer.pos = int(data["pos"])
        buffer.full = bool(data["full"])


def write_checkpoint(run_dir: Path, steps: int, state: RunState, write_files: Callable[[Path], None],
                     keep: int = 2, extra: dict[str, Any] | None = None) -> Path:
    """Write ``checkpoints/step_<steps>/`` atomically, for either learner: ``write_files(folder)`` writes the
    model's files, then ``state.json`` (counters, best evaluations, the files' manifest) is added, the
    folder renamed into place, ``latest.json`` replaced, and all but the ``keep`` newest removed."""
    ckdir = Path(run_dir) / "checkpoints"
    ckdir.mkdir(parents=True, exist_ok=True)
    name = f"step_{int(steps):010d}"
    final, tmp = ckdir / name, ckdir / (name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    write_files(tmp)
    write_json_atomic(tmp / "state.json", {"num_timesteps": int(steps), **state.to_dict(), **(extra or {}),
                                           "files": manifest(tmp)})
    _fsync_dir(tmp)
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    _fsync_dir(ckdir)
    write_json_atomic(ckdir / "latest.json", {"checkpoint": name, "num_timesteps": int(steps)})
    _fsync_dir(ckdir)
    complete = sorted(p for p in ckdir.glob("step_*") if p.is_dir() and not p.name.endswith(".tmp"))
    for p in complete[:-keep]:
        if p != final:
            shutil.rmtree(p, ignore_errors=True)
    for p in ckdir.glob("step_*.tmp"):
        shutil.rmtree(p, ignore_errors=True)
    return final


def manifest(folder: Path) -> dict[str, dict[str, Any]]:
    """Size and SHA-256 of each file in a checkpoint folder (recorded in its ``state.json``)."""
    return {p.name: {"bytes": p.stat().st_size, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
            for p in sorted(Path(folder).iterdir()) if p.is_file() and p.name != "state.json"}


def _intact(path: Path) -> bool:
    """Whether a checkpoint folder's files read back whole (a disk filling up or a copy cut short can
    leave a renamed folder with a truncated file): against the manifest its ``state.json`` records, or,
    for older checkpoints, by reading the archives."""
    try:
        state = json.loads((path / "state.json").read_text())
        state["num_timesteps"]
        if "files" in state:
            return manifest(path) == state["files"]
        if (path / "model.zip").exists():
            with zipfile.ZipFile(path / "model.zip") as z:
                if z.testzip() is not None:
                    return False
        elif (path / "learner.npz").exists():
            with np.load(path / "learner.npz") as data:
                for k in data.files:
                    data[k]
        else:
            return False
        if (path / "replay_buffer.npz").exists():
            with zipfile.ZipFile(path / "replay_buffer.npz") as z:
                if z.testzip() is not None:
                    return False
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return False
    return True


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest intact checkpoint of a run, or None. When the newest is damaged, the one before it is
    used, and it says so."""
    ckdir = Path(run_dir) / "checkpoints"
    try:
        name = json.loads((ckdir / "latest.json").read_text())["checkpoint"]
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        name = None
    candidates = sorted((p for p in ckdir.glob("step_*") if p.is_dir() and not p.name.endswith(".tmp")),
                        reverse=True) if ckdir.is_dir() else []
    if name is not None:  # latest.json's first, then the others newest first
        candidates = sorted(candidates, key=lambda p: p.name != name)
    for path in candidates:
        if _intact(path):
            if path.name != name and name is not None:
                print(f"[resume] checkpoint {name} is damaged or missing: falling back to {path.name}", flush=True)
            return path
        print(f"[resume] checkpoint {path.name} is damaged: skipping it", flush=True)
    return None
