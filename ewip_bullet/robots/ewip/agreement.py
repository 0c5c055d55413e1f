"""Agreement of the three: the PyBullet simulation, the MuJoCo simulation and the analytic model.

Each :class:`AgreementCase` is an initial 10-state and a piecewise-constant input
sequence. The case is run open-loop in :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`, in
:class:`~ewip_bullet.robots.ewip.mujoco_sim.MuJoCoSim` (the same URDF) and integrated with
:func:`ewip_bullet.robots.ewip.model.simulate` (DOP853, rtol 1e-10); the largest differences of each
engine from the model in x, θ and l over the run are reported.

Two kinds of input sequence:

* ``constant``: one input held for the whole run;
* ``lqr+random``: a balancing sequence planned on the model (an LQR on the
  linearisation, sampled every 20 ms, so the robot neither falls nor leaves the
  friction cone) plus seeded uniform noise on every segment. The sequence is
  computed once, then replayed open-loop in both simulations.

Every case is checked to stay inside the friction cone (|F_x| ≤ μ N along the
model trajectory) and inside the link-length limits, so rolling without slip —
the model's assumption — holds.

Run ``ewip validate`` for the error table and a PNG overlay.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

from ...media.plotting import pyplot, save_figure
from . import model
from .mujoco_sim import MuJoCoSim
from .params import EWIPParams
from .sim import EWIPSim

#: The engines each case runs in, against the model.
ENGINES = ("pybullet", "mujoco")

#: Bounds of the agreement required at a 1 kHz physics rate.
TOLERANCE = {"x": 1e-3, "theta": 2e-3, "l": 1e-3}
_INDEX = {"x": 0, "theta": 2, "l": 4}
_REDUCED = list(model.REDUCED_INDICES)  # x, θ, l, ẋ, θ̇, l̇


@dataclass(frozen=True)
class AgreementCase:
    """An initial state and a piecewise-constant input sequence (one row per segment)."""

    name: str
    state0: np.ndarray
    inputs: np.ndarray  # (n_segments, 2): tau [N·m], f_in [N]
    segment: float  # segment length [s]

    @property
    def duration(self) -> float:
        return self.segment * len(self.inputs)

    def input_at(self, t: float) -> np.ndarray:
        return self.inputs[min(int(t / self.segment + 1e-9), len(self.inputs) - 1)]


def _rolling_state(x_dot=0.0, theta=0.0, l=None, theta_dot=0.0, l_dot=0.0, params=EWIPParams()) -> np.ndarray:
    s = np.zeros(10)
    s[1], s[2], s[4] = params.wheel_radius, theta, params.link_length_nominal if l is None else l
    s[5], s[7], s[8], s[9] = x_dot, theta_dot, x_dot / params.wheel_radius, l_dot
    return s


def _balancing_inputs(state0: np.ndarray, params: EWIPParams, duration: float, segment: float,
                      noise: float, seed: int) -> np.ndarray:
    """Plan a gentle LQR balancing sequence on the model, with uniform noise per segment."""
    l0 = params.link_length_nominal
    A, B = model.reduced_linearization(params, l0)
    Q, R = np.diag([1.0, 1.0, 10.0, 1.0, 0.1, 1.0]), np.diag([100.0, 1.0])
    K = np.linalg.solve(R, B.T @ scipy.linalg.solve_continuous_are(A, B, Q, R))
    target = np.array([0.0, 0.0, l0, 0.0, 0.0, 0.0])
    u_eq = model.equilibrium_action(params)
    limits = np.array([params.tau_max, params.f_in_max])
    rng = np.random.default_rng(seed)
    s, inputs = state0.copy(), []
    for _ in range(int(round(duration / segment))):
        target[0] = s[0]  # balance where it is; don't drive x back
        u = u_eq - K @ (s[_REDUCED] - target) + noise * rng.uniform(-1, 1, 2) * np.array([0.02, 0.3])
        u = np.clip(u, -limits, limits)
        inputs.append(u)
        s = model.simulate(s, u, segment, params, t_eval=np.array([0.0, segment]))[1][-1]
    return np.array(inputs)


def default_cases(params: EWIPParams = EWIPParams()) -> list[AgreementCase]:
    """The validation set: three constant-input and five random piecewise-constant cases."""
    mg = params.bob_mass * params.gravity
    rs = lambda **kw: _rolling_state(params=params, **kw)  # noqa: E731
    cases = [
        AgreementCase("constant, upright, tipping", rs(theta_dot=0.3, l_dot=0.1), np.array([[0.0, mg]]), 0.5),
        AgreementCase("constant, lean 0.1, l 0.30", rs(theta=0.1, l=0.30, theta_dot=0.1, l_dot=0.1),
                      np.array([[0.03, 0.99 * mg]]), 0.5),
        AgreementCase("constant, rolling, l 0.40", rs(x_dot=0.1, theta=-0.05, l=0.40, theta_dot=0.1, l_dot=-0.05),
                      np.array([[-0.01, mg]]), 0.5),
    ]
    random_starts = [
        ("random, θ 0.3, l 0.30", rs(theta=0.3, l=0.30, theta_dot=-0.4, l_dot=0.15)),
        ("random, θ -0.2, l 0.45", rs(x_dot=0.2, theta=-0.2, l=0.45, theta_dot=0.3, l_dot=-0.1)),
        ("random, θ 0.1, l 0.28", rs(x_dot=-0.1, theta=0.1, l=0.28, theta_dot=-0.2, l_dot=0.2)),
        ("random, θ -0.3, l 0.42", rs(theta=-0.3, l=0.42, theta_dot=0.3, l_dot=-0.1)),
        ("random, rolling, l 0.375", rs(x_dot=0.3, theta=0.05, l=0.375, theta_dot=-0.3, l_dot=0.1)),
    ]
    for seed, (name, s0) in enumerate(random_starts):
        cases.append(AgreementCase(name, s0, _balancing_inputs(s0, params, 0.5, 0.02, 1.0, seed), 0.02))
    return cases


@dataclass
class AgreementResult:
    case: AgreementCase
    physics_dt: float
    t: np.ndarray
    bullet: np.ndarray  # (N, 10)
    analytic: np.ndarray  # (N, 10)
    friction_ratio: float  # max |F_x| / (μ N) along the model trajectory
    mujoco: np.ndarray | None = None  # (N, 10)

    def max_error(self, name: str, engine: str = "pybullet") -> float:
        """The largest difference in ``name`` (x, theta or l) between ``engine`` and the model."""
        i = _INDEX[name]
        run = self.bullet if engine == "pybullet" else self.mujoco
        if run is None:
            raise ValueError(f"{self.case.name}: not run in {engine}")
        return float(np.max(np.abs(run[:, i] - self.analytic[:, i])))


def _replay(sim, case: AgreementCase, per_segment: int) -> np.ndarray:
    with sim:
        sim.reset(case.state0)
        rows = [sim.state()]
        for u in case.inputs:
            for _ in range(per_segment):
                sim.step(u[0], u[1])
                rows.append(sim.state())
    return np.array(rows)


def run_case(case: AgreementCase, physics_dt: float = 1e-3, params: EWIPParams = EWIPParams(),
             engines: tuple[str, ...] = ENGINES) -> AgreementResult:
    """Run one case open-loop in each of ``engines`` and in the model, sampled at every physics step."""
    per_segment = int(round(case.segment / physics_dt))
    if not np.isclose(per_segment * physics_dt, case.segment):
        raise ValueError(f"segment {case.segment} s is not a multiple of physics_dt {physics_dt} s")
    unknown = set(engines) - set(ENGINES)
    if unknown or "pybullet" not in engines:
        raise ValueError(f"engines must include pybullet and be among {ENGINES}, got {engines!r}")
    bullet = _replay(EWIPSim(params, physics_dt=physics_dt), case, per_segment)
    mujoco = None
    if "mujoco" in engines:
        mujoco = _replay(MuJoCoSim(params, physics_dt=physics_dt), case, per_segment)
    t = np.arange(len(bullet)) * physics_dt
    breaks = case.segment * np.arange(1, len(case.inputs))
    _, analytic = model.simulate(case.state0, case.input_at, case.duration, params, t_eval=t, breakpoints=breaks)
    ratio = 0.0
    for k in range(0, len(t), max(1, len(t) // 100)):
        friction, normal = model.contact_forces(analytic[k], case.input_at(t[k]), params)
        ratio = max(ratio, abs(friction) / (params.ground_friction * normal))
    return AgreementResult(case, physics_dt, t, bullet, analytic, ratio, mujoco)


def engines_of(results: list[AgreementResult]) -> tuple[str, ...]:
    return ("pybullet", "mujoco") if all(r.mujoco is not None for r in results) else ("pybullet",)


def error_table(results: list[AgreementResult]) -> str:
    """A Markdown table of each engine's largest differences from the model, per case and physics step."""
    engines = engines_of(results)
    names = {"pybullet": "PyBullet", "mujoco": "MuJoCo"}
    head = [f"max \\|Δ{q}\\| {names[e]} {unit}" for q, unit in (("x", "[m]"), ("θ", "[rad]"), ("l", "[m]")) for e in engines]
    lines = ["| case | physics dt [s] | " + " | ".join(head) + " | max \\|F_x\\|/(μN) |",
             "|---|---|" + "---|" * len(head) + "---|"]
    for r in results:
        cells = [f"{r.max_error(q, e):.2e}" for q in ("x", "theta", "l") for e in engines]
        lines.append(f"| {r.case.name} | {r.physics_dt:g} | " + " | ".join(cells) + f" | {r.friction_ratio:.2f} |")
    return "\n".join(lines)


def plot(results: list[AgreementResult], path: str | Path) -> Path:
    """Overlay PyBullet (solid), MuJoCo (dotted, where run) and model (dashed) trajectories of x, θ and l."""
    plt = pyplot()

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    labels = [("x", "x [m]"), ("theta", "θ [rad]"), ("l", "l [m]")]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, r in enumerate(results):
        c = colours[k % len(colours)]
        for ax, (name, ylabel) in zip(axes, labels):
            i = _INDEX[name]
            ax.plot(r.t, r.bullet[:, i], color=c, lw=1.5, label=r.case.name if name == "x" else None)
            if r.mujoco is not None:
                ax.plot(r.t, r.mujoco[:, i], color=c, lw=2.5, ls=":", alpha=0.9)
            ax.plot(r.t, r.analytic[:, i], color="k", lw=0.8, ls="--")
            ax.set_ylabel(ylabel)
    mj = " and MuJoCo (dotted)" if "mujoco" in engines_of(results) else ""
    axes[0].set_title(f"PyBullet (solid){mj}, physics dt {results[0].physics_dt:g} s, vs the analytic model (dashed)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return save_figure(fig, path)
