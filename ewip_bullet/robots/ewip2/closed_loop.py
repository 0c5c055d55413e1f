"""A velocity controller driving the two-wheeled robot in PyBullet, and the run's tracking metrics.

:func:`run` steps :class:`.sim.EWIP2Sim` at its physics rate (1 kHz by default) and calls the controller every
``control_dt`` (100 Hz), holding its inputs in between; every control instant's state, command, inputs and the
controller's own time (``time.perf_counter`` around ``act``) are logged. :class:`ClosedLoopRun` gives the RMS
errors of v, ω and h against the command, the energy and whether the robot fell. :func:`run_suite` runs a command
suite, :func:`run_path` a path follower (with the cross-track error). ``engine="mujoco"`` runs the same URDF in
:class:`~.mujoco_sim.EWIP2MuJoCoSim` instead (the same interface and state).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .commands import COMMAND_NAMES, command_suite
from .control import VelocityController, measured
from .path import PurePursuit, cross_track_error, start_state
from .params import EWIP2Params
from .sim import STATE_NAMES, EWIP2Sim
from .task import FALL_ANGLE
from .terrain import put_on, start_state as terrain_start

__all__ = ["ClosedLoopRun", "run", "run_suite", "run_path", "summary", "FALL_PITCH", "ENGINES"]

#: |θ| beyond which the robot has fallen [rad] (the run stops there): the velocity task's fall.
FALL_PITCH = FALL_ANGLE
#: The physics engines a run can use.
ENGINES = ("pybullet", "mujoco")
_I = {name: i for i, name in enumerate(STATE_NAMES)}


@dataclass(frozen=True)
class ClosedLoopRun:
    """One closed-loop run, logged at the control instants (before each ``act``).

    ``t`` (n,) [s], ``states`` (n, 20), ``commands`` (n, 3) (v, ω, h), ``actions`` (n, 4), ``act_times`` (n,) [s]
    (wall clock, ``time.perf_counter``) and ``act_cpu_times`` (n,) [s] (this thread's CPU, ``time.thread_time``:
    without the time the machine gave other processes), ``fell``: whether |θ| passed :data:`FALL_PITCH` (the run
    stops at the first such instant); ``final_state`` (20,): the state the run ended in (after the last step, or
    the one that fell or met ``stop``, which is not logged).
    """

    name: str
    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    actions: np.ndarray
    act_times: np.ndarray
    act_cpu_times: np.ndarray
    fell: bool
    track_width: float
    control_dt: float
    final_state: np.ndarray | None = None

    def achieved(self) -> np.ndarray:
        """(n, 3): the achieved v [m/s], ω [rad/s] and h (mean leg) [m] at each instant."""
        rows = [measured(s, self.track_width) for s in self.states]
        return np.array([[m["v"], m["omega"], m["h"]] for m in rows])

    def rms_errors(self) -> dict[str, float]:
        """RMS of achieved − commanded v [m/s], ω [rad/s] and h [m] over the run, and of the roll [rad]."""
        err = self.achieved() - self.commands
        out = {name: float(np.sqrt(np.mean(err[:, k] ** 2))) for k, name in enumerate(COMMAND_NAMES)}
        out["roll"] = float(np.sqrt(np.mean(self.states[:, _I["roll"]] ** 2)))
        return out

    def energy(self) -> float:
        """The actuators' positive mechanical work [J]: Σ max(0, τ φ̇_rel) + max(0, F l̇) over the run."""
        s = self.states
        # The wheel motors turn their wheels against the body (φ̇ − θ̇), the legs slide along it.
        rates = np.column_stack([s[:, _I["phi_l_dot"]] - s[:, _I["theta_dot"]],
                                 s[:, _I["phi_r_dot"]] - s[:, _I["theta_dot"]], s[:, _I["l_l_dot"]], s[:, _I["l_r_dot"]]])
        return float(np.sum(np.maximum(0.0, self.actions * rates)) * self.control_dt)

    def act_time_stats(self) -> dict[str, float]:
        """The controller's ``act`` time over the run [s]: wall-clock median, p99 and max, and the CPU time's
        median and p99 (``cpu_median``, ``cpu_p99``)."""
        wall, cpu = self.act_times, self.act_cpu_times
        return {"median": float(np.median(wall)), "p99": float(np.percentile(wall, 99)), "max": float(np.max(wall)),
                "cpu_median": float(np.median(cpu)), "cpu_p99": float(np.percentile(cpu, 99))}


def run(controller: VelocityController, duration: float, params: EWIP2Params | None = None,
        state0: np.ndarray | None = None, physics_dt: float = 1e-3, name: str = "run",
        engine: str = "pybullet", terrain=None, stop=None) -> ClosedLoopRun:
    """Run ``controller`` (reset first) on the robot ``params`` (default: the one it was designed for; another tests
    its robustness) in ``engine`` (:data:`ENGINES`) for ``duration`` s from ``state0`` (default: upright at rest at
    the first command's height), on flat ground or on ``terrain`` (:mod:`.terrain`, PyBullet; the default start
    then rests on it). ``stop(state)`` ends the run early at a control instant (that state not logged)."""
    params = controller.params if params is None else params
    n_sub = int(round(controller.control_dt / physics_dt))
    if n_sub < 1 or abs(n_sub * physics_dt - controller.control_dt) > 1e-9:
        raise ValueError(f"physics_dt {physics_dt!r} must divide control_dt {controller.control_dt!r}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if terrain is not None and engine != "pybullet":
        raise ValueError(f"terrain is PyBullet's (engine='pybullet'), got engine={engine!r}")
    if engine == "mujoco":
        from .mujoco_sim import EWIP2MuJoCoSim as Sim  # only here: the MuJoCo backend imports mujoco
    else:
        Sim = EWIP2Sim
    with Sim(params, physics_dt=physics_dt) as sim:
        if terrain is not None:
            put_on(sim, terrain)
        if state0 is None:
            h = float(np.asarray(controller.commands(0.0, sim.rest_state()))[2])
            state0 = sim.rest_state(h, h) if terrain is None else terrain_start(terrain, params, h)
        controller.reset()  # (after the look at the first command: a path follower starts afresh)
        state = sim.reset(state0)
        t_log, states, commands, actions, times, cpu_times = [], [], [], [], [], []
        fell = False
        for k in range(int(round(duration / controller.control_dt))):
            t = k * controller.control_dt
            if abs(state[_I["theta"]]) > FALL_PITCH:
                fell = True
                break
            if stop is not None and stop(state):
                break
            start, start_cpu = time.perf_counter(), time.thread_time()
            action = controller.act(state, t)
            times.append(time.perf_counter() - start)
            cpu_times.append(time.thread_time() - start_cpu)
            t_log.append(t)
            states.append(state)
            commands.append(controller.last_command)
            actions.append(action)
            sim.step(action, n_sub)
            state = sim.state()
    return ClosedLoopRun(name, np.array(t_log), np.array(states), np.array(commands, dtype=float), np.array(actions),
                         np.array(times), np.array(cpu_times), fell, params.track_width, controller.control_dt,
                         np.array(state))


def run_suite(controller: VelocityController, suite: dict | None = None, physics_dt: float = 1e-3,
              engine: str = "pybullet") -> dict[str, ClosedLoopRun]:
    """Run ``controller`` on each command schedule of ``suite`` (default: :func:`.commands.command_suite` of its
    robot), from rest at the schedule's first height, for the schedule's duration; the runs by name. The controller's
    command source is set to each schedule in turn."""
    suite = command_suite(controller.params) if suite is None else suite
    runs = {}
    for name, schedule in suite.items():
        controller.commands = schedule
        runs[name] = run(controller, schedule.duration, physics_dt=physics_dt, name=name, engine=engine)
    return runs


def run_path(controller: VelocityController, follower: PurePursuit, laps: float = 1.0,
             physics_dt: float = 1e-3, engine: str = "pybullet",
             duration: float | None = None) -> tuple[ClosedLoopRun, np.ndarray]:
    """Run ``controller`` following ``follower`` (its command source is set to it) from rest on the path's start,
    for ``laps`` times the path's length at the follower's speed (plus its ramp), or at most ``duration`` s; the run
    and the cross-track error [m] at each instant (:func:`.path.cross_track_error`)."""
    w = follower.waypoints
    closing = np.vstack([w, w[:1]]) if follower.closed else w
    length = float(np.linalg.norm(np.diff(closing, axis=0), axis=1).sum())
    controller.commands = follower
    lap_time = laps * length / follower.speed + follower.ramp_time
    result = run(controller, lap_time if duration is None else min(duration, lap_time), physics_dt=physics_dt,
                 state0=start_state(w, controller.params, follower.height), name="path", engine=engine)
    return result, cross_track_error(w, result.states[:, :2], follower.closed)


def summary(runs: list[ClosedLoopRun]) -> dict[str, float]:
    """RMS errors over the union of ``runs`` (every instant weighted alike) and whether any fell."""
    err = np.vstack([r.achieved() - r.commands for r in runs])
    out = {name: float(np.sqrt(np.mean(err[:, k] ** 2))) for k, name in enumerate(COMMAND_NAMES)}
    out["falls"] = sum(r.fell for r in runs)
    return out

