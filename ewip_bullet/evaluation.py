"""The paper's comparison: every controller on one trajectory, as numbers, figures and videos.

:func:`load_eval_config` reads a YAML file like ``eval/paper.yaml`` (unknown keys are
errors); :func:`build_controllers` makes the controllers it lists;
:func:`compare` runs each through :func:`~ewip_bullet.runner.run_episode` from
the same start; :func:`metrics` turns a log into the table's row;
:func:`plot_paper_figures`, :func:`torque_heatmaps` and
:func:`~ewip_bullet.video.write_rollout_videos` make the figures and videos;
:func:`robustness` repeats the run under disturbances over several seeds.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import yaml

from .controllers import Controller
from .params import EWIPParams
from .plotting import pyplot, save_figure
from .runner import EpisodeLog, run_episode
from .trajectory import PAPER_TRAJECTORY, Trajectory, paper_trajectory

#: |x − goal| within which the robot counts as arrived [m] (settling time, success).
SETTLE_BAND = 0.05
#: Final |x − goal| a robustness run must reach to count as a success [m].
SUCCESS_BAND = 0.10

# ----------------------------------------------------------------------------- config


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of the comparison: ``kind`` is ``mpc``, ``lqr`` or ``policy`` (needs ``path``)."""

    name: str
    kind: str
    path: str | None = None


@dataclass(frozen=True)
class VideoSpec:
    enabled: bool = True
    fps: float = 30.0
    width: int = 640
    height: int = 480
    workers: int = 2


@dataclass(frozen=True)
class HeatmapSpec:
    enabled: bool = True
    grid: int = 15
    theta_range: tuple[float, float] = (-0.3, 0.3)
    x_range: tuple[float, float] = (-0.3, 0.3)
    theta_dot_range: tuple[float, float] = (-1.5, 1.5)


@dataclass(frozen=True)
class RobustnessSpec:
    seeds: int = 3
    scenarios: tuple[str, ...] = ("push", "noise", "bob_mass-20%", "bob_mass+20%", "friction-30%", "friction+30%")
    push_impulse: float = 0.04
    push_time: float | None = None  # [s]; None: the middle of the trajectory (mid-move on the paper's)


@dataclass(frozen=True)
class EvalConfig:
    controllers: tuple[ControllerSpec, ...]
    trajectory: Trajectory = PAPER_TRAJECTORY
    physics_dt: float = 1e-3
    video: VideoSpec = VideoSpec()
    heatmaps: HeatmapSpec = HeatmapSpec()
    robustness: RobustnessSpec = RobustnessSpec()


def _strict(cls, data: Any, where: str):
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")
    out = {}
    for f in fields(cls):
        if f.name in data:
            value = data[f.name]
            out[f.name] = tuple(value) if isinstance(value, list) else value
    return cls(**out)


def _trajectory_from(data: Any, where: str) -> Trajectory:
    if data == "paper":
        return PAPER_TRAJECTORY
    if isinstance(data, dict) and set(data) <= {"hold", "move", "distance"}:
        return paper_trajectory(**{k: float(v) for k, v in data.items()})
    if isinstance(data, dict) and set(data) == {"waypoints"}:
        return Trajectory.from_waypoints(data["waypoints"], name="custom")
    raise ValueError(f"{where}: trajectory must be 'paper', {{hold, move, distance}} or {{waypoints: [[t, x, z], ...]}}")


def load_eval_config(path: str | Path, root: str | Path | None = None) -> EvalConfig:
    """Read an evaluation config; policy paths are resolved against ``root`` (the config's repo)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"evaluation config not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML ({err})") from err
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    known = {f.name for f in fields(EvalConfig)}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")
    if not data.get("controllers"):
        raise ValueError(f"{path}: 'controllers' must list at least one controller")
    root = Path(root) if root is not None else path.resolve().parent.parent
    specs = []
    for i, c in enumerate(data["controllers"]):
        spec = _strict(ControllerSpec, c, f"{path}: controllers[{i}]")
        if spec.kind not in ("mpc", "lqr", "policy"):
            raise ValueError(f"{path}: controllers[{i}].kind must be mpc, lqr or policy, got {spec.kind!r}")
        if spec.kind == "policy":
            if not spec.path:
                raise ValueError(f"{path}: controllers[{i}] ({spec.name}) is a policy but has no 'path'")
            spec = ControllerSpec(spec.name, spec.kind, str((root / spec.path).resolve()))
        specs.append(spec)
    kwargs: dict[str, Any] = {"controllers": tuple(specs)}
    if "trajectory" in data:
        kwargs["trajectory"] = _trajectory_from(data["trajectory"], f"{path}: trajectory")
    if "physics_dt" in data:
        kwargs["physics_dt"] = float(data["physics_dt"])
    for key, cls in (("video", VideoSpec), ("heatmaps", HeatmapSpec), ("robustness", RobustnessSpec)):
        if key in data:
            kwargs[key] = _strict(cls, data[key] or {}, f"{path}: {key}")
    return EvalConfig(**kwargs)


def build_controllers(config: EvalConfig, trajectory: Trajectory | None = None) -> list[Controller]:
    """Instantiate the listed controllers for ``trajectory`` (default: the config's)."""
    from .controllers import LQRController, MPCController

    trajectory = trajectory or config.trajectory
    out = []
    for spec in config.controllers:
        if spec.kind == "mpc":
            c = MPCController(trajectory)
        elif spec.kind == "lqr":
            c = LQRController(trajectory)
        else:
            if not Path(spec.path).exists():
                raise FileNotFoundError(f"policy of {spec.name!r} not found: {spec.path}")
            from .controllers import load_policy

            try:
                c = load_policy(spec.path, trajectory=trajectory)
            except (OSError, ValueError, KeyError) as err:
                raise ValueError(f"policy of {spec.name!r} at {spec.path} is unreadable: {err}") from err
        c.name = spec.name
        out.append(c)
    return out


# ---------------------------------------------------------------------------- metrics

METRIC_COLUMNS = (
    ("controller", "controller", "{}"),
    ("rms_x_error", "RMS x error [m]", "{:.4f}"),
    ("max_x_error", "max |x error| [m]", "{:.4f}"),
    ("final_x_error", "final |x − goal| [m]", "{:.4f}"),
    ("max_abs_theta", "max |θ| [rad]", "{:.4f}"),
    ("max_x_dot", "max |ẋ| [m/s]", "{:.3f}"),
    ("settle_time", "settle within 5 cm [s]", "{:.2f}"),
    ("wheel_energy", "∫|τ φ̇| dt [J]", "{:.3f}"),
    ("peak_tau", "peak |τ| [N·m]", "{:.3f}"),
    ("peak_f_in", "peak |F_in| [N]", "{:.3f}"),
    ("fell", "fell", "{}"),
    ("compute_median_ms", "compute median [ms]", "{:.3f}"),
    ("compute_p99_ms", "compute p99 [ms]", "{:.3f}"),
)


def metrics(log: EpisodeLog, goal: float | None = None) -> dict[str, Any]:
    """The comparison's row for one episode (see :data:`METRIC_COLUMNS`)."""
    goal = float(log.reference[-1, 0]) if goal is None else goal
    x, x_dot, phi_dot, theta = log.state[:, 0], log.state[:, 5], log.state[:, 8], log.state[:, 2]
    tau, f_in = log.action[:, 0], log.action[:, 1]
    err = x - log.reference[:, 0]
    outside = np.abs(x - goal) > SETTLE_BAND
    if log.fell or outside[-1]:
        settle = math.nan
    else:
        last_out = np.flatnonzero(outside)
        settle = float(log.t[last_out[-1] + 1]) if len(last_out) else float(log.t[0])
    dt = np.diff(log.t, append=log.t[-1])  # each action holds until the next row
    return {
        "controller": log.controller_name,
        "rms_x_error": float(np.sqrt(np.mean(err**2))),
        "max_x_error": float(np.max(np.abs(err))),
        "final_x_error": float(abs(x[-1] - goal)),
        "max_abs_theta": float(np.max(np.abs(theta))),
        "max_x_dot": float(np.max(np.abs(x_dot))),
        "settle_time": settle,
        "wheel_energy": float(np.sum(np.abs(tau * phi_dot) * dt)),
        "peak_tau": float(np.max(np.abs(tau))),
        "peak_f_in": float(np.max(np.abs(f_in))),
        "fell": bool(log.fell),
        "compute_median_ms": float(np.median(log.compute_time) * 1e3),
        "compute_p99_ms": float(np.percentile(log.compute_time, 99) * 1e3),
    }


def write_metrics(rows: Sequence[dict[str, Any]], out: Path) -> str:
    """Write ``metrics.csv`` and ``metrics.md`` into ``out``; returns the Markdown table."""
    keys = [k for k, _, _ in METRIC_COLUMNS]
    with open(out / "metrics.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows([{k: r[k] for k in keys} for r in rows])
    head = "| " + " | ".join(h for _, h, _ in METRIC_COLUMNS) + " |"
    lines = [head, "|" + "---|" * len(METRIC_COLUMNS)]
    for r in rows:
        cells = []
        for k, _, fmt in METRIC_COLUMNS:
            v = r[k]
            cells.append("—" if isinstance(v, float) and math.isnan(v) else fmt.format(v))
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    (out / "metrics.md").write_text(table + "\n")
    return table


# ---------------------------------------------------------------------------- running


def compare(controllers: Sequence[Controller], trajectory: Trajectory = PAPER_TRAJECTORY,
            params: EWIPParams = EWIPParams(), physics_dt: float = 1e-3,
            initial_state: np.ndarray | None = None, duration: float | None = None,
            progress: Callable[[str], None] | None = None, **run_kwargs) -> list[EpisodeLog]:
    """Run each controller from the same start; returns their logs in order."""
    logs = []
    for c in controllers:
        if progress is not None:
            progress(c.name)
        logs.append(run_episode(c, trajectory, params, physics_dt, initial_state=initial_state,
                                duration=duration, **run_kwargs))
    return logs


# ---------------------------------------------------------------------------- figures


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


def torque_grid(controller: Controller, axis_a: tuple[int, np.ndarray], axis_b: tuple[int, np.ndarray],
                params: EWIPParams = EWIPParams()) -> np.ndarray:
    """The controller's first torque command from rest states varied along two state indices.

    Returns an array ``(len(b), len(a))``: row j, column i is τ for state[a] = a_i, state[b] = b_j
    at t = 0 (a fresh :meth:`~Controller.reset` before each).
    """
    (ia, va), (ib, vb) = axis_a, axis_b
    out = np.empty((len(vb), len(va)))
    base = np.zeros(10)
    base[1], base[4] = params.wheel_radius, params.link_length_nominal
    for j, b in enumerate(vb):
        for i, a in enumerate(va):
            s = base.copy()
            s[ia], s[ib] = a, b
            if ia == 0 or ib == 0:
                s[3] = s[0] / params.wheel_radius  # keep φ consistent with rolling
            controller.reset()
            out[j, i] = float(np.clip(controller.act(s, 0.0)[0], -params.tau_max, params.tau_max))
    return out


def torque_heatmaps(controllers: Sequence[Controller], spec: HeatmapSpec, out: Path,
                    params: EWIPParams = EWIPParams()) -> list[Path]:
    """Figs. 10–11: torque response over x × θ and θ̇ × θ initial conditions, one panel per controller."""
    plt = pyplot()
    theta = np.linspace(*spec.theta_range, spec.grid)
    grids = {
        10: ("x", 0, np.linspace(*spec.x_range, spec.grid), "x₀ [m]", "fig10_torque_x_theta.png"),
        11: ("θ̇", 7, np.linspace(*spec.theta_dot_range, spec.grid), "θ̇₀ [rad/s]", "fig11_torque_thetadot_theta.png"),
    }
    paths = []
    for number, (label, index, values, ylabel, name) in grids.items():
        maps = [torque_grid(c, (2, theta), (index, values), params) for c in controllers]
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
    return paths


# ------------------------------------------------------------------------- robustness


@dataclass(frozen=True)
class Scenario:
    """A disturbance: changed plant parameters, a push, or sensor noise."""

    name: str
    params_scale: dict[str, float] = field(default_factory=dict)
    push: bool = False
    noise: bool = False


#: Sensor noise standard deviations per state (x, z, θ, φ, l, then rates).
NOISE_STD = np.array([0.002, 0.0005, 0.005, 0.01, 0.002, 0.01, 0.005, 0.02, 0.05, 0.01])


def scenario(name: str) -> Scenario:
    """Parse a scenario name: ``push``, ``noise``, ``bob_mass±N%``, ``friction±N%``, ``nominal``."""
    if name in ("nominal", "push", "noise"):
        return Scenario(name, push=name == "push", noise=name == "noise")
    for prefix, field_name in (("bob_mass", "bob_mass"), ("friction", "ground_friction")):
        if name.startswith(prefix) and name.endswith("%"):
            try:
                pct = float(name[len(prefix):-1])
            except ValueError:
                break
            return Scenario(name, params_scale={field_name: 1 + pct / 100})
    raise ValueError(f"unknown scenario {name!r}: use nominal, push, noise, bob_mass±N% or friction±N%")


def robustness(controllers: Sequence[Controller], spec: RobustnessSpec, trajectory: Trajectory = PAPER_TRAJECTORY,
               params: EWIPParams = EWIPParams(), physics_dt: float = 1e-3,
               progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Each controller under each scenario over ``spec.seeds`` seeds: success rate and RMS error.

    A seed draws the small start perturbation (θ, θ̇, x), the push's size and sign (a push
    of 0.5–1.0 × ``push_impulse`` N·s on the bob at ``push_time``, by default mid-trajectory),
    and the sensor noise.
    Success: no fall and a final |x − goal| ≤ :data:`SUCCESS_BAND`.
    """
    goal = float(trajectory.x_ref(trajectory.duration))
    push_time = 0.5 * trajectory.duration if spec.push_time is None else float(spec.push_time)
    if "push" in spec.scenarios and not 0.0 <= push_time < trajectory.duration:
        raise ValueError(f"push_time {push_time} s lies outside the trajectory (0 to {trajectory.duration} s)")
    rows = []
    for name in spec.scenarios:
        sc = scenario(name)
        plant = params.replace(**{k: getattr(params, k) * v for k, v in sc.params_scale.items()})
        for c in controllers:
            if progress is not None:
                progress(f"{name}: {c.name}")
            results = []
            for seed in range(spec.seeds):
                rng = np.random.default_rng(seed)
                s0 = np.zeros(10)
                s0[1], s0[4] = plant.wheel_radius, plant.link_length_nominal
                s0[0], s0[2], s0[7] = rng.uniform(-0.01, 0.01), rng.uniform(-0.02, 0.02), rng.uniform(-0.05, 0.05)
                s0[3] = s0[0] / plant.wheel_radius
                impulse = spec.push_impulse * rng.uniform(0.5, 1.0) * rng.choice([-1.0, 1.0])
                hook = None
                if sc.push:
                    def hook(sim, t, _i=impulse, _dt=c.control_dt):
                        if push_time <= t < push_time + _dt - 1e-9:  # once, at the first step after push_time
                            sim.apply_impulse_to_bob(_i)
                observe = (lambda s, r: s + NOISE_STD * r.standard_normal(10)) if sc.noise else None
                log = run_episode(c, trajectory, plant, physics_dt, initial_state=s0, hook=hook,
                                  observe=observe, seed=seed)
                m = metrics(log, goal)
                results.append((not m["fell"] and m["final_x_error"] <= SUCCESS_BAND, m["rms_x_error"], m["fell"]))
            ok = [r[0] for r in results]
            rms = [r[1] for r in results if not r[2]]
            rows.append({
                "scenario": name, "controller": c.name, "seeds": spec.seeds,
                "success_rate": float(np.mean(ok)),
                "rms_x_error_mean": float(np.mean(rms)) if rms else math.nan,
                "rms_x_error_max": float(np.max(rms)) if rms else math.nan,
                "falls": int(sum(r[2] for r in results)),
            })
    return rows


def write_robustness(rows: Sequence[dict[str, Any]], out: Path) -> str:
    """Write ``robustness.csv`` / ``robustness.md``; returns the Markdown table."""
    keys = ["scenario", "controller", "seeds", "success_rate", "rms_x_error_mean", "rms_x_error_max", "falls"]
    with open(out / "robustness.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| scenario | controller | seeds | success | RMS x error mean [m] | RMS x error max [m] | falls |",
             "|---|---|---|---|---|---|---|"]
    fmt = lambda v: "—" if isinstance(v, float) and math.isnan(v) else f"{v:.4f}"  # noqa: E731
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['controller']} | {r['seeds']} | {r['success_rate']:.0%} | "
                     f"{fmt(r['rms_x_error_mean'])} | {fmt(r['rms_x_error_max'])} | {r['falls']} |")
    table = "\n".join(lines)
    (out / "robustness.md").write_text(table + "\n")
    return table
