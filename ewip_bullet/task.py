"""The tracking task's definitions, in one place: what a policy observes, what it is
rewarded for, when the robot has fallen, where it starts, and what counts as a success.

Every user reads them from here: the Gymnasium env (both backends), the controller
returned by :func:`~ewip_bullet.controllers.load_policy`, the runner, the training
callbacks, the evaluation and the tests.

The planar robot's own definitions (its state's length, the fall, the bounds, the blown-up state, the rest
state and the start distribution) are :mod:`ewip_bullet.robots.ewip.task`'s, read here too.

The functions work on one robot (a ``(10,)`` state) or on a batch (``(N, 10)``), so the
batched analytic backend shares them with the PyBullet env instead of copying them.

==========================  =====================================================================
name                        definition
==========================  =====================================================================
:data:`FALL_ANGLE`          |θ| beyond which the robot has fallen (the paper's eq. 29)
:data:`MAX_ABS_X`           |x| beyond which the robot is out of bounds (eq. 29)
:data:`SUCCESS_TOLERANCE`   final |x − goal| of a successful episode [m]
:data:`SETTLE_BAND`         |x − goal| within which the robot counts as arrived [m]
:func:`rest_state`          upright at rest on the ground, nominal link length
:class:`StartDistribution`  the start perturbation (uniform θ, θ̇, x); :data:`DEFAULT_START`
:func:`goal`                ``x_ref`` at the planned end of a run (the trajectory's end)
:func:`final_x_error`       |x − goal|
:func:`is_success`          no fall and a final error within :data:`SUCCESS_TOLERANCE`
:class:`Observation`        the observation: 10-state + ``error_history`` error pairs (+ options)
:class:`Reward`             the per-step reward and its terms (``default`` or ``paper``)
==========================  =====================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from . import schema
from .arrays import array_namespace
from .robots.ewip.params import EWIPParams
from .robots.ewip.task import (DEFAULT_START, FALL_ANGLE, MAX_ABS_X, MAX_SPEED, STATE_DIM, StartDistribution,
                               diverged, fell, out_of_bounds, rest_state)
from .trajectory import Trajectory

__all__ = [
    "STATE_DIM", "FALL_ANGLE", "MAX_ABS_X", "SUCCESS_TOLERANCE", "SETTLE_BAND", "rest_state",
    "StartDistribution", "DEFAULT_START", "goal", "final_x_error", "is_success",
    "Observation", "Reward", "REWARD_KINDS", "COST_TERMS", "fell", "out_of_bounds", "diverged", "MAX_SPEED",
    "array_namespace", "control_steps", "control_step_at", "reference_table", "step_outcome", "ActionFilter",
    "PlanarTracking", "ObservationBuffer",
]

#: Final |x − goal| [m] within which an episode that did not fall is a success.
SUCCESS_TOLERANCE = 0.10
#: The env's control period when none is given [s] (the paper's DDPG: 0.05; its PPO: 0.01).
DEFAULT_CONTROL_DT = 0.05

#: |x − goal| [m] within which the robot counts as arrived (settling time).
SETTLE_BAND = 0.05


class _FLOATS:
    """The few array functions the definitions below use, on Python floats (the one-robot fast paths)."""

    abs = staticmethod(abs)
    exp = staticmethod(math.exp)
    tanh = staticmethod(math.tanh)

    @staticmethod
    def where(condition, a, b):
        return a if condition else b

    @staticmethod
    def logical_and(a, b):
        return a and b

    @staticmethod
    def logical_or(a, b):
        return a or b

    @staticmethod
    def logical_not(a):
        return not a


def goal(trajectory: Trajectory, t_end: float | None = None) -> float:
    """Where a run that ends at ``t_end`` (default: the trajectory's end) should be: ``x_ref(t_end)``.

    A run that falls early is judged against this planned goal, not the reference where it fell."""
    return float(trajectory.x_ref(trajectory.duration if t_end is None else min(float(t_end), trajectory.duration)))


def final_x_error(x_final: float, trajectory: Trajectory, t_end: float | None = None) -> float:
    """|x − goal| [m] with :func:`goal`: the final tracking error of every table, test and callback."""
    return float(abs(float(x_final) - goal(trajectory, t_end)))


def control_step_at(t, control_dt: float):
    """The first control step at or after time ``t`` [s] (an int; int32 for a JAX ``t``): where a push
    at ``t`` comes, and (at the duration) where an episode ends."""
    xp = array_namespace(t)
    if xp is np:
        return math.ceil(t / control_dt - 1e-9)
    return xp.ceil(t / control_dt - 1e-9).astype(xp.int32)


def control_steps(trajectory: Trajectory, control_dt: float) -> int:
    """The control steps of an episode on ``trajectory``: its duration in whole steps (at least 1)."""
    return max(1, control_step_at(trajectory.duration, control_dt))


def reference_table(trajectory: Trajectory, control_dt: float, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference ``(x_ref, z_ref)`` and its velocity at the control instants t_k = k·control_dt,
    k = 0 … rows − 1 (held at the end point past the trajectory's end): the table every env looks the
    reference up in by step index, one robot's or each of a batch's."""
    ts = np.arange(rows) * control_dt
    ref = np.stack([trajectory.x_ref(ts), trajectory.z_ref(ts)], axis=1).astype(float)
    return ref, np.asarray(trajectory.velocity(ts), dtype=float)


def physics_error_terms(reward_fn: "Reward") -> dict[str, float]:
    """The reward terms of a step whose physics stopped being finite: no cost, the error penalty."""
    terms = {name: 0.0 for name in ("reward_alive", "reward_precision", "cost_total", "cost_saturated")}
    terms.update({f"cost_{term}": 0.0 for term in COST_TERMS})
    terms["reward_penalty"] = reward_fn.physics_error_penalty
    return terms


def rms_x_error(x_errors) -> float:
    """The RMS x tracking error [m] of an episode: over its every control step, t = 0 included (the
    runner's log, the eval table, the statistics and the training evaluation all read it here)."""
    e = np.asarray(x_errors, dtype=float)
    return float(np.sqrt(np.mean(e * e)))


def is_success(did_fall: bool, final_error: float, tolerance: float = SUCCESS_TOLERANCE) -> bool:
    """An episode succeeds when the robot did not fall and ends within ``tolerance`` of the goal."""
    return (not bool(did_fall)) and math.isfinite(final_error) and abs(final_error) <= tolerance


class ActionFilter:
    """A first-order low-pass filter on the normalised action, as upkie's ``LowPassFilterAction``:
    the robot gets ``u_k = u_{k−1} + α·(a_k − u_{k−1})`` with ``α = control_dt / (time_constant +
    control_dt)`` (the backward-Euler step of ``T·u̇ = a − u``) and ``u = 0`` at reset. It smooths the
    torque a policy commands (a smoothing lever of the tracking ablation; not in the paper). It is part
    of the controller: the env applies it where it steps the robot, and a loaded policy applies it
    where it acts, so the two agree. The reward's action terms see ``u``, what the robot gets.

    ``time_constant`` 0 is no filter (``α = 1``). Works on floats, numpy and JAX arrays alike.
    """

    def __init__(self, time_constant: float, control_dt: float) -> None:
        self.time_constant = schema.number(time_constant, "action_filter (the filter's time constant [s])", lo=0.0)
        self.control_dt = schema.number(control_dt, "control_dt", lo=0.0, lo_open=True)
        self.alpha = self.control_dt / (self.time_constant + self.control_dt)

    @classmethod
    def from_options(cls, options: dict[str, Any] | None) -> "ActionFilter | None":
        """The filter an env's keyword arguments ask for (``action_filter``, ``control_dt``), or None."""
        options = options or {}
        time_constant = options.get("action_filter", 0.0)
        if time_constant is None:
            return None
        flt = cls(time_constant, float(options.get("control_dt", DEFAULT_CONTROL_DT)))
        return flt if flt.time_constant > 0 else None

    def __call__(self, action, previous):
        """The filtered action ``u_k`` from the policy's ``action`` and the last filtered ``previous``."""
        return previous + self.alpha * (action - previous)

    def __repr__(self) -> str:
        return f"ActionFilter(time_constant={self.time_constant!r}, control_dt={self.control_dt!r})"


class ObservationBuffer:
    """The buffer every observation builder keeps, written once: ``reset`` (all rows, or the ``mask`` rows of a
    batch) and ``step`` build into one float64 array, ``current``, from the subclass's pure ``initial(state,
    reference, ahead)`` and ``advance(previous, state, reference, ahead)``; ``state_dim`` and ``reference_dim``
    are the lengths it checks. The returned array is the builder's own: copy or cast it before keeping it."""

    state_dim: int
    reference_dim: int
    dim: int
    _buf: np.ndarray | None = None

    def reset(self, state: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None,
              ahead: np.ndarray | None = None) -> np.ndarray:
        state = np.asarray(state, dtype=float)
        reference = np.asarray(reference, dtype=float)
        if (state.shape[-1] != self.state_dim or reference.shape[-1] != self.reference_dim
                or state.shape[:-1] != reference.shape[:-1]):
            raise ValueError(f"{type(self).__name__}.reset: need state (..., {self.state_dim}) and reference "
                             f"(..., {self.reference_dim}), got {state.shape} and {reference.shape}")
        shape = state.shape[:-1] + (self.dim,)
        if self._buf is None or self._buf.shape != shape:
            self._buf, mask = np.zeros(shape), None
        fresh = self.initial(state, reference, None if ahead is None else np.asarray(ahead, dtype=float))
        if mask is None:
            self._buf[...] = fresh
        else:
            self._buf[mask] = fresh[mask]
        return self._buf

    @property
    def current(self) -> np.ndarray:
        """The last observation built (the builder's buffer)."""
        if self._buf is None:
            raise RuntimeError(f"{type(self).__name__}.current before reset")
        return self._buf

    def step(self, state: np.ndarray, reference: np.ndarray, ahead: np.ndarray | None = None) -> np.ndarray:
        if self._buf is None:
            raise RuntimeError(f"{type(self).__name__}.step before reset")
        ahead = None if ahead is None else np.asarray(ahead, dtype=float)
        self._buf[...] = self.advance(self._buf, np.asarray(state, dtype=float), np.asarray(reference, dtype=float),
                                      ahead)
        return self._buf


class Observation(ObservationBuffer):
    """The observation a policy sees: the 10-state, then ``error_history`` pairs
    ``(x_ref − x, z_ref − z)``, most recent first (the paper's eq. 28 for 6 pairs), then (an
    option, empty by default) ``len(preview)`` preview errors ``x_ref(t + p·control_dt) − x``.

    ``reset`` fills the whole history with the current error; each ``step`` ages it by one
    control step. Works on one robot (``state`` of shape ``(10,)``, ``reference`` ``(2,)``)
    or a batch (``(N, 10)``, ``(N, 2)``; ``reset(..., mask)`` resets only the masked rows).
    The returned array is the builder's own float64 buffer: copy or cast it before keeping it.

    Options (departures from the paper's eq. 28, off by default; the defaults give exactly the
    observation above):

    - ``relative=True``: entry 0 is ``x − x_ref`` instead of ``x`` and entry 3 (``φ``) is 0: the
      dynamics depend on neither absolute x nor φ, so a policy cannot memorise one trajectory by them.
    - ``preview=(p1, p2, …)``: positive control-step offsets; ``ahead`` (``(…, len(preview))``,
      the reference x at ``t + p_i·control_dt``, held after the trajectory's end) must then be given
      to ``reset`` and ``step``, and ``x_ref(t + p_i·dt) − x`` is appended (a preview of the
      reference, as the MPC has). :meth:`ahead_from_trajectory` and :meth:`ahead_from_table` build it.
    - ``integral_dt=dt`` (the control period [s]): the integral of the x error, ``Σ e_x·dt`` over
      the episode's steps [m·s] (0 at reset, then the error after each step), is appended last:
      the integral action zero steady-state error needs (a PI's I term, or an LQR with an
      integrator state).
    """

    state_dim = STATE_DIM
    reference_dim = 2

    def __init__(self, error_history: int = 0, relative: bool = False, preview: Any = (),
                 integral_dt: float | None = None) -> None:
        if isinstance(error_history, bool) or not isinstance(error_history, (int, np.integer)) or error_history < 0:
            raise ValueError(f"error_history must be a non-negative integer, got {error_history!r}")
        if not isinstance(relative, (bool, np.bool_)):
            raise ValueError(f"relative_observation must be true or false, got {relative!r}")
        try:
            preview = tuple(preview)
        except TypeError:
            raise ValueError(f"reference_preview must be a list of positive integers, got {preview!r}") from None
        if not all(isinstance(p, (int, np.integer)) and not isinstance(p, bool) and p >= 1 for p in preview):
            raise ValueError(f"reference_preview must be a list of positive integers (control steps), got {preview!r}")
        if integral_dt is not None:
            integral_dt = schema.number(integral_dt, "integral_dt (the control period)", lo=0.0, lo_open=True)
        self.error_history = int(error_history)
        self.relative = bool(relative)
        self.preview = tuple(int(p) for p in preview)
        self.integral_dt = integral_dt
        self._preview_arr = np.array(self.preview, dtype=np.int64)
        self._eh_end = STATE_DIM + 2 * self.error_history
        self.dim = self._eh_end + len(self.preview) + (integral_dt is not None)
        self._buf: np.ndarray | None = None

    @classmethod
    def from_options(cls, error_history: int = 0, options: dict[str, Any] | None = None) -> "Observation":
        """The builder of an env's keyword arguments (``relative_observation``, ``reference_preview``;
        absent keys take the defaults), as a policy's ``env_kwargs`` holds them."""
        options = options or {}
        integral = options.get("integral_error", False)
        if not isinstance(integral, (bool, np.bool_)):
            raise ValueError(f"integral_error must be true or false, got {integral!r}")
        return cls(error_history, relative=options.get("relative_observation", False),
                   preview=options.get("reference_preview", ()) or (),
                   integral_dt=float(options.get("control_dt", DEFAULT_CONTROL_DT)) if integral else None)

    def ahead_from_trajectory(self, trajectory: Trajectory, t: float, control_dt: float) -> np.ndarray | None:
        """``ahead`` for one robot at time ``t`` (``None`` without a preview)."""
        if not self.preview:
            return None
        return np.asarray(trajectory.x_ref(float(t) + control_dt * self._preview_arr), dtype=float)

    def ahead_from_table(self, ref_x: np.ndarray, k, last) -> np.ndarray | None:
        """``ahead`` from a tabulated reference x ``ref_x`` (``(steps + 1,)`` or ``(N, steps + 1)``) at
        control step(s) ``k``, clamped at ``last`` (the held end point's index); ``None`` without a preview."""
        if not self.preview:
            return None
        idx = self.preview_steps(k, last)
        if np.ndim(ref_x) == 1:
            return ref_x[idx]
        return np.take_along_axis(ref_x, idx, axis=-1)

    def preview_steps(self, k, last):
        """The control steps the preview looks at from step(s) ``k``: ``min(k + p, last)`` for each offset ``p``
        (``(…, len(preview))``; ``last``: the held end point's step). Numpy or JAX ints."""
        xp = array_namespace(k, last)
        return xp.minimum(xp.asarray(k)[..., None] + self._preview_arr, xp.asarray(last)[..., None])

    def _front(self, state, reference):
        """The first 10 entries: the state, or with ``relative`` x − x_ref and φ = 0."""
        if not self.relative:
            return state
        xp = array_namespace(state, reference)
        zero = 0.0 * state[..., :1]
        return xp.concatenate([state[..., :1] - reference[..., :1], state[..., 1:3], zero, state[..., 4:]], axis=-1)

    def _preview_part(self, state, ahead):
        if not self.preview:
            return state[..., :0]
        if ahead is None:
            raise ValueError("Observation: this observation has a reference preview; pass ahead=")
        return ahead - state[..., :1]

    def initial(self, state, reference, ahead=None):
        """The first observation of an episode, a new array (numpy or JAX, as the inputs): the
        history filled with the current error. The pure form of :meth:`reset`."""
        xp = array_namespace(state, reference, ahead)
        e = reference - state[..., :2]
        history = xp.concatenate([e] * self.error_history, axis=-1) if self.error_history else state[..., :0]
        integral = 0.0 * state[..., :1] if self.integral_dt is not None else state[..., :0]
        return xp.concatenate([self._front(state, reference), history, self._preview_part(state, ahead), integral],
                              axis=-1)

    def advance(self, previous, state, reference, ahead=None):
        """The next observation after ``previous``, a new array: the history aged by one control step,
        most recent first. The pure form of :meth:`step`."""
        xp = array_namespace(previous, state, reference, ahead)
        if self.error_history:
            e = reference - state[..., :2]
            history = xp.concatenate([e, previous[..., STATE_DIM:self._eh_end - 2]], axis=-1)
        else:
            history = state[..., :0]
        if self.integral_dt is not None:
            integral = previous[..., -1:] + (reference[..., :1] - state[..., :1]) * self.integral_dt
        else:
            integral = state[..., :0]
        return xp.concatenate([self._front(state, reference), history, self._preview_part(state, ahead), integral],
                              axis=-1)

    def like(self) -> "Observation":
        """A new builder of the same observation (its own buffer): the core's for the measured state."""
        return Observation(self.error_history, relative=self.relative, preview=self.preview,
                           integral_dt=self.integral_dt)



#: The reward terms reported in ``info`` (each also ``cost_<term>``).
COST_TERMS = ("theta", "theta_dot", "action", "x_error", "z_error", "velocity_error", "action_rate")
#: The ``info`` reward terms whose episode sums a training run logs (``episodes.csv``), for either learner.
LOGGED_REWARD_TERMS = ("cost_theta", "cost_theta_dot", "cost_action", "cost_x_error", "cost_z_error",
                       "cost_velocity_error", "cost_total", "reward_alive", "reward_penalty")
#: ``"default"``: the env's reading of eq. 30–32 (absolute values, a velocity-tracking error,
#: saturated); ``"paper"``: eq. 30–32 as printed (signed terms, raw velocities, unsaturated).
REWARD_KINDS = ("default", "paper", "quadratic")


@dataclass(frozen=True)
class Reward:
    """The per-step reward (see :mod:`ewip_bullet.envs.ewip_env` for the table and the readings).

    ``kind="default"``::

        cost = θw·θ² + θ̇w·θ̇² + aw·(|a0| + |a1|) + xw·|e_x| + zw·|e_z| + vw·(|ẋ − ẋ_ref| + |ż − ż_ref|)
             + rw·(|a0 − a0'| + |a1 − a1'|)
        reward = alive − alive·tanh(cost / alive) + precision + penalty        (saturate_cost=True)
        reward = alive − cost + precision + penalty                            (saturate_cost=False)
        precision = pw·exp(−(e_x / ps)²)

    ``kind="paper"`` (eq. 31 as printed, unsaturated)::

        cost = θw·θ² + θ̇w·θ̇² + aw·(τ + F_in) + xw·e_x + zw·e_z + vw·(ẋ + ż)

    with τ, F_in the normalised actions and ``ẋ, ż`` the velocities of the previous state. The penalty
    (eq. 32) is ``−fall_penalty`` for a fall, else ``−out_of_bounds_penalty`` out of bounds.

    ``kind="quadratic"`` (not in the paper; unsaturated): the LQR's kind of cost, with a gradient at
    every distance from the goal where the saturated or absolute-value costs go flat or constant::

        cost = θw·θ² + θ̇w·θ̇² + aw·(a0² + a1²) + xw·e_x² + zw·e_z² + vw·((ẋ − ẋ_ref)² + (ż − ż_ref)²)
             + rw·((a0 − a0')² + (a1 − a1')²)
        reward = alive − cost + precision + penalty

    Two additions, off by default (weight 0), for the tracking protocol (either kind):
    ``action_rate_weight`` (rw) charges the change of the normalised action since the previous
    control step (``a'``, zero after a reset): a smoothness cost, as a robot's motors want.
    ``x_precision_weight`` (pw) adds a bonus peaked at zero x error, of width ``x_precision_scale``
    (ps, m): the |e_x| cost alone leaves an offset of a few tens of cm nearly free.
    """

    theta_weight: float = 0.2
    theta_dot_weight: float = 0.25
    action_weight: float = 0.02
    x_error_weight: float = 0.75
    z_error_weight: float = 0.05
    velocity_error_weight: float = 0.5
    alive_bonus: float = 0.3
    fall_penalty: float = 50.0
    out_of_bounds_penalty: float = 100.0
    saturate_cost: bool = True
    kind: str = "default"
    action_rate_weight: float = 0.0
    x_precision_weight: float = 0.0
    x_precision_scale: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "kind":
                if v not in REWARD_KINDS:
                    raise ValueError(f"reward must be one of {REWARD_KINDS}, got {v!r}")
            elif f.name == "saturate_cost":
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"saturate_cost must be true or false, got {v!r}")
            else:
                schema.number(v, f.name, lo=0)
        if not self.x_precision_scale > 0:
            raise ValueError(f"x_precision_scale must be positive, got {self.x_precision_scale!r}")
        if self.kind == "default" and self.saturate_cost and not self.alive_bonus > 0:
            raise ValueError("saturate_cost=True needs alive_bonus > 0 (the cost saturates at alive_bonus)")

    @classmethod
    def from_spec(cls, spec: "str | dict | Reward" = "default", **terms: Any) -> "Reward":
        """A reward from an env's ``reward=`` argument: a kind (``"default"``, ``"paper"``), a mapping of
        fields, or a ``Reward``; ``terms`` (any fields by name) are set over it."""
        names = {f.name for f in fields(cls)}
        if isinstance(spec, cls):
            base = {f.name: getattr(spec, f.name) for f in fields(cls)}
        elif isinstance(spec, str):
            base = {"kind": spec}
        elif isinstance(spec, dict):
            base = dict(spec)
        else:
            raise ValueError(f"reward must be a kind ({', '.join(REWARD_KINDS)}), a mapping of Reward fields or a "
                             f"Reward, got {spec!r}")
        unknown = sorted(set(base) - names) + sorted(set(terms) - names)
        if unknown:
            raise ValueError(f"unknown reward term(s) {unknown}: not an argument of the env, nor a field of "
                             f"Reward ({', '.join(sorted(names))})")
        return cls(**{**base, **terms})

    @property
    def saturated(self) -> bool:
        return self.kind == "default" and self.saturate_cost

    def __call__(self, state, prev_state, action, reference, ref_velocity, did_fall, out,
                 prev_action=None) -> tuple[Any, dict[str, Any]]:
        """Reward and its terms for the step that led to ``state`` (one robot or a batch).

        Args:
            state: the state after the step, ``(..., 10)``.
            prev_state: the state before it (the paper's reward uses its velocities).
            action: the normalised, clipped action ``(..., 2)``.
            reference: ``(x_ref, z_ref)`` at the new state's time.
            ref_velocity: ``(ẋ_ref, ż_ref)`` there.
            did_fall, out: whether the new state has fallen (|θ| past the fall angle) or left the |x| bounds.
            prev_action: the normalised action of the previous control step (``None``: as zero).
        Returns:
            ``(reward, terms)``; ``terms`` holds ``cost_<term>`` for :data:`COST_TERMS`, ``cost_total``,
            ``cost_saturated``, ``reward_alive``, ``reward_precision`` and ``reward_penalty``, so that
            ``reward == reward_alive − cost_saturated + reward_precision + reward_penalty``.
        """
        xp = array_namespace(state, action, reference)
        if xp is np and np.ndim(state) == 1:
            # One robot (every PyBullet step): the same definition on Python floats, ~6x cheaper than on
            # 0-d arrays (tested against the batch path).
            s, a, r, v = state.tolist(), np.asarray(action).tolist(), np.asarray(reference).tolist(), \
                np.asarray(ref_velocity).tolist()
            pa = (0.0, 0.0) if prev_action is None else np.asarray(prev_action).tolist()
            ps = np.asarray(prev_state).tolist() if self.kind == "paper" else s
            return self._reward(_FLOATS, s[2], s[7], s[5], s[6], r[0] - s[0], r[1] - s[1], a[0], a[1],
                                a[0] - pa[0], a[1] - pa[1], v[0], v[1], ps[5], ps[6], bool(did_fall), bool(out))
        da = action if prev_action is None else action - prev_action
        return self._reward(xp, state[..., 2], state[..., 7], state[..., 5], state[..., 6],
                            reference[..., 0] - state[..., 0], reference[..., 1] - state[..., 1],
                            action[..., 0], action[..., 1], da[..., 0], da[..., 1],
                            ref_velocity[..., 0], ref_velocity[..., 1], prev_state[..., 5], prev_state[..., 6],
                            did_fall, out)

    def _reward(self, xp, th, thd, x_dot, z_dot, e_x, e_z, a0, a1, da0, da1, x_dot_ref, z_dot_ref,
                prev_x_dot, prev_z_dot, did_fall, out):
        """The reward's one definition, on columns (arrays of any batch shape, or floats)."""
        if self.kind == "default":
            act = xp.abs(a0) + xp.abs(a1)
            ex, ez = xp.abs(e_x), xp.abs(e_z)
            vel = xp.abs(x_dot - x_dot_ref) + xp.abs(z_dot - z_dot_ref)
        elif self.kind == "quadratic":
            act = a0 * a0 + a1 * a1
            ex, ez = e_x * e_x, e_z * e_z
            vel = (x_dot - x_dot_ref) ** 2 + (z_dot - z_dot_ref) ** 2
        else:
            act = a0 + a1
            ex, ez = e_x, e_z
            vel = prev_x_dot + prev_z_dot
        terms = {
            "cost_theta": self.theta_weight * th * th,
            "cost_theta_dot": self.theta_dot_weight * thd * thd,
            "cost_action": self.action_weight * act,
            "cost_x_error": self.x_error_weight * ex,
            "cost_z_error": self.z_error_weight * ez,
            "cost_velocity_error": self.velocity_error_weight * vel,
        }
        if self.action_rate_weight > 0:
            rate = da0 * da0 + da1 * da1 if self.kind == "quadratic" else xp.abs(da0) + xp.abs(da1)
            terms["cost_action_rate"] = self.action_rate_weight * rate
        else:
            terms["cost_action_rate"] = 0.0 * th
        if self.x_precision_weight > 0:
            precision = self.x_precision_weight * xp.exp(-(e_x / self.x_precision_scale) ** 2)
        else:
            precision = 0.0 * th
        cost = sum(terms.values())
        bonus = self.alive_bonus
        cost_sat = bonus * xp.tanh(cost / bonus) if self.saturated else cost
        penalty = xp.where(did_fall, -self.fall_penalty, xp.where(out, -self.out_of_bounds_penalty, 0.0))
        if xp is np and np.ndim(penalty) == 0:
            penalty = float(penalty)
        terms.update(cost_total=cost, cost_saturated=cost_sat, reward_alive=bonus, reward_precision=precision,
                     reward_penalty=penalty)
        return bonus - cost_sat + precision + penalty, terms

    @property
    def physics_error_penalty(self) -> float:
        """The reward of a step whose physics stopped being finite."""
        return -max(self.fall_penalty, self.out_of_bounds_penalty)


def step_outcome(reward_fn: Reward, state, prev_state, action, prev_action, reference, ref_velocity,
                 model_invalid, broken, max_abs_theta: float = FALL_ANGLE, max_abs_x: float = MAX_ABS_X):
    """The reward, its terms and the termination of a batch of steps: the validity rules, once.

    ``state`` is the state after the step (the last finite one where ``broken``), ``model_invalid``
    whether the no-slip model stopped holding during it, ``broken`` whether the physics stopped being
    finite. A step terminates on a fall, out of bounds, an invalid model or broken physics. An invalid
    model (not also a fall or out of bounds) costs the fall penalty, so no policy learns physics that
    PyBullet does not have; broken physics gets :attr:`Reward.physics_error_penalty` and no cost terms.
    Returns ``(reward, terminated, terms, invalid)`` with ``invalid = model_invalid & ~broken``.
    """
    xp = array_namespace(state, action)
    if xp is np and np.ndim(state) == 1:   # one robot (every PyBullet step): the same rules on Python bools
        xp = _FLOATS
        did_fall, out = fell(state, max_abs_theta), out_of_bounds(state, max_abs_x)
        model_invalid, broken = bool(model_invalid), bool(broken)
    else:
        did_fall, out = fell(state, max_abs_theta), out_of_bounds(state, max_abs_x)
    and_, not_ = xp.logical_and, xp.logical_not
    invalid = and_(model_invalid, not_(broken))
    reward, terms = reward_fn(state, prev_state, action, reference, ref_velocity, did_fall, out,
                              prev_action=prev_action)
    penalty = xp.where(and_(invalid, not_(xp.logical_or(did_fall, out))), -reward_fn.fall_penalty,
                       terms["reward_penalty"])
    reward = reward - terms["reward_penalty"] + penalty
    ended = xp.logical_or(xp.logical_or(did_fall, out), invalid)
    if (not broken) if xp is _FLOATS else (xp is np and not broken.any()):
        # The common case on numpy, decided once (a jitted program takes the general one below).
        terms["reward_penalty"] = penalty
        return reward, ended, terms, invalid
    error_penalty = reward_fn.physics_error_penalty
    reward = xp.where(broken, error_penalty, reward)
    zero = 0.0 * reward
    terms = {k: xp.where(broken, zero, v + zero) for k, v in terms.items()}  # scalars broadcast per robot
    terms["reward_penalty"] = xp.where(broken, error_penalty, penalty)
    return reward, xp.logical_or(ended, broken), terms, invalid


class PlanarTracking:
    """The planar robot's tracking task as :class:`~ewip_bullet.envs.core.TaskCore` reads it (its
    :class:`~ewip_bullet.envs.core.TaskDefinition`): the reference ``(x_ref, z_ref)`` of a
    :class:`~ewip_bullet.trajectory.Trajectory`, the validity rules and the reward of :func:`step_outcome`."""

    state_dim = STATE_DIM
    action_dim = 2
    reference_dim = 2
    error_names = ("tracking_error_x", "tracking_error_z")

    def __init__(self, reward: Reward, max_abs_theta: float = FALL_ANGLE, max_abs_x: float = MAX_ABS_X) -> None:
        self.reward = reward
        self.max_abs_theta, self.max_abs_x = float(max_abs_theta), float(max_abs_x)

    control_steps = staticmethod(control_steps)
    reference_table = staticmethod(reference_table)
    diverged = staticmethod(diverged)

    @staticmethod
    def tracked(state):
        """``(x, z)``, the wheel centre's position."""
        return state[..., :2]

    def outcome(self, state, prev_state, action, prev_action, reference, ref_velocity, model_invalid, broken):
        return step_outcome(self.reward, state, prev_state, action, prev_action, reference, ref_velocity,
                            model_invalid, broken, self.max_abs_theta, self.max_abs_x)
