"""Controllers sharing one interface: ``reset()`` and ``act(state, t) -> (tau, f_in)``."""

from .base import Controller

__all__ = ["Controller"]
