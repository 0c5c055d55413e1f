"""EnvSpec: one checked record of an env's settings and disturbances, taken by all three envs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ewip_bullet.envs import EWIPEnv, EnvSpec
from ewip_bullet.envs.vector import EWIPVectorEnv
from ewip_bullet.task import Reward

PUSH = [{"push": {"impulse": [0.02, 0.04], "time": [0.1, 0.3]}}]


def test_from_kwargs_takes_the_registered_defaults_and_the_reward_shorthand():
    spec = EnvSpec.from_kwargs("EWIP-EH-v0", control_dt=0.01, x_error_weight=1.0)
    assert spec.error_history == 6 and spec.control_dt == 0.01 and spec.n_substeps == 10
    assert spec.reward == Reward(x_error_weight=1.0)
    assert spec.obs_dim == 22
    assert EnvSpec.from_kwargs("EWIP-v0", error_history=3).obs_dim == 16


def test_from_kwargs_reads_waypoints_and_the_jump_defaults():
    spec = EnvSpec.from_kwargs(None, trajectory=[[0, 0, 0.1], [2, 1, 0.1]])
    assert spec.trajectory.duration == 2.0
    jump = EnvSpec.from_kwargs("EWIP-Jump-v0", stall_time=1.0)   # the terrain env's own keys are its own
    assert (jump.control_dt, jump.error_history) == (0.01, 6)


@pytest.mark.parametrize("kwargs, message", [
    ({"control_dt": -1}, "control_dt must be positive"),
    ({"control_dt": 0.0123}, "integer multiple of physics_dt"),
    ({"backend": "bullet"}, "backend must be one of"),
    ({"error_history": -1}, "error_history must be a non-negative integer"),
    ({"foo": 1}, "unknown reward term(s) ['foo']"),
    ({"integral_error": "yes"}, "integral_error must be true or false"),
    ({"action_filter": -0.1}, "action_filter"),
    ({"disturbances": [{"push": {"impulse": [1, 0]}}]}, "disturbances[0] (push): RandomPush: impulse"),
    ({"disturbances": [{"wind": {}}]}, "unknown wrapper 'wind'"),
    ({"disturbances": [{"step_randomization": {}}]}, "it is for EWIP-Jump-v0"),
    ({"disturbances": [{"robot_randomization": {"bob_mas": [0.8, 1.2]}}]}, "unknown EWIPParams field(s) ['bob_mas']"),
])
def test_bad_settings_are_refused_naming_what_was_wrong(kwargs, message):
    with pytest.raises(ValueError) as err:
        EnvSpec.from_kwargs("EWIP-v0", **kwargs)
    assert message in str(err.value)


def test_an_unknown_env_id_is_refused():
    with pytest.raises(ValueError, match="env_id must be an E-WIP env"):
        EnvSpec.from_kwargs("CartPole-v1")


def test_the_spec_is_frozen_and_replace_checks_again():
    spec = EnvSpec.from_kwargs(disturbances=PUSH)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.control_dt = 0.01
    faster = spec.replace(control_dt=0.01)
    assert faster.disturbances == spec.disturbances and faster.n_substeps == 10
    with pytest.raises(ValueError, match="control_dt"):
        spec.replace(control_dt=0.0)


def test_disturbances_are_read_without_an_env():
    spec = EnvSpec.from_kwargs(disturbances=PUSH + [{"start_states": {"theta": 0.1}}])
    d = spec.new_disturbances()
    assert d.push_impulse == (0.02, 0.04) and d.push_time == (0.1, 0.3)
    assert spec.start_distribution.theta == 0.1
    assert spec.new_disturbances() is not d   # each env gets its own: wrappers add to it


def _rollout(env, steps=30):
    obs, _ = env.reset(seed=4)
    out = [obs]
    for k in range(steps):
        obs, reward, *_ = env.step(np.array([0.3 * np.sin(0.2 * k), 0.1]))
        out.append(obs)
    env.close()
    return np.array(out)


def test_a_single_env_built_from_a_spec_runs_as_from_its_keywords():
    kwargs = dict(backend="analytic", control_dt=0.02, error_history=2, reward="paper")
    spec = EnvSpec.from_kwargs(**kwargs)
    assert np.array_equal(_rollout(EWIPEnv(spec)), _rollout(EWIPEnv(**kwargs)))
    assert EWIPEnv(spec).env_spec is spec


def test_a_spec_with_disturbances_in_a_single_env_is_the_wrapped_env():
    from ewip_bullet.envs.wrappers import apply_wrappers

    spec = EnvSpec.from_kwargs(backend="analytic", control_dt=0.02, disturbances=PUSH)
    wrapped = apply_wrappers(EWIPEnv(backend="analytic", control_dt=0.02), PUSH)
    assert np.array_equal(_rollout(EWIPEnv(spec)), _rollout(wrapped))


def test_the_vector_env_takes_the_spec():
    spec = EnvSpec.from_kwargs(backend="analytic", control_dt=0.02, disturbances=PUSH)
    a, b = EWIPVectorEnv(3, spec), EWIPVectorEnv(3, control_dt=0.02, disturbances=PUSH)
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    for _ in range(20):
        act = np.full((3, 2), 0.2)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    assert a.single_observation_space.shape == (spec.obs_dim,)


def test_a_spec_and_keywords_at_once_are_refused():
    spec = EnvSpec.from_kwargs(backend="analytic")
    with pytest.raises(ValueError, match="not both"):
        EWIPVectorEnv(2, spec, control_dt=0.01)
    with pytest.raises(TypeError, match="spec must be an EnvSpec"):
        EWIPEnv({"control_dt": 0.01})


def test_the_vector_env_refuses_a_pybullet_spec():
    with pytest.raises(ValueError, match="analytic backend only"):
        EWIPVectorEnv(2, EnvSpec.from_kwargs())


def test_the_jax_env_takes_the_spec():
    pytest.importorskip("jax")
    from ewip_bullet.envs.jax_env import JaxEWIPEnv

    spec = EnvSpec.from_kwargs("EWIP-EH-v0", backend="analytic", control_dt=0.02)
    env = JaxEWIPEnv(4, spec, bank_size=2)
    assert env.env_spec is spec and env.observation_dim == 22
    with pytest.raises(ValueError, match="analytic model only"):
        JaxEWIPEnv(4, EnvSpec.from_kwargs())
