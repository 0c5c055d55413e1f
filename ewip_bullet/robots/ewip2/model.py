"""The two-wheeled robot's analytic dynamics, by Kane's method (``sympy.physics.mechanics``).

The robot is :mod:`.urdf`'s: the body (the two bobs), two legs (the planar rods) sliding along the body's −z at
±track/2, a wheel at each leg's end. Both wheels stay on flat ground, so two holonomic constraints are built into
the coordinates: the wheel centres are at height R, which fixes

    z = R   and   tan(roll) = (l_l − l_r) / track_width.

Coordinates q = ``(x, y, psi, theta, alpha_l, alpha_r, l_l, l_r)``: the wheel centres' midpoint, yaw, pitch, the
wheel joints' angles (α = φ − θ, what an encoder reads) and the legs. Speeds u, in Kane's order of independent then
dependent, = ``(v, omega, theta_dot, l_l_dot, l_r_dot, alpha_l_dot, alpha_r_dot, v_lat)``: the midpoint's speed along
the heading, the yaw rate ψ̇, then the wheel joints' rates and the midpoint's sideways speed, which the rolling
constraints fix. Those nonholonomic constraints are:

* each wheel rolls without slip along the heading: its material point at the contact (right below its centre, the
  wheel being a sphere, as in the URDF) has no velocity along the heading — two constraints;
* no sideways slip: the mean of the two contact points' sideways velocities is zero — one constraint.

That leaves five degrees of freedom (θ, the two wheels, the two legs). The sideways constraint is on the mean, not
on each wheel: with both wheels down and the body rolled, the contacts are ``track / cos(roll)`` apart, so while the
leg difference changes they must scrub sideways, at equal and opposite rates. Sliding friction resists that scrub: a
force on each contact against its slip, μ · N with μ the ground's friction and N half the weight (only the two loads'
sum acts through the mean constraint; their vertical accelerations are neglected), its sign smoothed over
:data:`SCRUB_SPEED_SCALE`. Straight and turning motion (equal legs) never scrubs. See :data:`VALIDITY`.

Inputs ``(tau_l, tau_r, f_in_l, f_in_r)`` as in :mod:`.sim`: each motor torque between its wheel and the body, each
leg force between its leg and the body along the leg (a force pair on the leg's axis, so it does work only through
l). With equal legs and equal inputs the model is the planar model (``ewip_bullet.robots.ewip.model``) of one side, exactly.

:func:`backend` generates ``d(q, u)/dt`` for numpy or JAX from the one derivation; :func:`linearize` gives the model
about upright at any height, for the controllers.

States in and out are :mod:`.sim`'s 20-state; :func:`to_coordinates` refuses one the model cannot hold (a wheel off
the ground, a roll the legs do not give, a wheel slipping) naming what is wrong.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Callable, Sequence

import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

from .params import EWIP2Params
from .sim import STATE_DIM

__all__ = ["equations", "compiled", "param_values", "incline_gravity", "GRAVITY_INDEX", "scrub_limit", "to_coordinates", "from_coordinates", "state_of",
           "coordinate_rates", "rolling_state", "derivatives", "simulate",
           "equilibrium_action", "linearize", "backend", "BACKENDS", "Q_NAMES", "U_NAMES", "LINEAR_STATE_NAMES", "VALIDITY"]

Q_NAMES = ("x", "y", "psi", "theta", "alpha_l", "alpha_r", "l_l", "l_r")
U_NAMES = ("v", "omega", "theta_dot", "l_l_dot", "l_r_dot", "alpha_l_dot", "alpha_r_dot", "v_lat")
_N_INDEPENDENT = 5
#: The state of :func:`linearize`: the coordinates and the independent speeds (the dependent ones follow from them).
LINEAR_STATE_NAMES = Q_NAMES + U_NAMES[:_N_INDEPENDENT]

#: Where the model holds, in words (the module docstring says why).
VALIDITY = ("both wheels on the ground without slip; exact for equal legs (straight motion, turning); while the leg "
            "difference changes under roll the wheels scrub sideways against friction, modelled with static normal "
            "loads, which holds to about 0.06 rad of roll (beyond, the more loaded wheel sticks and only the "
            "lighter slides)")

#: The fraction of Coulomb's sliding friction (the ground's μ times each wheel's normal load) that resists the wheels'
#: sideways scrub: 1, the law itself (PyBullet's contact measures so: 0.6 N/N while the legs part under roll); 0 lets
#: the scrub slide freely.
SCRUB_FRICTION = 1.0
#: Scrub speed [m/s] over which the friction's sign is smoothed (tanh): well under the speeds of a leg difference
#: changing under roll (1e-4 m/s at 0.01 rad and 0.1 rad/s), so that it slides as Coulomb's law, yet integrable.
SCRUB_SPEED_SCALE = 1e-5

#: Largest mismatch [m, rad, m/s, rad/s] :func:`to_coordinates` accepts between a state and the constraints.
CONSTRAINT_TOLERANCE = 1e-9


@lru_cache(maxsize=1)
def equations() -> dict:
    """Derive the equations of motion once; returns the sympy objects and their compiled functions.

    Keys: ``kane`` (the ``KanesMethod``), ``q``, ``u`` (its dynamic symbols, u in Kane's order), ``params`` (the
    constants' symbols, in :func:`param_values`'s order), ``inputs``; compiled ``mass_full(q, u, p)`` (16×16),
    ``forcing_full(q, u, a, p, f_scrub)`` (16×1): ``mass_full · d(q, u)/dt = forcing_full``; their speeds' rows
    ``mass_speeds`` (8×8) and ``forcing_speeds`` (8×1), as the full matrix is block-diagonal with the identity for
    the coordinates; ``scrub_speed(q, u, p)`` and ``scrub_direction(q, p)`` (8×1, the speeds' forcing's
    coefficient of ``f_scrub``: it is linear in it);
    ``constraints(q, u, p)`` (3×1, zero on admissible motion) and ``constraint_matrix(q, p)`` (3×8, its coefficients
    on u: it is linear in u). Those of ``sources`` are also generated for JAX (:func:`backend`).

    One function of ~110 lines on purpose: the derivation is one chain of sympy objects (symbols, frames, points,
    bodies, loads, constraints) built in order and read top to bottom, as a derivation on paper is; split, each
    part would take and return a dozen of them.
    """
    t = me.dynamicsymbols._t
    q = me.dynamicsymbols(" ".join(Q_NAMES))
    u = me.dynamicsymbols(" ".join(U_NAMES))
    x, y, psi, theta, alpha_l, alpha_r, l_l, l_r = q
    v, omega, theta_dot, l_l_dot, l_r_dot, alpha_l_dot, alpha_r_dot, v_lat = u
    # g is gravity's component into the ground; g_x, g_y its components along the ground (zero on level ground;
    # on an incline, in the incline's own frame N, they carry the slope: :func:`param_values`).
    consts = (*sp.symbols("m_b m_r m_w R I_w I_wd I_b I_r I_ra L w g", positive=True), *sp.symbols("g_x g_y", real=True))
    m_b, m_r, m_w, R, I_w, I_wd, I_b, I_r, I_ra, L, w, g, g_x, g_y = consts
    inputs = sp.symbols("tau_l tau_r f_in_l f_in_r", real=True)
    scrub_force = sp.Symbol("f_scrub", real=True)

    kinematics = [x.diff(t) - (v * sp.cos(psi) - v_lat * sp.sin(psi)), y.diff(t) - (v * sp.sin(psi) + v_lat * sp.cos(psi)),
                  psi.diff(t) - omega, theta.diff(t) - theta_dot, alpha_l.diff(t) - alpha_l_dot,
                  alpha_r.diff(t) - alpha_r_dot, l_l.diff(t) - l_l_dot, l_r.diff(t) - l_r_dot]
    qdot = sp.solve(kinematics, [qi.diff(t) for qi in q], dict=True)[0]

    # Frames: yaw, then pitch, then the roll both wheels on the ground give (Rz·Ry·Rx, as sim.py's).
    roll = sp.atan((l_l - l_r) / w)
    N = me.ReferenceFrame("N")
    gravity = g_x * N.x + g_y * N.y - g * N.z   # per unit mass
    A = N.orientnew("A", "Axis", [psi, N.z])
    A.set_ang_vel(N, omega * N.z)
    P = A.orientnew("P", "Axis", [theta, A.y])
    P.set_ang_vel(A, theta_dot * A.y)
    B = P.orientnew("B", "Axis", [roll, P.x])
    B.set_ang_vel(P, roll.diff(t).subs(qdot) * P.x)

    origin = me.Point("O")
    origin.set_vel(N, 0)
    mid = origin.locatenew("M", x * N.x + y * N.y + R * N.z)
    mid.set_vel(N, v * A.x + v_lat * A.y)

    def attach(name: str, base: me.Point, offset: me.Vector) -> me.Point:
        # A point at base + offset, offset given in the body frame B (its length may change with the legs).
        point = base.locatenew(name, offset)
        point.set_vel(N, base.vel(N) + offset.dt(B).subs(qdot) + B.ang_vel_in(N).cross(offset))
        return point

    mean_leg = (l_l + l_r) / 2
    centre = attach("body", mid, mean_leg * B.z)
    bodies = [me.RigidBody("body", centre, B, 2 * m_b,
                           (me.inertia(B, 2 * (I_b + m_b * w**2 / 4), 2 * I_b, 2 * (I_b + m_b * w**2 / 4)), centre))]
    loads = [(centre, 2 * m_b * gravity)]
    contact_velocity = []
    sides = (("l", 1, l_l, alpha_l, alpha_l_dot, inputs[0], inputs[2]),
             ("r", -1, l_r, alpha_r, alpha_r_dot, inputs[1], inputs[3]))
    for side, sign, leg, alpha, alpha_dot, tau, f_in in sides:
        wheel_centre = attach(f"wheel_{side}", mid, sign * w / 2 * B.y + (mean_leg - leg) * B.z)
        rod_centre = attach(f"rod_{side}", wheel_centre, L / 2 * B.z)
        joint = attach(f"joint_{side}", centre, sign * w / 2 * B.y)  # on the leg's axis, where the leg slides
        W = B.orientnew(f"W_{side}", "Axis", [alpha, B.y])
        W.set_ang_vel(B, alpha_dot * B.y)
        bodies += [me.RigidBody(f"rod_{side}", rod_centre, B, m_r, (me.inertia(B, I_r, I_r, I_ra), rod_centre)),
                   me.RigidBody(f"wheel_{side}", wheel_centre, W, m_w, (me.inertia(W, I_wd, I_w, I_wd), wheel_centre))]
        loads += [(rod_centre, m_r * gravity), (wheel_centre, m_w * gravity),
                  (W, tau * B.y), (B, -tau * B.y),            # the motor between wheel and body
                  (rod_centre, -f_in * B.z), (joint, f_in * B.z)]  # the leg force, > 0 extending
        contact = wheel_centre.locatenew(f"contact_{side}", -R * N.z)  # the wheel's material point on the ground
        contact.set_vel(N, wheel_centre.vel(N) + W.ang_vel_in(N).cross(-R * N.z))
        contact_velocity.append(contact.vel(N))
        # The ground's friction against the scrub: f_scrub on the left contact against its sideways slip, the
        # same on the right against its opposite one (the mean constraint takes any net sideways force).
        loads.append((contact, -sign * scrub_force * A.y))
    constraints = [contact_velocity[0].dot(A.x), contact_velocity[1].dot(A.x),
                   (contact_velocity[0] + contact_velocity[1]).dot(A.y) / 2]
    scrub_speed = (contact_velocity[0] - contact_velocity[1]).dot(A.y) / 2  # the left contact's, the right's negated

    kane = me.KanesMethod(N, q_ind=q, u_ind=u[:_N_INDEPENDENT], u_dependent=u[_N_INDEPENDENT:],
                          kd_eqs=kinematics, velocity_constraints=constraints)
    kane.kanes_equations(bodies, loads)
    if list(kane.u) != list(u):
        raise RuntimeError(f"KanesMethod ordered the speeds {kane.u}, not {u}")

    q_s, u_s = sp.symbols(" ".join(Q_NAMES)), sp.symbols(" ".join(U_NAMES))
    plain = dict(zip([*q, *u], [*q_s, *u_s]))
    constraint_vector = me.msubs(sp.Matrix(constraints), plain)
    # The one source of every backend (:func:`backend`): the dynamics as plain-symbol expressions and their arguments.
    forcing = me.msubs(kane.forcing_full, plain)
    sources = {
        "mass_full": ([q_s, u_s, consts], me.msubs(kane.mass_matrix_full, plain)),
        "forcing_full": ([q_s, u_s, inputs, consts, scrub_force], forcing),
        "scrub_speed": ([q_s, u_s, consts], me.msubs(scrub_speed, plain)),
        # The speeds' rows alone (the full matrix is block-diagonal, the coordinates' block the identity) and the
        # forcing's coefficient of the scrub force (it is linear in it), for an implicit step (:mod:`.analytic`).
        "mass_speeds": ([q_s, u_s, consts], me.msubs(kane.mass_matrix_full, plain)[8:, 8:]),
        "forcing_speeds": ([q_s, u_s, inputs, consts, scrub_force], forcing[8:, :]),
        "scrub_direction": ([q_s, consts], forcing[8:, :].diff(scrub_force)),
        "constraint_matrix": ([q_s, consts], constraint_vector.jacobian(u_s)),
    }
    compile_ = lambda args, expr: sp.lambdify(args, expr, "numpy", cse=True)  # noqa: E731
    return {
        "kane": kane, "q": q, "u": u, "params": consts, "inputs": inputs, "scrub_force": scrub_force,
        "sources": sources,
        **{name: compile_(*source) for name, source in sources.items()},
        "constraints": compile_([q_s, u_s, consts], constraint_vector),
    }


BACKENDS = ("numpy", "jax")


@lru_cache(maxsize=len(BACKENDS))
def compiled(module: str) -> dict[str, Callable]:
    """The derivation's ``sources`` compiled for ``module`` (``"numpy"`` or ``"jax"``), once per process."""
    eq = equations()
    if module == "numpy":
        return {name: eq[name] for name in eq["sources"]}  # compiled with the derivation already
    return {name: sp.lambdify(*source, module, cse=True) for name, source in eq["sources"].items()}


def backend(module: str = "numpy", params: EWIP2Params = EWIP2Params(),
            scrub_friction: float = SCRUB_FRICTION) -> Callable:
    """``rates(y, action)``: ``d(q, u)/dt`` of ``y = (q, u)`` (16 entries, this module's orders) for the robot
    ``params``, generated for ``module`` (``"numpy"`` or ``"jax"``) from the one derivation (:func:`equations`).

    The function is pure: with ``"jax"`` it takes and gives ``jax.numpy`` arrays and can be jitted, vmapped and
    differentiated (enable x64 for float64). It checks nothing (no constraint, no clipping): :func:`derivatives`
    is the checked numpy entry.
    """
    if module not in BACKENDS:
        raise ValueError(f"module must be one of {BACKENDS}, got {module!r}")
    if module == "jax":
        import jax.numpy as xp
    else:
        xp = np
    fns, values, limit = compiled(module), param_values(params), scrub_limit(params, scrub_friction)

    def rates(y, action):
        q, u = y[:8], y[8:]
        friction = limit * xp.tanh(fns["scrub_speed"](q, u, values) / SCRUB_SPEED_SCALE)
        return xp.linalg.solve(xp.asarray(fns["mass_full"](q, u, values)),
                               xp.ravel(xp.asarray(fns["forcing_full"](q, u, action, values, friction))))

    return rates


def param_values(params: EWIP2Params, incline: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:
    """The robot's constants in the order of :func:`equations`' ``params`` (the compiled functions' last argument).

    ``incline``: the ground's slope ``(a_x, a_y)`` [rad], > 0 rising toward +x / +y: the incline's frame is the
    world's turned by ``Ry(−a_x) · Rx(a_y)``, and the model is written in it (x, y along the ground, z normal to
    it), where gravity has the components ``g·(−sin a_x, −cos a_x sin a_y, −cos a_x cos a_y)``: ``g_x, g_y`` along
    the ground and ``g`` (its magnitude into the ground) the last. Level ground (the default) gives ``(0, 0, g)``.
    """
    p = params.side
    return (p.bob_mass, p.rod_mass, p.wheel_mass, p.wheel_radius, p.wheel_inertia, params.wheel_diametral_inertia,
            p.bob_inertia, p.rod_inertia, params.rod_axial_inertia, p.rod_length, params.track_width,
            *incline_gravity(math, p.gravity, *(float(a) for a in incline)))


#: Where :func:`param_values`' gravity constants ``(g, g_x, g_y)`` start.
GRAVITY_INDEX = 11


def incline_gravity(xp, g, a_x, a_y):
    """Gravity ``g`` on the incline ``(a_x, a_y)`` as the model's constants ``(g, g_x, g_y)``: its magnitude into the
    ground and its components along it (:func:`param_values`), over ``math`` or an array namespace."""
    return g * xp.cos(a_x) * xp.cos(a_y), -g * xp.sin(a_x), -g * xp.cos(a_x) * xp.sin(a_y)


def from_coordinates(q: Sequence[float], u: Sequence[float], params: EWIP2Params = EWIP2Params()) -> np.ndarray:
    """The 20-state of :mod:`.sim` for coordinates ``q`` and speeds ``u`` (this module's orders)."""
    q, u = (np.asarray(v, dtype=float) for v in (q, u))
    return state_of(np, q, u, params.track_width, params.side.wheel_radius)


def state_of(xp, q, u, track_width, wheel_radius):
    """:func:`from_coordinates` over an array namespace (``numpy`` or ``jax.numpy``; one robot's ``q``, ``u``)."""
    x, y, psi, theta, alpha_l, alpha_r, l_l, l_r = (q[i] for i in range(8))
    v, omega, theta_dot, l_l_dot, l_r_dot, alpha_l_dot, alpha_r_dot, v_lat = (u[i] for i in range(8))
    w, diff = track_width, l_l - l_r
    c, s = xp.cos(psi), xp.sin(psi)
    zero = 0.0 * x
    return xp.stack([
        x, y, zero + wheel_radius, psi, theta, xp.arctan2(diff, w), theta + alpha_l, theta + alpha_r, l_l, l_r,
        v * c - v_lat * s, v * s + v_lat * c, zero, omega, theta_dot, w * (l_l_dot - l_r_dot) / (w**2 + diff**2),
        theta_dot + alpha_l_dot, theta_dot + alpha_r_dot, l_l_dot, l_r_dot,
    ])


def coordinate_rates(xp, q, u):
    """``dq/dt`` from the speeds: the derivation's kinematic equations (:func:`equations`' ``kinematics``), over an
    array namespace, for a step that updates the coordinates from new speeds (:mod:`.analytic`)."""
    psi, v, v_lat = q[2], u[0], u[7]
    c, s = xp.cos(psi), xp.sin(psi)
    return xp.stack([v * c - v_lat * s, v * s + v_lat * c, u[1], u[2], u[5], u[6], u[3], u[4]])


def to_coordinates(state: Sequence[float], params: EWIP2Params = EWIP2Params(),
                   tolerance: float = CONSTRAINT_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """``(q, u)`` of a 20-state, or a ``ValueError`` naming what the model cannot hold (a wheel off the ground, a
    roll the legs do not give, a wheel slipping), beyond ``tolerance``."""
    from .sim import STATE_NAMES

    s = np.asarray(state, dtype=float)
    if s.shape != (STATE_DIM,):
        raise ValueError(f"state must have shape ({STATE_DIM},), got {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"state must be finite, got non-finite {[STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(s))]}")
    psi, theta = s[3], s[4]
    c, sn = math.cos(psi), math.sin(psi)
    q = np.array([s[0], s[1], psi, theta, s[6] - theta, s[7] - theta, s[8], s[9]])
    u = np.array([s[10] * c + s[11] * sn, s[13], s[14], s[18], s[19], s[16] - s[14], s[17] - s[14],
                  -s[10] * sn + s[11] * c])
    implied = from_coordinates(q, u, params)
    for name in ("z", "roll", "z_dot", "roll_dot"):
        i = STATE_NAMES.index(name)
        if abs(s[i] - implied[i]) > tolerance:
            raise ValueError(f"state {name}={s[i]!r} is not the {implied[i]!r} both wheels on the ground give: the "
                             f"model holds only that ({VALIDITY})")
    residual = np.asarray(equations()["constraints"](q, u, param_values(params)), dtype=float).ravel()
    for value, what in zip(residual, ("the left wheel slips along the heading", "the right wheel slips along the "
                                      "heading", "the wheels slip sideways")):
        if abs(value) > tolerance:
            raise ValueError(f"state breaks the rolling constraint: {what} at {value:.3g} m/s; "
                             "rolling_state() builds a state that rolls")
    return q, u


def rolling_state(params: EWIP2Params = EWIP2Params(), *, x: float = 0.0, y: float = 0.0, psi: float = 0.0,
                  theta: float = 0.0, l_l: float | None = None, l_r: float | None = None, phi_l: float = 0.0,
                  phi_r: float = 0.0, v: float = 0.0, omega: float = 0.0, theta_dot: float = 0.0,
                  l_l_dot: float = 0.0, l_r_dot: float = 0.0) -> np.ndarray:
    """The 20-state on both wheels, rolling without slip, with these positions and independent speeds (``v`` the
    forward speed [m/s], ``omega`` the yaw rate [rad/s]); the wheels' rates and the sideways speed follow."""
    nominal = params.side.link_length_nominal
    l_l, l_r = (nominal if l is None else float(l) for l in (l_l, l_r))
    q = np.array([x, y, psi, theta, phi_l - theta, phi_r - theta, l_l, l_r], dtype=float)
    u = np.array([v, omega, theta_dot, l_l_dot, l_r_dot, 0.0, 0.0, 0.0])
    # The constraints are linear in u: solve them for the dependent speeds.
    matrix = np.asarray(equations()["constraint_matrix"](q, param_values(params)), dtype=float)
    u[_N_INDEPENDENT:] = np.linalg.solve(matrix[:, _N_INDEPENDENT:], -matrix[:, :_N_INDEPENDENT] @ u[:_N_INDEPENDENT])
    return from_coordinates(q, u, params)


@lru_cache(maxsize=1)
def _rest_jacobian() -> Callable:
    """``J(q, a, p)``: the Jacobian of ``forcing_full`` at rest (u = 0) in ``(q, a)``, 16×12, compiled once.

    At rest no term of the dynamic rows is linear in u (no damping; velocity products and the constraints'
    derivatives are quadratic), so u = 0 is substituted before differentiating: seconds instead of a minute.
    """
    eq = equations()
    kane, q, u, inputs = eq["kane"], eq["q"], eq["u"], eq["inputs"]
    # No scrub at rest, and none to first order about equal legs (the contacts' separation is stationary there).
    at_rest = me.msubs(kane.forcing_full, {ui: 0 for ui in u}, {eq["scrub_force"]: 0})
    jacobian = me.msubs(sp.Matrix.hstack(at_rest.jacobian(list(q)), at_rest.jacobian(list(inputs))),
                        dict(zip(q, sp.symbols(" ".join(Q_NAMES)))))
    return sp.lambdify([sp.symbols(" ".join(Q_NAMES)), inputs, eq["params"]], jacobian, "numpy", cse=True)


def equilibrium_action(params: EWIP2Params = EWIP2Params()) -> np.ndarray:
    """The input that holds the upright rest at any height: no torques, each leg force carrying its bob's weight."""
    weight = params.side.bob_mass * params.side.gravity
    return np.array([0.0, 0.0, weight, weight])


def linearize(params: EWIP2Params = EWIP2Params(), height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``(A, B)`` about the upright rest with both legs at ``height`` [m] (default: the nominal).

    The point is the origin facing +x (ψ = 0), all speeds zero, the input :func:`equilibrium_action`; the model is
    ``d(δz)/dt = A δz + B δa`` with z the 13 entries of :data:`LINEAR_STATE_NAMES` (the coordinates
    ``x, y, psi, theta, alpha_l, alpha_r, l_l, l_r`` and the independent speeds ``v, omega, theta_dot, l_l_dot,
    l_r_dot``) and a the input ``(tau_l, tau_r, f_in_l, f_in_r)``. About another heading or position, rotate x, y
    into this frame: the dynamics do not depend on them.
    """
    side = params.side
    height = side.link_length_nominal if height is None else height
    if not (isinstance(height, (int, float, np.floating)) and np.isfinite(height)
            and side.link_length_min <= height <= side.link_length_max):
        raise ValueError(f"height must lie in [{side.link_length_min}, {side.link_length_max}] m (the legs' travel), "
                         f"got {height!r}")
    eq, values = equations(), param_values(params)
    q0, u0, a0 = np.array([0, 0, 0, 0, 0, 0, height, height], dtype=float), np.zeros(8), equilibrium_action(params)
    mass = np.asarray(eq["mass_full"](q0, u0, values), dtype=float)
    # At rest d(q, u)/dt = 0, so its derivative is M⁻¹ times the forcing's (the M-derivative term drops out).
    dynamics = np.linalg.solve(mass, np.asarray(_rest_jacobian()(q0, a0, values), dtype=float))  # 16 × (8 + 4)
    # The kinematic rows are linear in u: q' = K u, with u = T u_ind from the rolling constraints.
    constraint = np.asarray(eq["constraint_matrix"](q0, values), dtype=float)
    T = np.vstack([np.eye(_N_INDEPENDENT),
                   -np.linalg.solve(constraint[:, _N_INDEPENDENT:], constraint[:, :_N_INDEPENDENT])])
    kinematics = np.column_stack([
        np.linalg.solve(mass[:8, :8], np.asarray(eq["forcing_full"](q0, e, a0, values, 0.0), dtype=float).ravel()[:8])
        for e in np.eye(8)])  # 8 × 8: the column of q' per unit speed
    n, independent = len(LINEAR_STATE_NAMES), slice(8, 8 + _N_INDEPENDENT)  # rows of u_ind' in d(q, u)/dt
    A, B = np.zeros((n, n)), np.zeros((n, 4))
    A[:8, 8:] = kinematics @ T
    A[8:, :8] = dynamics[independent, :8]
    B[8:] = dynamics[independent, 8:]
    return A, B


def _rates(y: np.ndarray, action: np.ndarray, values: tuple[float, ...], scrub_limit: float) -> np.ndarray:
    eq = equations()
    q, u = y[:8], y[8:]
    friction = scrub_limit * math.tanh(float(eq["scrub_speed"](q, u, values)) / SCRUB_SPEED_SCALE)
    return np.linalg.solve(eq["mass_full"](q, u, values), np.ravel(eq["forcing_full"](q, u, action, values, friction)))


def scrub_limit(params: EWIP2Params, scrub_friction: float = SCRUB_FRICTION) -> float:
    """Each contact's sliding friction against the scrub [N]: μ N (times the fraction ``scrub_friction``), N the
    static half of the weight."""
    if not (np.isfinite(scrub_friction) and scrub_friction >= 0):
        raise ValueError(f"scrub_friction must be a finite fraction >= 0 of the ground's friction, got {scrub_friction!r}")
    return scrub_friction * params.side.ground_friction * params.total_mass * params.side.gravity / 2


def _check_action(action: Sequence[float]) -> np.ndarray:
    a = np.asarray(action, dtype=float)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ValueError(f"action must be four finite numbers (tau_l, tau_r, f_in_l, f_in_r), got {action!r}")
    return a


def derivatives(state: Sequence[float], action: Sequence[float], params: EWIP2Params = EWIP2Params(),
                scrub_friction: float = SCRUB_FRICTION) -> np.ndarray:
    """``d(q, u)/dt`` (16 entries, this module's orders) at a 20-state; ``action`` used as given (no clipping);
    ``scrub_friction`` as :data:`SCRUB_FRICTION` (0: the scrub slides freely)."""
    q, u = to_coordinates(state, params)
    return _rates(np.concatenate([q, u]), _check_action(action), param_values(params),
                  scrub_limit(params, scrub_friction))


def simulate(state0: Sequence[float], action_fn: Callable[[float], Sequence[float]] | Sequence[float],
             duration: float, params: EWIP2Params = EWIP2Params(), t_eval: np.ndarray | None = None,
             breakpoints: Sequence[float] = (), rtol: float = 1e-10, atol: float = 1e-12,
             scrub_friction: float = SCRUB_FRICTION) -> tuple[np.ndarray, np.ndarray]:
    """Integrate from the 20-state ``state0`` for ``duration`` s (DOP853); returns ``(t, states)``, 20-states.

    As ``ewip_bullet.robots.ewip.model.simulate``: ``action_fn(t)`` gives ``(tau_l, tau_r, f_in_l, f_in_r)``, or pass a constant;
    with ``breakpoints`` (the switching times of piecewise-constant inputs) the integrator restarts there and reads
    ``action_fn`` once per segment. ``scrub_friction`` as in :func:`derivatives`.
    """
    from scipy.integrate import solve_ivp

    q, u = to_coordinates(state0, params)
    values, limit = param_values(params), scrub_limit(params, scrub_friction)
    constant = None if callable(action_fn) else _check_action(action_fn)
    edges = sorted({0.0, float(duration), *[b for b in breakpoints if 0.0 < b < duration]})
    t_eval = np.linspace(0.0, duration, 501) if t_eval is None else np.asarray(t_eval, dtype=float)
    out = np.full((len(t_eval), STATE_DIM), np.nan)
    y = np.concatenate([q, u])
    for a, b in zip(edges[:-1], edges[1:]):
        if constant is not None or len(edges) > 2:
            action = constant if constant is not None else _check_action(action_fn(0.5 * (a + b)))
            rhs = lambda _t, y_, _a=action: _rates(y_, _a, values, limit)  # noqa: E731
        else:
            rhs = lambda t_, y_: _rates(y_, _check_action(action_fn(t_)), values, limit)  # noqa: E731
        sol = solve_ivp(rhs, (a, b), y, dense_output=True, rtol=rtol, atol=atol, method="DOP853")
        if not sol.success:
            raise RuntimeError(f"model integration failed: {sol.message}")
        mask = (t_eval >= a) & (t_eval <= b)
        for k, y_k in zip(np.flatnonzero(mask), sol.sol(t_eval[mask]).T):
            out[k] = from_coordinates(y_k[:8], y_k[8:], params)
        y = sol.y[:, -1]
    return t_eval, out
