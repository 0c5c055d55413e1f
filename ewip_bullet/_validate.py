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
