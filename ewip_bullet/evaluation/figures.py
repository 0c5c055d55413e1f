"""The paper's figures: Figs. 7–9 (states, torque, rotational power) and Figs. 10–11 (torque maps)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..media.plotting import pyplot, save_figure
from ..robots.ewip.params import EWIPParams
from ..runner import EpisodeLog
from ..task import rest_state
from .config import EvalConfig, HeatmapSpec

__all__ = ["plot_paper_figures", "torque_grid", "torque_heatmaps", "map_similarity", "write_similarity"]

def plot_paper_figures(logs: Sequence[EpisodeLog], out: Path) -> list[Path]:
    """Fig. 7 (states), Fig. 8 (torque) and Fig. 9 (rotational power τ φ̇) as PNGs."""
    plt = pyplot()
    paths = []
    ref = max(logs, key=len)
    # Fig. 7: x with the reference, ẋ, θ, θ̇, l.
    rows = [(0, "x [m]"), (5, "ẋ [m/s]"), (2, "θ [rad]"), (7, "θ̇ [rad/s]"), (4, "l [m]")]
    fig, axes = plt.subplots(len(rows), 1, figsize=(10, 12), sharex=True)
    for ax, (i, label) in zip(axes, rows):
        for log in logs:
            ax.plot(log.t, log.state[:, i], lw=1.2, label=log.controller_name)
        if i == 0:
            ax.plot(ref.t, ref.reference[:, 0], "k--", lw=1.0, label="reference")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=4, fontsize=8)
    axes[0].set_title("Fig. 7 — state variables")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    paths.append(save_figure(fig, out / "fig7_states.png"))

    for number, title, ylabel, name, series in (
        (8, "torque input", "τ [N·m]", "fig8_torque.png", lambda lg: lg.action[:, 0]),
        (9, "rotational power P = τ φ̇", "P [W]", "fig9_power.png", lambda lg: lg.action[:, 0] * lg.state[:, 8]),
    ):
        fig, ax = plt.subplots(figsize=(10, 4))
        for log in logs:
            ax.plot(log.t, series(log), lw=1.0, label=log.controller_name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"Fig. {number} — {title}")
        ax.grid(alpha=0.3)
        ax.legend(ncol=3, fontsize=8)
        fig.tight_layout()
        paths.append(save_figure(fig, out / name))
    return paths


def torque_grid(controller: Any, axis_a: tuple[int, np.ndarray], axis_b: tuple[int, np.ndarray],
                params: EWIPParams = EWIPParams()) -> np.ndarray:
    """The controller's first torque command from rest states varied along two state indices.

    Returns an array ``(len(b), len(a))``: row j, column i is τ for state[a] = a_i, state[b] = b_j
    at t = 0 (a fresh :meth:`~Controller.reset` before each).
    """
    (ia, va), (ib, vb) = axis_a, axis_b
    out = np.empty((len(vb), len(va)))
    base = rest_state(params)
    for j, b in enumerate(vb):
        for i, a in enumerate(va):
            s = base.copy()
            s[ia], s[ib] = a, b
            if ia == 0 or ib == 0:
                s[3] = s[0] / params.wheel_radius  # keep φ consistent with rolling
            controller.reset()
            out[j, i] = float(np.clip(controller.act(s, 0.0)[0], -params.tau_max, params.tau_max))
    return out


def torque_heatmaps(controllers: Sequence[Any], spec: HeatmapSpec, out: Path,
                    params: EWIPParams = EWIPParams(), reference: int | None = None) -> tuple[list[Path], list[dict[str, Any]]]:
    """Figs. 10–11: torque response over x × θ and θ̇ × θ initial conditions, one panel per controller.

    Returns the figure paths and, for each map, its :func:`map_similarity` to the map of
    ``controllers[reference]`` (the MPC's, to test the paper's "has closely converged to an MPC")."""
    plt = pyplot()
    theta = np.linspace(*spec.theta_range, spec.grid)
    grids = {
        10: ("x", 0, np.linspace(*spec.x_range, spec.grid), "x₀ [m]", "fig10_torque_x_theta.png"),
        11: ("θ̇", 7, np.linspace(*spec.theta_dot_range, spec.grid), "θ̇₀ [rad/s]", "fig11_torque_thetadot_theta.png"),
    }
    paths, scores = [], []
    for number, (label, index, values, ylabel, name) in grids.items():
        maps = [torque_grid(c, (2, theta), (index, values), params) for c in controllers]
        if reference is not None:
            for c, m in zip(controllers, maps):
                if c is not controllers[reference]:
                    scores.append({"figure": number, "controller": c.name, "reference": controllers[reference].name,
                                   **map_similarity(m, maps[reference])})
        vmax = max(float(np.max(np.abs(m))) for m in maps) or 1.0
        fig, axes = plt.subplots(1, len(controllers), figsize=(5.5 * len(controllers), 4.5), squeeze=False)
        for ax, c, m in zip(axes[0], controllers, maps):
            im = ax.imshow(m, origin="lower", aspect="auto", cmap="coolwarm", vmin=-vmax, vmax=vmax,
                           extent=(theta[0], theta[-1], values[0], values[-1]))
            ax.set_xlabel("θ₀ [rad]")
            ax.set_ylabel(ylabel)
            ax.set_title(c.name)
            fig.colorbar(im, ax=ax, label="τ [N·m]")
        fig.suptitle(f"Fig. {number} — first torque command over {label} vs θ initial conditions")
        fig.tight_layout()
        paths.append(save_figure(fig, out / name))
    return paths, scores


def map_similarity(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """How alike two torque maps are: Pearson correlation over the grid and the RMS difference [N·m]."""
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"map_similarity: the maps differ in size ({a.size} vs {b.size})")
    spread = float(np.std(a) * np.std(b))
    corr = float(np.mean((a - a.mean()) * (b - b.mean())) / spread) if spread > 0 else math.nan
    return {"correlation": corr, "rms_difference": float(np.sqrt(np.mean((a - b) ** 2)))}


def write_similarity(scores: Sequence[dict[str, Any]], out: Path) -> str:
    """Write ``torque_map_similarity.csv`` / ``.md``; returns the Markdown table."""
    keys = ["figure", "controller", "reference", "correlation", "rms_difference"]
    with open(out / "torque_map_similarity.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(scores)
    lines = ["| figure | controller | against | correlation | RMS difference [N·m] |", "|---|---|---|---|---|"]
    lines += [f"| {s['figure']} | {s['controller']} | {s['reference']} | {s['correlation']:.3f} | "
              f"{s['rms_difference']:.4f} |" for s in scores]
    table = "\n".join(lines)
    (out / "torque_map_similarity.md").write_text(table + "\n")
    return table


def heatmap_lineup(config: EvalConfig, controllers: Sequence[Any], rows: Sequence[dict[str, Any]]
                   ) -> tuple[list[Any], int | None]:
    """The controllers of Figs. 10–11 and the index of the reference map among them (``None``: none).

    The config's ``heatmaps.controllers`` by name, else the best policy of this run (lowest RMS x error
    among those that did not fall); beside them the MPC as the paper ran it (``kind: mpc`` with
    ``preview: false``), else the first MPC, as the reference. Chosen by the config's controller
    kinds, as the YAML declares them."""
    specs = list(config.controllers)
    if config.heatmaps.controllers:
        chosen = [c for c in controllers if c.name in config.heatmaps.controllers]
    else:
        policies = [(r, c) for s, r, c in zip(specs, rows, controllers) if s.kind == "policy" and not r["fell"]]
        chosen = [min(policies, key=lambda rc: rc[0]["rms_x_error"])[1]] if policies else []
    mpcs = [(s, c) for s, c in zip(specs, controllers) if s.kind == "mpc"]
    paper_mpc = [c for s, c in mpcs if s.options.get("preview") is False]
    reference = paper_mpc[0] if paper_mpc else (mpcs[0][1] if mpcs else None)
    if reference is None:
        return chosen, None
    lineup = [c for c in chosen if c is not reference] + [reference]
    return lineup, len(lineup) - 1
