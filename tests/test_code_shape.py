"""The shape of the code: imports at the top, short functions, no dispatch by name.

Parsed with ``ast`` (nothing is imported). A function-local import of one of the project's own
packages is allowed only where it must be lazy (an optional dependency, or the start-up time of a
command that may not need the heavy module); a comment on the import or on the line above it says
why. The whole tree holds at most ``MAX_LOCAL_IMPORTS`` of them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.test_architecture import LAYER

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(name for name in LAYER if (REPO / name / "__init__.py").exists())
MAX_LOCAL_IMPORTS = 30
MAX_FUNCTION_LINES = 100
# function -> why it stays longer than MAX_FUNCTION_LINES (at most three)
LONG_FUNCTIONS: dict[str, str] = {}


def _modules(repo: Path = REPO, packages: list[str] = PACKAGES) -> list[Path]:
    return [p for pkg in packages for p in sorted((repo / pkg).rglob("*.py"))]


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _functions(tree: ast.Module):
    return [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]


def _own_module(node: ast.Import | ast.ImportFrom) -> bool:
    if isinstance(node, ast.ImportFrom):
        return bool(node.level) or (node.module or "").split(".")[0] in LAYER
    return any(a.name.split(".")[0] in LAYER for a in node.names)


def local_imports(repo: Path = REPO, packages: list[str] = PACKAGES) -> list[tuple[str, int, str]]:
    """(module, line, the source line) of every function-local import of a project package."""
    found: list[tuple[str, int, str]] = []
    for path in _modules(repo, packages):
        lines = path.read_text().splitlines()
        seen: set[int] = set()
        for fn in _functions(_tree(path)):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom) and _own_module(node) and node.lineno not in seen:
                    seen.add(node.lineno)
                    # the statement's own lines and the line above it, where its reason is written
                    src = " ".join(lines[max(node.lineno - 2, 0) : node.end_lineno or node.lineno])
                    found.append((str(path.relative_to(repo)), node.lineno, src))
    return found


def test_few_function_local_imports_each_with_its_reason() -> None:
    found = local_imports()
    unexplained = [f"{m}:{line}" for m, line, src in found if "#" not in src]
    assert not unexplained, "function-local imports without a comment saying why:\n" + "\n".join(unexplained)
    assert len(found) <= MAX_LOCAL_IMPORTS, f"{len(found)} function-local imports (at most {MAX_LOCAL_IMPORTS})"


def test_no_function_over_the_limit_beyond_the_listed_exceptions() -> None:
    assert len(LONG_FUNCTIONS) <= 3
    long = []
    for path in _modules():
        for fn in _functions(_tree(path)):
            n = (fn.end_lineno or fn.lineno) - fn.lineno + 1
            key = f"{path.relative_to(REPO)}:{fn.name}"
            if n > MAX_FUNCTION_LINES and key not in LONG_FUNCTIONS:
                long.append(f"{key} ({n} lines)")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(long)


def test_no_dispatch_through_globals() -> None:
    bad = []
    for path in _modules():
        for node in ast.walk(_tree(path)):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("globals", "eval", "exec")
            ):
                bad.append(f"{path.relative_to(REPO)}:{node.lineno}: {node.func.id}()")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    ("src", "count", "explained"),
    [
        ("import os\n\ndef f():\n    from twin import paper  # lazy: start-up\n", 1, 1),
        ("def f():\n    import numpy\n    from nav.mpc import solver\n", 1, 0),
        (
            "def f():\n    # casadi only when asked for\n    from nav.mpc import solver\n",
            1,
            1,
        ),
        ("from twin import paper\n\ndef f():\n    return paper\n", 0, 0),
    ],
)
def test_the_scan_sees_local_imports(tmp_path: Path, src: str, count: int, explained: int) -> None:
    pkg = tmp_path / "twin"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "m.py").write_text(src)
    found = local_imports(tmp_path, ["twin"])
    assert len(found) == count
    assert sum("#" in s for _, _, s in found) == explained
