"""Headless matplotlib for every figure the package writes."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..runner import EpisodeLog


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed on training servers)."""
    import matplotlib  # on first use: ~1 s, and the backend must be chosen before pyplot is imported

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after use("Agg"), as matplotlib requires

    return plt


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as ``path`` (folders created), close it, and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def plot_log(log: "EpisodeLog", path: str | Path, title: str | None = None) -> Path:
    """PNG of x (reference dashed), ẋ, θ (with the ±π/6 bound) and τ against time."""
    plt = pyplot()

    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    axes[0].plot(log.t, log.state[:, 0], label="x")
    axes[0].plot(log.t, log.reference[:, 0], "k--", label="x_ref")
    axes[0].set_ylabel("x [m]")
    axes[0].legend(loc="upper left")
    axes[1].plot(log.t, log.state[:, 5])
    axes[1].set_ylabel("ẋ [m/s]")
    axes[2].plot(log.t, log.state[:, 2])
    for sign in (-1, 1):
        axes[2].axhline(sign * math.pi / 6, color="r", lw=0.8, ls=":")
    axes[2].set_ylabel("θ [rad]")
    axes[3].plot(log.t, log.action[:, 0])
    axes[3].set_ylabel("τ [N·m]")
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"{log.controller_name} on the paper trajectory")
    fig.tight_layout()
    return save_figure(fig, path)
