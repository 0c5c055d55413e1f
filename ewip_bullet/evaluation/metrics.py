"""One episode's figures of merit, and the comparison table.

Success, the final error and the settling band are :mod:`ewip_bullet.task`'s definitions.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..robots.ewip.params import EWIPParams
from ..runner import EpisodeLog, run_episode
from ..task import SETTLE_BAND
from ..trajectory import PAPER_TRAJECTORY, Trajectory

__all__ = ["METRIC_COLUMNS", "metrics", "write_metrics", "compare", "markdown_cell"]

METRIC_COLUMNS = (
    ("controller", "controller", "{}"),
    ("rms_x_error", "RMS x error [m]", "{:.4f}"),
    ("max_x_error", "max |x error| [m]", "{:.4f}"),
    ("final_x_error", "final |x − goal| [m]", "{:.4f}"),
    ("max_abs_theta", "max |θ| [rad]", "{:.4f}"),
    ("max_x_dot", "max |ẋ| [m/s]", "{:.3f}"),
    ("settle_time", "settle within 5 cm [s]", "{:.2f}"),
    ("wheel_energy", "∫|τ φ̇| dt [J]", "{:.3f}"),
    ("peak_tau", "peak |τ| [N·m]", "{:.3f}"),
    ("peak_f_in", "peak |F_in| [N]", "{:.3f}"),
    ("smoothness", "mean |Δτ| per step [N·m]", "{:.4f}"),
    ("fell", "fell", "{}"),
    ("success", "success", "{}"),
    ("compute_median_ms", "compute median [ms]", "{:.3f}"),
    ("compute_p99_ms", "compute p99 [ms]", "{:.3f}"),
)


def metrics(log: EpisodeLog) -> dict[str, Any]:
    """The comparison's row for one episode (see :data:`METRIC_COLUMNS`).

    The final error and success are :mod:`ewip_bullet.task`'s (against the run's planned goal, so a
    fall is judged against where the robot should have been)."""
    goal = log.goal if math.isfinite(log.goal) else float(log.reference[-1, 0])
    x, x_dot, phi_dot, theta = log.state[:, 0], log.state[:, 5], log.state[:, 8], log.state[:, 2]
    tau, f_in = log.action[:, 0], log.action[:, 1]
    err = x - log.reference[:, 0]
    outside = np.abs(x - goal) > SETTLE_BAND
    if log.fell or outside[-1]:
        settle = math.nan
    else:
        last_out = np.flatnonzero(outside)
        settle = float(log.t[last_out[-1] + 1]) if len(last_out) else float(log.t[0])
    dt = np.diff(log.t, append=log.t[-1])  # each action holds until the next row
    return {
        "controller": log.controller_name,
        "rms_x_error": log.rms_x_error,
        "max_x_error": float(np.max(np.abs(err))),
        "final_x_error": log.final_x_error,
        "max_abs_theta": float(np.max(np.abs(theta))),
        "max_x_dot": float(np.max(np.abs(x_dot))),
        "settle_time": settle,
        "wheel_energy": float(np.sum(np.abs(tau * phi_dot) * dt)),
        "peak_tau": float(np.max(np.abs(tau))),
        "peak_f_in": float(np.max(np.abs(f_in))),
        "smoothness": float(np.mean(np.abs(np.diff(tau)))) if len(tau) > 1 else 0.0,
        "fell": bool(log.fell),
        "success": log.success,
        "compute_median_ms": float(np.median(log.compute_time) * 1e3),
        "compute_p99_ms": float(np.percentile(log.compute_time, 99) * 1e3),
    }


def markdown_cell(text: Any) -> str:
    """``text`` as a cell of a Markdown pipe table: a literal ``|`` (as in ``max |θ|``) escaped, so that it does not
    end the cell (:func:`ewip_bullet.pages.layout.markdown_table` reads it back)."""
    return str(text).replace("|", "\\|")


def write_metrics(rows: Sequence[dict[str, Any]], out: Path, columns=METRIC_COLUMNS) -> str:
    """Write ``metrics.csv`` and ``metrics.md`` into ``out`` under ``columns`` (key, header, format; NaN shown as
    "—"); returns the Markdown table."""
    keys = [k for k, _, _ in columns]
    with open(out / "metrics.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows([{k: r[k] for k in keys} for r in rows])
    head = "| " + " | ".join(markdown_cell(h) for _, h, _ in columns) + " |"
    lines = [head, "|" + "---|" * len(columns)]
    for r in rows:
        cells = []
        for k, _, fmt in columns:
            v = r[k]
            cells.append("—" if isinstance(v, float) and math.isnan(v) else markdown_cell(fmt.format(v)))
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    (out / "metrics.md").write_text(table + "\n")
    return table


def compare(controllers: Sequence[Any], trajectory: Trajectory = PAPER_TRAJECTORY,
            params: EWIPParams = EWIPParams(), physics_dt: float = 1e-3,
            initial_state: Any = None, duration: float | None = None,
            progress: Callable[[str], None] | None = None, **run_kwargs) -> list[EpisodeLog]:
    """Run each controller from the same start; returns their logs in order (``run_kwargs`` go to
    :func:`~ewip_bullet.runner.run_episode`, e.g. ``terrain=`` for EWIP-Jump-v0's world)."""
    logs = []
    for c in controllers:
        if progress is not None:
            progress(c.name)
        logs.append(run_episode(c, trajectory, params, physics_dt, initial_state=initial_state,
                                duration=duration, **run_kwargs))
    return logs
