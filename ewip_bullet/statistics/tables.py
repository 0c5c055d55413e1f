"""Episode tables on disk: their columns, reading them checked as data (through :mod:`ewip_bullet.records.csvtable`),
and atomic writing."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

from ..records.csvtable import read_table
from ..task import SUCCESS_TOLERANCE

EPISODE_FIELDS = ("protocol", "config", "variant", "seed", "episode", "evaluation", "reference", "rms_x_error",
                  "final_x_error", "success", "fell", "energy", "smoothness", "max_abs_theta_final_hold",
                  "abs_theta_last_second", "max_x_dot", "settle_time")


#: Columns an episode table may lack (tables written before they existed): their value when absent.
OPTIONAL_FIELDS = {"evaluation": None, "abs_theta_last_second": "nan"}


#: What an episode was evaluated on (the ``evaluation`` column): the paper trajectory, held-out references
#: of the tracking protocol, or a robustness scenario's name (on the paper trajectory).
PAPER_EVALUATION, HELD_OUT_EVALUATION = "paper_trajectory", "held_out"


def read_episodes(paths: Iterable[str | Path]) -> list[dict[str, str]]:
    rows: list[dict[str, str]] = []
    seen: dict[tuple, str] = {}  # across the tables: an episode read twice would count twice
    for path in paths:
        path = Path(path)
        header, table = read_table(path, "episode table")
        missing = set(EPISODE_FIELDS) - set(header) - set(OPTIONAL_FIELDS)
        if missing:
            raise ValueError(f"{path}: missing column(s) {sorted(missing)}")
        if not table:
            raise ValueError(f"{path}: no episodes (a header only)")
        for line, r in table:
            for key, default in OPTIONAL_FIELDS.items():
                if r.get(key) in (None, ""):
                    r[key] = default if default is not None else evaluation_of(r["reference"])
            _check_episode_row(r, f"{path}, line {line}")
            key = tuple(r[k] for k in ("protocol", "config", "variant", "seed", "evaluation", "reference", "episode"))
            if key in seen:
                raise ValueError(f"{path}, line {line}: the same episode as {seen[key]} "
                                 f"(protocol, config, variant, seed, evaluation, reference, episode = {key})")
            seen[key] = f"{path}, line {line}"
            rows.append(r)
    return rows


def _check_episode_row(r: dict[str, str], where: str) -> None:
    """An episode row's values as data: 0/1 flags, finite non-negative errors and energies, an integer seed."""
    def num(key: str, allow_nan: bool = False) -> float:
        try:
            v = float(r[key])
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {key} must be a number, got {r[key]!r}") from None
        if math.isnan(v) and allow_nan:
            return v
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{where}: {key} must be finite and >= 0, got {r[key]!r}")
        return v

    for key in ("success", "fell"):
        if r[key] not in ("0", "1"):
            raise ValueError(f"{where}: {key} must be 0 or 1, got {r[key]!r}")
    if r["success"] == "1" and r["fell"] == "1":
        raise ValueError(f"{where}: success 1 with fell 1: an episode that fell is no success")
    for key in ("rms_x_error", "final_x_error", "energy", "smoothness"):
        num(key)
    # A success ends within the tolerance (task.is_success); a failure may have other causes (the jump's
    # upper level), so only this direction is checked.
    if r["success"] == "1" and float(r["final_x_error"]) > SUCCESS_TOLERANCE:
        raise ValueError(f"{where}: success 1 with final_x_error {r['final_x_error']} m: a success ends within "
                         f"{SUCCESS_TOLERANCE} m of the goal")
    for key in ("max_abs_theta_final_hold", "abs_theta_last_second", "max_x_dot", "settle_time"):
        num(key, allow_nan=True)  # nan: not defined for that episode (it fell, or never settled)
    if r["seed"] != "all":
        try:
            int(r["seed"])
        except ValueError:
            raise ValueError(f"{where}: seed must be an integer, got {r['seed']!r}") from None


def evaluation_of(reference: str) -> str:
    """The evaluation an episode row's ``reference`` belongs to: the held-out references or the paper trajectory."""
    return HELD_OUT_EVALUATION if reference.startswith("held_out") else PAPER_EVALUATION


def write_table(rows: Sequence[dict[str, Any]], path: Path, fields: Sequence[str]) -> None:
    """Write a CSV through a temporary file and a rename: a crash leaves the old table whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items() if k in fields})
    os.replace(tmp, path)
