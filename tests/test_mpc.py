"""MPC and LQR: closed loop on the paper trajectory in PyBullet, the QP's structure, and the fallbacks."""

from __future__ import annotations

import math

import cvxpy as cp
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
    assert mpc.trajectory is PAPER_TRAJECTORY and mpc.solver == "DAQP"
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
def _fail(ctrl, monkeypatch, how="raise"):
    def solve(*args, **kwargs):
        if how == "raise":
            raise cp.SolverError("boom")
        ctrl.problem._status = cp.INFEASIBLE

    monkeypatch.setattr(ctrl.problem, "solve", solve)


def test_fallback_without_plan_uses_lqr(monkeypatch):
    ctrl = MPCController()
    _fail(ctrl, monkeypatch)
    tau, f_in = ctrl.act(rest(theta=0.05), 1.0)
    assert np.isfinite([tau, f_in]).all()
    assert ctrl.last_status == "error:SolverError/lqr"
    expected = LQRController().act(rest(theta=0.05), 1.0)
    assert (tau, f_in) == pytest.approx(expected)


@pytest.mark.parametrize("how, status", [("raise", "error:SolverError"), ("infeasible", "infeasible")])
def test_fallback_shifts_previous_plan_then_lqr(monkeypatch, how, status):
    ctrl = MPCController(max_plan_age=3)
    state = rest(x=-0.2)
    ctrl.act(state, 4.0)
    plan = ctrl.last_plan.copy()
    _fail(ctrl, monkeypatch, how)
    for k in range(1, 4):
        u = ctrl.act(state, 4.0 + 0.01 * k)
        assert ctrl.last_status == f"{status}/plan"
        np.testing.assert_allclose(u, plan[k])
    u = ctrl.act(state, 4.04)
    assert ctrl.last_status == f"{status}/lqr"
    assert np.isfinite(u).all()
    monkeypatch.undo()
    ctrl.act(state, 4.05)
    assert ctrl.last_status == "optimal"


def test_closed_loop_survives_intermittent_solver_failures(monkeypatch):
    ctrl = MPCController()
    real_solve, calls = ctrl.problem.solve, [0]

    def flaky(*args, **kwargs):
        calls[0] += 1
        if calls[0] % 3 == 0:
            raise RuntimeError("flaky solver")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(ctrl.problem, "solve", flaky)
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


def test_lqr_gain_stabilises_the_discrete_model():
    lqr = LQRController()
    assert np.max(np.abs(np.linalg.eigvals(lqr.Ad - lqr.Bd @ lqr.K))) < 1.0
    assert lqr.act(rest(), 0.0) == pytest.approx((0.0, P.bob_mass * P.gravity))


def test_dense_qp_is_the_same_problem(mpc):
    import daqp

    mpc.reset()
    state = rest(x=-0.3, theta=0.1)
    mpc.act(state, 4.0)
    H, f, A, bu, bl = mpc.dense_qp(mpc._x0.value, mpc._ref.value, mpc._u_prev.value)
    z, _, flag, _ = daqp.solve(H, f, A, bu, bl)
    assert flag == 1
    np.testing.assert_allclose(np.asarray(z)[:30], mpc._U.value, atol=1e-7)
