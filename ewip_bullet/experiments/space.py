"""The search space of ``ewip tune``: a space file's dimensions, the training config of a sampled point and
the hash that names its run folder, and the check that a space samples only configs the learner accepts.

A search space (``train/spaces/<algo>.yaml``) maps a setting's key path under the algorithm (dotted for
nested keys: ``policy_kwargs.net_arch``, ``env_kwargs.saturate_cost``) to one of::

    {log_uniform: [lo, hi]}  {uniform: [lo, hi]}  {int: [lo, hi]}
    {choice: [a, b, ...]}    {choice: {label: value, ...}}   # labels for values that are not scalars
"""

from __future__ import annotations

import hashlib
import json
import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..schema import number
from ..training.config import ConfigError, parse_config
from .study import StudyError

__all__ = ["TuneError", "Dimension", "parse_space", "set_path", "trial_config", "point_hash", "check_config",
           "sample_point", "check_space"]


class TuneError(StudyError):
    """A tune file or search space is malformed, or a tune folder does not match its tune."""


# --------------------------------------------------------------------------- the search space

@dataclass(frozen=True)
class Dimension:
    """One searched setting: ``kind`` is log_uniform, uniform, int or choice; ``values`` maps a choice's
    labels to the values written into the config (for scalars, each label is its value's text)."""

    key: str
    kind: str
    low: float = 0.0
    high: float = 0.0
    values: tuple = ()        # (label, value) pairs of a choice

    def distribution(self):
        import optuna   # optuna: loaded only where it is used

        if self.kind == "choice":
            return optuna.distributions.CategoricalDistribution([label for label, _ in self.values])
        if self.kind == "int":
            return optuna.distributions.IntDistribution(int(self.low), int(self.high))
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.kind == "log_uniform")

    def value(self, sampled: Any) -> Any:
        """The config value of a sampled point (a choice's label becomes its value)."""
        if self.kind == "choice":
            for label, value in self.values:
                if label == sampled:
                    return value
            raise TuneError(f"{self.key}: {sampled!r} is not one of the choices {[l for l, _ in self.values]}")
        return int(sampled) if self.kind == "int" else float(sampled)


_KINDS = ("log_uniform", "uniform", "int", "choice")


def parse_space(data: Any, where: str) -> tuple[str, tuple[Dimension, ...]]:
    """A search space file's contents, ``{algo: {key.path: {kind: args}}}``, checked."""
    if not isinstance(data, dict) or len(data) != 1:
        raise TuneError(f"{where}: a search space has one top-level key, the algorithm, got "
                        f"{list(data) if isinstance(data, dict) else data!r}")
    (algo, body), = data.items()
    if not isinstance(body, dict) or not body:
        raise TuneError(f"{where}: {algo}: expected a mapping of setting -> distribution, got {body!r}")
    dims = []
    for key, spec in body.items():
        at = f"{where}: {algo}.{key}"
        if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
            raise TuneError(f"{where}: {algo}: {key!r} is not a key path (names joined by '.')")
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in _KINDS:
            raise TuneError(f"{at}: give one of {{{', '.join(k + ': ...' for k in _KINDS)}}}, got {spec!r}")
        (kind, args), = spec.items()
        if kind == "choice":
            if isinstance(args, dict) and args and all(isinstance(k, str) and k for k in args):
                values = tuple(args.items())
            elif isinstance(args, list) and args and all(
                    v is None or isinstance(v, (bool, int, float, str)) for v in args):
                values = tuple((json.dumps(v) if not isinstance(v, str) else v, v) for v in args)
            else:
                raise TuneError(f"{at}: choice takes a non-empty list of scalars or a mapping label -> value, "
                                f"got {args!r}")
            if len({label for label, _ in values}) != len(values):
                raise TuneError(f"{at}: choice has duplicates: {args!r}")
            dims.append(Dimension(key, kind, values=values))
            continue
        if not isinstance(args, list) or len(args) != 2:
            raise TuneError(f"{at}: {kind} takes [low, high], got {args!r}")
        try:
            low, high = (number(v, f"{at}.{kind}", integer=kind == "int", lo=0 if kind == "log_uniform" else None,
                                lo_open=kind == "log_uniform") for v in args)
        except ValueError as err:
            raise TuneError(str(err)) from None
        if not low < high:
            raise TuneError(f"{at}: {kind} needs low < high, got {args!r}")
        dims.append(Dimension(key, kind, float(low), float(high)))
    return algo, tuple(dims)


def set_path(body: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted key path in a nested mapping (creating the mappings on the way)."""
    *parents, last = key.split(".")
    for name in parents:
        nxt = body.setdefault(name, {})
        if not isinstance(nxt, dict):
            raise TuneError(f"{key}: {name} is {nxt!r} in the config, not a mapping")
        body = nxt
    body[last] = value


def trial_config(base: dict[str, Any], dims: tuple[Dimension, ...], point: dict[str, Any]) -> dict[str, Any]:
    """The training config of one sampled point: ``base`` with each searched setting set."""
    (algo, body), = base.items()
    body = json.loads(json.dumps(body))  # a deep copy of plain data
    for dim in dims:
        set_path(body, dim.key, dim.value(point[dim.key]))
    return {algo: body}


def point_hash(point: dict[str, Any]) -> str:
    """A trial's folder name: the hash of its sampled settings (so a relaunched trial finds its run)."""
    return hashlib.sha1(json.dumps(point, sort_keys=True).encode()).hexdigest()[:10]


def check_config(config: dict[str, Any], where: str) -> None:
    """A sampled config checked as strictly as a committed one (and PPO's rollout against its batch)."""
    try:
        cfg = parse_config(config, source=where)
    except ConfigError as err:
        raise TuneError(str(err)) from None
    hp = cfg.hyperparams
    if cfg.algo == "ppo":
        rollout = int(hp.get("n_steps", 2048)) * cfg.n_envs
        if rollout % int(hp.get("batch_size", 64)):
            raise TuneError(f"{where}: n_steps x n_envs = {rollout} is not a multiple of batch_size "
                            f"{hp.get('batch_size')}")


def sample_point(dims: tuple[Dimension, ...], rng: random.Random) -> dict[str, Any]:
    """One point drawn from the space, each setting uniformly (a log-uniform one uniformly in its log)."""
    point: dict[str, Any] = {}
    for d in dims:
        if d.kind == "choice":
            point[d.key] = rng.choice(d.values)[0]
        elif d.kind == "int":
            point[d.key] = rng.randint(int(d.low), int(d.high))
        elif d.kind == "uniform":
            point[d.key] = rng.uniform(d.low, d.high)
        else:
            point[d.key] = math.exp(rng.uniform(math.log(d.low), math.log(d.high)))
    return point


def check_space(base: dict[str, Any], dims: tuple[Dimension, ...], space_path: Path, where: str,
                samples: int = 64) -> None:
    """64 seeded random points of a space over the config ``base`` must each give a valid config, so that a
    space which can sample a setting the learner refuses is refused before any trial runs."""
    rng = random.Random(0)
    for _ in range(samples):
        point = sample_point(dims, rng)
        try:
            check_config(trial_config(base, dims, point), f"{where} with {point}")
        except TuneError as err:
            raise TuneError(f"{where}: the space {space_path} samples a config the learner refuses: {err}") from None
