"""The package's layout checks: import cycles, function-level imports, module and function sizes.

    python scripts/check_layout.py [--imports] [--sizes] [PATH ...]

Reads ewip_bullet/ with ast only (nothing is imported). An import cycle is a cycle in the graph of
ewip_bullet modules, where an edge is any import of one module by another, at module level or inside a
function (relative imports resolved; `from pkg import name` counts as importing pkg.name when that is a
module, else pkg; an import of a.b.c is also an edge to the packages a and a.b, which it runs,
unless the importer is inside them). Function-level imports are listed with the comment on their line or the line above,
which should say why the import is not at the top. Sizes: modules over 600 lines, functions over 80.
Exits 1 when there is a cycle or a size over the limits (within PATHs when given).
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "ewip_bullet"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / PACKAGE).rglob("*.py"))}


def resolve(node: ast.ImportFrom, name: str, is_package: bool) -> str:
    """The absolute module name of a `from ... import` statement's base."""
    if not node.level:
        return node.module or ""
    base = name.split(".") if is_package else name.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(name: str, path: Path, known: dict[str, Path]):
    """Yield (imported module, line, inside a function) for each package import in one module."""
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield alias.name, child.lineno, in_function
            elif isinstance(child, ast.ImportFrom):
                base = resolve(child, name, is_package)
                for alias in child.names:
                    full = f"{base}.{alias.name}"
                    yield (full if full in known else base), child.lineno, in_function
            yield from visit(child, nested)

    yield from visit(tree, False)


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []
    counter = [0]

    def connect(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            connect(v)
    return components


def shortest_cycle(graph, start, members):
    """One shortest cycle through start inside a component, for a readable report."""
    queue, parent = deque([start]), {start: None}
    while queue:
        v = queue.popleft()
        for w in sorted(graph.get(v, ())):
            if w == start:
                path = [v]
                while parent[path[-1]] is not None:
                    path.append(parent[path[-1]])
                return list(reversed(path)) + [start]
            if w in members and w not in parent:
                parent[w] = v
                queue.append(w)
    return [start]


def comment_near(lines: list[str], lineno: int) -> str:
    """The comment on an import's line, else on the lines just above it (a comment line, a `try:`, or the
    first of a group of imports)."""
    k = lineno - 1
    while k >= 0:
        line = lines[k]
        if "#" in line:
            return line.split("#", 1)[1].strip()
        stripped = line.strip()
        if k < lineno - 1 and not (stripped.startswith(("import ", "from ", "try:")) or not stripped):
            return ""
        k -= 1
    return ""


def sizes(path: Path):
    """Yield (what, line count) over the limits in one module."""
    text = path.read_text()
    count = text.count("\n")
    if count > MAX_MODULE_LINES:
        yield "module", count
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES:
                yield f"{node.name}() at line {node.lineno}", length


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--imports", action="store_true", help="list the function-level imports")
    parser.add_argument("--sizes", action="store_true", help="list modules and functions over the limits")
    parser.add_argument("paths", nargs="*", help="restrict the listings to these files or folders")
    args = parser.parse_args(argv)
    known = modules()
    chosen = [Path(p).resolve() for p in args.paths]

    def selected(path):
        return not chosen or any(path == c or c in path.parents for c in chosen)

    graph: dict[str, set[str]] = {}
    function_imports = []
    for name, path in known.items():
        graph[name] = set()
        lines = path.read_text().splitlines()
        for target, lineno, in_function in imports(name, path, known):
            if in_function and selected(path):
                function_imports.append((path, lineno, target, comment_near(lines, lineno)))
            if target in known and target != name:
                graph[name].add(target)
            # Importing a.b.c first runs a/__init__ and a/b/__init__: edges to the packages the importer
            # is not inside (its own are already initialising, so importing from them is no cycle).
            parts = target.split(".")
            for k in range(1, len(parts)):
                package = ".".join(parts[:k])
                if package in known and not (name == package or name.startswith(package + ".")):
                    graph[name].add(package)
    failed = False
    cycles = find_cycles(graph)
    for component in cycles:
        failed = True
        print("cycle:", " -> ".join(shortest_cycle(graph, component[0], set(component))),
              f"({len(component)} modules in the component: {', '.join(component)})")
    if not cycles:
        print("no import cycles")
    if args.imports:
        for path, lineno, target, comment in function_imports:
            print(f"{path.relative_to(ROOT)}:{lineno}: {target}  # {comment or '(no reason given)'}")
        print(f"{len(function_imports)} function-level imports")
    if args.sizes or chosen:
        for path in known.values():
            if selected(path):
                for what, count in sizes(path):
                    failed = True
                    print(f"{path.relative_to(ROOT)}: {what}: {count} lines")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
