"""The two-wheeled robot in MuJoCo (ewip_bullet/robots/ewip2/mujoco_sim.py): the same 20-state as EWIP2Sim, it rests,
moves and jumps as in PyBullet, and refuses what EWIP2Sim refuses, in the same words."""

import math

import numpy as np
import pytest

from ewip_bullet.robots.ewip2 import STATE_NAMES, EWIP2Params, EWIP2Sim, rest_state
from ewip_bullet.robots.ewip2.agreement import TOLERANCE
from ewip_bullet.robots.ewip2.mujoco_sim import EWIP2MuJoCoSim

P = EWIP2Params()
SIDE = P.side
I = {name: i for i, name in enumerate(STATE_NAMES)}
#: The leg force that holds a bob up: each leg carries one bob, the ground the rest.
WEIGHT = SIDE.bob_mass * SIDE.gravity


def _replay(sim_class, state0, action, steps: int) -> np.ndarray:
    with sim_class(P) as sim:
        rows = [sim.reset(state0)]
        for _ in range(steps):
            sim.step(action)
            rows.append(sim.state())
    return np.array(rows)


def _airborne_tumbling_state() -> np.ndarray:
    return np.array([0.1, -0.2, 1.0, 0.5, 0.3, -0.2, 1.0, -1.0, 0.3, 0.4,
                     0.5, -0.4, 0.2, 1.5, -2.0, 1.0, 5.0, -4.0, 0.3, -0.2])


def test_rests_upright_on_both_wheels():
    with EWIP2MuJoCoSim(P) as sim:
        start = sim.state()
        assert start == pytest.approx(rest_state(P), abs=1e-12)   # the same rest as PyBullet's
        sim.step([0.0, 0.0, WEIGHT, WEIGHT], n_substeps=1000)
        end = sim.state()
        assert sim.time == pytest.approx(1.0)
        centres = sim.wheel_centres()
    print(f"MuJoCo, 1 s at rest: max |Δstate| {np.abs(end - start).max():.1e}, "
          f"z − R {end[I['z']] - SIDE.wheel_radius:.1e} m")
    assert np.abs(end - start).max() < 1e-4
    assert centres[:, 2] == pytest.approx([SIDE.wheel_radius] * 2, abs=2e-5)   # stiff contact: no sinking
    assert centres[0, 1] == pytest.approx(P.track_width / 2) and centres[1, 1] == pytest.approx(-P.track_width / 2)


def test_state_set_is_state_read_back():
    rng = np.random.default_rng(3)
    with EWIP2MuJoCoSim(P) as sim:
        for _ in range(5):
            s = np.concatenate([rng.uniform(-1, 1, 3), [rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)],
                                rng.uniform(-10, 10, 2), rng.uniform(SIDE.link_length_min, SIDE.link_length_max, 2),
                                rng.normal(0, 2, 10)])
            assert sim.reset(s) == pytest.approx(s, abs=1e-12)
            assert sim.time == 0.0
        s = sim.rest_state()
        s[I["psi"]] = 4.0
        assert sim.reset(s)[I["psi"]] == pytest.approx(4.0 - 2 * math.pi)   # ψ read back in (−π, π]


def test_tumbling_in_the_air_as_in_pybullet():
    # No contact: the free joint's velocities (MuJoCo keeps ω in the body's frame) and the joints' conventions alone.
    bullet = _replay(EWIP2Sim, _airborne_tumbling_state(), [0.1, -0.1, 1.0, -1.0], 100)
    mujoco = _replay(EWIP2MuJoCoSim, _airborne_tumbling_state(), [0.1, -0.1, 1.0, -1.0], 100)
    difference = np.abs(bullet - mujoco).max(axis=0)
    print(f"airborne, 0.1 s: max |Δ| positions {difference[:10].max():.1e}, rates {difference[10:].max():.1e}")
    assert np.abs(mujoco[-1] - mujoco[0]).max() > 0.5   # it moved
    assert difference[:10].max() < 1e-3 and difference[10:].max() < 1e-2


@pytest.mark.parametrize("motion", ["turning", "falling forward"])
def test_moves_as_in_pybullet_within_the_agreement_bounds(motion):
    # The agreement's turning class (opposite torques from rest), and a constant forward torque tipping the body.
    action = [-0.05, 0.05, WEIGHT, WEIGHT] if motion == "turning" else [0.02, 0.02, WEIGHT, WEIGHT]
    bullet, mujoco = (_replay(sim, rest_state(P), action, 500) for sim in (EWIP2Sim, EWIP2MuJoCoSim))
    errors = {name: float(np.abs(bullet[:, I[name]] - mujoco[:, I[name]]).max()) for name in TOLERANCE}
    print(f"{motion}, 0.5 s, MuJoCo vs PyBullet: " + ", ".join(f"{n} {e:.1e}" for n, e in errors.items()))
    assert all(errors[name] <= bound for name, bound in TOLERANCE.items()), errors
    moved = mujoco[-1] - mujoco[0]
    assert (moved[I["psi"]] > 0.5) if motion == "turning" else (moved[I["theta"]] < -0.3)


def test_jumps_as_high_as_in_pybullet():
    # Full extension from the shortest legs at the full leg force, wheels idle (test_ewip2's jump: 6.72 cm in PyBullet).
    lifts = []
    for sim_class in (EWIP2Sim, EWIP2MuJoCoSim):
        with sim_class(P) as sim:
            sim.reset(sim.rest_state(SIDE.link_length_min, SIDE.link_length_min))
            lift = np.zeros(2)
            for _ in range(400):
                sim.step([0.0, 0.0, SIDE.f_in_max, SIDE.f_in_max])
                lift = np.maximum(lift, sim.wheel_centres()[:, 2] - SIDE.wheel_radius)
            lifts.append(lift)
    print(f"jump with both legs: PyBullet {lifts[0] * 100} cm, MuJoCo {lifts[1] * 100} cm")
    assert lifts[1] == pytest.approx(lifts[0], abs=1e-4) and lifts[1].min() > 0.06


def test_inputs_are_clipped_to_the_actuators_limits():
    limits = np.array([SIDE.tau_max, -SIDE.tau_max, SIDE.f_in_max, -SIDE.f_in_max])
    runs = []
    for action in (limits * 10, limits):
        with EWIP2MuJoCoSim(P) as sim:
            assert sim.clip_action(action) == pytest.approx(limits)
            sim.step(action, n_substeps=20)
            runs.append(sim.state())
    assert np.array_equal(runs[0], runs[1])


BAD_INPUTS = {
    "state shape": lambda sim: sim.reset(np.zeros(10)),
    "non-finite state": lambda sim: sim.reset(np.where(np.arange(20) == I["theta"], np.nan, sim.rest_state())),
    "lying flat": lambda sim: sim.reset(np.where(np.arange(20) == I["theta"], math.pi / 2, sim.rest_state())),
    "leg beyond its travel": lambda sim: sim.reset(np.where(np.arange(20) == I["l_r"], 0.6, sim.rest_state())),
    "action shape": lambda sim: sim.step([0.0, 0.0, 1.0]),
    "non-finite action": lambda sim: sim.step([0.0, math.inf, 1.0, math.nan]),
    "no substeps": lambda sim: sim.step([0.0] * 4, n_substeps=0),
    "substeps a bool": lambda sim: sim.step([0.0] * 4, n_substeps=True),
}


@pytest.mark.parametrize("what", list(BAD_INPUTS))
def test_refuses_bad_input_in_pybullets_words(what):
    messages = []
    for sim_class in (EWIP2Sim, EWIP2MuJoCoSim):
        with sim_class(P) as sim, pytest.raises(ValueError) as error:
            BAD_INPUTS[what](sim)
        messages.append(str(error.value))
    assert messages[0] == messages[1]


def test_refuses_bad_construction_and_a_closed_sim():
    with pytest.raises(TypeError, match="EWIP2Params"):
        EWIP2MuJoCoSim(SIDE)
    with pytest.raises(ValueError, match="physics_dt"):
        EWIP2MuJoCoSim(P, physics_dt=0.0)
    sim = EWIP2MuJoCoSim(P)
    sim.close()
    sim.close()   # idempotent
    for use in (sim.state, lambda: sim.step([0.0] * 4), lambda: sim.reset(sim.rest_state())):
        with pytest.raises(RuntimeError, match="closed"):
            use()


def test_mirror_is_pybullet_at_the_same_state_for_rendering():
    with EWIP2MuJoCoSim(P) as sim:
        sim.step([-0.05, 0.05, WEIGHT, WEIGHT], n_substeps=100)
        mirror = sim.mirror()
        assert isinstance(mirror, EWIP2Sim)
        assert mirror.state() == pytest.approx(sim.state(), abs=1e-9)
