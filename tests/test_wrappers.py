"""The disturbance wrappers: each does what it says, draws from the env's generator, and checks its arguments."""

import gymnasium
import numpy as np
import pytest

import ewip_bullet  # noqa: F401  (registers the envs)
from ewip_bullet.envs.wrappers import (NOISE_STD, ObservationNoise, RandomPush, ReferenceSampler,
                                       RobotRandomization, StartStates, apply_wrappers)
from ewip_bullet.task import FALL_ANGLE
from ewip_bullet.trajectory import PAPER_TRAJECTORY, ReferenceFamily


def _env(**kw):
    return gymnasium.make("EWIP-EH-v0", control_dt=0.01, **kw)


def _rollout(env, seed, n=30):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, *_ = env.step(np.zeros(2, np.float32))
        out.append(obs)
    return np.array(out)


def test_observation_noise_rebuilds_the_error_history_from_the_measurement():
    env = ObservationNoise(_env(), scale=2.0)
    obs, info = env.reset(seed=0)
    measured = info["observed_state"]
    assert np.allclose(obs[:10], measured, atol=1e-6) and not np.allclose(measured, info["state"])
    # e = ref - measured, for every history entry at reset
    assert np.allclose(obs[10::2], info["reference"][0] - measured[0], atol=1e-6)
    for _ in range(8):  # more steps than the history holds: the oldest entry drops out
        prev = obs
        obs, _, _, _, info = env.step(np.zeros(2, np.float32))
        assert obs[10] == pytest.approx(info["reference"][0] - info["observed_state"][0], abs=1e-6)
        np.testing.assert_allclose(obs[12:], prev[10:-2], atol=1e-7)
    plain = ObservationNoise(_env())
    noise = np.array([(lambda i: i["observed_state"] - i["state"])(plain.reset(seed=s)[1]) for s in range(50)])
    np.testing.assert_allclose(noise.std(axis=0), NOISE_STD, rtol=0.4)  # the documented standard deviations
    with pytest.raises(ValueError, match="std"):
        ObservationNoise(_env(), std=[1.0] * 9)


def test_noise_is_seeded_by_the_env():
    a, b, c = (_rollout(ObservationNoise(_env()), s) for s in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_push_tilts_the_robot_once_at_the_drawn_time():
    env = RandomPush(_env(), impulse=[0.03, 0.03], time=[0.1, 0.2])
    env.reset(seed=0)
    assert 0.1 <= env.push_time <= 0.2 and abs(env.push_impulse) == pytest.approx(0.03)
    pushes, thetas = [], []
    for _ in range(40):
        _, _, term, _, info = env.step(np.zeros(2, np.float32))
        pushes.append(info["push"])
        thetas.append(info["state"][2])
    assert sum(p != 0 for p in pushes) == 1
    quiet = _rollout(_env(), 0, 40)
    assert abs(thetas[-1] - quiet[-1][2]) > 1e-3
    drawn = []
    for s in range(12):
        w = RandomPush(_env(), time=[1.0, 1.0])
        w.reset(seed=s)
        drawn.append(w.push_impulse)
    assert min(drawn) < 0 < max(drawn) and all(0.02 <= abs(d) <= 0.04 for d in drawn)
    never = RandomPush(_env(), probability=0.0)
    never.reset(seed=0)
    assert never.push_time == np.inf


def test_robot_randomization_rebuilds_the_simulation():
    env = RobotRandomization(_env(), bob_mass=(0.8, 1.2), ground_friction=(0.7, 1.3))
    masses = []
    for s in range(4):
        _, info = env.reset(seed=s)
        u = env.unwrapped
        masses.append(u.params.bob_mass)
        assert u.sim.params.bob_mass == u.params.bob_mass == info["params"]["bob_mass"]
        assert 0.8 * 0.125 <= u.params.bob_mass <= 1.2 * 0.125
    assert len(set(masses)) == 4
    fixed = RobotRandomization(_env(), bob_mass=(0.8, 0.8))
    fixed.reset(seed=0)
    assert fixed.unwrapped.params.bob_mass == pytest.approx(0.1)
    with pytest.raises(ValueError, match="bob_mas"):
        RobotRandomization(_env(), bob_mas=(0.8, 1.2))
    with pytest.raises(ValueError, match="must be"):
        RobotRandomization(_env(), bob_mass=(-1.0, -0.5))


def test_start_states():
    env = StartStates(_env(), x_range=(0.5, 1.0), theta=0.1)
    starts = [env.reset(seed=s)[1]["state"] for s in range(6)]
    assert all(0.5 <= s[0] <= 1.0 and abs(s[2]) <= 0.1 for s in starts)
    assert max(abs(s[2]) for s in starts) > 0.02  # wider than the env's own ±0.02 rad
    exact = env.reset(options={"state": starts[0]})[1]["state"]
    np.testing.assert_array_equal(exact, starts[0])
    with pytest.raises(ValueError, match="tehta"):
        StartStates(_env(), tehta=0.1)


def test_reference_sampler_draws_a_new_reference_per_episode():
    env = ReferenceSampler(_env(), distance=[0.3, 3.0], speed=[0.1, 0.8], segments=[1, 3])
    trajs = [env.reset(seed=s)[1]["trajectory"] for s in range(8)]
    assert len({t.times for t in trajs}) == 8
    again = env.reset(seed=3)[1]["trajectory"]
    assert again == trajs[3]
    for t in trajs:
        moves = np.diff(t.x)
        speeds = np.abs(moves) / np.diff(t.times)
        assert all(0.3 - 1e-9 <= abs(m) <= 3.0 + 1e-9 for m in moves if m != 0)
        assert all(0.1 - 1e-9 <= v <= 0.8 + 1e-9 for v, m in zip(speeds, moves) if m != 0)
        assert np.all(np.abs(t.x) <= 3.0 + 1e-9)
    assert any(np.any(np.diff(t.x) < 0) for t in trajs) and any(np.any(np.diff(t.x) > 0) for t in trajs)
    # The episode lasts the drawn reference.
    env.reset(seed=0)
    u = env.unwrapped
    assert u.max_steps == pytest.approx(np.ceil(u.trajectory.duration / 0.01 - 1e-9))
    paper = ReferenceSampler(_env(), paper_probability=1.0)
    assert paper.reset(seed=0)[1]["trajectory"] == PAPER_TRAJECTORY
    with pytest.raises(ValueError, match="speed"):
        ReferenceSampler(_env(), speed=[0.8, 0.1])


def test_the_paper_trajectory_is_a_member_of_the_default_family():
    f = ReferenceFamily()
    assert f.hold[0] <= 3.0 <= f.hold[1] and f.distance[0] <= 2.0 <= f.distance[1]
    assert f.speed[0] <= 0.5 <= f.speed[1] and f.segments[0] == 1


def test_apply_wrappers_from_a_config_list():
    env = apply_wrappers(_env(), [{"reference_sampler": {}}, {"robot_randomization": {"bob_mass": [0.8, 1.2]}},
                                  {"push": {"impulse": [0.02, 0.04]}}, {"observation_noise": None}])
    assert isinstance(env, ObservationNoise)
    a = _rollout(env, 5, 50)
    env2 = apply_wrappers(_env(), [{"reference_sampler": {}}, {"robot_randomization": {"bob_mass": [0.8, 1.2]}},
                                   {"push": {"impulse": [0.02, 0.04]}}, {"observation_noise": None}])
    np.testing.assert_array_equal(a, _rollout(env2, 5, 50))
    with pytest.raises(ValueError, match=r"wrappers\[0\].*unknown wrapper 'shake'"):
        apply_wrappers(_env(), [{"shake": {}}])
    with pytest.raises(ValueError, match=r"wrappers\[0\] \(push\).*impulse"):
        apply_wrappers(_env(), [{"push": {"impulse": [0.04, 0.02]}}])


@pytest.mark.parametrize("beyond", [True, False])
def test_the_env_and_the_runner_judge_a_fall_alike(beyond):
    """A start just past the fall angle is a fall for both the env (it terminates) and the runner's log;
    just inside it, neither."""
    from ewip_bullet import run_episode
    from ewip_bullet.controllers import LQRController

    start = _env().unwrapped.sim.rest_state()
    start[2] = FALL_ANGLE + (1e-3 if beyond else -0.05)
    env = _env()
    env.reset(seed=0, options={"state": start})
    terminated = env.step(np.zeros(2, np.float32))[2]
    log = run_episode(LQRController(), initial_state=start, duration=0.05)
    assert terminated == log.fell == beyond


def test_observation_noise_keeps_the_envs_observation_options():
    base = gymnasium.make("EWIP-EH-v0", control_dt=0.01, relative_observation=True, reference_preview=[10, 50])
    env = ObservationNoise(base, scale=0.0)
    assert env.observation_space.shape == (24,)
    clean = gymnasium.make("EWIP-EH-v0", control_dt=0.01, relative_observation=True, reference_preview=[10, 50])
    a, b = env.reset(seed=0)[0], clean.reset(seed=0)[0]
    np.testing.assert_allclose(a, b, atol=1e-6)
    for _ in range(5):
        a = env.step(np.zeros(2, np.float32))[0]
        b = clean.step(np.zeros(2, np.float32))[0]
    assert a.shape == (24,)
    np.testing.assert_allclose(a, b, atol=1e-6)  # zero noise: exactly the env's own observation
