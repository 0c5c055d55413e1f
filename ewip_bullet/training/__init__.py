"""Training of the RL controllers (DDPG, PPO, with and without error history).

* :mod:`.config` — strict RL-Zoo-like YAML configs keyed by algorithm;
* :mod:`.ddpg` — SB3 DDPG with separate actor and critic learning rates;
* :mod:`.callbacks` — episode logging, evaluation on the paper trajectory, checkpoints;
* :mod:`.checkpoint` — atomic checkpoints for ``--resume``;
* :mod:`.trainer` — one training run end to end;
* :mod:`.export` — copy a run's model into ``policies/<variant>/``.
"""

from .config import ConfigError, TrainConfig, load_config, parse_config

__all__ = ["ConfigError", "TrainConfig", "load_config", "parse_config", "train", "export_policy"]


def __getattr__(name):  # lazy: importing the config does not import torch
    if name == "train":
        from .trainer import train

        return train
    if name == "export_policy":
        from .export import export_policy

        return export_policy
    raise AttributeError(name)
