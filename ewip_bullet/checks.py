"""The checks every config and argument gets, written once.

* :func:`number`: a real (or whole) number, finite, within bounds; the one range check of the
  package, so that every message reads alike (``control_dt must be a number > 0, got -1``).
* :func:`parse_dataclass`: a mapping read into a typed dataclass: unknown keys refused, each value
  checked against its field's annotation (and the bounds in its ``metadata``), nested dataclasses and
  mappings of them read the same way; every error names the file and the key path
  (``study.yaml: variants.ppo.seeds must be ...``).
* :func:`load_yaml_file`: a YAML file, refusing a key given twice, with the file named in every error.

The training, study and evaluation configs are read with these.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Union

import numpy as np

from ._validate import load_yaml, require_known_keys

__all__ = ["number", "check_value", "parse_dataclass", "load_yaml_file", "require_known_keys"]


def _describe(integer: bool, lo, hi, lo_open: bool, hi_open: bool) -> str:
    what = "an integer" if integer else "a number"
    if lo is not None and hi is not None:
        return f"{what} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{what} {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{what} {'<' if hi_open else '<='} {hi:g}"
    return f"a finite {what[2:] if what.startswith('a ') else what[3:]}"


def number(value: Any, where: str, *, integer: bool = False, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, allow_inf: bool = False):
    """``value`` as an ``int`` (``integer``; a float such as 2.0 is accepted) or a ``float``, or a
    ``ValueError`` naming ``where`` and the range. Booleans are not numbers here; NaN never passes, and
    infinity only with ``allow_inf``."""
    ok = (not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))
          and not math.isnan(value) and (allow_inf or math.isfinite(value)))
    if ok and integer:
        ok = math.isfinite(value) and float(value).is_integer()
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        raise ValueError(f"{where} must be {_describe(integer, lo, hi, lo_open, hi_open)}, got {value!r}")
    return int(value) if integer else float(value)


def check_value(value: Any, kind: Any, where: str, meta: typing.Mapping[str, Any] | None = None) -> Any:
    """``value`` as the declared type ``kind`` (and the bounds in ``meta``), or a ValueError naming ``where``."""
    meta = meta or {}
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:   # the first that reads it: int before list, say
            try:
                return check_value(value, option, where, meta)
            except ValueError as err:
                errors.append(str(err))
        raise ValueError(errors[0] if len(errors) == 1 else
                         f"{where} must be one of {[getattr(o, '__name__', str(o)) for o in options]}, got {value!r}")
    if kind is Any:
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false, got {value!r}")
        return value
    if kind in (int, float):
        return number(value, where, integer=kind is int, lo=meta.get("lo"), hi=meta.get("hi"),
                      lo_open=meta.get("lo_open", False), hi_open=meta.get("hi_open", False))
    if kind is str:
        if not isinstance(value, str) or (not value and meta.get("non_empty")):
            raise ValueError(f"{where} must be a{' non-empty' if meta.get('non_empty') else ''} string, got {value!r}")
        if "choices" in meta and value not in meta["choices"]:
            raise ValueError(f"{where} must be one of {list(meta['choices'])}, got {value!r}")
        return value
    if dataclasses.is_dataclass(kind):
        return parse_dataclass(kind, value, where)
    if kind is dict or origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a mapping, got {value!r}")
        if origin is dict and args:
            return {k: check_value(v, args[1], f"{where}.{k}", meta) for k, v in value.items()}
        return dict(value)
    if origin is tuple and len(args) == 2 and args[1] is not Ellipsis:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise ValueError(f"{where} must be a pair [lo, hi], got {value!r}")
        lo, hi = (check_value(v, a, f"{where}[{i}]", {}) for i, (v, a) in enumerate(zip(value, args)))
        if lo > hi:
            raise ValueError(f"{where} must have lo <= hi, got {value!r}")
        return (lo, hi)
    if kind in (tuple, list) or origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a list, got {value!r}")
        item = args[0] if args else None
        items = [check_value(v, item, f"{where}[{i}]", {}) for i, v in enumerate(value)] if item is not None else value
        if meta.get("non_empty") and not items:
            raise ValueError(f"{where} must not be empty")
        return tuple(items) if (kind is tuple or origin is tuple) else list(items)
    raise TypeError(f"no check for {kind!r} ({where})")  # a field declared with a type this module lacks


def parse_dataclass(cls, data: Any, where: str, top: bool = False):
    """``data`` (a mapping) as a ``cls`` instance, each field checked by its annotation and metadata
    (``lo``, ``hi``, ``lo_open``, ``hi_open``, ``choices``, ``non_empty``); a missing required field, an
    unknown key or a wrong value is a ``ValueError`` naming ``where`` and the key path. ``where`` is the
    key path so far (``"paper.yaml: video"``), or with ``top`` the file alone (``"study.yaml"``)."""
    if data is None:
        data = {}
    require_known_keys(data, (f.name for f in dataclasses.fields(cls)), where)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    missing = [n for n, f in fields.items() if n not in data and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ValueError(f"{where}: missing required key(s) {missing}")
    sep = ": " if top else "."
    out = {name: check_value(value, hints[name], f"{where}{sep}{name}", fields[name].metadata)
           for name, value in data.items()}
    return cls(**out)


def load_yaml_file(path: str | Path, what: str = "config"):
    """The YAML in ``path`` (a key given twice is refused); ``FileNotFoundError`` and ``ValueError``
    name ``what`` and the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {path} is a folder, not a file") from None
    return load_yaml(text, f"{what} {path}")
