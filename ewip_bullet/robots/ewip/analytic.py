"""A batched analytic E-WIP simulator: N robots at once as numpy arrays.

:class:`AnalyticSim` mirrors :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`'s API for a batch,
but integrates the analytic Lagrangian model of :mod:`ewip_bullet.robots.ewip.model` instead of
PyBullet. Assumptions and units, once:

* SI units throughout; the state of each robot is the package's 10-state
  ``(x, z, θ, φ, l, ẋ, ż, θ̇, φ̇, l̇)``, the action ``(tau [N·m], f_in [N])``, clipped
  to ``params.tau_max`` / ``params.f_in_max`` like EWIPSim.
* The wheel rolls without slip on flat ground: z = R_w, ż = 0, φ̇ = ẋ / R_w, so the
  dynamics live in q = (x, θ, l). :meth:`AnalyticSim.reset` imposes this (it keeps
  the given x, θ, φ, l, ẋ, θ̇, l̇ and overwrites z, ż, φ̇).
* Where rolling needs more friction than the ground has (|F_x| > μ N) or the
  ground would have to pull (N ≤ 0), the model no longer describes the robot: the
  robot's flag ``model_invalid`` is set and stays set until that robot is reset. The
  integration carries on regardless.
* Integration: semi-implicit (symplectic) Euler at ``physics_dt``, PyBullet's own
  scheme (velocities first, then positions with the new velocities).
* Joint limits (θ within ±π/2, l within [link_length_min, link_length_max]) are
  inelastic stops resolved at the velocity level like Bullet's joint-limit
  constraint: when a step would carry the joint past its limit, a joint-space
  impulse (acting on all of q through M⁻¹) sets the joint's rate so that it lands
  exactly on the limit. l's stop is resolved before θ's (a robot on both at once is
  rare: its θ impulse may leave l a rounding-size step past the limit, clipped).
  The stops' impulses count in the contact-force check: a fast stop can lift the
  wheel (N ≤ 0), as it does in PyBullet.
* :meth:`AnalyticSim.apply_impulse_to_bob` acts as EWIPSim's: a force impulse /
  physics_dt on the bob over the next physics step, so Δq̇ = M⁻¹ Jᵀ p and the
  contact check sees the push.

Robots may differ (domain randomization): :meth:`AnalyticSim.set_params` gives robot i
its own :class:`EWIPParams`, any field, wheel radius and limits included. While all
robots share one EWIPParams the step runs code with those values constant-folded in;
once they differ it switches to code taking the nine model parameters as (N,) arrays
(and friction, actuator and link limits become (N,) arrays too), about 1.2× slower at
N = 256 (0.68 against 0.58 ms for 10 physics steps).

The accelerations are sympy's LU solution of M(q) q̈ = f(q, q̇, u) with the
parameters substituted, compiled by ``lambdify`` with common-subexpression
elimination (pivoting on θ first: the shortest code), so a physics step is about a
hundred elementwise numpy operations on (N,) arrays, and costs little more at
N = 1024 than at N = 1 (see ``benchmarks/bench_analytic.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np
import sympy as sp

from ... import schema
from . import model
from .params import EWIPParams
from .task import rest_state

__all__ = ["AnalyticSim", "robot_constants", "rolling_state", "integrate", "substep", "check_rolling", "compiled_model"]

STATE_DIM = 10
_THETA_LIMIT = np.pi / 2


_PARAM_NAMES = ("m_w", "m_r", "m_p", "R_w", "I_w", "I_r", "I_p", "L_r", "g")  # model.param_values' order


@lru_cache(maxsize=8)
def compiled_model(params: EWIPParams | None, module: str = "numpy") -> dict[str, Callable]:
    """Numpy functions of q̈, for ``params`` or, with ``None``, for per-robot parameters (cached).

    With ``params`` the values are substituted before code generation (constant-folded: the
    fast path). ``accel(θ, l, θ̇, l̇, τ, F_in)`` and ``accel_push(…, Fx, Fz)`` (an external
    force [N] on the bob centre, world frame) return ``[ẍ, θ̈, l̈, sin θ, cos θ]``;
    ``minv_theta(θ, l)`` and ``minv_l(θ, l)`` return the columns M(q)⁻¹ e_θ and M(q)⁻¹ e_l.
    With ``None`` every function takes the nine model parameters (``model.param_values``'
    order) as extra trailing arguments, scalars or (N,) arrays. ``module="jax"`` generates the
    same expressions for ``jax.numpy`` (the JAX env's dynamics: one sympy source for both).
    """
    eq = model.lagrangian_equations()
    s = eq["symbols"]
    syms = tuple(s[n] for n in _PARAM_NAMES)
    mass, forcing = eq["mass_matrix"], eq["forcing"]
    if params is not None:
        values = dict(zip(syms, model.param_values(params)))
        mass, forcing = mass.subs(values), forcing.subs(values)
        syms = ()
    th, l = s["theta"], s["l"]
    fx, fz = sp.symbols("F_x F_z", real=True)
    # Generalised force of a world-frame force on the bob: Jᵀ F, J = ∂(x + l sinθ, R + l cosθ)/∂q.
    jac = sp.Matrix([[1, l * sp.cos(th), sp.sin(th)], [0, -l * sp.sin(th), sp.cos(th)]])
    forcing_push = forcing + jac.T * sp.Matrix([fx, fz])
    args = (th, l, s["theta_dot"], s["l_dot"], s["tau"], s["f_in"])

    def solve(rhs: sp.Matrix) -> list:
        # LU without simplify (simplify takes minutes); cse then shares the pivots'
        # subexpressions. Pivoting on θ first gives the shortest code (60 operations, not 72).
        order = [1, 0, 2]
        sol = mass.extract(order, order).LUsolve(rhs.extract(order, [0]))
        return [sol[order.index(i)] for i in range(3)]

    def fn(fargs: tuple, exprs: list) -> Callable:
        return sp.lambdify((*fargs, *syms), exprs, module, cse=True)

    trig = [sp.sin(th), sp.cos(th)]  # returned too: the step reuses them
    return {
        "accel": fn(args, solve(forcing) + trig),
        "accel_push": fn((*args, fx, fz), solve(forcing_push) + trig),
        # Columns of M⁻¹: a joint stop's impulse on θ or l moves all of q̇ along them.
        "minv_theta": fn((th, l), solve(sp.Matrix([0, 1, 0]))),
        "minv_l": fn((th, l), solve(sp.Matrix([0, 0, 1]))),
    }


def substep(xp, fns: dict[str, Callable], pv: tuple, c: dict, q: tuple, tau, f_in, force, dt: float,
            lazy_stops: bool = False) -> tuple:
    """One physics step of rolling robots: the one definition of the integration, for numpy
    (:class:`AnalyticSim`) and ``jax.numpy`` (the JAX env).

    ``q = (x, θ, l, ẋ, θ̇, l̇)`` (arrays), ``fns`` from :func:`compiled_model`, ``pv`` the per-robot model
    parameters (``()`` when constant-folded), ``c`` the constants (``radius``, ``mu``, ``l_lo``, ``l_hi``,
    ``g_total``, ``m_p``, ``c_r``, ``friction_acc``), ``force`` ``None`` or ``(F_x, F_z)`` on the bob for
    this step. With ``lazy_stops`` (numpy) a joint stop is resolved only where one is hit. Returns the new
    ``q`` and whether the contact forces this step needed are outside the no-slip model (``invalid``).
    """
    x, th, l, xd, thd, ld = q
    if force is None:
        fz = 0.0
        xdd, thdd, ldd, sin, cos = fns["accel"](th, l, thd, ld, tau, f_in, *pv)
    else:
        fx, fz = force
        xdd, thdd, ldd, sin, cos = fns["accel_push"](th, l, thd, ld, tau, f_in, fx, fz, *pv)
    m_p = c["m_p"]
    # Normal force (the vertical momentum rate plus weight), velocity terms at this state.
    lever = c["c_r"] + m_p * l
    normal = c["g_total"] - fz - thd * (lever * thd * cos + (2.0 * m_p) * ld * sin)
    # Semi-implicit Euler: velocities first ...
    vel = [xd + dt * xdd, thd + dt * thdd, ld + dt * ldd]
    acc = [xdd, thdd, ldd]
    # ... then the joint stops, where the new rate would carry l or θ past its limit: an inelastic
    # impulse λ eⱼ (Bullet's joint-limit constraint) moves q̇ by M⁻¹ eⱼ λ so that the joint lands
    # exactly on the limit; the accelerations get its share, for the contact-force check.
    for j, lo, hi, column in ((2, c["l_lo"], c["l_hi"], "minv_l"), (1, -_THETA_LIMIT, _THETA_LIMIT, "minv_theta")):
        pos, step = (l, th)[j == 1], dt * vel[j]
        nxt = pos + step
        # (limit − pos) − step, not clip(nxt) − nxt: exact where pos sits on the limit, also in float32.
        gap = xp.where(nxt > hi, (hi - pos) - step, xp.where(nxt < lo, (lo - pos) - step, 0.0 * pos))
        if lazy_stops and not gap.any():
            continue
        col = fns[column](th, l, *pv)
        lam = gap / (dt * col[j])
        for i in range(3):
            dv = col[i] * lam
            vel[i] = vel[i] + dv
            acc[i] = acc[i] + dv / dt
    xd, thd, ld = vel
    xdd, thdd, ldd = acc
    # ... check the contact forces the accelerations actually taken need ...
    normal = normal + m_p * ldd * cos - lever * thdd * sin
    friction = tau / c["radius"] - c["friction_acc"] * xdd  # the wheel's spin equation, I_w φ̈ = τ − R_w F_x
    invalid = (xp.abs(friction) > c["mu"] * normal) | (normal <= 0.0)
    # ... and positions with the new velocities.
    return (x + dt * xd, th + dt * thd, l + dt * ld, xd, thd, ld), invalid


def robot_constants(p: EWIPParams) -> dict[str, float]:
    """The constants of robot ``p`` the physics step uses (:func:`substep`'s ``c``), its actuator limits and its
    nominal link length: the one list, for :class:`AnalyticSim` (floats, or (N,) arrays of its robots') and
    the JAX env (a bank of robots)."""
    return {"radius": p.wheel_radius, "mu": p.ground_friction, "tau_max": p.tau_max, "f_in_max": p.f_in_max,
            "l_lo": p.link_length_min, "l_hi": p.link_length_max, "g_total": p.total_mass * p.gravity,
            "m_p": p.bob_mass, "c_r": 0.5 * p.rod_mass * p.rod_length,
            "friction_acc": p.wheel_inertia / p.wheel_radius**2, "l_nominal": p.link_length_nominal}


def rolling_state(xp, q: tuple, phi_offset, radius):
    """The 10-state ``(…, 10)`` of robots rolling on the ground, from ``q = (x, θ, l, ẋ, θ̇, l̇)``: z = R_w,
    ż = 0, φ = x / R_w + ``phi_offset`` and φ̇ = ẋ / R_w (one robot's scalars or a batch's arrays)."""
    x, th, l, xd, thd, ld = q
    zero = xp.zeros_like(x)
    return xp.stack([x, radius + zero, th, x / radius + phi_offset, l, xd, zero, thd, xd / radius, ld], axis=-1)


def _control_flow(xp) -> tuple[Callable, Callable]:
    """``(fori_loop, cond)``: Python's loop and branch for numpy; ``jax.lax``'s (traceable) for ``jax.numpy``."""
    if xp is np:
        def fori_loop(lo, hi, body, carry):
            for i in range(lo, hi):
                carry = body(i, carry)
            return carry

        return fori_loop, lambda pred, yes, no: yes() if pred else no()
    import jax  # only reached with jax.numpy arrays: jax is the JAX env's optional dependency

    return jax.lax.fori_loop, jax.lax.cond


def integrate(xp, fns: dict[str, Callable], pv: tuple, c: dict, q: tuple, tau, f_in, impulse, pushed, dt: float,
              n_substeps: int, invalid, lazy_stops: bool = False) -> tuple:
    """A control step's physics: ``(tau, f_in)`` clipped to the actuator limits and held for ``n_substeps``
    steps of :func:`substep`; where ``pushed`` (a Python bool, or an unbatched traced one), the bob impulse
    ``impulse = (p_x, p_z)`` [N·s] acts over the first as the force impulse / dt (EWIPSim's push); then the
    joint clamps (a stop lands on its limit up to rounding: the state is kept exactly inside). The one
    definition for :class:`AnalyticSim` (numpy) and the JAX env. Returns ``q`` and ``invalid`` (or-ed)."""
    fori_loop, cond = _control_flow(xp)
    tau = xp.clip(tau, -c["tau_max"], c["tau_max"])
    f_in = xp.clip(f_in, -c["f_in_max"], c["f_in_max"])
    q, bad = cond(pushed,
                  lambda: substep(xp, fns, pv, c, q, tau, f_in, (impulse[0] / dt, impulse[1] / dt), dt, lazy_stops),
                  lambda: substep(xp, fns, pv, c, q, tau, f_in, None, dt, lazy_stops))

    def body(_, carry):
        q, invalid = carry
        q, bad = substep(xp, fns, pv, c, q, tau, f_in, None, dt, lazy_stops)
        return q, invalid | bad

    q, invalid = fori_loop(1, n_substeps, body, (q, invalid | bad))
    x, th, l, xd, thd, ld = q
    return (x, xp.clip(th, -_THETA_LIMIT, _THETA_LIMIT), xp.clip(l, c["l_lo"], c["l_hi"]), xd, thd, ld), invalid


#: How far a start may be from rolling on the ground and still count as rolling: |z − R_w| [m], |ż| [m/s],
#: |φ̇ − ẋ / R_w| [rad/s].
ROLLING_TOLERANCE = 1e-3


def check_rolling(state, wheel_radius: float, where: str) -> None:
    """Refuse a 10-state that does not roll on the ground (z = R_w, ż = 0, φ̇ = ẋ / R_w), naming ``where`` and
    the value. :meth:`AnalyticSim.reset` imposes that constraint on whatever it is given; the envs refuse a
    start that breaks it, so the analytic backend never silently starts from another state than PyBullet would
    (which keeps a slipping φ̇ = 0 at ẋ = 1 m/s as given)."""
    s = np.asarray(state, dtype=float)
    x_dot, phi_dot = float(s[5]), float(s[8])
    if abs(s[1] - wheel_radius) > ROLLING_TOLERANCE or abs(s[6]) > ROLLING_TOLERANCE:
        raise ValueError(f"{where}: z={float(s[1])}, z_dot={float(s[6])}: the analytic model's wheel rolls on the "
                         f"ground (z = wheel_radius = {wheel_radius} m, z_dot = 0); an airborne start needs "
                         "backend='pybullet'")
    if abs(phi_dot - x_dot / wheel_radius) > ROLLING_TOLERANCE:
        raise ValueError(f"{where}: phi_dot={phi_dot} with x_dot={x_dot}: the analytic model's wheel rolls without "
                         f"slipping (phi_dot = x_dot / wheel_radius = {x_dot / wheel_radius:.6g} rad/s); give that "
                         "phi_dot, or a slipping start with backend='pybullet'")


def _rows(value: float | np.ndarray, idx: np.ndarray) -> float | np.ndarray:
    """Rows ``idx`` of a per-robot constant (a float while all robots share it)."""
    return value[idx] if isinstance(value, np.ndarray) else value


class AnalyticSim:
    """N E-WIPs rolling without slip, integrated from the analytic model.

    Args:
        params: the nominal robot, every robot's until :meth:`set_params` gives one its own
            (``self.params`` stays this one; :attr:`robot_params` / :meth:`params_of` give each robot's).
        num_envs: number of robots N (≥ 1).
        physics_dt: the physics step [s], as EWIPSim's (1 kHz by default).

    Per-robot arrays, shape (N,): ``time`` [s] since each robot's reset and
    ``model_invalid`` (see the module docstring). All robots start at the upright
    rest (:func:`ewip_bullet.robots.ewip.task.rest_state`).
    """

    def __init__(self, params: EWIPParams = EWIPParams(), num_envs: int = 1, physics_dt: float = 1e-3) -> None:
        if not isinstance(params, EWIPParams):
            raise TypeError(f"params must be an EWIPParams, got {type(params).__name__}")
        num_envs = schema.number(num_envs, "num_envs", integer=True, lo=1)
        if not (np.isfinite(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        self.params = params
        self.num_envs = int(num_envs)
        self.physics_dt = float(physics_dt)
        n = self.num_envs
        self._robot_params: list[EWIPParams] = [params] * n
        self._use_params()
        # One contiguous (N,) array per coordinate: the step works on these in place.
        self._x, self._th, self._l = (np.zeros(n) for _ in range(3))
        self._phi_offset = np.zeros(n)  # φ − x / R_w, constant while rolling
        self._xd, self._thd, self._ld = (np.zeros(n) for _ in range(3))
        self._push = np.zeros((2, n))  # pending bob impulse (x, z) [N·s], applied over the next physics step
        self._pushed = False
        self.time = np.zeros(n)
        self.model_invalid = np.zeros(n, dtype=bool)
        self.reset(self.rest_state())

    # ------------------------------------------------------------- parameters
    @property
    def robot_params(self) -> list[EWIPParams]:
        """Each robot's parameters, a fresh list of N :class:`EWIPParams`."""
        return list(self._robot_params)

    def params_of(self, i: int) -> EWIPParams:
        """Robot i's parameters."""
        return self._robot_params[self._index(i)]

    def set_params(self, i: int | Sequence[int], params: EWIPParams | Sequence[EWIPParams]) -> None:
        """Give robot ``i`` (or each of the robots ``i``) its own parameters, effective immediately.

        ``set_params(i, p)`` for one robot; ``set_params(indices, [p, ...])`` for several (or
        one ``p`` for all of them). Any field may differ from the nominal ``self.params``.
        The robot's state is kept (x, θ, l and the rates, and φ), with z = R_w and
        φ̇ = ẋ / R_w of the new wheel and l clipped into the new link range; it is meant to
        be followed by a reset of that robot. ``model_invalid`` and the clock are kept.
        Raises TypeError / ValueError (and changes nothing) on a bad index or non-EWIPParams.
        """
        if isinstance(i, (int, np.integer)) and not isinstance(i, bool):
            indices, new = [self._index(i)], [params]
        else:
            if isinstance(i, (str, bytes)) or not isinstance(i, (Sequence, np.ndarray)):
                raise TypeError(f"robot index must be an int or a sequence of ints, got {type(i).__name__}")
            indices = [self._index(j) for j in i]
            if isinstance(params, EWIPParams):
                new = [params] * len(indices)
            elif isinstance(params, Sequence) and len(params) == len(indices):
                new = list(params)
            else:
                raise ValueError(f"params must be one EWIPParams or a sequence of {len(indices)} (one per index)")
        for p in new:
            if not isinstance(p, EWIPParams):
                raise TypeError(f"params must be an EWIPParams, got {type(p).__name__}")
        idx = np.array(indices, dtype=int)
        x = self._x[idx]
        phi = x / _rows(self._radius, idx) + self._phi_offset[idx]  # φ is kept across a wheel-radius change
        for j, p in zip(indices, new):
            self._robot_params[j] = p
        self._use_params()
        self._phi_offset[idx] = phi - x / _rows(self._radius, idx)
        self._l[idx] = np.clip(self._l[idx], _rows(self._l_lo, idx), _rows(self._l_hi, idx))

    def _index(self, i) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"robot index must be an int, got {type(i).__name__}")
        if not 0 <= i < self.num_envs:
            raise ValueError(f"robot index {i} out of range for {self.num_envs} robots (0 ≤ i < {self.num_envs})")
        return int(i)

    def _use_params(self) -> None:
        """Pick the step's code and constants for ``self._robot_params``.

        All robots alike: the constant-folded code and Python floats (the fast path).
        Otherwise: the code with the parameters as arguments, passed as (N,) arrays in
        ``self._pv``, and (N,) arrays for the constants the step and the stops use.
        """
        ps = self._robot_params
        shared = all(p == ps[0] for p in ps)
        fns = compiled_model(ps[0] if shared else None)
        self._accel, self._accel_push = fns["accel"], fns["accel_push"]
        self._minv_theta, self._minv_l = fns["minv_theta"], fns["minv_l"]
        if shared:
            self._pv: tuple[np.ndarray, ...] = ()
            c = {k: float(v) for k, v in robot_constants(ps[0]).items()}
        else:
            self._pv = tuple(np.array(v) for v in zip(*(model.param_values(p) for p in ps)))
            each = [robot_constants(p) for p in ps]
            c = {k: np.array([ci[k] for ci in each]) for k in each[0]}
        self._c = c
        self._radius, self._mu = c["radius"], c["mu"]
        self._tau_max, self._f_in_max = c["tau_max"], c["f_in_max"]
        self._l_lo, self._l_hi = c["l_lo"], c["l_hi"]

    # ------------------------------------------------------------------ state
    def rest_state(self, l: float | None = None) -> np.ndarray:
        """:func:`ewip_bullet.robots.ewip.task.rest_state` of the nominal robot ``self.params``, a (10,) state."""
        return rest_state(self.params, l)

    def reset(self, states: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Set robots' states, clear their ``model_invalid`` and clock; returns :meth:`state`.

        ``states``: a (10,) state for every selected robot, or one row per robot, (N, 10);
        with ``mask`` (N,) bool only the robots where it is True are reset, and
        ``states`` may also hold just their rows, (mask.sum(), 10). The rolling
        constraint is imposed: z = R_w, ż = 0, φ̇ = ẋ / R_w, each robot with its own R_w.
        """
        n = self.num_envs
        if mask is None:
            idx = np.arange(n)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != bool:
                raise ValueError(f"mask must be a bool array of shape ({n},), got {mask.dtype} {mask.shape}")
            idx = np.flatnonzero(mask)
        s = np.asarray(states, dtype=float)
        if s.shape == (STATE_DIM,):
            s = np.broadcast_to(s, (len(idx), STATE_DIM))
        elif s.shape == (n, STATE_DIM):
            s = s[idx]
        elif s.shape != (len(idx), STATE_DIM):
            raise ValueError(
                f"states must have shape (10,), ({n}, 10) or (number of masked robots = {len(idx)}, 10), got {s.shape}"
            )
        if not np.all(np.isfinite(s)):
            raise ValueError("states must be finite")
        th, l = s[:, 2], s[:, 4]
        if np.any(np.abs(th) > _THETA_LIMIT):
            raise ValueError(f"theta must lie in [-pi/2, pi/2], got {th[np.abs(th) > _THETA_LIMIT][0]!r}")
        lo, hi = _rows(self._l_lo, idx), _rows(self._l_hi, idx)
        bad_l = (l < lo) | (l > hi)
        if np.any(bad_l):
            k = np.flatnonzero(bad_l)[0]
            raise ValueError(
                f"l must lie in [{np.broadcast_to(lo, l.shape)[k]}, {np.broadcast_to(hi, l.shape)[k]}] m "
                f"(robot {idx[k]}), got {l[k]!r}"
            )
        self._x[idx], self._th[idx], self._l[idx] = s[:, 0], th, l
        self._phi_offset[idx] = s[:, 3] - s[:, 0] / _rows(self._radius, idx)
        self._xd[idx], self._thd[idx], self._ld[idx] = s[:, 5], s[:, 7], s[:, 9]
        self._push[:, idx] = 0.0
        self.time[idx] = 0.0
        self.model_invalid[idx] = False
        return self.state()

    def state(self) -> np.ndarray:
        """The (N, 10) states ``(x, z, θ, φ, l, ẋ, ż, θ̇, φ̇, l̇)``, a fresh float64 array."""
        q = (self._x, self._th, self._l, self._xd, self._thd, self._ld)
        return rolling_state(np, q, self._phi_offset, self._radius)

    # --------------------------------------------------------------- dynamics
    def _batch(self, value, name: str) -> np.ndarray:
        a = np.asarray(value, dtype=float)
        if a.ndim == 0:
            a = np.full(self.num_envs, float(a))
        elif a.shape != (self.num_envs,):
            raise ValueError(f"{name} must be a scalar or have shape ({self.num_envs},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(a))[:5]
            raise ValueError(f"{name} must be finite, got non-finite values at robots {bad.tolist()}")
        return a

    def clip_action(self, tau, f_in) -> tuple[np.ndarray, np.ndarray]:
        """Check commands ((N,) arrays or scalars for all) are finite; clip them to each robot's actuator limits."""
        tau, f_in = self._batch(tau, "tau"), self._batch(f_in, "f_in")
        t_max, f_max = self._tau_max, self._f_in_max
        return np.clip(tau, -t_max, t_max), np.clip(f_in, -f_max, f_max)

    def step(self, tau, f_in, n_substeps: int = 1) -> None:
        """Hold ``(tau, f_in)`` (clipped, (N,) each) for ``n_substeps`` physics steps."""
        n_substeps = schema.number(n_substeps, "n_substeps", integer=True, lo=1)
        tau, f_in = self._batch(tau, "tau"), self._batch(f_in, "f_in")   # clipped by integrate
        fns = {"accel": self._accel, "accel_push": self._accel_push, "minv_theta": self._minv_theta,
               "minv_l": self._minv_l}
        q = (self._x, self._th, self._l, self._xd, self._thd, self._ld)
        q, invalid = integrate(np, fns, self._pv, self._c, q, tau, f_in, self._push, self._pushed, self.physics_dt,
                               int(n_substeps), self.model_invalid, lazy_stops=True)
        self._push[:] = 0.0
        self._pushed = False
        self.model_invalid[:] = invalid
        self._x[:], self._th[:], self._l[:], self._xd[:], self._thd[:], self._ld[:] = q
        self.time += n_substeps * self.physics_dt

    def constants(self) -> dict[str, float | np.ndarray]:
        """The per-robot constants :func:`substep` uses (floats while the robots share their parameters):
        :func:`robot_constants`, per robot."""
        return dict(self._c)

    def apply_impulse_to_bob(self, impulse_x, impulse_z=0.0) -> None:
        """Apply an external impulse [N·s] ((N,) or a scalar for all) to each bob over the next physics step.

        Like EWIPSim's push: a force impulse/physics_dt on the bob centre during the
        next physics step, which changes q̇ by M(q)⁻¹ Jᵀ p (J the bob's position Jacobian).
        """
        px, pz = self._batch(impulse_x, "impulse_x"), self._batch(impulse_z, "impulse_z")
        self._push[0] += px
        self._push[1] += pz
        self._pushed = True

    # -------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Nothing to release (kept for EWIPSim's API)."""

    def __enter__(self) -> AnalyticSim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
