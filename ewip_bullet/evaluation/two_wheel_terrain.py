"""The two-wheeled robot on terrain (``ewip eval --config eval/two_wheel_terrain.yaml``): every controller of the
config on each terrain, ``seeds`` runs each, in PyBullet at 1 kHz, and the results folder:

===========================  ===========================================================================
``runs.csv``                 a row per controller, terrain and seed: success, fall, RMS v, ω and roll
                             errors, energy, duration (the run's own metrics, :func:`.two_wheel.run_metrics`)
``summary.csv``, ``.md``     per controller and terrain: the success rate (mean) and the IQM of each error
                             and of the energy over the seeds, each with its 95 % stratified-bootstrap CI
                             (rliable), and the falls
``terrain_summary.png``      the success rates and the RMS v errors with their CIs, by terrain
``videos/<terrain>.mp4``     a chase camera behind ``video_controller`` on seed 0 of each terrain
``index.html``               the page
===========================  ===========================================================================

Run ``k`` starts from the velocity env's start distribution (θ ± 0.02 rad, θ̇ ± 0.05 rad/s about rest on the
terrain), drawn with seed ``seed_base + k``. On a slope, a side slope, rough ground or flat ground it follows a
held-out command schedule drawn from the config's ``CommandFamily`` with the same generator (the training envs
draw theirs from their own); it succeeds when nothing falls (|θ| > 0.8 rad or |roll| > π/4) and its RMS v and ω errors are
within the config's ``success``. On a step the command is a drive straight at ``step_speed``; the run succeeds
when the wheels stand on top, 0.2 m past the edge (:mod:`ewip_bullet.robots.ewip2.terrain_limits`' criterion).
Rough ground is a fresh heightfield per seed.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..media.plotting import pyplot, save_figure
from ..media.video import slugify
from ..pages.two_wheel_page import write_terrain_page
from ..robots.ewip2 import closed_loop
from ..robots.ewip2.commands import CommandFamily, CommandSchedule
from ..robots.ewip2.render import write_chase_video
from ..robots.ewip2.sim import STATE_NAMES
from ..robots.ewip2.task import DEFAULT_START, FALL_ROLL
from ..robots.ewip2.terrain_limits import JumpingController
from ..statistics.aggregate import interval_estimate
from .metrics import markdown_cell
from .two_wheel import run_metrics
from .two_wheel_config import TerrainEvalConfig, TerrainSpec

__all__ = ["RUN_COLUMNS", "SUMMARY_COLUMNS", "evaluate", "run_case", "summarize"]

_I = {name: i for i, name in enumerate(STATE_NAMES)}
#: ``runs.csv``'s columns.
RUN_COLUMNS = ("controller", "terrain", "seed", "success", "fell", "duration", "rms_v", "rms_omega", "rms_h",
               "rms_roll_deg", "energy")
#: The metrics aggregated per controller and terrain: the success rate as a mean, the others as the IQM.
AGGREGATED = (("success", "mean"), ("rms_v", "iqm"), ("rms_omega", "iqm"), ("rms_roll_deg", "iqm"),
              ("energy", "iqm"))
#: ``summary.csv``'s columns.
SUMMARY_COLUMNS = ("controller", "terrain", "runs", "falls",
                   *(f"{m}_{part}" for m, _ in AGGREGATED for part in ("point", "ci_low", "ci_high")))
_CLIMB_PAST = 0.2   # [m]: past the step's edge, on top, a climb is complete (terrain_limits' criterion)


def run_case(controller, case: TerrainSpec, seed: int, config: TerrainEvalConfig,
             jump: bool = False) -> tuple[dict[str, Any], Any]:
    """One run of ``controller`` on ``case``'s terrain of ``seed`` (on a step with the scripted jump on top when
    ``jump``); its ``runs.csv`` row, and the run with its terrain."""
    params, cmd = controller.params, config.commands
    ground = case.build(seed)
    h0 = params.side.link_length_nominal
    climbed = {"done": False}
    stop = None
    if case.kind == "step":
        schedule = CommandSchedule([(0, 0, 0, h0), (1.0, cmd.step_speed, 0, h0), (cmd.step_duration, cmd.step_speed,
                                                                                  0, h0)], "step")
        goal_x, goal_z = case.distance + _CLIMB_PAST, case.height + 0.5 * params.side.wheel_radius

        def stop(state):
            climbed["done"] = bool(state[_I["x"]] >= goal_x and state[_I["z"]] >= goal_z)
            return climbed["done"]

        if jump:
            controller = JumpingController(controller, case.distance)
    rng = np.random.default_rng(cmd.seed_base + seed)
    if case.kind != "step":
        family = CommandFamily(duration=cmd.duration, v_max=cmd.v_max, omega_max=cmd.omega_max, h_span=cmd.h_span)
        schedule = family.sample(rng, params)
    start = DEFAULT_START.on(ground).sample(rng, params)   # the velocity env's start perturbations
    controller.commands = schedule
    result = closed_loop.run(controller, schedule.duration, state0=start, physics_dt=config.physics_dt,
                             name=case.name, terrain=ground, stop=stop)
    row = run_metrics(controller.name, result)
    fell = bool(result.fell or np.any(np.abs(result.states[:, _I["roll"]]) > FALL_ROLL))
    if case.kind == "step":
        ok = climbed["done"] and not fell
    else:
        ok = not fell and row["rms_v"] <= config.success.rms_v and row["rms_omega"] <= config.success.rms_omega
    out = {"controller": controller.name, "terrain": case.name, "seed": int(seed), "success": int(ok),
           "fell": int(fell), "duration": row["duration"], "rms_v": row["rms_v"], "rms_omega": row["rms_omega"],
           "rms_h": row["rms_h"], "rms_roll_deg": math.degrees(row["rms_roll"]), "energy": row["energy"]}
    return out, (result, ground)


def summarize(rows: Sequence[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """Per controller and terrain (in the rows' order): the runs, the falls, and each of :data:`AGGREGATED` with
    its 95 % stratified-bootstrap CI over the seeds."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["controller"], r["terrain"]), []).append(r)
    out = []
    for (controller, terrain_name), runs in groups.items():
        row: dict[str, Any] = {"controller": controller, "terrain": terrain_name, "runs": len(runs),
                               "falls": sum(r["fell"] for r in runs)}
        for metric, aggregate in AGGREGATED:
            scores = np.array([[float(r[metric])] for r in runs])
            point, lo, hi = interval_estimate(scores, reps=reps, aggregate=aggregate)
            row.update({f"{metric}_point": point, f"{metric}_ci_low": lo, f"{metric}_ci_high": hi})
        out.append(row)
    return out


def _write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows([{k: r[k] for k in columns} for r in rows])


#: The summary table's columns: header, the metric, its format.
_TABLE = (("success", "success", "{:.2f}"), ("RMS v error [m/s]", "rms_v", "{:.3f}"),
          ("RMS ω error [rad/s]", "rms_omega", "{:.3f}"), ("RMS roll [deg]", "rms_roll_deg", "{:.2f}"),
          ("energy [J]", "energy", "{:.2f}"))


def summary_table(summary: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """The summary as a table's header and cells: each figure as ``point [low, high]``."""
    head = ["controller", "terrain", "runs", "falls"] + [h for h, _, _ in _TABLE]
    cells = []
    for r in summary:
        figures = [f"{fmt.format(r[m + '_point'])} [{fmt.format(r[m + '_ci_low'])}, {fmt.format(r[m + '_ci_high'])}]"
                   for _, m, fmt in _TABLE]
        cells.append([r["controller"], r["terrain"], str(r["runs"]), str(r["falls"]), *figures])
    return head, cells


def _write_markdown(path: Path, summary: Sequence[dict[str, Any]]) -> str:
    head, cells = summary_table(summary)
    lines = ["| " + " | ".join(markdown_cell(h) for h in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(markdown_cell(c) for c in row) + " |" for row in cells]
    text = "\n".join(lines)
    path.write_text(text + "\n")
    return text


def _plot(summary: Sequence[dict[str, Any]], path: Path) -> Path:
    """Success rate and RMS v error with their CIs, a group of bars per terrain, a bar per controller."""
    plt = pyplot()
    terrains = list(dict.fromkeys(r["terrain"] for r in summary))
    controllers = list(dict.fromkeys(r["controller"] for r in summary))
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    width = 0.8 / len(controllers)
    for j, name in enumerate(controllers):
        rows = {r["terrain"]: r for r in summary if r["controller"] == name}
        x = np.arange(len(terrains)) + (j - (len(controllers) - 1) / 2) * width
        for ax, metric in zip(axes, ("success", "rms_v")):
            point = np.array([rows[t][f"{metric}_point"] if t in rows else np.nan for t in terrains])
            lo = np.array([rows[t][f"{metric}_ci_low"] if t in rows else np.nan for t in terrains])
            hi = np.array([rows[t][f"{metric}_ci_high"] if t in rows else np.nan for t in terrains])
            ax.bar(x, point, width, yerr=np.vstack([point - lo, hi - point]), capsize=2, label=name)
    for ax, title in zip(axes, ("success rate (95 % CI)", "RMS v error [m/s], IQM (95 % CI)")):
        ax.set_xticks(np.arange(len(terrains)), terrains, rotation=20, ha="right")
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 1.18)
    axes[0].legend(fontsize=8, ncol=len(controllers), loc="upper center")
    fig.tight_layout()
    save_figure(fig, path)
    return path


def evaluate(config: TerrainEvalConfig, controllers: Sequence[Any], out: Path, config_path: str | Path,
             video: bool = True, say: Callable[[str], None] = print, reps: int = 2000) -> str:
    """Run every controller on every terrain of ``config``, ``config.seeds`` runs each, and write the results
    folder ``out`` (the module docstring); returns the summary table (Markdown)."""
    rows, first_runs = [], {}
    for spec, controller in zip(config.controllers, controllers):
        for case in config.terrains:
            say(f"{controller.name}: {case.name}, {config.seeds} run(s)")
            for seed in range(config.seeds):
                row, run = run_case(controller, case, seed, config, jump=spec.jump)
                rows.append(row)
                if seed == 0:
                    first_runs[(controller.name, case.name)] = run
    _write_csv(out / "runs.csv", RUN_COLUMNS, rows)
    summary = summarize(rows, reps)
    _write_csv(out / "summary.csv", SUMMARY_COLUMNS, summary)
    table = _write_markdown(out / "summary.md", summary)
    _plot(summary, out / "terrain_summary.png")
    if video and config.video.enabled:
        (out / "videos").mkdir(exist_ok=True)
        v, name = config.video, config.video_controller or controllers[0].name
        params = next(c.params for c in controllers if c.name == name)
        for case in config.terrains:
            result, ground = first_runs[(name, case.name)]
            say(f"video of {name} on {case.name}: {len(result.t) * result.control_dt:.1f} s at {v.fps:g} fps")
            write_chase_video(out / "videos" / f"{slugify(case.name).lower()}.mp4", result.t, result.states, params,
                              label=f"{name}: {case.name}", fps=v.fps, width=v.width, height=v.height,
                              terrain=ground)
    write_terrain_page(out, config, config_path, summary_table(summary), video)
    return table
