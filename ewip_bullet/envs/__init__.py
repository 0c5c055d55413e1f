"""Gymnasium environments of the E-WIP tracking task.

``import ewip_bullet`` registers:

- ``EWIP-v0``: :class:`EWIPEnv` with ``error_history=0`` (10 observations);
- ``EWIP-EH-v0``: :class:`EWIPEnv` with ``error_history=6`` (22 observations, the paper's eq. 28).

Any constructor argument can be passed through ``gymnasium.make``, e.g.
``gymnasium.make("EWIP-v0", error_history=3, control_dt=0.01)``; ``backend="analytic"`` runs the
no-slip model instead of PyBullet. ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point", backend="analytic", ...)`` gives the natively vectorized
:class:`~ewip_bullet.envs.vector.EWIPVectorEnv`.
"""

from __future__ import annotations

import gymnasium

from .ewip_env import EWIPEnv

__all__ = ["EWIPEnv", "ENV_IDS", "register_envs"]

#: The registered ids and their default keyword arguments.
ENV_IDS = {"EWIP-v0": {"error_history": 0}, "EWIP-EH-v0": {"error_history": 6}}


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="ewip_bullet.envs.ewip_env:EWIPEnv",
                               vector_entry_point="ewip_bullet.envs.vector:make_vector_env", kwargs=dict(kwargs))


register_envs()
