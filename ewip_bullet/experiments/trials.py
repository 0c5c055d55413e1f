"""The trials table of ``ewip tune`` (``DIR/trials.csv``): one row per trial, its settings, every
intermediate score, its judgement and status; rewritten after every result, so that a tune resumes from it."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

from .space import TuneError

__all__ = ["TRIAL_FIELDS", "ENDED", "read_trials", "write_trials", "TrialTable"]

TRIAL_FIELDS = ("variant", "trial", "status", "run_dir", "env_steps", "score", "success", "rms_x_error",
                "judged", "minutes", "settings", "results")
#: The statuses of a trial that needs no more work.
ENDED = ("complete", "pruned", "error")


def read_trials(path: Path) -> list[dict[str, Any]]:
    """The rows of a trials table (``DIR/trials.csv`` or a committed copy), typed."""
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != TRIAL_FIELDS:
            raise TuneError(f"{path}: not a trials table (columns {reader.fieldnames}, expected {list(TRIAL_FIELDS)})")
        rows = []
        for line, row in enumerate(reader, start=2):
            try:
                row["trial"] = int(row["trial"])
                row["settings"] = json.loads(row["settings"])
                row["results"] = [tuple(r) for r in json.loads(row["results"] or "[]")]
                for k in ("env_steps",):
                    row[k] = int(row[k]) if row[k] else 0
                for k in ("score", "success", "rms_x_error", "minutes"):
                    row[k] = float(row[k]) if row[k] not in ("", None) else None
                row["judged"] = row["judged"] in ("1", "True", "true")
            except (ValueError, TypeError) as err:
                raise TuneError(f"{path}: line {line}: {err}") from None
            if row["status"] not in (*ENDED, "running"):
                raise TuneError(f"{path}: line {line}: status {row['status']!r} is not one of {(*ENDED, 'running')}")
            rows.append(row)
    return rows


def write_trials(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=TRIAL_FIELDS)
        w.writeheader()
        for r in sorted(rows, key=lambda r: (r["variant"], r["trial"])):
            w.writerow({**r, "settings": json.dumps(r["settings"], sort_keys=True),
                        "results": json.dumps([list(x) for x in r["results"]]),
                        "judged": int(bool(r["judged"])),
                        **{k: ("" if r[k] is None else (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]))
                           for k in ("score", "success", "rms_x_error", "minutes")}})
    os.replace(tmp, path)


class TrialTable:
    """The trials table of a tune folder, kept in memory and rewritten after every change."""

    def __init__(self, path: Path, rows: list[dict[str, Any]]) -> None:
        self.path, self.rows = path, rows

    def of(self, variant: str) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["variant"] == variant]

    def upsert(self, row: dict[str, Any]) -> None:
        for i, r in enumerate(self.rows):
            if r["variant"] == row["variant"] and r["trial"] == row["trial"]:
                self.rows[i] = row
                break
        else:
            self.rows.append(row)
        write_trials(self.path, self.rows)
