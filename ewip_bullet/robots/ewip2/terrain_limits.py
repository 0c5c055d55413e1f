"""What the two-wheeled robot can physically do on each terrain of :mod:`.terrain`, measured in PyBullet.

Each measurement sweeps one terrain parameter on a grid under a velocity controller of :mod:`.control` (the LQR;
the MPC where named) and reports the largest value that passed, beside the static bound that physics alone
sets. :func:`measure_all` regenerates ``docs/data/terrain_limits.csv`` (the limits) and
``docs/data/terrain_runs.csv`` (every run)::

    nice -n 10 python -c "from ewip_bullet.robots.ewip2.terrain_limits import measure_all; measure_all('docs/data')"

The runs are :func:`.closed_loop.run` on a terrain (:func:`drive`), with an optional override of the leg forces
for the scripted jump (:class:`StepJump`).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .closed_loop import run
from .commands import CommandSchedule
from .control import LQRVelocityController, MPCVelocityController, VelocityController
from .params import EWIP2Params
from .sim import STATE_NAMES
from .terrain import Rough, SideSlope, Slope, Step, Terrain

__all__ = ["drive", "OverriddenController", "StepJump", "JumpingController", "SlopeCompensation", "IMUSlopeCompensation", "static_bounds", "measure_slopes", "measure_side_slopes", "measure_rough",
           "measure_step", "measure_all", "write_limits"]

_I = {name: i for i, name in enumerate(STATE_NAMES)}
_CONTROLLERS = {"lqr": LQRVelocityController, "mpc": MPCVelocityController}


def drive(terrain: Terrain, controller: VelocityController, duration: float,
          override: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None = None,
          stop: Callable[[np.ndarray], bool] | None = None, physics_dt: float = 1e-3) -> tuple[np.ndarray, bool]:
    """Run ``controller`` on ``terrain`` from :func:`.terrain.start_state` at the first command's height
    (:func:`.closed_loop.run` on the terrain).

    ``override(state, t, action)`` may replace the controller's inputs (it is called after ``act``, so the
    controller's integrals keep running); ``stop(state)`` ends the run early. Returns the states at the control
    instants (n, 20), the one that fell or met ``stop`` included, and whether the robot fell (|θ| past
    :data:`.closed_loop.FALL_PITCH`).
    """
    if override is not None:
        controller = OverriddenController(controller, override)
    result = run(controller, duration, physics_dt=physics_dt, terrain=terrain, stop=stop)
    ended_early = len(result.t) < int(round(duration / controller.control_dt))
    states = np.vstack([result.states, result.final_state]) if ended_early else result.states
    return states, result.fell


class OverriddenController:
    """A velocity controller whose inputs ``override(state, t, action)`` may replace after each ``act`` (the
    controller's own state keeps running); its commands, robot and period are the controller's."""

    def __init__(self, controller, override: Callable[[np.ndarray, float, np.ndarray], np.ndarray]) -> None:
        self.controller, self.override = controller, override
        self.params, self.control_dt = controller.params, controller.control_dt
        self.name = getattr(controller, "name", "velocity")

    commands = property(lambda self: self.controller.commands,
                        lambda self, source: setattr(self.controller, "commands", source))
    last_command = property(lambda self: self.controller.last_command)

    def reset(self) -> None:
        self.controller.reset()

    def act(self, state: np.ndarray, t: float) -> np.ndarray:
        return self.override(state, t, self.controller.act(state, t))


class StepJump:
    """A scripted jump with both legs on top of a velocity controller, as the planar ``JumpController``.

    Approach under the controller; within ``crouch_distance`` of the trigger point both legs are pulled short;
    once the wheels' front is within ``trigger_distance + trigger_lead · v`` of the edge, both legs push at
    +F_max for ``push_time`` (the body strikes the upper stops and lifts the wheels), then pull at −F_max for
    ``tuck_time``; then the controller again. The torques are the controller's throughout. Use as
    :func:`drive`'s ``override``.
    """

    def __init__(self, edge_x: float, params: EWIP2Params = EWIP2Params(), trigger_distance: float = 0.05,
                 trigger_lead: float = 0.15, push_time: float = 0.14, tuck_time: float = 0.12,
                 crouch_distance: float = 0.4) -> None:
        self.edge_x, self.params = float(edge_x), params
        self.trigger_distance, self.trigger_lead = trigger_distance, trigger_lead
        self.push_time, self.tuck_time, self.crouch_distance = push_time, tuck_time, crouch_distance
        self.phase, self._t0 = "approach", 0.0

    def __call__(self, state: np.ndarray, t: float, action: np.ndarray) -> np.ndarray:
        side = self.params.side
        v = max(state[_I["x_dot"]], 0.0)
        to_go = self.edge_x - (state[_I["x"]] + side.wheel_radius) - (self.trigger_distance + self.trigger_lead * v)
        legs = np.array([state[_I["l_l"]], state[_I["l_r"]]])
        legs_dot = np.array([state[_I["l_l_dot"]], state[_I["l_r_dot"]]])
        force = action[2:].copy()
        if self.phase == "approach" and to_go <= 0.0:
            self.phase, self._t0 = "push", t
        if self.phase == "approach" and to_go <= self.crouch_distance:
            # Hold the bob's weight and pull both legs to their shortest, critically damped.
            hold = side.bob_mass * side.gravity * math.cos(state[_I["theta"]])
            force = hold - 40.0 * (legs - side.link_length_min) - 8.0 * legs_dot
        if self.phase == "push":
            if t - self._t0 < self.push_time - 1e-9:
                force = np.full(2, side.f_in_max)
            else:
                self.phase, self._t0 = "tuck", t
        if self.phase == "tuck":
            if t - self._t0 < self.tuck_time - 1e-9:
                force = np.full(2, -side.f_in_max)
            else:
                self.phase = "land"
        return np.concatenate([action[:2], np.clip(force, -side.f_in_max, side.f_in_max)])


class JumpingController(OverriddenController):
    """A velocity controller with :class:`StepJump` on top: the scripted jump at a step's edge ``edge_x`` [m]
    (told, as :class:`SlopeCompensation` is told the slope), the controller's inputs otherwise. A reset
    approaches the edge afresh."""

    def __init__(self, controller, edge_x: float, **jump_options) -> None:
        self._edge_x, self._options = float(edge_x), jump_options
        super().__init__(controller, StepJump(edge_x, controller.params, **jump_options))

    def reset(self) -> None:
        super().reset()
        self.override = StepJump(self._edge_x, self.params, **self._options)


class SlopeCompensation:
    """A velocity controller told the slope: the lean and torques that hold the robot still on it, fed forward.

    Standing still on an incline α along the path, the ground's reaction passes through the wheels' contact,
    R sin α ahead of the axle, so the centre of mass must sit there: the legs and bobs lean by θ_eq with
    m_u l_c sin θ_eq = M R sin α (m_u l_c: the first moment of both bobs at the leg length and both rods about
    the axle), and the motors hold 2 τ = M g R sin α. The wrapped controller sees θ − θ_eq and its torques get
    τ on each wheel; everything else is the controller's. It stands for item 4's slope estimate (known here).
    """

    def __init__(self, controller: VelocityController, angle: float) -> None:
        self.controller, self.angle = controller, float(angle)
        self.params, self.control_dt = controller.params, controller.control_dt
        self.name = getattr(controller, "name", "velocity")

    @property
    def commands(self):
        """The wrapped controller's command source (setting it sets the wrapped controller's)."""
        return self.controller.commands

    @commands.setter
    def commands(self, source) -> None:
        self.controller.commands = source

    @property
    def last_command(self):
        return self.controller.last_command

    def reset(self) -> None:
        self.controller.reset()

    def act(self, state: np.ndarray, t: float) -> np.ndarray:
        side, m = self.params.side, self.params.total_mass
        legs = 0.5 * (state[_I["l_l"]] + state[_I["l_r"]])
        first_moment = 2 * (side.bob_mass * legs + side.rod_mass * side.rod_length / 2)
        theta_eq = math.asin(min(1.0, m * side.wheel_radius * math.sin(self.angle) / first_moment))
        shifted = state.copy()
        shifted[_I["theta"]] -= theta_eq
        action = self.controller.act(shifted, t)
        tau = 0.5 * m * side.gravity * side.wheel_radius * math.sin(self.angle)
        return action + np.array([tau, tau, 0.0, 0.0])


class IMUSlopeCompensation(SlopeCompensation):
    """:class:`SlopeCompensation` on a slope estimated from the IMU and the contact geometry, not told (item 4).

    At rest or at a steady speed on an incline α the centre of mass must sit above the wheels' contact, R sin α
    ahead of the axle, whatever the controller does: the legs' lean θ then satisfies m_u l_c sin θ = M R sin α
    (:class:`SlopeCompensation`'s relation, read backwards). The estimate is that relation applied to the IMU's
    pitch low-passed over ``time_constant`` seconds, α̂ = asin(m_u l_c sin θ̄ / (M R)). Accelerating leans the
    robot too, so θ̄ is the low-pass of θ less the lean of the measured acceleration (the wheels' speed
    differenced over a control period, times the controller's lean per m/s², its feedforward's): a speed step
    is not read as a slope. The estimate starts at 0 (flat) on :meth:`reset`; ``angle`` is the current one.
    """

    def __init__(self, controller: VelocityController, time_constant: float = 2.0) -> None:
        if not (isinstance(time_constant, (int, float)) and math.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f"time_constant must be a positive number of seconds, got {time_constant!r}")
        super().__init__(controller, 0.0)
        self.time_constant = float(time_constant)
        self.lean, self._v = 0.0, None

    def reset(self) -> None:
        super().reset()
        self.angle, self.lean, self._v = 0.0, 0.0, None

    def act(self, state: np.ndarray, t: float) -> np.ndarray:
        side, m = self.params.side, self.params.total_mass
        legs = 0.5 * (state[_I["l_l"]] + state[_I["l_r"]])
        first_moment = 2 * (side.bob_mass * legs + side.rod_mass * side.rod_length / 2)
        psi = float(state[_I["psi"]])
        v = float(state[_I["x_dot"]]) * math.cos(psi) + float(state[_I["y_dot"]]) * math.sin(psi)
        accel = 0.0 if self._v is None else (v - self._v) / self.control_dt
        self._v = v
        slope_lean = float(state[_I["theta"]]) - self.controller.acceleration_lean(legs) * accel
        alpha = min(1.0, self.control_dt / self.time_constant)
        self.lean += alpha * (slope_lean - self.lean)
        ratio = first_moment * math.sin(self.lean) / (m * side.wheel_radius)
        self.angle = math.asin(max(-1.0, min(1.0, ratio)))
        return super().act(state, t)


def static_bounds(params: EWIP2Params = EWIP2Params()) -> dict[str, float]:
    """The bounds physics alone sets, from the parameters (angles in degrees, heights in metres):

    * ``slope_torque``: sin α ≤ 2 τ_max / (M g R), the two motors holding the robot's weight on the incline
      (90 when the ratio is ≥ 1: the torque never binds);
    * ``slope_friction``: tan α ≤ μ, the wheels not slipping (nor the robot sliding sideways on a side slope);
    * ``side_slope_legs``: tan β ≤ Δl_max / track, the legs' travel levelling the body (level, the legs are
      vertical and the wheels ``track`` apart across the incline, so their grounds differ by track · tan β);
    * ``step_friction``: the wheel driven quasi-statically onto an edge of height H: the contact's normal leans
      γ from vertical, cos γ = (R − H)/R, and the (vertical) reaction stays in the friction cone while tan γ ≤ μ:
      H ≤ R (1 − cos atan μ);
    * ``step_torque``: the same with the torque, M g R sin γ / 2 ≤ τ_max per wheel.
    """
    side = params.side
    m, g, r, mu = params.total_mass, side.gravity, side.wheel_radius, side.ground_friction
    ratio = 2 * side.tau_max / (m * g * r)
    travel = side.link_length_max - side.link_length_min
    sin_gamma = min(1.0, 2 * side.tau_max / (m * g * r))
    return {
        "slope_torque": 90.0 if ratio >= 1 else math.degrees(math.asin(ratio)),
        "slope_friction": math.degrees(math.atan(mu)),
        "side_slope_legs": math.degrees(math.atan(travel / params.track_width)),
        "step_friction": r * (1 - math.cos(math.atan(mu))),
        "step_torque": r * (1 - math.sqrt(1 - sin_gamma**2)),
    }


def _controller(name: str, knots, params: EWIP2Params, angle: float = 0.0):
    """``lqr`` / ``mpc`` on the schedule ``knots``; ``+slope`` wraps it in :class:`SlopeCompensation` (told
    ``angle``), ``+imu`` in :class:`IMUSlopeCompensation` (estimating it)."""
    base = _CONTROLLERS[name.split("+")[0]](CommandSchedule(knots, name), params)
    if name.endswith("+slope"):
        return SlopeCompensation(base, angle)
    return IMUSlopeCompensation(base) if name.endswith("+imu") else base


def _row(family, test, controller, value, ok, metric, metric_name):
    return {"family": family, "test": test, "controller": controller, "value": value, "success": int(ok),
            "metric": round(float(metric), 5), "metric_name": metric_name}


def measure_slopes(angles_deg: Sequence[float] = (2, 4, 6, 8, 10, 15, 20, 25, 30), controllers=("lqr", "lqr+slope"),
                   params: EWIP2Params = EWIP2Params(), speed: float = 0.3) -> list[dict]:
    """Hold still (5 s) and climb at ``speed`` (6 s; and descend: negative angles) on each slope.

    Held: no fall and |v| ≤ 0.02 m/s over the last second. Climbed: no fall and the mean v over the last 2 s
    within 0.05 m/s of ``speed``.
    """
    h, rows = params.side.link_length_nominal, []
    for name in controllers:
        for a in angles_deg:
            angle = math.radians(a)
            states, fell = drive(Slope(angle), _controller(name, [(0, 0, 0, h)], params, angle), 5.0)
            v = abs(np.mean(states[-100:, _I["x_dot"]]))
            rows.append(_row("slope", "hold", name, a, not fell and v <= 0.02, v, "|v| last 1 s [m/s]"))
            for sign, test in ((1, "climb"), (-1, "descend")):
                knots = [(0, 0, 0, h), (1.0, speed, 0, h)]
                controller = _controller(name, knots, params, sign * angle)
                states, fell = drive(Slope(sign * angle), controller, 6.0)
                v = np.mean(states[-200:, _I["x_dot"]]) / math.cos(math.radians(a)) if not fell else 0.0
                rows.append(_row("slope", f"{test} {speed:g} m/s", name, a, not fell and abs(v - speed) <= 0.05,
                                 v, "v along the incline, last 2 s [m/s]"))
    return rows


def measure_side_slopes(angles_deg: Sequence[float] = (5, 10, 15, 20, 25, 30, 35), controllers=("lqr",),
                        params: EWIP2Params = EWIP2Params()) -> list[dict]:
    """Stand (4 s) on each side slope, starting square to it (rolled with it); levelled: no fall, the roll's RMS
    over the last second ≤ 2° and the lateral slide |y| ≤ 5 cm."""
    h, rows = params.side.link_length_nominal, []
    for name in controllers:
        for a in angles_deg:
            states, fell = drive(SideSlope(math.radians(a)), _controller(name, [(0, 0, 0, h)], params), 4.0)
            roll = math.degrees(math.sqrt(np.mean(states[-100:, _I["roll"]] ** 2)))
            slide = abs(states[-1, _I["y"]])
            rows.append(_row("side_slope", "level", name, a, not fell and roll <= 2.0 and slide <= 0.05, roll,
                             "roll RMS last 1 s [deg]"))
    return rows


def measure_rough(amplitudes: Sequence[float] = (0.005, 0.01, 0.02, 0.03, 0.04, 0.05), seeds: Sequence[int] = (0, 1, 2),
                  params: EWIP2Params = EWIP2Params(), speed: float = 0.3, wavelength: float = 0.3) -> list[dict]:
    """Drive 2 m at ``speed`` under the LQR over rough ground of each amplitude and seed (at most 12 s)."""
    h, rows = params.side.link_length_nominal, []
    for amplitude in amplitudes:
        for seed in seeds:
            knots = [(0, 0, 0, h), (1.0, speed, 0, h)]
            states, fell = drive(Rough(amplitude, wavelength, seed), _controller("lqr", knots, params), 12.0,
                                 stop=lambda s: s[_I["x"]] >= 2.0)
            x = states[-1, _I["x"]]
            rows.append(_row("rough", f"drive 2 m at {speed:g} m/s, seed {seed}", "lqr", amplitude,
                             not fell and x >= 2.0, x, "distance driven [m]"))
    return rows


def measure_step(heights: Sequence[float] = (0.01, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08),
                 speeds: Sequence[float] = (0.3, 0.6, 0.9), params: EWIP2Params = EWIP2Params()) -> list[dict]:
    """Drive into a step 0.8 m ahead at each speed (reached after 1 s), under the LQR alone and with
    :class:`StepJump`; climbed: no fall and the wheels on top, 0.2 m past the edge, within 6 s."""
    h, r, rows = params.side.link_length_nominal, params.side.wheel_radius, []
    for speed in speeds:
        for height in heights:
            step = Step(height, 0.8)
            for test in ("drive", "jump"):
                knots = [(0, 0, 0, h), (1.0, speed, 0, h)]
                override = StepJump(step.distance, params) if test == "jump" else None
                states, fell = drive(step, _controller("lqr", knots, params), 6.0, override=override,
                                     stop=lambda s: s[_I["x"]] >= step.distance + 0.2)
                x, z = states[-1, _I["x"]], states[-1, _I["z"]]
                ok = not fell and x >= step.distance + 0.2 and z >= height + 0.5 * r
                rows.append(_row("step", f"{test} at {speed:g} m/s", "lqr", height, ok, x, "x reached [m]"))
    return rows


def _limits(rows: list[dict], bounds: dict[str, float]) -> list[dict]:
    """The largest passing value per (family, test, controller) below the first failure, with its bound."""
    bound_of = {"slope": ("slope_friction", "tan a <= mu (torque: sin a <= 2 tau_max/(M g R) gives "
                          f"{bounds['slope_torque']:.1f} deg)"),
                "side_slope": ("side_slope_legs", f"atan(dl_max/track) (friction tan b <= mu: "
                               f"{bounds['slope_friction']:.1f} deg)"),
                "rough": (None, "none (bumps < wheel radius)"),
                "step": ("step_friction", f"R(1 - cos atan mu), quasi-static (torque: {bounds['step_torque']:.4f} m)")}
    keys = sorted({(r["family"], r["test"].split(", seed")[0], r["controller"]) for r in rows}, key=str)
    out = []
    for family, test, controller in keys:
        runs = [r for r in rows if r["family"] == family and r["test"].startswith(test) and r["controller"] == controller]
        values = sorted({r["value"] for r in runs})
        best = None
        for v in values:  # every run at a value must pass (all seeds), and every smaller value
            if all(r["success"] for r in runs if r["value"] == v):
                best = v
            else:
                break
        key, why = bound_of[family]
        unit = "m" if family in ("rough", "step") else "deg"
        note = ("every value of the grid passed: the limit is at least this" if best == values[-1]
                else "no value of the grid passed" if best is None else "the next value of the grid failed")
        out.append({"family": family, "test": test, "controller": controller,
                    "measured_limit": "" if best is None else best, "unit": unit, "note": note,
                    "grid": " ".join(f"{v:g}" for v in values),
                    "static_bound": "" if key is None else round(bounds[key], 4), "bound": why})
    return out


def _write(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def measure_all(out_dir: str | Path = "docs/data", params: EWIP2Params = EWIP2Params(),
                mpc: bool = False) -> list[dict]:
    """Every measurement; writes ``terrain_runs.csv`` and ``terrain_limits.csv`` into ``out_dir`` and returns
    the limits. ``mpc`` adds the MPC on the slopes and side slopes (slower)."""
    controllers = ("lqr", "lqr+slope", "mpc", "mpc+slope") if mpc else ("lqr", "lqr+slope")
    rows = (measure_slopes(controllers=controllers, params=params)
            + measure_side_slopes(controllers=[c for c in controllers if "+" not in c], params=params)
            + measure_rough(params=params) + measure_step(params=params))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write(out_dir / "terrain_runs.csv", rows)
    return write_limits(out_dir / "terrain_runs.csv", out_dir / "terrain_limits.csv", params)


def write_limits(runs_csv: str | Path, out_csv: str | Path, params: EWIP2Params = EWIP2Params()) -> list[dict]:
    """The limits table (``terrain_limits.csv``) from a runs table (``terrain_runs.csv``), without rerunning."""
    with open(runs_csv, newline="") as f:
        rows = [{**r, "value": float(r["value"]), "success": int(r["success"])} for r in csv.DictReader(f)]
    limits = _limits(rows, static_bounds(params))
    _write(Path(out_csv), limits)
    return limits
