"""The one validation layer and the one YAML loader of every config dialect (training, JAX learner, study,
tune, search space, evaluation, warm start, terrain), written once so that every message reads alike.

* :func:`number`: a real (or whole) number, finite, within bounds; the one range check of the
  package (``control_dt must be a number > 0, got -1``).
* :func:`layer_sizes`: a network's hidden layer sizes, each within :data:`~ewip_bullet.limits.MAX_LAYER_UNITS`.
* :func:`check_value`, :func:`parse_dataclass`: a value checked against a type annotation (and the bounds in
  a field's ``metadata``); a mapping read into a typed dataclass: unknown keys refused, nested dataclasses
  and mappings of them read the same way; every error names the file and the key path
  (``study.yaml: variants.ppo.seeds must be ...``).
* :func:`require_known_keys`: a mapping with no key it does not know (a typo never falls back silently to a
  default).
* :func:`load_yaml`, :func:`load_yaml_file`: YAML text or a file, refusing a key given twice, a text over
  :data:`MAX_YAML_BYTES` and a document over :data:`MAX_YAML_NODES` nodes with its aliases expanded; with
  ``extends=True`` a file may name a base (``extends: ppo_eh_tuned.yaml``) whose resolved contents its own
  are deep-merged over (:func:`deep_merge`), so that a variant shows only what it changes.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Iterable, Union

import numpy as np
import yaml

from .limits import MAX_LAYER_UNITS

__all__ = ["number", "layer_sizes", "check_value", "parse_dataclass", "require_known_keys", "load_yaml",
           "load_yaml_file", "deep_merge", "EXTENDS", "MAX_YAML_BYTES", "MAX_YAML_NODES", "MAX_EXTENDS_DEPTH"]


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


def layer_sizes(value: Any, where: str) -> tuple[int, ...]:
    """A network's hidden layers (``net_arch``): a non-empty list of positive integers, none over
    :data:`~ewip_bullet.limits.MAX_LAYER_UNITS`, as a tuple; or a ``ValueError`` naming ``where``."""
    if not isinstance(value, (list, tuple)) or not value or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value):
        raise ValueError(f"{where}: must be a non-empty list of positive layer sizes, got {value!r}")
    if max(value) > MAX_LAYER_UNITS:
        raise ValueError(f"{where}: a layer of {max(value)} units is over the limit of {MAX_LAYER_UNITS}")
    return tuple(int(n) for n in value)


#: How a message names a type a value may have (``seeds must be an integer or a list, got 'ten'``).
_KIND_NAMES = {bool: "true, false", int: "an integer", float: "a number", str: "a string", dict: "a mapping",
               list: "a list", tuple: "a list"}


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
        if len(errors) == 1:
            raise ValueError(errors[0])
        kinds = [_KIND_NAMES.get(typing.get_origin(o) or o, getattr(o, "__name__", str(o))) for o in options]
        raise ValueError(f"{where} must be {', '.join(kinds[:-1])} or {kinds[-1]}, got {value!r}")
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


def require_known_keys(data: Any, known: Iterable[str], where: str) -> None:
    """Raise ``ValueError`` naming ``where`` unless ``data`` is a mapping whose keys are all in ``known``."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
    known = set(known)
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")


# ------------------------------------------------------------------------------ YAML

#: The largest YAML text read [bytes]: the project's configs are a few kB.
MAX_YAML_BYTES = 1_000_000
#: The most nodes a YAML document may hold with its aliases expanded: a "billion laughs" document (aliases of
#: aliases) is a few lines that expand to 10^9 nodes, which every consumer that walks it would pay for.
MAX_YAML_NODES = 100_000
#: The key by which a config names its base (``extends: ppo_eh_tuned.yaml``), relative to its own folder.
EXTENDS = "extends"
#: The most files one chain of bases may hold (a variant of a variant of ...): the committed configs use 3.
MAX_EXTENDS_DEPTH = 16


def load_yaml(text: str, where: str):
    """``yaml.safe_load`` that refuses a key given twice in one mapping (PyYAML keeps the last one
    silently), naming ``where``, the key and its line. Raises ``ValueError`` (also for YAML syntax, and for a
    text over :data:`MAX_YAML_BYTES` or a document over :data:`MAX_YAML_NODES` nodes with its aliases
    expanded, or one whose alias refers to itself)."""
    if len(text) > MAX_YAML_BYTES:
        raise ValueError(f"{where}: {len(text)} characters of YAML, over the limit of {MAX_YAML_BYTES}")

    class StrictLoader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # ``<<: *anchor``: merged keys may be overridden by the mapping's own
            key = loader.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                continue  # the base constructor reports an unhashable key itself
            if key in seen:
                raise ValueError(f"{where}: key {key!r} appears twice in one mapping (lines "
                                 f"{seen[key] + 1} and {key_node.start_mark.line + 1})")
            seen[key] = key_node.start_mark.line
        loader.flatten_mapping(node)
        return loader.construct_mapping(node, deep=deep)

    StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    loader = StrictLoader(text)
    try:
        node = loader.get_single_node()   # the node graph: an alias is the anchored node itself, not a copy
        if node is None:
            return None
        _check_expanded_size(node, where)
        return loader.construct_document(node)
    except yaml.YAMLError as err:
        raise ValueError(f"{where}: not valid YAML: {err}") from None
    finally:
        loader.dispose()


def _check_expanded_size(root, where: str) -> None:
    """Refuse a node graph over :data:`MAX_YAML_NODES` nodes with every alias expanded, or with a cycle."""
    sizes: dict[int, int] = {}    # a node's expanded size, computed once however often it is aliased
    open_nodes: set[int] = set()

    def size(node) -> int:
        if id(node) in sizes:
            return sizes[id(node)]
        if id(node) in open_nodes:
            raise ValueError(f"{where}: an alias refers to a node that contains it (line {node.start_mark.line + 1}); "
                             "a config is a tree")
        if isinstance(node, yaml.ScalarNode):
            return 1
        open_nodes.add(id(node))
        children = node.value if isinstance(node, yaml.SequenceNode) else [n for pair in node.value for n in pair]
        total = 1
        for child in children:
            total += size(child)
            if total > MAX_YAML_NODES:
                raise ValueError(f"{where}: over {MAX_YAML_NODES} nodes with its aliases expanded (an alias of "
                                 f"aliases, line {node.start_mark.line + 1}?); the limit is {MAX_YAML_NODES}")
        open_nodes.discard(id(node))
        sizes[id(node)] = total
        return total

    size(root)


def load_yaml_file(path: str | Path, what: str = "config", extends: bool = False):
    """The YAML in ``path`` (a key given twice is refused); ``FileNotFoundError`` and ``ValueError``
    name ``what`` and the file. With ``extends``, a mapping's top-level ``extends: BASE`` (a file relative to
    ``path``'s folder) is resolved: BASE's resolved contents with the rest of ``path``'s deep-merged over them
    (:func:`deep_merge`); a missing base, a chain that returns to a file or one over
    :data:`MAX_EXTENDS_DEPTH` files is a ``ValueError`` naming the chain."""
    return _load_file(Path(path), what, extends, ())


def _load_file(path: Path, what: str, extends: bool, chain: tuple[Path, ...]):
    try:
        text = path.read_text()
    except FileNotFoundError:
        if chain:
            raise ValueError(f"{what} {chain[-1]}: its base {path} (extends) is not found") from None
        raise FileNotFoundError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {path} is a folder, not a file") from None
    data = load_yaml(text, f"{what} {path}")
    if not extends or not isinstance(data, dict) or EXTENDS not in data:
        return data
    base_name = data.pop(EXTENDS)
    where = f"{what} {path}: {EXTENDS}"
    if not isinstance(base_name, str) or not base_name:
        raise ValueError(f"{where} must name a base file (a string), got {base_name!r}")
    base_path = (path.parent / base_name).resolve()
    seen = chain + (path.resolve(),)
    if base_path in seen:
        cycle = " -> ".join(p.name for p in seen[seen.index(base_path):] + (base_path,))
        raise ValueError(f"{where}: the bases make a cycle ({cycle}); a base may not extend its variant")
    if len(seen) > MAX_EXTENDS_DEPTH:
        raise ValueError(f"{where}: over {MAX_EXTENDS_DEPTH} bases in one chain ({' -> '.join(p.name for p in seen)})")
    base = _load_file(base_path, what, True, seen)
    if not isinstance(base, dict):
        raise ValueError(f"{where}: the base {base_path} is not a mapping, got {type(base).__name__}")
    return deep_merge(base, data)


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into a copy of ``base``: mappings merge key by key, anything else (a list too) replaces."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out
