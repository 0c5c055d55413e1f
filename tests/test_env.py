"""Tests of the Gymnasium environment (issue 3): API, episode logic, reward reading, speed-free."""

from __future__ import annotations

import functools
import math
import warnings

import gymnasium as gym
from gymnasium.utils.env_checker import check_env as gym_check_env
import numpy as np
import pybullet
import pytest

import ewip_bullet
from ewip_bullet import PAPER_TRAJECTORY, EWIPEnv, EWIPParams, Trajectory, task

P = EWIPParams()
R = P.wheel_radius
IDS = ("EWIP-v0", "EWIP-EH-v0")
STEP_INFO_KEYS = {
    "reward_alive", "cost_theta", "cost_theta_dot", "cost_action", "cost_x_error", "cost_z_error",
    "cost_velocity_error", "cost_action_rate", "cost_total", "cost_saturated", "reward_precision",
    "reward_penalty", "tracking_error_x",
    "tracking_error_z", "time", "reference", "action_physical", "action_scale", "state", "physics_error",
    "model_invalid",
}


def rest_state(**changes: float) -> np.ndarray:
    s = np.zeros(10)
    s[1], s[4] = R, P.link_length_nominal
    names = ("x", "z", "theta", "phi", "l", "x_dot", "z_dot", "theta_dot", "phi_dot", "l_dot")
    for k, v in changes.items():
        s[names.index(k)] = v
    return s


@pytest.fixture
def env():
    e = EWIPEnv()
    yield e
    e.close()


def _connected_clients() -> int:
    """Number of live PyBullet physics clients in this process (ids are slots 0…1023, reused)."""
    return sum(pybullet.getConnectionInfo(physicsClientId=i)["isConnected"] for i in range(1024))


# ----------------------------------------------------------------- registration
def test_registered_ids_and_observation_sizes():
    for env_id, n in (("EWIP-v0", 10), ("EWIP-EH-v0", 22)):
        e = gym.make(env_id)
        assert e.observation_space.shape == (n,)
        assert e.observation_space.dtype == np.float32
        assert e.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
        obs, _ = e.reset(seed=0)
        assert obs.shape == (n,) and obs.dtype == np.float32
        e.close()
    e = gym.make("EWIP-v0", error_history=3)
    assert e.observation_space.shape == (16,)
    assert e.unwrapped.error_history == 3
    e.close()


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    e = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # render modes are checked separately: "human" would open a GUI window
        gym_check_env(e.unwrapped, skip_render_check=True)
    e.close()
    unexpected = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not unexpected, unexpected


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env

    e = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(e.unwrapped, warn=True)
    e.close()
    unexpected = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not unexpected, unexpected


def test_dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([functools.partial(gym.make, "EWIP-EH-v0")] * 2)
    venv.seed(1)
    obs = venv.reset()
    assert obs.shape == (2, 22)
    for _ in range(3):
        obs, rew, done, infos = venv.step(np.zeros((2, 2), np.float32))
    assert obs.shape == (2, 22) and rew.shape == (2,) and not done.any()
    assert "cost_total" in infos[0]
    venv.close()


def test_subproc_vec_env_spawn():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "module:id" makes the child process import ewip_bullet (and so register the ids) itself.
    make = functools.partial(gym.make, "ewip_bullet:EWIP-EH-v0")
    venv = SubprocVecEnv([make, make], start_method="spawn")
    try:
        venv.seed(3)
        obs = venv.reset()
        assert obs.shape == (2, 22)
        for _ in range(3):
            obs, rew, done, infos = venv.step(np.zeros((2, 2), np.float32))
        assert obs.shape == (2, 22) and np.all(np.isfinite(rew)) and not done.any()
        assert not np.array_equal(obs[0], obs[1])  # different seeds, different starts
    finally:
        venv.close()


# ------------------------------------------------------------------ determinism
def _rollout(e: EWIPEnv, seed: int, actions: np.ndarray):
    obs, _ = e.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, term, trunc, _ = e.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


def test_same_seed_and_actions_bit_identical():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(60, 2)).astype(np.float32)
    e1, e2 = EWIPEnv(error_history=6), EWIPEnv(error_history=6)
    o1, r1 = _rollout(e1, 7, actions)
    _rollout(e2, 99, actions[::-1])  # a different episode first: no state may carry over
    o2, r2 = _rollout(e2, 7, actions)
    o3, r3 = _rollout(e1, 7, actions)
    e1.close()
    e2.close()
    assert len(r1) > 5
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert np.array_equal(o1, o3) and np.array_equal(r1, r3)
    assert not np.array_equal(_rollout(EWIPEnv(), 8, actions[:3])[0][0], o1[0][:10])


# --------------------------------------------------------------------- reset
def test_reset_state_option_is_exact():
    s = rest_state(x=0.3, theta=0.1, phi=3.0, l=0.3, x_dot=0.2, theta_dot=-0.4, phi_dot=2.0, l_dot=0.05)
    e = EWIPEnv(error_history=2)
    obs, info = e.reset(seed=0, options={"state": s})
    assert np.array_equal(info["state"], s)
    assert np.array_equal(obs[:10], s.astype(np.float32))
    ex, ez = PAPER_TRAJECTORY.x_ref(0.0) - s[0], PAPER_TRAJECTORY.z_ref(0.0) - s[1]
    assert np.array_equal(obs[10:], np.array([ex, ez, ex, ez], dtype=np.float32))
    assert info["time"] == 0.0 and info["action_scale"] == (P.tau_max, P.f_in_max)
    e.close()


def test_reset_perturbation_is_small_and_seeded(env):
    o1, info = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    o3, _ = env.reset(seed=6)
    assert np.array_equal(o1, o2) and not np.array_equal(o1, o3)
    rest = rest_state()
    d = info["state"] - rest
    assert abs(d[0]) <= 0.01 and abs(d[2]) <= 0.02 and abs(d[7]) <= 0.05
    assert np.all(d[[1, 4, 5, 6, 8, 9]] == 0) and np.any(d != 0)
    quiet = EWIPEnv(reset_noise_scale=0.0)
    obs, _ = quiet.reset(seed=5)
    assert np.array_equal(obs, rest.astype(np.float32))
    quiet.close()


@pytest.mark.parametrize("bad", [np.zeros(9), rest_state(theta=np.nan), rest_state(l=0.6), rest_state(theta=2.0),
                                 "state"])
def test_reset_state_option_validated(env, bad):
    with pytest.raises(ValueError, match="options\\['state'\\]"):
        env.reset(options={"state": bad})


def test_reset_unknown_option(env):
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(options={"stat": rest_state()})


# -------------------------------------------------------------------- action
@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_non_finite_action_raises(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=np.float32))


def test_bad_action_shape_raises(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, np.float32))


def test_action_is_clipped_and_scaled(env):
    env.reset(seed=0)
    *_, info = env.step(np.array([0.5, -0.2], np.float32))
    assert info["action_physical"] == pytest.approx((0.5 * P.tau_max, -0.2 * P.f_in_max))
    *_, info = env.step(np.array([7.0, -3.0], np.float32))
    assert info["action_physical"] == (P.tau_max, -P.f_in_max)
    assert info["cost_action"] == pytest.approx(0.02 * 2.0)


def test_control_dt_must_be_multiple_of_physics_dt():
    before = _connected_clients()
    with pytest.raises(ValueError, match="control_dt"):
        EWIPEnv(control_dt=0.0125)
    with pytest.raises(ValueError, match="control_dt"):
        EWIPEnv(control_dt=0.0005)
    assert _connected_clients() == before
    e = EWIPEnv(control_dt=0.01)
    assert e.n_substeps == 10 and e.max_steps == 1000
    e.close()
    assert EWIPEnv().max_steps == 200


# ------------------------------------------------------------- episode end
def test_tilt_beyond_pi_over_4_terminates_with_fall_penalty(env):
    env.reset(options={"state": rest_state(theta=0.9)})
    obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term and not trunc
    assert info["reward_penalty"] == -50.0
    assert r == pytest.approx(info["reward_alive"] - info["cost_saturated"] - 50.0)
    assert -50.0 <= r < -49.7


def test_leaning_inside_pi_over_4_does_not_terminate(env):
    env.reset(options={"state": rest_state(theta=0.7)})
    _, _, term, _, info = env.step(np.zeros(2, np.float32))
    assert not term and info["reward_penalty"] == 0.0


def test_out_of_bounds_terminates_with_penalty(env):
    env.reset(options={"state": rest_state(x=-4.2, phi=-42.0)})
    _, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term and not trunc and info["reward_penalty"] == -100.0
    assert r == pytest.approx(info["reward_alive"] - info["cost_saturated"] - 100.0)


@pytest.mark.parametrize("control_dt, steps", [(0.05, 10), (0.01, 50)])
def test_truncation_at_trajectory_end(control_dt, steps):
    short = Trajectory.from_waypoints([(0.0, 0.0, R), (0.5, 0.0, R)], name="short")
    e = EWIPEnv(trajectory=short, control_dt=control_dt, reset_noise_scale=0.0)
    e.reset(seed=0)
    hold = np.array([0.0, P.bob_mass * P.gravity / P.f_in_max], np.float32)  # hold the bob up
    for k in range(1, steps + 1):
        _, _, term, trunc, info = e.step(hold)
        assert not term
        assert trunc == (k == steps), k
    assert info["time"] == pytest.approx(0.5)
    e.close()


def test_non_finite_physics_terminates_without_raising(monkeypatch):
    e = EWIPEnv(error_history=2)
    obs0, _ = e.reset(seed=0)
    sim = e.sim
    monkeypatch.setattr(sim, "state", lambda: np.full(10, np.nan))
    obs, r, term, trunc, info = e.step(np.zeros(2, np.float32))
    assert term and not trunc and info["physics_error"]
    assert math.isfinite(r) and r == -100.0
    assert e.observation_space.contains(obs) and np.array_equal(obs, obs0)
    # the next reset rebuilds the world and the env runs on
    obs, info = e.reset(seed=0)
    assert e.sim is not sim and np.array_equal(obs, obs0)
    _, r, term, _, info = e.step(np.zeros(2, np.float32))
    assert not term and not info["physics_error"] and r > 0
    e.close()


def test_error_history_most_recent_first():
    n = 4
    # A reference that moves from t = 0, so each step's error is different.
    ramp = Trajectory.from_waypoints([(0.0, 0.0, R), (1.0, 1.0, R + 0.02)], name="ramp")
    e = EWIPEnv(trajectory=ramp, error_history=n)
    obs, info = e.reset(seed=1)
    errors = [(ramp.x_ref(0.0) - info["state"][0], ramp.z_ref(0.0) - info["state"][1])]
    assert np.array_equal(obs[10:], np.array(errors * n, dtype=np.float32).ravel())
    for k in range(1, 9):
        obs, _, term, _, info = e.step(np.array([0.1, 0.25], np.float32))
        assert not term
        t = info["time"]
        assert t == pytest.approx(k * 0.05)
        s = info["state"]
        errors.insert(0, (ramp.x_ref(t) - s[0], ramp.z_ref(t) - s[1]))
        assert (info["tracking_error_x"], info["tracking_error_z"]) == errors[0]
        assert info["reference"] == (ramp.x_ref(t), ramp.z_ref(t))
        padded = (errors + [errors[-1]] * n)[:n]  # before n steps, the rest is the reset error
        assert np.array_equal(obs[:10], s.astype(np.float32))
        assert np.array_equal(obs[10:], np.array(padded, dtype=np.float32).ravel()), k
    e.close()


# -------------------------------------------------------------------- reward
def test_reward_at_rest_on_reference_is_alive_bonus():
    for saturate in (True, False):
        e = EWIPEnv(saturate_cost=saturate)
        e.reset(options={"state": rest_state()})
        _, r, term, _, info = e.step(np.zeros(2, np.float32))
        assert not term
        assert r == pytest.approx(0.3, abs=1e-3)
        assert info["cost_theta"] == 0.0 and info["cost_action"] == 0.0
        e.close()


def test_reward_terms_add_up(env):
    env.reset(seed=2)
    for a in np.random.default_rng(1).uniform(-1, 1, size=(20, 2)).astype(np.float32):
        _, r, term, _, info = env.step(a)
        assert set(info) == STEP_INFO_KEYS
        parts = ("cost_theta", "cost_theta_dot", "cost_action", "cost_x_error", "cost_z_error", "cost_velocity_error",
                 "cost_action_rate")
        assert info["cost_action_rate"] == 0.0 and info["reward_precision"] == 0.0  # off by default
        assert info["cost_total"] == pytest.approx(sum(info[p] for p in parts))
        assert info["cost_saturated"] == pytest.approx(0.3 * math.tanh(info["cost_total"] / 0.3))
        assert r == pytest.approx(info["reward_alive"] - info["cost_saturated"] + info["reward_penalty"])
        s = info["state"]
        assert info["cost_theta"] == pytest.approx(0.2 * s[2] ** 2)
        assert info["cost_theta_dot"] == pytest.approx(0.25 * s[7] ** 2)
        assert info["cost_x_error"] == pytest.approx(0.75 * abs(info["tracking_error_x"]))
        if term:
            break


def test_velocity_term_penalises_velocity_error_not_velocity():
    # A reference moving at 0.5 m/s from t = 0; the robot rolls along at 0.5 m/s.
    move = Trajectory.from_waypoints([(0.0, 0.0, R), (2.0, 1.0, R)], name="move")
    s = rest_state(x_dot=0.5, phi_dot=0.5 / R)
    costs = {}
    for name, traj in (("move", move), ("hold", PAPER_TRAJECTORY)):
        e = EWIPEnv(trajectory=traj, control_dt=0.01)
        e.reset(options={"state": s})
        *_, info = e.step(np.array([0.0, 0.245], np.float32))
        costs[name] = info["cost_velocity_error"]
        e.close()
    assert costs["move"] < 0.02
    assert costs["hold"] == pytest.approx(0.5 * 0.5, abs=0.02)


def test_surviving_a_step_never_earns_negative_with_saturation():
    # A violent state (|θ̇| = 20 rad/s) has cost ≈ 100: the literal reward is ≈ −100, the saturated one ≥ 0.
    s = rest_state(theta=0.3, theta_dot=20.0)
    rewards = {}
    for saturate in (True, False):
        e = EWIPEnv(saturate_cost=saturate, control_dt=0.01)
        e.reset(options={"state": s})
        _, rewards[saturate], term, _, info = e.step(np.ones(2, np.float32))
        assert not term and info["cost_total"] > 20
        e.close()
    assert 0.0 <= rewards[True] < 1e-6
    assert rewards[False] < -20
    # Random play: every step that does not end the episode earns ≥ 0.
    e = EWIPEnv(control_dt=0.01)
    rng = np.random.default_rng(4)
    for seed in range(3):
        e.reset(seed=seed)
        for _ in range(100):
            _, r, term, trunc, _ = e.step(rng.uniform(-1, 1, 2).astype(np.float32))
            if term:
                assert r < -49
                break
            assert 0.0 <= r <= 0.3
    e.close()


def test_small_cost_matches_paper_reward():
    e = EWIPEnv()
    f = EWIPEnv(saturate_cost=False)
    for x in (e, f):
        x.reset(options={"state": rest_state(x=0.002, phi=0.02, theta=0.005)})
    a = np.array([0.0, 0.245], np.float32)
    _, r_sat, *_ = e.step(a)
    _, r_lit, *_, info = f.step(a)
    assert r_lit == pytest.approx(0.3 - info["cost_total"])
    assert 0.004 < info["cost_total"] < 0.03
    assert r_sat == pytest.approx(r_lit, abs=1e-4)  # 0.3 tanh(c/0.3) = c − c³/0.27 + …
    e.close()
    f.close()


# ------------------------------------------------------------------- render
def test_rgb_array_render():
    e = EWIPEnv(render_mode="rgb_array")
    e.reset(seed=0)
    e.step(np.zeros(2, np.float32))
    frame = e.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 1
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    env_render_passive_checker(e)
    e.close()


def test_no_rendering_unless_asked(env, monkeypatch):
    import ewip_bullet.media.render as render

    built = []
    monkeypatch.setattr(render, "Renderer", lambda *args, **kwargs: built.append(args))
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert env.render() is None
    assert built == []   # no renderer was built: rendering runs only when a render_mode asks for it


# -------------------------------------------------------------------- lifecycle
def test_no_physics_client_leak():
    before = _connected_clients()
    ids = set()
    for k in range(50):
        e = gym.make("EWIP-EH-v0") if k % 2 else EWIPEnv()
        e.reset(seed=k)
        e.step(e.action_space.sample())
        ids.add(e.unwrapped.sim.client_id)
        e.close()
        e.close()  # idempotent
    assert _connected_clients() == before
    assert len(ids) <= 2  # freed slots are reused
    with pytest.raises(RuntimeError, match="closed"):
        e.unwrapped.reset()


def test_every_registered_id_makes_a_working_env():
    for env_id in ewip_bullet.ENV_IDS:
        env = gym.make(env_id)
        obs, info = env.reset(seed=0)
        assert isinstance(env.unwrapped, ewip_bullet.EWIPEnv) and env.observation_space.contains(obs)
        assert env.step(env.action_space.sample())[0].shape == obs.shape
        env.close()


def test_the_integral_of_the_x_error_is_observed_last():
    """``integral_error=True`` appends Σ e_x·control_dt since the reset (0 at the reset): the integral action a
    tracker needs for zero steady-state error. Held still 0.3 m behind a held reference, it grows by
    0.3 m × 0.05 s per step."""

    hold = Trajectory(times=(0.0, 1.0), x=(0.3, 0.3), z=(R, R))
    env = EWIPEnv(backend="analytic", trajectory=hold, integral_error=True)
    assert env.observation_space.shape == (11,)
    obs, info = env.reset(seed=0, options={"state": task.rest_state(env.params)})
    assert obs[-1] == 0.0
    total = 0.0
    for _ in range(4):
        obs, _, term, _, info = env.step(np.array([0.0, 0.245], np.float32))
        total += info["tracking_error_x"] * env.control_dt
        assert not term and obs[-1] == pytest.approx(total, rel=1e-6)
    assert total == pytest.approx(4 * 0.3 * 0.05, rel=0.05)
    with pytest.raises(ValueError, match="integral_error must be true or false"):
        EWIPEnv(integral_error="yes")


def test_the_action_filter_is_a_first_order_low_pass_on_what_the_robot_gets():
    """``action_filter=T``: the robot gets u_k = u_{k-1} + α·(a_k − u_{k-1}), α = dt / (T + dt), from u = 0 at
    the reset; a constant action is approached as 1 − (1 − α)^k, and the reward's action-rate term sees u."""
    env = EWIPEnv(backend="analytic", control_dt=0.01, action_filter=0.02, action_rate_weight=1.0)
    alpha = 0.01 / (0.02 + 0.01)
    a = np.array([0.3, -0.2])
    env.reset(seed=0, options={"state": task.rest_state(env.params)})
    for k in range(1, 6):
        _, _, term, _, info = env.step(a.astype(np.float32))
        u = (1 - (1 - alpha) ** k) * a.astype(np.float32)
        np.testing.assert_allclose(info["action_physical"], u * env.action_scale, rtol=1e-6)
        du = np.abs(u - (1 - (1 - alpha) ** (k - 1)) * a.astype(np.float32)).sum()
        assert info["cost_action_rate"] == pytest.approx(du, rel=1e-5)
        assert not term
    # A reset starts the filter from rest again.
    env.reset(seed=1)
    _, _, _, _, info = env.step(a.astype(np.float32))
    np.testing.assert_allclose(info["action_physical"], alpha * a.astype(np.float32) * env.action_scale, rtol=1e-6)
    # Off by default, and 0 is off.
    plain = EWIPEnv(backend="analytic", action_filter=0.0)
    assert plain.action_filter is None and EWIPEnv(backend="analytic").action_filter is None
    for bad in (-0.1, float("nan"), "fast", True):
        with pytest.raises(ValueError, match="action_filter"):
            EWIPEnv(backend="analytic", action_filter=bad)


def test_a_loaded_policy_filters_its_actions_as_its_training_env_did():
    """A policy trained with ``action_filter`` gets the same filter back from its ``env_kwargs``: its
    controller commands, step for step, what the env applied to the robot for the same raw actions."""
    from ewip_bullet.controllers.policy import PolicyController

    def raw(obs):   # a deterministic stand-in for an actor
        return np.tanh([3.0 * obs[2] + 0.5 * obs[0], -2.0 * obs[4] + 0.3])

    kwargs = {"control_dt": 0.01, "action_filter": 0.05}
    env = EWIPEnv(backend="analytic", **kwargs)
    ctrl = PolicyController(raw, {"control_dt": 0.01, "env_kwargs": {"action_filter": 0.05}, "error_history": 0},
                            params=env.params)
    assert ctrl.action_filter.alpha == pytest.approx(0.01 / 0.06)
    for episode in range(2):
        obs, info = env.reset(seed=episode)
        ctrl.reset()
        for k in range(50):
            commanded = ctrl.act(info["state"], k * 0.01)
            obs, _, term, trunc, info = env.step(np.asarray(raw(obs), dtype=np.float32))
            np.testing.assert_allclose(commanded, info["action_physical"], rtol=1e-5, atol=1e-7,
                                       err_msg=f"episode {episode} step {k}")
            if term or trunc:
                break
        assert k > 20


def test_the_quadratic_reward_has_a_gradient_at_every_distance():
    """``reward="quadratic"``: the LQR's kind of cost (squares, unsaturated). Twice the x error costs four
    times as much however far from the goal, where the default reward's cost saturates."""
    from ewip_bullet.task import Reward

    state = task.rest_state()
    zero = np.zeros(2)

    def cost(kind, e_x):
        r = Reward.from_spec(kind)
        _, terms = r(state, state, zero, np.array([state[0] + e_x, state[1]]), zero, False, False)
        return terms["cost_total"], terms["cost_saturated"]

    for e in (0.1, 1.0, 3.0):
        (c1, s1), (c2, _) = cost("quadratic", e), cost("quadratic", 2 * e)
        assert c2 - cost("quadratic", 0.0)[0] == pytest.approx(4 * (c1 - cost("quadratic", 0.0)[0]))
        assert s1 == c1   # unsaturated
    far, farther = cost("default", 3.0)[1], cost("default", 6.0)[1]
    assert farther - far < 1e-3   # the default's saturated cost is flat out there
    with pytest.raises(ValueError, match="reward must be one of"):
        Reward.from_spec("cubic")


def test_a_policy_rebuilds_the_integral_observation_from_its_env_kwargs():
    """What a loaded policy rebuilds from ``policy.json``'s env_kwargs (``Observation.from_options``) is the
    env's observation, the integral over the policy's own control period included."""
    kwargs = {"control_dt": 0.01, "integral_error": True, "reference_preview": [5, 20], "relative_observation": True}
    env = EWIPEnv(backend="analytic", error_history=6, **kwargs)
    rebuilt = task.Observation.from_options(6, kwargs)
    from ewip_bullet.controllers import LQRController

    lqr = LQRController(control_dt=0.01)
    lqr.reset()
    scale = np.array(env.action_scale)
    obs, info = env.reset(seed=4)
    mine = rebuilt.reset(info["state"], np.asarray(info["reference"]),
                         ahead=rebuilt.ahead_from_trajectory(env.trajectory, 0.0, 0.01))
    for k in range(1, 300):
        action = np.asarray(lqr.act(info["state"], (k - 1) * 0.01)) / scale
        obs, _, term, trunc, info = env.step(action.astype(np.float32))
        mine = rebuilt.step(info["state"], np.asarray(info["reference"]),
                            ahead=rebuilt.ahead_from_trajectory(env.trajectory, k * 0.01, 0.01))
        np.testing.assert_allclose(mine, obs, rtol=0, atol=1e-6, err_msg=f"step {k}")
        if term or trunc:
            break
    assert k > 100 and abs(obs[-1]) > 1e-4   # the integral moved
