"""DDPG with separate actor and critic learning rates (the paper: 1e-5 actor, 1e-4 critic).

SB3's DDPG (a TD3 with the tricks switched off) has one ``learning_rate`` and, at
every training step, ``TD3.train`` calls ``_update_learning_rate([actor_opt,
critic_opt])``, which sets that one rate on both optimisers. This subclass only
overrides that method: the actor's optimiser gets ``learning_rate_actor`` and the
critic's ``learning_rate_critic``. Everything else is SB3's DDPG unchanged
(no target-policy smoothing, one critic, policy delay 1).
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate


class SplitLRDDPG(DDPG):
    """SB3 DDPG whose actor and critic optimisers use their own learning rates.

    Args:
        learning_rate_actor: actor (policy) Adam learning rate, float or schedule.
        learning_rate_critic: critic (Q) Adam learning rate, float or schedule.
        **kwargs: the other arguments of :class:`stable_baselines3.DDPG`
            (``learning_rate`` is not accepted: it is ``learning_rate_critic``).
    """

    def __init__(self, policy: Any, env: Any, learning_rate_actor: float = 1e-3,
                 learning_rate_critic: float = 1e-3, **kwargs: Any) -> None:
        if "learning_rate" in kwargs:
            raise TypeError("SplitLRDDPG takes learning_rate_actor and learning_rate_critic, not learning_rate")
        self.learning_rate_actor = learning_rate_actor
        self.learning_rate_critic = learning_rate_critic
        # SB3's single schedule is the critic's; the actor's optimiser is fixed below.
        super().__init__(policy, env, learning_rate=learning_rate_critic, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._set_split_lr()

    def _set_split_lr(self) -> None:
        progress = getattr(self, "_current_progress_remaining", 1.0)
        update_learning_rate(self.actor.optimizer, FloatSchedule(self.learning_rate_actor)(progress))
        update_learning_rate(self.critic.optimizer, FloatSchedule(self.learning_rate_critic)(progress))

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        progress = self._current_progress_remaining
        lr_actor = FloatSchedule(self.learning_rate_actor)(progress)
        lr_critic = FloatSchedule(self.learning_rate_critic)(progress)
        self.logger.record("train/learning_rate_actor", lr_actor)
        self.logger.record("train/learning_rate_critic", lr_critic)
        if not isinstance(optimizers, list):
            optimizers = [optimizers]
        for optimizer in optimizers:
            if optimizer is self.actor.optimizer:
                update_learning_rate(optimizer, lr_actor)
            elif optimizer is self.critic.optimizer:
                update_learning_rate(optimizer, lr_critic)
            else:  # pragma: no cover - TD3.train passes only these two
                raise RuntimeError("SplitLRDDPG: unexpected optimiser")
