"""The two readings of the paper's reward (eq. 30-32), computed by the one Reward class the env uses."""

import gymnasium
import numpy as np
import pytest

import ewip_bullet  # noqa: F401
from ewip_bullet.task import Reward


def test_paper_reward_is_eq31_as_printed():
    env = gymnasium.make("EWIP-v0", reward="paper", control_dt=0.01)
    obs, info = env.reset(seed=0)
    prev = info["state"]
    a = np.array([0.3, -0.2], np.float32)
    obs, r, term, trunc, info = env.step(a)
    s, (x_ref, z_ref) = info["state"], info["reference"]
    cost = (0.2 * s[2] ** 2 + 0.25 * s[7] ** 2 + 0.02 * (0.3 + -0.2) + 0.75 * (x_ref - s[0])
            + 0.05 * (z_ref - s[1]) + 0.5 * (prev[5] + prev[6]))
    assert r == pytest.approx(0.3 - cost, abs=1e-7)
    assert info["cost_total"] == pytest.approx(cost, abs=1e-7) and info["cost_saturated"] == info["cost_total"]
    assert r == pytest.approx(info["reward_alive"] - info["cost_saturated"] + info["reward_penalty"])


def test_the_readings_differ_where_the_paper_is_signed():
    state, prev = np.zeros(10), np.zeros(10)
    prev[5] = state[5] = 0.5  # moving forward at the reference speed, ahead of the reference
    state[0] = 0.2
    ref, vel = np.array([0.1, 0.0]), np.array([0.5, 0.0])
    default, _ = Reward(saturate_cost=False)(state, prev, np.array([-1.0, 0.0]), ref, vel, False, False)
    paper, _ = Reward(kind="paper")(state, prev, np.array([-1.0, 0.0]), ref, vel, False, False)
    # default: |a|, |e_x|, no velocity error; paper: a signed (pays for -1), e_x signed (pays for being ahead),
    # and the raw previous velocity penalised
    assert default == pytest.approx(0.3 - 0.02 - 0.75 * 0.1)
    assert paper == pytest.approx(0.3 + 0.02 + 0.75 * 0.1 - 0.5 * 0.5)


def test_bad_reward_arguments():
    with pytest.raises(ValueError, match="reward must be one of"):
        gymnasium.make("EWIP-v0", reward="literal")
    with pytest.raises(ValueError, match="theta_weight"):
        gymnasium.make("EWIP-v0", theta_weight=-1.0)
    with pytest.raises(ValueError, match="saturate_cost"):
        Reward(saturate_cost="yes")


def test_action_rate_and_precision_terms():
    """The tracking protocol's two optional terms: the action change since the last step (zero after a
    reset) and a bonus peaked at zero x error; off by default."""
    state, prev, vel = np.zeros(10), np.zeros(10), np.zeros(2)
    ref = np.array([0.1, 0.0])  # 10 cm behind the reference
    a, a_prev = np.array([0.5, -0.2]), np.array([0.1, 0.2])
    base, _ = Reward(saturate_cost=False)(state, prev, a, ref, vel, False, False, prev_action=a_prev)
    r, info = Reward(saturate_cost=False, action_rate_weight=0.1, x_precision_weight=0.4,
                     x_precision_scale=0.1)(state, prev, a, ref, vel, False, False, prev_action=a_prev)
    assert info["cost_action_rate"] == pytest.approx(0.1 * (0.4 + 0.4))
    assert info["reward_precision"] == pytest.approx(0.4 * np.exp(-1.0))
    assert r == pytest.approx(base - 0.08 + 0.4 * np.exp(-1.0))
    assert r == pytest.approx(info["reward_alive"] - info["cost_saturated"] + info["reward_precision"]
                              + info["reward_penalty"])
    # in the env: the first step after a reset charges the whole action, the next one its change
    env = gymnasium.make("EWIP-v0", action_rate_weight=0.1, control_dt=0.01)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.2, 0.0], np.float32))
    assert info["cost_action_rate"] == pytest.approx(0.1 * 0.2, rel=1e-6)
    _, _, _, _, info = env.step(np.array([0.25, 0.0], np.float32))
    assert info["cost_action_rate"] == pytest.approx(0.1 * 0.05, rel=1e-5)
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([0.25, 0.0], np.float32))
    assert info["cost_action_rate"] == pytest.approx(0.1 * 0.25, rel=1e-6)
    env.close()
    with pytest.raises(ValueError, match="x_precision_scale"):
        Reward(x_precision_scale=0.0)
    with pytest.raises(ValueError, match="action_rate_weight"):
        Reward(action_rate_weight=-1.0)


@pytest.mark.parametrize("options", [{}, {"kind": "paper"}, {"saturate_cost": False},
                                     {"action_rate_weight": 0.1, "x_precision_weight": 0.5}])
def test_one_robot_fast_path_is_the_batch_definition(options):
    """A single robot's reward (Python floats) equals its row of the batch (arrays), term by term."""
    rng = np.random.default_rng(1)
    n = 64
    state, prev, ref, ref_vel = (rng.normal(size=(n, d)) for d in (10, 10, 2, 2))
    action, prev_action = rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 2))
    did_fall, out = rng.random(n) < 0.2, rng.random(n) < 0.2
    reward = Reward(**options)
    batch, batch_terms = reward(state, prev, action, ref, ref_vel, did_fall, out, prev_action=prev_action)
    for i in range(n):
        one, terms = reward(state[i], prev[i], action[i], ref[i], ref_vel[i], bool(did_fall[i]), bool(out[i]),
                            prev_action=prev_action[i])
        assert isinstance(one, float) and one == pytest.approx(batch[i], rel=1e-12, abs=1e-12)
        assert set(terms) == set(batch_terms)
        for k, v in batch_terms.items():
            assert terms[k] == pytest.approx(np.broadcast_to(v, (n,))[i], rel=1e-12, abs=1e-12), k
    # No previous action reads as zero in both paths.
    one, _ = Reward(action_rate_weight=1.0)(state[0], prev[0], action[0], ref[0], ref_vel[0], False, False)
    rows, _ = Reward(action_rate_weight=1.0)(state[:1], prev[:1], action[:1], ref[:1], ref_vel[:1],
                                             np.zeros(1, bool), np.zeros(1, bool))
    assert one == pytest.approx(rows[0])


def test_the_env_takes_the_reward_as_one_argument():
    """``reward=`` takes a kind, a mapping of Reward fields or a Reward; field names work as a shorthand;
    all give the same reward, and a term the Reward does not declare is refused by name."""
    from ewip_bullet import EWIPEnv

    ways = [EWIPEnv(reward={"kind": "paper", "x_error_weight": 1.5}),
            EWIPEnv(reward=Reward(kind="paper", x_error_weight=1.5)),
            EWIPEnv(reward="paper", x_error_weight=1.5)]
    assert len({env.reward_fn for env in ways}) == 1
    rewards = []
    for env in ways:
        env.reset(seed=3)
        rewards.append([env.step(np.array([0.1, -0.2], np.float32))[1] for _ in range(5)])
        env.close()
    assert rewards[0] == rewards[1] == rewards[2]
    with pytest.raises(ValueError, match=r"unknown reward term\(s\) \['x_eror_weight'\]"):
        EWIPEnv(reward={"x_eror_weight": 1.0})
    with pytest.raises(ValueError, match="unknown reward term"):
        EWIPEnv(x_eror_weight=1.0)
