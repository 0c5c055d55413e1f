"""Climbing the step of ``EWIP-Jump-v0``: per-episode metrics, evaluation over step heights and seeds,
and the grid search that tunes the scripted jump's timing.

An episode **climbs** when the robot did not fall or stall, stands on the upper level at the end and
ends within :data:`ewip_bullet.task.SUCCESS_TOLERANCE` of the goal (the env's ``is_success``). Its
**peak clearance** is the highest the wheel's lowest point rose above the ground under it, and its
**landing |θ|** the largest |θ| in the 0.5 s after the wheel first rested on the upper level.
"""

from __future__ import annotations

import csv
import itertools
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..controllers.jump import JumpController
from ..envs.jump import StepTerrain
from ..robots.ewip.params import EWIPParams
from ..runner import EpisodeLog, run_episode
from ..task import DEFAULT_START, SUCCESS_TOLERANCE

__all__ = ["JUMP_FIELDS", "jump_metrics", "evaluate_jump", "tune_jump", "write_jump_table"]

#: The columns of a jump episode table.
JUMP_FIELDS = ("controller", "seed", "step_height", "edge_x", "success", "fell", "stalled", "on_upper_level",
               "final_x_error", "peak_clearance", "landing_abs_theta", "rms_x_error")


def jump_metrics(log: EpisodeLog, terrain: StepTerrain, params: EWIPParams = EWIPParams()) -> dict[str, Any]:
    """One episode's row (see :data:`JUMP_FIELDS` and the module docstring)."""
    x, z, theta = log.state[:, 0], log.state[:, 1], log.state[:, 2]
    ground = np.where(x >= terrain.edge_x, terrain.height, 0.0)
    clearance = z - params.wheel_radius - ground
    on_upper = (x > terrain.edge_x) & (z > params.wheel_radius + terrain.height - 0.01)
    resting = on_upper & (np.abs(clearance) < 2e-3)
    if resting.any():
        k = int(np.argmax(resting))
        window = log.t <= log.t[k] + 0.5
        landing = float(np.max(np.abs(theta[k:][window[k:]])))
    else:
        landing = math.nan
    stalled = bool(log.info.get("stalled", [False])[-1]) if "stalled" in log.info else False
    final = log.final_x_error
    success = (not log.fell) and (not stalled) and bool(on_upper[-1]) and final <= SUCCESS_TOLERANCE
    return {"controller": log.controller_name, "step_height": terrain.height, "edge_x": terrain.edge_x,
            "success": int(success), "fell": int(log.fell), "stalled": int(stalled),
            "on_upper_level": int(on_upper[-1]), "final_x_error": final,
            "peak_clearance": float(np.max(clearance)), "landing_abs_theta": landing,
            "rms_x_error": log.rms_x_error}


def evaluate_jump(controller_factory: Callable[[StepTerrain], Any], heights: Sequence[float] = (0.02, 0.03, 0.04, 0.05),
                  seeds: Iterable[int] = range(8), edge_x: float = 1.0, start=DEFAULT_START,
                  name: str | None = None) -> list[dict[str, Any]]:
    """Rows of ``controller_factory(terrain)`` on each step height, one episode per seed (its start drawn
    from ``start`` with that seed, as ``env.reset(seed=s)`` draws it)."""
    rows = []
    for h in heights:
        terrain = StepTerrain(height=h, edge_x=edge_x)
        controller = controller_factory(terrain)
        for s in seeds:
            log = run_episode(controller, initial_state=start, seed=int(s), terrain=terrain)
            row = jump_metrics(log, terrain)
            row["seed"] = int(s)
            if name is not None:
                row["controller"] = name
            rows.append(row)
    return rows


def tune_jump(grid: dict[str, Sequence[float]], heights: Sequence[float] = (0.02, 0.03, 0.04, 0.05),
              seeds: Iterable[int] = range(4), **fixed: float) -> list[dict[str, Any]]:
    """Grid search of :class:`~ewip_bullet.controllers.jump.JumpController`'s timing: every combination
    of ``grid`` (parameter → values) over ``heights`` × ``seeds``; rows ``{**params, success_rate,
    mean_peak_clearance}``, best first (success rate, then the lower final error)."""
    seeds = list(seeds)
    names = list(grid)
    out = []
    for values in itertools.product(*(grid[n] for n in names)):
        options = {**fixed, **dict(zip(names, values))}
        rows = evaluate_jump(lambda t, o=options: JumpController(edge_x=t.edge_x, **o), heights, seeds)
        out.append({**options, "success_rate": float(np.mean([r["success"] for r in rows])),
                    "mean_final_x_error": float(np.mean([r["final_x_error"] for r in rows])),
                    "mean_peak_clearance": float(np.mean([r["peak_clearance"] for r in rows]))})
    return sorted(out, key=lambda r: (-r["success_rate"], r["mean_final_x_error"]))


def write_jump_table(rows: Sequence[dict[str, Any]], out: Path) -> str:
    """``jump.csv`` and ``jump.md`` in ``out`` (one row per controller's episode); returns the Markdown."""
    keys = [k for k in JUMP_FIELDS if k != "seed"]
    with open(Path(out) / "jump.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    head = ("| controller | step [cm] | climbed | fell | stalled | final error [m] | peak wheel clearance [cm] "
            "| landing \\|θ\\| [rad] |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        landing = "—" if math.isnan(r["landing_abs_theta"]) else f"{r['landing_abs_theta']:.3f}"
        lines.append(f"| {r['controller']} | {100 * r['step_height']:.1f} | {'yes' if r['success'] else 'no'} "
                     f"| {'yes' if r['fell'] else 'no'} | {'yes' if r['stalled'] else 'no'} | {r['final_x_error']:.3f} "
                     f"| {100 * r['peak_clearance']:.1f} | {landing} |")
    text = "\n".join(lines)
    (Path(out) / "jump.md").write_text(text + "\n")
    return text
