"""Controllers sharing one interface: ``reset()`` and ``act(state, t) -> (tau, f_in)``."""

from .base import Controller
from .lqr import LQRController
from .mpc import MPCController
from .policy import PolicyController, load_policy

__all__ = ["Controller", "LQRController", "MPCController", "PolicyController", "load_policy"]
