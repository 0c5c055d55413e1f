"""The page of an ``ewip eval`` results folder, ``index.html`` beside its tables, figures and videos.

One layout for every evaluation config: the metrics table, the videos (the side-by-side grid first,
every controller's after it, all playing in step), the tables the run wrote (the step, robustness,
the torque maps' similarity), every figure, and the configuration that produced them.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import re
import time
from pathlib import Path
from typing import Any

from ..evaluation.metrics import METRIC_COLUMNS
from ..media.video import slugify
from ..training.runfolder import code_commit
from .layout import definition_list, document, figures, fmt, markdown_table, section, table, video_grid, write_page

__all__ = ["write_eval_page", "PAGE_NAME"]

PAGE_NAME = "index.html"
#: The tables beside ``metrics.csv`` that a run may write (``<stem>.md``), in the page's order.
TABLES = (("jump", "The step", "Each controller's climb of the step across the path."),
          ("robustness", "Robustness", "Each controller under each scenario, over the seeds given."),
          ("torque_map_similarity", "Torque maps against the MPC", "Figs. 10–11: how alike the torque maps are."))


def write_eval_page(folder: str | os.PathLike, config, config_path: str | os.PathLike,
                    duration: float | None = None, robustness=None) -> Path:
    """Write ``folder/index.html`` for the results ``ewip eval`` wrote in ``folder`` with ``config``
    (an :class:`~ewip_bullet.evaluation.EvalConfig` read from ``config_path``).

    ``duration``: the seconds of the trajectory that ran (``None``: all of it); ``robustness``: the
    :class:`~ewip_bullet.evaluation.RobustnessSpec` that ran, if any. Returns the page's path.
    """
    folder = Path(folder)
    metrics = folder / "metrics.csv"
    if not metrics.is_file():
        raise FileNotFoundError(f"{folder} holds no metrics.csv: not an ewip eval results folder")
    sections = [section("metrics", "Metrics", _metrics_table(metrics),
                        "One episode per controller from the same start. Click a column's header to sort by it.")]
    videos = _videos(folder, [c.name for c in config.controllers])
    if videos:
        sections.append(section("videos", "Videos", videos, "The side-by-side grid first, then each controller; "
                                "they play in step."))
    for stem, title, note in TABLES:
        md = folder / f"{stem}.md"
        if md.is_file():
            headers, rows = markdown_table(md.read_text(encoding="utf-8"), str(md))
            sections.append(section(stem.replace("_", "-"), title, table(headers, rows), note))
    pngs = sorted(folder.glob("*.png"), key=_natural)
    if pngs:
        sections.append(section("figures", "Figures", figures(pngs, folder)))
    commit = _commit()
    sections.append(section("configuration", "Configuration",
                            _configuration(config, Path(config_path), duration, robustness, commit)))
    ran = config.trajectory.duration if duration is None else min(duration, config.trajectory.duration)
    subtitle = (f"{len(config.controllers)} controllers on the {config.trajectory.name} trajectory ({ran:g} s) in "
                f"{_engine(config)}; {Path(config_path).name}; commit {commit[:12]}; "
                f"{time.strftime('%Y-%m-%d %H:%M')}")
    return write_page(folder / PAGE_NAME, document(f"ewip eval: {Path(config_path).stem}", subtitle, sections))


def _metrics_table(path: Path) -> str:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        keys = [k for k, _, _ in METRIC_COLUMNS]
        missing = [k for k in keys if k not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
        rows = list(reader)
    return table([h for _, h, _ in METRIC_COLUMNS], [[_metric_cell(r[k], spec) for k, _, spec in METRIC_COLUMNS]
                                                      for r in rows])


def _metric_cell(text: str, spec: str):
    try:
        value = float(text)
    except ValueError:
        return text                 # a name, True / False
    if math.isnan(value):
        return ("—", None)
    return (spec.format(value), value)


def _videos(folder: Path, names: list[str]) -> str:
    """The grid first, then each controller's video in the config's order, then any other MP4 there."""
    found = {p.name: p for p in sorted((folder / "videos").glob("*.mp4"))} if (folder / "videos").is_dir() else {}
    grid = found.pop("side_by_side.mp4", None)
    ordered = [(n, found.pop(f"{slugify(n)}.mp4")) for n in names if f"{slugify(n)}.mp4" in found]
    ordered += [(p.stem, p) for p in found.values()]
    rel = lambda p: p.relative_to(folder).as_posix()  # noqa: E731
    return video_grid(("all controllers side by side", rel(grid)) if grid else None,
                      [(n, rel(p)) for n, p in ordered])


def _configuration(config, config_path: Path, duration: float | None, robustness, commit: str) -> str:
    traj = config.trajectory
    waypoints = ", ".join(f"({t:g} s, {x:g} m)" for t, x in zip(traj.times, traj.x))
    items = [("config file", _shown(config_path)),
             ("trajectory", f"{traj.name}: {waypoints}"),
             ("duration", f"{traj.duration:g} s" if duration is None else f"the first {duration:g} s of {traj.duration:g} s"),
             ("engine", f"{_engine(config)}, physics step {config.physics_dt * 1e3:g} ms")]
    if config.terrain is not None:
        items.append(("terrain", f"a step {config.terrain.height * 100:g} cm high at x = {config.terrain.edge_x:g} m"))
    v = config.video
    items.append(("videos", f"{v.width}×{v.height} at {v.fps:g} fps" if v.enabled else "off"))
    if robustness is not None:
        items.append(("robustness", f"{', '.join(map(str, robustness.scenarios))}; seeds 0–{robustness.seeds - 1}"))
    items.append(("commit", commit))
    head = ["controller", "kind", "policy", "options", "algorithm", "training seed", "env steps", "policy commit"]
    rows = []
    for c in config.controllers:
        meta = _policy_meta(c.path) if c.kind == "policy" else {}
        rows.append([c.name, c.kind, _shown(Path(c.path)) if c.path else "", json.dumps(c.options) if c.options else "",
                     meta.get("algo", ""), str(meta.get("seed", "")), _count(meta.get("steps")),
                     str(meta.get("commit") or "")[:12]])
    text = config_path.read_text(encoding="utf-8") if config_path.is_file() else ""
    source = (f"<details><summary>{html.escape(config_path.name)}</summary><pre>{html.escape(text)}</pre></details>"
              if text else "")
    return definition_list(items) + "<h3>Controllers</h3>" + table(head, rows) + source


def _policy_meta(path: str) -> dict[str, Any]:
    try:
        return json.loads((Path(path) / "policy.json").read_text())
    except (OSError, ValueError):
        return {}


def _count(steps):
    return fmt(int(steps), ",") if isinstance(steps, (int, float)) else ""


def _engine(config) -> str:
    return getattr(config, "engine", "pybullet")


def _commit() -> str:
    return code_commit(Path(__file__))


def _shown(path: Path) -> str:
    """A path relative to the current folder when under it, else absolute."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(path)


def _natural(path: Path) -> list:
    """``fig7`` before ``fig10``."""
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name)]
