"""run_episode and EpisodeLog: shapes, zero-order hold, determinism, timing, hooks, IO."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import ewip_bullet
from ewip_bullet import PAPER_TRAJECTORY, EWIPParams, EWIPSim, Trajectory, run_episode
from ewip_bullet.controllers import Controller
from ewip_bullet.runner import EpisodeLog

P = EWIPParams()


class Scripted(Controller):
    """Open loop: a torque that changes every call, plus the weight-holding F_in."""

    name = "scripted"

    def __init__(self, control_dt=0.01, scale=0.005, **kw):
        super().__init__(control_dt=control_dt, **kw)
        self.scale = scale
        self.calls: list[tuple[float, np.ndarray]] = []
        self.last_status = "none"

    def reset(self):
        self.calls = []

    def act(self, state, t):
        self.calls.append((t, np.array(state)))
        self.last_status = f"call{len(self.calls)}"
        return self.scale * np.sin(7.0 * t), P.bob_mass * P.gravity


def test_public_export():
    assert ewip_bullet.run_episode is run_episode
    assert "run_episode" in ewip_bullet.__all__


def test_log_shapes_and_times():
    ctrl = Scripted()
    log = run_episode(ctrl, duration=0.5)
    n = 51  # t = 0, 0.01, ..., 0.5 inclusive
    assert len(log) == n
    assert log.t.shape == (n,) and log.state.shape == (n, 10) and log.reference.shape == (n, 2)
    assert log.action.shape == (n, 2) and log.compute_time.shape == (n,)
    np.testing.assert_allclose(log.t, 0.01 * np.arange(n))
    np.testing.assert_allclose(log.reference, np.stack([PAPER_TRAJECTORY.reference(t) for t in log.t]))
    assert log.controller_name == "scripted" and not log.fell
    assert (log.control_dt, log.physics_dt) == (0.01, 1e-3)
    assert np.all(log.compute_time > 0) and np.all(np.isfinite(log.compute_time))
    assert log.info["solver_status"] == [f"call{k + 1}" for k in range(n)]
    # reset() was called first, and act saw each row's state and time.
    assert len(ctrl.calls) == n
    np.testing.assert_allclose([c[0] for c in ctrl.calls], log.t)
    np.testing.assert_array_equal(np.stack([c[1] for c in ctrl.calls]), log.state)


def test_zero_order_hold_matches_manual_stepping():
    ctrl = Scripted(control_dt=0.02, scale=0.01)
    log = run_episode(ctrl, duration=0.4, physics_dt=1e-3)
    with EWIPSim(P, 1e-3) as sim:
        sim.reset(sim.rest_state())
        for k in range(len(log) - 1):
            np.testing.assert_array_equal(sim.state(), log.state[k])
            tau, f_in = log.action[k]
            sim.step(tau, f_in, 20)  # one action held for control_dt / physics_dt steps
        np.testing.assert_array_equal(sim.state(), log.state[-1])
    assert not log.fell and np.abs(log.state[-1, 2]) > 1e-4  # the torques did move the robot


def test_deterministic():
    a = run_episode(Scripted(), duration=0.3)
    b = run_episode(Scripted(), duration=0.3)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.action, b.action)


def test_actions_logged_after_clipping():
    log = run_episode(Scripted(scale=100.0), duration=0.1)
    assert np.abs(log.action[:, 0]).max() == pytest.approx(P.tau_max)


def test_control_dt_must_be_multiple_of_physics_dt():
    with pytest.raises(ValueError, match="multiple"):
        run_episode(Scripted(control_dt=0.0125), physics_dt=1e-3 * 1.0 / 0.3, duration=0.1)
    with pytest.raises(ValueError, match="multiple"):
        run_episode(Scripted(control_dt=0.0015), physics_dt=1e-3, duration=0.1)


def test_fall_stops_episode():
    start = np.zeros(10)
    start[1], start[2], start[4] = P.wheel_radius, 0.3, P.link_length_nominal
    log = run_episode(Scripted(scale=0.0), initial_state=start, duration=5.0)
    assert log.fell
    assert abs(log.state[-1, 2]) > np.pi / 4 and np.all(np.abs(log.state[:-1, 2]) <= np.pi / 4)
    assert log.t[-1] < 5.0


def test_trajectory_mismatch_is_an_error():
    other = Trajectory.from_waypoints([(0, 0, P.wheel_radius), (1, 1, P.wheel_radius)])
    with pytest.raises(ValueError, match="trajectory"):
        run_episode(Scripted(), trajectory=other, duration=0.1)
    log = run_episode(Scripted(trajectory=other), duration=0.2)  # the controller's own by default
    np.testing.assert_allclose(log.reference[-1], other.reference(0.2))


def test_push_and_noise_wrappers():
    ctrl = Scripted(scale=0.0)
    wrappers = [{"push": {"impulse": [0.05, 0.05], "time": [0.1, 0.1]}},
                {"observation_noise": {"std": [1e-3] * 10}}]
    log = run_episode(ctrl, duration=0.3, wrappers=wrappers, seed=3)
    assert abs(log.state[-1, 2]) > 1e-3  # the push tilted it
    quiet = run_episode(Scripted(scale=0.0), duration=0.3)
    assert abs(quiet.state[-1, 2]) < 1e-6
    obs = log.info["observed_state"]
    assert obs.shape == log.state.shape
    np.testing.assert_array_equal(np.stack([c[1] for c in ctrl.calls]), obs)
    assert 0 < np.abs(obs - log.state).max() < 0.01
    again = run_episode(Scripted(scale=0.0), duration=0.3, wrappers=wrappers, seed=3)
    np.testing.assert_array_equal(again.info["observed_state"], obs)
    other = run_episode(Scripted(scale=0.0), duration=0.3, wrappers=wrappers, seed=4)
    assert not np.array_equal(other.info["observed_state"], obs)


def test_save_load_roundtrip(tmp_path):
    log = run_episode(Scripted(), duration=0.2)
    path = log.save(tmp_path / "sub" / "log.npz")
    back = EpisodeLog.load(path)
    for name in ("t", "state", "reference", "action", "compute_time"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    assert (back.controller_name, back.fell, back.control_dt, back.physics_dt) == ("scripted", False, 0.01, 1e-3)
    assert back.info["solver_status"] == log.info["solver_status"]
    assert back.summary() == log.summary()


def test_log_validates_shapes():
    with pytest.raises(ValueError, match="state"):
        EpisodeLog(t=np.zeros(3), state=np.zeros((3, 9)), reference=np.zeros((3, 2)),
                   action=np.zeros((3, 2)), compute_time=np.zeros(3))


def test_a_non_finite_physics_state_ends_the_episode_as_a_fall():
    from ewip_bullet.controllers import LQRController

    class BlowUp(gymnasium.Wrapper):
        steps = 0

        def step(self, action):
            self.steps += 1
            if self.steps >= 5:  # the state after row 4 is what a diverged simulation reports
                self.env.unwrapped.sim.state = lambda: np.full(10, np.nan)
            return self.env.step(action)

    log = run_episode(LQRController(), duration=0.2, wrappers=[BlowUp])
    assert log.fell and log.info["physics_error"][-1] and not any(log.info["physics_error"][:-1])
    assert len(log) == 5 and np.all(np.isfinite(log.state))


def test_the_training_evaluation_is_the_runners_episode_and_metrics():
    """Model selection during training (``evaluate_paper``) runs the policy through ``run_episode`` and reads
    the eval table's metrics: the same RMS x error (over every control step, t = 0 included), final error
    and success; its return is the env's rewards summed over the steps."""
    from ewip_bullet.controllers import load_policy
    from ewip_bullet.evaluation import metrics
    from ewip_bullet.training.runlog import evaluate_paper

    root = Path(__file__).resolve().parents[1]
    policy = load_policy(root / "policies" / "ppo_eh")
    trained = evaluate_paper(policy, "EWIP-EH-v0", {"control_dt": policy.control_dt})
    log = run_episode(policy)
    row = metrics(log)
    assert trained["success"] == int(row["success"]) and trained["length"] == len(log) - 1
    assert trained["tracking_rms_x"] == row["rms_x_error"] == log.rms_x_error
    assert trained["final_error_x"] == row["final_x_error"]
    assert math.isfinite(trained["return"]) and trained["fell"] == 0


def test_env_options_end_the_run_where_the_env_ends_the_episode():
    """With a training config's env options (a bound on |x|), the run ends where the env ends the episode,
    with that row, and the log holds each step's reward."""
    from ewip_bullet.controllers import LQRController

    log = run_episode(LQRController(), env_options={"max_abs_x": 0.5})
    assert log.info["terminated"][-1] and not any(log.info["terminated"][:-1]) and not log.fell
    assert abs(log.state[-1, 0]) > 0.5 >= np.abs(log.state[:-1, 0]).max()
    assert log.rewards is not None and len(log.rewards) == len(log) - 1


def test_a_log_without_rewards_saves_none(tmp_path):
    from ewip_bullet.controllers import LQRController

    log = run_episode(LQRController(), duration=0.1)
    assert log.rewards is None
    path = log.save(tmp_path / "log.npz")
    assert "rewards" not in np.load(path).files and EpisodeLog.load(path).rewards is None
    recorded = run_episode(LQRController(), duration=0.1, env_options={})
    assert len(EpisodeLog.load(recorded.save(tmp_path / "r.npz")).rewards) == len(recorded) - 1
