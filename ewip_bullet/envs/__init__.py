"""Gymnasium environments of the E-WIP tracking task.

``import ewip_bullet`` registers:

- ``EWIP-v0``: :class:`EWIPEnv` with ``error_history=0`` (10 observations);
- ``EWIP-EH-v0``: :class:`EWIPEnv` with ``error_history=6`` (22 observations, the paper's eq. 28);
- ``EWIP-Jump-v0``: :class:`~ewip_bullet.envs.jump.EWIPJumpEnv`, the same task with a step up across
  the path (PyBullet only; ``control_dt=0.01``, ``error_history=6``, 25 observations);
- ``EWIP2-Velocity-v0`` and ``EWIP2-Velocity-EH-v0``: :class:`~ewip_bullet.envs.ewip2_env.EWIP2VelocityEnv`,
  the two-wheeled robot following velocity commands (14 observations; with 6 command-error triples, 32).

An env's settings are an :class:`~ewip_bullet.envs.spec.EnvSpec` (``EnvSpec.from_kwargs(id, **kwargs)``
checks a config's ``env_kwargs`` without building an env). Any constructor argument can be passed through ``gymnasium.make``, e.g.
``gymnasium.make("EWIP-v0", error_history=3, control_dt=0.01)``; ``backend="analytic"`` runs the
no-slip model instead of PyBullet. ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point", backend="analytic", ...)`` gives the natively vectorized
:class:`~ewip_bullet.envs.vector.EWIPVectorEnv`.
"""

from __future__ import annotations

import gymnasium

from .ewip_env import EWIPEnv
from .spec import ENV_IDS, JUMP_ENV_ID, JUMP_ENV_KWARGS, EnvSpec

__all__ = ["EWIPEnv", "EnvSpec", "ENV_IDS", "JUMP_ENV_ID", "JUMP_ENV_KWARGS", "EWIP2_ENV_IDS", "register_envs"]

#: The two-wheeled robot's env ids and their keyword arguments.
EWIP2_ENV_IDS = {"EWIP2-Velocity-v0": {"error_history": 0}, "EWIP2-Velocity-EH-v0": {"error_history": 6}}


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="ewip_bullet.envs.ewip_env:EWIPEnv",
                               vector_entry_point="ewip_bullet.envs.vector:make_vector_env", kwargs=dict(kwargs))
    if JUMP_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=JUMP_ENV_ID, entry_point="ewip_bullet.envs.jump:EWIPJumpEnv",
                           kwargs=dict(JUMP_ENV_KWARGS))
    for env_id, kwargs in EWIP2_ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="ewip_bullet.envs.ewip2_env:EWIP2VelocityEnv",
                               kwargs=dict(kwargs))


register_envs()
