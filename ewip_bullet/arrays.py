"""The array namespace the task's definitions are written over: numpy, or ``jax.numpy`` for JAX arrays.

:mod:`ewip_bullet.task`, :mod:`ewip_bullet.robots.ewip.task` and the analytic model's step are written once over
``xp``, so the jitted JAX env runs the very code the numpy envs run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["array_namespace"]

_NUMPY_TYPES = frozenset({np.ndarray, float, int, bool, np.float64, np.float32, np.bool_})


def array_namespace(*arrays: Any):
    """``jax.numpy`` when any of ``arrays`` is a JAX array, else ``numpy``: the task's definitions are
    written once over this namespace, so the jitted JAX env runs the very code the numpy envs run."""
    for a in arrays:
        if a is None or type(a) in _NUMPY_TYPES:  # the common case, decided without a string test
            continue
        if type(a).__module__.startswith("jax"):
            import jax.numpy as jnp  # only for JAX arrays: jax is optional

            return jnp
    return np
