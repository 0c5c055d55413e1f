"""Pieces the jitted learners share: MLPs as plain pytrees, VecNormalize's running statistics,
and the conversion of an actor to the shipped data-only format.

An MLP is a list of ``{"w": (in, out), "b": (out,)}`` layers; :func:`actor_state_dict` turns it into
the ``torch.nn.Sequential`` state dict of :func:`ewip_bullet.controllers.policy.build_actor`
(``2i.weight`` = wᵀ), so an exported policy runs the very weights the learner trained.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

ACTIVATIONS = ("tanh", "relu")


def _act(name: str):
    import jax
    import jax.numpy as jnp

    return {"tanh": jnp.tanh, "relu": jax.nn.relu}[name]


def mlp_init(key, sizes: tuple[int, ...], hidden_gain: float = math.sqrt(2), out_gain: float = 1.0,
             orthogonal: bool = True) -> list[dict[str, Any]]:
    """Layers for ``sizes`` (input first). Orthogonal weights with SB3's gains (√2 hidden, ``out_gain``
    last) and zero biases; ``orthogonal=False`` gives torch's default uniform init (SB3's DDPG/TD3/SAC)."""
    import jax
    import jax.numpy as jnp

    layers = []
    keys = jax.random.split(key, len(sizes) - 1)
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        gain = out_gain if i == len(sizes) - 2 else hidden_gain
        if orthogonal:
            w = jax.nn.initializers.orthogonal(gain)(keys[i], (n_in, n_out))
            b = jnp.zeros(n_out)
        else:
            k1, k2 = jax.random.split(keys[i])
            bound = 1.0 / math.sqrt(n_in)
            w = jax.random.uniform(k1, (n_in, n_out), minval=-bound, maxval=bound)
            b = jax.random.uniform(k2, (n_out,), minval=-bound, maxval=bound)
        layers.append({"w": w, "b": b})
    return layers


def mlp_apply(layers: list[dict[str, Any]], x, activation: str):
    """The MLP's output (no activation after the last layer)."""
    act = _act(activation)
    for layer in layers[:-1]:
        x = act(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


class RunningStats(NamedTuple):
    """SB3's ``RunningMeanStd`` (parallel-batch update), as a pytree."""

    mean: Any
    var: Any
    count: Any

    @classmethod
    def create(cls, shape: tuple[int, ...]) -> "RunningStats":
        import jax.numpy as jnp

        return cls(jnp.zeros(shape), jnp.ones(shape), jnp.asarray(1e-4))

    def update(self, batch) -> "RunningStats":
        import jax.numpy as jnp

        b_mean, b_var, b_count = batch.mean(axis=0), batch.var(axis=0), batch.shape[0]
        delta = b_mean - self.mean
        total = self.count + b_count
        mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + jnp.square(delta) * self.count * b_count / total
        return RunningStats(mean, m2 / total, total)


def normalize(stats: RunningStats | None, obs, clip: float = 10.0, epsilon: float = 1e-8):
    """VecNormalize's ``normalize_obs``: ``clip((obs − mean) / sqrt(var + ε), ±clip)``."""
    import jax.numpy as jnp

    if stats is None:
        return obs
    return jnp.clip((obs - stats.mean) / jnp.sqrt(stats.var + epsilon), -clip, clip)


def actor_state_dict(layers: list[dict[str, Any]]) -> dict[str, Any]:
    """The actor's layers as :func:`~ewip_bullet.controllers.policy.build_actor`'s state dict (float32)."""
    import torch

    out = {}
    for i, layer in enumerate(layers):
        out[f"{2 * i}.weight"] = torch.from_numpy(np.asarray(layer["w"], dtype=np.float32).T.copy())
        out[f"{2 * i}.bias"] = torch.from_numpy(np.asarray(layer["b"], dtype=np.float32).copy())
    return out


def layers_from_state_dict(state_dict: dict[str, Any]) -> list[dict[str, np.ndarray]]:
    """The inverse of :func:`actor_state_dict` (``--init-from`` a shipped policy)."""
    n = len([k for k in state_dict if k.endswith(".weight")])
    return [{"w": np.asarray(state_dict[f"{2 * i}.weight"], dtype=np.float32).T.copy(),
             "b": np.asarray(state_dict[f"{2 * i}.bias"], dtype=np.float32).copy()} for i in range(n)]


def to_numpy(tree):
    """A pytree of JAX arrays as numpy arrays (for checkpoints)."""
    import jax

    return jax.tree.map(lambda a: np.asarray(a), tree)


def distinct(tree):
    """Every leaf in a buffer of its own (a state passed with ``donate_argnums`` may share none)."""
    import jax
    import jax.numpy as jnp

    return jax.tree.map(jnp.copy, tree)
