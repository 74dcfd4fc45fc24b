"""The package shows its architecture (docs/design.md): its modules import one another without a
cycle, and none is over 400 lines. The graph is tools/import_graph.py's, read from the source."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
graph = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(graph)


def _cycles(edges) -> str:
    return "; ".join(" <-> ".join(c) for c in graph.cycles(edges))


def test_no_import_cycle_among_top_level_imports():
    edges = [e for e in graph.edges(ROOT) if not e.local]
    assert not graph.cycles(edges), f"import cycles at the top of modules: {_cycles(edges)}"


def test_no_import_cycle_counting_function_local_imports():
    edges = graph.edges(ROOT)
    assert not graph.cycles(edges), (f"import cycles (a function-local import hides one): "
                                     f"{_cycles(edges)}")


def test_no_module_of_the_package_is_over_400_lines():
    long = [f"{p.relative_to(ROOT)} ({n})" for p, n in graph.long_files(ROOT)]
    assert not long, f"over {graph.MAX_LINES} lines: {', '.join(long)}"


def test_the_graph_finds_cycles_through_packages_and_local_imports(tmp_path):
    pkg = tmp_path / "jellywarp"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "",
        "a.py": "from jellywarp import b\n",                        # the module jellywarp.b
        "b.py": "def f():\n    from jellywarp.a import x\n",        # local: a <-> b
        "c.py": "from jellywarp.sub.inner import y\n",              # runs sub/__init__ first
        "d.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                "    from jellywarp.c import z\n",                  # not run: no edge
        "sub/__init__.py": "from .inner import y\n",
        "sub/inner.py": "import jellywarp.c\n",                      # sub <-> c, inner <-> c
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    edges = graph.edges(tmp_path)
    assert graph.cycles(edges) == [["jellywarp.a", "jellywarp.b"],
                                   ["jellywarp.c", "jellywarp.sub", "jellywarp.sub.inner"]]
    assert graph.cycles([e for e in edges if not e.local]) == [
        ["jellywarp.c", "jellywarp.sub", "jellywarp.sub.inner"]]
    assert not any(e.source == "jellywarp.d" for e in edges)
    assert graph.main([str(tmp_path)]) == 1
