"""Linear MPC of the E-WIP as the paper specifies it, in CVXPY, condensed, in real time.

The paper (section "Model Predictive Control"): a linear MPC on the model linearised about the upright rest,
sample time 0.01 s, prediction horizon 100, control horizon 15, outputs x and z tracked, θ constrained to
±π/6, weights 0.0210 on τ, 0.2101 on F_in and 0.4759 on the rate of each, built with MATLAB's MPC Designer.
This module reads those numbers the way MATLAB's MPC does (docs/paper-notes.md, "MPC"): the cost is

    J = Σ_{i=1..p} (w_y (x_ref,i − x_i))²                    output tracking (x; z is a no-op, see below)
      + Σ_{i=0..p−1} Σ_j (w_u,j (u_j,i − u_eq,j))²            input deviation from the nominal input
      + Σ_{i=0..p−1} Σ_j (w_Δu,j (u_j,i − u_j,i−1))²          input rate (u_·,−1 = the previous input)
      + ρ (ε_θ² + ε_l²) + ρ₁ (ε_θ + ε_l)                       soft-constraint slacks

with the weights squared, in engineering units (MATLAB's default scale factors of 1), and the moves after
the control horizon held at the last one (MATLAB's blocking), subject to the actuator limits (hard), and
|θ_i| ≤ θ_max and l_min + margin ≤ l_i ≤ l_max − margin for i = 1..p (soft, as MATLAB's output constraints).

The rolling constraint keeps z at the wheel radius, so z's predicted error does not depend on the moves: its
term is a constant and is left out. The link length is not tracked in the paper; here a small optional weight
``link_weight`` on l − l_nominal (default 1; 0 is the paper's strict reading, where only the constraint keeps
l in range, and the link then drifts into its margin — see docs/paper-notes.md).

Condensed formulation: the only decision variables are the 15 × 2 moves and the two slacks. The predicted
states are affine in the measured state and the moves, through matrices precomputed once, so the cost is a
constant 30 × 30 Hessian plus a linear term, and the θ and l constraints over the horizon are linear
inequalities in the moves. The CVXPY problem is built once with Parameters for the state, the reference
preview and the previous input; it is DPP, so CVXPY compiles it once and each step only substitutes them.

Two backends solve it. ``backend="cvxpy"`` calls ``problem.solve`` every step (the reference; any CVXPY QP
solver). ``backend="daqp"`` (the default with DAQP) reads CVXPY's own canonicalisation once — the DAQP
problem data, whose Hessian and constraint matrix do not depend on the parameters and whose linear term and
constraint bounds are affine in them — and then each step is one matrix-vector product and a DAQP solve on a
workspace set up once (``daqp.Model``, which keeps H's factorisation). CVXPY's per-step parameter handling
was ~90 % of the step's time; the QP, the solver and its settings are the same (benchmarks/RESULTS.md).
"""

from __future__ import annotations

import importlib.util
import math
import sys
import time
from typing import Any, Mapping, Sequence

import daqp
import numpy as np

from ..robots.ewip import model
from ..robots.ewip.params import EWIPParams
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .base import Controller
from .lqr import LQRController, check_state, reduced_model, reduced_state


def _import_cvxpy():
    """CVXPY, without the JAX import it does only to find its MPAX solver (1.3 s of start-up, for every
    ``ewip`` command): where MPAX is not installed, JAX is hidden while CVXPY lists its solvers, and
    CVXPY finds MPAX missing, as it would anyway."""
    if "jax" in sys.modules or importlib.util.find_spec("mpax") is not None:
        import cvxpy  # here, not at the top: the import is what this function controls
        return cvxpy
    sys.modules["jax"] = None  # type: ignore[assignment]  # `import jax` raises ImportError meanwhile
    try:
        import cvxpy  # as above
    finally:
        del sys.modules["jax"]
    return cvxpy


cp = _import_cvxpy()
from cvxpy.reductions.solvers.defines import INSTALLED_SOLVERS  # noqa: E402  (after the JAX-free import above)


def _installed_solvers() -> list[str]:
    """CVXPY's installed solvers as it listed them on import (``cp.installed_solvers()`` asks each solver
    again, and so imports JAX)."""
    return list(INSTALLED_SOLVERS)


__all__ = ["MPCController", "condensed_matrices"]

_ACCEPTED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
BACKENDS = ("daqp", "cvxpy")

# DAQP's exit flags as CVXPY's DAQP interface reads them (cvxpy/reductions/solvers/qp_solvers/daqp_qpif.py),
# so both backends report the same status; CVXPY raises SolverError on "solver_error", and so do we.
DAQP_STATUS = {1: cp.OPTIMAL, 2: cp.OPTIMAL, -1: cp.INFEASIBLE, -2: cp.SOLVER_ERROR, -3: cp.UNBOUNDED,
                -4: cp.USER_LIMIT, -5: cp.SOLVER_ERROR, -6: cp.INFEASIBLE}


def condensed_matrices(Ad: np.ndarray, Bd: np.ndarray, horizon: int, control_horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Prediction matrices of the blocked input sequence.

    Returns ``(Phi, G)`` such that the stacked predicted states ``X = (x_1, …, x_p)`` (shape ``p·n``) are
    ``X = Phi x_0 + G U`` with ``U = (u_0, …, u_{m−1})`` the ``m`` free moves, ``u_i = u_{m−1}`` for i ≥ m.
    """
    n, nu = Bd.shape
    p, m = int(horizon), int(control_horizon)
    powers = [np.eye(n)]
    for _ in range(p):
        powers.append(Ad @ powers[-1])
    Phi = np.vstack(powers[1:])
    # Response of x_i to a unit input applied at step j: A^{i-1-j} B (zero for j ≥ i).
    impulse = [P @ Bd for P in powers[:p]]
    G = np.zeros((p * n, m * nu))
    for i in range(1, p + 1):
        for j in range(i):
            k = min(j, m - 1)  # blocked: steps ≥ m reuse the last move
            G[(i - 1) * n:i * n, k * nu:(k + 1) * nu] += impulse[i - 1 - j]
    return Phi, G


class DaqpQP:
    """A DPP problem's QP at DAQP's level, taken once from CVXPY's canonicalisation.

    ``problem.get_problem_data(cp.DAQP)`` gives the data CVXPY's DAQP interface passes to ``daqp.solve``.
    Its P, A, F and variable bounds must not depend on the parameters, and q, b, G are affine in them
    (DPP), so probing the data at zero and at each unit parameter vector gives that affine map exactly.
    Each :meth:`solve` then forms (q, b, G) with one matrix-vector product and solves on a DAQP workspace
    set up once. The rows and settings are the ones CVXPY's interface builds (equalities first, sense 5).
    """

    def __init__(self, problem: cp.Problem, parameters: Sequence[cp.Parameter],
                 variables: Sequence[cp.Variable], options: Mapping[str, Any]) -> None:
        self.parameters = list(parameters)
        self.n_theta = int(sum(p.size for p in self.parameters))
        if {p.id for p in problem.parameters()} != {p.id for p in self.parameters}:
            raise ValueError("parameters must be exactly the problem's parameters")
        saved = [p.value for p in self.parameters]
        try:
            base = self._data(problem, np.zeros(self.n_theta))
            columns = []
            for k in range(self.n_theta):
                e = np.zeros(self.n_theta)
                e[k] = 1.0
                data = self._data(problem, e)
                if not self._same_structure(base, data):
                    raise RuntimeError("the QP's matrices depend on the parameters; use backend='cvxpy'")
                columns.append(self._vector(data) - self._vector(base))
        finally:
            for p, v in zip(self.parameters, saved):
                p.value = v
        self.offset = self._vector(base)
        self.jacobian = np.column_stack(columns) if columns else np.zeros((len(self.offset), 0))
        n = base[cp.settings.P].shape[0]
        self.n_q, self.n_eq = n, len(base[cp.settings.B])

        cols = base[cp.settings.PARAM_PROB].var_id_to_col
        if any(v.id not in cols for v in variables):
            raise RuntimeError("a variable is not a column of CVXPY's problem data; use backend='cvxpy'")
        self.slices = [slice(cols[v.id], cols[v.id] + v.size) for v in variables]

        H = np.asarray(base[cp.settings.P].todense(), dtype=float)
        A = np.asarray(np.vstack([base[cp.settings.A].todense(), base[cp.settings.F].todense()]), dtype=float)
        lb, ub = base[cp.settings.LOWER_BOUNDS], base[cp.settings.UPPER_BOUNDS]
        self.var_lower = np.full(n, -np.inf) if lb is None else np.asarray(lb, dtype=float)
        self.var_upper = np.full(n, np.inf) if ub is None else np.asarray(ub, dtype=float)
        n_ineq = A.shape[0] - self.n_eq
        self.sense = np.concatenate([np.zeros(n), np.full(self.n_eq, 5), np.zeros(n_ineq)]).astype(np.intc)
        self._inf = np.full(n_ineq, -np.inf)

        settings = dict(options)
        self.model = daqp.Model()
        unknown = set(settings) - set(self.model.settings)
        if unknown:
            raise ValueError(f"unknown DAQP settings {sorted(unknown)}; DAQP has {sorted(self.model.settings)}")
        if "eps_prox" not in settings:  # as CVXPY's interface: no proximal term when H is positive definite
            try:
                np.linalg.cholesky(H)
                settings["eps_prox"] = 0.0
            except np.linalg.LinAlgError:
                settings["eps_prox"] = 1e-5
        self.model.settings = settings
        bupper, blower = self._bounds(self.offset)
        flag, _ = self.model.setup(H, self.offset[:n].copy(), A, bupper, blower, self.sense)
        if flag < 0:
            raise RuntimeError(f"DAQP setup failed (exit flag {flag}); use backend='cvxpy'")

    def _data(self, problem: cp.Problem, theta: np.ndarray) -> dict:
        self.set_parameters(theta)
        return problem.get_problem_data(cp.DAQP)[0]

    def set_parameters(self, theta: np.ndarray) -> None:
        k = 0
        for p in self.parameters:
            p.value = theta[k:k + p.size].reshape(p.shape, order="F")
            k += p.size

    @staticmethod
    def _vector(data: dict) -> np.ndarray:
        """The parameter-dependent part: (q, b, G)."""
        s = cp.settings
        return np.concatenate([data[s.Q], data[s.B], data[s.G]]).astype(float)

    @staticmethod
    def _same_structure(a: dict, b: dict) -> bool:
        s = cp.settings
        for key in (s.P, s.A, s.F):
            if a[key].shape != b[key].shape or (a[key] != b[key]).nnz:
                return False
        for key in (s.LOWER_BOUNDS, s.UPPER_BOUNDS):
            if (a[key] is None) != (b[key] is None) or (a[key] is not None and not np.array_equal(a[key], b[key])):
                return False
        return True

    def _bounds(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """DAQP's (bupper, blower) from (q, b, G): variable bounds, equalities b, inequalities ≤ G."""
        b, g = v[self.n_q:self.n_q + self.n_eq], v[self.n_q + self.n_eq:]
        return np.concatenate([self.var_upper, b, g]), np.concatenate([self.var_lower, b, self._inf])

    def solve(self, theta: np.ndarray) -> tuple[np.ndarray, float, int, dict]:
        """``daqp.solve``'s ``(x, fval, exitflag, info)`` at the stacked parameter vector ``theta``."""
        v = self.jacobian @ theta + self.offset
        bupper, blower = self._bounds(v)
        # Passing sense every time resets DAQP's active set: each solve is a cold start, as daqp.solve's
        # (so a reset controller repeats itself exactly).
        self.model.update(f=v[:self.n_q], bupper=bupper, blower=blower, sense=self.sense)
        return self.model.solve()


def _checked_settings(prediction_horizon, control_horizon, input_weights, input_rate_weights, output_weight,
                      link_weight, slack_weight, theta_max, solver, backend):
    """MPCController's settings checked: ``(p, m, input weights, input-rate weights, backend)``; a ValueError
    names the first one that is wrong."""
    p, m = int(prediction_horizon), int(control_horizon)
    if not (p >= 1 and 1 <= m <= p):
        raise ValueError(f"need 1 <= control_horizon <= prediction_horizon, got {m}, {p}")
    wu = np.asarray(input_weights, dtype=float)
    wdu = np.asarray(input_rate_weights, dtype=float)
    if wu.shape != (2,) or wdu.shape != (2,) or np.any(wu < 0) or np.any(wdu < 0):
        raise ValueError("input_weights and input_rate_weights must be two non-negative numbers each")
    for label, v in (("output_weight", output_weight), ("link_weight", link_weight),
                     ("slack_weight", slack_weight)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{label} must be finite and non-negative, got {v!r}")
    if not (theta_max > 0):
        raise ValueError(f"theta_max must be positive, got {theta_max!r}")
    installed = _installed_solvers()
    if solver not in installed:
        raise ValueError(f"solver {solver!r} is not installed; CVXPY has {installed}")
    if backend is None:
        backend = "daqp" if solver == "DAQP" else "cvxpy"
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "daqp" and solver != "DAQP":
        raise ValueError(f"backend 'daqp' solves with DAQP; use backend='cvxpy' for solver {solver!r}")
    return p, m, wu, wdu, backend


class MPCController(Controller):
    """The paper's linear MPC (condensed QP in CVXPY, re-solved every ``control_dt``).

    Args:
        trajectory: the reference; the MPC sees its preview over the prediction horizon.
        params: the robot the model is linearised for.
        control_dt: sample time [s] (paper: 0.01).
        prediction_horizon: p (paper: 100).
        control_horizon: m, the number of free moves (paper: 15).
        input_weights: weights on (τ, F_in) deviations from the equilibrium input (paper: 0.0210, 0.2101).
        input_rate_weights: weights on the rates Δτ, ΔF_in (paper: 0.4759 each).
        output_weight: weight on the x error (MATLAB's default 1; the paper gives none).
        link_weight: weight on l − l_nominal over the horizon (not in the paper; 0 = off).
        theta_max: bound on |θ| [rad] over the horizon (paper: π/6), soft.
        link_margin: margin [m] kept inside [link_length_min, link_length_max] (soft). ``None`` drops it.
        slack_weight: ρ, the quadratic weight on each slack (the linear weight is ρ/100).
        preview: use the trajectory's preview; False holds the current reference over the horizon
            (MATLAB's default without look-ahead).
        solver: a CVXPY QP solver name (``"DAQP"`` default; ``"OSQP"``, ``"CLARABEL"`` work too).
        solver_options: extra keyword arguments for ``problem.solve`` (backend "cvxpy"), or DAQP settings
            (backend "daqp", e.g. ``primal_tol``).
        backend: ``"daqp"`` solves CVXPY's canonical data with DAQP directly (fast; needs solver "DAQP");
            ``"cvxpy"`` calls ``problem.solve`` each step (the reference). ``None`` (default): "daqp" for
            solver "DAQP", else "cvxpy".
        max_plan_age: after a failed solve, the previous plan is used (shifted) for at most this many
            steps since the last good solve; beyond it, or without a plan, the LQR fallback acts.
        compile: compile the problem now (one solve at rest) and record its time in ``compile_time``.

    Attributes (after each :meth:`act`): ``last_status`` (the solver's status, with ``/plan`` or ``/lqr``
    appended when a fallback acted), ``last_slack`` (ε_θ, ε_l) and ``last_solve_time`` (the solver's own
    time, s; both None when the solve failed); and from the last good solve ``last_plan`` (p × 2 physical
    inputs planned, moves after m held) and ``last_prediction`` (p × 6 predicted (x, θ, l, ẋ, θ̇, l̇),
    absolute, at steps 1..p).
    """

    name = "mpc"

    #: The paper's weights.
    PAPER_INPUT_WEIGHTS = (0.0210, 0.2101)
    PAPER_INPUT_RATE_WEIGHTS = (0.4759, 0.4759)

    def __init__(self, trajectory: Trajectory = PAPER_TRAJECTORY, params: EWIPParams = EWIPParams(), *,
                 control_dt: float = 0.01, prediction_horizon: int = 100, control_horizon: int = 15,
                 input_weights: Sequence[float] = PAPER_INPUT_WEIGHTS,
                 input_rate_weights: Sequence[float] = PAPER_INPUT_RATE_WEIGHTS,
                 output_weight: float = 1.0, link_weight: float = 1.0,
                 theta_max: float = math.pi / 6, link_margin: float | None = 0.02,
                 slack_weight: float = 1e5, preview: bool = True,
                 solver: str = "DAQP", solver_options: Mapping[str, Any] | None = None,
                 backend: str | None = None, max_plan_age: int = 5, compile: bool = True) -> None:
        super().__init__(trajectory, params, control_dt)
        p, m, wu, wdu, backend = _checked_settings(prediction_horizon, control_horizon, input_weights,
                                                   input_rate_weights, output_weight, link_weight, slack_weight,
                                                   theta_max, solver, backend)
        self.p, self.m = p, m
        self.input_weights, self.input_rate_weights = tuple(wu), tuple(wdu)
        self.output_weight, self.link_weight = float(output_weight), float(link_weight)
        self.theta_max, self.link_margin = float(theta_max), link_margin
        self.preview = bool(preview)
        self.solver, self.backend = solver, backend
        self.solver_options = dict(solver_options or {})
        self.max_plan_age = int(max_plan_age)

        self.l0 = params.link_length_nominal
        self.u_eq = model.equilibrium_action(params)
        self.Ad, self.Bd = reduced_model(params, self.control_dt, self.l0)
        # Kept for the benchmark's direct dense solve and for tests: cost UᵀHU + qᵀU, subject to the rows.
        self.qp = self._condensed_qp(wu, wdu, float(slack_weight))
        self.problem = self._cvxpy_problem(self.qp)

        self._plan_index = np.minimum(np.arange(p), m - 1)  # the blocking T as row indices into the moves
        self._fast: DaqpQP | None = None  # backend "daqp": built on the first solve (that is its compile)

        self._fallback = LQRController(trajectory, params, self.control_dt)
        self.compile_time: float | None = None
        self.reset()
        if compile:
            n, nu = self.Bd.shape
            t0 = time.perf_counter()
            self.solve_qp(np.zeros(n), np.zeros(p), np.zeros(nu))
            self.compile_time = time.perf_counter() - t0
            self.reset()

    def _condensed_qp(self, wu: np.ndarray, wdu: np.ndarray, slack_weight: float) -> dict[str, Any]:
        """The condensed QP over the moves U: cost UᵀHU + qᵀU with q = Fx x0 + Fr r + Fu u_prev, the moves'
        bounds, and the rows that predict θ, l and x over the horizon (keys as in :attr:`qp`)."""
        p, m, params = self.p, self.m, self.params
        n, nu = self.Bd.shape
        Phi, G = condensed_matrices(self.Ad, self.Bd, p, m)
        self._Phi, self._G = Phi, G
        rows = lambda k: np.arange(p) * n + k  # noqa: E731 — predicted state k over the horizon
        Sx, Px = G[rows(0)], Phi[rows(0)]
        St, Pt = G[rows(1)], Phi[rows(1)]
        Sl, Pl = G[rows(2)], Phi[rows(2)]

        # Blocking T: full sequence (p·nu) from the moves (m·nu); differencing D: Δu = D U − E u_prev.
        T = np.zeros((p * nu, m * nu))
        for i in range(p):
            k = min(i, m - 1)
            T[i * nu:(i + 1) * nu, k * nu:(k + 1) * nu] = np.eye(nu)
        D = np.eye(m * nu) - np.eye(m * nu, k=-nu)
        E = np.zeros((m * nu, nu))
        E[:nu] = np.eye(nu)
        Ru = np.kron(np.eye(p), np.diag(wu**2))
        Rdu = np.kron(np.eye(m), np.diag(wdu**2))
        wy2, wl2 = self.output_weight**2, self.link_weight**2
        H = wy2 * Sx.T @ Sx + wl2 * Sl.T @ Sl + T.T @ Ru @ T + D.T @ Rdu @ D
        H = 0.5 * (H + H.T)
        # Linear term q = Fx x0 + Fr r + Fu u_prev (cost Uᵀ H U + qᵀ U + const).
        Fx = 2 * (wy2 * Sx.T @ Px + wl2 * Sl.T @ Pl)
        Fr = -2 * wy2 * Sx.T
        Fu = -2 * D.T @ Rdu @ E

        # Input bounds on the deviations from u_eq.
        umax = np.array([params.tau_max, params.f_in_max])
        lo = np.tile(-umax - self.u_eq, m)
        hi = np.tile(umax - self.u_eq, m)
        l_hi = l_lo = None
        if self.link_margin is not None:  # the link's soft bounds, as deviations from l0
            l_hi = params.link_length_max - self.link_margin - self.l0
            l_lo = params.link_length_min + self.link_margin - self.l0
            if not l_lo < 0 < l_hi:
                raise ValueError(f"link_margin {self.link_margin!r} leaves no room around the nominal link length")
        return {"H": H, "Fx": Fx, "Fr": Fr, "Fu": Fu, "lo": lo, "hi": hi, "St": St, "Pt": Pt, "Sl": Sl,
                "Pl": Pl, "Sx": Sx, "Px": Px, "T": T, "l_lo": l_lo, "l_hi": l_hi, "slack_weight": slack_weight}

    def _cvxpy_problem(self, qp: dict[str, Any]) -> cp.Problem:
        """The QP as a DPP problem in CVXPY, its parameters x0, the references and u_prev; θ and l bounded
        softly (slacks ε_θ, ε_l with quadratic weight ρ and linear weight ρ/100)."""
        n, nu = self.Bd.shape
        rho = qp["slack_weight"]
        self._x0 = cp.Parameter(n, name="x0")
        self._ref = cp.Parameter(self.p, name="x_ref")
        self._u_prev = cp.Parameter(nu, name="u_prev")
        self._U = cp.Variable(self.m * nu, name="moves", bounds=[qp["lo"], qp["hi"]])
        self._eps = cp.Variable(2, name="slack", nonneg=True)
        q = qp["Fx"] @ self._x0 + qp["Fr"] @ self._ref + qp["Fu"] @ self._u_prev
        objective = (cp.quad_form(self._U, cp.psd_wrap(qp["H"])) + q @ self._U
                     + rho * cp.sum_squares(self._eps) + 0.01 * rho * cp.sum(self._eps))
        theta_pred = qp["St"] @ self._U + qp["Pt"] @ self._x0
        constraints = [theta_pred <= self.theta_max + self._eps[0], -theta_pred <= self.theta_max + self._eps[0]]
        if self.link_margin is not None:
            l_pred = qp["Sl"] @ self._U + qp["Pl"] @ self._x0  # deviation from l0
            constraints += [l_pred <= qp["l_hi"] + self._eps[1], -l_pred <= -qp["l_lo"] + self._eps[1]]
        problem = cp.Problem(cp.Minimize(objective), constraints)
        if not problem.is_dpp():  # pragma: no cover - a construction error, not a runtime one
            raise RuntimeError("MPC problem is not DPP; CVXPY would recompile it every step")
        return problem

    # ------------------------------------------------------------------ API
    def reset(self, previous_action: Sequence[float] | None = None) -> None:
        """Forget the plan and the last solve. ``previous_action``: the input ``(tau, f_in)`` applied just
        before the next :meth:`act` (the QP weighs its first move's change from it), e.g. when the MPC takes
        over from another controller; by default the equilibrium input, as at rest."""
        if previous_action is None:
            self._u_prev_value = np.zeros(2)  # previous input, deviation from u_eq
        else:
            u = np.asarray(previous_action, dtype=float)
            if u.shape != (2,) or not np.all(np.isfinite(u)):
                raise ValueError(f"previous_action must be two finite numbers (tau, f_in), got {previous_action!r}")
            self._u_prev_value = u - self.u_eq
        self._plan: np.ndarray | None = None  # (p, 2) deviations of the last good solve
        self._plan_age = 0
        self.last_status = "none"
        self.last_plan = None
        self.last_prediction = None
        self.last_slack = None
        self.last_solve_time = None
        self.last_qp_input: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (x0, ref, u_prev)
        self.last_moves: np.ndarray | None = None  # the solver's moves (deviations), None after a failure

    def reference_preview(self, t: float) -> np.ndarray:
        """The x references the QP sees at time ``t``: (p,) at t + dt, …, t + p·dt."""
        if self.preview:
            return self.trajectory.preview(t, self.control_dt, self.p)[:, 0]
        return np.full(self.p, float(self.trajectory.x_ref(t)))

    def act(self, state: np.ndarray, t: float) -> tuple[float, float]:
        s = check_state(state, t)
        t = float(t)
        x0 = reduced_state(s, self.l0)
        status, U = self.solve_qp(x0, self.reference_preview(t), self._u_prev_value)
        if U is not None:
            seq = U.reshape(self.m, 2)[self._plan_index]  # = (T U) reshaped, without the product
            self._plan, self._plan_age = seq, 0
            du = seq[0]
            self.last_status = status
            self.last_plan = seq + self.u_eq
            X = (self._Phi @ x0 + self._G @ U).reshape(self.p, -1)
            X[:, 2] += self.l0
            self.last_prediction = X
        elif self._plan is not None and self._plan_age + 1 < min(self.max_plan_age + 1, self.p):
            self._plan_age += 1
            du = self._plan[self._plan_age]
            self.last_status = f"{status}/plan"
        else:
            du = self._fallback.feedback(s, t) - self.u_eq
            self.last_status = f"{status}/lqr"
        p = self.params
        u = np.array([np.clip(du[0] + self.u_eq[0], -p.tau_max, p.tau_max),
                      np.clip(du[1] + self.u_eq[1], -p.f_in_max, p.f_in_max)])
        self._u_prev_value = u - self.u_eq
        return float(u[0]), float(u[1])

    def dense_qp(self, x0: np.ndarray, ref: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, ...]:
        """The same QP as ``problem``, in DAQP's form: ``(H, f, A, bupper, blower)``.

        Minimise ``½ zᵀHz + fᵀz`` over ``z = (moves, ε_θ, ε_l)`` subject to ``blower ≤ (z, A z) ≤ bupper``
        (the first ``len(z)`` bounds are simple bounds). For ``x0`` (reduced deviation), the x reference
        preview ``ref`` (p,) and the previous input deviation ``u_prev``. The benchmark's floor.
        """
        qp, rho = self.qp, self.qp["slack_weight"]
        n_u = self.m * 2
        H = np.zeros((n_u + 2, n_u + 2))
        H[:n_u, :n_u] = 2 * qp["H"]
        H[n_u:, n_u:] = 2 * rho * np.eye(2)
        f = np.concatenate([qp["Fx"] @ x0 + qp["Fr"] @ ref + qp["Fu"] @ u_prev, [0.01 * rho, 0.01 * rho]])
        zeros, ones = np.zeros((self.p, 1)), np.ones((self.p, 1))
        theta = qp["Pt"] @ x0
        rows = [np.hstack([qp["St"], -ones, zeros]), np.hstack([-qp["St"], -ones, zeros])]
        rhs = [self.theta_max - theta, self.theta_max + theta]
        if qp["l_hi"] is not None:
            lpred = qp["Pl"] @ x0
            rows += [np.hstack([qp["Sl"], zeros, -ones]), np.hstack([-qp["Sl"], zeros, -ones])]
            rhs += [qp["l_hi"] - lpred, -qp["l_lo"] + lpred]
        A = np.vstack(rows)
        b = np.concatenate(rhs)
        bupper = np.concatenate([qp["hi"], [np.inf, np.inf], b])
        blower = np.concatenate([qp["lo"], [0.0, 0.0], np.full(len(b), -np.inf)])
        return H, f, A, bupper, blower

    # ------------------------------------------------------------- internals
    def solve_qp(self, x0: np.ndarray, ref: np.ndarray, u_prev: np.ndarray) -> tuple[str, np.ndarray | None]:
        """Solve the QP at the reduced state ``x0``, the references ``ref`` (p,) and the previous input's
        deviation from ``u_eq`` ``u_prev``, without acting (the plan and previous input stay as they are);
        returns ``(status, moves)`` with moves None when there is no usable solution. Sets ``last_qp_input``,
        ``last_moves``, ``last_slack`` and ``last_solve_time``."""
        self.last_qp_input = (x0, ref, np.array(u_prev, dtype=float))
        self.last_solve_time = self.last_slack = self.last_moves = None
        if self.backend == "daqp":
            status, U = self._solve_daqp(x0, ref, u_prev)
        else:
            status, U = self._solve_cvxpy(x0, ref, u_prev)
        self.last_moves = U
        return status, U

    def _solve_daqp(self, x0: np.ndarray, ref: np.ndarray, u_prev: np.ndarray) -> tuple[str, np.ndarray | None]:
        if self._fast is None:
            self._fast = DaqpQP(self.problem, [self._x0, self._ref, self._u_prev], [self._U, self._eps],
                                 self.solver_options)
        try:
            z, _, flag, info = self._fast.solve(np.concatenate([x0, ref, u_prev]))
        except Exception as exc:  # noqa: BLE001 — a failed solve must never stop the controller
            return f"error:{type(exc).__name__}", None
        status = DAQP_STATUS.get(int(flag), cp.SOLVER_ERROR)
        if status == cp.SOLVER_ERROR:  # what CVXPY raises for it, so both backends report it alike
            return "error:SolverError", None
        z = np.asarray(z, dtype=float)
        U = z[self._fast.slices[0]]
        if status not in _ACCEPTED or not np.all(np.isfinite(U)):
            return status, None
        self.last_solve_time = info.get("solve_time")
        self.last_slack = z[self._fast.slices[1]].copy()
        return status, U.copy()

    def _solve_cvxpy(self, x0: np.ndarray, ref: np.ndarray, u_prev: np.ndarray) -> tuple[str, np.ndarray | None]:
        self._x0.value, self._ref.value, self._u_prev.value = x0, ref, u_prev
        try:
            self.problem.solve(solver=self.solver, **self.solver_options)
        except Exception as exc:  # noqa: BLE001 — a failed solve must never stop the controller
            return f"error:{type(exc).__name__}", None
        status = str(self.problem.status)
        U = self._U.value
        if status not in _ACCEPTED or U is None or not np.all(np.isfinite(U)):
            return status, None
        stats = self.problem.solver_stats
        self.last_solve_time = None if stats is None else stats.solve_time
        self.last_slack = None if self._eps.value is None else np.asarray(self._eps.value, dtype=float)
        return status, np.asarray(U, dtype=float)
