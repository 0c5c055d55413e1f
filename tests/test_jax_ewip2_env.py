"""The two-wheeled robot's analytic step and its JAX velocity env: the step against the model's DOP853
integration, the env against PyBullet under the LQR (on level ground and on a slope), its observation and
reward against the numpy definitions, its autoreset, its slips, its inclines and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

from ewip_bullet.robots.ewip2 import analytic, model
from ewip_bullet.robots.ewip2.params import EWIP2Params
from ewip_bullet.robots.ewip2.task import VelocityObservation, VelocityReward, fell

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

from ewip_bullet.envs.jax_ewip2_env import JaxEWIP2Env  # noqa: E402

P = EWIP2Params()
WEIGHT = P.side.bob_mass * P.side.gravity
POSE = [0, 1, 3, 4, 5, 8, 9]   # x, y, yaw, pitch, roll, legs: the 20-state's positions


def _run(action, duration: float, dt: float, start=None):
    fns, c = analytic.functions("numpy"), analytic.constants(P)
    q, u = model.to_coordinates(model.rolling_state(P, theta=0.01) if start is None else start, P)
    y, invalid = analytic.integrate(np, fns, c, np.concatenate([q, u]), np.asarray(action, float), dt,
                                    int(round(duration / dt)))
    return analytic.state_of(np, y, c), y, invalid


@pytest.mark.parametrize("action", [[0.05, 0.05, WEIGHT, WEIGHT],                 # forward: no scrub
                                    [0.03, 0.01, WEIGHT + 0.4, WEIGHT - 0.2]])   # legs parting: the wheels scrub
def test_the_step_converges_to_the_models_integration(action):
    """Semi-implicit Euler with the implicit scrub: the pose within 2e-3 (m, rad) of DOP853 at 1 ms over 0.3 s
    (θ moves 0.1–0.3 rad), every entry eight times closer at 0.1 ms; the rolling constraints hold to rounding."""
    _, ref = model.simulate(model.rolling_state(P, theta=0.01), action, 0.3, P, t_eval=np.array([0.3]))
    coarse, y, invalid = _run(action, 0.3, 1e-3)
    fine, _, _ = _run(action, 0.3, 1e-4)
    err_coarse, err_fine = np.abs(coarse - ref[0]), np.abs(fine - ref[0])
    assert err_coarse[POSE].max() < 2e-3 and err_fine.max() < err_coarse.max() / 8 and not invalid
    residual = np.asarray(model.equations()["constraints"](y[:8], y[8:], analytic.constants(P)["values"]), float)
    assert np.abs(residual).max() < 1e-12


def test_the_steps_coordinate_rates_are_the_derivations_kinematics():
    """The step moves the coordinates by :func:`model.coordinate_rates`, written out beside the derivation: they
    are the derivation's own ``dq/dt`` (its kinematic rows) at any state."""
    rng = np.random.default_rng(4)
    rates = model.backend("numpy", P)
    for _ in range(5):
        q = np.concatenate([rng.normal(size=6), rng.uniform(0.3, 0.45, size=2)])
        u = rng.normal(size=8)
        np.testing.assert_allclose(model.coordinate_rates(np, q, u), rates(np.concatenate([q, u]), np.zeros(4))[:8],
                                   rtol=1e-12, atol=1e-12)


def test_a_leg_stops_on_its_limit_and_a_slip_is_flagged():
    state, y, invalid = _run([0.0, 0.0, P.side.f_in_max, 0.6 * P.side.f_in_max], 0.4, 1e-3)
    assert state[8] == P.side.link_length_max and abs(y[11]) < 1e-12 and state[9] < P.side.link_length_max
    assert not invalid
    _, _, slipped = _run([P.side.tau_max, P.side.tau_max, WEIGHT, WEIGHT], 0.01, 1e-3)
    assert slipped   # 0.5 N·m from rest needs ~3 N of traction a wheel; μ·N is 2.5 N (PyBullet's wheel slides)


def test_the_env_follows_pybullet_under_the_lqr_runs_the_numpy_definitions_and_restarts():
    """The LQR on the suite's S-curve (speed, turn and roll together): the JAX env (float64) and the PyBullet env
    agree within 1e-3 in pose (1e-2 in rates) over 3 s; each step's observation, reward and terms are the numpy
    definitions' of the JAX env's own state. Then, unbalanced, the robot falls: the episode ends with the fall
    penalty (a slip of the falling wheels too) and the next starts in the same step (one compiled step for both parts)."""
    from ewip_bullet.envs.ewip2_env import EWIP2VelocityEnv
    from ewip_bullet.robots.ewip2.commands import command_suite
    from ewip_bullet.robots.ewip2.control import LQRVelocityController

    schedule = command_suite(P)["s_curve"]
    with jax.enable_x64(True):
        env = JaxEWIP2Env(1, commands=schedule, error_history=2)
        s, obs = env.reset(jax.random.key(0))
        step = jax.jit(env.step)
        bullet = EWIP2VelocityEnv(commands=schedule, error_history=2)
        state = np.asarray(s.state[0])
        _, info = bullet.reset(seed=0, options={"state": state})   # the JAX env's start draw
        mine, theirs = LQRVelocityController(schedule, P), LQRVelocityController(schedule, P)
        builder, reward_fn = VelocityObservation(2), VelocityReward()
        scale = np.asarray(env.action_scale)
        np.testing.assert_allclose(np.asarray(obs[0]), builder.reset(state, np.asarray(schedule(0.0))), atol=1e-9)
        worst = np.zeros(20)
        for k in range(300):
            a = mine.act(state, k * 0.01) / scale
            s, obs, r, terminated, truncated, jinfo = step(s, jnp.asarray(a)[None])
            _, _, _, _, info = bullet.step(theirs.act(info["state"], info["time"]) / scale)
            state = np.asarray(s.state[0])
            command = np.asarray(schedule((k + 1) * 0.01))
            np.testing.assert_allclose(np.asarray(obs[0]), builder.step(state, command), atol=1e-9)
            want, terms = reward_fn(state, np.clip(a, -1, 1), command, fell(state))
            assert float(r[0]) == pytest.approx(want, abs=1e-9)
            assert float(jinfo["cost_roll"][0]) == pytest.approx(terms["cost_roll"], abs=1e-9)
            assert not (bool(terminated[0]) or bool(truncated[0]))
            worst = np.maximum(worst, np.abs(state - info["state"]))
        bullet.close()
        assert worst[POSE].max() < 1e-3 and worst.max() < 1e-2   # measured: 7e-4 (roll), 3e-3 (a wheel's rate)

        hold = jnp.asarray([[0.0, 0.0, WEIGHT / P.side.f_in_max, WEIGHT / P.side.f_in_max]])
        for k in range(300, 600):
            s, obs, r, terminated, truncated, jinfo = step(s, hold)
            last = builder.step(np.asarray(jinfo["state"][0]), np.asarray(schedule((k + 1) * 0.01)))
            if bool(terminated[0]):
                break
        assert bool(terminated[0]) and int(s.k[0]) == 0
        # A fall, or first a slip of the falling robot's wheels (measured: at θ = -0.56 rad): the fall penalty.
        assert fell(np.asarray(jinfo["state"][0])) or bool(jinfo["model_invalid"][0])
        assert float(jinfo["reward_penalty"][0]) == -VelocityReward().fall_penalty
        np.testing.assert_allclose(np.asarray(jinfo["final_obs"][0]), last, rtol=1e-6, atol=1e-6)  # the fall's step
        np.testing.assert_allclose(np.asarray(obs[0]), builder.reset(np.asarray(s.state[0]),
                                                                     np.asarray(schedule(0.0))), atol=1e-9)


def test_the_env_draws_its_banks_as_the_numpy_env_reads_them():
    env = JaxEWIP2Env(2, error_history=6, randomize={"bob_mass": [0.8, 1.2]}, sensor_noise=True, bank_size=8)
    masses = [r.side.bob_mass for r in env.bank_robots]
    assert len(set(masses)) == 8 and all(0.8 * P.side.bob_mass <= m <= 1.2 * P.side.bob_mass for m in masses)
    assert len({c.duration for c in env.bank_commands}) >= 1 and env.observation_dim == 32
    assert env.noise_std is not None and env.noise_std.shape == (20,)
    inclines = JaxEWIP2Env(2, terrain={"families": ["slope", "side_slope"], "difficulty": 0.5})
    assert inclines.terrain == {"families": ("slope", "side_slope"), "difficulty": 0.5}   # drawn per episode:
    # tests/test_ewip2_training.py trains on them


def test_the_incline_frame_turns_a_state_as_pybullets_base_does():
    from ewip_bullet.robots.ewip2.sim import base_from_state, state_from_base

    q = np.array([0.1, 0.2, 0.3, 0.1, -0.2, 0.3, 0.36, 0.4])
    fns, c = analytic.functions("numpy"), analytic.constants(P)
    y = analytic.rolling_coordinates(np, fns, c["values"], q, np.array([0.2, 0.3, 0.1, 0.05, -0.02]))
    plane = analytic.state_of(np, y, c)
    np.testing.assert_array_equal(analytic.world_state(np, plane, np.eye(3)), plane)
    for incline in ((0.17, 0.0), (0.0, -0.17)):
        turn = analytic.incline_rotation(np, *incline)
        position, rot, v_base, omega, joints = base_from_state(plane)
        want = state_from_base(turn @ position, turn @ rot, turn @ v_base, turn @ omega, joints)
        np.testing.assert_allclose(analytic.world_state(np, plane, turn), want, atol=1e-12)


def test_on_a_slope_the_env_follows_pybullet_on_that_slope():
    """The LQR with the IMU's slope estimate, up a 10° slope along the suite's ramps: the JAX env (the model in the
    incline's frame, float64) and the PyBullet env on that slope, from the same start, within 1e-4 in pose and
    in return over 3 s (measured over 8 s: 1.8e-5, returns 184.37 in both)."""
    import math

    from ewip_bullet.envs.ewip2_env import EWIP2VelocityEnv
    from ewip_bullet.robots.ewip2 import terrain
    from ewip_bullet.robots.ewip2.commands import command_suite
    from ewip_bullet.robots.ewip2.control import LQRVelocityController
    from ewip_bullet.robots.ewip2.terrain_limits import IMUSlopeCompensation

    schedule, slope = command_suite(P)["ramps"], terrain.Slope(math.radians(10.0))
    with jax.enable_x64(True):
        env = JaxEWIP2Env(1, commands=schedule, reset_noise_scale=0.0, terrain=slope)
        s, _ = env.reset(jax.random.key(0))
        step = jax.jit(env.step)
        bullet = EWIP2VelocityEnv(commands=schedule, reset_noise_scale=0.0, terrain=slope)
        state = np.asarray(s.state[0])
        assert state[4] == pytest.approx(0.0, abs=1e-12)   # the legs upright in the world, as terrain.start_state
        _, info = bullet.reset(seed=0, options={"state": state})
        mine, theirs = (IMUSlopeCompensation(LQRVelocityController(schedule, P)) for _ in range(2))
        scale, returns, worst = np.asarray(env.action_scale), [0.0, 0.0], 0.0
        for k in range(300):
            s, _, r, terminated, truncated, _ = step(s, jnp.asarray(mine.act(state, k * 0.01) / scale)[None])
            _, r_bullet, _, _, info = bullet.step(theirs.act(info["state"], info["time"]) / scale)
            state = np.asarray(s.state[0])
            returns = [returns[0] + float(r[0]), returns[1] + r_bullet]
            worst = max(worst, float(np.abs(state - info["state"])[POSE].max()))
            assert not (bool(terminated[0]) or bool(truncated[0]))
        bullet.close()
    assert worst < 1e-4 and returns[0] == pytest.approx(returns[1], abs=1e-3)


@pytest.mark.parametrize("kwargs, message", [({"push": {"impulse": [0.01, 0.02]}}, "push"),
                                             ({"terrain": {"families": ["slope", "rough"]}}, "planes only"),
                                             ({"terrain": {"families": ["slope"], "curriculum": True}}, "curriculum"),
                                             ({"error_history": -1}, "error_history")])
def test_the_env_refuses_what_it_cannot_simulate(kwargs, message):
    with pytest.raises(ValueError, match=message):
        JaxEWIP2Env(2, **kwargs)
