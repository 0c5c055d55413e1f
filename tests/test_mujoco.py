"""The same URDF in MuJoCo: the backend's state conventions, its contact, its agreement with PyBullet and
the analytic model, and the env and evaluation options that select it."""

from __future__ import annotations

import numpy as np
import pytest

import ewip_bullet
from ewip_bullet import EWIPParams
from ewip_bullet.controllers import LQRController
from ewip_bullet.envs.ewip_env import EWIPEnv
from ewip_bullet.evaluation.config import load_eval_config
from ewip_bullet.robots.ewip.mujoco_sim import MuJoCoSim
from ewip_bullet.robots.ewip.sim import EWIPSim
from ewip_bullet.robots.ewip.agreement import TOLERANCE, default_cases, run_case


def test_a_state_set_is_the_state_read_back():
    s = np.array([0.3, 0.1, 0.2, 1.5, 0.4, 0.5, 0.0, -0.3, 5.0, 0.1])
    with MuJoCoSim() as sim:
        assert np.array_equal(sim.reset(s), s)


def test_the_wheel_rests_on_the_ground_as_in_pybullet():
    with MuJoCoSim() as mj, EWIPSim() as pb:
        for sim in (mj, pb):
            sim.reset(sim.rest_state())
            for _ in range(500):
                sim.step(0.0, EWIPParams().bob_mass * EWIPParams().gravity)
        z = mj.state()[1]
        assert abs(z - EWIPParams().wheel_radius) < 2e-5            # within 0.02 mm of the radius
        assert abs(mj.state()[6]) < 1e-3 and abs(z - pb.state()[1]) < 2e-5


@pytest.mark.parametrize("bad, message", [
    (dict(state=np.zeros(9)), "shape"),
    (dict(state=np.r_[0, 0.1, 2.0, 0, 0.375, np.zeros(5)]), "theta=2.0 is outside the joint limits"),
    (dict(state=np.r_[np.nan, np.zeros(9)]), "finite"),
])
def test_a_bad_reset_is_refused_naming_it(bad, message):
    with MuJoCoSim() as sim, pytest.raises(ValueError, match=message):
        sim.reset(bad["state"])


def test_a_non_finite_action_is_refused_and_a_large_one_clipped():
    with MuJoCoSim() as sim:
        with pytest.raises(ValueError, match="action must be finite"):
            sim.step(np.nan, 0.0)
        assert sim.clip_action(10.0, -100.0) == (sim.params.tau_max, -sim.params.f_in_max)
    with pytest.raises(ValueError, match="integrator must be one of"):
        MuJoCoSim(integrator="leapfrog")
    closed = MuJoCoSim()
    closed.close()
    with pytest.raises(RuntimeError, match="closed"):
        closed.state()


def test_a_push_moves_the_bob_as_in_pybullet():
    out = []
    for sim in (MuJoCoSim(), EWIPSim()):
        with sim:
            sim.reset(sim.rest_state())
            sim.apply_impulse_to_bob(0.04)
            for _ in range(50):
                sim.step(0.0, EWIPParams().bob_mass * EWIPParams().gravity)
            out.append(sim.state())
    assert out[0][7] > 0.05 and np.allclose(out[0][[0, 2, 7]], out[1][[0, 2, 7]], atol=2e-3)


def test_both_engines_agree_with_the_analytic_model_at_1khz():
    for case in default_cases()[::2]:
        r = run_case(case, 1e-3)
        for name, bound in TOLERANCE.items():
            assert r.max_error(name, "mujoco") <= bound, (case.name, name, r.max_error(name, "mujoco"))
            assert r.max_error(name, "pybullet") <= bound


def test_the_lqr_runs_alike_in_both_engines():
    logs = {be: ewip_bullet.run_episode(LQRController(), backend=be, duration=5.0) for be in ("pybullet", "mujoco")}
    assert np.max(np.abs(logs["pybullet"].state[:, 0] - logs["mujoco"].state[:, 0])) < 1e-3
    assert np.max(np.abs(logs["pybullet"].state[:, 2] - logs["mujoco"].state[:, 2])) < 2e-3


def test_the_mujoco_env_steps_and_renders_through_the_project_renderer():
    env = EWIPEnv(backend="mujoco", render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs, r, term, trunc, info = env.step(env.action_space.sample() * 0)
        frame = env.render()
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 0
        assert np.isfinite(obs).all() and not term
    finally:
        env.close()
    with pytest.raises(ValueError, match="PyBullet's GUI"):
        EWIPEnv(backend="mujoco", render_mode="human")
    with pytest.raises(ValueError, match="backend must be one of"):
        EWIPEnv(backend="bullet3")


def test_an_eval_config_names_its_engine(tmp_path):
    path = tmp_path / "e.yaml"
    path.write_text("controllers: [{name: LQR, kind: lqr}]\nengine: mujoco\n")
    assert load_eval_config(path).engine == "mujoco"
    path.write_text("controllers: [{name: LQR, kind: lqr}]\nengine: genesis\n")
    with pytest.raises(ValueError, match="engine must be one of"):
        load_eval_config(path)
    path.write_text("controllers: [{name: LQR, kind: lqr}]\nengine: mujoco\nterrain: {height: 0.04, edge_x: 1.0}\n")
    with pytest.raises(ValueError, match="runs in PyBullet only"):
        load_eval_config(path)


def _ep(engine, variant, success, rms, fell=0):
    return {"engine": engine, "variant": variant, "evaluation": "paper_trajectory", "success": success,
            "rms_x_error": rms, "fell": fell}


def test_the_sim_to_sim_table_pairs_the_engines_and_refuses_unpaired_episodes():
    from ewip_bullet.evaluation.sim_to_sim import engine_table

    rows = [_ep("pybullet", "LQR", 1, 0.068), _ep("pybullet", "LQR", 1, 0.070),
            _ep("mujoco", "LQR", 1, 0.069), _ep("mujoco", "LQR", 0, 0.5, fell=1)]
    (t,) = engine_table(rows)
    assert t["success_pybullet"] == 1.0 and t["success_mujoco"] == 0.5 and t["falls_mujoco"] == 1
    assert t["rms_ratio"] == pytest.approx(((0.069 + 0.5) / 2) / 0.069)
    with pytest.raises(ValueError, match="needs both engines"):
        engine_table(rows[:2])
    with pytest.raises(ValueError, match="must share their starts"):
        engine_table(rows[:3])
