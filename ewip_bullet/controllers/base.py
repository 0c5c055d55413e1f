"""The interface every controller in the project implements (MPC, LQR, trained RL policies)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..robots.ewip.params import EWIPParams
from ..trajectory import PAPER_TRAJECTORY, Trajectory


class Controller(ABC):
    """A feedback law ``(state, t) -> (tau, f_in)`` in physical units.

    Attributes:
        name: label used in logs, tables and videos.
        control_dt: the period [s] at which :meth:`act` is called; the action is
            held (zero-order hold) in between.
        trajectory: the reference the controller tracks.
        params: the robot the controller was designed for.
    """

    name: str = "controller"

    def __init__(self, trajectory: Trajectory = PAPER_TRAJECTORY, params: EWIPParams = EWIPParams(),
                 control_dt: float = 0.01) -> None:
        if not (np.isfinite(control_dt) and control_dt > 0):
            raise ValueError(f"control_dt must be positive, got {control_dt!r}")
        self.trajectory = trajectory
        self.params = params
        self.control_dt = float(control_dt)

    def reset(self) -> None:
        """Forget any internal state (previous input, error history, warm starts)."""

    @abstractmethod
    def act(self, state: np.ndarray, t: float) -> tuple[float, float]:
        """Return ``(tau [N·m], f_in [N])`` for the 10-state ``state`` at trajectory time ``t`` [s]."""
