"""Every parameter two components share is declared once; a second declaration fails here.

An ``ast`` scan of the packages: a module constant, a class-level field or a keyword default whose
name is one of a shared parameter's names and whose value is a literal (``30``, ``0.1``, ``-1``) is
a declaration, allowed only at the parameter's owner. A value read from the owner
(``paper.N_T``, ``PAPER_HORIZON.N``) is a use, not a declaration. The horizon's own fields (N,
n_c, n_f, horizon_n) may not be config fields anywhere else at all: a config holds the
``horizon: Horizon`` record instead (a property reading it through is fine).
"""

from __future__ import annotations

import ast
import functools
from dataclasses import dataclass
from pathlib import Path

import pytest

from twin import config as twin_config
from twin import paper

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("ttutil", "ros2wire", "twin", "datagen", "training", "nav", "experiments", "benchmarks", "trailer_twin")


@dataclass(frozen=True)
class Shared:
    owner: str  # "path/to/module.py:Name" (a module constant) or "path:Class.field"
    names: frozenset[str]  # the names it goes by
    value: float  # its value (checked against the owner at run time)
    horizon_field: bool = False  # one of the Horizon record's fields: no other config may hold it


SHARED: dict[str, Shared] = {
    "N": Shared("twin/paper.py:Horizon.N", frozenset({"N", "HORIZON_N", "horizon_n"}), paper.PAPER_HORIZON.N, True),
    "n_c": Shared("twin/paper.py:Horizon.n_c", frozenset({"n_c", "N_C"}), paper.PAPER_HORIZON.n_c, True),
    "n_f": Shared("twin/paper.py:Horizon.n_f", frozenset({"n_f", "N_F"}), paper.PAPER_HORIZON.n_f, True),
    "dt": Shared(
        "twin/paper.py:Horizon.dt_s",
        frozenset({"dt_s", "control_dt_s", "CONTROL_DT_S", "DT_S", "DEFAULT_DT_S", "CONTROL_PERIOD_S"}),
        paper.PAPER_HORIZON.dt_s,
    ),
    "n_t": Shared("twin/paper.py:N_T", frozenset({"n_t", "N_T"}), paper.N_T),
    "n_e": Shared("twin/paper.py:N_E", frozenset({"n_e", "N_E"}), paper.N_E),
    "epsilon": Shared("twin/paper.py:EPSILON", frozenset({"epsilon", "EPSILON"}), paper.EPSILON),
    "payload bound": Shared(
        "twin/config.py:PAYLOAD_MAX_KG",
        frozenset({"PAYLOAD_MAX_KG", "payload_max_kg", "MAX_PAYLOAD_KG"}),
        twin_config.PAYLOAD_MAX_KG,
    ),
}


def _is_literal(node: ast.AST | None) -> bool:
    if isinstance(node, ast.Constant):
        return isinstance(node.value, int | float) and not isinstance(node.value, bool)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        return _is_literal(node.operand)
    if isinstance(node, ast.Call) and node.args:  # param(30, "...") / field(default=30)
        return _is_literal(node.args[0])
    if isinstance(node, ast.Call):
        return any(k.arg == "default" and _is_literal(k.value) for k in node.keywords)
    return False


def _declarations(src: str, rel: str) -> list[tuple[str, str, bool, bool]]:
    """``(where, name, literal value, is a config field)`` of every module constant, class-level
    field and keyword default in the module ``src`` (``rel``: its path); a config field is a
    class-level field with a default."""
    tree = ast.parse(src, rel)
    out: list[tuple[str, str, bool, bool]] = []

    def target(node: ast.AST) -> tuple[str, ast.AST | None] | None:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            return node.target.id, node.value
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            return node.targets[0].id, node.value
        return None

    for node in tree.body:
        if (t := target(node)) is not None:
            out.append((f"{rel}:{t[0]}", t[0], _is_literal(t[1]), False))
    for cls in ast.walk(tree):
        if isinstance(cls, ast.ClassDef):
            for node in cls.body:
                if (t := target(node)) is not None:
                    out.append((f"{rel}:{cls.name}.{t[0]}", t[0], _is_literal(t[1]), t[1] is not None))
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            args = fn.args
            pos = args.posonlyargs + args.args
            pairs = list(zip(pos[len(pos) - len(args.defaults) :], args.defaults, strict=True))
            pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d is not None]
            for a, d in pairs:
                out.append((f"{rel}:{fn.name}({a.arg}=)", a.arg, _is_literal(d), False))
    return out


@functools.cache
def _all_declarations() -> tuple[tuple[str, str, bool, bool], ...]:
    return tuple(
        d
        for pkg in PACKAGES
        for p in sorted((REPO / pkg).rglob("*.py"))
        for d in _declarations(p.read_text(), p.relative_to(REPO).as_posix())
    )


def test_the_owners_hold_the_values():
    hz = paper.PAPER_HORIZON
    assert (hz.N, hz.n_c, hz.n_f, hz.dt_s) == (30, 15, 3, 0.1)  # paper Sec. VI-A/B
    assert (paper.N_T, paper.N_E, paper.EPSILON) == (200, 15, 0.5)
    assert hz.dt_s == paper.CONTROL_DT_S
    decls = {where: literal for where, _, literal, _ in _all_declarations()}
    for name, s in SHARED.items():
        assert decls.get(s.owner) is True, f"{name}: its owner {s.owner} does not declare it with a literal"


@pytest.mark.parametrize("name", sorted(SHARED))
def test_a_shared_parameter_is_declared_once(name):
    s = SHARED[name]
    second = [where for where, n, literal, _ in _all_declarations() if n in s.names and literal and where != s.owner]
    assert not second, f"{name} is declared at {s.owner}; also at {', '.join(second)}: read it from the owner instead"


def _cli_record(where: str) -> bool:
    """A command line's options record (``ttutil.cli``: ``FooOptions``) has one field per flag,
    ``--n-f`` among them; its default is read from the owner, which the test above checks."""
    return where.rsplit(":", 1)[-1].split(".")[0].endswith("Options")


def test_no_config_holds_its_own_copy_of_the_horizon():
    fields = {n for s in SHARED.values() if s.horizon_field for n in s.names} | {"horizon_n"}
    copies = [
        where
        for where, n, _, is_field in _all_declarations()
        if is_field and n in fields and not where.startswith("twin/paper.py:Horizon.") and not _cli_record(where)
    ]
    assert not copies, f"hold a twin.paper.Horizon (horizon: Horizon) instead of: {', '.join(copies)}"


def test_the_scan_sees_a_second_declaration():
    """The scan itself: a config with its own literal N and a constant N_T = 200 are both found."""
    src = "N_T = 200\n\nclass Probe:\n    N: int = 30\n    horizon: object = None\n    n_t: int = paper.N_T\n"
    found = {(w, lit, f) for w, n, lit, f in _declarations(src, "probe.py")}
    assert ("probe.py:N_T", True, False) in found and ("probe.py:Probe.N", True, True) in found
    assert ("probe.py:Probe.n_t", False, True) in found  # read from the owner: a use
