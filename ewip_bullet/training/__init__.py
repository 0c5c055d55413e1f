"""Training of the RL controllers (DDPG, PPO, with and without error history).

* :mod:`.config` — strict RL-Zoo-like YAML configs keyed by algorithm;
* :mod:`.ddpg` — SB3 DDPG with separate actor and critic learning rates;
* :mod:`.trainer` — one training run end to end (``ewip train``), by either learner;
* :mod:`.harness` — the run harness both learners share: run folder, evaluations, best models, signals;
* :mod:`.sb3` and :mod:`.jax` — the Stable-Baselines3 and the jitted learner;
* :mod:`.callbacks` — the SB3 learner's episode logging and its hand-over to the harness;
* :mod:`.checkpoint` — atomic checkpoints for ``--resume``;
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
