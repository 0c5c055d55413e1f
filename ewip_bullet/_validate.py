"""The check every config-like mapping gets: a mapping, and no key it does not know (typos never
fall back silently to a default)."""

from __future__ import annotations

from typing import Any, Iterable


def require_known_keys(data: Any, known: Iterable[str], where: str) -> None:
    """Raise ``ValueError`` naming ``where`` unless ``data`` is a mapping whose keys are all in ``known``."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
    known = set(known)
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")


def load_yaml(text: str, where: str):
    """``yaml.safe_load`` that refuses a key given twice in one mapping (PyYAML keeps the last one
    silently), naming ``where``, the key and its line. Raises ``ValueError`` (also for YAML syntax)."""
    import yaml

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
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        raise ValueError(f"{where}: not valid YAML: {err}") from None
