"""No circular imports between the project's modules (parsed with ``ast``, nothing is imported).

Every import counts, at module level or inside a function (a function-local import that closes a
circle only hides it until the function runs); ``if TYPE_CHECKING:`` blocks do not run and do not
count. A module's own packages are always initialised before it, so importing them is no edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

from tests.test_architecture import LAYER

REPO = Path(__file__).resolve().parents[1]


def _module_name(path: Path, repo: Path) -> str:
    parts = list(path.relative_to(repo).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.Module):
    """Every import node that can run: anywhere but under ``if TYPE_CHECKING:``."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node):
            stack += node.orelse
        else:
            stack += list(ast.iter_child_nodes(node))


def import_graph(repo: Path = REPO, packages=tuple(LAYER)) -> dict[str, set[str]]:
    """module -> the project modules it imports."""
    paths = [p for pkg in packages if (repo / pkg).is_dir() for p in sorted((repo / pkg).rglob("*.py"))]
    files = {_module_name(p, repo): p for p in paths}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        for node in _imports(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    anchor = anchor[: len(anchor) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                # the module itself, or the nearest enclosing project module
                while t and t not in files:
                    t = t.rpartition(".")[0]
                # a module's own packages are always initialised before it: not an edge of a cycle
                if t and t != mod and not mod.startswith(t + "."):
                    graph[mod].add(t)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph (a list of modules, first == last), or None."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return path[path.index(n) :] + [n]
            if n not in state and (c := visit(n)):
                return c
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_no_circular_imports() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "circular import: " + " -> ".join(cycle or [])


def test_the_check_sees_a_cycle(tmp_path: Path) -> None:
    pkg = tmp_path / "twin"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from twin import b\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    pass\nfrom twin.a import x\n")
    graph = import_graph(tmp_path, ("twin",))
    assert find_cycle(graph) in (["twin.a", "twin.b", "twin.a"], ["twin.b", "twin.a", "twin.b"])
    (pkg / "b.py").write_text("def g():\n    from twin.a import x\n")  # hidden in a function: still a circle
    assert find_cycle(import_graph(tmp_path, ("twin",))) is not None
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from twin.a import x\n")
    assert find_cycle(import_graph(tmp_path, ("twin",))) is None
