"""Run any controller through the E-WIP env along a trajectory, and log the episode.

:func:`run_episode` resets the controller, then every ``controller.control_dt`` it reads the state, asks the
controller for ``(tau, f_in)``, clips it to the actuator limits and holds it (zero-order hold) for
``control_dt / physics_dt`` physics steps, through :class:`~ewip_bullet.envs.EWIPEnv` and any disturbance
wrappers, so that training and evaluation share one simulation, one fall test and one set of disturbances. Each row of the :class:`EpisodeLog` is one control step: the
time, the true state, the reference, the action as applied and the wall time of the ``act`` call.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import task
from .envs import EWIPEnv
from .envs.jump import EWIPJumpEnv
from .envs.wrappers import apply_wrappers
from .robots.ewip.params import EWIPParams
from .task import FALL_ANGLE, StartDistribution, is_success, rest_state, rms_x_error
from .task import goal as task_goal
from .trajectory import Trajectory

__all__ = ["EpisodeLog", "run_episode", "FALL_ANGLE"]


@dataclass
class EpisodeLog:
    """One episode, one row per control step.

    Attributes:
        t: (N,) trajectory time of each row [s], ``k · control_dt``.
        state: (N, 10) true state at ``t`` (before the action).
        reference: (N, 2) ``(x_ref, z_ref)`` at ``t``.
        action: (N, 2) ``(tau, f_in)`` computed at ``t`` and applied after clipping on ``[t, t + dt)``;
            the last row's action is computed but the episode ends there.
        compute_time: (N,) wall time of each ``act`` call [s].
        controller_name: the controller's ``name``.
        fell: whether |θ| exceeded :data:`FALL_ANGLE` (the episode then stopped at that row), or the
            simulation state stopped being finite (``info["physics_error"]``; the episode stopped before it), or
            the analytic backend's no-slip model stopped holding (``info["model_invalid"]``, likewise).
        control_dt, physics_dt: the periods used [s].
        goal: x_ref at the planned end of the run [m] (:func:`ewip_bullet.task.goal`).
        info: per-step extras, each a length-N list or array (``solver_status`` when the controller has
            a ``last_status``; ``observed_state`` when an observation-noise wrapper was used).
        rewards: the env's reward of each step taken (one per step, so N − 1, or N where the last step
            ended the run without a row), where the run recorded them (``run_episode(env_options=...)``);
            else None.
    """

    t: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    action: np.ndarray
    compute_time: np.ndarray
    controller_name: str = "controller"
    fell: bool = False
    control_dt: float = float("nan")
    physics_dt: float = float("nan")
    goal: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict)
    rewards: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        n = len(self.t)
        shapes = {"state": (n, 10), "reference": (n, 2), "action": (n, 2), "compute_time": (n,)}
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ValueError(f"EpisodeLog.{name} must have shape {shape}, got {value.shape}")
            setattr(self, name, value)
        for key, value in self.info.items():
            if len(value) != n:
                raise ValueError(f"EpisodeLog.info[{key!r}] must have {n} entries, got {len(value)}")
        if self.rewards is not None:
            self.rewards = np.asarray(self.rewards, dtype=float)
            if self.rewards.shape not in ((max(n - 1, 0),), (n,)):
                raise ValueError(f"EpisodeLog.rewards must have {n - 1} or {n} entries, got {self.rewards.shape}")

    def __len__(self) -> int:
        return len(self.t)

    # ------------------------------------------------------------- metrics
    @property
    def x_error(self) -> np.ndarray:
        """x − x_ref per row [m]."""
        return self.state[:, 0] - self.reference[:, 0]

    @property
    def rms_x_error(self) -> float:
        """Root-mean-square x tracking error over the episode [m] (:func:`ewip_bullet.task.rms_x_error`)."""
        return rms_x_error(self.x_error)

    @property
    def max_abs_theta(self) -> float:
        """Largest |θ| over the episode [rad]."""
        return float(np.max(np.abs(self.state[:, 2])))

    @property
    def final_x_error(self) -> float:
        """|x − goal| at the last row [m] (:func:`ewip_bullet.task.final_x_error`; ``goal`` is where the
        run should have ended, so a fall is judged against it, not the reference where it fell)."""
        goal = self.goal if math.isfinite(self.goal) else float(self.reference[-1, 0])
        return float(abs(self.state[-1, 0] - goal))

    @property
    def success(self) -> bool:
        """No fall and a final error within :data:`ewip_bullet.task.SUCCESS_TOLERANCE` (:func:`~ewip_bullet.task.is_success`)."""
        return is_success(self.fell, self.final_x_error)

    def summary(self) -> dict[str, float]:
        """The headline figures: RMS/final x error, max |θ|, and act time median / p99 (s)."""
        return {
            "rms_x_error": self.rms_x_error,
            "max_abs_theta": self.max_abs_theta,
            "final_x_error": self.final_x_error,
            "compute_median": float(np.median(self.compute_time)),
            "compute_p99": float(np.percentile(self.compute_time, 99)),
            "fell": bool(self.fell),
            "success": self.success,
        }

    # ------------------------------------------------------------------ IO
    def save(self, path: str | Path) -> Path:
        """Write the log as a ``.npz`` file (numpy only, no pickles); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # (a log without rewards saves none: the eval logs stay as they were)
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if f.name != "info" and getattr(self, f.name) is not None}
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        for key, value in self.info.items():
            arrays["info__" + key] = np.asarray(value)
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "EpisodeLog":
        """Read a log written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            kwargs: dict[str, Any] = {}
            info: dict[str, Any] = {}
            for key in data.files:
                value = data[key]
                if key.startswith("info__"):
                    info[key[6:]] = value.tolist() if value.dtype.kind == "U" else value
                else:
                    kwargs[key] = value
        kwargs["controller_name"] = str(kwargs["controller_name"])
        kwargs["fell"] = bool(kwargs["fell"])
        kwargs["control_dt"] = float(kwargs["control_dt"])
        kwargs["physics_dt"] = float(kwargs["physics_dt"])
        kwargs["goal"] = float(kwargs.get("goal", math.nan))
        return cls(info=info, **kwargs)


def run_episode(
    controller,
    trajectory: Trajectory | None = None,
    params: EWIPParams | None = None,
    physics_dt: float = 1e-3,
    initial_state: np.ndarray | StartDistribution | None = None,
    duration: float | None = None,
    wrappers: Sequence[Any] | None = None,
    seed: int | None = None,
    stop_on_fall: bool = True,
    backend: str = "pybullet",
    terrain: Any = None,
    env_options: dict[str, Any] | None = None,
) -> EpisodeLog:
    """Drive ``controller`` through a fresh :class:`~ewip_bullet.envs.EWIPEnv` and log every control step.

    The env is the training env (same physics, same fall test, same disturbance wrappers), so that an
    evaluation judges a controller as training did. The controller sees the env's measured state
    (``info["state"]``, in float64: the true state unless an :class:`~ewip_bullet.envs.wrappers.ObservationNoise` is in
    ``wrappers``) and its ``(tau, f_in)`` is applied through the env's normalised action.

    Args:
        controller: anything with ``reset()``, ``act(state, t) -> (tau, f_in)``, ``control_dt`` and
            ``name`` (a :class:`~ewip_bullet.controllers.Controller`).
        trajectory: the reference to log; defaults to the controller's own ``trajectory`` (the paper's
            for the default controllers). A different one than the controller tracks is an error.
        params: the simulated robot; defaults to the controller's ``params`` (``EWIPParams()`` for the
            default controllers). Pass other values to test a controller against a mismatched plant.
        physics_dt: physics step [s]; ``controller.control_dt`` must be a whole multiple of it.
        initial_state: the 10-state to start from, or a :class:`~ewip_bullet.task.StartDistribution`
            to draw it from (a generator of its own, derived from ``seed``; default:
            :func:`~ewip_bullet.task.rest_state`, exactly).
        duration: episode length [s] (default: the trajectory's duration). Rows run at
            t = 0, dt, …, duration inclusive, so the last row holds the state at ``duration``.
        wrappers: a ``wrappers:`` list of :func:`~ewip_bullet.envs.wrappers.apply_wrappers`
            (``[{"push": {...}}, {"observation_noise": {}}]``) or callables ``env -> env``.
        seed: seeds the env (the start draw and every wrapper's draws).
        stop_on_fall: stop at the first row with |θ| > :data:`FALL_ANGLE` (``fell`` is set either way).
        backend: the env's physics, ``"pybullet"``, ``"mujoco"`` or ``"analytic"``.
        terrain: a :class:`~ewip_bullet.envs.jump.StepTerrain` (or a mapping of its fields): run in
            ``EWIP-Jump-v0``'s world, a step up across the path; the run also ends if the wheel stalls at
            the step's face (``info["stalled"]``).
        env_options: further options of the env, as a training config's ``env_kwargs`` give them (the reward,
            the bound on |x|, …): the run then also ends where the env ends the episode otherwise, e.g. past
            ``max_abs_x`` (``info["terminated"]``), and the log holds each step's reward (:attr:`EpisodeLog.rewards`), as
            the training evaluation reads them (:func:`ewip_bullet.training.runlog.evaluate_paper`).
    """
    dt = float(controller.control_dt)
    trajectory, params = _plant(controller, trajectory, params)
    if not (np.isfinite(physics_dt) and physics_dt > 0):
        raise ValueError(f"physics_dt must be positive, got {physics_dt!r}")
    ratio = dt / physics_dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"control_dt ({dt}) must be a whole multiple of physics_dt ({physics_dt})")
    duration = trajectory.duration if duration is None else float(duration)
    if not (np.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be non-negative, got {duration!r}")
    n_steps = int(round(duration / dt))
    if isinstance(initial_state, StartDistribution):
        # Its own stream: the env (and its wrappers) are seeded with ``seed`` itself.
        start = initial_state.sample(np.random.default_rng(None if seed is None else [int(seed), 1]), params)
    else:
        start = rest_state(params) if initial_state is None else np.asarray(initial_state, dtype=float)
    clash = sorted(set(env_options or ()) & set(_RUN_ARGUMENTS))
    if clash:
        raise ValueError(f"env_options {clash}: run_episode sets them itself (its arguments of those names)")
    # Only a fall ends a run here (no |x| bound) unless env_options give one: the evaluation judges the rest.
    env = _episode_env(terrain, wrappers, params=params, trajectory=trajectory, control_dt=dt, physics_dt=physics_dt,
                       **{"max_abs_x": math.inf, **(env_options or {})}, backend=backend)
    rows = _Rows(controller, np.array(env.unwrapped.action_scale), rewards=env_options is not None)
    try:
        _drive(env, controller, rows, start, seed, n_steps, dt, stop_on_fall)
    finally:
        env.close()
    return rows.log(controller, dt, physics_dt, task_goal(trajectory, duration))


#: The env settings of run_episode's own arguments (env_options may not set them).
_RUN_ARGUMENTS = ("params", "trajectory", "control_dt", "physics_dt", "backend", "terrain")


def _episode_env(terrain: Any, wrappers: Sequence[Any] | None, **options: Any):
    """A fresh env of the run, under its wrappers: EWIP-Jump-v0's world (a step up across the path) with a
    ``terrain``, else the tracking task's."""
    env = EWIPEnv(**options) if terrain is None else EWIPJumpEnv(terrain=terrain, **options)
    for w in wrappers or ():
        env = w(env) if callable(w) else apply_wrappers(env, [w])
    return env


def _plant(controller, trajectory: Trajectory | None, params: EWIPParams | None) -> tuple[Trajectory, EWIPParams]:
    """The reference and the robot of a run: the given ones, else the controller's."""
    if trajectory is None:
        trajectory = getattr(controller, "trajectory", None)
        if trajectory is None:
            raise ValueError("the controller has no trajectory; pass trajectory=")
    elif getattr(controller, "trajectory", trajectory) != trajectory:
        raise ValueError("trajectory differs from the one the controller tracks; build the controller with it")
    if params is None:
        params = getattr(controller, "params", None) or EWIPParams()
    return trajectory, params


class _Rows:
    """An episode's rows as they are driven, and how it ended (the flags of :attr:`EpisodeLog.info`)."""

    def __init__(self, controller, scale: np.ndarray, rewards: bool) -> None:
        self.scale = scale
        self.ts, self.states, self.refs, self.actions, self.times, self.statuses, self.observed = \
            [], [], [], [], [], [], []
        self.rewards: list[float] | None = [] if rewards else None
        self.has_status = hasattr(controller, "last_status")
        self.has_noise = False
        self.fell = False
        self.ended: str | None = None   # "physics_error", "model_invalid", "stalled" or "terminated"

    def add(self, t: float, state, reference, action, elapsed: float, status, seen) -> None:
        self.ts.append(t)
        self.states.append(state)
        self.refs.append(reference)
        self.actions.append(action * self.scale)
        self.times.append(elapsed)
        if self.has_status:
            self.statuses.append(status)
        self.observed.append(seen)

    def log(self, controller, dt: float, physics_dt: float, goal: float) -> EpisodeLog:
        n = len(self.ts)
        info_out: dict[str, Any] = {}
        if self.ended is not None:
            # physics_error: the state after the last row was not finite; model_invalid: the step after the
            # last row slipped; stalled, terminated: at the last row.
            info_out[self.ended] = [False] * (n - 1) + [True]
        if self.has_status:
            info_out["solver_status"] = self.statuses
        if self.has_noise:
            info_out["observed_state"] = np.asarray(self.observed)
        return EpisodeLog(
            t=np.asarray(self.ts), state=np.asarray(self.states), reference=np.asarray(self.refs),
            action=np.asarray(self.actions), compute_time=np.asarray(self.times),
            controller_name=str(getattr(controller, "name", "controller")), fell=self.fell, control_dt=dt,
            physics_dt=float(physics_dt), goal=goal, info=info_out,
            rewards=None if self.rewards is None else np.asarray(self.rewards, dtype=float),
        )


def _drive(env, controller, rows: _Rows, start: np.ndarray, seed: int | None, n_steps: int, dt: float,
           stop_on_fall: bool) -> None:
    """The episode: every ``dt`` the controller acts on the measured state, the env steps."""
    obs, info = env.reset(seed=seed, options={"state": start})
    controller.reset()
    for k in range(n_steps + 1):
        t = k * dt
        state = np.array(info["state"], dtype=float)
        # float64 measurements (the observation itself is float32)
        seen = np.array(info.get("observed_state", state), dtype=float)
        rows.has_noise = rows.has_noise or "observed_state" in info
        t0 = time.perf_counter()
        tau, f_in = controller.act(seen, t)
        elapsed = time.perf_counter() - t0
        a = np.clip(np.array([tau, f_in], dtype=float) / rows.scale, -1.0, 1.0)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{getattr(controller, 'name', 'controller')}.act returned a non-finite "
                             f"action {(tau, f_in)} at t = {t:.3f} s")
        rows.add(t, state, info["reference"], a, elapsed, str(controller.last_status) if rows.has_status else None,
                 seen)
        if task.fell(state):   # |θ| > FALL_ANGLE, the env's own test
            rows.fell = True
            if stop_on_fall:
                return
        if k == n_steps:
            return
        obs, reward, terminated, _, info = env.step(a)
        if rows.rewards is not None:
            rows.rewards.append(float(reward))
        if info["physics_error"]:
            # The physics blew up: end the episode as a fall instead of blaming the controller.
            rows.ended, rows.fell = "physics_error", True
            return
        if info["model_invalid"]:
            # The analytic backend's no-slip model stopped holding: what follows is not physics.
            rows.ended, rows.fell = "model_invalid", True
            return
        # EWIP-Jump-v0: the wheel stalled against the step's face; or the env ended the episode otherwise than
        # by a fall, which the next row would see (past env_options' bound on |x|). The run ends there, with
        # the row it ended at.
        ended = "stalled" if info.get("stalled") else "terminated" if terminated and not task.fell(info["state"]) \
            else None
        if ended is not None:
            rows.ended = ended
            last = rows.statuses[-1] if rows.has_status else None
            rows.add((k + 1) * dt, np.array(info["state"], dtype=float), info["reference"], a, 0.0, last,
                     np.array(info.get("observed_state", info["state"]), dtype=float))
            return
