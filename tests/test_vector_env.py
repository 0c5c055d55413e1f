"""The natively vectorized analytic env: the same task as EWIPEnv, N robots at once, and SB3 on it."""

import gymnasium
import numpy as np
import pytest

import ewip_bullet  # noqa: F401  (registers the envs)
from ewip_bullet.envs.vector import EWIPVectorEnv
from ewip_bullet.robots.ewip.params import EWIPParams


def _vec(n=4, **kw):
    return gymnasium.make_vec("EWIP-EH-v0", num_envs=n, vectorization_mode="vector_entry_point", backend="analytic",
                              control_dt=0.05, **kw)


def _sync(n=4, **kw):
    return gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make("EWIP-EH-v0", backend="analytic", control_dt=0.05, **kw) for _ in range(n)])


def test_make_vec_gives_the_native_vector_env():
    env = _vec(3)
    assert isinstance(env, EWIPVectorEnv) and env.num_envs == 3
    assert env.single_observation_space.shape == (22,) and env.observation_space.shape == (3, 22)
    assert env.action_space.shape == (3, 2)
    plain = gymnasium.make_vec("EWIP-v0", num_envs=2, vectorization_mode="vector_entry_point", backend="analytic")
    assert plain.single_observation_space.shape == (10,)
    with pytest.raises(ValueError, match="analytic"):
        EWIPVectorEnv(2, backend="pybullet")
    with pytest.raises(ValueError, match="num_envs"):
        EWIPVectorEnv(0)
    with pytest.raises(ValueError, match="error_history"):
        EWIPVectorEnv(2, error_history=-1)


@pytest.mark.parametrize("reward_kw", [{}, {"action_rate_weight": 0.05, "x_precision_weight": 0.5,
                                         "saturate_cost": False, "relative_observation": True}])
def test_matches_sync_vector_env_of_single_envs_through_falls_and_autoresets(reward_kw):
    """Row by row, the batched env is Gymnasium's SyncVectorEnv over the single env (next-step autoreset),
    also with the action-rate term, whose previous action restarts at zero with each episode."""
    vec, sync = _vec(4, **reward_kw), _sync(4, **reward_kw)
    o1, _ = vec.reset(seed=7)
    o2, _ = sync.reset(seed=7)
    np.testing.assert_allclose(o1, o2, atol=1e-6)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(150):  # random actions: robots fall and restart
        a = rng.uniform(-1, 1, (4, 2)).astype(np.float32)
        r1 = vec.step(a)
        r2 = sync.step(a)
        np.testing.assert_allclose(r1[0], r2[0], atol=1e-5)
        np.testing.assert_allclose(r1[1], r2[1], atol=1e-6)
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        ends += int(np.sum(r1[2] | r1[3]))
    assert ends >= 4


def test_info_keys_are_the_single_envs():
    vec = _vec(2)
    single = gymnasium.make("EWIP-EH-v0", backend="analytic", control_dt=0.05)
    _, vinfo = vec.reset(seed=0)
    _, sinfo = single.reset(seed=0)
    assert set(sinfo) <= set(vinfo)
    _, _, _, _, vinfo = vec.step(np.zeros((2, 2), np.float32))
    _, _, _, _, sinfo = single.step(np.zeros(2, np.float32))
    assert set(sinfo) <= set(vinfo)
    for key in sinfo:
        assert len(vinfo[key]) == 2, key
        np.testing.assert_allclose(np.asarray(vinfo[key][0], dtype=float), np.asarray(sinfo[key], dtype=float),
                                   atol=1e-9, err_msg=key)


def test_same_step_autoreset_keeps_the_last_observation():
    vec = EWIPVectorEnv(2, control_dt=0.05, error_history=6, autoreset_mode="same_step")
    vec.reset(seed=0)
    for _ in range(60):
        obs, r, term, trunc, info = vec.step(np.array([[0.6, 0.0], [0.0, 0.0]], np.float32))  # robot 0 falls
        if term[0]:
            break
    assert term[0] and info["_final_obs"][0] and not info["_final_obs"][1]
    np.testing.assert_allclose(info["final_obs"][0][:10], info["final_info"]["state"][0], atol=1e-6)
    assert abs(info["final_obs"][0][7]) > 0.5  # it was falling fast
    assert abs(obs[0][2]) <= 0.02 and abs(obs[0][7]) <= 0.05  # already the next episode's start


def test_model_invalid_ends_the_episode():
    slippery = EWIPParams().replace(ground_friction=0.05)
    vec = _vec(2, params=slippery)
    vec.reset(seed=0)
    _, r, term, _, info = vec.step(np.array([[1.0, 0.0], [0.0, 0.0]], np.float32))
    assert info["model_invalid"][0] and term[0] and not info["model_invalid"][1]
    assert r[0] < -40  # the fall penalty


def test_batched_disturbances():
    vec = _vec(4, disturbances=[{"reference_sampler": {}}, {"push": {"impulse": [0.03, 0.03], "time": [0.2, 0.2]}},
                                {"observation_noise": {}}])
    obs, info = vec.reset(seed=3)
    assert len({t.times for t in vec.unwrapped.trajectories}) == 4
    pushes = []
    for _ in range(10):
        obs, _, _, _, info = vec.step(np.zeros((4, 2), np.float32))
        pushes.append(info["push"])
    assert np.all(np.sum(np.abs(pushes) > 0, axis=0) == 1)
    assert not np.allclose(info["observed_state"], info["state"])
    np.testing.assert_allclose(obs[:, :10], info["observed_state"], atol=1e-5)
    with pytest.raises(ValueError, match="disturbances"):
        _vec(2, disturbances=[{"push": {"impulse": [0.04, 0.01]}}])


def test_sb3_trains_on_it_with_vecnormalize():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from ewip_bullet.training.vec_env import SB3VecEnv

    venv = VecNormalize(VecMonitor(SB3VecEnv(EWIPVectorEnv(8, control_dt=0.05, error_history=6,
                                                           autoreset_mode="same_step"))))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(512)
    assert any(not np.allclose(a.numpy(), b.detach().numpy()) for a, b in zip(before, model.policy.parameters()))
    assert venv.obs_rms.count > 500


def test_robot_randomization_draws_per_robot_params_at_reset():
    env = EWIPVectorEnv(4, control_dt=0.05, error_history=6,
                        disturbances=[{"robot_randomization": {"bob_mass": [0.8, 1.2], "ground_friction": [0.7, 1.3]}}])
    env.reset(seed=3)
    nominal = env.params
    robots = env.sim.robot_params
    masses = np.array([p.bob_mass for p in robots])
    friction = np.array([p.ground_friction for p in robots])
    assert len(set(masses.tolist())) == 4 and env.sim.params == nominal
    assert np.all((masses >= 0.8 * nominal.bob_mass) & (masses <= 1.2 * nominal.bob_mass))
    assert np.all((friction >= 0.7 * nominal.ground_friction) & (friction <= 1.3 * nominal.ground_friction))
    for _ in range(5):
        obs, reward, *_ = env.step(np.zeros((4, 2), dtype=np.float32))
        assert obs.shape == (4, 22) and np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    env.close()


def test_analytic_env_agrees_with_the_pybullet_env():
    """The same start and the same 0.5 s of inputs (an LQR's, then held): the two backends' envs agree."""
    from ewip_bullet.controllers import LQRController

    lqr = LQRController()
    envs = {b: gymnasium.make("EWIP-EH-v0", backend=b, control_dt=0.01) for b in ("analytic", "pybullet")}
    start = np.array([0.0, 0.1, 0.08, 0.0, 0.32, 0.05, 0.0, -0.1, 0.5, 0.02])
    states = {b: [e.reset(seed=0, options={"state": start})[1]["state"]] for b, e in envs.items()}
    lqr.reset()
    for k in range(50):
        tau, f_in = lqr.act(states["pybullet"][-1], k * 0.01)
        a = np.clip([tau / 0.5, f_in / 5.0], -1, 1).astype(np.float32)
        for b, e in envs.items():
            states[b].append(e.step(a)[4]["state"])
    d = np.abs(np.array(states["analytic"]) - np.array(states["pybullet"])).max(axis=0)
    assert d[2] <= 5e-3 and d[0] <= 2e-3 and d[4] <= 2e-3, d
    assert abs(np.array(states["pybullet"])[:, 2]).max() > 0.05  # it did move


def test_reset_with_a_state_goes_through_the_noise_and_checks_its_shape():
    vec = _vec(2, disturbances=[{"observation_noise": {"scale": 0.0}}])
    start = np.array([1.0, 0.1, 0.0, 10.0, 0.375, 0.0, 0.0, 0.0, 0.0, 0.0])
    obs, info = vec.reset(seed=0, options={"state": start})
    assert np.allclose(obs[:, 0], 1.0) and np.allclose(info["state"][:, 0], 1.0)
    with pytest.raises(ValueError, match="options\\['state'\\]"):
        vec.reset(options={"state": np.zeros(9)})


def test_a_restarting_row_reports_its_reset_not_the_discarded_step():
    vec = _vec(2)
    vec.reset(seed=0)
    for _ in range(80):
        _, _, term, trunc, _ = vec.step(np.array([[0.6, 0.0], [0.0, 0.0]], np.float32))
        if term[0]:
            break
    assert term[0]
    _, r, term, trunc, info = vec.step(np.zeros((2, 2), np.float32))  # robot 0 restarts here
    assert r[0] == 0 and not term[0] and info["time"][0] == 0
    assert info["cost_total"][0] == 0 and info["reward_penalty"][0] == 0 and not info["model_invalid"][0]
    assert info["cost_total"][1] > 0  # robot 1 stepped as usual


def test_randomized_robots_start_within_their_own_link_range():
    vec = _vec(8, disturbances=[{"robot_randomization": {"link_length_min": [1.2, 1.3]}},
                                {"start_states": {"l": 0.12}}])
    _, info = vec.reset(seed=0)
    mins = [p.link_length_min for p in vec.sim.robot_params]
    assert all(m <= s[4] for m, s in zip(mins, info["state"]))


def test_disturbance_parity_between_the_single_env_the_batch_and_the_backends():
    """One definition of an episode's draws: a wrapped EWIPEnv reset with seed s, robot 0 of the batch reset
    with seed s, and the PyBullet env with the same wrappers meet the same robot, reference, start and push,
    whatever order the wrappers were applied in; the analytic single env and the batch then step alike."""
    import gymnasium

    from ewip_bullet.envs.vector import EWIPVectorEnv
    from ewip_bullet.envs.wrappers import apply_wrappers

    specs = [{"reference_sampler": {"distance": [0.3, 1.5], "speed": [0.2, 0.5]}},
             {"robot_randomization": {"bob_mass": [0.8, 1.2], "ground_friction": [0.7, 1.3]}},
             {"push": {"impulse": [0.02, 0.04], "time": [0.5, 1.5]}}]
    kwargs = {"control_dt": 0.01, "error_history": 6}
    single = apply_wrappers(gymnasium.make("EWIP-EH-v0", backend="analytic", **kwargs), specs)
    reordered = apply_wrappers(gymnasium.make("EWIP-EH-v0", backend="pybullet", **kwargs), specs[::-1])
    batch = EWIPVectorEnv(1, disturbances=specs, autoreset_mode="same_step", **kwargs)
    for seed in (3, 11):
        obs_s, info_s = single.reset(seed=seed)
        obs_p, info_p = reordered.reset(seed=seed)
        obs_b, info_b = batch.reset(seed=seed)
        a, b = single.unwrapped.last_episode, reordered.unwrapped.last_episode
        assert a.draws == b.draws and a.params == b.params == batch.sim.robot_params[0]
        assert a.trajectory == b.trajectory == batch.trajectories[0]
        np.testing.assert_array_equal(a.start, b.start)
        np.testing.assert_array_equal(info_s["state"], info_b["state"][0])
        assert (a.push_step, a.push_impulse) == (b.push_step, b.push_impulse)
        np.testing.assert_array_equal(obs_s, obs_b[0])
        rng = np.random.default_rng(seed)
        pushed = []
        for _ in range(200):   # past the push (0.5-1.5 s): the same physics, push included
            action = rng.uniform(-0.2, 0.2, 2).astype(np.float32)
            o_s, r_s, term_s, trunc_s, i_s = single.step(action)
            o_b, r_b, term_b, trunc_b, i_b = batch.step(action[None])
            # One core for one robot and for N: the same numbers, bit for bit (the push included).
            np.testing.assert_array_equal(i_s["state"], i_b["state"][0])
            np.testing.assert_array_equal(o_s, i_b["final_obs"][0] if term_b[0] or trunc_b[0] else o_b[0])
            # (the reward's one definition on floats and on arrays: math.tanh against np.tanh, 1e-16 apart)
            assert r_s == pytest.approx(float(r_b[0]), abs=1e-12) and i_s["push"] == float(i_b["push"][0])
            pushed.append(i_s["push"])
            if term_s or trunc_s:
                break
        assert len(pushed) <= a.push_step or any(p != 0.0 for p in pushed)   # the push came, unless it fell first
    single.close()
    reordered.close()
