"""Robustness: each controller under disturbances, over seeds, with the wrappers training uses.

``nominal`` (no disturbance) over seeds is the statistic of a controller from the env's own
start noise. A scenario is a list of wrappers of :mod:`ewip_bullet.envs.wrappers` (a push, sensor noise, a
changed robot). A seed fixes the start (drawn from :data:`ewip_bullet.task.DEFAULT_START`) and
every wrapper's draws. Success is :func:`ewip_bullet.task.is_success`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence, Union

import numpy as np

from ..robots.ewip.params import EWIPParams
from ..runner import run_episode
from ..task import DEFAULT_START
from ..trajectory import PAPER_TRAJECTORY, Trajectory

__all__ = ["RobustnessSpec", "Scenario", "scenario", "scenario_wrappers", "robustness", "write_robustness"]

#: Named scenarios' robot changes: the name prefix and the EWIPParams field it scales.
_PARAM_SCENARIOS = (("bob_mass", "bob_mass"), ("friction", "ground_friction"))


@dataclass(frozen=True)
class RobustnessSpec:
    """Scenarios: names (``push``, ``noise``, ``bob_mass±N%``, ``friction±N%``, ``nominal``) or
    ``{name: ..., wrappers: [...]}`` entries with any wrappers of :mod:`ewip_bullet.envs.wrappers`."""

    seeds: int = 3
    scenarios: tuple = ("push", "noise", "bob_mass-20%", "bob_mass+20%", "friction-30%", "friction+30%")
    push_impulse: float = 0.04
    push_time: Union[float, None] = None  # [s]; None: the middle of the trajectory (mid-move on the paper's)


@dataclass(frozen=True)
class Scenario:
    """A named disturbance: ``wrappers`` is a ``wrappers:`` list; ``push`` marks the mid-run push,
    whose time and size come from the :class:`RobustnessSpec`."""

    name: str
    wrappers: tuple = ()
    push: bool = False


def scenario(entry: str | dict) -> Scenario:
    """A scenario from its config entry: ``nominal``, ``push``, ``noise``, ``bob_mass±N%``,
    ``friction±N%``, or ``{name, wrappers}``."""
    if isinstance(entry, dict):
        return Scenario(entry["name"], tuple(entry["wrappers"]))
    if entry == "nominal":
        return Scenario(entry)
    if entry == "push":
        return Scenario(entry, push=True)
    if entry == "noise":
        return Scenario(entry, ({"observation_noise": {}},))
    for prefix, field_name in _PARAM_SCENARIOS:
        if entry.startswith(prefix) and entry.endswith("%"):
            try:
                scale = 1 + float(entry[len(prefix):-1]) / 100
            except ValueError:
                break
            return Scenario(entry, ({"robot_randomization": {field_name: [scale, scale]}},))
    raise ValueError(f"unknown scenario {entry!r}: use nominal, push, noise, bob_mass±N%, friction±N% "
                     f"or {{name: ..., wrappers: [...]}}")


def scenario_wrappers(sc: Scenario, spec: RobustnessSpec, trajectory: Trajectory) -> list:
    """The wrappers list of a scenario; the push is 0.5–1 × ``push_impulse`` N·s, random sign, at
    ``push_time`` (default: the middle of the trajectory)."""
    wrappers = list(sc.wrappers)
    if sc.push:
        t = 0.5 * trajectory.duration if spec.push_time is None else float(spec.push_time)
        if not 0.0 <= t < trajectory.duration:
            raise ValueError(f"push_time {t} s lies outside the trajectory (0 to {trajectory.duration} s)")
        wrappers.append({"push": {"impulse": [0.5 * spec.push_impulse, spec.push_impulse], "time": [t, t]}})
    return wrappers


def robustness(controllers: Sequence[Any], spec: RobustnessSpec, trajectory: Trajectory = PAPER_TRAJECTORY,
               params: EWIPParams = EWIPParams(), physics_dt: float = 1e-3,
               progress: Callable[[str], None] | None = None, backend: str = "pybullet") -> list[dict[str, Any]]:
    """Each controller under each scenario over ``spec.seeds`` seeds (in ``backend``'s physics): success
    rate and RMS error."""
    rows = []
    for entry in spec.scenarios:
        sc = scenario(entry)
        wrappers = scenario_wrappers(sc, spec, trajectory)
        for c in controllers:
            if progress is not None:
                progress(f"{sc.name}: {c.name}")
            logs = [run_episode(c, trajectory, params, physics_dt, initial_state=DEFAULT_START, wrappers=wrappers,
                                seed=seed, backend=backend) for seed in range(spec.seeds)]
            rms = [log.rms_x_error for log in logs if not log.fell]
            rows.append({
                "scenario": sc.name, "controller": c.name, "seeds": spec.seeds,
                "success_rate": float(np.mean([log.success for log in logs])),
                "rms_x_error_median": float(np.median([log.rms_x_error for log in logs])),
                "final_x_error_median": float(np.median([log.final_x_error for log in logs])),
                "rms_x_error_mean": float(np.mean(rms)) if rms else math.nan,
                "rms_x_error_max": float(np.max(rms)) if rms else math.nan,
                "falls": int(sum(log.fell for log in logs)),
            })
    return rows


def write_robustness(rows: Sequence[dict[str, Any]], out: Path) -> str:
    """Write ``robustness.csv`` / ``robustness.md``; returns the Markdown table."""
    keys = ["scenario", "controller", "seeds", "success_rate", "rms_x_error_median", "final_x_error_median",
            "rms_x_error_mean", "rms_x_error_max", "falls"]
    with open(out / "robustness.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| scenario | controller | seeds | success | median RMS x error [m] | median final error [m] | "
             "RMS x error mean [m] (no fall) | RMS x error max [m] (no fall) | falls |",
             "|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda v: "—" if isinstance(v, float) and math.isnan(v) else f"{v:.4f}"  # noqa: E731
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['controller']} | {r['seeds']} | {r['success_rate']:.0%} | "
                     f"{fmt(r['rms_x_error_median'])} | {fmt(r['final_x_error_median'])} | "
                     f"{fmt(r['rms_x_error_mean'])} | {fmt(r['rms_x_error_max'])} | {r['falls']} |")
    table = "\n".join(lines)
    (out / "robustness.md").write_text(table + "\n")
    return table
