"""What a training run carries across checkpoints (:class:`RunState`), and atomic JSON writes.

Its own module so that the callbacks and the checkpoints both use it without importing each other.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunState", "write_json_atomic"]


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file and ``os.replace`` (never half-written)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=False, default=_json_default)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return repr(o)


class RunState:
    """Counters shared by the callbacks and saved in every checkpoint."""

    def __init__(self, wall_before: float = 0.0, episodes: int = 0) -> None:
        self.wall_before = float(wall_before)   # wall-clock seconds of earlier segments (before --resume)
        self.t_start = time.monotonic()
        self.episodes = int(episodes)
        self.first_success: dict[str, Any] | None = None
        self.best_eval: dict[str, Any] | None = None
        self.best_success: dict[str, Any] | None = None

    @property
    def wall_s(self) -> float:
        return self.wall_before + (time.monotonic() - self.t_start)

    def to_dict(self) -> dict[str, Any]:
        return {"wall_s": self.wall_s, "episodes": self.episodes, "first_success": self.first_success,
                "best_eval": self.best_eval, "best_success": self.best_success}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunState":
        s = cls(d.get("wall_s", 0.0), d.get("episodes", 0))
        s.first_success, s.best_eval, s.best_success = d.get("first_success"), d.get("best_eval"), d.get("best_success")
        return s
