"""Velocity control of the two-wheeled robot (ewip_bullet/robots/ewip2: commands, control, path, closed_loop): the
LQR and the MPC follow (v, ω, h) in PyBullet with the body level, the MPC keeps the wheels from slipping, pure
pursuit takes the robot round a figure eight, and bad input is refused naming what is wrong."""

import math

import numpy as np
import pybullet
import pytest

from ewip_bullet.robots.ewip import EWIPParams
from ewip_bullet.robots.ewip2 import EWIP2Params, EWIP2Sim, STATE_NAMES
from ewip_bullet.robots.ewip2.commands import Command, CommandSchedule, check_command, command_suite

I = {name: i for i, name in enumerate(STATE_NAMES)}
P = EWIP2Params()
H0 = P.side.link_length_nominal


@pytest.fixture(scope="module")
def control():
    from ewip_bullet.robots.ewip2 import control, model

    model.linearize()  # derived and linearized once per process (about 10 s), then shared by the tests below
    return control


@pytest.fixture(scope="module")
def mpc(control):
    """One MPC (its QPs built once, a few seconds), given each test's command source and reset by the run."""
    return control.MPCVelocityController(CommandSchedule([(0, 0, 0, H0)]), P)


def _run(controller, duration, commands=None, **kw):
    from ewip_bullet.robots.ewip2 import closed_loop

    if commands is not None:
        controller.commands = commands
    return closed_loop.run(controller, duration, **kw)


def _final_errors(run, seconds=0.5):
    """Mean |achieved − commanded| (v, ω, h) and mean |roll| over the run's last ``seconds``."""
    last = run.t >= run.t[-1] - seconds
    err = np.abs(run.achieved() - run.commands)[last].mean(axis=0)
    return (*err, np.abs(run.states[last, I["roll"]]).mean())


# ------------------------------------------------------------------ commands
def test_schedule_holds_ramps_and_steps():
    s = CommandSchedule([(0, 0, 0, 0.3), (1, 0, 0, 0.3), (2, 0.4, 1.0, 0.4), (2, -0.2, 0, 0.4)])
    assert s(-1.0) == s(0.5) == Command(0, 0, 0.3)
    assert s(1.5) == pytest.approx((0.2, 0.5, 0.35))  # halfway up the ramp
    assert s(2.0) == s(9.0) == Command(-0.2, 0, 0.4)  # the step's later knot holds from its time on
    assert s(1.999) == pytest.approx((0.4, 1.0, 0.4), abs=1e-2)
    with pytest.raises(ValueError, match="non-decreasing"):
        CommandSchedule([(1, 0, 0, 0.3), (0, 0, 0, 0.3)])
    with pytest.raises(ValueError, match="at most two"):
        CommandSchedule([(1, 0, 0, 0.3)] * 3)


def test_command_suite_has_each_family_from_rest_at_the_nominal_height():
    suite = command_suite(P)
    assert set(suite) == {"hold", "steps", "ramps", "turn_in_place", "s_curve", "height", "combined"}
    for schedule in suite.values():
        assert schedule.duration == 8.0 and schedule(0.0) == Command(0, 0, H0)
    assert suite["turn_in_place"](2.0) == Command(0, 1.0, H0)
    assert max(suite["height"](t).h for t in np.arange(0, 8, 0.1)) > H0 + 0.05


@pytest.mark.parametrize("command, match", [
    ((1.5, 0, H0), r"command v=1.5 m/s is outside \[-1, 1\]"),
    ((0, -3.0, H0), r"command omega=-3.0 rad/s is outside"),
    ((0, 0, 0.49), r"command h=0.49 m is outside \[0.28, 0.47\]"),
    ((0, math.nan, H0), r"command omega=nan is not finite"),
    ((0, 0), r"three numbers"),
])
def test_bad_commands_are_refused_naming_the_entry(control, command, match):
    with pytest.raises(ValueError, match=match):
        check_command(command, P)
    lqr = control.LQRVelocityController(lambda t, state: command, P)
    with pytest.raises(ValueError, match=match):
        lqr.act(_rest(), 0.0)


def _rest():
    from ewip_bullet.robots.ewip2 import rest_state

    return rest_state(P)


@pytest.mark.parametrize("change, match", [
    ({"theta": math.nan}, r"state must be finite, got theta=nan"),
    ({"x_dot": math.inf, "l_r": math.nan}, r"l_r=nan, x_dot=inf"),
    ({"theta": 1.6}, r"theta=1.6 is not in \(-pi/2, pi/2\)"),
])
def test_bad_states_are_refused_naming_the_entry(control, change, match):
    state = _rest()
    for name, value in change.items():
        state[I[name]] = value
    lqr = control.LQRVelocityController(CommandSchedule([(0, 0, 0, H0)]), P)
    with pytest.raises(ValueError, match=match):
        lqr.act(state, 0.0)


def test_bad_times_shapes_and_settings_are_refused(control):
    lqr = control.LQRVelocityController(CommandSchedule([(0, 0, 0, H0)]), P)
    with pytest.raises(ValueError, match="t must be a finite number"):
        lqr.act(_rest(), math.nan)
    with pytest.raises(ValueError, match=r"shape \(20,\), got shape \(10,\)"):
        lqr.act(np.zeros(10), 0.0)
    with pytest.raises(TypeError, match="command source"):
        control.LQRVelocityController("forward", P)
    with pytest.raises(ValueError, match="q must be 12"):
        control.LQRVelocityController(CommandSchedule([(0, 0, 0, H0)]), P, q=(1.0,) * 10)
    with pytest.raises(ValueError, match="control_horizon"):
        control.MPCVelocityController(CommandSchedule([(0, 0, 0, H0)]), P, horizon=5, control_horizon=6)


# ---------------------------------------------------------------- the LQR
def test_lqr_follows_speed_turn_and_height_with_zero_steady_error(control):
    # Drive forward while turning left and rising, then hold: v, ω and h settle on the command, the body level.
    commands = CommandSchedule([(0, 0, 0, H0), (0.5, 0, 0, H0), (2.0, 0.3, 0.8, H0 + 0.05), (6.0, 0.3, 0.8, H0 + 0.05)])
    run = _run(control.LQRVelocityController(commands, P), 6.0)
    assert not run.fell
    v, omega, h, roll = _final_errors(run)
    assert v < 2e-3 and omega < 5e-3 and h < 5e-4 and roll < 3e-3
    # It really turned: the commanded yaw rate's integral, 0.6 rad over the ramp and 0.8 rad/s for 4 s after it.
    assert np.unwrap(run.states[:, I["psi"]])[-1] == pytest.approx(0.6 + 3.2, abs=0.02)


def test_the_integrals_take_up_a_heavier_robot_than_designed_for(control):
    # Bobs 30 % heavier than the controller's model: the legs' equilibrium force is short by 0.37 N a side and
    # the pendulum differs; the integral states still bring v, ω and h to the command.
    heavy = EWIP2Params(side=EWIPParams(bob_mass=1.3 * P.side.bob_mass))
    commands = CommandSchedule([(0, 0, 0, H0), (1.0, 0.2, -0.5, H0 - 0.03), (5.0, 0.2, -0.5, H0 - 0.03)])
    run = _run(control.LQRVelocityController(commands, P), 5.0, params=heavy)
    assert not run.fell
    v, omega, h, roll = _final_errors(run)
    assert v < 5e-3 and omega < 1e-2 and h < 1e-3 and roll < 5e-3


def test_a_yaw_rate_disturbance_is_taken_out_through_the_torque_difference(control):
    # Two planar LQRs side by side leave the floating base's yaw free (it drifted 1e-5 -> 0.5 rad in 0.8 s); here
    # a start turning at 0.5 rad/s under a straight command is stopped and turned back to the heading it had.
    from ewip_bullet.robots.ewip2 import model

    lqr = control.LQRVelocityController(CommandSchedule([(0, 0, 0, H0)]), P)
    run = _run(lqr, 2.0, state0=model.rolling_state(P, omega=0.5))
    psi, omega = run.states[:, I["psi"]], run.states[:, I["psi_dot"]]
    assert psi.max() > 0.005  # it did turn before the feedback caught it
    assert abs(omega[-1]) < 0.01 and abs(psi[-1]) < 0.01
    assert np.all(run.actions[:20, 0] > run.actions[:20, 1])  # the left wheel driven harder: turning right


@pytest.mark.parametrize("family", ["combined", "height"])
def test_lqr_meets_the_tracking_targets_on_a_suite_family(control, family):
    run = _run(control.LQRVelocityController(command_suite(P)[family], P), 8.0)
    rms = run.rms_errors()
    assert not run.fell and rms["v"] <= 0.05 and rms["omega"] <= 0.1 and rms["h"] <= 0.01 and rms["roll"] < 0.01


# ---------------------------------------------------------------- the MPC
def test_mpc_without_active_constraints_is_its_lqr(control, mpc):
    # Dual mode with the LQR's Riccati cost: where no constraint binds, the QP's perturbation is zero.
    lqr = control.LQRVelocityController(mpc.commands, P, q=mpc.q, r=mpc.r)
    state = _rest()
    state[I["theta"]], state[I["theta_dot"]], state[I["x_dot"]] = 0.01, -0.02, 0.03
    mpc.reset(), lqr.reset()
    assert mpc.act(state, 0.0) == pytest.approx(lqr.act(state, 0.0), abs=1e-9)
    assert mpc.last_status == "optimal" and np.all(mpc.last_slack < 1e-9)



def _contact_run(controller, commands, duration, h0=H0):
    """Run in PyBullet measuring each wheel's contact: the worst |F_x| / N, the worst yaw slip [rad/s], the physics
    steps a wheel spent off the ground, the least normal load [N], and the MPC's first-step prediction of (F_x, N)
    against PyBullet's mean over that period (largest miss of each, N)."""
    controller.commands = commands
    controller.reset()
    worst = {"ratio": 0.0, "slip": 0.0, "off": 0, "load": np.inf, "traction_miss": 0.0, "load_miss": 0.0}
    with EWIP2Sim(P) as sim:
        state = sim.reset(sim.rest_state(h0, h0))
        wheels = [sim.link_ids["left_wheel"], sim.link_ids["right_wheel"]]
        for k in range(int(round(duration / 0.01))):
            action = controller.act(state, 0.01 * k)
            predicted = getattr(controller, "last_traction", None)
            traction, load = np.zeros(2), np.zeros(2)
            for _ in range(10):
                sim.step(action)
                psi = sim.state()[I["psi"]]
                forward = np.array([math.cos(psi), math.sin(psi), 0.0])
                for j, link in enumerate(wheels):
                    contacts = pybullet.getContactPoints(sim.robot_id, sim.ground_id, link, -1,
                                                         physicsClientId=sim.client_id)
                    worst["off"] += not contacts
                    for c in contacts:
                        friction = (c[10] * np.array(c[11]) + c[12] * np.array(c[13])) @ forward
                        traction[j] += friction / 10
                        load[j] += c[9] / 10
                        worst["ratio"] = max(worst["ratio"], abs(friction) / max(c[9], 1e-9))
            worst["load"] = min(worst["load"], load.min())
            if predicted is not None:
                worst["traction_miss"] = max(worst["traction_miss"], np.abs(predicted[0] - traction).max())
                worst["load_miss"] = max(worst["load_miss"], np.abs(predicted[1] - load).max())
            state = sim.state()
            # The yaw rate the wheels' speeds give, rolling; the body's own differs by the slip.
            rolling = P.side.wheel_radius * (state[I["phi_r_dot"]] - state[I["phi_l_dot"]]) / P.track_width
            worst["slip"] = max(worst["slip"], abs(state[I["psi_dot"]] - rolling))
    return worst


def test_mpc_keeps_the_wheels_from_slipping_where_the_lqr_with_its_weights_slips(control, mpc):
    # Turning in place from rest at 1 rad/s: the torques the yaw error asks for exceed the wheels' grip.
    commands = CommandSchedule([(0, 0, 0, H0), (0.2, 0, 0, H0), (0.2, 0, 1.0, H0), (1.0, 0, 1.0, H0)])
    mu = P.side.ground_friction
    lqr = _contact_run(control.LQRVelocityController(commands, P, q=mpc.q, r=mpc.r), commands, 1.0)
    ours = _contact_run(mpc, commands, 1.0)
    assert lqr["slip"] > 0.5 and lqr["ratio"] == pytest.approx(mu, rel=0.01)  # at the friction cone: sliding
    assert ours["slip"] < 0.01 and ours["ratio"] < (mpc.traction_margin + 0.02) * mu
    # The MPC's linearised traction and load at its first step are PyBullet's contact forces over that step.
    assert ours["traction_miss"] < 0.02 and ours["load_miss"] < 0.02  # N, of a 2.25 N budget and a 4.17 N load


def test_mpc_keeps_the_wheels_loaded_where_the_lqr_lifts_them(control, mpc):
    # A height step down, 0.47 -> 0.28 m: pulling the legs in faster than gravity lets the body fall lifts the
    # wheels (with the rods) off the ground; the MPC's load row keeps each wheel pressed.
    commands = CommandSchedule([(0, 0, 0, 0.47), (0.2, 0, 0, 0.47), (0.2, 0, 0, 0.28), (1.2, 0, 0, 0.28)])
    lqr = _contact_run(control.LQRVelocityController(commands, P, q=mpc.q, r=mpc.r), commands, 1.2, h0=0.47)
    ours = _contact_run(mpc, commands, 1.2, h0=0.47)
    assert lqr["off"] > 50 and lqr["load"] == 0.0
    assert ours["off"] == 0 and ours["load"] >= mpc.min_load_fraction * mpc.static_load - 0.02


@pytest.mark.parametrize("family", ["turn_in_place", "combined"])
def test_mpc_meets_the_tracking_targets_on_a_suite_family(mpc, family):
    run = _run(mpc, 8.0, command_suite(P)[family])
    rms = run.rms_errors()
    assert not run.fell and rms["v"] <= 0.05 and rms["omega"] <= 0.1 and rms["h"] <= 0.01 and rms["roll"] < 0.01
    # Real time at 100 Hz: the controller's own CPU time per act (the wall clock adds what other processes took).
    assert run.act_time_stats()["cpu_median"] < 2e-3


def test_mpc_keeps_the_legs_inside_their_travel_where_the_lqr_overshoots(control):
    # The same height step down, with the legs' bound 2.5 cm inside their travel: the LQR's legs overshoot the
    # commanded 0.28 m below it, the MPC's stop there.
    commands = CommandSchedule([(0, 0, 0, 0.47), (0.2, 0, 0, 0.47), (0.2, 0, 0, 0.28), (1.2, 0, 0, 0.28)])
    mpc = control.MPCVelocityController(commands, P, leg_margin=0.025)
    lowest = {}
    for controller in (control.LQRVelocityController(commands, P, q=mpc.q, r=mpc.r), mpc):
        run = _run(controller, 1.2)
        lowest[controller.name] = run.states[:, [I["l_l"], I["l_r"]]].min()
        assert not run.fell and abs(run.achieved()[-1, 2] - 0.28) < 1e-3
    bound = P.side.link_length_min + 0.025
    assert lowest["lqr"] < bound - 3e-3 and lowest["mpc"] > bound - 1e-3


# ------------------------------------------------------- the path follower
def test_pure_pursuit_steers_towards_the_path():
    from ewip_bullet.robots.ewip2.path import PurePursuit

    line = np.column_stack([np.linspace(0, 5, 51), np.zeros(51)])
    follower = PurePursuit(line, speed=0.5, lookahead=0.25, closed=False, ramp_time=0.0)
    state = _rest()
    assert follower(0.0, state) == pytest.approx((0.5, 0.0, H0))  # on the line, heading along it
    state[I["y"]] = 0.1  # left of the line: turn right, towards it
    v, omega, _ = follower(0.0, state)
    assert omega < 0 and np.linalg.norm(follower.last_goal - state[:2]) == pytest.approx(0.25)
    state[I["x"]], state[I["y"]] = 4.9, 0.0  # the end is within the lookahead: stop
    assert follower(1.0, state) == (0.0, 0.0, H0) and follower.finished


def test_cross_track_error_is_the_distance_to_the_path():
    from ewip_bullet.robots.ewip2.path import cross_track_error, figure_eight

    square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    assert cross_track_error(square, [(0.5, 0.2), (0.5, -0.3), (2, 1)]) == pytest.approx([0.2, 0.3, 1.0])
    eight = figure_eight(1.0)
    assert np.abs(eight).max(axis=0) == pytest.approx([1.0, 0.5], abs=1e-3)
    assert cross_track_error(eight, [(0, 0), (1.0, 0.0)]) == pytest.approx([0, 0], abs=1e-3)  # crossing, tip


def test_lqr_follows_a_figure_eight_within_the_cross_track_target(control):
    from ewip_bullet.robots.ewip2.path import PurePursuit, cross_track_error, figure_eight, start_state

    eight = figure_eight(0.8)
    follower = PurePursuit(eight, speed=0.4, lookahead=0.25)
    run = _run(control.LQRVelocityController(follower, P), 12.0, state0=start_state(eight, P))
    error = cross_track_error(eight, run.states[:, :2])
    assert not run.fell and np.sqrt(np.mean(error**2)) <= 0.05
    # Round the whole eight (4.9 m at 0.4 m/s) and back near its start, having turned both ways.
    assert np.hypot(*run.states[-1, :2]) < 0.3
    assert run.commands[:, 1].max() > 0.3 and run.commands[:, 1].min() < -0.3
