"""Analytic E-WIP dynamics, derived symbolically from the paper's Lagrangian.

The paper's kinetic and potential energy (eq. 1–4) are extended with the rod
(mass ``rod_mass`` and inertia about its centre) and the bob's own rotational
inertia, and the wheel rolls without slip on flat ground, so that

    z = R_w,   x = R_w φ.

That leaves three degrees of freedom, q = (x, θ, l). The generalised forces follow
from the virtual work of the inputs: the motor puts +τ on the wheel and −τ on the
pendulum, so δW = τ δφ − τ δθ + F_in δl = (τ/R_w) δx − τ δθ + F_in δl; the ground's
friction and normal force do no work while the wheel rolls. Lagrange's equations
then give M(q) q̈ = f(q, q̇, u); see ``docs/model.md`` for the derivation and where
the paper's printed eq. 10–14 differ.

All functions take and return the package's 10-state order
``(x, z, θ, φ, l, ẋ, ż, θ̇, φ̇, l̇)`` and the action ``(tau, f_in)``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, Sequence

import numpy as np
import sympy as sp

from .params import EWIPParams

__all__ = [
    "derivatives", "linearize", "reduced_linearization", "REDUCED_INDICES", "equilibrium_action",
    "contact_forces", "simulate", "lagrangian_equations",
]

#: Indices of the reduced state (x, θ, l, ẋ, θ̇, l̇) in the 10-state. Rolling fixes z and
#: ties φ to x, so those directions of the 10-state model are uncontrollable and redundant.
REDUCED_INDICES = (0, 2, 4, 5, 7, 9)


@lru_cache(maxsize=1)
def lagrangian_equations() -> dict:
    """Derive the equations of motion once; returns the sympy objects and compiled functions.

    Keys: ``symbols`` (dict of sympy symbols), ``mass_matrix`` M(q) (3×3),
    ``forcing`` f(q, q̇, u) (3,), both in q = (x, θ, l), and their lambdified
    ``mass_matrix_fn`` / ``forcing_fn`` taking ``(q, qd, u, p)`` as flat arguments.
    """
    t = sp.Symbol("t")
    m_w, m_r, m_p, R, I_w, I_r, I_p, L, g = sp.symbols("m_w m_r m_p R_w I_w I_r I_p L_r g", positive=True)
    tau, f_in = sp.symbols("tau F_in", real=True)
    x, th, l = (sp.Function(n)(t) for n in ("x", "theta", "l"))
    z = R  # rolling on flat ground
    phi = x / R

    def speed2(px, pz):
        return sp.diff(px, t) ** 2 + sp.diff(pz, t) ** 2

    x_r, z_r = x + L / 2 * sp.sin(th), z + L / 2 * sp.cos(th)  # rod centre
    x_p, z_p = x + l * sp.sin(th), z + l * sp.cos(th)  # bob centre (eq. 3–4)
    kinetic = (
        sp.Rational(1, 2) * m_w * speed2(x, z) + sp.Rational(1, 2) * I_w * sp.diff(phi, t) ** 2  # eq. 1, wheel
        + sp.Rational(1, 2) * m_p * speed2(x_p, z_p)  # eq. 1, bob
        + sp.Rational(1, 2) * m_r * speed2(x_r, z_r)  # rod (not in the paper)
        + sp.Rational(1, 2) * (I_r + I_p) * sp.diff(th, t) ** 2  # rod and bob rotating with θ
    )
    potential = g * (m_w * z + m_p * z_p + m_r * z_r)  # eq. 2 plus the rod
    lagrangian = kinetic - potential

    q = [x, th, l]
    generalised_force = [tau / R, -tau, f_in]
    qd_s = sp.symbols("x_dot theta_dot l_dot", real=True)
    qdd_s = sp.symbols("x_ddot theta_ddot l_ddot", real=True)
    q_s = sp.symbols("x theta l", real=True)

    def to_symbols(expr):
        for qi, qdi, qddi in zip(q, qd_s, qdd_s):
            expr = expr.subs(sp.diff(qi, t, 2), qddi).subs(sp.diff(qi, t), qdi)
        for qi, qsi in zip(q, q_s):
            expr = expr.subs(qi, qsi)
        return expr

    residuals = []
    for qi, Qi in zip(q, generalised_force):
        lhs = sp.diff(sp.diff(lagrangian, sp.diff(qi, t)), t) - sp.diff(lagrangian, qi)
        residuals.append(sp.expand(to_symbols(lhs) - Qi))
    residuals = sp.Matrix(residuals)
    mass_matrix = sp.simplify(residuals.jacobian(qdd_s))
    forcing = sp.simplify(-(residuals.subs({a: 0 for a in qdd_s})))

    param_syms = (m_w, m_r, m_p, R, I_w, I_r, I_p, L, g)
    args = (*q_s, *qd_s, tau, f_in, *param_syms)
    return {
        "symbols": dict(zip(("x", "theta", "l", "x_dot", "theta_dot", "l_dot", "tau", "f_in",
                              "m_w", "m_r", "m_p", "R_w", "I_w", "I_r", "I_p", "L_r", "g"), args)),
        "args": args,
        "lagrangian": lagrangian,
        "mass_matrix": mass_matrix,
        "forcing": forcing,
        "mass_matrix_fn": sp.lambdify(args, mass_matrix, "numpy"),
        "forcing_fn": sp.lambdify(args, forcing, "numpy"),
        "forcing_jacobian_fn": sp.lambdify(args, forcing.jacobian([*q_s, *qd_s, tau, f_in]), "numpy"),
    }


def param_values(p: EWIPParams) -> tuple[float, ...]:
    """The nine model parameters ``(m_w, m_r, m_p, R_w, I_w, I_r, I_p, L_r, g)``: the trailing arguments of the
    functions :func:`equations` compiles (``mass_matrix_fn(*q, *q̇, tau, f_in, *param_values(p))``)."""
    return (p.wheel_mass, p.rod_mass, p.bob_mass, p.wheel_radius, p.wheel_inertia, p.rod_inertia,
            p.bob_inertia, p.rod_length, p.gravity)




def _check(state: Sequence[float], action: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(state, dtype=float)
    u = np.asarray(action, dtype=float)
    if s.shape != (10,):
        raise ValueError(f"state must have shape (10,), got {s.shape}")
    if u.shape != (2,):
        raise ValueError(f"action must have shape (2,) as (tau, f_in), got {u.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(u))):
        raise ValueError("state and action must be finite")
    return s, u


def _accelerations(s: np.ndarray, u: np.ndarray, pv: tuple[float, ...]) -> np.ndarray:
    eq = lagrangian_equations()
    args = (s[0], s[2], s[4], s[5], s[7], s[9], u[0], u[1], *pv)
    mass = np.asarray(eq["mass_matrix_fn"](*args), dtype=float)
    forcing = np.asarray(eq["forcing_fn"](*args), dtype=float).reshape(3)
    return np.linalg.solve(mass, forcing)  # (x_ddot, theta_ddot, l_ddot)


def derivatives(state: Sequence[float], action: Sequence[float], params: EWIPParams = EWIPParams()) -> np.ndarray:
    """State derivative d(state)/dt for the rolling robot, in the 10-state order.

    ``action`` is ``(tau, f_in)`` in N·m and N, used as given (no clipping). The
    rolling constraint fixes z̈ = 0 and φ̈ = ẍ / R_w; the position rates are the
    state's own velocities.
    """
    s, u = _check(state, action)
    x_dd, th_dd, l_dd = _accelerations(s, u, param_values(params))
    return np.array([s[5], s[6], s[7], s[8], s[9], x_dd, 0.0, th_dd, x_dd / params.wheel_radius, l_dd])


def contact_forces(state: Sequence[float], action: Sequence[float], params: EWIPParams = EWIPParams()) -> tuple[float, float]:
    """Ground force on the wheel that rolling requires: ``(friction_x, normal)`` [N].

    From Newton's law for the whole robot: the ground supplies the total momentum
    rate less gravity. Rolling holds while |friction_x| ≤ μ · normal and normal > 0.
    """
    s, u = _check(state, action)
    p = params
    x_dd, th_dd, l_dd = _accelerations(s, u, param_values(p))
    th, l, th_d, l_d = s[2], s[4], s[7], s[9]
    sin, cos = np.sin(th), np.cos(th)

    def point_acc(r: float, r_d: float, r_dd: float) -> tuple[float, float]:
        # Acceleration of a point at distance r along the link, for x = x + r sinθ, z = R + r cosθ.
        ax = x_dd + r_dd * sin + 2 * r_d * th_d * cos + r * (th_dd * cos - th_d**2 * sin)
        az = r_dd * cos - 2 * r_d * th_d * sin - r * (th_dd * sin + th_d**2 * cos)
        return ax, az

    ax_r, az_r = point_acc(p.rod_length / 2, 0.0, 0.0)
    ax_p, az_p = point_acc(l, l_d, l_dd)
    friction = p.wheel_mass * x_dd + p.rod_mass * ax_r + p.bob_mass * ax_p
    normal = p.rod_mass * az_r + p.bob_mass * az_p + p.total_mass * p.gravity
    return float(friction), float(normal)


def equilibrium_action(params: EWIPParams = EWIPParams()) -> np.ndarray:
    """The input that holds the upright rest: no torque, F_in carrying the bob's weight."""
    return np.array([0.0, params.bob_mass * params.gravity])


def linearize(params: EWIPParams = EWIPParams(), l0: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``(A, B)`` about the upright rest at link length ``l0``.

    The linearisation point is the 10-state ``(0, R_w, 0, 0, l0, 0, …, 0)`` with the
    equilibrium input :func:`equilibrium_action`; the model is
    d(δs)/dt = A δs + B δu in the 10-state and ``(tau, f_in)`` deviations.
    ``l0`` defaults to ``params.link_length_nominal``.
    """
    l0 = params.link_length_nominal if l0 is None else float(l0)
    if not (np.isfinite(l0) and params.link_length_min <= l0 <= params.link_length_max):
        raise ValueError(
            f"l0 must lie in [{params.link_length_min}, {params.link_length_max}] m, got {l0!r}"
        )
    eq = lagrangian_equations()
    u0 = equilibrium_action(params)
    pv = param_values(params)
    args = (0.0, 0.0, l0, 0.0, 0.0, 0.0, u0[0], u0[1], *pv)
    mass = np.asarray(eq["mass_matrix_fn"](*args), dtype=float)
    # At rest the accelerations vanish, so d(q̈) = M⁻¹ d f (the M-derivative term drops out).
    jac = np.linalg.solve(mass, np.asarray(eq["forcing_jacobian_fn"](*args), dtype=float))  # 3 × 8
    # Reduced variables (x, θ, l, ẋ, θ̇, l̇, τ, F_in) → 10-state indices.
    pos_idx, vel_idx = [0, 2, 4], [5, 7, 9]
    A = np.zeros((10, 10))
    B = np.zeros((10, 2))
    for k in range(5):
        A[k, k + 5] = 1.0
    rows = {5: 0, 7: 1, 9: 2}
    for row, j in rows.items():
        A[row, pos_idx] = jac[j, 0:3]
        A[row, vel_idx] = jac[j, 3:6]
        B[row, :] = jac[j, 6:8]
    A[8, :] = A[5, :] / params.wheel_radius
    B[8, :] = B[5, :] / params.wheel_radius
    return A, B


def reduced_linearization(params: EWIPParams = EWIPParams(), l0: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`linearize` restricted to the reduced state :data:`REDUCED_INDICES`: ``(A, B)`` 6×6, 6×2."""
    A, B = linearize(params, l0)
    idx = list(REDUCED_INDICES)
    return A[np.ix_(idx, idx)], B[idx]


def simulate(
    state0: Sequence[float],
    action_fn: Callable[[float], Sequence[float]] | Sequence[float],
    duration: float,
    params: EWIPParams = EWIPParams(),
    t_eval: np.ndarray | None = None,
    breakpoints: Sequence[float] = (),
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the model from ``state0`` for ``duration`` s; returns ``(t, states)``.

    ``action_fn(t)`` gives ``(tau, f_in)``, or pass a constant pair. For
    piecewise-constant inputs give the switching times in ``breakpoints``: the
    integrator restarts there instead of stepping across a discontinuity, and
    ``action_fn`` is then read once per segment. Without breakpoints a callable is
    evaluated at every right-hand-side call (for smooth inputs).
    """
    from scipy.integrate import solve_ivp  # only simulate() integrates: seconds off every import of the model

    s0, _ = _check(state0, (0.0, 0.0))
    if callable(action_fn):
        fn = action_fn
    else:
        const = np.asarray(action_fn, dtype=float)
        fn = lambda _t: const  # noqa: E731
    edges = sorted({0.0, float(duration), *[b for b in breakpoints if 0.0 < b < duration]})
    if t_eval is None:
        t_eval = np.linspace(0.0, duration, 501)
    t_eval = np.asarray(t_eval, dtype=float)
    out = np.full((len(t_eval), 10), np.nan)
    s = s0
    piecewise = callable(action_fn) and len(edges) > 2
    for a, b in zip(edges[:-1], edges[1:]):
        if piecewise or not callable(action_fn):
            u = np.asarray(fn(0.5 * (a + b)), dtype=float)  # constant on (a, b)
            rhs = lambda _t, y, _u=u: derivatives(y, _u, params)  # noqa: E731
        else:
            rhs = lambda t_, y: derivatives(y, fn(t_), params)  # noqa: E731
        sol = solve_ivp(rhs, (a, b), s, dense_output=True, rtol=rtol, atol=atol, method="DOP853")
        if not sol.success:
            raise RuntimeError(f"model integration failed: {sol.message}")
        mask = (t_eval >= a) & (t_eval <= b)
        out[mask] = sol.sol(t_eval[mask]).T
        s = sol.y[:, -1]
    return t_eval, out
