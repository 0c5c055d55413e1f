"""Agreement of the two-wheeled robot's three: the analytic model (:mod:`.model`), PyBullet (:class:`.sim.EWIP2Sim`)
and MuJoCo (:class:`.mujoco_sim.EWIP2MuJoCoSim`, the same URDF).

Four classes of motion (issue 34), each an initial 20-state and a piecewise-constant input sequence replayed
open loop in each engine and integrated in the model, 0.5 s at 1 kHz; each engine's largest differences from the
model are compared with the same bounds (:data:`TOLERANCE`):

* ``straight``: equal legs and inputs, balancing a lean and extending the legs (the planar robot's case);
* ``turning``: opposite torques from rest, turning in place;
* ``roll``: a leg difference, balancing while the legs part and close again;
* ``combined``: from a lean, driving forward while turning, the legs parting and the body rising.

The open-loop robot falls, so the balancing sequences are planned on the model: an LQR on :func:`.model.linearize`
closed around the model every segment (10 ms), then the inputs alone are replayed in the engines.

The roll stays within about 0.05 rad: changing the leg difference under roll makes the wheels scrub sideways (the
contacts are ``track / cos(roll)`` apart), and the model's Coulomb friction against that scrub takes each wheel's
normal load as half the weight and keeps the contacts' mean from slipping; at larger rolls the loads differ more, and
so does the roll.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

from ...media.plotting import pyplot, save_figure
from . import model
from .params import EWIP2Params
from .sim import STATE_NAMES, EWIP2Sim

#: The entries compared and the largest difference from the model each class may have (issue 34's targets).
TOLERANCE = {"x": 1e-3, "y": 1e-3, "l_l": 1e-3, "l_r": 1e-3, "psi": 2e-3, "theta": 2e-3, "roll": 2e-3}
CLASSES = ("straight", "turning", "roll", "combined")
#: The engines a case runs in, against the model (PyBullet always: the reference of the table).
ENGINES = ("pybullet", "mujoco")
_ENGINE_LABELS = {"pybullet": "PyBullet", "mujoco": "MuJoCo"}
_I = {name: i for i, name in enumerate(STATE_NAMES)}
#: The LQR's state: :data:`.model.LINEAR_STATE_NAMES` without the position and the wheel angles, which the
#: dynamics do not depend on (and x, y cannot be held by a linear law: the wheels cannot move sideways).
LQR_STATE_NAMES = ("psi", "theta", "l_l", "l_r", "v", "omega", "theta_dot", "l_l_dot", "l_r_dot")


@dataclass(frozen=True)
class AgreementCase:
    """An initial 20-state and a piecewise-constant input sequence, one row ``(tau_l, tau_r, f_in_l, f_in_r)`` per
    segment."""

    name: str
    state0: np.ndarray
    inputs: np.ndarray
    segment: float = 0.01

    @property
    def duration(self) -> float:
        return self.segment * len(self.inputs)

    def input_at(self, t: float) -> np.ndarray:
        return self.inputs[min(int(t / self.segment + 1e-9), len(self.inputs) - 1)]


def planned_inputs(state0: np.ndarray, reference, duration: float = 0.5, segment: float = 0.01,
                   params: EWIP2Params = EWIP2Params()) -> np.ndarray:
    """Inputs every ``segment`` s of an LQR closed around the model from ``state0``.

    ``reference(t)`` gives the target of :data:`LQR_STATE_NAMES` at time t (a dict of some of its names; the rest are 0,
    the legs the nominal; another name is refused). The gains are those of the linearisation at the nominal height; inputs are clipped to the
    actuators' limits, as the simulation clips them.
    """
    names = model.LINEAR_STATE_NAMES
    keep = [names.index(n) for n in LQR_STATE_NAMES]
    side = params.side
    A, B = model.linearize(params)
    A, B = A[np.ix_(keep, keep)], B[keep]
    # Weights: angles and legs tight, speeds loose, torques dear (0.5 N·m is all there is).
    Q = np.diag([10.0, 10.0, 1000.0, 1000.0, 1.0, 1.0, 0.1, 1.0, 1.0])
    R = np.diag([100.0, 100.0, 1.0, 1.0])
    K = np.linalg.solve(R, B.T @ scipy.linalg.solve_continuous_are(A, B, Q, R))
    limits = np.array([side.tau_max, side.tau_max, side.f_in_max, side.f_in_max])
    a0 = model.equilibrium_action(params)
    state, inputs = np.asarray(state0, dtype=float), []
    for k in range(int(round(duration / segment))):
        q, u = model.to_coordinates(state, params)
        z = np.concatenate([q, u[:5]])[keep]
        asked = reference(k * segment)
        unknown = set(asked) - set(LQR_STATE_NAMES)
        if unknown:
            raise ValueError(f"reference names {sorted(unknown)}, not among the LQR's state {LQR_STATE_NAMES}")
        target = {"l_l": side.link_length_nominal, "l_r": side.link_length_nominal, **asked}
        error = z - np.array([target.get(n, 0.0) for n in LQR_STATE_NAMES])
        action = np.clip(a0 - K @ error, -limits, limits)
        inputs.append(action)
        _, states = model.simulate(state, action, segment, params, t_eval=np.array([segment]))
        state = states[-1]
    return np.array(inputs)


def cases(params: EWIP2Params = EWIP2Params()) -> list[AgreementCase]:
    """The four classes of motion, in :data:`CLASSES`' order."""
    side = params.side
    nominal = side.link_length_nominal
    weight = side.bob_mass * side.gravity
    straight0 = model.rolling_state(params, theta=0.15, l_l=0.30, l_r=0.30, v=-0.3, l_l_dot=0.1, l_r_dot=0.1)
    straight = planned_inputs(straight0, lambda t: {}, params=params)
    # The legs part by 3 cm (0.05 rad of roll) and close again, while balancing in place.
    part = lambda t, amplitude: amplitude * np.sin(2 * np.pi * t / 0.5)  # noqa: E731
    roll0 = model.rolling_state(params, theta=0.05)
    roll = planned_inputs(roll0, lambda t: {"l_l": nominal + part(t, 0.015), "l_r": nominal - part(t, 0.015)},
                          params=params)
    # From a lean, speeding up to 0.3 m/s while turning at 1 rad/s, the body rising 2 cm and the legs parting.
    combined0 = model.rolling_state(params, theta=0.1, v=0.2, omega=0.8)
    combined = planned_inputs(combined0, lambda t: {
        "v": 0.3, "omega": 1.0, "psi": 0.8 * t,
        "l_l": nominal + 0.04 * t + part(t, 0.008), "l_r": nominal + 0.04 * t - part(t, 0.008)}, params=params)
    return [
        AgreementCase("straight", straight0, straight),
        AgreementCase("turning", model.rolling_state(params), np.array([[-0.05, 0.05, weight, weight]] * 50)),
        AgreementCase("roll", roll0, roll),
        AgreementCase("combined", combined0, combined),
    ]


@dataclass(frozen=True)
class AgreementResult:
    """A case run in the engines and in the model, 20-states at every physics step (``mujoco`` None where not run)."""

    case: AgreementCase
    physics_dt: float
    t: np.ndarray
    bullet: np.ndarray
    model: np.ndarray
    mujoco: np.ndarray | None = None

    @property
    def engines(self) -> tuple[str, ...]:
        """The engines this case ran in, in :data:`ENGINES`' order."""
        return ("pybullet",) if self.mujoco is None else ENGINES

    def max_error(self, name: str, engine: str = "pybullet") -> float:
        """The largest |engine − model| of state entry ``name`` over the run."""
        if engine not in self.engines:
            raise ValueError(f"{self.case.name}: not run in {engine!r} (ran in {self.engines})")
        run = self.bullet if engine == "pybullet" else self.mujoco
        i = _I[name]
        return float(np.abs(run[:, i] - self.model[:, i]).max())

    def errors(self, engine: str = "pybullet") -> dict[str, float]:
        return {name: self.max_error(name, engine) for name in TOLERANCE}

    def within_tolerance(self, engine: str | None = None) -> bool:
        """Whether ``engine`` (default: every engine run) stays within :data:`TOLERANCE` of the model."""
        engines = self.engines if engine is None else (engine,)
        return all(self.max_error(name, e) <= bound for e in engines for name, bound in TOLERANCE.items())


def _replay(sim, case: AgreementCase, per_segment: int) -> np.ndarray:
    """The 20-states of ``case``'s inputs held open loop in ``sim`` (closed after), one row per physics step."""
    with sim:
        rows = [sim.reset(case.state0)]
        for action in case.inputs:
            for _ in range(per_segment):
                sim.step(action)
                rows.append(sim.state())
    return np.array(rows)


def run_case(case: AgreementCase, params: EWIP2Params = EWIP2Params(), physics_dt: float = 1e-3,
             scrub_friction: float = model.SCRUB_FRICTION, engines: tuple[str, ...] = ENGINES) -> AgreementResult:
    """Replay ``case`` open loop in each of ``engines`` and integrate the model with the same inputs
    (``scrub_friction`` as :func:`.model.simulate`'s)."""
    n = int(round(case.segment / physics_dt))
    if abs(n * physics_dt - case.segment) > 1e-12:
        raise ValueError(f"physics_dt {physics_dt!r} must divide the segment {case.segment!r} s")
    engines = tuple(engines)
    if set(engines) - set(ENGINES) or "pybullet" not in engines:
        raise ValueError(f"engines must include pybullet and be among {ENGINES}, got {engines!r}")
    bullet = _replay(EWIP2Sim(params, physics_dt=physics_dt), case, n)
    mujoco = None
    if "mujoco" in engines:
        from .mujoco_sim import EWIP2MuJoCoSim  # imports mujoco, which only this engine needs

        mujoco = _replay(EWIP2MuJoCoSim(params, physics_dt=physics_dt), case, n)
    t = np.arange(len(bullet)) * physics_dt
    breaks = case.segment * np.arange(1, len(case.inputs))
    _, states = model.simulate(case.state0, case.input_at, case.duration, params, t_eval=t, breakpoints=breaks,
                               scrub_friction=scrub_friction)
    return AgreementResult(case, physics_dt, t, bullet, states, mujoco)


#: The table's columns: each a unit and the entries whose worst difference it gives.
_COLUMNS = (("x, y", "[m]", ("x", "y")), ("l_l, l_r", "[m]", ("l_l", "l_r")), ("ψ", "[rad]", ("psi",)),
            ("θ", "[rad]", ("theta",)), ("roll", "[rad]", ("roll",)))


def error_table(results: list[AgreementResult]) -> str:
    """A Markdown table of each engine's largest |engine − model| per class and physics step, with the bounds' row."""
    head = " | ".join(f"max \\|Δ{label}\\| {unit}" for label, unit, _ in _COLUMNS)
    lines = [f"| class | physics dt [s] | engine | {head} | within bounds |",
             "|---|---|---|" + "---|" * (len(_COLUMNS) + 1)]
    for r in results:
        for engine in r.engines:
            cells = " | ".join(f"{max(r.max_error(n, engine) for n in names):.1e}" for _, _, names in _COLUMNS)
            fine = "yes" if r.within_tolerance(engine) else "NO"
            lines.append(f"| {r.case.name} | {r.physics_dt:g} | {_ENGINE_LABELS[engine]} | {cells} | {fine} |")
    bounds = " | ".join(f"{max(TOLERANCE[n] for n in names):g}" for _, _, names in _COLUMNS)
    lines.append(f"| bound (issue 34) | | | {bounds} | |")
    return "\n".join(lines)


def plot(results: list[AgreementResult], path: str | Path) -> Path:
    """Overlay PyBullet (solid), MuJoCo (dotted, where run) and the model (dashed, black) in x, y, ψ, θ, roll and
    the legs, one colour a class."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    panels = (("x", "x [m]"), ("y", "y [m]"), ("psi", "ψ [rad]"), ("theta", "θ [rad]"), ("roll", "roll [rad]"),
              ("l_l", "l_l, l_r [m]"))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, r in enumerate(results):
        colour = colours[k % len(colours)]
        for ax, (name, ylabel) in zip(axes.flat, panels):
            for entry in (("l_l", "l_r") if name == "l_l" else (name,)):
                i = _I[entry]
                ax.plot(r.t, r.bullet[:, i], color=colour, lw=1.5,
                        label=r.case.name if name == "x" and entry == "x" else None)
                if r.mujoco is not None:
                    ax.plot(r.t, r.mujoco[:, i], color=colour, lw=2.5, ls=":", alpha=0.9)
                ax.plot(r.t, r.model[:, i], color="k", lw=0.8, ls="--")
            ax.set_ylabel(ylabel)
    mujoco = " and MuJoCo (dotted)" if all(r.mujoco is not None for r in results) else ""
    axes[0, 0].set_title(f"two-wheeled robot: PyBullet (solid){mujoco}, physics dt {results[0].physics_dt:g} s, "
                         "vs the analytic model (dashed)", loc="left")
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    return save_figure(fig, path)
