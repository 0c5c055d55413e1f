"""Checks that the docs describe the code as it is and say each thing once.

    python scripts/check_docs.py [FILE.md ...]        # default: README.md and docs/*.md

- every repository path (``ewip_bullet/…``, ``tests/…``, ``docs/…`` …) named exists, except output
  paths a command is told to write (``runs/``, ``results/``, ``policies/NAME`` …: listed in WRITTEN);
- every dotted ``ewip_bullet.module.name`` resolves to a module and a name defined or imported in it;
- every ``ewip COMMAND`` is a command of :data:`ewip_bullet.cli.COMMANDS` and each ``--flag`` after it
  appears in that command's module;
- every Markdown table row has its header's number of cells (a literal ``|`` in a cell must be ``\\|``);
- no paragraph of prose appears twice, word for word or nearly (difflib ratio > 0.85), across the files.

Exits 1 when anything is found. Run it from the repository root with the package importable.
"""

from __future__ import annotations

import ast
import difflib
import importlib.util
import itertools
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Paths the docs name as what a command writes (they need not exist in a checkout).
WRITTEN = ("policies/ppo_eh_s1", "policies/NAME", "train/configs/tuned")
NEAR = 0.85


def _names_of(module_file: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(module_file.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def _module_file(name: str) -> Path | None:
    base = ROOT.joinpath(*name.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return base.with_suffix(".py") if base.with_suffix(".py").is_file() else None


def check_references(path: Path, text: str, commands: dict[str, str]) -> list[str]:
    problems = []
    for n, line in enumerate(text.splitlines(), 1):
        for m in re.finditer(r"(?<![\w/.-])((?:ewip_bullet|tests|docs|benchmarks|scripts|train|eval|policies|urdf)"
                             r"/[\w./-]*\w)(?![\w{*])", line):
            p = m.group(1)
            if not p.startswith(WRITTEN) and not (ROOT / p).exists() and not (path.parent / p).exists():
                problems.append(f"{path.name}:{n}: no such path {p}")
        for m in re.finditer(r"\bewip_bullet(?:\.[A-Za-z_]\w*)+", line):
            parts = m.group(0).split(".")
            for k in range(len(parts), 0, -1):
                module = _module_file(".".join(parts[:k]))
                if module is not None:
                    if k < len(parts) and parts[k] not in _names_of(module):
                        problems.append(f"{path.name}:{n}: {'.'.join(parts[:k])} has no {parts[k]}")
                    break
            else:
                problems.append(f"{path.name}:{n}: no module {m.group(0)}")
    joined = text.replace("\\\n", " ")
    for m in re.finditer(r"(?<![\w-])ewip ([a-z0-9]+)((?: [^`\n|]*)?)", joined):
        command, rest = m.group(1), m.group(2)
        if command not in commands:
            problems.append(f"{path.name}: ewip {command}: no such command")
            continue
        for flag in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", rest):
            if f'"{flag}"' not in commands[command] and f"'{flag}'" not in commands[command]:
                problems.append(f"{path.name}: ewip {command} has no {flag}")
    return problems


def check_tables(path: Path, text: str) -> list[str]:
    problems, header = [], None
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s.startswith("|") and not s.startswith("|--"):
            cells = len(re.findall(r"(?<!\\)\|", s)) - 1
            if header is None:
                header = (n, cells)
            elif cells != header[1]:
                problems.append(f"{path.name}:{n}: {cells} cells, its table's header (line {header[0]}) has "
                                f"{header[1]}: an unescaped | in a cell?")
        elif not s.startswith("|"):
            header = None
    return problems


def paragraphs(path: Path, text: str):
    for block in re.split(r"\n\s*\n", text):
        prose = " ".join(block.split())
        if len(prose) >= 80 and not prose.startswith(("|", "```", "<!--", "![")) and not block.startswith("    "):
            yield path.name, prose


def check_duplicates(all_paragraphs) -> list[str]:
    problems, seen = [], {}
    for where, prose in all_paragraphs:
        if prose in seen:
            problems.append(f"{where} repeats a paragraph of {seen[prose]}: {prose[:90]}…")
        else:
            seen[prose] = where
    unique = list(seen.items())
    for (a, wa), (b, wb) in itertools.combinations(unique, 2):
        if abs(len(a) - len(b)) > 0.3 * max(len(a), len(b)):
            continue
        matcher = difflib.SequenceMatcher(None, a, b, autojunk=False)
        if matcher.quick_ratio() > NEAR and matcher.ratio() > NEAR:
            problems.append(f"{wb} nearly repeats a paragraph of {wa} ({matcher.ratio():.2f}): {b[:90]}…")
    return problems


def main(argv: list[str] | None = None) -> int:
    files = [Path(f) for f in (argv if argv else [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])]
    sys.path.insert(0, str(ROOT))
    from ewip_bullet.cli import COMMANDS

    commands = {name: Path(importlib.util.find_spec(module).origin).read_text()
                for name, (module, _, _) in COMMANDS.items()}
    problems, prose = [], []
    for path in files:
        text = path.read_text()
        problems += check_references(path, text, commands) + check_tables(path, text)
        prose += list(paragraphs(path, text))
    problems += check_duplicates(prose)
    print("\n".join(problems) or f"{len(files)} files: every path, name, command and table holds; no paragraph twice")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
