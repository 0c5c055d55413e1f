"""The statistics figure: IQM with its 95 % CI per variant and metric."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from ..media.plotting import pyplot, save_figure
from .aggregate import AGGREGATE, HIGHER_IS_BETTER
from .tables import HELD_OUT_EVALUATION, PAPER_EVALUATION

#: A metric whose intervals span more than this factor is drawn on a log axis.
LOG_SPAN = 30.0


def plot_statistics(stats: Sequence[dict[str, Any]], path: Path, metrics: Sequence[str] = ("rms_x_error",
                    "final_x_error", "success_rate", "energy"),
                    evaluations: Sequence[str] = (PAPER_EVALUATION, HELD_OUT_EVALUATION)) -> Path:
    """IQM with 95 % CI bars per variant and metric, the way rliable draws aggregate metrics (the
    ``evaluations`` given: by default the paper trajectory and the held-out references). A metric whose
    intervals span more than a factor :data:`LOG_SPAN` is drawn on a log axis, so that the small values
    stay readable beside the failures."""

    plt = pyplot()
    from matplotlib.ticker import LogLocator, NullFormatter  # matplotlib is imported on first use (pyplot())

    stats = [r for r in stats if r["evaluation"] in evaluations] or list(stats)
    labels = sorted({(r["protocol"], r["config"], r["variant"], r["evaluation"]) for r in stats})
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 0.45 * len(labels) + 1.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for y, label in enumerate(labels):
            (r,) = [s for s in stats if (s["protocol"], s["config"], s["variant"], s["evaluation"]) == label
                    and s["metric"] == metric]
            ax.barh(y, r["ci_high"] - r["ci_low"], left=r["ci_low"], height=0.6, alpha=0.6, color=f"C{y % 10}")
            ax.plot([r["iqm"]] * 2, [y - 0.3, y + 0.3], color="k", lw=2)
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels([f"{v} ({p}, {c}; {e.replace('_', ' ')})" for p, c, v, e in labels]
                           if ax is axes[0][0] else [])
        drawn = [s for s in stats if s["metric"] == metric and (s["protocol"], s["config"], s["variant"],
                                                                 s["evaluation"]) in labels]
        low, high = min(s["ci_low"] for s in drawn), max(s["ci_high"] for s in drawn)
        if metric not in HIGHER_IS_BETTER and low > 0 and high / low > LOG_SPAN:
            ax.set_xscale("log")
            # labels at 1, 2 and 5 per decade: matplotlib's minor labels overlap within a decade or two
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(f"{metric} ({'mean' if AGGREGATE.get(metric) == 'mean' else 'IQM'}, 95 % CI)")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)
