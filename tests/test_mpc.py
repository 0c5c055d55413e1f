"""MPC and LQR: closed loop on the paper trajectory in PyBullet, the QP's structure, and the fallbacks."""

from __future__ import annotations

import math
import time

import cvxpy as cp
import daqp
import numpy as np
import pytest

from ewip_bullet import PAPER_TRAJECTORY, EWIPParams, run_episode
from ewip_bullet.controllers import Controller, LQRController, MPCController
from ewip_bullet.controllers.lqr import reduced_model
from ewip_bullet.controllers.mpc import condensed_matrices

P = EWIPParams()


def rest(x=0.0, theta=0.0, l=None, x_dot=0.0, theta_dot=0.0):
    s = np.zeros(10)
    s[0], s[1], s[2], s[4], s[5], s[7] = x, P.wheel_radius, theta, l or P.link_length_nominal, x_dot, theta_dot
    s[3], s[8] = x / P.wheel_radius, x_dot / P.wheel_radius
    return s


@pytest.fixture(scope="module")
def mpc():
    return MPCController()


@pytest.fixture(scope="module")
def mpc_cvxpy():
    return MPCController(backend="cvxpy")


@pytest.fixture(scope="module")
def logs(mpc):
    return {"mpc": run_episode(mpc), "lqr": run_episode(LQRController())}


# --------------------------------------------------------------- closed loop
@pytest.mark.parametrize("name", ["mpc", "lqr"])
def test_closed_loop_tracks_paper_trajectory(logs, name):
    log = logs[name]
    assert not log.fell
    assert log.t[-1] == pytest.approx(10.0)
    assert log.max_abs_theta <= math.pi / 6
    assert abs(log.state[-1, 0] - 2.0) <= 0.05
    assert log.rms_x_error < 0.1
    p = P
    assert np.all(np.abs(log.action[:, 0]) <= p.tau_max) and np.all(np.abs(log.action[:, 1]) <= p.f_in_max)
    assert np.all((log.state[:, 4] >= p.link_length_min) & (log.state[:, 4] <= p.link_length_max))


def test_mpc_closed_loop_statuses_and_time(logs):
    log = logs["mpc"]
    assert log.controller_name == "mpc"
    assert log.info["solver_status"] == ["optimal"] * len(log)
    # The strict real-time figures are the benchmark's (benchmarks/bench_mpc.py); this only guards
    # against a gross regression such as recompiling every step, on a possibly busy test machine.
    assert np.median(log.compute_time) < 0.025


def test_lqr_has_no_solver_status(logs):
    assert "solver_status" not in logs["lqr"].info


# ------------------------------------------------------------ QP structure
def test_paper_defaults(mpc):
    assert isinstance(mpc, Controller)
    assert (mpc.control_dt, mpc.p, mpc.m) == (0.01, 100, 15)
    assert mpc.input_weights == (0.0210, 0.2101) and mpc.input_rate_weights == (0.4759, 0.4759)
    assert mpc.theta_max == pytest.approx(math.pi / 6)
    assert mpc.trajectory is PAPER_TRAJECTORY and mpc.solver == "DAQP" and mpc.backend == "daqp"
    assert mpc.problem.is_dpp()
    assert {p.name() for p in mpc.problem.parameters()} == {"x0", "x_ref", "u_prev"}
    # Condensed: only the 15 × 2 moves and the two slacks are variables.
    assert sum(v.size for v in mpc.problem.variables()) == 15 * 2 + 2
    assert mpc.compile_time is not None and mpc.compile_time > 0


def test_condensed_prediction_matches_simulation():
    Ad, Bd = reduced_model(P, 0.01)
    p, m = 20, 4
    Phi, G = condensed_matrices(Ad, Bd, p, m)
    rng = np.random.default_rng(0)
    x0, U = rng.normal(size=6), rng.normal(size=(m, 2))
    x, expected = x0, []
    for i in range(p):
        x = Ad @ x + Bd @ U[min(i, m - 1)]
        expected.append(x)
    np.testing.assert_allclose(Phi @ x0 + G @ U.ravel(), np.concatenate(expected), rtol=1e-10, atol=1e-12)


def test_move_blocking_and_input_bounds(mpc):
    mpc.reset()
    mpc.act(rest(x=-0.5), 7.0)  # far behind the goal: the plan uses its moves and saturates
    plan = mpc.last_plan
    assert plan.shape == (100, 2)
    np.testing.assert_array_equal(plan[15:], np.repeat(plan[14:15], 85, axis=0))  # held after move 15
    assert np.ptp(plan[:15, 0]) > 1e-3  # the 15 moves are free
    assert np.all(np.abs(plan[:, 0]) <= P.tau_max + 1e-9)
    assert np.all(np.abs(plan[:, 1]) <= P.f_in_max + 1e-9)
    assert np.isclose(np.abs(plan[:, 0]).max(), P.tau_max, atol=1e-6)  # the bound is active


def test_theta_constraint_respected_in_prediction():
    # At the start of the ramp the unconstrained plan leans ~0.15 rad; bound it at 0.05 rad.
    loose = MPCController(theta_max=10.0)
    tight = MPCController(theta_max=0.05)
    state = rest()
    loose.act(state, 2.5)
    tight.act(state, 2.5)
    assert np.abs(loose.last_prediction[:, 1]).max() > 0.08
    assert tight.last_status == "optimal"
    assert np.abs(tight.last_prediction[:, 1]).max() <= 0.05 + 1e-6
    assert tight.last_slack[0] < 1e-6
    # The paper's ±π/6 bound holds in the prediction of a demanding state.
    mpc = MPCController()
    mpc.act(rest(theta=0.3, theta_dot=1.0), 5.0)
    assert np.abs(mpc.last_prediction[1:, 1]).max() <= math.pi / 6 + 1e-6
    l_pred = mpc.last_prediction[:, 2]
    assert np.all((l_pred >= P.link_length_min) & (l_pred <= P.link_length_max))


def test_reset_makes_it_deterministic(mpc):
    mpc.reset()
    a = [mpc.act(rest(x=0.01 * k), 3.0 + 0.01 * k) for k in range(5)]
    mpc.reset()
    b = [mpc.act(rest(x=0.01 * k), 3.0 + 0.01 * k) for k in range(5)]
    assert a == b


def test_other_solver_gives_same_first_move(mpc):
    osqp = MPCController(solver="OSQP", solver_options={"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000})
    mpc.reset()
    state = rest(theta=0.05)
    np.testing.assert_allclose(osqp.act(state, 3.0), mpc.act(state, 3.0), atol=2e-3)


# --------------------------------------------------------------- fallbacks
BACKENDS = ["daqp", "cvxpy"]


class FailingDAQP:
    """The DAQP library as both backends call it, failing on demand: ``daqp.solve`` (CVXPY's DAQP interface,
    backend "cvxpy") and ``daqp.Model`` (the DAQP workspace of backend "daqp"; its type is immutable, so a
    wrapper that passes every other call through stands in for it). Install it before the controller is made.

    ``how``: None solves; ``"raise"`` raises SolverError; ``"infeasible"`` ends with DAQP's exit flag -1;
    a callable is called first on every solve (it may raise).
    """

    def __init__(self, monkeypatch):
        self.how = None
        real_solve, real_model, failing = daqp.solve, daqp.Model, self

        def solve(*args, **kwargs):
            return failing.outcome() or real_solve(*args, **kwargs)

        class Model:
            def __init__(self, *args, **kwargs):
                self.real = real_model(*args, **kwargs)

            def __getattr__(self, name):
                return getattr(self.real, name)

            def solve(self):
                return failing.outcome() or self.real.solve()

        monkeypatch.setattr(daqp, "solve", solve)
        monkeypatch.setattr(daqp, "Model", Model)

    def outcome(self):
        """None to solve for real, else the failed solve's ``(x, fval, exitflag, info)``."""
        if callable(self.how):
            self.how()
        elif self.how == "raise":
            raise cp.SolverError("boom")
        elif self.how == "infeasible":
            return np.zeros(32), np.nan, -1, {"solve_time": 0.0, "setup_time": 0.0}  # the keys CVXPY reads
        return None


@pytest.fixture
def failing_daqp(monkeypatch):
    return FailingDAQP(monkeypatch)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fallback_without_plan_uses_lqr(failing_daqp, backend):
    ctrl = MPCController(backend=backend)
    failing_daqp.how = "raise"
    tau, f_in = ctrl.act(rest(theta=0.05), 1.0)
    assert np.isfinite([tau, f_in]).all()
    assert ctrl.last_status == "error:SolverError/lqr"
    expected = LQRController().act(rest(theta=0.05), 1.0)
    assert (tau, f_in) == pytest.approx(expected)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("how, status", [("raise", "error:SolverError"), ("infeasible", "infeasible")])
def test_fallback_shifts_previous_plan_then_lqr(failing_daqp, how, status, backend):
    ctrl = MPCController(max_plan_age=3, backend=backend)
    state = rest(x=-0.2)
    ctrl.act(state, 4.0)
    plan = ctrl.last_plan.copy()
    failing_daqp.how = how
    for k in range(1, 4):
        u = ctrl.act(state, 4.0 + 0.01 * k)
        assert ctrl.last_status == f"{status}/plan"
        assert ctrl.last_slack is None and ctrl.last_solve_time is None and ctrl.last_moves is None
        np.testing.assert_allclose(u, plan[k])
    u = ctrl.act(state, 4.04)
    assert ctrl.last_status == f"{status}/lqr"
    assert np.isfinite(u).all()
    failing_daqp.how = None
    ctrl.act(state, 4.05)
    assert ctrl.last_status == "optimal"


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_loop_survives_intermittent_solver_failures(failing_daqp, backend):
    ctrl = MPCController(backend=backend)
    calls = [0]

    def flaky():
        calls[0] += 1
        if calls[0] % 3 == 0:
            raise RuntimeError("flaky solver")

    failing_daqp.how = flaky
    log = run_episode(ctrl, duration=5.0)
    assert not log.fell and log.max_abs_theta < math.pi / 6
    statuses = log.info["solver_status"]
    assert statuses.count("error:RuntimeError/plan") >= len(log) // 3 - 1
    assert abs(log.x_error[-1]) < 0.2


# -------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("make", [MPCController, LQRController], ids=["mpc", "lqr"])
def test_bad_inputs_raise_value_error(mpc, make):
    ctrl = mpc if make is MPCController else make()
    bad = rest()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        ctrl.act(bad, 0.0)
    with pytest.raises(ValueError, match="shape"):
        ctrl.act(np.zeros(6), 0.0)
    with pytest.raises(ValueError, match="finite"):
        ctrl.act(rest(), float("nan"))


def test_bad_construction_raises():
    with pytest.raises(ValueError, match="control_horizon"):
        MPCController(control_horizon=0, compile=False)
    with pytest.raises(ValueError, match="solver"):
        MPCController(solver="NOT_A_SOLVER", compile=False)
    with pytest.raises(ValueError):
        MPCController(input_weights=(-1.0, 0.0), compile=False)
    with pytest.raises(ValueError, match="backend must be one of"):
        MPCController(backend="fast", compile=False)
    with pytest.raises(ValueError, match="backend 'daqp' solves with DAQP"):
        MPCController(solver="OSQP", backend="daqp", compile=False)
    with pytest.raises(ValueError, match="unknown DAQP settings"):
        MPCController(solver_options={"max_iter": 10})
    assert MPCController(solver="OSQP", compile=False).backend == "cvxpy"  # the default follows the solver


def test_lqr_gain_stabilises_the_discrete_model():
    lqr = LQRController()
    assert np.max(np.abs(np.linalg.eigvals(lqr.Ad - lqr.Bd @ lqr.K))) < 1.0
    assert lqr.act(rest(), 0.0) == pytest.approx((0.0, P.bob_mass * P.gravity))


def test_dense_qp_is_the_same_problem(mpc):
    import daqp

    mpc.reset()
    state = rest(x=-0.3, theta=0.1)
    mpc.act(state, 4.0)
    H, f, A, bu, bl = mpc.dense_qp(*mpc.last_qp_input)
    z, _, flag, _ = daqp.solve(H, f, A, bu, bl)
    assert flag == 1
    np.testing.assert_allclose(np.asarray(z)[:30], mpc.last_moves, atol=1e-7)


# ------------------------------------------------- fast path vs CVXPY path
class Twin:
    """Acts with the fast path; solves the CVXPY path at the same state and records both moves."""

    def __init__(self, fast: MPCController, ref: MPCController) -> None:
        self.fast, self.ref = fast, ref
        self.name, self.control_dt = fast.name, fast.control_dt
        self.trajectory, self.params = fast.trajectory, fast.params
        self.diffs: list[float] = []
        self.statuses: list[tuple[str, str]] = []

    @property
    def last_status(self) -> str:
        return self.fast.last_status

    def reset(self) -> None:
        self.fast.reset()
        self.ref.reset()

    def act(self, state, t):
        u = self.fast.act(state, t)
        u_ref = self.ref.act(state, t)
        # Same QP inputs (the previous inputs agree too), so the moves must agree to the solvers' precision.
        for a, b in zip(self.fast.last_qp_input, self.ref.last_qp_input):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        self.diffs.append(max(np.abs(self.fast.last_moves - self.ref.last_moves).max(),
                              np.abs(np.subtract(u, u_ref)).max(),
                              np.abs(self.fast.last_slack - self.ref.last_slack).max()))
        self.statuses.append((self.fast.last_status, self.ref.last_status))
        return u


@pytest.mark.parametrize("preview, duration", [(True, 10.0), (False, 4.0)])
def test_fast_path_equals_cvxpy_path_in_closed_loop(preview, duration):
    twin = Twin(MPCController(preview=preview), MPCController(preview=preview, backend="cvxpy"))
    log = run_episode(twin, duration=duration)
    assert len(twin.diffs) == len(log) >= 100 * duration
    assert max(twin.diffs) <= 1e-6
    assert all(a == b == "optimal" for a, b in twin.statuses)
    assert not log.fell


@pytest.mark.parametrize("preview", [True, False])
def test_fast_path_equals_cvxpy_path_at_random_states(preview):
    fast, ref = MPCController(preview=preview), MPCController(preview=preview, backend="cvxpy")
    rng = np.random.default_rng(1 if preview else 2)
    worst, active = 0.0, 0
    for _ in range(60):
        s = rest(x=rng.uniform(-1, 3), theta=rng.normal(0, 0.25), l=rng.uniform(P.link_length_min, P.link_length_max),
                 x_dot=rng.normal(0, 0.5), theta_dot=rng.normal(0, 1.0))
        s[9] = rng.normal(0, 0.2)
        t = rng.uniform(0, 10)
        u_prev = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)])  # a random previous input too
        for c in (fast, ref):
            c.reset(previous_action=c.u_eq + u_prev)
        u, u_ref = fast.act(s, t), ref.act(s, t)
        assert fast.last_status == ref.last_status
        if fast.last_moves is None:
            continue
        worst = max(worst, np.abs(fast.last_moves - ref.last_moves).max(), np.abs(np.subtract(u, u_ref)).max())
        np.testing.assert_allclose(fast.last_slack, ref.last_slack, rtol=0, atol=1e-6)
        np.testing.assert_allclose(fast.last_prediction, ref.last_prediction, rtol=0, atol=1e-6)
        assert fast.last_solve_time is not None and fast.last_solve_time >= 0
        active += np.abs(fast.last_plan[:, 0]).max() > P.tau_max - 1e-6 or fast.last_slack.max() > 1e-6
    assert worst <= 1e-6
    assert active >= 5  # the sample reaches the input bounds and the soft constraints, not just the interior


def test_fast_path_solver_options_reach_daqp():
    ctrl = MPCController(solver_options={"iter_limit": 1})
    ctrl.act(rest(x=-0.5, theta=0.2), 7.0)  # needs many active-set iterations
    assert ctrl.last_status.startswith("user_limit/")
    free = MPCController()
    free.act(rest(x=-0.5, theta=0.2), 7.0)
    assert free.last_status == "optimal"   # the limit, not the state, stopped the solver


def test_fast_path_is_faster_than_cvxpy_path(mpc, mpc_cvxpy):
    # A loose guard (the strict figures are benchmarks/bench_mpc.py's): interleaved so load hits both alike.
    fast, slow = [], []
    state = rest(x=0.1, theta=0.02)
    for k in range(60):
        for c, out in ((mpc, fast), (mpc_cvxpy, slow)):
            t0 = time.perf_counter()
            c.act(state, 3.0 + 0.01 * k)
            out.append(time.perf_counter() - t0)
    assert np.median(fast) < np.median(slow)
