"""What a command wrote into its output folder: a manifest of its own files (in a hidden marker file), so
that ``--force`` replaces only those and never a file the command did not write (a user's notes beside the
results). A folder without a manifest is not the command's: ``--force`` refuses it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["files_in", "write_manifest", "manifest_files", "foreign_files"]


def files_in(folder: Path) -> list[str]:
    """Every file under ``folder``, as sorted paths relative to it."""
    folder = Path(folder)
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() or p.is_symlink())


def write_manifest(folder: Path, marker: str, files: list[str], info: dict[str, Any] | None = None) -> None:
    """Write ``folder/marker``: ``info`` and the ``files`` the command wrote there (relative paths)."""
    path = Path(folder) / marker
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps({**(info or {}), "files": sorted(set(files) - {marker})}, indent=1) + "\n")
    tmp.replace(path)


def manifest_files(folder: Path, marker: str) -> set[str] | None:
    """The files ``folder/marker`` lists as the command's own, or None when it lists none (no marker, an
    unreadable one, or one written before manifests were kept)."""
    try:
        data = json.loads((Path(folder) / marker).read_text())
    except (OSError, ValueError):
        return None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return set(files)


def foreign_files(folder: Path, marker: str) -> list[str] | None:
    """The files in ``folder`` that its manifest does not list (the command did not write them), or None
    when it has no manifest."""
    own = manifest_files(folder, marker)
    if own is None:
        return None
    return [f for f in files_in(folder) if f not in own and f != marker]
