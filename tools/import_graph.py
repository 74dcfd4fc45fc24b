"""The import graph of the jellywarp package, read from its source with ``ast`` (docs/design.md,
"The package").

Every ``import jellywarp...`` and ``from jellywarp... import ...`` (relative ones too) of every
module under ``jellywarp/`` is an edge, at the top of its module or inside a function
(function-local). ``from jellywarp import x`` is an edge to the module ``jellywarp.x`` when x is
a module; importing ``jellywarp.a.b`` from outside the package ``jellywarp.a`` is an edge to
``jellywarp.a`` as well (Python runs its ``__init__`` first). Imports under ``if TYPE_CHECKING:``
are not run and are left out.

Prints the cycles (strongly connected components of more than one module) counting every
import, then those counting top-level imports only (an import error waiting for the wrong
import order), the function-local imports of package modules file by file, and the files over
400 lines. Exit status 1 when a cycle exists.

    python tools/import_graph.py [ROOT]      # ROOT: the repository (default: this file's parent's)
"""

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "jellywarp"
MAX_LINES = 400


@dataclass(frozen=True)
class Edge:
    source: str      # importing module
    target: str      # imported module
    path: Path       # the importing file
    line: int
    local: bool      # inside a function


def modules(root: Path) -> dict[str, Path]:
    """Module name -> file of every module of the package (a package's is its __init__.py)."""
    out = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """(node, inside a function) of every import statement that runs, in source order."""
    found = []

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                found.append((child, local))
            elif isinstance(child, ast.If) and _is_type_checking(child.test):
                for other in child.orelse:
                    visit(ast.Module(body=[other], type_ignores=[]), local)
            else:
                visit(child, local or isinstance(
                    child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(tree, False)
    return found


def _known(name: str, known) -> str | None:
    """The longest prefix of the dotted ``name`` that is a module of the package."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        prefix = ".".join(parts[:k])
        if prefix in known:
            return prefix
    return None


def edges(root: Path) -> list[Edge]:
    """Every import of a package module by a package module."""
    known = modules(root)
    out = []
    for source, path in known.items():
        package = source if path.name == "__init__.py" else source.rpartition(".")[0]
        for node, local in _imports(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [_known(a.name, known) for a in node.names]
            else:
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                    name = ".".join(base + ([node.module] if node.module else []))
                else:
                    name = node.module or ""
                for a in node.names:
                    sub = f"{name}.{a.name}"
                    targets.append(sub if sub in known else _known(name, known))
            for target in targets:
                if target is None:
                    continue
                # the packages above the target that the source is not already inside run first
                parts = target.split(".")
                chain = [".".join(parts[:k]) for k in range(2, len(parts))] + [target]
                for t in chain:
                    inside = source == t or source.startswith(t + ".")
                    if t in known and not inside:
                        out.append(Edge(source, t, path, node.lineno, local))
    return sorted(set(out), key=lambda e: (str(e.path), e.line, e.target))


def cycles(edge_list) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    graph: dict[str, set] = {}
    for e in edge_list:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index, low, stack, on, found = {}, {}, [], set(), []

    def connect(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph) + 100))
    for v in sorted(graph):
        if v not in index:
            connect(v)
    return sorted(found)


def long_files(root: Path, limit: int = MAX_LINES) -> list[tuple[Path, int]]:
    """(file, lines) of the package's files over ``limit`` lines."""
    out = []
    for path in sorted((root / PACKAGE).rglob("*.py")):
        n = len(path.read_text().splitlines())
        if n > limit:
            out.append((path, n))
    return out


def report(root: Path) -> tuple[str, bool]:
    """The printed report, and whether a cycle exists."""
    all_edges = edges(root)
    top = [e for e in all_edges if not e.local]
    rel = lambda p: p.relative_to(root).as_posix()
    lines = [f"import graph of {PACKAGE}: {len(modules(root))} modules, "
             f"{len({(e.source, e.target) for e in all_edges})} imports between them "
             f"({len({(e.source, e.target) for e in top})} at top level)"]
    for title, chosen in (("cycles counting every import", all_edges),
                          ("cycles counting top-level imports only", top)):
        found = cycles(chosen)
        lines.append(f"{title}: {len(found) or 'none'}")
        for component in found:
            lines.append("  " + " <-> ".join(component))
            members = set(component)
            for e in chosen:
                if e.source in members and e.target in members:
                    lines.append(f"    {rel(e.path)}:{e.line}: {e.source} -> {e.target}"
                                 + (" (function-local)" if e.local else ""))
    local = [e for e in all_edges if e.local]
    lines.append(f"function-local imports of package modules: {len(local) or 'none'}")
    for path in sorted({e.path for e in local}):
        mine = [e for e in local if e.path == path]
        lines.append(f"  {rel(path)}: " + ", ".join(f"{e.target} (line {e.line})" for e in mine))
    long = long_files(root)
    lines.append(f"files over {MAX_LINES} lines: {len(long) or 'none'}")
    lines += [f"  {rel(p)}: {n}" for p, n in long]
    return "\n".join(lines), bool(cycles(all_edges))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0]) if argv else Path(__file__).resolve().parent.parent
    text, cyclic = report(root)
    print(text)
    return 1 if cyclic else 0


if __name__ == "__main__":
    sys.exit(main())
