"""Model-based velocity control of the two-wheeled robot: an LQR and a CVXPY MPC on the 3D linearization.

Both follow a velocity command (v, ω, h) of :mod:`.commands` and keep the body level, with the four inputs
``(tau_l, tau_r, f_in_l, f_in_r)`` of :mod:`.sim`.

**The control state.** Of :func:`.model.linearize`'s 13 entries the dynamics depend on neither the position nor the
wheel angles, so both controllers work on the twelve of :data:`CONTROL_STATE_NAMES`, as errors from the command's
reference (upright, moving at v and turning at ω, both legs at h, input :func:`.model.equilibrium_action`)::

    e = (s − s_ref, ψ − ψ_ref, θ − θ_ref, l_l − h, l_r − h, v − v_ref, ω − ω_ref, θ̇, l̇_l − ḣ, l̇_r − ḣ,
         ∫(l_l − h) dt, ∫(l_r − h) dt)

* x and y are not needed for velocity tracking; in their place ``s − s_ref``, the distance travelled along the
  heading less the commanded speed's integral, and ``ψ − ψ_ref``, the heading less the commanded yaw rate's
  integral, are the integral action that makes v and ω follow with zero steady error (both measured: the
  displacement and the yaw, so the integrals are exact). With the legs' own integrals (which take up a turn's
  roll moment and any error in the legs' equilibrium force), h and the roll follow with zero steady error too. All
  four are bounded (:data:`INTEGRAL_LIMITS`), so that a command the robot cannot follow for a while does not wind
  them up;
* the yaw rate is fed back through the torque difference (τ_r − τ_l); without it the floating base's yaw drifts;
* the legs enter as the leg lengths a level body would have: their mean, measured, plus and minus half of
  ``track_width · tan(roll)``, roll from the body's attitude (on flat ground exactly the legs' difference). So
  roll → 0 through the leg difference, and the mean leg → h.

**Feedforward.** The command's rates (its change over the last period, bounded by :data:`RATE_LIMITS`: a step's
jump is not a rate) set the reference of a robot accelerating steadily: the lean θ_ref and torques that give dv/dt
and dω/dt on the linearization (:func:`_acceleration_feedforward`), and legs moving at ḣ. Ramps are then followed
without lag; what is left after a step is the pendulum's own: the wheels must first roll back to lean the body
(v's non-minimum-phase zero, 4.6 rad/s at the nominal height: :func:`speed_zero`).

**Height.** The model changes with the legs' height (the pendulum's length), so both controllers are
gain-scheduled over the commanded h on a grid of linearizations (:data:`HEIGHT_GRID_POINTS` heights across the legs'
travel, ZOH-discretized at ``control_dt``): the LQR interpolates its gains and feedforward linearly in h, the MPC
solves the QP of the nearest grid height.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from typing import Sequence

import numpy as np
import scipy.linalg

from ...controllers.lqr import dlqr
from . import model
from .commands import Command, CommandLimits, CommandSource, check_command
from .params import EWIP2Params
from .sim import STATE_DIM, STATE_NAMES

__all__ = ["CONTROL_STATE_NAMES", "VelocityController", "LQRVelocityController", "MPCVelocityController",
           "reduced_model", "check_state", "measured", "speed_zero"]

#: The controllers' state, as errors from the command's equilibrium (the module docstring).
CONTROL_STATE_NAMES = ("s", "psi", "theta", "l_l", "l_r", "v", "omega", "theta_dot", "l_l_dot", "l_r_dot",
                       "l_l_int", "l_r_int")
#: Where the first ten are in :data:`.model.LINEAR_STATE_NAMES` (s is the linearization's x: at ψ = 0 the distance
#: along x); the last two, the legs' error integrals, are the controllers' own.
_LINEAR_INDICES = [model.LINEAR_STATE_NAMES.index("x" if n == "s" else n) for n in CONTROL_STATE_NAMES[:10]]
#: Bounds of the integral states |s − s_ref| [m], |ψ − ψ_ref| [rad] and |∫(l − h) dt| [m·s] (anti-windup).
INTEGRAL_LIMITS = (0.2, 0.3, 0.02)
#: The legs' errors are integrated only within this band [m] (beyond it, in a height step, they would wind up).
LEG_INTEGRATION_BAND = 0.01
#: Bounds of the command's rates used as feedforward: |dv/dt| [m/s²], |dω/dt| [rad/s²], |dh/dt| [m/s]; a step's
#: one-period difference is clipped to them.
RATE_LIMITS = np.array([1.0, 5.0, 0.2])
#: The MPC's soft constraints' slacks are in these units: inputs 0.1 (N·m or N), legs 5 mm, traction 0.1 N.
SLACK_SCALES = (0.1, 0.005, 0.1)
#: The weight of the MPC's tail slacks relative to its free steps'.
TAIL_SLACK_FRACTION = 1e-4
#: Number of heights, evenly across the legs' travel (with the defaults, every 6.25 cm, the nominal 0.375 m among
#: them), the controllers are designed at.
HEIGHT_GRID_POINTS = 5
_I = {name: i for i, name in enumerate(STATE_NAMES)}


def reduced_model(params: EWIP2Params = EWIP2Params(), height: float | None = None,
                  dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Discrete ``(Ad, Bd)`` (12×12, 12×4) of :data:`CONTROL_STATE_NAMES` about upright with both legs at ``height``
    [m], zero-order hold at ``dt`` [s] (the exact discretization, via the augmented matrix exponential); the legs'
    integrals sum ``dt`` times their errors at each step, as the controllers do."""
    A, B = model.linearize(params, height)
    A, B = A[np.ix_(_LINEAR_INDICES, _LINEAR_INDICES)], B[_LINEAR_INDICES]
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    e = scipy.linalg.expm(aug * dt)
    legs = [CONTROL_STATE_NAMES.index(name) for name in ("l_l", "l_r")]
    Ad, Bd = np.eye(n + 2), np.zeros((n + 2, m))
    Ad[:n, :n], Bd[:n] = e[:n, :n], e[:n, n:]
    Ad[n, legs[0]] = Ad[n + 1, legs[1]] = dt
    return Ad, Bd


def _acceleration_feedforward(params: EWIP2Params, height: float) -> np.ndarray:
    """(3×2): the lean θ [rad] and torque deviations (τ_l, τ_r) [N·m] that accelerate the upright robot steadily at
    dv/dt [m/s²] and dω/dt [rad/s²] (columns), from the continuous linearization at ``height``: v̇ = a, ω̇ = α,
    θ̈ = 0 with θ̇ = 0 (the lean held), solved for (θ, τ_l, τ_r)."""
    A, B = model.linearize(params, height)
    rows = [model.LINEAR_STATE_NAMES.index(n) for n in ("v", "omega", "theta_dot")]
    theta = model.LINEAR_STATE_NAMES.index("theta")
    lhs = np.column_stack([A[rows, theta], B[rows, 0], B[rows, 1]])
    return np.linalg.solve(lhs, np.eye(3)[:, :2])


def speed_zero(params: EWIP2Params = EWIP2Params(), height: float | None = None) -> float:
    """The right-half-plane zero z [rad/s] of the forward speed v from the common torque (τ_l = τ_r) on the
    linearization at ``height`` [m]: with v̇ = a θ + b τ and θ̈ = c θ + d τ there, s V = (b + a d / (s² − c)) τ, which
    vanishes at s² = c − a d / b. It bounds every causal controller's tracking of a speed step Δv: ∫(v − v_ref)² dt
    ≥ 2 Δv² / z (the bound for one real right-half-plane zero)."""
    A, B = model.linearize(params, height)
    names = model.LINEAR_STATE_NAMES
    iv, it, itd = names.index("v"), names.index("theta"), names.index("theta_dot")
    a, b, c, d = A[iv, it], B[iv, 0], A[itd, it], B[itd, 0]
    return math.sqrt(c - a * d / b)


def check_state(state: Sequence[float], t: float) -> np.ndarray:
    """An ``act`` call's arguments checked: the 20-state of :mod:`.sim`, finite, and a finite time; the state array."""
    s = np.asarray(state, dtype=float)
    if s.shape != (STATE_DIM,):
        raise ValueError(f"state must be the 20-state of ewip2.sim, shape ({STATE_DIM},), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        bad = ", ".join(f"{STATE_NAMES[i]}={float(s[i])!r}" for i in np.flatnonzero(~np.isfinite(s)))
        raise ValueError(f"state must be finite, got {bad}")
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) or not math.isfinite(t):
        raise ValueError(f"t must be a finite number of seconds, got {t!r}")
    if abs(s[_I["theta"]]) >= math.pi / 2:
        raise ValueError(f"state theta={float(s[_I['theta']])!r} is not in (-pi/2, pi/2): the robot lies flat")
    return s


def measured(state: np.ndarray, track_width: float) -> dict[str, float]:
    """What the controllers read from a 20-state: v (forward speed along the heading) [m/s], ω [rad/s], θ, θ̇, and
    the legs of a level body (mean leg ± ½ track · tan(roll)) and their rates [m, m/s]."""
    psi, roll = state[_I["psi"]], state[_I["roll"]]
    mean = 0.5 * (state[_I["l_l"]] + state[_I["l_r"]])
    mean_dot = 0.5 * (state[_I["l_l_dot"]] + state[_I["l_r_dot"]])
    half = 0.5 * track_width * math.tan(roll)
    half_dot = 0.5 * track_width * state[_I["roll_dot"]] / math.cos(roll) ** 2
    return {
        "v": state[_I["x_dot"]] * math.cos(psi) + state[_I["y_dot"]] * math.sin(psi),
        "omega": state[_I["psi_dot"]], "theta": state[_I["theta"]], "theta_dot": state[_I["theta_dot"]],
        "l_l": mean + half, "l_r": mean - half, "l_l_dot": mean_dot + half_dot, "l_r_dot": mean_dot - half_dot,
        "h": mean,
    }


def _check_weights(q: Sequence[float], r: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The diagonals of Q (12, on :data:`CONTROL_STATE_NAMES`, ≥ 0) and R (4, on the inputs, > 0), checked."""
    q, r = np.asarray(q, dtype=float), np.asarray(r, dtype=float)
    if q.shape != (12,) or not np.all(np.isfinite(q)) or np.any(q < 0):
        raise ValueError(f"q must be 12 finite non-negative weights, got {q!r}")
    if r.shape != (4,) or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError(f"r must be 4 finite positive weights, got {r!r}")
    return q, r


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class VelocityController(ABC):
    """What both controllers share: the command, the error state with its integrals, the height grid.

    Args:
        commands: the command source, ``commands(t, state) -> (v, omega, h)`` (:mod:`.commands`, :mod:`.path`).
        params: the robot the controller is designed for.
        control_dt: the period [s] at which :meth:`act` is called; the inputs are held in between.
        limits: the commands accepted (:class:`.commands.CommandLimits`); a command outside them is refused.

    After each :meth:`act`: ``last_command`` (the :class:`.commands.Command` followed) and ``last_error`` (the
    error state e of :data:`CONTROL_STATE_NAMES`).
    """

    name = "velocity"

    def __init__(self, commands: CommandSource, params: EWIP2Params = EWIP2Params(), control_dt: float = 0.01,
                 limits: CommandLimits = CommandLimits()) -> None:
        if not callable(commands):
            raise TypeError(f"commands must be a command source, commands(t, state) -> (v, omega, h); got "
                            f"{type(commands).__name__}")
        if not isinstance(params, EWIP2Params):
            raise TypeError(f"params must be an EWIP2Params, got {type(params).__name__}")
        if not (isinstance(control_dt, (int, float)) and math.isfinite(control_dt) and 0 < control_dt <= 0.1):
            raise ValueError(f"control_dt must be in (0, 0.1] s, got {control_dt!r}")
        self.commands, self.params, self.control_dt, self.limits = commands, params, float(control_dt), limits
        side = params.side
        self.heights = np.linspace(side.link_length_min, side.link_length_max, HEIGHT_GRID_POINTS)
        self.models = [reduced_model(params, h, self.control_dt) for h in self.heights]
        self._feedforward = np.array([_acceleration_feedforward(params, h) for h in self.heights])
        self.u_eq = model.equilibrium_action(params)
        self.u_max = np.array([side.tau_max, side.tau_max, side.f_in_max, side.f_in_max])
        self.reset()

    def reset(self) -> None:
        """Forget the integral states and the previous command, and reset the command source where it has a
        ``reset`` (the path follower's progress): call before each run."""
        if hasattr(self.commands, "reset"):
            self.commands.reset()
        self._last: tuple[np.ndarray, Command] | None = None  # the previous state and command
        self._u_ff = np.zeros(4)
        self._rates = np.zeros(3)
        self._s_error = 0.0
        self._leg_integrals = np.zeros(2)
        self._psi_ref: float | None = None
        self.last_command: Command | None = None
        self.last_error: np.ndarray | None = None

    def act(self, state: np.ndarray, t: float) -> np.ndarray:
        """The inputs ``(tau_l, tau_r, f_in_l, f_in_r)`` [N·m, N·m, N, N] for the 20-state ``state`` at time ``t``
        [s], following the command source's command at t (refused, naming it, when out of range)."""
        s = check_state(state, t)
        command = check_command(self.commands(float(t), s), self.params, self.limits)
        return self.control(s, command)

    def control(self, state: np.ndarray, command: Command) -> np.ndarray:
        """The inputs for an explicit, checked ``command``; advances the integral states by one period."""
        e = self.error_state(state, command)
        self.last_command, self.last_error = command, e
        return np.clip(self.u_eq + self._u_ff + self._feedback(e, command), -self.u_max, self.u_max)

    def error_state(self, state: np.ndarray, command: Command) -> np.ndarray:
        """The error e (:data:`CONTROL_STATE_NAMES`) of ``state`` from ``command``'s equilibrium, the integral
        states advanced over the period since the previous call (the previous command held over it)."""
        m = measured(state, self.params.track_width)
        psi = float(state[_I["psi"]])
        rates = np.zeros(3)  # the command's (dv/dt, dω/dt, dh/dt)
        if self._last is None:
            self._psi_ref = psi
        else:
            previous, held = self._last
            previous_legs = measured(previous, self.params.track_width)
            rates = np.clip((np.array(command) - np.array(held)) / self.control_dt, -RATE_LIMITS, RATE_LIMITS)
            mid = psi - 0.5 * _wrap(psi - previous[_I["psi"]])
            dx, dy = state[_I["x"]] - previous[_I["x"]], state[_I["y"]] - previous[_I["y"]]
            step = dx * math.cos(mid) + dy * math.sin(mid)  # the displacement along the period's mean heading
            s_max, psi_max, leg_max = INTEGRAL_LIMITS
            self._s_error = float(np.clip(self._s_error + step - held.v * self.control_dt, -s_max, s_max))
            psi_error = np.clip(_wrap(psi - self._psi_ref - held.omega * self.control_dt), -psi_max, psi_max)
            self._psi_ref = psi - float(psi_error)
            legs = np.array([previous_legs["l_l"], previous_legs["l_r"]]) - held.h
            # Conditional integration: a leg far from h (a height step) is the proportional part's to close.
            legs[np.abs(legs) > LEG_INTEGRATION_BAND] = 0.0
            self._leg_integrals = np.clip(self._leg_integrals + self.control_dt * legs, -leg_max, leg_max)
        self._last, self._rates = (state.copy(), command), rates
        # The reference of an accelerating, turning-faster, rising robot: leaning θ_ref, torques u_ff, legs at dh/dt.
        theta_ref, tau_l, tau_r = self._interpolate(self._feedforward, command.h) @ rates[:2]
        self._u_ff = np.array([tau_l, tau_r, 0.0, 0.0])
        return np.array([
            self._s_error, _wrap(psi - self._psi_ref), m["theta"] - theta_ref, m["l_l"] - command.h,
            m["l_r"] - command.h, m["v"] - command.v, m["omega"] - command.omega, m["theta_dot"],
            m["l_l_dot"] - rates[2], m["l_r_dot"] - rates[2], *self._leg_integrals,
        ])

    def acceleration_lean(self, h: float) -> float:
        """The lean [rad] per m/s² of steady forward acceleration at body height ``h`` [m] (the feedforward's)."""
        return float(self._interpolate(self._feedforward, h)[0, 0])

    def _interpolate(self, table: np.ndarray, h: float) -> np.ndarray:
        """``table`` (one entry per grid height) interpolated linearly at height ``h`` [m] (clamped to the grid)."""
        k = int(np.clip(np.searchsorted(self.heights, h) - 1, 0, len(self.heights) - 2))
        w = float(np.clip((h - self.heights[k]) / (self.heights[k + 1] - self.heights[k]), 0.0, 1.0))
        return (1 - w) * table[k] + w * table[k + 1]

    @abstractmethod
    def _feedback(self, e: np.ndarray, command: Command) -> np.ndarray:
        """The input deviation from the equilibrium and feedforward for the error ``e``."""


class LQRVelocityController(VelocityController):
    """Discrete LQR on the reduced linearization, gain-scheduled over the commanded height.

    ``u = u_eq − K(h) e``, clipped to the actuators' limits, with ``K(h)`` interpolated linearly between the gains
    of the grid heights (each the discrete LQR of :func:`reduced_model` there, minimising Σ eᵀQe + δuᵀRδu).

    Args:
        commands, params, control_dt, limits: as :class:`VelocityController`.
        q: the diagonal of Q on e (:data:`CONTROL_STATE_NAMES`' order and units).
        r: the diagonal of R on the input deviations (τ_l, τ_r [N·m], F_l, F_r [N]).
    """

    name = "lqr"

    #: State weights on the errors of :data:`CONTROL_STATE_NAMES`: v and ω tracked, the legs held tight.
    DEFAULT_Q = (10.0, 1.0, 1.0, 2000.0, 2000.0, 100.0, 5.0, 0.1, 1.0, 1.0, 1e4, 1e4)
    #: Input weights on (τ_l, τ_r, F_l, F_r): torques dear (0.5 N·m, and less before the wheels slip).
    DEFAULT_R = (20.0, 20.0, 0.1, 0.1)

    def __init__(self, commands: CommandSource, params: EWIP2Params = EWIP2Params(), control_dt: float = 0.01,
                 limits: CommandLimits = CommandLimits(), q: Sequence[float] = DEFAULT_Q,
                 r: Sequence[float] = DEFAULT_R) -> None:
        q, r = _check_weights(q, r)
        self.q, self.r = q, r
        super().__init__(commands, params, control_dt, limits)
        self.gains = np.array([dlqr(Ad, Bd, np.diag(q), np.diag(r)) for Ad, Bd in self.models])

    def gain(self, h: float) -> np.ndarray:
        """``K(h)`` (4×12): the grid's gains interpolated linearly at height ``h`` [m]."""
        return self._interpolate(self.gains, h)

    def _feedback(self, e: np.ndarray, command: Command) -> np.ndarray:
        return -self.gain(command.h) @ e


class MPCVelocityController(VelocityController):
    """Linear MPC in CVXPY on the reduced linearization, with the actuator, leg and no-slip constraints.

    **Prediction.** Dual mode (the closed-loop paradigm): over the horizon the inputs are the LQR's plus free
    perturbations, ``δu_i = −K e_i + c_i``, with ``c_i`` free for the first ``control_horizon`` steps and zero after.
    With K the discrete LQR of (Q, R) and P its Riccati solution, the infinite-horizon cost
    Σ eᵀQe + δuᵀRδu is then exactly ``e₀ᵀPe₀ + Σ c_iᵀ(R + BᵀPB)c_i``: the QP minimises the perturbations the
    constraints need, and where none is active it is the LQR. The command is held over the horizon (a joystick
    gives no preview).

    **Constraints**, at every predicted step i = 0 … ``horizon`` − 1 (the legs at 1 … ``horizon``):

    * the torques |τ| ≤ ``tau_max`` and leg forces |F| ≤ ``f_in_max``: hard on the free steps, soft beyond (there the
      LQR's inputs follow from the prediction and might not be held);
    * the legs in [link_length_min + leg_margin, link_length_max − leg_margin] (soft);
    * no slip (soft): each wheel's traction within its friction cone, |F_x| ≤ κ N − N₀ κ (1 − √(1 − (a_y / μg)²)),
      κ = ``traction_margin`` · μ (μ the ground's friction), both sides linear in the prediction:

      - the traction ``F_x = (τ − I_w φ̈) / R`` from the wheel's own rotation (φ̈ its angular acceleration,
        (v̇ ∓ ω̇ · track/2) / R rolling, from the continuous linearization);
      - the normal load ``N = (m_w + m_r) g + F``: the leg's force carries the body onto the wheel and its rod
        (upright, the wheel on the ground; to first order the pitch adds nothing). N₀ is its value at the
        equilibrium. So the constraint also keeps each wheel on the ground (N ≥ |F_x| / κ ≥ 0): a leg retracted
        faster than gravity pulls the wheel and rod along would lift them. A further row keeps N ≥
        ``min_load_fraction`` · N₀, so that the wheel keeps grip to balance with;
      - the last term leaves room for the turn's sideways friction, M a_y shared as the loads (a_y = v ω, the
        commanded lateral acceleration), taken at the equilibrium load N₀ (κ must be a constant of the QP).

      PyBullet's contacts give the same traction and load to 1 % (tests/test_ewip2_control.py).

    The soft constraints' slacks (in the units of :data:`SLACK_SCALES`) are weighted ``slack_weight``, quadratically
    and a hundredth of it linearly, so the QP is always feasible. The legs and the traction have one slack over the
    free steps and one over the LQR's tail, which costs :data:`TAIL_SLACK_FRACTION` as much: from a large error
    (a height step) the tail must break its constraints somewhere, and that must not buy a violation now, at the
    inputs applied. One QP per grid height (the nearest to the commanded h is solved), each built once in
    CVXPY (DPP, parameters: the error state, the feedforward torques, the height and the traction bounds) and solved
    through the planar MPC's DAQP fast path (:class:`ewip_bullet.controllers.mpc.DaqpQP`: CVXPY's DAQP data read
    once, each step one matrix-vector product and a DAQP solve). When a solve fails the LQR part alone acts.

    Args:
        commands, params, control_dt, limits: as :class:`VelocityController`.
        q, r: the diagonals of Q (on e, :data:`CONTROL_STATE_NAMES`) and R (on τ_l, τ_r, F_l, F_r).
        horizon: prediction steps (of ``control_dt``; 25: 0.25 s).
        control_horizon: free perturbation steps (4: 16 variables, and the five slacks).
        traction_margin: the fraction of the friction cone allowed (μ N times it).
        min_load_fraction: each wheel's normal load is kept above this fraction of N₀, so that it stays pressed
            on the ground with traction to balance (a leg retracted fast unloads its wheel).
        leg_margin: the margin [m] kept inside the legs' travel.
        slack_weight: ρ, the weight of the soft constraints' slacks.
        solver_options: DAQP settings.

    After each :meth:`act`: ``last_status`` (DAQP's status, ``/lqr`` appended when the LQR acted alone),
    ``last_slack`` (the slacks, in units of :data:`SLACK_SCALES`: the tail's inputs; the legs' and the traction's
    over the free steps and over the tail) and
    ``last_traction`` (at the first step, each wheel's predicted traction F_x and normal load N [N], left and right).
    ``compile_time``: the seconds building the QPs took.
    """

    name = "mpc"

    #: The LQR's weights but the torques four times cheaper: the constraints, not R, keep the wheels from slipping.
    DEFAULT_Q = LQRVelocityController.DEFAULT_Q
    DEFAULT_R = (5.0, 5.0, 0.1, 0.1)

    def __init__(self, commands: CommandSource, params: EWIP2Params = EWIP2Params(), control_dt: float = 0.01,
                 limits: CommandLimits = CommandLimits(), q: Sequence[float] = DEFAULT_Q,
                 r: Sequence[float] = DEFAULT_R, horizon: int = 25, control_horizon: int = 4,
                 traction_margin: float = 0.9, min_load_fraction: float = 0.25, leg_margin: float = 0.01,
                 slack_weight: float = 1e5,
                 solver_options: dict | None = None) -> None:
        q, r = _check_weights(q, r)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        if (isinstance(control_horizon, bool) or not isinstance(control_horizon, (int, np.integer))
                or not 1 <= control_horizon <= horizon):
            raise ValueError(f"control_horizon must be an integer in [1, horizon={horizon}], got {control_horizon!r}")
        if not (isinstance(traction_margin, (int, float)) and 0 < traction_margin <= 1):
            raise ValueError(f"traction_margin must be in (0, 1], got {traction_margin!r}")
        if not (isinstance(min_load_fraction, (int, float)) and 0 <= min_load_fraction < 1):
            raise ValueError(f"min_load_fraction must be in [0, 1), got {min_load_fraction!r}")
        if not (isinstance(leg_margin, (int, float)) and 0 <= leg_margin < limits.height_margin):
            raise ValueError(f"leg_margin must be in [0, {limits.height_margin}) m (the commands' height margin), "
                             f"got {leg_margin!r}")
        if not (isinstance(slack_weight, (int, float)) and math.isfinite(slack_weight) and slack_weight > 0):
            raise ValueError(f"slack_weight must be a finite number > 0, got {slack_weight!r}")
        self.q, self.r = q, r
        self.horizon, self.control_horizon = int(horizon), int(control_horizon)
        self.traction_margin, self.min_load_fraction = float(traction_margin), float(min_load_fraction)
        self.leg_margin, self.slack_weight = float(leg_margin), float(slack_weight)
        super().__init__(commands, params, control_dt, limits)
        side = params.side
        self._kappa = self.traction_margin * side.ground_friction
        #: Each wheel's normal load at the equilibrium, N₀ = (m_w + m_r) g + F_eq [N].
        self.static_load = (side.wheel_mass + side.rod_mass) * side.gravity + float(self.u_eq[2])

        t0 = time.perf_counter()
        self._qps = [self._build_qp(h, Ad, Bd, solver_options or {}) for h, (Ad, Bd) in zip(self.heights, self.models)]
        self.compile_time = time.perf_counter() - t0

    # ----------------------------------------------------------------- building
    def _build_qp(self, height: float, Ad: np.ndarray, Bd: np.ndarray, options: dict) -> dict:
        from ...controllers.mpc import DaqpQP, condensed_matrices, cp

        n, nu = Bd.shape
        p, m = self.horizon, self.control_horizon
        Q, R = np.diag(self.q), np.diag(self.r)
        P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
        K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        closed = Ad - Bd @ K
        Phi, G = condensed_matrices(closed, Bd, p, p)
        G = G[:, :m * nu]  # c_i = 0 from step m on
        # The states at steps 0 … p−1 (where the inputs act) and the inputs δu_i = −K e_i + c_i there.
        E0 = np.vstack([np.eye(n), Phi[:(p - 1) * n]])
        G0 = np.vstack([np.zeros((n, m * nu)), G[:(p - 1) * n]])
        Kbig = np.kron(np.eye(p), K)
        Tc = np.zeros((p * nu, m * nu))
        Tc[:m * nu] = np.eye(m * nu)
        Ux, Uc = -Kbig @ E0, -Kbig @ G0 + Tc  # δU = Ux e0 + Uc C
        Tx, Tcm, Nx, Nc = _traction_and_load(self.params, height, p, E0, G0, Ux, Uc)
        side, kappa = self.params.side, self._kappa

        e0 = cp.Parameter(n, name="e0")
        tau_ff = cp.Parameter(2, name="tau_ff")
        h = cp.Parameter(1, name="h")
        traction_hi = cp.Parameter(2, name="traction_hi")
        traction_lo = cp.Parameter(2, name="traction_lo")
        C = cp.Variable(m * nu, name="perturbations")
        eps = cp.Variable(5, name="slacks", nonneg=True)  # late inputs; legs, traction: free steps, tail
        W = R + Bd.T @ P @ Bd
        H = np.kron(np.eye(m), 0.5 * (W + W.T))
        # The tail's slacks cost TAIL_SLACK_FRACTION of the free steps': the free steps' inputs are the ones applied,
        # the tail is re-planned (from a large error the LQR's tail must break its constraints somewhere).
        tail = TAIL_SLACK_FRACTION
        rho = self.slack_weight * np.array([tail, 1.0, tail, 1.0, tail])
        objective = (cp.quad_form(C, cp.psd_wrap(H)) + cp.sum(cp.multiply(rho, cp.square(eps)))
                     + 0.01 * rho @ eps)

        # Each slack is in units of its constraint's scale (SLACK_SCALES), so that one weight serves all three.
        in_scale, leg_scale, traction_scale = SLACK_SCALES
        du = Ux @ e0 + Uc @ C
        spread_ff = np.kron(np.ones((p, 1)), np.eye(nu)[:, :2])  # the feedforward torques at every step
        upper = np.tile(self.u_max - self.u_eq, p) - spread_ff @ tau_ff
        lower = np.tile(-self.u_max - self.u_eq, p) - spread_ff @ tau_ff
        free, late = slice(0, m * nu), slice(m * nu, p * nu)
        constraints = [du[free] <= upper[free], du[free] >= lower[free]]
        if p > m:
            constraints += [du[late] <= upper[late] + in_scale * eps[0], du[late] >= lower[late] - in_scale * eps[0]]
        # The legs and the traction each have two slacks: one for the free steps, one for the LQR's tail after
        # them (one slack for all steps would let the free steps violate as much as the tail must).
        early = np.tile(np.arange(p) < m, 2)  # of the rows below: left's p steps, then right's
        pick = np.zeros((2 * p, p * n))  # the legs at steps 1 … p, left then right
        for row, (i, name) in enumerate([(i, name) for name in ("l_l", "l_r") for i in range(p)]):
            pick[row, i * n + CONTROL_STATE_NAMES.index(name)] = 1.0
        leg = (pick @ Phi) @ e0 + (pick @ G) @ C + np.ones((2 * p, 1)) @ h
        leg_slack = leg_scale * (early * eps[1] + ~early * eps[2])
        constraints += [leg <= side.link_length_max - self.leg_margin + leg_slack,
                        leg >= side.link_length_min + self.leg_margin - leg_slack]
        # F_ref + F_dev ≤ κ (N₀ + N_dev) − r and −(F_ref + F_dev) ≤ κ (N₀ + N_dev) − r, the parameters
        # traction_hi = κ N₀ − r − F_ref and traction_lo = −(κ N₀ − r + F_ref).
        traction, load = Tx @ e0 + Tcm @ C, Nx @ e0 + Nc @ C
        spread_wheels = np.kron(np.eye(2), np.ones((p, 1)))  # each wheel's bound at its p steps
        traction_slack = traction_scale * (early * eps[3] + ~early * eps[4])
        constraints += [traction - kappa * load <= spread_wheels @ traction_hi + traction_slack,
                        traction + kappa * load >= spread_wheels @ traction_lo - traction_slack,
                        load >= (self.min_load_fraction - 1.0) * self.static_load - traction_slack]
        problem = cp.Problem(cp.Minimize(objective), constraints)
        if not problem.is_dpp():  # pragma: no cover - a construction error
            raise RuntimeError("the MPC's problem is not DPP; CVXPY would recompile it every step")
        fast = DaqpQP(problem, [e0, tau_ff, h, traction_hi, traction_lo], [C, eps], options)
        return {"K": K, "fast": fast, "problem": problem,
                "first_step": (Tx[[0, p]], Tcm[[0, p]], Nx[[0, p]], Nc[[0, p]])}

    # ------------------------------------------------------------------ acting
    def reset(self) -> None:
        super().reset()
        self.last_status = "none"
        self.last_slack = None
        self.last_traction = None

    def traction_reserve(self, command: Command) -> float:
        """The friction [N] each wheel's cone keeps for ``command``'s turn: κ N₀ (1 − √(1 − (a_y / μg)²)), a_y = v ω."""
        side = self.params.side
        lateral = min(1.0, abs(command.v * command.omega) / (side.ground_friction * side.gravity))
        return self._kappa * self.static_load * (1.0 - math.sqrt(1.0 - lateral**2))

    def _feedback(self, e: np.ndarray, command: Command) -> np.ndarray:
        from ...controllers.mpc import DAQP_STATUS, cp

        k = int(np.argmin(np.abs(self.heights - command.h)))
        qp = self._qps[k]
        # The reference's own traction (its feedforward torques and wheel accelerations), each wheel's.
        side, half = self.params.side, self.params.track_width / 2
        a, alpha = self._rates[:2]
        wheel_accel = np.array([a - half * alpha, a + half * alpha]) / side.wheel_radius
        reference = (self._u_ff[:2] - side.wheel_inertia * wheel_accel) / side.wheel_radius
        room = self._kappa * self.static_load - self.traction_reserve(command)
        theta = np.concatenate([e, self._u_ff[:2], [command.h], room - reference, -(room + reference)])
        z, _, flag, _ = qp["fast"].solve(theta)
        status = DAQP_STATUS.get(int(flag), cp.SOLVER_ERROR)
        z = np.asarray(z, dtype=float)
        C = z[qp["fast"].slices[0]]
        du = -qp["K"] @ e
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and np.all(np.isfinite(C)):
            du = du + C[:4]
            self.last_status = status
            self.last_slack = z[qp["fast"].slices[1]].copy()
            Tx, Tc, Nx, Nc = qp["first_step"]
            self.last_traction = (reference + Tx @ e + Tc @ C, self.static_load + Nx @ e + Nc @ C)
        else:
            self.last_status, self.last_slack, self.last_traction = f"{status}/lqr", None, None
        return du


def _traction_and_load(params: EWIP2Params, height: float, p: int, E0, G0, Ux, Uc):
    """Each wheel's traction and normal-load deviations over the ``p`` steps of the prediction, linear in the error
    ``e0`` and the perturbations ``C``: traction ``Tx e0 + Tcm C``, load ``Nx e0 + Nc C`` (rows: the left wheel's
    ``p`` steps, then the right's). The traction is F = (τ − I_w φ̈) / R with φ̈ = (v̇ ∓ ω̇ w/2) / R on the
    continuous model; the load deviation is the leg force's (it carries the body onto the wheel)."""
    Ac, Bc = _continuous_control_model(params, height)
    nu = Bc.shape[1]
    side, half = params.side, params.track_width / 2
    iv, iw = CONTROL_STATE_NAMES.index("v"), CONTROL_STATE_NAMES.index("omega")
    traction_x, traction_u = [], []
    for wheel, sign in ((0, 1.0), (1, -1.0)):  # left: v − ω w/2, right: v + ω w/2
        accel_x = (Ac[iv] - sign * half * Ac[iw]) / side.wheel_radius
        accel_u = (Bc[iv] - sign * half * Bc[iw]) / side.wheel_radius
        traction_x.append(-side.wheel_inertia * accel_x / side.wheel_radius)
        traction_u.append((np.eye(nu)[wheel] - side.wheel_inertia * accel_u) / side.wheel_radius)
    Fx = np.vstack([np.kron(np.eye(p), row[None, :]) for row in traction_x])  # (2p, p·n): left's p, right's p
    Fu = np.vstack([np.kron(np.eye(p), row[None, :]) for row in traction_u])  # (2p, p·nu)
    legs_u = np.vstack([np.kron(np.eye(p), np.eye(nu)[[2 + wheel]]) for wheel in (0, 1)])  # (2p, p·nu)
    return Fx @ E0 + Fu @ Ux, Fx @ G0 + Fu @ Uc, legs_u @ Ux, legs_u @ Uc


def _continuous_control_model(params: EWIP2Params, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A, B)`` over :data:`CONTROL_STATE_NAMES` (the legs' integrals: their errors' rates)."""
    A, B = model.linearize(params, height)
    A, B = A[np.ix_(_LINEAR_INDICES, _LINEAR_INDICES)], B[_LINEAR_INDICES]
    n = len(CONTROL_STATE_NAMES)
    Ac, Bc = np.zeros((n, n)), np.zeros((n, 4))
    Ac[:10, :10], Bc[:10] = A, B
    Ac[10, CONTROL_STATE_NAMES.index("l_l")] = Ac[11, CONTROL_STATE_NAMES.index("l_r")] = 1.0
    return Ac, Bc
