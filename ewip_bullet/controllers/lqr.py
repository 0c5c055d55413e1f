"""Discrete LQR on the linearised, reduced E-WIP model; and the model both LQR and MPC use.

The analytic model (:func:`ewip_bullet.robots.ewip.model.linearize`) is linear in the full 10-state, but the rolling
constraint ties z (constant) and φ (= x / R_w) to the rest, so those directions are uncontrollable and
redundant. Both controllers are designed on the reduced 6-state

    (x, θ, l, ẋ, θ̇, l̇)  = 10-state indices :data:`REDUCED_INDICES`,

as deviations from the upright rest at the nominal link length, with inputs as deviations from the
equilibrium input (τ, F_in) = (0, m_p g), discretised with zero-order hold at the controller's period.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.linalg

from ..robots.ewip import model
from ..robots.ewip.params import EWIPParams
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .base import Controller

__all__ = ["LQRController", "REDUCED_INDICES", "reduced_model", "reduced_state", "dlqr", "check_state"]

REDUCED_INDICES = model.REDUCED_INDICES


def reduced_model(params: EWIPParams = EWIPParams(), dt: float = 0.01,
                  l0: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Discrete ``(Ad, Bd)`` (6×6, 6×2) of the reduced model, ZOH at ``dt``, linearised at ``l0``.

    The ZOH discretisation is the exact one, via the matrix exponential of the augmented
    ``[[A, B], [0, 0]]`` (what ``scipy.signal.cont2discrete(..., method='zoh')`` does).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    Ar, Br = model.reduced_linearization(params, l0)
    n, m = Br.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = Ar, Br
    e = scipy.linalg.expm(aug * dt)
    return e[:n, :n], e[:n, n:]


def check_state(state: Sequence[float], t: float) -> np.ndarray:
    """Validate an ``act`` call's arguments: a finite 10-state and a finite time; returns the state array."""
    s = np.asarray(state, dtype=float)
    if s.shape != (10,):
        raise ValueError(f"state must be the 10-state with shape (10,), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"state must be finite, got {s}")
    if not np.isfinite(t):
        raise ValueError(f"t must be finite, got {t!r}")
    return s


def reduced_state(state: np.ndarray, l0: float) -> np.ndarray:
    """The deviation ``(x, θ, l − l0, ẋ, θ̇, l̇)`` of a 10-state from the linearisation point."""
    r = state[list(REDUCED_INDICES)].copy()
    r[2] -= l0
    return r


def dlqr(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Gain ``K`` of the discrete LQR, ``u = −K x``, minimising Σ xᵀQx + uᵀRu."""
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


class LQRController(Controller):
    """Discrete LQR tracking the trajectory's x on the reduced model.

    The state reference at time t is x = x_ref(t), ẋ = ẋ_ref(t) (the trajectory's velocity), θ = 0,
    l = nominal, rates zero: moving upright at constant speed is an equilibrium of the model, so that
    reference is consistent. ``u = u_eq − K (s − s_ref)``, clipped to the actuator limits.

    Args:
        trajectory: the reference.
        params: the robot the gain is designed for.
        control_dt: sample time [s] of the discretisation and of :meth:`act`.
        q: diagonal of Q on (x, θ, l, ẋ, θ̇, l̇) errors.
        r: diagonal of R on (τ, F_in) deviations.
    """

    name = "lqr"

    #: Default state weights on (x, θ, l, ẋ, θ̇, l̇) errors (chosen here; see docs/paper-notes.md).
    DEFAULT_Q = (10.0, 1.0, 100.0, 1.0, 0.1, 1.0)
    #: Default input weights on (τ, F_in).
    DEFAULT_R = (10.0, 0.1)

    def __init__(self, trajectory: Trajectory = PAPER_TRAJECTORY, params: EWIPParams = EWIPParams(),
                 control_dt: float = 0.01, q: Sequence[float] = DEFAULT_Q, r: Sequence[float] = DEFAULT_R) -> None:
        super().__init__(trajectory, params, control_dt)
        q, r = np.asarray(q, dtype=float), np.asarray(r, dtype=float)
        if q.shape != (6,) or r.shape != (2,) or np.any(q < 0) or np.any(r <= 0):
            raise ValueError("q must be 6 non-negative weights and r 2 positive weights")
        self.l0 = params.link_length_nominal
        self.Ad, self.Bd = reduced_model(params, self.control_dt, self.l0)
        self.K = dlqr(self.Ad, self.Bd, np.diag(q), np.diag(r))
        self.u_eq = model.equilibrium_action(params)

    def feedback(self, state: np.ndarray, t: float) -> np.ndarray:
        """Unclipped ``u_eq − K (s − s_ref(t))`` for a validated 10-state."""
        err = reduced_state(state, self.l0)
        err[0] -= float(self.trajectory.x_ref(t))
        err[3] -= float(self.trajectory.velocity(t)[0])
        return self.u_eq - self.K @ err

    def act(self, state: np.ndarray, t: float) -> tuple[float, float]:
        s = check_state(state, t)
        u = self.feedback(s, float(t))
        p = self.params
        return float(np.clip(u[0], -p.tau_max, p.tau_max)), float(np.clip(u[1], -p.f_in_max, p.f_in_max))
