import numpy as np
import pytest

from ewip_bullet import EWIPParams
from ewip_bullet.robots.ewip import model
from ewip_bullet.robots.ewip.agreement import TOLERANCE, default_cases, run_case


@pytest.fixture(scope="module")
def agreement():
    cases = default_cases()
    return {dt: [run_case(c, dt) for c in cases] for dt in (1e-3, 5e-4)}


def test_cases_cover_the_required_conditions():
    cases = default_cases()
    assert len(cases) >= 5
    assert max(abs(c.state0[2]) for c in cases) == pytest.approx(0.3)
    assert all(c.state0[7] != 0 and c.state0[9] != 0 for c in cases)  # non-zero theta_dot and l_dot
    assert len({c.state0[4] for c in cases}) >= 4  # several link lengths
    assert any(len(c.inputs) == 1 for c in cases) and any(len(c.inputs) > 1 for c in cases)
    assert all(c.duration == pytest.approx(0.5) for c in cases)


def test_pybullet_agrees_with_the_analytic_model_at_1khz(agreement):
    for r in agreement[1e-3]:
        assert r.friction_ratio < 1.0, f"{r.case.name} leaves the friction cone"
        for name, bound in TOLERANCE.items():
            assert r.max_error(name) <= bound, f"{r.case.name}: max |Δ{name}| = {r.max_error(name):.2e} > {bound}"


def test_agreement_improves_when_the_physics_step_shrinks(agreement):
    for coarse, fine in zip(agreement[1e-3], agreement[5e-4]):
        for name in ("x", "theta"):
            assert fine.max_error(name) < 0.75 * coarse.max_error(name), (coarse.case.name, name)


def test_linearize_matches_finite_differences_of_derivatives():
    p = EWIPParams()
    for l0 in (0.25, 0.375, 0.5):
        A, B = model.linearize(p, l0)
        s0 = np.zeros(10)
        s0[1], s0[4] = p.wheel_radius, l0
        u0 = model.equilibrium_action(p)
        assert np.allclose(model.derivatives(s0, u0, p), 0.0, atol=1e-12)  # it is an equilibrium
        h = 1e-6
        A_fd = np.column_stack([(model.derivatives(s0 + h * e, u0, p) - model.derivatives(s0 - h * e, u0, p)) / (2 * h)
                                for e in np.eye(10)])
        B_fd = np.column_stack([(model.derivatives(s0, u0 + h * e, p) - model.derivatives(s0, u0 - h * e, p)) / (2 * h)
                                for e in np.eye(2)])
        assert np.allclose(A, A_fd, atol=1e-6), np.abs(A - A_fd).max()
        assert np.allclose(B, B_fd, atol=1e-6), np.abs(B - B_fd).max()


def test_upright_is_unstable_and_the_link_is_a_double_integrator():
    A, B = model.linearize(EWIPParams())
    assert A[7, 2] > 0  # gravity tips the pendulum further
    assert B[7, 0] < 0 < B[5, 0]  # +tau rolls forward and tips the pendulum back
    assert B[9, 1] == pytest.approx(1 / 0.125)  # l'' = F_in / m_p about the rest


def test_energy_is_conserved_without_inputs_beyond_gravity_on_the_link():
    # With tau = 0 and F_in = 0 the only forces are conservative: total energy stays put.
    p = EWIPParams()
    s0 = np.array([0.0, p.wheel_radius, 0.2, 0.0, 0.3, 0.1, 0.0, 0.5, 1.0, 0.2])
    t, traj = model.simulate(s0, (0.0, 0.0), 0.2, p, t_eval=np.linspace(0, 0.2, 21))
    eq = model.lagrangian_equations()
    # Energy = T + V with T from the mass matrix.
    energies = []
    for s in traj:
        args = (s[0], s[2], s[4], s[5], s[7], s[9], 0.0, 0.0, *model.param_values(p))
        M = np.asarray(eq["mass_matrix_fn"](*args), dtype=float)
        qd = s[[5, 7, 9]]
        T = 0.5 * qd @ M @ qd
        V = p.gravity * (p.bob_mass * s[4] * np.cos(s[2]) + p.rod_mass * p.rod_length / 2 * np.cos(s[2]))
        energies.append(T + V)
    assert np.ptp(energies) < 1e-8


def test_contact_forces_at_rest_carry_the_weight():
    p = EWIPParams()
    s0 = np.zeros(10)
    s0[1], s0[4] = p.wheel_radius, p.link_length_nominal
    friction, normal = model.contact_forces(s0, model.equilibrium_action(p), p)
    assert friction == pytest.approx(0.0, abs=1e-12)
    assert normal == pytest.approx(p.total_mass * p.gravity)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="shape"):
        model.derivatives(np.zeros(9), (0, 0))
    with pytest.raises(ValueError, match="finite"):
        model.derivatives(np.full(10, np.nan), (0, 0))
    with pytest.raises(ValueError, match="l0"):
        model.linearize(EWIPParams(), 0.9)


def test_simulate_follows_a_smooth_input_without_breakpoints():
    p = EWIPParams()
    s0 = np.zeros(10)
    s0[1], s0[4] = p.wheel_radius, p.link_length_nominal
    mg = p.bob_mass * p.gravity
    # F_in − m_p g ramps as 0.1 t: l'' = 0.8 t, so l(t) = l0 + 0.8 t³ / 6 exactly.
    _, traj = model.simulate(s0, lambda t: (0.0, mg + 0.1 * t), 0.5, p, t_eval=np.array([0.0, 0.5]))
    assert traj[-1, 4] == pytest.approx(p.link_length_nominal + 0.8 * 0.5**3 / 6, abs=1e-9)
