"""Controllers sharing one interface: ``reset()`` and ``act(state, t) -> (tau, f_in)``.

:class:`MPCController` is imported on first use: it pulls CVXPY (and CVXPY pulls JAX where it is
installed), which loading a data-only policy must not need.
"""

from .base import Controller
from .lqr import LQRController
from .policy import PolicyController, load_policy

__all__ = ["Controller", "LQRController", "MPCController", "PolicyController", "load_policy"]


def __getattr__(name: str):
    if name == "MPCController":
        from .mpc import MPCController  # CVXPY: on first use (see the module docstring)

        return MPCController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
