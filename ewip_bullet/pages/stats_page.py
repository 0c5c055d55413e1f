"""The page of ``ewip stats``: the IQM/CI figure, the statistics table and the probabilities of improvement."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

from .layout import document, figure, fmt, section, table, write_page

__all__ = ["write_stats_page", "UNITS"]

#: Each aggregated metric's unit (a rate has none).
UNITS = {"rms_x_error": "m", "final_x_error": "m", "success_rate": "", "energy": "J", "smoothness": "N·m"}


def _metric(name: str) -> str:
    unit = UNITS.get(name, "")
    return f"{name} [{unit}]" if unit else name


def write_stats_page(path: str | os.PathLike, stats: Sequence[dict[str, Any]],
                     improvement: Sequence[dict[str, Any]] = (), figure_path: str | os.PathLike | None = None,
                     sources: Sequence[str] = ()) -> Path:
    """Write the statistics page ``path`` (``.html``): ``stats`` as :func:`~ewip_bullet.statistics.statistics_table`
    gives them, ``improvement`` as :func:`~ewip_bullet.statistics.improvement_table` does, the figure of
    :func:`~ewip_bullet.statistics.plot_statistics` (inlined unless it lies in the page's folder), and the
    episode tables they came from (``sources``)."""
    from ..statistics.aggregate import AGGREGATE, HIGHER_IS_BETTER   # here: ewip eval's page needs none of it

    path = Path(path)
    if not stats:
        raise ValueError("no statistics to show: the episode tables gave no rows")
    sections = []
    if figure_path is not None:
        sections.append(section("figure", "IQM and 95 % CIs", figure(Path(figure_path), path.parent),
                                "Each variant's interquartile mean (a rate: its mean) with its stratified "
                                "bootstrap 95 % confidence interval, over seeds × episodes."))
    head = ["protocol", "config", "variant", "evaluation", "metric [unit]", "aggregate", "better", "seeds",
            "episodes", "estimate", "CI low", "CI high"]
    rows = [[r["protocol"], r["config"], r["variant"], r["evaluation"], _metric(r["metric"]),
             AGGREGATE.get(r["metric"], "iqm").upper(), "higher" if r["metric"] in HIGHER_IS_BETTER else "lower",
             fmt(r["n_seeds"]), fmt(r["n_episodes"]), fmt(r["iqm"]), fmt(r["ci_low"]), fmt(r["ci_high"])]
            for r in stats]
    sections.append(section("statistics", "Statistics over seeds", table(head, rows),
                            "Click a column's header to sort by it."))
    if improvement:
        head = ["protocol", "config", "variant", "over", "evaluation", "metric [unit]", "seeds", "base seeds",
                "P(variant better)", "CI low", "CI high"]
        rows = [[r["protocol"], r["config"], r["variant"], r["base"], r["evaluation"], _metric(r["metric"]),
                 fmt(r["n_seeds"]), fmt(r["n_base_seeds"]), fmt(r["probability"], ".2f"), fmt(r["ci_low"], ".2f"),
                 fmt(r["ci_high"], ".2f")] for r in improvement]
        sections.append(section("improvement", "Probabilities of improvement", table(head, rows),
                                "P(a run of the variant scores better than a run of the base), with its 95 % CI; "
                                "0.5 is no difference."))
    variants = sorted({r["variant"] for r in stats})
    subtitle = (f"{len(variants)} variant{'' if len(variants) == 1 else 's'} from "
                f"{', '.join(Path(s).name for s in sources) or 'the episode tables'}")
    return write_page(path, document("ewip stats", subtitle, sections))
