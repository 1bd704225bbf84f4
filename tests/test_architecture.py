"""The import arrows between the packages point one way (docs/architecture.md):

    benchmarks -> experiments, ros2edge -> nav -> training -> datagen -> twin -> ros2wire -> ttutil -> (nothing)

``ros2edge`` (everything that speaks ROS 2 at run time: twin serve, Ros2IO, the wall-clock loop)
sits above nav and twin, which reach it only through entry points (ttutil.plugins); the twin does
not import the wire at all (``ros2wire`` below it is the codecs and the DDS node, for datagen's
bags, nav's recorder and the edge).

Every module of every package is parsed with ``ast`` (no import, so nothing is executed) and each
``import X`` / ``from X import ...`` naming a project package must name one on a lower layer or the
package itself, wherever it sits (module top, inside a function, under TYPE_CHECKING).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# Layer of each package: a package may import only packages on a strictly lower layer (or itself).
LAYER: dict[str, int] = {
    "ttutil": 0,
    "ros2wire": 1,
    "twin": 2,
    "datagen": 3,
    "training": 4,
    "nav": 5,
    "experiments": 6,
    "ros2edge": 6,  # the ROS 2 edge: twin serve, Ros2IO, the wall-clock loop (beside experiments)
    "benchmarks": 7,  # over every package's bench module, the edge's DDS one included
    "trailer_twin": 8,  # the console-script dispatcher above everything
}


def _package_dirs() -> list[Path]:
    return [REPO / name for name in LAYER if (REPO / name / "__init__.py").exists()]


def _imported_roots(path: Path, package: str) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: inside its own package
                found.append((node.lineno, package))
            elif node.module:
                found.append((node.lineno, node.module.split(".")[0]))
    return found


def test_every_top_level_package_has_a_layer() -> None:
    """A new top-level package must be placed in the arrows (here and in docs/architecture.md)."""
    skip = {"tests", "docs", "assets", "models", "scenarios", "build", "data", "runs", "reports"}
    pkgs = {p.parent.name for p in REPO.glob("*/__init__.py") if p.parent.name not in skip}
    assert pkgs <= set(LAYER), f"top-level packages without a layer: {sorted(pkgs - set(LAYER))}"


@pytest.mark.parametrize("pkg_dir", _package_dirs(), ids=lambda p: p.name)
def test_no_upward_or_sideways_import(pkg_dir: Path) -> None:
    pkg = pkg_dir.name
    bad = []
    for path in sorted(pkg_dir.rglob("*.py")):
        for line, root in _imported_roots(path, pkg):
            if root == pkg or root not in LAYER:
                continue
            if LAYER[root] >= LAYER[pkg]:
                where = f"{path.relative_to(REPO)}:{line}"
                bad.append(f"{where} imports {root} (layer {LAYER[root]} >= {pkg}'s {LAYER[pkg]})")
    assert not bad, "\n".join(bad)


def test_twin_imports_neither_the_wire_nor_the_edge_and_nav_not_the_edge() -> None:
    """The ROS 2 edge sits above twin and nav: twin imports neither ros2wire nor ros2edge, nav not
    ros2edge (it reaches it by entry point, nav.robots)."""
    for pkg, banned in (("twin", {"ros2wire", "ros2edge"}), ("nav", {"ros2edge"})):
        roots = {root for path in (REPO / pkg).rglob("*.py") for _, root in _imported_roots(path, pkg)}
        assert not roots & banned, f"{pkg} imports {sorted(roots & banned)}"
    assert LAYER["ros2edge"] > LAYER["nav"] > LAYER["twin"] and LAYER["benchmarks"] > LAYER["ros2edge"]


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    """The parser must catch the forms an upward import can take."""
    src = tmp_path / "m.py"
    src.write_text("import os\nfrom nav.io import TwinIO\n\ndef f():\n    import experiments.config\n")
    roots = {r for _, r in _imported_roots(src, "twin")}
    assert {"nav", "experiments", "os"} <= roots
