"""The page of an ``ewip tune`` folder, ``index.html``: per variant the best result against trials and
the winning settings, after the summary of every variant."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Sequence

from .layout import document, figure, fmt, section, table, write_page

__all__ = ["write_tune_page"]


def write_tune_page(folder: str | os.PathLike, name: str, summary: Sequence[dict[str, Any]],
                    figures: dict[str, Path], metric: str = "score") -> Path:
    """Write ``folder/index.html`` for the tune ``name``: ``summary`` as
    :func:`~ewip_bullet.experiments.tune_report.summary_rows` gives it (one row per variant), ``figures`` each variant's
    figure (:func:`~ewip_bullet.experiments.tune_report.tuning_figure`), ``metric`` what the score is."""
    folder = Path(folder)
    if not summary:
        raise ValueError(f"tune {name}: no variants to show")
    head = ["variant", "algorithm", "budget [env steps]", "trials", "complete", "pruned", "error", "running",
            "env steps", "allowance [env steps]", "minutes", "best trial", "best score", "best success",
            "best RMS x error [m]"]
    keys = ["variant", "algorithm", "budget", "trials", "complete", "pruned", "error", "running", "env_steps",
            "step_allowance", "minutes", "best_trial", "best_score", "best_success", "best_rms_x_error"]
    sections = [section("summary", "Summary", table(head, [[fmt(r.get(k), ",") if k in ("budget", "env_steps",
                                                                                        "step_allowance")
                                                             else fmt(r.get(k)) for k in keys] for r in summary]),
                        f"The score: {metric}. Click a column's header to sort by it.")]
    for r in summary:
        v = r["variant"]
        body = figure(figures[v], folder) if v in figures else '<p class="note">no trial has ended yet</p>'
        if r.get("best_settings"):
            settings = json.loads(r["best_settings"]) if isinstance(r["best_settings"], str) else r["best_settings"]
            body += (f"<h3>The winning settings: trial {r['best_trial']}, score {r['best_score']}</h3>"
                     + table(["setting", "value"], [[k, _value(x)] for k, x in sorted(settings.items())]))
        sections.append(section(f"variant-{v}", v, body, "The best judged result against trials (left) and the "
                                "settings' importances (right)."))
    return write_page(folder / "index.html", document(f"ewip tune: {name}", f"{len(summary)} variant{'' if len(summary) == 1 else 's'}", sections))


def _value(x: Any):
    return json.dumps(x) if isinstance(x, (list, dict)) else fmt(x)
