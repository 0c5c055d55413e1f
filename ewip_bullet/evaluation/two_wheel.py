"""The two-wheeled robot's evaluation (``ewip eval --config eval/two_wheel.yaml``): every controller of the config
on each command family and around the path, and what the results folder holds.

===========================  =========================================================================================
file                         what
===========================  =========================================================================================
``metrics.csv``, ``.md``     a row per controller and run (each family, ``suite``: the families pooled, the path):
                             :data:`METRIC_COLUMNS`
``logs/<controller>_<run>``  ``.csv``: every control instant (100 Hz): t, the 20-state, the command, the achieved
                             v, ω, h, the four inputs and the act time (:data:`LOG_COLUMNS`)
``<controller>_suite.png``   commanded (dashed) against achieved v, ω and h over time, a row per family
``<controller>_path.png``    the same on the path, with the cross-track error
``path_xy.png``              the x–y paths from above, every controller's over the reference
``videos/<controller>.mp4``  a chase camera behind the robot on its lap, the path drawn on the ground
``index.html``               the page of all of it (:mod:`ewip_bullet.pages.two_wheel_page`)
===========================  =========================================================================================

**Energy** is the planar evaluation's ``∫|τ φ̇| dt`` (:func:`ewip_bullet.evaluation.metrics.metrics`) for both
wheels, plus the legs' ``∫|F l̇| dt``: ``∫ Σ (|τ_i φ̇_i| + |F_i l̇_i|) dt`` [J], each input held over its period.
A run stops at a fall (|θ| > :data:`~ewip_bullet.robots.ewip2.closed_loop.FALL_PITCH`); its errors are over the
instants before it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..media.plotting import pyplot, save_figure
from ..media.video import slugify
from ..pages.two_wheel_page import write_two_wheel_page
from ..robots.ewip2 import closed_loop
from ..robots.ewip2.closed_loop import ClosedLoopRun
from ..robots.ewip2.commands import COMMAND_NAMES, command_suite
from ..robots.ewip2.path import PurePursuit, figure_eight
from ..robots.ewip2.render import write_chase_video
from ..robots.ewip2.sim import ACTION_NAMES, STATE_NAMES
from .metrics import write_metrics as write_metric_table
from .two_wheel_config import MIN_DURATION, TwoWheelConfig

__all__ = ["METRIC_COLUMNS", "LOG_COLUMNS", "PATH_RUN", "SUITE_ROW", "evaluate", "run_metrics", "suite_metrics",
           "write_metrics", "write_log"]

#: The metrics table's columns: key, header (with units), format.
METRIC_COLUMNS = (
    ("controller", "controller", "{}"),
    ("run", "run", "{}"),
    ("duration", "duration [s]", "{:.2f}"),
    ("rms_v", "RMS v error [m/s]", "{:.4f}"),
    ("rms_omega", "RMS ω error [rad/s]", "{:.4f}"),
    ("rms_h", "RMS h error [m]", "{:.5f}"),
    ("rms_roll", "RMS roll [rad]", "{:.4f}"),
    ("cross_track_rms", "cross-track RMS [m]", "{:.4f}"),
    ("cross_track_max", "cross-track max [m]", "{:.4f}"),
    ("energy", "energy [J]", "{:.3f}"),
    ("falls", "falls", "{}"),
    ("act_median_ms", "act median [ms]", "{:.3f}"),
    ("act_p99_ms", "act p99 [ms]", "{:.3f}"),
    ("act_cpu_p99_ms", "act CPU p99 [ms]", "{:.3f}"),
)
#: The name of the path's run (:func:`~ewip_bullet.robots.ewip2.closed_loop.run_path`'s), and of the row pooling
#: the families.
PATH_RUN, SUITE_ROW = "path", "suite"
#: A log's columns: time, the 20-state, the command, the achieved v, ω, h, the inputs, the act times.
LOG_COLUMNS = (("t",) + STATE_NAMES + tuple(f"{n}_cmd" for n in COMMAND_NAMES) + COMMAND_NAMES + ACTION_NAMES
               + ("act_time", "act_cpu_time"))
_I = {name: i for i, name in enumerate(STATE_NAMES)}
_RATES = [_I[n] for n in ("phi_l_dot", "phi_r_dot", "l_l_dot", "l_r_dot")]  # the rates each input works at


def _energy(run: ClosedLoopRun) -> float:
    return float(np.sum(np.abs(run.actions * run.states[:, _RATES])) * run.control_dt)


def run_metrics(controller: str, run: ClosedLoopRun, cross_track: np.ndarray | None = None) -> dict[str, Any]:
    """The metrics row of one run (:data:`METRIC_COLUMNS`); ``cross_track`` [m] at each instant, for a path."""
    rms, act = run.rms_errors(), run.act_time_stats()
    has_path = cross_track is not None
    return {"controller": controller, "run": run.name, "duration": len(run.t) * run.control_dt,
            "rms_v": rms["v"], "rms_omega": rms["omega"], "rms_h": rms["h"], "rms_roll": rms["roll"],
            "cross_track_rms": float(np.sqrt(np.mean(cross_track**2))) if has_path else math.nan,
            "cross_track_max": float(np.max(cross_track)) if has_path else math.nan,
            "energy": _energy(run), "falls": int(run.fell), "act_median_ms": act["median"] * 1e3,
            "act_p99_ms": act["p99"] * 1e3, "act_cpu_p99_ms": act["cpu_p99"] * 1e3}


def suite_metrics(controller: str, runs: Sequence[ClosedLoopRun]) -> dict[str, Any]:
    """The row pooling the families: RMS errors and act times over every instant of ``runs``, energy and falls
    summed."""
    pooled = ClosedLoopRun(SUITE_ROW, *(np.concatenate([getattr(r, f) for r in runs]) for f in
                                        ("t", "states", "commands", "actions", "act_times", "act_cpu_times")),
                           any(r.fell for r in runs), runs[0].track_width, runs[0].control_dt)
    row = run_metrics(controller, pooled)
    row["falls"] = sum(r.fell for r in runs)
    return row


def write_metrics(rows: Sequence[dict[str, Any]], out: Path) -> str:
    """Write ``metrics.csv`` and ``metrics.md`` into ``out`` (:data:`METRIC_COLUMNS`); returns the Markdown table."""
    return write_metric_table(rows, out, METRIC_COLUMNS)


def write_log(run: ClosedLoopRun, path: Path) -> None:
    """One run's instants as CSV (:data:`LOG_COLUMNS`)."""
    data = np.column_stack([run.t, run.states, run.commands, run.achieved(), run.actions, run.act_times,
                            run.act_cpu_times])
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(LOG_COLUMNS)
        writer.writerows(data.tolist())


def _follower(config: TwoWheelConfig, params) -> PurePursuit:
    p = config.path
    waypoints = figure_eight(p.size, p.points)  # (PATH_SHAPES: the figure eight only, so far)
    return PurePursuit(waypoints, p.speed, p.lookahead, p.height, closed=True, ramp_time=p.ramp_time, params=params)


def evaluate(config: TwoWheelConfig, controllers: Sequence[Any], out: Path, config_path: str | Path,
             duration: float | None = None, video: bool = True, say: Callable[[str], None] = print) -> str:
    """Run every controller on the config's families and path in ``config.engine`` (each run cut to ``duration``
    s when given) and write the results folder ``out`` (the module docstring); returns the metrics table."""
    if duration is not None and not duration >= MIN_DURATION:
        raise ValueError(f"duration must be at least {MIN_DURATION:g} s (a few control periods), got {duration!r}")
    (out / "logs").mkdir(exist_ok=True)
    rows, laps = [], {}
    for controller in controllers:
        name, slug = controller.name, slugify(controller.name).lower()
        suite = command_suite(controller.params)
        runs = []
        for family in config.suite:
            say(f"{name}: {family}")
            schedule = suite[family]
            controller.commands = schedule
            runs.append(closed_loop.run(controller, min(schedule.duration, duration or math.inf),
                                        physics_dt=config.physics_dt, name=family, engine=config.engine))
        rows += [run_metrics(name, r) for r in runs]
        if runs:
            rows.append(suite_metrics(name, runs))
            _plot_suite(name, runs, out / f"{slug}_suite.png")
        if config.path is not None:
            say(f"{name}: {config.path.shape}")
            follower = _follower(config, controller.params)
            lap, cross = closed_loop.run_path(controller, follower, config.path.laps, config.physics_dt,
                                              config.engine, duration)
            rows.append(run_metrics(name, lap, cross))
            laps[name] = (lap, cross)
            waypoints = follower.waypoints
            runs.append(lap)
            _plot_path_commands(name, lap, cross, out / f"{slug}_path.png")
        for r in runs:
            write_log(r, out / "logs" / f"{slug}_{r.name}.csv")
    table = write_metrics(rows, out)
    if laps:
        _plot_xy(waypoints, laps, out / "path_xy.png")
    if video and config.video.enabled and laps:
        (out / "videos").mkdir(exist_ok=True)
        v = config.video
        for controller in controllers:
            lap = laps[controller.name][0]
            say(f"video of {controller.name}'s lap: {len(lap.t) * lap.control_dt:.1f} s at {v.fps:g} fps")
            write_chase_video(out / "videos" / f"{slugify(controller.name).lower()}.mp4", lap.t, lap.states,
                              controller.params, np.vstack([waypoints, waypoints[:1]]),
                              label=f"{controller.name}: {config.path.shape.replace('_', ' ')}", fps=v.fps,
                              width=v.width, height=v.height)
    write_two_wheel_page(out, config, config_path, METRIC_COLUMNS, rows, duration)
    return table


# ----------------------------------------------------------------- figures
_LABELS = {"v": "v [m/s]", "omega": "ω [rad/s]", "h": "h [m]"}
#: The least span of each axis (v [m/s], ω [rad/s], h [m]): an axis of a quantity held still shows it flat, not its
#: 1e-19 numerical noise blown up.
_MIN_SPAN = (0.1, 0.2, 0.01)


def _command_axes(axes, run: ClosedLoopRun) -> None:
    """Commanded (dashed) against achieved v, ω, h on a row of three axes."""
    achieved = run.achieved()
    for k, (ax, name) in enumerate(zip(axes, COMMAND_NAMES)):
        ax.plot(run.t, run.commands[:, k], "k--", lw=1, label="commanded")
        ax.plot(run.t, achieved[:, k], lw=1.2, label="achieved")
        both = np.concatenate([run.commands[:, k], achieved[:, k]])
        middle, half = (both.max() + both.min()) / 2, max(np.ptp(both) * 0.55, _MIN_SPAN[k] / 2)
        ax.set_ylim(middle - half, middle + half)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_ylabel(_LABELS[name])
        ax.grid(alpha=0.3)


def _plot_suite(name: str, runs: Sequence[ClosedLoopRun], path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(len(runs), 3, figsize=(12, 1.9 * len(runs) + 0.8), squeeze=False)
    for row, run in zip(axes, runs):
        _command_axes(row, run)
        row[0].set_title(run.name + (" (fell)" if run.fell else ""), loc="left", fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{name}: commanded against achieved v, ω, h on each command family")
    fig.tight_layout()
    return save_figure(fig, path)


def _plot_path_commands(name: str, run: ClosedLoopRun, cross: np.ndarray, path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    _command_axes(axes[:3], run)
    axes[0].legend(loc="best", fontsize=8)
    axes[3].plot(run.t, np.asarray(cross) * 100, lw=1.2)
    axes[3].set_ylabel("cross-track [cm]")
    axes[3].set_xlabel("t [s]")
    axes[3].grid(alpha=0.3)
    fig.suptitle(f"{name} on the path: pure pursuit's commands and the cross-track error")
    fig.tight_layout()
    return save_figure(fig, path)


def _plot_xy(waypoints: np.ndarray, laps: dict[str, tuple[ClosedLoopRun, np.ndarray]], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    closed = np.vstack([waypoints, waypoints[:1]])
    ax.plot(closed[:, 0], closed[:, 1], "k--", lw=1.5, label="reference")
    for name, (run, cross) in laps.items():
        rms = float(np.sqrt(np.mean(cross**2))) * 100
        ax.plot(run.states[:, 0], run.states[:, 1], lw=1.3,
                label=f"{name} (cross-track RMS {rms:.2f} cm{', fell' if run.fell else ''})")
    ax.plot(*closed[0], "ko", ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("The path from above (start: the dot at the crossing)")
    fig.tight_layout()
    return save_figure(fig, path)
