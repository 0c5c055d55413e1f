"""The two-wheeled robot's analytic physics step, written once over an array namespace (numpy or ``jax.numpy``):
what the JAX velocity env (:mod:`ewip_bullet.envs.jax_ewip2_env`) integrates.

The model is :mod:`.model`'s (Kane's equations: both wheels rolling without slip on flat ground, the legs' scrub
against Coulomb friction). One robot's state is ``y = (q, u)``, 16 entries in :data:`.model.Q_NAMES` and
:data:`.model.U_NAMES`' orders. A physics step of ``dt``, as the planar analytic backend's
(:mod:`ewip_bullet.robots.ewip.analytic`) and PyBullet's own scheme, is semi-implicit Euler: the speeds first,
then the coordinates with the new speeds. Three things are not plain Euler, and why:

* **The scrub friction is taken implicitly.** The model smooths Coulomb's law over
  :data:`.model.SCRUB_SPEED_SCALE` (1e-5 m/s), which an explicit step would follow only at ~1e-6 s. The forcing
  is linear in the scrub force ``f`` (``scrub_direction``), so the end-of-step scrub speed is
  ``s = s_free + k f`` with ``k < 0``; the step takes the ``f`` that stops the scrub, ``−s_free / k``, limited to
  the sliding friction μ·N (:func:`.model.scrub_limit`): Coulomb's law, the limit of the model's tanh.
* **The legs' stops** ([link_length_min, link_length_max]) are inelastic impulses on the leg's equation that land
  it exactly on its limit, as the planar backend's (and Bullet's joint-limit constraint).
* **The dependent speeds** (the wheels' rates and the sideways speed) are solved from the rolling constraints at
  the new coordinates, so the constraints hold to rounding however long a run is.

Inputs are ``(tau_l, tau_r, f_in_l, f_in_r)`` [N·m, N], clipped to the actuator limits as :mod:`.sim` does. The
step also says where the model no longer describes the robot (``invalid``): a wheel whose rolling needs more
friction than μ times its static load (half the weight), ``|τ − I_w φ̈| / R > μ m g / 2``, where PyBullet's wheel
would slip.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from . import model
from .params import EWIP2Params

__all__ = ["constants", "functions", "physics_step", "integrate", "state_of", "rolling_coordinates", "incline_rotation",
           "world_state"]

_N_IND = 5                 # independent speeds: v, omega, theta_dot, l_l_dot, l_r_dot
_LEGS = ((6, 3), (7, 4))   # (q index, u index) of l_l and l_r
# A unit generalized force on each leg's equation (the speeds' rows of l_l_dot, l_r_dot): the stops' directions.
_LEG_FORCES = np.zeros((8, 2))
_LEG_FORCES[3, 0] = _LEG_FORCES[4, 1] = 1.0


def functions(module: str = "numpy") -> dict[str, Callable]:
    """The model's compiled functions for ``module`` (``"numpy"`` or ``"jax"``): the speeds' mass matrix and forcing,
    the scrub's speed and direction, the rolling constraints' matrix."""
    return model.compiled(module)


def constants(params: EWIP2Params, incline: tuple[float, float] = (0.0, 0.0)) -> dict[str, Any]:
    """What a step needs of a robot: the model's parameter values (on ``incline``, :func:`.model.param_values`)
    and the limits, as floats. On an incline the normal loads, and so the grip and the scrub's friction, are
    the level ground's times cos a_x cos a_y."""
    side = params.side
    values = model.param_values(params, incline)
    load = values[model.GRAVITY_INDEX] / side.gravity   # gravity's component into the ground, relative
    return {"values": values, "scrub_limit": model.scrub_limit(params) * load,
            "l_lo": side.link_length_min, "l_hi": side.link_length_max, "tau_max": side.tau_max,
            "f_in_max": side.f_in_max, "radius": side.wheel_radius, "track": params.track_width,
            "wheel_inertia": side.wheel_inertia,
            "grip": side.ground_friction * params.total_mass * side.gravity / 2 * load}


def _dependent(xp, fns, q, u, values):
    """``u`` with its dependent speeds solved from the rolling constraints at ``q`` (they are linear in u)."""
    c = xp.asarray(fns["constraint_matrix"](q, values)).reshape(3, 8)
    dep = xp.linalg.solve(c[:, _N_IND:], -(c[:, :_N_IND] @ u[:_N_IND]))
    return xp.concatenate([u[:_N_IND], dep])


def rolling_coordinates(xp, fns, values, q, u_independent):
    """``y = (q, u)`` rolling without slip: the independent speeds given, the dependent ones solved at ``q``."""
    u = xp.concatenate([u_independent, xp.zeros(3, dtype=u_independent.dtype)])
    return xp.concatenate([q, _dependent(xp, fns, q, u, values)])


def physics_step(xp, fns: dict[str, Callable], c: dict[str, Any], y, action, dt: float):
    """One physics step of one robot (``action`` already clipped): ``(y_next, invalid)`` (the module docstring)."""
    q, u = y[:8], y[8:]
    values = c["values"]
    mass = xp.asarray(fns["mass_speeds"](q, u, values)).reshape(8, 8)
    forcing = xp.ravel(xp.asarray(fns["forcing_speeds"](q, u, action, values, 0.0)))
    scrub = xp.ravel(xp.asarray(fns["scrub_direction"](q, values)))
    unit = xp.asarray(_LEG_FORCES, dtype=forcing.dtype)
    # One factorisation, four right-hand sides: the free rates, the scrub force's, each leg's stop's.
    rates = xp.linalg.solve(mass, xp.concatenate([forcing[:, None], scrub[:, None], unit], axis=1))
    u_free = u + dt * rates[:, 0]
    s_free = fns["scrub_speed"](q, u_free, values)
    k = fns["scrub_speed"](q, dt * rates[:, 1], values)   # the scrub speed per newton of scrub force (< 0)
    safe_k = xp.where(k < 0.0, k, -1.0)
    f = xp.where(k < 0.0, xp.clip(-s_free / safe_k, -c["scrub_limit"], c["scrub_limit"]), 0.0)
    u_new = u_free + (dt * f) * rates[:, 1]
    for j, (iq, iu) in enumerate(_LEGS):
        pos, step = q[iq], dt * u_new[iu]
        nxt = pos + step
        gap = xp.where(nxt > c["l_hi"], (c["l_hi"] - pos) - step,
                       xp.where(nxt < c["l_lo"], (c["l_lo"] - pos) - step, 0.0 * pos))
        col = rates[:, 2 + j]
        u_new = u_new + col * (gap / (dt * col[iu]))
    accel = (u_new - u) / dt
    q_new = q + dt * model.coordinate_rates(xp, q, u_new)
    q_new = _clip_legs(xp, q_new, c)
    u_new = _dependent(xp, fns, q_new, u_new, values)
    # Each wheel's ground force along the heading from its spin equation, against μ times its static load.
    torques = action[:2]
    spin = accel[2] + accel[5:7]   # θ̈ + α̈: each wheel's spin acceleration about its axle
    traction = (torques - c["wheel_inertia"] * spin) / c["radius"]
    invalid = xp.any(xp.abs(traction) > c["grip"])
    return xp.concatenate([q_new, u_new]), invalid


def _clip_legs(xp, q, c):
    legs = xp.clip(q[6:8], c["l_lo"], c["l_hi"])   # a stop lands on its limit up to rounding
    return xp.concatenate([q[:6], legs])


def integrate(xp, fns: dict[str, Callable], c: dict[str, Any], y, action, dt: float, n_substeps: int):
    """A control step: ``action`` (physical) clipped to the actuator limits and held for ``n_substeps`` physics
    steps of :func:`physics_step`; ``(y, invalid)`` with ``invalid`` or-ed over the steps."""
    limits = xp.stack([c["tau_max"], c["tau_max"], c["f_in_max"], c["f_in_max"]])
    a = xp.clip(action, -limits, limits)
    if xp is np:
        invalid = False
        for _ in range(n_substeps):
            y, bad = physics_step(xp, fns, c, y, a, dt)
            invalid = invalid or bool(bad)
        return y, invalid
    import jax

    def body(_, carry):
        y, invalid = carry
        y, bad = physics_step(xp, fns, c, y, a, dt)
        return y, invalid | bad

    return jax.lax.fori_loop(0, n_substeps, body, (y, xp.bool_(False)))


def state_of(xp, y, c):
    """The 20-state of :mod:`.sim` for ``y`` (:func:`.model.state_of`), in the ground's frame."""
    return model.state_of(xp, y[:8], y[8:], c["track"], c["radius"])


# ----------------------------------------------------------------------------- an incline

def incline_rotation(xp, a_x, a_y):
    """The incline's frame in the world's, ``Ry(−a_x) · Rx(a_y)`` (:func:`.model.param_values`' ``incline``): a
    slope rising by ``a_x`` toward +x, by ``a_y`` toward +y, through the origin."""
    cx, sx, cy, sy = xp.cos(a_x), xp.sin(a_x), xp.cos(a_y), xp.sin(a_y)
    zero = 0.0 * a_x
    ry = xp.stack([xp.stack([cx, zero, -sx]), xp.stack([zero, zero + 1.0, zero]), xp.stack([sx, zero, cx])])
    rx = xp.stack([xp.stack([zero + 1.0, zero, zero]), xp.stack([zero, cy, -sy]), xp.stack([zero, sy, cy])])
    return ry @ rx


def _euler(xp, psi, theta, roll):
    """``Rz(psi) · Ry(theta) · Rx(roll)`` (:func:`.sim.euler_matrix`, over an array namespace)."""
    cp, sp, ct, st, cr, sr = xp.cos(psi), xp.sin(psi), xp.cos(theta), xp.sin(theta), xp.cos(roll), xp.sin(roll)
    return xp.stack([xp.stack([cp * ct, cp * st * sr - sp * cr, cp * st * cr + sp * sr]),
                     xp.stack([sp * ct, sp * st * sr + cp * cr, sp * st * cr - cp * sr]),
                     xp.stack([-st, ct * sr, ct * cr])])


def world_state(xp, s, rotation):
    """A 20-state in the incline's frame (``s``, the model's) as the world's (what PyBullet's robot on that incline
    reports, :func:`.sim.state_from_base`): positions and velocities turned by ``rotation``
    (:func:`incline_rotation`), the body's orientation composed with it and its Euler angles and rates read back;
    the wheel joints' angles and the legs are the frame's own."""
    psi, theta, roll, psi_d, theta_d, roll_d = s[3], s[4], s[5], s[13], s[14], s[15]
    body = rotation @ _euler(xp, psi, theta, roll)
    # The angular velocity from the Euler rates (:func:`.sim._euler_rates_to_omega`), then turned.
    w_x, w_y, w_z = roll_d * xp.cos(theta), theta_d, psi_d - roll_d * xp.sin(theta)
    cp, sp = xp.cos(psi), xp.sin(psi)
    omega = rotation @ xp.stack([cp * w_x - sp * w_y, sp * w_x + cp * w_y, w_z])
    psi_w = xp.arctan2(body[1, 0], body[0, 0])
    theta_w = xp.arcsin(xp.clip(-body[2, 0], -1.0, 1.0))
    roll_w = xp.arctan2(body[2, 1], body[2, 2])
    cw, sw = xp.cos(psi_w), xp.sin(psi_w)
    o_x, o_y = cw * omega[0] + sw * omega[1], -sw * omega[0] + cw * omega[1]
    roll_dw = o_x / xp.cos(theta_w)
    theta_dw, psi_dw = o_y, omega[2] + roll_dw * xp.sin(theta_w)
    position, velocity = rotation @ s[0:3], rotation @ s[10:13]
    alpha, alpha_d = s[6:8] - theta, s[16:18] - theta_d
    return xp.concatenate([position, xp.stack([psi_w, theta_w, roll_w]), theta_w + alpha, s[8:10],
                           velocity, xp.stack([psi_dw, theta_dw, roll_dw]), theta_dw + alpha_d, s[18:20]])
