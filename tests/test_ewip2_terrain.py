"""The two-wheeled robot's terrain (robots/ewip2/terrain.py): the ground is where each spec says, the robot
rests on it as start_state says, draws stay in their ranges and bad specs are refused, naming what is wrong."""

import math

import numpy as np
import pybullet
import pytest

from ewip_bullet.robots.ewip2 import terrain as T
from ewip_bullet.robots.ewip2.commands import CommandSchedule
from ewip_bullet.robots.ewip2.control import LQRVelocityController
from ewip_bullet.robots.ewip2.params import EWIP2Params
from ewip_bullet.robots.ewip2.sim import STATE_NAMES, EWIP2Sim
from ewip_bullet.robots.ewip2.terrain_limits import SlopeCompensation, StepJump, drive, static_bounds

I = {name: i for i, name in enumerate(STATE_NAMES)}
R = EWIP2Params().side.wheel_radius
POINTS = [(0.5, 0.3), (1.2, -0.4), (0.79, 0.1), (0.81, -0.1), (2.0, 0.5), (3.3, -1.2)]
TERRAINS = [T.Flat(), T.Slope(math.radians(10)), T.Slope(math.radians(-7)), T.SideSlope(math.radians(10)),
            T.Rough(0.02, 0.3, 3), T.Step(0.04, 0.8)]


def ray_heights(sim, points):
    hits = pybullet.rayTestBatch([(x, y, 2.0) for x, y in points], [(x, y, -2.0) for x, y in points],
                                 physicsClientId=sim.client_id)
    assert all(h[0] in sim.terrain_ids for h in hits)
    return np.array([h[3][2] for h in hits])


@pytest.mark.parametrize("terrain", TERRAINS, ids=lambda t: type(t).__name__)
def test_the_ground_is_where_the_spec_says(terrain):
    with EWIP2Sim() as sim:
        T.put_on(sim, terrain)
        sim.reset(T.start_state(terrain))
        expected = [T.ground_height(terrain, x, y) for x, y in POINTS]
        assert ray_heights(sim, POINTS) == pytest.approx(expected, abs=1e-5)


def test_rough_ground_has_bumps_of_its_amplitude_and_is_flat_at_the_start():
    terrain = T.Rough(0.02, 0.3, 5)
    x, y, z = terrain.heights()
    assert np.max(np.abs(z)) == pytest.approx(0.02, rel=1e-6)
    near = np.hypot(x[None, :], y[:, None]) <= T.ROUGH_FLAT_RADIUS
    assert np.all(z[near] == 0.0)
    assert not np.array_equal(z, T.Rough(0.02, 0.3, 6).heights()[2])  # the seed draws the bumps


@pytest.mark.parametrize("terrain", [T.Slope(math.radians(10)), T.SideSlope(math.radians(-10))],
                         ids=["slope", "side_slope"])
def test_the_robot_starts_resting_on_an_incline(terrain):
    """Both wheels touch the incline at start_state; the body is upright (a slope) or rolled with it (a side slope)."""
    s0 = T.start_state(terrain)
    assert s0[I["z"]] == pytest.approx(R / math.cos(terrain.angle))
    assert s0[I["theta"]] == 0.0
    assert s0[I["roll"]] == (terrain.angle if isinstance(terrain, T.SideSlope) else 0.0)
    with EWIP2Sim() as sim:
        T.put_on(sim, terrain)
        sim.reset(s0)
        sim.step([0, 0, 0, 0])
        contacts = pybullet.getContactPoints(sim.robot_id, sim.ground_id, physicsClientId=sim.client_id)
        assert {c[3] for c in contacts} == {sim.link_ids["left_wheel"], sim.link_ids["right_wheel"]}
        assert max(abs(c[8]) for c in contacts) < 1e-3  # resting: no deep penetration nor a gap


def test_the_slope_compensated_lqr_holds_still_on_ten_degrees():
    angle = math.radians(10)
    controller = SlopeCompensation(LQRVelocityController(CommandSchedule([(0, 0, 0, 0.375)])), angle)
    states, fell = drive(T.Slope(angle), controller, 2.0)
    assert not fell
    assert abs(np.mean(states[-50:, I["x_dot"]])) < 0.02
    # Leaning uphill so the centre of mass is over the wheels' contact.
    assert np.mean(states[-50:, I["theta"]]) > 0.05


def test_a_jump_lifts_the_robot_onto_a_step_it_cannot_drive_onto():
    step = T.Step(0.04, 0.8)
    knots = [(0, 0, 0, 0.375), (1.0, 0.6, 0, 0.375)]
    stop = lambda s: s[I["x"]] >= 1.0  # noqa: E731
    driven, _ = drive(step, LQRVelocityController(CommandSchedule(knots)), 4.0, stop=stop)
    jumped, fell = drive(step, LQRVelocityController(CommandSchedule(knots)), 4.0,
                         override=StepJump(step.distance), stop=stop)
    assert driven[-1, I["x"]] < step.distance
    assert not fell and jumped[-1, I["x"]] >= 1.0 and jumped[-1, I["z"]] == pytest.approx(R + 0.04, abs=0.01)


@pytest.mark.parametrize("family", sorted(T.FAMILIES))
def test_draws_stay_in_range_and_grow_with_difficulty(family):
    rng = np.random.default_rng(0)
    cls = T.FAMILIES[family]
    for d in (0.0, 0.3, 1.0):
        for _ in range(50):
            t = cls.draw(rng, d)
            assert isinstance(t, cls)
            if family in ("slope", "side_slope"):
                assert abs(t.angle) <= d * T.MAX_SLOPE + 1e-12
            elif family == "rough":
                assert 0.0 <= t.amplitude <= d * 0.02 and 0.2 <= t.wavelength <= 0.5
            else:
                assert 0.02 <= t.height <= 0.02 + d * 0.03 and 0.3 <= t.distance <= 0.6
    picked = {type(T.draw(rng, 0.5)) for _ in range(60)}
    assert picked == set(T.FAMILIES.values())


@pytest.mark.parametrize("make, match", [
    (lambda: T.Slope(math.radians(50)), "Slope.angle"),
    (lambda: T.SideSlope(float("nan")), "SideSlope.angle"),
    (lambda: T.Rough(-0.01), "Rough.amplitude"),
    (lambda: T.Rough(0.01, 0.01), "Rough.wavelength"),
    (lambda: T.Rough(0.01, 0.3, 1.5), "Rough.seed"),
    (lambda: T.Step(0.0), "Step.height"),
    (lambda: T.Step(0.04, 0.1), "Step.distance"),
    (lambda: T.Slope.draw(np.random.default_rng(0), 1.5), "difficulty"),
    (lambda: T.draw(np.random.default_rng(0), 0.5, ("lava",)), "families"),
    (lambda: T.start_state(T.Flat(), h=0.6), "h"),
])
def test_bad_specs_are_refused_naming_them(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_non_terrain_is_refused():
    with pytest.raises(TypeError, match="terrain must be"):
        T.start_state("flat")
    with pytest.raises(TypeError, match="rng"):
        T.draw(0, 0.5)


def test_the_static_bounds():
    b = static_bounds()
    assert b["slope_friction"] == pytest.approx(math.degrees(math.atan(0.6)))
    assert b["side_slope_legs"] == pytest.approx(math.degrees(math.atan(0.25 / 0.3)))
    assert b["step_friction"] == pytest.approx(0.1 * (1 - math.cos(math.atan(0.6))))


def test_the_slope_estimated_from_the_imu_is_the_slope_and_lets_the_lqr_climb_it():
    from ewip_bullet.robots.ewip2.terrain_limits import IMUSlopeCompensation

    h = EWIP2Params().side.link_length_nominal
    hold = IMUSlopeCompensation(LQRVelocityController(CommandSchedule([(0, 0, 0, h)])))
    states, fell = drive(T.Slope(math.radians(10.0)), hold, 15.0)
    assert not fell and math.degrees(hold.angle) == pytest.approx(10.0, abs=0.1)   # told nothing
    climb = [(0, 0, 0, h), (1.0, 0.3, 0, h)]
    speeds = {}
    for name, make in (("lqr", lambda c: c), ("imu", IMUSlopeCompensation)):
        states, fell = drive(T.Slope(math.radians(10.0)), make(LQRVelocityController(CommandSchedule(climb))), 6.0)
        speeds[name] = 0.0 if fell else float(np.mean(states[-200:, I["x_dot"]])) / math.cos(math.radians(10.0))
    assert abs(speeds["imu"] - 0.3) <= 0.05 < abs(speeds["lqr"] - 0.3)   # the LQR alone creeps at 0.1 m/s
    # On flat ground a speed step is read as a slope only briefly (its transient leans the robot beyond the steady
    # acceleration's lean), and the step is followed as well as without the estimate.
    step = CommandSchedule([(0, 0, 0, h), (1, 0, 0, h), (1, 0.4, 0, h), (4, 0.4, 0, h)])
    errors, angles = {}, []
    for name in ("lqr", "imu"):
        controller = LQRVelocityController(step)
        if name == "imu":
            controller = IMUSlopeCompensation(controller)
        states, fell = drive(T.Flat(), controller, 4.0,
                             override=lambda s, t, a, c=controller: (angles.append(getattr(c, "angle", 0.0)), a)[1])
        v = states[:, I["x_dot"]]
        errors[name] = float(np.sqrt(np.mean((np.array([step(0.01 * k).v for k in range(len(v))]) - v) ** 2)))
    assert max(abs(a) for a in angles) < math.radians(3.0) and abs(angles[-1]) < math.radians(0.3)
    assert errors["imu"] == pytest.approx(errors["lqr"], rel=0.05)
    with pytest.raises(ValueError, match="time_constant"):
        IMUSlopeCompensation(LQRVelocityController(CommandSchedule(climb)), time_constant=0.0)
