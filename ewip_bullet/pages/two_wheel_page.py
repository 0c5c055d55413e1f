"""The page of a two-wheeled evaluation's results folder (``ewip eval --config eval/two_wheel.yaml``), ``index.html``
beside its tables, figures and videos: the metrics table, the chase-camera videos, every figure and the
configuration, made of :mod:`.layout`'s pieces as the planar page (:mod:`.eval_page`) is.
"""

from __future__ import annotations

import html
import json
import os
import time
from pathlib import Path
from typing import Any, Sequence

from ..media.video import slugify
from ..training.runfolder import code_commit
from .eval_page import PAGE_NAME
from .layout import definition_list, document, figures, fmt, section, table, video_grid, write_page

__all__ = ["write_two_wheel_page", "write_terrain_page", "PAGE_NAME"]


def write_two_wheel_page(folder: str | os.PathLike, config, config_path: str | os.PathLike,
                         columns: Sequence[tuple[str, str, str]], rows: Sequence[dict[str, Any]],
                         duration: float | None = None) -> Path:
    """Write ``folder/index.html`` for the results of ``config`` (a :class:`~ewip_bullet.evaluation.two_wheel_config.
    TwoWheelConfig` read from ``config_path``): the metrics ``rows`` under ``columns`` (key, header, format), the
    videos and PNGs in ``folder``. ``duration``: the seconds each run was cut to (``None``: whole). Returns its path."""
    folder, config_path = Path(folder), Path(config_path)
    cells = [[fmt(r[k], spec.strip("{}:")) if isinstance(r[k], float) else str(r[k]) for k, _, spec in columns]
             for r in rows]
    sections = [section("metrics", "Metrics", table([h for _, h, _ in columns], cells),
                        "One run per controller and command family, the families pooled (suite), and the path. "
                        "Click a column's header to sort by it.")]
    names = [c.name for c in config.controllers]
    videos = [(f"{n}: {config.path.shape}", f"videos/{slugify(n).lower()}.mp4") for n in names
              if (folder / "videos" / f"{slugify(n).lower()}.mp4").is_file()] if config.path is not None else []
    if videos:
        sections.append(section("videos", "Videos", video_grid(None, videos),
                                "A chase camera behind each robot on its lap, the path drawn on the ground."))
    pngs = sorted(folder.glob("*.png"))
    if pngs:
        sections.append(section("figures", "Figures", figures(pngs, folder)))
    commit = code_commit(Path(__file__))
    p = config.path
    items = [("config file", str(config_path)), ("robot", config.robot),
             ("engine", f"{config.engine}, physics step {config.physics_dt * 1e3:g} ms"),
             ("command families", ", ".join(config.suite) or "none"),
             ("path", "none" if p is None else f"{p.shape}, size {p.size:g} m, {p.speed:g} m/s, lookahead "
                                               f"{p.lookahead:g} m, {p.laps:g} lap(s)"),
             ("duration", "whole runs" if duration is None else f"each run cut to {duration:g} s"),
             ("commit", commit)]
    text = config_path.read_text(encoding="utf-8") if config_path.is_file() else ""
    source = (f"<details><summary>{html.escape(config_path.name)}</summary><pre>{html.escape(text)}</pre></details>"
              if text else "")
    head = ["controller", "kind", "options"]
    specs = [[c.name, c.kind, json.dumps(c.options) if c.options else ""] for c in config.controllers]
    sections.append(section("configuration", "Configuration",
                            definition_list(items) + "<h3>Controllers</h3>" + table(head, specs) + source))
    subtitle = (f"{len(names)} controllers on {len(config.suite)} command families"
                f"{'' if p is None else ' and a ' + p.shape.replace('_', ' ')} in {config.engine}; "
                f"{config_path.name}; commit {commit[:12]}; {time.strftime('%Y-%m-%d %H:%M')}")
    return write_page(folder / PAGE_NAME, document(f"ewip eval: {config_path.stem}", subtitle, sections))


def write_terrain_page(folder: str | os.PathLike, config, config_path: str | os.PathLike,
                       summary: tuple[list[str], list[list[str]]], video: bool = True) -> Path:
    """Write ``folder/index.html`` for a terrain evaluation (a :class:`~ewip_bullet.evaluation.two_wheel_config.
    TerrainEvalConfig` read from ``config_path``): the summary table (``(header, cells)``), a video per terrain,
    the figure and the configuration. Returns its path."""
    folder, config_path = Path(folder), Path(config_path)
    head, cells = summary
    sections = [section("summary", "Summary", table(head, cells),
                        f"Per controller and terrain over {config.seeds} seed(s): the success rate (mean) and the "
                        "IQM of each error and of the energy, each with its 95 % stratified-bootstrap CI; every run "
                        "is a row of runs.csv.")]
    name = config.video_controller or config.controllers[0].name
    videos = [(f"{name}: {t.name}", f"videos/{slugify(t.name).lower()}.mp4") for t in config.terrains
              if (folder / "videos" / f"{slugify(t.name).lower()}.mp4").is_file()] if video else []
    if videos:
        sections.append(section("videos", "Videos", video_grid(None, videos),
                                f"A chase camera behind {name} on seed 0 of each terrain."))
    pngs = sorted(folder.glob("*.png"))
    if pngs:
        sections.append(section("figures", "Figures", figures(pngs, folder)))
    commit = code_commit(Path(__file__))
    c, s = config.commands, config.success
    items = [("config file", str(config_path)), ("robot", config.robot),
             ("engine", f"{config.engine}, physics step {config.physics_dt * 1e3:g} ms"),
             ("commands", f"held out: CommandFamily(duration {c.duration:g} s, v_max {c.v_max:g} m/s, omega_max "
                          f"{c.omega_max:g} rad/s, h_span {c.h_span:g} m), seeds {c.seed_base}+; on a step, "
                          f"{c.step_speed:g} m/s for {c.step_duration:g} s"),
             ("success", f"no fall and RMS v ≤ {s.rms_v:g} m/s, RMS ω ≤ {s.rms_omega:g} rad/s; on a step, on top "
                         "0.2 m past the edge"),
             ("commit", commit)]
    text = config_path.read_text(encoding="utf-8") if config_path.is_file() else ""
    source = (f"<details><summary>{html.escape(config_path.name)}</summary><pre>{html.escape(text)}</pre></details>"
              if text else "")
    terrains = [[t.name, t.kind, json.dumps({k: getattr(t, k) for k in _TERRAIN_FIELDS[t.kind]})]
                for t in config.terrains]
    specs = [[ct.name, ct.kind, ct.slope, "yes" if ct.jump else "", json.dumps(ct.options) if ct.options else ""]
             for ct in config.controllers]
    sections.append(section("configuration", "Configuration",
                            definition_list(items) + "<h3>Terrains</h3>" + table(["terrain", "kind", "parameters"],
                                                                                 terrains)
                            + "<h3>Controllers</h3>" + table(["controller", "kind", "slope", "jump", "options"], specs)
                            + source))
    subtitle = (f"{len(config.controllers)} controllers on {len(config.terrains)} terrains, {config.seeds} seed(s) "
                f"each, in {config.engine}; {config_path.name}; commit {commit[:12]}; {time.strftime('%Y-%m-%d %H:%M')}")
    return write_page(folder / PAGE_NAME, document(f"ewip eval: {config_path.stem}", subtitle, sections))


#: The parameters of each terrain kind (the others are unused).
_TERRAIN_FIELDS = {"flat": (), "slope": ("angle_deg",), "side_slope": ("angle_deg",),
                   "rough": ("amplitude", "wavelength"), "step": ("height", "distance")}
