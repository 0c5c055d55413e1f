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


#: The largest YAML text read [bytes]: the project's configs are a few kB.
MAX_YAML_BYTES = 1_000_000
#: The most nodes a YAML document may hold with its aliases expanded: a "billion laughs" document (aliases of
#: aliases) is a few lines that expand to 10^9 nodes, which every consumer that walks it would pay for.
MAX_YAML_NODES = 100_000


def load_yaml(text: str, where: str):
    """``yaml.safe_load`` that refuses a key given twice in one mapping (PyYAML keeps the last one
    silently), naming ``where``, the key and its line. Raises ``ValueError`` (also for YAML syntax, and for a
    text over :data:`MAX_YAML_BYTES` or a document over :data:`MAX_YAML_NODES` nodes with its aliases
    expanded, or one whose alias refers to itself)."""
    import yaml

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
    import yaml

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
