"""AnalyticSim: the batched analytic simulator against the model and against EWIPSim (PyBullet)."""

import numpy as np
import pytest

from ewip_bullet.robots.ewip import model
from ewip_bullet.robots.ewip.analytic import AnalyticSim
from ewip_bullet.controllers.lqr import LQRController
from ewip_bullet.robots.ewip.params import EWIPParams
from ewip_bullet.robots.ewip.sim import EWIPSim

P = EWIPParams()
MG = P.bob_mass * P.gravity
TOL = {0: 2e-3, 2: 5e-3, 4: 2e-3}  # |Δx| [m], |Δθ| [rad], |Δl| [m] against PyBullet
PHYS_PER_CONTROL = 10  # 1 ms physics, 10 ms control


def rolling(x_dot=0.0, theta=0.0, l=P.link_length_nominal, theta_dot=0.0, l_dot=0.0) -> np.ndarray:
    s = np.zeros(10)
    s[1], s[2], s[4] = P.wheel_radius, theta, l
    s[5], s[7], s[8], s[9] = x_dot, theta_dot, x_dot / P.wheel_radius, l_dot
    return s


def lqr_inputs(s0: np.ndarray, n: int = 50, f_in: float | None = None, params: EWIPParams = P) -> np.ndarray:
    """A balancing sequence: the (nominal) LQR closed loop on EWIPSim(params), recorded per 10 ms control step."""
    ctrl, out = LQRController(params=P), []
    with EWIPSim(params) as sim:
        sim.reset(s0)
        for k in range(n):
            u = ctrl.act(sim.state(), k * 0.01)
            u = (u[0], u[1] if f_in is None else f_in)
            out.append(u)
            sim.step(*u, n_substeps=PHYS_PER_CONTROL)
    return np.array(out)


def bullet_run(s0: np.ndarray, inputs: np.ndarray, params: EWIPParams = P) -> np.ndarray:
    """EWIPSim's states at every physics step of the control-rate input sequence."""
    with EWIPSim(params) as sim:
        sim.reset(s0)
        rows = [sim.state()]
        for u in inputs:
            for _ in range(PHYS_PER_CONTROL):
                sim.step(*u)
                rows.append(sim.state())
    return np.array(rows)


def analytic_run(starts: np.ndarray, inputs: np.ndarray,
                 params: list[EWIPParams] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """AnalyticSim for a batch (starts (N, 10), inputs (N, steps, 2), optionally each robot's params):
    states (steps*10+1, N, 10), flags."""
    sim = AnalyticSim(P, num_envs=len(starts))
    if params is not None:
        sim.set_params(list(range(len(starts))), params)
    rows = [sim.reset(starts)]
    for k in range(inputs.shape[1]):
        for _ in range(PHYS_PER_CONTROL):
            sim.step(inputs[:, k, 0], inputs[:, k, 1])
            rows.append(sim.state())
    return np.array(rows), sim.model_invalid.copy()


AGREEMENT_CASES = {
    "lqr, lean 0.1": (rolling(theta=0.1, theta_dot=-0.2), "lqr"),
    "lqr, lean -0.15, l 0.30, rolling": (rolling(x_dot=0.2, theta=-0.15, l=0.30, l_dot=0.1), "lqr"),
    "lqr, lean -0.08, l 0.45": (rolling(x_dot=-0.1, theta=-0.08, l=0.45, theta_dot=0.1, l_dot=-0.1), "lqr"),
    "constant, upright, tipping": (rolling(theta_dot=0.3, l_dot=0.1), (0.0, MG)),
    "constant, lean 0.1, l 0.30": (rolling(theta=0.1, l=0.30, theta_dot=0.1, l_dot=0.1), (0.03, 0.99 * MG)),
    "constant, rolling, l 0.40": (rolling(x_dot=0.1, theta=-0.05, l=0.40, theta_dot=0.1, l_dot=-0.05), (-0.01, MG)),
}


@pytest.fixture(scope="module")
def agreement():
    names = list(AGREEMENT_CASES)
    starts = np.array([AGREEMENT_CASES[n][0] for n in names])
    inputs = np.array([
        lqr_inputs(s0) if kind == "lqr" else np.tile(kind, (50, 1)) for s0, kind in AGREEMENT_CASES.values()
    ])
    batch, batch_invalid = analytic_run(starts, inputs)
    return names, starts, inputs, batch, batch_invalid


@pytest.mark.parametrize("case", list(AGREEMENT_CASES))
def test_agrees_with_pybullet_and_batch_rows_match_single_runs(agreement, case):
    names, starts, inputs, batch, batch_invalid = agreement
    i = names.index(case)
    single, invalid = analytic_run(starts[i:i + 1], inputs[i:i + 1])
    bullet = bullet_run(starts[i], inputs[i])
    # Every batch row is its own robot: it matches the single run to rounding.
    np.testing.assert_allclose(batch[:, i], single[:, 0], rtol=0, atol=1e-12)
    err = np.abs(single[:, 0] - bullet).max(axis=0)
    for k, tol in TOL.items():
        assert err[k] <= tol, f"{case}: max |Δ{['x', 'z', 'θ', 'φ', 'l'][k]}| = {err[k]:.2e} > {tol}"
    assert not invalid[0] and not batch_invalid[i]
    # Rolling: z and φ̇ follow from the constraint.
    assert np.all(single[:, 0, 1] == P.wheel_radius)
    np.testing.assert_allclose(single[:, 0, 8], single[:, 0, 5] / P.wheel_radius)


def test_accelerations_match_the_model():
    rng = np.random.default_rng(0)
    n = 20
    s = np.tile(rolling(), (n, 1))
    s[:, 2] = rng.uniform(-1.2, 1.2, n)
    s[:, 4] = rng.uniform(P.link_length_min, P.link_length_max, n)
    s[:, 5], s[:, 7], s[:, 9] = rng.normal(0, 1, (3, n))
    s[:, 8] = s[:, 5] / P.wheel_radius
    u = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-5, 5, n)])
    sim = AnalyticSim(P, num_envs=n, physics_dt=1e-6)
    sim.reset(s)
    sim.step(u[:, 0], u[:, 1])
    expected = np.array([model.derivatives(si, ui, P) for si, ui in zip(s, u)])
    # One semi-implicit step: the velocity change is dt · acceleration.
    np.testing.assert_allclose((sim.state()[:, [5, 7, 9]] - s[:, [5, 7, 9]]) / 1e-6, expected[:, [5, 7, 9]],
                               rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("margin, flagged", [(1.02, False), (0.98, True)])
def test_model_invalid_at_the_friction_cone_edge(margin, flagged):
    s, u = rolling(theta=0.2, theta_dot=0.5, l=0.4), (0.2, 1.0)
    friction, normal = model.contact_forces(s, u, P)
    params = P.replace(ground_friction=margin * abs(friction) / normal)
    sim = AnalyticSim(params, physics_dt=1e-7)
    sim.reset(s)
    sim.step(*u)
    assert sim.model_invalid[0] == flagged


def test_model_invalid_on_forced_slip_but_not_while_balancing():
    params = P.replace(ground_friction=0.05)
    sim = AnalyticSim(params, num_envs=3)
    sim.reset(np.array([rolling(theta=0.05), rolling(theta=0.05), rolling()]))
    for _ in range(20):
        s = sim.state()
        tau = np.array([params.tau_max, -np.clip(2.0 * s[1, 2] + 0.2 * s[1, 7], -0.005, 0.005), 0.0])
        sim.step(tau, np.full(3, MG), n_substeps=10)
    assert sim.model_invalid.tolist() == [True, False, False]
    # The flag stays until that robot is reset, and a masked reset clears only its rows.
    sim.step(np.zeros(3), np.full(3, MG))
    assert sim.model_invalid[0]
    sim.reset(rolling(), mask=np.array([True, False, False]))
    assert not sim.model_invalid.any()


def test_model_invalid_stays_clear_for_the_lqr_at_the_default_friction(agreement):
    _, _, _, _, batch_invalid = agreement
    assert not batch_invalid.any()


def test_link_stop_while_pressing_agrees_with_pybullet():
    s0 = rolling(theta=0.05, l=P.link_length_max)
    inputs = lqr_inputs(s0, f_in=P.f_in_max)
    ana, invalid = analytic_run(s0[None], inputs[None])
    bullet = bullet_run(s0, inputs)
    err = np.abs(ana[:, 0] - bullet).max(axis=0)
    assert err[0] <= 1e-4 and err[2] <= 1e-4 and err[4] <= 1e-6
    np.testing.assert_allclose(ana[:, 0, 4], P.link_length_max, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ana[:, 0, 9], 0.0, atol=1e-12)
    assert not invalid[0]


def test_link_driven_into_its_stop_agrees_with_pybullet():
    # Sliding out at 2 cm/s while leaning, it reaches the stop after ~0.2 s and stays there.
    s0 = rolling(theta=0.1, l=0.495, l_dot=0.02)
    inputs = np.tile((0.0, MG), (50, 1))
    ana, invalid = analytic_run(s0[None], inputs[None])
    bullet = bullet_run(s0, inputs)
    err = np.abs(ana[:, 0] - bullet).max(axis=0)
    for k, tol in TOL.items():
        assert err[k] <= tol
    assert ana[:, 0, 4].max() <= P.link_length_max
    assert ana[-1, 0, 4] == P.link_length_max and abs(ana[-1, 0, 9]) < 1e-12
    assert not invalid[0]


def test_lower_link_stop_and_theta_stop():
    sim = AnalyticSim(P, num_envs=2)
    sim.reset(np.array([rolling(l=0.26, l_dot=-0.3), rolling(theta=1.3, theta_dot=1.0)]))
    for _ in range(50):
        sim.step(np.zeros(2), np.array([0.0, MG]), n_substeps=10)
        s = sim.state()
        assert s[0, 4] >= P.link_length_min and abs(s[1, 2]) <= np.pi / 2
    assert s[0, 4] == P.link_length_min and s[0, 9] == pytest.approx(0.0, abs=1e-12)
    assert s[1, 2] == np.pi / 2 and s[1, 7] == pytest.approx(0.0, abs=1e-12)


def test_impulse_matches_pybullet_and_the_jacobian_formula():
    s0 = rolling(theta=0.1, l=0.4)
    impulses = [(0.03, 0.0), (0.02, 0.03)]
    # A few steps first: EWIPSim's first step after a reset drops the wheel onto its contact.
    pushed, free = AnalyticSim(P, num_envs=2), AnalyticSim(P, num_envs=2)
    for sim in (pushed, free):
        sim.reset(s0)
        sim.step(0.0, MG, n_substeps=5)
    before = free.state()
    pushed.apply_impulse_to_bob(np.array([p[0] for p in impulses]), np.array([p[1] for p in impulses]))
    for sim in (pushed, free):
        sim.step(0.0, MG)
    dv_ana = pushed.state()[:, [5, 7, 9]] - free.state()[:, [5, 7, 9]]
    eq = model.lagrangian_equations()
    for i, (px, pz) in enumerate(impulses):
        with EWIPSim(P) as a, EWIPSim(P) as b:
            for sim in (a, b):
                sim.reset(s0)
                sim.step(0.0, MG, n_substeps=5)
            a.apply_impulse_to_bob(px, pz)
            a.step(0.0, MG)
            b.step(0.0, MG)
            dv_bullet = a.state()[[5, 7, 9]] - b.state()[[5, 7, 9]]
        np.testing.assert_allclose(dv_ana[i], dv_bullet, atol=2e-3 * np.abs(dv_bullet).max())
        # Δq̇ = M(q)⁻¹ Jᵀ p at the state the push acts on.
        th, l = before[i, 2], before[i, 4]
        mass = np.asarray(eq["mass_matrix_fn"](0, th, l, 0, 0, 0, 0, 0, *model.param_values(P)), dtype=float)
        jac = np.array([[1.0, l * np.cos(th), np.sin(th)], [0.0, -l * np.sin(th), np.cos(th)]])
        np.testing.assert_allclose(dv_ana[i], np.linalg.solve(mass, jac.T @ [px, pz]), rtol=1e-9, atol=1e-12)


def test_a_large_push_breaks_rolling():
    sim = AnalyticSim(P, num_envs=2)
    sim.apply_impulse_to_bob(np.array([0.5, 0.01]))
    sim.step(0.0, MG)
    assert sim.model_invalid.tolist() == [True, False]


def test_reset_mask_state_copy_and_rolling_constraint():
    sim = AnalyticSim(P, num_envs=3)
    s = rolling(theta=0.1, x_dot=0.2)
    s[1], s[6], s[8] = 0.3, 1.0, 0.0  # off the ground: reset puts it back on, rolling
    out = sim.reset(s, mask=np.array([False, True, False]))
    assert out.shape == (3, 10) and out.dtype == np.float64
    np.testing.assert_array_equal(out[0], sim.rest_state())
    assert out[1, 1] == P.wheel_radius and out[1, 6] == 0.0 and out[1, 8] == pytest.approx(2.0)
    assert out[1, 2] == 0.1
    sim.reset(np.array([rolling(l=0.3), rolling(l=0.4)]), mask=np.array([True, False, True]))
    np.testing.assert_allclose(sim.state()[:, 4], [0.3, 0.375, 0.4])
    st = sim.state()
    st[:] = 0.0
    assert sim.state()[0, 1] == P.wheel_radius
    sim.step(0.0, MG, n_substeps=3)
    np.testing.assert_allclose(sim.time, 0.003)
    tau, f_in = sim.clip_action(np.array([1.0, -1.0, 0.1]), 10.0)
    np.testing.assert_array_equal(tau, [P.tau_max, -P.tau_max, 0.1])
    np.testing.assert_array_equal(f_in, [P.f_in_max] * 3)
    sim.close()


@pytest.mark.parametrize("num_envs", [0, -1, 1.5, True, "2"])
def test_bad_num_envs(num_envs):
    with pytest.raises(ValueError, match="num_envs"):
        AnalyticSim(P, num_envs=num_envs)


def test_bad_inputs_raise_value_error():
    sim = AnalyticSim(P, num_envs=2)
    with pytest.raises(ValueError, match=r"tau must be a scalar or have shape \(2,\)"):
        sim.step(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="f_in must be a scalar or have shape"):
        sim.step(np.zeros(2), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="tau must be finite"):
        sim.step(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="f_in must be finite"):
        sim.clip_action(0.0, np.inf)
    with pytest.raises(ValueError, match="n_substeps"):
        sim.step(0.0, 0.0, n_substeps=0)
    with pytest.raises(ValueError, match="states must have shape"):
        sim.reset(np.zeros((3, 10)))
    with pytest.raises(ValueError, match="states must be finite"):
        sim.reset(np.full(10, np.nan))
    with pytest.raises(ValueError, match="theta must lie in"):
        sim.reset(rolling(theta=2.0))
    with pytest.raises(ValueError, match="l must lie in"):
        sim.reset(rolling(l=0.6))
    with pytest.raises(ValueError, match="mask must be a bool array"):
        sim.reset(rolling(), mask=np.array([1, 0]))
    with pytest.raises(ValueError, match="impulse_x must be finite"):
        sim.apply_impulse_to_bob(np.nan)
    with pytest.raises(ValueError, match="impulse_z must be a scalar or have shape"):
        sim.apply_impulse_to_bob(0.0, np.zeros(5))
    with pytest.raises(ValueError, match="physics_dt"):
        AnalyticSim(P, physics_dt=0.0)
    # A failed call leaves the robots untouched.
    np.testing.assert_array_equal(sim.state(), np.tile(sim.rest_state(), (2, 1)))


# --------------------------------------------------------------- per-robot parameters
HEAVY_SLIPPERY = P.replace(bob_mass=1.2 * P.bob_mass, ground_friction=0.7 * P.ground_friction)


@pytest.mark.parametrize("s0", [rolling(theta=0.1, theta_dot=-0.2),
                                rolling(x_dot=0.2, theta=-0.15, l=0.30, l_dot=0.1)])
def test_per_robot_params_rows_match_single_sims_and_pybullet(s0):
    robots = [P, HEAVY_SLIPPERY]
    starts = np.array([s0, s0])
    inputs = np.array([lqr_inputs(s0, params=p) for p in robots])
    batch, batch_invalid = analytic_run(starts, inputs, robots)
    assert not batch_invalid.any()
    for i, p in enumerate(robots):
        single, _ = analytic_run(starts[i:i + 1], inputs[i:i + 1], [p])
        alone = AnalyticSim(p)  # the constant-folded path of a robot built with p
        alone.reset(s0)
        for u in inputs[i]:
            alone.step(*u, n_substeps=PHYS_PER_CONTROL)
        np.testing.assert_allclose(batch[:, i], single[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch[-1, i], alone.state()[0], rtol=0, atol=1e-12)
        err = np.abs(batch[:, i] - bullet_run(s0, inputs[i], p)).max(axis=0)
        for k, tol in TOL.items():
            assert err[k] <= tol, f"robot {i}: max |Δ{['x', 'z', 'θ', 'φ', 'l'][k]}| = {err[k]:.2e} > {tol}"
    # The robots really differ: the heavier bob needs other inputs and moves otherwise.
    assert np.abs(batch[:, 0] - batch[:, 1]).max() > 1e-3


def test_model_invalid_respects_per_robot_friction():
    s, u = rolling(), (0.35, MG)
    friction, normal = model.contact_forces(s, u, P)
    ratio = abs(friction) / normal  # needs 0.83 μ: rolls at μ, slips at 0.7 μ
    assert 0.7 * P.ground_friction < ratio < P.ground_friction
    sim = AnalyticSim(P, num_envs=3, physics_dt=1e-7)
    sim.set_params(1, P.replace(ground_friction=0.7 * P.ground_friction))
    sim.reset(s)
    sim.step(*u)
    assert sim.model_invalid.tolist() == [False, True, False]
    # Back to one shared robot: the same flags after a reset, and the same steps as a sim that never had another.
    sim.set_params(1, P)
    assert sim.robot_params == [P] * 3
    sim.reset(s)
    sim.step(*u)
    assert not sim.model_invalid.any()
    shared = AnalyticSim(P, num_envs=3, physics_dt=1e-7)
    shared.reset(s)
    shared.step(*u)
    np.testing.assert_array_equal(sim.state(), shared.state())


def test_per_robot_limits_and_wheel_radius():
    other = P.replace(tau_max=0.2, f_in_max=2.0, link_length_max=0.45, wheel_radius=0.12)
    sim = AnalyticSim(P, num_envs=2)
    sim.set_params([1], [other])
    assert sim.params == P and sim.params_of(0) == P and sim.params_of(1) == other
    tau, f_in = sim.clip_action(1.0, -10.0)
    np.testing.assert_array_equal(tau, [P.tau_max, 0.2])
    np.testing.assert_array_equal(f_in, [-P.f_in_max, -2.0])
    with pytest.raises(ValueError, match=r"l must lie in \[0.25, 0.45\] m \(robot 1\)"):
        sim.reset(rolling(l=0.48))
    s0 = rolling(x_dot=0.1, theta=0.05, l=0.44, l_dot=0.05)
    out = sim.reset(s0)
    assert out[:, 1].tolist() == [P.wheel_radius, 0.12]
    np.testing.assert_allclose(out[:, 8], [0.1 / P.wheel_radius, 0.1 / 0.12])
    single = AnalyticSim(other)
    single.reset(s0)
    for _ in range(30):
        sim.step(0.0, P.f_in_max, n_substeps=10)  # both push the bob out: robot 1 onto its own upper stop
        single.step(0.0, P.f_in_max, n_substeps=10)
    np.testing.assert_allclose(sim.state()[1], single.state()[0], rtol=0, atol=1e-12)
    assert sim.state()[1, 4] == 0.45 and sim.state()[0, 4] > 0.45


def test_set_params_keeps_the_state_and_several_at_once():
    sim = AnalyticSim(P, num_envs=3)
    sim.reset(rolling(x_dot=0.1, theta=0.1, l=0.48))
    sim.step(0.0, MG, n_substeps=20)
    before = sim.state()
    small = P.replace(wheel_radius=0.08, link_length_max=0.45, rod_length=0.45)
    sim.set_params([0, 2], small)
    after = sim.state()
    # x, θ, φ and the rates stay; z and φ̇ follow the new wheel, l goes into the new range.
    np.testing.assert_allclose(after[:, [0, 2, 3, 5, 7, 9]], before[:, [0, 2, 3, 5, 7, 9]], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(after[1], before[1])
    assert after[:, 1].tolist() == [0.08, P.wheel_radius, 0.08] and after[[0, 2], 4].tolist() == [0.45, 0.45]
    sim.set_params(np.array([1, 0]), [small, P])
    assert sim.robot_params == [P, small, small]


def test_set_params_bad_inputs():
    sim = AnalyticSim(P, num_envs=2)
    with pytest.raises(ValueError, match=r"robot index 2 out of range for 2 robots"):
        sim.set_params(2, P)
    with pytest.raises(ValueError, match=r"robot index -1 out of range"):
        sim.set_params(-1, P)
    with pytest.raises(ValueError, match=r"robot index 5 out of range"):
        sim.params_of(5)
    with pytest.raises(TypeError, match="robot index must be an int"):
        sim.set_params(1.0, P)
    with pytest.raises(TypeError, match="robot index must be an int"):
        sim.set_params("1", P)
    with pytest.raises(TypeError, match="params must be an EWIPParams, got dict"):
        sim.set_params(0, {"bob_mass": 0.1})
    with pytest.raises(TypeError, match="params must be an EWIPParams, got NoneType"):
        sim.set_params([0, 1], [P, None])
    with pytest.raises(ValueError, match="one per index"):
        sim.set_params([0, 1], [P])
    # A failed call changes nothing.
    assert sim.robot_params == [P, P]
