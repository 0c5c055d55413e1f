"""The JAX env against EWIPVectorEnv, step by step: observations, rewards, terminations, autoresets,
disturbances (replayed from the JAX env's own draws), in float64 and in float32."""

from __future__ import annotations

import math

import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

from ewip_bullet.envs.jax_env import JaxEWIPEnv  # noqa: E402
from ewip_bullet.envs.disturbances import Episode  # noqa: E402
from ewip_bullet.envs.vector import EWIPVectorEnv  # noqa: E402
from ewip_bullet.task import Observation  # noqa: E402

DISTURBANCES = [{"reference_sampler": {"paper_probability": 0.3, "hold": [0.2, 0.5], "distance": [0.3, 1.0],
                                       "speed": [0.4, 0.8], "segments": [1, 2]}},
                {"start_states": {"theta": 0.05, "theta_dot": 0.1, "x": 0.02, "l": 0.02}},
                {"robot_randomization": {"bob_mass": [0.8, 1.2], "ground_friction": [0.7, 1.3],
                                         "wheel_radius": [0.9, 1.1]}},
                {"push": {"impulse": [0.01, 0.04], "time": [0.1, 0.6], "probability": 0.7}}]


class Replayed(EWIPVectorEnv):
    """EWIPVectorEnv whose new episodes are the JAX env's: each reset takes the robot, the reference,
    the start and the push the JAX env drew for that row (set by the test before each step)."""

    draws: dict | None = None

    def draw_episode(self, i, start, fixed_start):
        d = self.draws
        return Episode(d["robots"][d["robot"][i]], {}, d["references"][d["ref"][i]], d["state"][i],
                       int(d["push_k"][i]), float(d["push_impulse"][i]))

    def sync(self, states: np.ndarray, rows: np.ndarray) -> None:
        """Put robots ``rows`` in the JAX env's states (mid-episode), so that each step is compared on
        the same inputs: the closed loop is unstable enough to grow rounding differences ×1.4 per step."""
        self.sim.reset(states, mask=rows)
        self.core.state[rows] = self.sim.state()[rows]


def _draws(env: JaxEWIPEnv, s) -> dict:
    return {"robots": env.bank_robots, "references": env.bank_references, "robot": np.asarray(s.robot),
            "ref": np.asarray(s.ref), "state": np.asarray(s.state), "push_k": np.asarray(s.push_k),
            "push_impulse": np.asarray(s.push_impulse)}


def _compare(n: int, steps: int, tol: float, disturbances=None, action_scale: float = 0.6, sync: bool = True,
             stop_tol: float | None = None, rtol: float = 0.0, **kwargs) -> dict:
    env = JaxEWIPEnv(n, disturbances=disturbances, bank_size=64, **kwargs)
    ref = Replayed(n, autoreset_mode="same_step", disturbances=disturbances, **kwargs)
    s, obs = env.reset(jax.random.key(3))
    ref.draws = _draws(env, s)
    obs_np, _ = ref.reset(seed=0)
    assert np.abs(np.asarray(obs) - obs_np).max() <= tol
    step = jax.jit(env.step)
    rng = np.random.default_rng(1)
    worst, ended, pushed, invalid, stop_worst, stops = 0.0, 0, 0, 0, 0.0, 0
    for t in range(steps):
        # A balancing feedback plus noise: episodes of every length, falls, slips and timeouts.
        a = np.clip(np.stack([3.0 * obs_np[:, 2] + 0.3 * obs_np[:, 7], -0.2 * obs_np[:, 9]], axis=1)
                    + action_scale * rng.standard_normal((n, 2)), -1, 1)
        s, obs, r, term, trunc, info = step(s, jnp.asarray(a))
        ref.draws = _draws(env, s)  # the rows that end now start the JAX env's next episodes
        obs_np, r_np, term_np, trunc_np, info_np = ref.step(a)
        np.testing.assert_array_equal(np.asarray(term), term_np, err_msg=f"terminated, step {t}")
        np.testing.assert_array_equal(np.asarray(trunc), trunc_np, err_msg=f"truncated, step {t}")
        done = term_np | trunc_np
        # |a − b| beyond rtol·|b|: float32 holds φ (~20 rad after 2 m) to ~2e-6, x to ~2e-7 (rtol 0 in float64).
        rel = lambda a, b: np.abs(np.asarray(a, float) - b) - rtol * np.abs(b)  # noqa: E731
        diffs = [rel(obs, obs_np).max(), rel(r, r_np).max()]
        for key in ("cost_total", "reward_penalty", "tracking_error_x"):
            diffs.append(np.nanmax(rel(info[key], info_np[key])))
        if done.any():
            diffs.append(rel(np.asarray(info["final_obs"])[done], info_np["final_obs"][done]).max())
        if stop_tol is not None:
            # float32 at a joint stop: the stop's impulse sets a rate from a position gap, so the rates
            # there carry the position's resolution over physics_dt (~3e-8 m / 1e-3 s): compared apart.
            st_np = info_np["state"]
            lo = np.array([p.link_length_min for p in ref.sim.robot_params])
            hi = np.array([p.link_length_max for p in ref.sim.robot_params])
            at_stop = (np.abs(st_np[:, 4] - lo) < 1e-6) | (np.abs(st_np[:, 4] - hi) < 1e-6) | (
                np.abs(np.abs(st_np[:, 2]) - np.pi / 2) < 1e-6)
            d_obs = rel(obs, obs_np).max(axis=1)
            stop_worst = max(stop_worst, float(d_obs[at_stop].max(initial=0.0)))
            assert stop_worst <= stop_tol, (t, stop_worst)
            diffs[0] = float(d_obs[~at_stop].max(initial=0.0))
            stops += int(at_stop.sum())
        worst = max(worst, *diffs)
        assert worst <= tol, (t, diffs)
        ended += int(done.sum())
        if sync and not done.all():
            ref.sync(np.asarray(s.state), ~done)
        pushed += int((np.asarray(info["push"]) != 0).sum())
        invalid += int(info_np["model_invalid"].sum())
    return {"worst": worst, "ended": ended, "pushed": pushed, "invalid": invalid, "stop_worst": stop_worst,
            "stops": stops}


def test_parity_float64_with_autoresets():
    with jax.enable_x64(True):
        res = _compare(8, 400, 1e-6, control_dt=0.01, error_history=6, reset_noise_scale=1.0, sync=False)
    assert res["ended"] >= 8 and res["invalid"] >= 1  # falls and slips were exercised


def test_parity_float64_with_disturbances_and_options():
    with jax.enable_x64(True):
        res = _compare(8, 300, 1e-9, disturbances=DISTURBANCES, action_scale=0.15, control_dt=0.05, error_history=6,
                       relative_observation=True, reference_preview=[2, 5, 40],
                       saturate_cost=False, action_rate_weight=0.2, x_precision_weight=0.5)
    assert res["ended"] >= 8 and res["pushed"] >= 1


def test_parity_float64_with_the_integral_the_quadratic_reward_and_the_action_filter():
    """The ablation's levers (the x error's integral in the observation, the LQR's kind of cost, the action's
    low-pass filter) are the task's definitions, so the jitted env has them too, step for step."""
    with jax.enable_x64(True):
        res = _compare(8, 300, 1e-9, disturbances=DISTURBANCES, action_scale=0.15, control_dt=0.05, error_history=6,
                       relative_observation=True, reference_preview=[2, 5], integral_error=True,
                       reward="quadratic", action_rate_weight=0.1, action_filter=0.1)
    assert res["ended"] >= 8


def test_parity_float32_within_1e5():
    res = _compare(8, 300, 1e-5, disturbances=DISTURBANCES, action_scale=0.15, control_dt=0.05, error_history=6,
                   reward="paper", stop_tol=3e-4, rtol=1e-6)
    assert res["ended"] >= 8


def test_observation_noise_uses_the_task_observation():
    """With sensor noise the observation is task.Observation of the noisy measurement; the true state's
    observation is kept beside it and the noise has the configured standard deviation."""
    env = JaxEWIPEnv(256, disturbances=[{"observation_noise": {"scale": 2.0}}], control_dt=0.05, error_history=3)
    s, obs = env.reset(jax.random.key(0))
    s2, obs2, *_ = jax.jit(env.step)(s, jnp.zeros((256, 2)))
    noise = np.asarray(obs2)[:, :10] - np.asarray(s2.obs)[:, :10]
    from ewip_bullet.envs.wrappers import NOISE_STD

    np.testing.assert_allclose(noise.std(axis=0), 2.0 * np.asarray(NOISE_STD), rtol=0.25)
    # The error history is built from the measurement: e_1 = x_ref − measured x.
    np.testing.assert_allclose(np.asarray(obs2)[:, 10], -np.asarray(obs2)[:, 0], atol=1e-6)
    assert isinstance(env.observation_builder, Observation)


def test_refuses_what_the_numpy_env_refuses():
    with pytest.raises(ValueError, match="control_dt"):
        JaxEWIPEnv(4, control_dt=0.0123)
    with pytest.raises(ValueError, match="unknown wrapper"):
        JaxEWIPEnv(4, disturbances=[{"gravity_flip": {}}])
    with pytest.raises(ValueError, match="bank_size"):
        JaxEWIPEnv(4, bank_size=0)


def test_reference_sampler_bank_pairs_robot_and_reference():
    """A bank reference is drawn for its own robot (its z is that robot's wheel radius)."""
    env = JaxEWIPEnv(4, disturbances=[{"reference_sampler": {}}, {"robot_randomization": {"wheel_radius": [0.8, 1.2]}}],
                     bank_size=16)
    for robot, ref in zip(env.bank_robots, env.bank_references[:16]):
        assert math.isclose(ref.z[0], robot.wheel_radius)
    assert all(r.name == "paper" for r in env.bank_references[16:])


def test_waypoint_reference_is_np_interp_to_the_bit():
    """The JAX env's reference is the numpy env's: np.interp's position and the segment's slope, bit for bit
    in float64, at waypoints, between them and beyond both ends."""
    from ewip_bullet.trajectory import waypoint_reference

    times, x, z = np.array([0.0, 0.3, 1.1, 2.0]), np.array([0.0, 0.25, -0.4, 0.1]), np.array([0.1, 0.1, 0.12, 0.1])
    t = np.concatenate([[-0.5, 2.0, 2.7], times, np.random.default_rng(0).uniform(0.0, 2.0, 200)])
    with jax.enable_x64(True):
        position, velocity = (np.asarray(a) for a in jax.vmap(
            lambda s: waypoint_reference(jnp, s, jnp.asarray(times), jnp.asarray(x), jnp.asarray(z)))(jnp.asarray(t)))
    np.testing.assert_array_equal(position, np.stack([np.interp(t, times, x), np.interp(t, times, z)], axis=1))
    np_position, np_velocity = waypoint_reference(np, t, times, x, z)
    np.testing.assert_array_equal(np_position, position)
    np.testing.assert_array_equal(np_velocity, velocity)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    slope = (x[k + 1] - x[k]) / (times[k + 1] - times[k])
    np.testing.assert_array_equal(velocity[:, 0], np.where((t >= 0.0) & (t < 2.0), slope, 0.0))
