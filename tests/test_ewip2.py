"""The two-wheeled robot (ewip_bullet/robots/ewip2): its URDF in five tools, its PyBullet simulation, and the
identity with two planar E-WIPs side by side."""

import math
import os
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio
import pybullet
import pytest
import yourdfpy

from ewip_bullet import EWIPParams, EWIPSim
from ewip_bullet.cli.urdf import main as urdf_main
from ewip_bullet.controllers import LQRController
from ewip_bullet.robots.ewip2 import STATE_NAMES, EWIP2Params, EWIP2Sim, build_urdf
from ewip_bullet.robots.ewip2 import urdf as ewip2_urdf

URDF_PATH = Path(__file__).resolve().parent.parent / ewip2_urdf.DEFAULT_URDF_PATH
P = EWIP2Params()
SIDE = P.side
#: Mass of each link of the default robot [kg], from the planar robot's parameters.
LINK_MASSES = {"body": 2 * SIDE.bob_mass, "left_leg": SIDE.rod_mass, "right_leg": SIDE.rod_mass,
               "left_wheel": SIDE.wheel_mass, "right_wheel": SIDE.wheel_mass}
I = {name: i for i, name in enumerate(STATE_NAMES)}


# ---------------------------------------------------------------- the URDF
def test_committed_urdf_is_in_sync_with_the_defaults():
    assert URDF_PATH.read_text() == build_urdf(EWIP2Params()), (
        "urdf/ewip2.urdf is stale: regenerate it with `ewip urdf --robot ewip2`"
    )


def test_generator_command_writes_the_file(tmp_path):
    out = tmp_path / "sub" / "robot.urdf"
    assert urdf_main(["--robot", "ewip2", "--out", str(out)]) == 0
    assert out.read_text() == build_urdf(EWIP2Params())


def test_every_number_comes_from_the_planar_params():
    side = EWIPParams(bob_mass=0.2, rod_mass=0.07, wheel_mass=0.3, tau_max=0.3, f_in_max=4.0,
                      link_length_min=0.2, link_length_max=0.45, rod_length=0.45, link_length_nominal=0.3)
    p = EWIP2Params(side=side, track_width=0.4)
    root = ET.fromstring(build_urdf(p))
    mass = {link.get("name"): float(link.find("inertial/mass").get("value")) for link in root.findall("link")}
    assert mass == pytest.approx({"body": 0.4, "left_leg": 0.07, "right_leg": 0.07, "left_wheel": 0.3, "right_wheel": 0.3})
    body = next(link for link in root.findall("link") if link.get("name") == "body")
    assert float(body.find("inertial/inertia").get("iyy")) == pytest.approx(2 * side.bob_inertia)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for s, y in (("left", 0.2), ("right", -0.2)):
        leg, wheel = joints[f"{s}_leg"], joints[f"{s}_wheel"]
        assert leg.get("type") == "prismatic" and wheel.get("type") == "continuous"
        assert [float(v) for v in leg.find("origin").get("xyz").split()] == [0, y, 0]
        lim = leg.find("limit")
        assert (float(lim.get("lower")), float(lim.get("upper")), float(lim.get("effort"))) == (0.2, 0.45, 4.0)
        assert float(wheel.find("limit").get("effort")) == 0.3
    assert p.total_mass == pytest.approx(2 * side.total_mass)


@pytest.mark.parametrize("kwargs, match", [
    ({"track_width": 0.09}, "track_width"), ({"track_width": math.nan}, "track_width"),
    ({"track_width": -0.3}, "track_width"), ({"side": {"bob_mass": 0.1}}, "side"),
])
def test_bad_params_are_refused_naming_the_field(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        EWIP2Params(**kwargs)


def test_loads_in_yourdfpy_with_the_masses():
    robot = yourdfpy.URDF.load(str(URDF_PATH), build_scene_graph=False, load_meshes=False)
    assert {name: link.inertial.mass for name, link in robot.link_map.items()} == pytest.approx(LINK_MASSES)
    assert robot.joint_map["left_leg"].limit.lower == pytest.approx(SIDE.link_length_min)
    assert robot.joint_map["right_leg"].limit.upper == pytest.approx(SIDE.link_length_max)


def test_loads_in_pybullet_as_a_floating_base():
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(URDF_PATH), useFixedBase=False, flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                                 physicsClientId=cid)
        mass = {"body": pybullet.getDynamicsInfo(body, -1, physicsClientId=cid)[0]}
        for j in range(pybullet.getNumJoints(body, physicsClientId=cid)):
            info = pybullet.getJointInfo(body, j, physicsClientId=cid)
            mass[info[12].decode()] = pybullet.getDynamicsInfo(body, j, physicsClientId=cid)[0]
        assert mass == pytest.approx(LINK_MASSES)
        # The body's inertia as written: the two bobs' pitch inertia, two spheres at ±track/2 in roll and yaw.
        assert pybullet.getDynamicsInfo(body, -1, physicsClientId=cid)[2] == pytest.approx(
            (P.body_roll_inertia, P.body_pitch_inertia, P.body_yaw_inertia))
    finally:
        pybullet.disconnect(physicsClientId=cid)


def test_loads_in_mujoco():
    # MuJoCo fixes a URDF's root to the world; a free joint on the body makes it the floating base, as in PyBullet.
    assert mujoco.MjModel.from_xml_path(str(URDF_PATH)).njnt == 4
    spec = mujoco.MjSpec.from_file(str(URDF_PATH))
    spec.body("body").add_freejoint()
    model = spec.compile()
    assert (model.nq, model.nv) == (7 + 4, 6 + 4)
    assert {model.body(b).name: float(model.body_mass[b]) for b in range(1, model.nbody)} == pytest.approx(LINK_MASSES)


def test_loads_in_pinocchio_with_a_free_flyer():
    model = pinocchio.buildModelFromUrdf(str(URDF_PATH), pinocchio.JointModelFreeFlyer())
    # The free flyer (7 positions, a quaternion) and two continuous wheels (cos, sin each) and two legs.
    assert (model.nq, model.nv) == (7 + 2 * 2 + 2, 6 + 4)
    assert sorted(model.names)[:-1] == sorted(["left_leg", "left_wheel", "right_leg", "right_wheel", "root_joint"])
    assert sum(inertia.mass for inertia in model.inertias) == pytest.approx(P.total_mass)


def test_check_urdf_accepts_it():
    exe = shutil.which("check_urdf")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("check_urdf is missing: .ci/run must install liburdfdom-tools")
        pytest.skip("check_urdf not installed (apt-get install liburdfdom-tools)")
    result = subprocess.run([exe, str(URDF_PATH)], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "root Link: body has 2 child(ren)" in result.stdout


# ------------------------------------------------------- the planar identity
def _as_3d(planar_state: np.ndarray) -> np.ndarray:
    """The 20-state of two planar robots in ``planar_state`` side by side, facing +x."""
    x, z, theta, phi, l, x_d, z_d, theta_d, phi_d, l_d = planar_state
    s = np.zeros(20)
    s[[I["x"], I["z"], I["theta"], I["phi_l"], I["phi_r"], I["l_l"], I["l_r"]]] = x, z, theta, phi, phi, l, l
    s[[I["x_dot"], I["z_dot"], I["theta_dot"], I["phi_l_dot"], I["phi_r_dot"], I["l_l_dot"], I["l_r_dot"]]] = (
        x_d, z_d, theta_d, phi_d, phi_d, l_d, l_d)
    return s


@pytest.fixture(scope="module")
def balancing_sequence():
    """The planar LQR's inputs (every 10 ms for 0.5 s) recovering from a lean of 0.15 rad at l = 0.30 m."""
    start = np.zeros(10)
    start[[1, 2, 4, 7, 9]] = SIDE.wheel_radius, 0.15, 0.30, -0.3, 0.1
    controller = LQRController()
    with EWIPSim() as sim:
        sim.reset(start)
        inputs = []
        for k in range(50):
            inputs.append(controller.act(sim.state(), 0.01 * k))
            sim.step(*inputs[-1], n_substeps=10)
    return start, np.array(inputs)


def _identity_errors(start, inputs, physics_dt):
    """Largest |Δx| [m], |Δθ| [rad], |Δφ| [rad], |Δl| [m] of the 3D robot (equal legs, equal inputs) from the
    planar robot, both sides, over every physics step, and the largest |y|, |ψ|, |roll| of the 3D run."""
    n = int(round(0.01 / physics_dt))
    with EWIPSim(physics_dt=physics_dt) as planar, EWIP2Sim(physics_dt=physics_dt) as robot:
        planar.reset(start)
        robot.reset(_as_3d(start))
        errors, lateral = np.zeros(6), np.zeros(3)
        for tau, f_in in inputs:
            for _ in range(n):
                planar.step(tau, f_in)
                robot.step([tau, tau, f_in, f_in])
                a, b = planar.state(), robot.state()
                errors = np.maximum(errors, np.abs(a[[0, 2, 3, 3, 4, 4]] - b[[I[name] for name in COMPARED]]))
                lateral = np.maximum(lateral, np.abs(b[[I["y"], I["psi"], I["roll"]]]))
    # One figure per quantity: the worse side.
    return np.array([errors[0], errors[1], errors[2:4].max(), errors[4:].max()]), lateral


#: The 3D robot's entries compared with the planar x, θ, φ, φ, l, l.
COMPARED = ("x", "theta", "phi_l", "phi_r", "l_l", "l_r")
#: Bounds of the identity at 1 kHz on x [m], θ [rad], φ [rad], l [m]: 2-3x the differences measured
#: (3.5e-5 m, 9.5e-5 rad, 1.3e-4 rad, 1.1e-5 m). They are the semi-implicit Euler step's own error, which differs
#: between the two robots' coordinates (a floating base against sliders), so they halve with the step (checked
#: below); a 1 % error in the bobs' mass gives 1.8e-3 rad in θ and 1.2e-2 m in l.
IDENTITY_TOLERANCE = np.array([1e-4, 2e-4, 4e-4, 4e-5])


def test_equal_legs_and_inputs_are_two_planar_robots(balancing_sequence):
    start, inputs = balancing_sequence
    assert np.ptp(inputs[:, 0]) > 0.1 and np.ptp(inputs[:, 1]) > 1.0  # the sequence exercises both inputs
    errors, lateral = _identity_errors(start, inputs, 1e-3)
    print(f"identity, 0.5 s at 1 kHz: max |Δx| {errors[0]:.2e} m, |Δθ| {errors[1]:.2e} rad, |Δφ| {errors[2]:.2e} rad, "
          f"|Δl| {errors[3]:.2e} m; "
          f"max |y| {lateral[0]:.1e} m, |ψ| {lateral[1]:.1e} rad, |roll| {lateral[2]:.1e} rad")
    assert np.all(errors < IDENTITY_TOLERANCE), errors
    assert np.all(lateral < 1e-6), lateral  # symmetric: nothing moves sideways, turns or rolls
    # The difference is the integrator's (first order in the step), not the robots': half the step, half of it.
    finer, _ = _identity_errors(start, inputs, 5e-4)
    assert np.all(finer < 0.6 * errors), (finer, errors)


def test_jump_with_both_legs_lifts_both_wheels_as_the_planar_wheel():
    # Full extension from the shortest legs at the full leg force, wheels idle: the planar jump.
    with EWIPSim() as planar, EWIP2Sim() as robot:
        planar.reset(planar.rest_state(SIDE.link_length_min))
        robot.reset(robot.rest_state(SIDE.link_length_min, SIDE.link_length_min))
        planar_lift, lift = 0.0, np.zeros(2)
        for _ in range(400):
            planar.step(0.0, SIDE.f_in_max)
            robot.step([0.0, 0.0, SIDE.f_in_max, SIDE.f_in_max])
            planar_lift = max(planar_lift, planar.state()[1] - SIDE.wheel_radius)
            lift = np.maximum(lift, robot.wheel_centres()[:, 2] - SIDE.wheel_radius)
    print(f"jump with both legs: wheels lifted {lift[0] * 100:.2f} and {lift[1] * 100:.2f} cm "
          f"(planar {planar_lift * 100:.2f} cm)")
    assert lift == pytest.approx([planar_lift, planar_lift], abs=1e-4)
    assert planar_lift > 0.06


# ------------------------------------------------------------------ state
def test_state_set_is_state_read_back():
    rng = np.random.default_rng(3)
    with EWIP2Sim() as robot:
        for _ in range(5):
            s = np.concatenate([rng.uniform(-1, 1, 3), [rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)],
                                rng.uniform(-10, 10, 2), rng.uniform(SIDE.link_length_min, SIDE.link_length_max, 2),
                                rng.normal(0, 2, 10)])
            assert robot.reset(s) == pytest.approx(s, abs=1e-12)
            assert robot.time == 0.0


def test_psi_reads_back_wrapped():
    with EWIP2Sim() as robot:
        s = robot.rest_state()
        s[I["psi"]] = 4.0
        assert robot.reset(s)[I["psi"]] == pytest.approx(4.0 - 2 * math.pi)


def test_rates_are_the_positions_derivatives():
    # Airborne (no contact), tumbling, legs and wheels moving: one physics step moves each position by its rate.
    s = np.array([0.1, -0.2, 1.0, 0.5, 0.3, -0.2, 1.0, -1.0, 0.3, 0.4,
                  0.5, -0.4, 0.2, 1.5, -2.0, 1.0, 5.0, -4.0, 0.3, -0.2])
    dt = 1e-4
    with EWIP2Sim(physics_dt=dt) as robot:
        before = robot.reset(s)
        robot.step([0.0, 0.0, 0.0, 0.0])
        after = robot.state()
    difference = (after[:10] - before[:10]) / dt
    assert difference == pytest.approx((before[10:] + after[10:]) / 2, abs=2e-3)


def test_standing_on_unequal_legs_puts_both_wheels_on_the_ground():
    with EWIP2Sim() as robot:
        s = robot.reset(robot.rest_state(0.45, 0.30))
        assert s[I["roll"]] == pytest.approx(math.atan2(0.15, P.track_width)) and s[I["roll"]] > 0  # left side up
        centres = robot.wheel_centres()
        assert centres[:, 2] == pytest.approx([SIDE.wheel_radius] * 2, abs=1e-12)
        assert centres[0, 1] > 0 > centres[1, 1]  # left is +y
        assert s[I["z"]] == pytest.approx(SIDE.wheel_radius)


def test_opposite_torques_turn_in_place_counter_clockwise_when_the_right_wheel_drives_forward():
    with EWIP2Sim() as robot:
        robot.step([-0.05, 0.05, SIDE.bob_mass * SIDE.gravity, SIDE.bob_mass * SIDE.gravity], n_substeps=300)
        s = robot.state()
    assert s[I["psi"]] > 0.05 and s[I["psi_dot"]] > 0
    assert s[I["phi_r"]] > 0 > s[I["phi_l"]]
    assert abs(s[I["theta"]]) < 1e-3 and np.hypot(s[I["x"]], s[I["y"]]) < 1e-3


# ------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("name, value, match", [
    ("l_l", 0.2, "l_l=0.2 is outside"), ("l_r", 0.51, "l_r=0.51 is outside"), ("theta", math.pi / 2, "theta"),
    ("roll", 3.5, "roll"), ("x", math.nan, "non-finite x"), ("psi_dot", math.inf, "non-finite psi_dot"),
])
def test_bad_states_are_refused_naming_the_entry(name, value, match):
    with EWIP2Sim() as robot:
        s = robot.rest_state()
        s[I[name]] = value
        with pytest.raises(ValueError, match=match):
            robot.reset(s)
        with pytest.raises(ValueError, match="shape"):
            robot.reset(np.zeros(10))


def test_every_contact_has_the_grounds_friction():
    # Bullet multiplies the two bodies' coefficients: the robot's links at 1 leave the ground's μ, as in the planar
    # EWIPSim (the loader's default of 0.5 on the wheels once halved it; the model's scrub friction is μ N).
    with EWIP2Sim() as robot:
        cid = robot.client_id
        for name, link in robot.link_ids.items():
            assert pybullet.getDynamicsInfo(robot.robot_id, link, physicsClientId=cid)[1] == 1.0, name
            assert pybullet.getDynamicsInfo(robot.robot_id, link, physicsClientId=cid)[5] == 0.0, name  # restitution


def test_non_finite_or_misshapen_actions_are_refused_and_large_ones_clipped():
    with EWIP2Sim() as robot, EWIP2Sim() as limited:
        with pytest.raises(ValueError, match="tau_r=nan"):
            robot.step([0.0, math.nan, 0.0, 0.0])
        with pytest.raises(ValueError, match="shape"):
            robot.step([0.0, 0.0])
        with pytest.raises(ValueError, match="n_substeps"):
            robot.step([0.0] * 4, n_substeps=0)
        robot.step([10.0, -10.0, 50.0, -50.0], n_substeps=20)
        limited.step([SIDE.tau_max, -SIDE.tau_max, SIDE.f_in_max, -SIDE.f_in_max], n_substeps=20)
        assert np.array_equal(robot.state(), limited.state())


def test_construction_and_lifetime_errors():
    with pytest.raises(TypeError, match="EWIP2Params"):
        EWIP2Sim(EWIPParams())
    with pytest.raises(ValueError, match="physics_dt"):
        EWIP2Sim(physics_dt=0.0)
    robot = EWIP2Sim()
    robot.close()
    robot.close()
    with pytest.raises(RuntimeError, match="closed"):
        robot.state()


# ------------------------------------------------------ the analytic model
@pytest.fixture(scope="module")
def equations():
    from ewip_bullet.robots.ewip2 import model

    model.equations()  # derived once per process (about 5-10 s), then shared by the tests below
    return model


def _bullet_run(start, inputs, segment, physics_dt=1e-3):
    n = int(round(segment / physics_dt))
    with EWIP2Sim(physics_dt=physics_dt) as robot:
        rows = [robot.reset(start)]
        for action in inputs:
            for _ in range(n):
                robot.step(action)
                rows.append(robot.state())
    return np.array(rows)


def test_model_with_equal_legs_and_inputs_is_the_planar_model(equations, balancing_sequence):
    from ewip_bullet.robots.ewip import model as planar_model

    start, inputs = balancing_sequence
    t, breaks = np.linspace(0.0, 0.5, 101), 0.01 * np.arange(1, len(inputs))
    pick = lambda s: inputs[min(int(s / 0.01 + 1e-9), len(inputs) - 1)]  # noqa: E731
    _, planar = planar_model.simulate(start, pick, 0.5, SIDE, t_eval=t, breakpoints=breaks)
    _, robot = equations.simulate(_as_3d(start), lambda s: np.repeat(pick(s), 2), 0.5, P, t_eval=t, breakpoints=breaks)
    assert robot[:, [I[name] for name in COMPARED]] == pytest.approx(planar[:, [0, 2, 3, 3, 4, 4]], abs=1e-9)
    assert np.abs(robot[:, [I["y"], I["psi"], I["roll"]]]).max() < 1e-12  # rounding only


def test_model_agrees_with_pybullet_in_straight_motion(equations, balancing_sequence):
    start, inputs = balancing_sequence
    actions = np.repeat(inputs, 2, axis=1)  # (tau, tau, f_in, f_in)
    bullet = _bullet_run(_as_3d(start), actions, 0.01)
    t = np.arange(len(bullet)) * 1e-3
    _, robot = equations.simulate(_as_3d(start), lambda s: actions[min(int(s / 0.01 + 1e-9), len(actions) - 1)], 0.5,
                                  P, t_eval=t, breakpoints=0.01 * np.arange(1, len(actions)))
    error = np.abs(robot - bullet).max(axis=0)
    print("model vs PyBullet, straight, 0.5 s: " + ", ".join(f"{n} {error[I[n]]:.1e}" for n in ("x", "theta", "l_l", "phi_l")))
    # The bounds (the planar validation's): the planar model and PyBullet differ by as much (1.1e-4 m,
    # 1.1e-3 rad, 1.7e-4 m on this sequence), the engine's first-order step.
    assert error[I["x"]] < 1e-3 and error[I["theta"]] < 2e-3 and max(error[I["l_l"]], error[I["l_r"]]) < 1e-3
    assert max(error[I["y"]], error[I["psi"]], error[I["roll"]]) < 1e-6


def test_model_agrees_with_pybullet_turning_in_place(equations):
    mg = SIDE.bob_mass * SIDE.gravity
    action = [-0.05, 0.05, mg, mg]
    start = equations.rolling_state(P)
    errors = []
    for physics_dt in (1e-3, 5e-4):
        bullet = _bullet_run(start, [action], 0.5, physics_dt)
        _, robot = equations.simulate(start, action, 0.5, P, t_eval=np.arange(len(bullet)) * physics_dt)
        errors.append(np.abs(robot - bullet).max(axis=0))
    assert robot[-1, I["psi"]] > 0.5  # it turned (0.71 rad)
    error = errors[0]
    print(f"model vs PyBullet, turning in place, 0.5 s: psi {error[I['psi']]:.1e} rad, x {error[I['x']]:.1e} m, "
          f"y {error[I['y']]:.1e} m, theta {error[I['theta']]:.1e} rad")
    assert error[I["psi"]] < 2e-3 and max(error[I["x"]], error[I["y"]]) < 1e-3 and error[I["theta"]] < 2e-3
    # What is left is the engine's step: half the step, half the yaw difference (1.4e-3 -> 7.1e-4 rad).
    assert errors[1][I["psi"]] < 0.6 * error[I["psi"]]


def test_model_rest_is_an_equilibrium(equations):
    mg = SIDE.bob_mass * SIDE.gravity
    for l_l, l_r in ((0.375, 0.375), (0.3, 0.3)):
        rates = equations.derivatives(equations.rolling_state(P, l_l=l_l, l_r=l_r), [0.0, 0.0, mg, mg], P)
        assert rates == pytest.approx(np.zeros(16), abs=1e-12)


@pytest.mark.parametrize("name, change, match", [
    ("z", 0.01, "z=.* both wheels on the ground"), ("roll", 0.05, "roll=.* both wheels on the ground"),
    ("phi_l_dot", 1.0, "left wheel slips"), ("y_dot", 0.1, "sideways"), ("z_dot", 0.1, "z_dot"),
])
def test_model_refuses_states_it_cannot_hold(equations, name, change, match):
    s = equations.rolling_state(P, v=0.3, omega=1.0, theta=0.1, l_l=0.4, l_r=0.3, l_l_dot=0.1)
    equations.to_coordinates(s, P)  # rolls: accepted
    s[I[name]] += change
    with pytest.raises(ValueError, match=match):
        equations.to_coordinates(s, P)


def _linear_rates(equations, z, action):
    """d/dt of :data:`LINEAR_STATE_NAMES`' 13 entries from the model's own derivatives (the rolling state of z)."""
    x, y, psi, theta, alpha_l, alpha_r, l_l, l_r, v, omega, theta_dot, l_l_dot, l_r_dot = z
    s = equations.rolling_state(P, x=x, y=y, psi=psi, theta=theta, l_l=l_l, l_r=l_r, phi_l=alpha_l + theta,
                                phi_r=alpha_r + theta, v=v, omega=omega, theta_dot=theta_dot, l_l_dot=l_l_dot,
                                l_r_dot=l_r_dot)
    rates = equations.derivatives(s, action, P)
    return np.concatenate([rates[:8], rates[8:13]])


def test_linearize_matches_finite_differences_at_any_height(equations):
    a0 = equations.equilibrium_action(P)
    h = 1e-6
    for height in (SIDE.link_length_min, 0.375, SIDE.link_length_max):
        A, B = equations.linearize(P, height)
        z0 = np.zeros(13)
        z0[[6, 7]] = height
        assert _linear_rates(equations, z0, a0) == pytest.approx(np.zeros(13), abs=1e-12)  # an equilibrium
        A_fd = np.column_stack([(_linear_rates(equations, z0 + h * e, a0) - _linear_rates(equations, z0 - h * e, a0))
                                / (2 * h) for e in np.eye(13)])
        B_fd = np.column_stack([(_linear_rates(equations, z0, a0 + h * e) - _linear_rates(equations, z0, a0 - h * e))
                                / (2 * h) for e in np.eye(4)])
        assert np.abs(A - A_fd).max() < 1e-6 and np.abs(B - B_fd).max() < 1e-6, (height, A - A_fd, B - B_fd)
        # With equal legs and inputs it is the planar robot's linearisation (ewip_bullet.robots.ewip.model's 10-state).
        from ewip_bullet.robots.ewip import model as planar_model

        planar_A, planar_B = planar_model.linearize(SIDE, height)
        for row, planar_row in ((8, 5), (10, 7)):  # v' = x'', theta''
            assert A[row, 3] == pytest.approx(planar_A[planar_row, 2], rel=1e-9)
            assert B[row, 0] + B[row, 1] == pytest.approx(planar_B[planar_row, 0], rel=1e-9)
        assert B[11, 2] + B[11, 3] == pytest.approx(planar_B[9, 1], rel=1e-9)  # l'' per unit F_in on both legs
    # Pitch tips over, harder on short legs; a leg difference rolls further
    # (gravity); opposite torques turn, equal ones drive forward and tip the legs back.
    names = {n: i for i, n in enumerate(equations.LINEAR_STATE_NAMES)}
    short, tall = equations.linearize(P, SIDE.link_length_min)[0], equations.linearize(P, SIDE.link_length_max)[0]
    assert short[names["theta_dot"], names["theta"]] > tall[names["theta_dot"], names["theta"]] > 0
    assert A[names["l_l_dot"], names["l_l"]] > 0 > A[names["l_l_dot"], names["l_r"]]
    assert B[names["omega"], 1] > 0 > B[names["omega"], 0]
    assert B[names["v"], 0] > 0 > B[names["theta_dot"], 0]


@pytest.mark.parametrize("height", [0.2, 0.51, math.nan, "0.3"])
def test_linearize_refuses_a_height_outside_the_legs_travel(equations, height):
    with pytest.raises(ValueError, match="height"):
        equations.linearize(P, height)


@pytest.fixture(scope="module")
def agreement_cases(equations):
    from ewip_bullet.robots.ewip2 import agreement

    return agreement.cases(P)  # the balancing sequences, planned on the model once


def test_model_agrees_with_pybullet_in_the_four_classes_of_motion(agreement_cases):
    from ewip_bullet.robots.ewip2 import agreement

    assert [case.name for case in agreement_cases] == list(agreement.CLASSES)
    for case in agreement_cases:
        result = agreement.run_case(case, P)   # in PyBullet and MuJoCo
        assert result.engines == ("pybullet", "mujoco")
        for engine in result.engines:
            errors = result.errors(engine)
            print(f"model vs {engine}, {case.name}, 0.5 s: " + ", ".join(f"{n} {e:.1e}" for n, e in errors.items()))
            assert result.within_tolerance(engine), (case.name, engine, errors)
        # Every class moves what it is named for (the model's run, 0.5 s).
        moved = np.abs(result.model - result.model[0]).max(axis=0)
        if case.name in ("roll", "combined"):
            assert np.abs(result.model[:, I["roll"]]).max() > 0.03, case.name
        if case.name in ("turning", "combined"):
            assert moved[I["psi"]] > 0.4, case.name
        if case.name in ("straight", "combined"):
            assert moved[I["x"]] > 0.05 and moved[I["theta"]] > 0.05, case.name
        assert np.all(np.abs(case.inputs) <= [SIDE.tau_max] * 2 + [SIDE.f_in_max] * 2)  # replayed as planned


def test_the_scrub_friction_is_what_makes_the_roll_agree(agreement_cases):
    from ewip_bullet.robots.ewip2 import agreement

    roll = next(case for case in agreement_cases if case.name == "roll")
    free = agreement.run_case(roll, P, scrub_friction=0.0).max_error("roll")
    print(f"roll class without the scrub's friction: roll {free:.1e} rad")
    assert free > 2 * agreement.TOLERANCE["roll"]
    with pytest.raises(ValueError, match="scrub_friction"):
        agreement.run_case(roll, P, scrub_friction=-1.0)
    with pytest.raises(ValueError, match="'phi'"):
        agreement.planned_inputs(roll.state0, lambda t: {"phi": 1.0}, params=P)


def test_numpy_and_jax_backends_are_the_model_from_one_source(equations):
    import jax
    import jax.numpy as jnp

    # Rolling states with unequal legs parting (the scrub's friction acting), turning, leaning.
    rng = np.random.default_rng(7)
    states, actions = [], []
    for _ in range(3):
        states.append(equations.rolling_state(
            P, theta=rng.uniform(-0.3, 0.3), psi=rng.uniform(-3, 3), l_l=rng.uniform(0.3, 0.45), l_r=rng.uniform(0.3, 0.45),
            v=rng.normal(0, 0.5), omega=rng.normal(0, 1), theta_dot=rng.normal(0, 1), l_l_dot=rng.normal(0, 0.2),
            l_r_dot=rng.normal(0, 0.2)))
        actions.append(rng.uniform(-1, 1, 4) * [SIDE.tau_max, SIDE.tau_max, SIDE.f_in_max, SIDE.f_in_max])
    expected = np.array([equations.derivatives(s, a, P) for s, a in zip(states, actions)])
    ys = np.array([np.concatenate(equations.to_coordinates(s, P)) for s in states])
    assert np.abs(expected[:, 8:]).max() > 1.0  # the states accelerate: the comparison is not of zeros
    rates = equations.backend("numpy", P)
    assert np.array([rates(y, a) for y, a in zip(ys, actions)]) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    with jax.enable_x64(True):
        batched = jax.jit(jax.vmap(equations.backend("jax", P)))(jnp.asarray(ys), jnp.asarray(np.array(actions)))
        assert batched.dtype == jnp.float64
        assert np.asarray(batched) == pytest.approx(expected, rel=1e-10, abs=1e-10)
    # Another robot's parameters reach the generated code.
    heavier = EWIP2Params(side=SIDE.replace(bob_mass=0.2))
    assert not np.allclose(equations.backend("numpy", heavier)(ys[0], actions[0]), expected[0])
    with pytest.raises(ValueError, match="module"):
        equations.backend("torch", P)


def test_model_reduces_to_the_planar_model_over_two_seconds(equations):
    from ewip_bullet.robots.ewip import model as planar_model
    from ewip_bullet.robots.ewip2 import agreement

    start = np.zeros(10)
    start[[1, 2, 4, 5, 8, 9]] = SIDE.wheel_radius, 0.15, 0.30, -0.3, -0.3 / SIDE.wheel_radius, 0.1
    # 2 s of the model's LQR balancing the lean and raising the body to 0.42 m; each side's input is the pair's mean
    # (they are equal to rounding by symmetry), so the inputs are equal exactly.
    planned = agreement.planned_inputs(_as_3d(start), lambda t: {"l_l": 0.42, "l_r": 0.42}, duration=2.0, params=P)
    inputs = np.column_stack([planned[:, :2].mean(axis=1), planned[:, 2:].mean(axis=1)])
    assert np.abs(planned[:, 0] - planned[:, 1]).max() < 1e-9
    t, breaks = np.linspace(0.0, 2.0, 201), 0.01 * np.arange(1, len(inputs))
    pick = lambda s: inputs[min(int(s / 0.01 + 1e-9), len(inputs) - 1)]  # noqa: E731
    _, planar = planar_model.simulate(start, pick, 2.0, SIDE, t_eval=t, breakpoints=breaks)
    _, robot = equations.simulate(_as_3d(start), lambda s: np.repeat(pick(s), 2), 2.0, P, t_eval=t, breakpoints=breaks)
    difference = np.abs(robot[:, [I[name] for name in COMPARED]] - planar[:, [0, 2, 3, 3, 4, 4]]).max(axis=0)
    print(f"planar reduction, 2 s: x {difference[0]:.1e} m, theta {difference[1]:.1e} rad, l {difference[4:].max():.1e} m")
    assert difference[1] < 1e-3 and difference.max() < 1e-6  # the bound on θ; exact, in fact, to rounding
    assert np.ptp(planar[:, 2]) > 0.1 and planar[-1, 4] == pytest.approx(0.42, abs=0.01)  # it leaned and rose


def test_ewip_validate_gives_the_two_wheeled_table_and_figure(equations, tmp_path, capsys):
    from ewip_bullet.cli.agreement import main as validate_main

    # Both engines by default, each against the model, in one table.
    assert validate_main(["--robot", "ewip2", "--out", str(tmp_path), "--physics-dt", "1e-3"]) == 0
    table = (tmp_path / "agreement_ewip2.md").read_text()
    rows = [line.split(" | ") for line in table.splitlines()]
    rows = [row for row in rows if len(row) > 1 and row[1] == "0.001"]
    assert [(row[0][2:], row[2]) for row in rows] == [
        (name, engine) for name in ("straight", "turning", "roll", "combined") for engine in ("PyBullet", "MuJoCo")]
    assert all(row[-1] == "yes |" for row in rows)
    assert (tmp_path / "agreement_ewip2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "pybullet, worst" in out and "mujoco, worst" in out and "EXCEEDS" not in out
    with pytest.raises(SystemExit) as exit_:
        validate_main(["--robot", "ewip2", "--engines", "mujoco", "--out", str(tmp_path)])  # no reference engine
    assert exit_.value.code == 2
