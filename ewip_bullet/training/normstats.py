"""VecNormalize's statistics as data (``normalization.json``), so an SB3 run is saved and resumed without a
pickle: the observation and return running statistics (mean, var, count) and the settings, which is all
that ``VecNormalize.save`` keeps that a resume needs (SB3 resets the discounted returns on load too).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers.policy import Normalization
from .runstate import write_json_atomic

#: The file a model folder or checkpoint keeps the statistics in (instead of SB3's ``vecnormalize.pkl``).
NORMALIZATION_FILE = "normalization.json"
_SETTINGS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


def save_statistics(venv, path: Path) -> None:
    """Write a ``VecNormalize``'s statistics and settings to ``path`` as JSON."""
    def rms(r) -> dict[str, Any]:
        return {"mean": np.asarray(r.mean, dtype=np.float64).tolist(),
                "var": np.asarray(r.var, dtype=np.float64).tolist(), "count": float(r.count)}

    write_json_atomic(Path(path), {**{k: getattr(venv, k) for k in _SETTINGS}, "training": bool(venv.training),
                                   "obs_rms": rms(venv.obs_rms), "ret_rms": rms(venv.ret_rms)})


def restore(venv, path: Path):
    """``venv`` wrapped in a ``VecNormalize`` with the statistics :func:`save_statistics` wrote to ``path``."""
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(path)
    try:
        data = json.loads(path.read_text())
        wrapped = VecNormalize(venv, training=bool(data["training"]), **{k: data[k] for k in _SETTINGS})
        for name in ("obs_rms", "ret_rms"):
            rms, saved = getattr(wrapped, name), data[name]
            mean, var = np.asarray(saved["mean"], dtype=np.float64), np.asarray(saved["var"], dtype=np.float64)
            if mean.shape != np.shape(rms.mean) or var.shape != np.shape(rms.var):
                raise ValueError(f"{name} has shape {mean.shape}, the env's is {np.shape(rms.mean)}")
            rms.mean, rms.var, rms.count = mean, var, float(saved["count"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: not readable normalisation statistics: {err}") from None
    return wrapped


def observation_normalization(venv) -> Normalization | None:
    """The data-only policy's :class:`~ewip_bullet.controllers.policy.Normalization` of a ``VecNormalize``
    (None when it does not normalise observations)."""
    if not getattr(venv, "norm_obs", False):
        return None
    return Normalization(np.asarray(venv.obs_rms.mean, dtype=np.float64),
                         np.asarray(venv.obs_rms.var, dtype=np.float64), float(venv.clip_obs), float(venv.epsilon))
