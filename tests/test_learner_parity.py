"""The learner-parity configs (train/configs/compare/, train/studies/learner_parity.yaml): each pair differs only
in ``learner``, and both sides parse (the jax side through the jitted learner's own settings check)."""

from pathlib import Path

import pytest

from ewip_bullet.schema import load_yaml_file
from ewip_bullet.training.config import load_config

COMPARE = Path(__file__).resolve().parents[1] / "train" / "configs" / "compare"


@pytest.mark.parametrize("name", ["ppo_eh", "ddpg_eh"])
def test_a_pair_differs_only_in_the_learner(name):
    sb3, jax = (load_config(COMPARE / f"{name}_{learner}.yaml") for learner in ("sb3", "jax"))
    assert (sb3.learner, jax.learner) == ("sb3", "jax")
    (algo, a), = load_yaml_file(COMPARE / f"{name}_sb3.yaml", extends=True).items()
    (_, b), = load_yaml_file(COMPARE / f"{name}_jax.yaml", extends=True).items()
    assert {k: v for k, v in a.items() if k != "learner"} == {k: v for k, v in b.items() if k != "learner"}
    assert not a["stop_on_success"] and a["n_timesteps"] % a["eval_freq"] == 0
    # both learners evaluate at the same env steps: eval_freq is a whole number of vector steps (PPO: rollouts)
    per_iteration = a["n_envs"] * (a["n_steps"] if algo == "ppo" else 1)
    assert a["eval_freq"] % per_iteration == 0 and a["checkpoint_freq"] % per_iteration == 0
