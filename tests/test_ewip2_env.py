"""The two-wheeled robot's velocity env (EWIP2-Velocity-v0) on the project's TaskCore."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ewip_bullet  # noqa: F401  (registers the ids)
from ewip_bullet.envs.ewip2_env import EWIP2VelocityEnv
from ewip_bullet.robots.ewip2 import closed_loop, task
from ewip_bullet.robots.ewip2.commands import CommandFamily, CommandSchedule, command_suite
from ewip_bullet.robots.ewip2.control import LQRVelocityController
from ewip_bullet.robots.ewip2.sim import STATE_NAMES

I = {n: i for i, n in enumerate(STATE_NAMES)}


def drive(env, seed=0, options=None, steps=None):
    """The env under the LQR velocity controller on the episode's own commands: (infos, rewards, end)."""
    obs, info = env.reset(seed=seed, options=options)
    ctl = LQRVelocityController(lambda t, s: env.unwrapped.commands(t), control_dt=env.unwrapped.control_dt)
    ctl.reset()
    scale = np.array(env.unwrapped.action_scale)
    infos, rewards = [info], []
    for _ in range(steps or 10**6):
        obs, r, term, trunc, info = env.step(ctl.act(info["state"], info["time"]) / scale)
        infos.append(info)
        rewards.append(r)
        if term or trunc:
            return infos, rewards, (term, trunc)
    return infos, rewards, (False, False)


def test_registered_ids_spaces_and_gymnasium_checker():
    for env_id, dim in (("EWIP2-Velocity-v0", 14), ("EWIP2-Velocity-EH-v0", 32)):
        env = gym.make(env_id)
        assert env.observation_space.shape == (dim,) and env.action_space.shape == (4,)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()


def test_lqr_follows_the_drawn_commands_and_the_info_holds_every_term():
    env = EWIP2VelocityEnv(error_history=6)
    infos, rewards, (term, trunc) = drive(env, seed=3)
    assert trunc and not term and len(rewards) == 800   # the family's 8 s at 100 Hz, no fall
    last = infos[-1]
    assert last["reward_penalty"] == 0.0
    assert rewards[-1] == pytest.approx(last["reward_alive"] - last["cost_saturated"] + last["reward_penalty"])
    assert last["cost_total"] == pytest.approx(sum(last[f"cost_{t}"] for t in task.COST_TERMS))
    # The command errors are the command less what the state shows.
    err = np.array(last["reference"]) - task.tracked(last["state"])
    assert (last["command_error_v"], last["command_error_omega"], last["command_error_h"]) == pytest.approx(err)
    # Joystick steps of up to 1.2 m/s meet the LQR's non-minimum-phase speed response: the errors are its
    # transients (seed 3: RMS 0.21 m/s, 0.04 rad/s), and the return is most of the 240 the alive bonus allows.
    e = np.array([[i["command_error_v"], i["command_error_omega"], i["command_error_h"]] for i in infos])
    assert np.all(np.sqrt(np.mean(e ** 2, axis=0)) < (0.3, 0.15, 0.01))
    assert sum(rewards) > 180
    # The commands changed mid-episode (a joystick, not one hold).
    refs = np.array([i["reference"] for i in infos])
    assert np.ptp(refs[:, 0]) > 0.1 and np.ptp(refs[:, 1]) > 0.2
    env.close()


def test_the_env_runs_the_physics_of_the_closed_loop_runner():
    """The same controller on the same schedule: the env's states are closed_loop.run's (the core steps the same
    simulation, not a copy)."""
    schedule = command_suite()["s_curve"]
    env = EWIP2VelocityEnv(commands=schedule)
    start = env.sim.rest_state()
    infos, _, _ = drive(env, options={"state": start}, steps=300)
    run = closed_loop.run(LQRVelocityController(schedule), 3.0, state0=start)
    states = np.array([i["state"] for i in infos[:300]])
    assert np.max(np.abs(states - run.states[:300])) < 1e-6
    env.close()


def test_episodes_repeat_with_the_seed_and_differ_between_seeds():
    env = EWIP2VelocityEnv()
    env.reset(seed=5)
    a = env.commands.knots.copy()
    env.reset(seed=5)
    assert np.array_equal(a, env.commands.knots)
    env.reset(seed=6)
    assert not np.array_equal(a, env.commands.knots)
    env.close()


def test_the_observation_is_sensors_command_and_aged_errors():
    env = EWIP2VelocityEnv(error_history=2, commands="steps")
    obs0, info = env.reset(seed=0)
    s = info["state"]
    assert obs0[:11] == pytest.approx(s[[I[n] for n in task.SENSOR_NAMES]], abs=1e-6)
    assert obs0[11:14] == pytest.approx(info["reference"])
    assert obs0[14:17] == pytest.approx(obs0[17:20])   # the reset fills the history
    obs1, *_ = env.step(np.zeros(4))
    assert obs1[17:20] == pytest.approx(obs0[14:17])   # aged by one step, most recent first
    env.close()


def test_a_fall_terminates_with_the_penalty():
    env = EWIP2VelocityEnv(commands="hold")
    state = env.sim.rest_state()
    state[I["theta"]] = 0.7
    env.reset(seed=0, options={"state": state})
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.zeros(4))
        if term:
            break
    assert term and not trunc and abs(info["state"][I["theta"]]) > task.FALL_ANGLE
    assert info["reward_penalty"] == -50.0 and r < -49
    env.close()


def test_a_push_moves_the_robot_at_its_step():
    quiet, pushed = EWIP2VelocityEnv(commands="hold"), EWIP2VelocityEnv(commands="hold",
                                                                        push={"impulse": [0.5, 0.5], "time": [1.0, 1.0]})
    runs = [drive(env, seed=0, steps=150)[0] for env in (quiet, pushed)]
    pushes = [i.get("push", 0.0) for i in runs[1]]
    assert sum(p != 0.0 for p in pushes) == 1 and abs(max(pushes, key=abs)) == 0.5
    v = [np.array([task.tracked(i["state"])[0] for i in infos]) for infos in runs]
    assert np.max(np.abs(v[1] - v[0])) > 0.05 and np.max(np.abs(v[0])) < 0.02
    for env in (quiet, pushed):
        env.close()


def test_a_given_schedule_per_episode():
    env = EWIP2VelocityEnv()
    schedule = CommandSchedule([(0, 0, 0, 0.38), (2, 0.3, 0, 0.38)], "mine")
    env.reset(seed=0, options={"commands": schedule})
    assert env.commands is schedule and env.core.max_steps == 200
    env.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"commands": "zigzag"}, "not a command family"),
    ({"commands": {"v_max": 5.0}}, "exceed what the controllers accept"),
    ({"commands": {"speed": 1.0}}, "speed"),
    ({"reward": {"v_weight": 1.0}}, "v_weight"),
    ({"reward": {"alive_bonus": -1.0}}, "alive_bonus"),
    ({"control_dt": 0.0105}, "integer multiple"),
    ({"backend": "bullet"}, "backend"),
    ({"push": {"impulse": [1, 2]}, "backend": "mujoco"}, "PyBullet"),
    ({"push": {"impulse": [2, 1]}}, "push impulse"),
    ({"error_history": -1}, "error_history"),
    ({"gravity": 9.81}, "unknown argument"),
    ({"randomize": {"bob_mass": [1.2, 0.8]}}, "bob_mass"),
    ({"randomize": {"track_width": [0.9, 1.1]}}, "unknown EWIPParams field"),
    ({"randomize": {"tau_max": [0.9, 1.1]}}, "action's scale"),
    ({"randomize": {"bob_radius": [1.0, 5.0]}}, "track_width must exceed"),
    ({"randomize": [0.8, 1.2]}, "randomize must be a mapping"),
    ({"sensor_noise": {"scale": -1}}, "scale"),
    ({"sensor_noise": {"sigma": 1}}, "sigma"),
])
def test_bad_arguments_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EWIP2VelocityEnv(**kwargs)


def test_bad_resets_and_actions_are_refused_by_name():
    env = EWIP2VelocityEnv(commands="hold")
    bad = env.sim.rest_state()
    bad[I["l_l"]] = 0.9
    with pytest.raises(ValueError, match="l_l"):
        env.reset(options={"state": bad})
    fast = env.sim.rest_state()
    fast[I["x_dot"]] = 80.0
    with pytest.raises(ValueError, match="speeds"):
        env.reset(options={"state": fast})
    with pytest.raises(ValueError, match="commands"):
        env.reset(options={"commands": [(0, 0, 0, 0.38)]})
    with pytest.raises(ValueError, match="v=3.0"):
        env.reset(options={"commands": CommandSchedule([(0, 3.0, 0, 0.38)])})
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(options={"seed": 1})
    env.reset(seed=0)
    for action, match in ((np.zeros(3), "shape"), (np.array([0, math.nan, 0, 0]), "finite"), ("up", "4 numbers")):
        with pytest.raises(ValueError, match=match):
            env.step(action)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(4))


def test_the_command_family_draws_valid_changing_schedules():
    family = CommandFamily()
    rng = np.random.default_rng(0)
    kinds_seen = set()
    for _ in range(50):
        s = family.sample(rng)
        assert s.duration == pytest.approx(family.duration)
        assert np.all(np.abs(s.knots[:, 1]) <= family.v_max) and np.all(np.abs(s.knots[:, 2]) <= family.omega_max)
        kinds_seen.add(bool(np.any((s.knots[:, 1] == 0) & (s.knots[:, 2] != 0))))   # a turn in place
    assert kinds_seen == {True, False}
    with pytest.raises(ValueError, match="kinds"):
        CommandFamily(kinds=("hold", "moonwalk"))


def test_a_terrain_per_episode_drawn_from_the_seed():
    from ewip_bullet.robots.ewip2 import terrain

    slope = terrain.Slope(math.radians(6.0))
    env = EWIP2VelocityEnv(commands="hold", terrain=slope)
    _, info = env.reset(seed=0)
    radius = env.params.side.wheel_radius
    assert info["state"][I["z"]] == pytest.approx(radius / math.cos(slope.angle))   # resting on the incline
    env.close()
    env = EWIP2VelocityEnv(commands="hold", terrain={"families": ["slope", "step", "rough"], "difficulty": 0.5})
    drawn = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        drawn.append(env.terrain)
    assert drawn[0] == drawn[2] and drawn[0] != drawn[1]
    # The LQR keeps its feet on a drawn ground (a 6° slope is past what it holds without slope compensation:
    # docs/terrain.md; the family at difficulty 0.5 draws up to 5°, bumps to 1 cm and steps to 3.5 cm).
    infos, rewards, (term, trunc) = drive(env, seed=2, steps=300)
    assert not term
    env.close()
    for kwargs, match in (({"terrain": {"families": ["ice"]}}, "families"),
                          ({"terrain": {"difficulty": 2.0}}, "difficulty"),
                          ({"terrain": slope, "backend": "mujoco"}, "PyBullet"),
                          ({"terrain": "slope"}, "terrain spec")):
        with pytest.raises(ValueError, match=match):
            EWIP2VelocityEnv(**kwargs)


def test_a_terrain_curriculum_moves_the_difficulty_by_each_episodes_outcome():
    """Harder after an episode run to its end within the speed error, easier after a fall, unchanged after one cut
    short by a reset; the difficulty each ground was drawn at is in the reset's info."""
    env = EWIP2VelocityEnv(commands="hold", terrain={"families": ["rough"], "difficulty": 0.3,
                                                     "curriculum": {"step": 0.2}})
    _, info = env.reset(seed=0)
    assert info["terrain_difficulty"] == pytest.approx(0.3)
    infos, _, (term, trunc) = drive(env, seed=None)   # the LQR holds still to the end: a success
    assert trunc and not term
    _, info = env.reset(seed=1)
    assert info["terrain_difficulty"] == pytest.approx(0.5)
    for _ in range(5):   # cut short: no outcome
        env.step(np.zeros(4))
    _, info = env.reset(seed=2)
    assert info["terrain_difficulty"] == pytest.approx(0.5)
    term = False
    while not term:   # full wheel torque one way: a fall
        _, _, term, trunc, _ = env.step(np.array([1.0, 1.0, 0.0, 0.0]))
        assert not trunc
    _, info = env.reset(seed=3)
    assert info["terrain_difficulty"] == pytest.approx(0.3)
    env.close()
    for curriculum, match in (({"step": 0.0}, "step"), ({"rate": 1}, "rate"), ("yes", "curriculum")):
        with pytest.raises(ValueError, match=match):
            EWIP2VelocityEnv(terrain={"families": ["slope"], "curriculum": curriculum})


def test_randomize_draws_a_robot_per_episode_into_the_simulation():
    """``randomize`` draws each side's fields per episode from the seed, relative to the nominal robot, and the
    PyBullet world is rebuilt with them: the body's mass in the engine is the drawn bobs'."""
    import pybullet

    env = EWIP2VelocityEnv(commands="hold", randomize={"bob_mass": [0.8, 1.2], "ground_friction": [0.7, 1.3]})
    nominal = env.params.side
    drawn = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        side = env.robot.side
        assert 0.8 <= side.bob_mass / nominal.bob_mass <= 1.2 and 0.7 <= side.ground_friction / nominal.ground_friction <= 1.3
        sim = env.sim
        mass = pybullet.getDynamicsInfo(sim.robot_id, -1, physicsClientId=sim.client_id)[0]
        friction = pybullet.getDynamicsInfo(sim.ground_id, -1, physicsClientId=sim.client_id)[1]
        assert mass == pytest.approx(2 * side.bob_mass) and friction == pytest.approx(side.ground_friction)
        drawn.append(side)
    assert drawn[0] == drawn[2] and drawn[0] != drawn[1]
    assert env.params.side == nominal   # the nominal robot is kept
    infos, _, (term, _) = drive(env, seed=3, steps=200)   # the LQR (nominal model) balances the drawn robot
    assert not term
    env.close()


def test_sensor_noise_is_the_planar_robots_per_side_and_feeds_the_observation():
    from ewip_bullet.envs.disturbances import NOISE_STD

    std = task.sensor_noise_std(NOISE_STD)
    assert std[I["theta"]] == std[I["roll"]] == NOISE_STD[2] and std[I["l_r_dot"]] == NOISE_STD[9]
    assert std[I["phi_l_dot"]] == NOISE_STD[8] and std[I["y"]] == NOISE_STD[0]
    env = EWIP2VelocityEnv(commands="hold", sensor_noise={"scale": 2.0})
    clean = EWIP2VelocityEnv(commands="hold")
    obs, info = env.reset(seed=0)
    obs0, info0 = clean.reset(seed=0)
    errors, deviations = [], []
    for _ in range(200):
        obs, _, _, _, info = env.step(np.zeros(4))
        errors.append(info["observed_state"] - info["state"])
        # The observation is built from the measurement: its first entry, the IMU pitch, is the measured θ.
        deviations.append(obs[0] - info["observed_state"][I["theta"]])
    np.testing.assert_allclose(np.std(errors, axis=0), 2.0 * std, rtol=0.25)
    assert np.abs(deviations).max() < 1e-6
    env.close()
    clean.close()


def test_the_mujoco_backend_runs_the_same_task_and_frames_render():
    """The same URDF in MuJoCo behind the same core: the LQR's episode matches PyBullet's (issue 32, item 4)."""
    results = {}
    for backend in ("pybullet", "mujoco"):
        env = EWIP2VelocityEnv(commands="combined", backend=backend, render_mode="rgb_array")
        infos, rewards, (term, trunc) = drive(env, seed=0, steps=400)
        e_v = np.array([i["command_error_v"] for i in infos])
        results[backend] = (sum(rewards), float(np.sqrt(np.mean(e_v ** 2))), term)
        frame = env.render()
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 10
        env.close()
    (r_pb, v_pb, fell_pb), (r_mj, v_mj, fell_mj) = results["pybullet"], results["mujoco"]
    assert not fell_pb and not fell_mj
    assert r_mj == pytest.approx(r_pb, rel=0.01) and v_mj == pytest.approx(v_pb, rel=0.05)
