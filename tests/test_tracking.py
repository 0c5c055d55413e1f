"""The tracking protocol's observation options (``relative_observation``, ``reference_preview``):

* off by default: the observation is exactly the paper's eq. 28 (10-state + error pairs);
* the options are one definition (:class:`ewip_bullet.task.Observation`) that the PyBullet env, the
  batched analytic env and the controller of :func:`~ewip_bullet.controllers.load_policy` (from
  ``policy.json``'s ``env_kwargs``) rebuild identically, step by step, past the history length;
* bad option values are errors.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import ewip_bullet  # noqa: F401  (registers the envs)
from ewip_bullet.controllers.policy import ActorSpec, build_actor, load_policy, save_policy
from ewip_bullet.envs.vector import EWIPVectorEnv
from ewip_bullet.task import STATE_DIM, Observation, rest_state
from ewip_bullet.trajectory import ReferenceFamily

OPTIONS = {"relative_observation": True, "reference_preview": [3, 10, 40]}
DT = 0.01


def _reference():
    # an early, fast first move and a short total, so the preview runs past the trajectory's end
    return ReferenceFamily(hold=(0.05, 0.1), distance=(0.3, 0.4), speed=(0.7, 0.8), segments=(1, 1)).sample(
        np.random.default_rng(5))


def _policy_folder(tmp_path, options, error_history=6):
    dim = Observation.from_options(error_history, options).dim
    spec = ActorSpec((dim, 8, 2), "tanh", "tanh")
    net = build_actor(spec)
    meta = {"variant": "tracking-test", "algo": "ppo", "env_id": "EWIP-EH-v0", "control_dt": DT,
            "error_history": error_history, "env_kwargs": {"control_dt": DT, **options}}
    return save_policy(tmp_path / "policy", spec, net.state_dict(), None, meta)


def test_defaults_are_the_paper_observation():
    env = gym.make("EWIP-EH-v0", control_dt=DT).unwrapped
    obs, info = env.reset(seed=0)
    assert obs.shape == (STATE_DIM + 12,)
    s, ref = info["state"], np.array(info["reference"])
    expected = np.concatenate([s, np.tile(ref - s[:2], 6)])
    np.testing.assert_allclose(obs, expected.astype(np.float32))
    for _ in range(10):
        obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    np.testing.assert_allclose(obs[:STATE_DIM], info["state"].astype(np.float32))
    env.close()
    assert Observation(6).dim == Observation.from_options(6, {}).dim == 22


@pytest.mark.parametrize("backend", ["pybullet", "analytic"])
def test_env_and_loaded_controller_agree(tmp_path, backend):
    traj = _reference()
    env = gym.make("EWIP-EH-v0", control_dt=DT, backend=backend, trajectory=traj, **OPTIONS).unwrapped
    ctrl = load_policy(_policy_folder(tmp_path, OPTIONS), trajectory=traj)
    assert env.observation_space.shape == (STATE_DIM + 12 + 3,)
    obs, info = env.reset(options={"state": rest_state()})
    ctrl.reset()
    np.testing.assert_allclose(obs, ctrl.observation(info["state"], info["time"]), atol=1e-6)
    assert obs[3] == 0.0 and obs[0] == pytest.approx(info["state"][0] - info["reference"][0], abs=1e-7)
    steps = int(traj.duration / DT) + 20  # past the history length, the move and the trajectory's end
    n = 0
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        np.testing.assert_allclose(obs, ctrl.observation(info["state"], info["time"]), atol=1e-6)
        n += 1
        if terminated or truncated:
            break
    assert n > 6 + 40  # more steps than the error history and the longest preview
    env.close()


def test_preview_values():
    traj = _reference()
    env = gym.make("EWIP-EH-v0", control_dt=DT, backend="analytic", trajectory=traj, **OPTIONS).unwrapped
    obs, info = env.reset(options={"state": rest_state()})
    x = info["state"][0]
    want = [traj.x_ref(p * DT) - x for p in OPTIONS["reference_preview"]]
    np.testing.assert_allclose(obs[-3:], want, atol=1e-6)
    env.close()


def test_vector_env_matches_single_env():
    traj = _reference()
    single = gym.make("EWIP-EH-v0", control_dt=DT, backend="analytic", trajectory=traj, **OPTIONS).unwrapped
    vec = EWIPVectorEnv(3, control_dt=DT, error_history=6, trajectory=traj, **OPTIONS)
    s0 = rest_state()
    obs1, _ = single.reset(options={"state": s0})
    obsv, _ = vec.reset(options={"state": s0})
    assert vec.single_observation_space.shape == single.observation_space.shape
    np.testing.assert_allclose(obsv[0], obs1, atol=1e-6)
    for k in range(60):
        a = np.array([0.02 * np.sin(k / 5.0), 0.0], dtype=np.float32)
        obs1, _, t1, _, _ = single.step(a)
        obsv, _, tv, _, _ = vec.step(np.tile(a, (3, 1)))
        np.testing.assert_allclose(obsv[0], obs1, atol=1e-5)
        assert bool(tv[0]) == bool(t1)
        if t1:
            break
    single.close()
    vec.close()


def test_vector_env_preview_per_robot_reference():
    vec = EWIPVectorEnv(4, control_dt=DT, error_history=2, disturbances=[{"reference_sampler": {}}], **OPTIONS)
    obs, info = vec.reset(seed=3)
    for k in range(5):
        obs, _, _, _, info = vec.step(np.zeros((4, 2)))
    t = info["time"]
    for i, traj in enumerate(vec.trajectories):
        x = info["state"][i, 0]
        want = [traj.x_ref(t[i] + p * DT) - x for p in OPTIONS["reference_preview"]]
        np.testing.assert_allclose(obs[i, -3:], want, atol=1e-5)
        assert obs[i, 0] == pytest.approx(x - traj.x_ref(t[i]), abs=1e-5)
    vec.close()


def test_policy_json_carries_the_options(tmp_path):
    folder = _policy_folder(tmp_path, OPTIONS)
    meta = json.loads((folder / "policy.json").read_text())
    assert meta["env_kwargs"]["reference_preview"] == [3, 10, 40] and meta["observation_dim"] == 25
    ctrl = load_policy(folder)
    state = rest_state()
    state[0], state[3] = 0.3, 1.5
    obs = ctrl.observation(state, 5.0)   # the controller builds the observation the options describe
    assert obs.shape == (25,)
    assert obs[0] == pytest.approx(0.3 - ctrl.trajectory.x_ref(5.0), abs=1e-6) and obs[3] == 0  # relative
    # a policy.json whose options do not match the actor's input size is refused, naming the file
    meta["env_kwargs"]["reference_preview"] = [3]
    (folder / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="policy.json"):
        load_policy(folder)


@pytest.mark.parametrize("kwargs", [{"reference_preview": [0]}, {"reference_preview": [1.5]},
                                    {"reference_preview": 3}, {"relative_observation": "yes"}])
def test_bad_options(kwargs):
    with pytest.raises(ValueError):
        gym.make("EWIP-EH-v0", backend="analytic", **kwargs)
