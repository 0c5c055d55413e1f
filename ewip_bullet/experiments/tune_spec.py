"""The tune file of ``ewip tune`` (``train/tunes/*.yaml``, the format in :mod:`ewip_bullet.experiments.tune`):
its schema (:class:`TuneSpec`, read by :func:`ewip_bullet.schema.parse_dataclass`) and what it loads into, each
variant's base config (its ``extends:`` resolved, the overrides merged), search space and budget, checked
before any trial runs."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..schema import deep_merge, load_yaml_file, parse_dataclass
from ..training.config import ConfigError, parse_config
from .space import Dimension, TuneError, check_space, parse_space
from .study import display_path

__all__ = ["JudgeSpec", "TuneVariantSpec", "TuneSpec", "Variant", "Tune", "load_tune"]


@dataclass(frozen=True)
class JudgeSpec:
    starts: int = field(default=8, metadata={"lo": 1, "hi": 1000})
    seed_base: int = field(default=20_000, metadata={"lo": 0})


@dataclass(frozen=True)
class TuneVariantSpec:
    config: str = field(metadata={"non_empty": True})
    space: str = field(metadata={"non_empty": True})
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TuneSpec:
    variants: dict[str, TuneVariantSpec]
    trials: int = field(metadata={"lo": 1, "hi": 10_000})
    name: str | None = None
    description: str | None = None
    sampler_seed: int = field(default=0, metadata={"lo": 0})
    train_seed: int = field(default=1000, metadata={"lo": 0})
    reduction_factor: float = field(default=3.0, metadata={"lo": 1, "lo_open": True, "hi": 100})
    grace_fraction: float = field(default=1 / 9, metadata={"lo": 0, "lo_open": True, "hi": 1})
    num_cpus: float = field(default=1.0, metadata={"lo": 0, "lo_open": True})
    judge: JudgeSpec = field(default_factory=JudgeSpec)


@dataclass
class Variant:
    """One variant of a tune: its base config (with the overrides), its space and its budget."""

    name: str
    algo: str
    base: dict[str, Any]
    config_path: Path
    space_path: Path
    dims: tuple[Dimension, ...]
    budget: int
    folder: Path


@dataclass
class Tune:
    name: str
    path: Path
    spec: TuneSpec
    raw: dict[str, Any]
    out: Path
    variants: list[Variant]


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


def load_tune(path: str | Path, out: str | Path) -> Tune:
    """Read and check a tune file and its spaces; check a sample of each space's settings as configs."""
    path = Path(path)
    try:
        raw = load_yaml_file(path, "tune file")
        spec = parse_dataclass(TuneSpec, raw, str(path), top=True)
    except (FileNotFoundError, ValueError) as err:
        raise TuneError(str(err)) from None
    if not spec.variants:
        raise TuneError(f"{path}: variants must name at least one variant")
    out = Path(out).resolve()
    variants = []
    for name, var in spec.variants.items():
        where = f"{path}: variants.{name}"
        if not isinstance(name, str) or not _NAME.match(name):
            raise TuneError(f"{path}: variant name {name!r} must be 1-64 letters, digits, '_' or '-', "
                            "starting with a letter or digit")
        config_path, space_path = (path.parent / var.config).resolve(), (path.parent / var.space).resolve()
        try:
            base = load_yaml_file(config_path, f"{where}: config", extends=True)
            space = load_yaml_file(space_path, f"{where}: space")
        except (FileNotFoundError, ValueError) as err:
            raise TuneError(str(err)) from None
        if not isinstance(base, dict) or len(base) != 1:
            raise TuneError(f"{where}: config {config_path} must have one top-level key, the algorithm")
        algo = next(iter(base))
        base = deep_merge(base, var.overrides)
        space_algo, dims = parse_space(space, str(space_path))
        if space_algo != algo:
            raise TuneError(f"{where}: the space {space_path} is for {space_algo}, the config for {algo}")
        try:
            cfg = parse_config(base, source=f"{where} ({display_path(config_path)})")
        except ConfigError as err:
            raise TuneError(str(err)) from None
        if cfg.learner != "jax":
            raise TuneError(f"{where}: ewip tune runs the jitted learner (learner: jax), got {cfg.learner}")
        variant = Variant(name, algo, base, config_path, space_path, dims, cfg.n_timesteps, out / name)
        check_space(base, dims, space_path, where)
        variants.append(variant)
    return Tune(spec.name or path.stem, path, spec, raw, out, variants)
