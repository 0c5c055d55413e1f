"""Sim-to-sim: every controller of an evaluation config judged in PyBullet and in MuJoCo over the same starts.

    ewip sim2sim --config eval/paper.yaml --starts 8 --out docs/data/sim_to_sim_paper.csv
    ewip sim2sim --config eval/tracking.yaml --starts 2 --held-out 12 --paper --paper-starts 8 \\
        --protocol tracking --out docs/data/sim_to_sim_tracking.csv

The episodes are :func:`ewip_bullet.statistics.episodes.evaluate_controllers`' rows with an ``engine``
column; the table has, per controller and evaluation (the paper trajectory, the held-out references),
each engine's success rate and median RMS x error and their ratio.
"""

from __future__ import annotations

import statistics
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..statistics.episodes import EvalPlan, evaluate_controllers
from ..statistics.tables import EPISODE_FIELDS, write_table

ENGINES = ("pybullet", "mujoco")
FIELDS = ("engine", *EPISODE_FIELDS)
TABLE_FIELDS = ("controller", "evaluation", "episodes", "success_pybullet", "success_mujoco",
                "median_rms_pybullet", "median_rms_mujoco", "rms_ratio", "falls_pybullet", "falls_mujoco")


def evaluate_engines(config: str | Path, plan: EvalPlan, engines: tuple[str, ...] = ENGINES) -> list[dict[str, Any]]:
    """Episode rows of every controller of ``config`` in each engine (same starts, same references)."""
    rows = []
    for engine in engines:
        rows += [{"engine": engine, **r} for r in evaluate_controllers(config, replace(plan, backend=engine))]
    return rows


def engine_table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per controller and evaluation: success, median RMS and falls in each engine."""
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault((r["variant"], r["evaluation"]), {}).setdefault(r["engine"], []).append(r)
    out = []
    for (controller, evaluation), by in groups.items():
        if set(by) != set(ENGINES):
            raise ValueError(f"{controller} / {evaluation}: episodes of {sorted(by)} only; the table needs both engines")
        n = {e: len(v) for e, v in by.items()}
        if n["pybullet"] != n["mujoco"]:
            raise ValueError(f"{controller} / {evaluation}: {n} episodes: the engines must share their starts")
        row: dict[str, Any] = {"controller": controller, "evaluation": evaluation, "episodes": n["pybullet"]}
        for e, v in by.items():
            row[f"success_{e}"] = sum(int(x["success"]) for x in v) / len(v)
            row[f"median_rms_{e}"] = statistics.median(float(x["rms_x_error"]) for x in v)
            row[f"falls_{e}"] = sum(int(x["fell"]) for x in v)
        row["rms_ratio"] = row["median_rms_mujoco"] / row["median_rms_pybullet"] if row["median_rms_pybullet"] else float("nan")
        out.append(row)
    return out


def markdown(table: list[dict[str, Any]]) -> str:
    lines = ["| controller | evaluation | episodes | success PyBullet | success MuJoCo | median RMS x error PyBullet [m] "
             "| median RMS x error MuJoCo [m] | RMS MuJoCo / PyBullet | falls PyBullet | falls MuJoCo |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        lines.append(f"| {r['controller']} | {r['evaluation']} | {r['episodes']} | {r['success_pybullet']:.2f} | "
                     f"{r['success_mujoco']:.2f} | {r['median_rms_pybullet']:.4f} | {r['median_rms_mujoco']:.4f} | "
                     f"{r['rms_ratio']:.2f} | {r['falls_pybullet']} | {r['falls_mujoco']} |")
    return "\n".join(lines)


def sim_to_sim(config: str | Path, plan: EvalPlan, out: str | Path) -> str:
    """Evaluate in both engines; write the episodes (``out``), the table beside it (``*_table.csv``, ``.md``)."""
    out = Path(out)
    rows = evaluate_engines(config, plan)
    write_table(rows, out, FIELDS)
    table = engine_table(rows)
    write_table(table, out.with_name(out.stem + "_table.csv"), TABLE_FIELDS)
    text = markdown(table)
    out.with_name(out.stem + "_table.md").write_text(text + "\n")
    return text
