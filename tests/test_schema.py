"""ttutil.schema: a decoded TOML document -> a frozen dataclass tree, one-line errors naming the key."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Literal

import pytest

from ttutil.fields import param
from ttutil.schema import SchemaError, from_file, read


class Mode(enum.Enum):
    FAST = "fast"
    SLOW = "slow"


@dataclass(frozen=True)
class Circle:
    r: float = param(help="radius", unit="m", lo=0.0, hi=10.0)
    type: Literal["circle"] = "circle"

    def __post_init__(self) -> None:
        if not self.r > 0:
            raise ValueError(f"r: must be > 0 m, got {self.r:g}")


@dataclass(frozen=True)
class Box:
    length: float
    type: Literal["box"] = "box"


@dataclass(frozen=True)
class Inner:
    v_max: float = param(1.0, "speed limit", unit="m/s", lo=0.0, hi=3.0)
    mode: Mode = Mode.FAST


@dataclass(frozen=True)
class Doc:
    name: str = param(help="the name")
    inner: Inner = field(default_factory=Inner)
    shapes: tuple[Circle | Box, ...] = ()
    pos: tuple[float, float] = (0.0, 0.0)
    count: int | None = None
    tags: dict[str, str] = field(default_factory=dict)
    kind: Literal["a", "b"] = "a"
    source: str = field(default="", metadata={"toml": False})


def test_reads_a_tree_with_defaults():
    d = read(
        Doc,
        {
            "name": "x",
            "inner": {"v_max": 2, "mode": "slow"},
            "shapes": [{"r": 1.0}, {"type": "box", "length": 2.0}],
            "pos": [1, 2.5],
            "count": 3,
            "tags": {"a": "b"},
        },
    )
    assert d.inner == Inner(2.0, Mode.SLOW) and isinstance(d.inner.v_max, float)
    assert d.shapes == (Circle(1.0), Box(2.0)) and d.pos == (1.0, 2.5) and d.count == 3
    assert read(Doc, {"name": "y"}) == Doc("y")


@pytest.mark.parametrize(
    "data, message",
    [
        ({}, "f.toml: name: missing (the name)"),
        ({"name": "x", "nmae": 1}, "f.toml: nmae: unknown field (allowed: count, inner, kind, name, pos, shapes,"),
        ({"name": "x", "source": "s"}, "f.toml: source: unknown field"),
        ({"name": "x", "inner": {"v_max": 3.5}}, "f.toml: inner.v_max = 3.5 is outside [0, 3] m/s"),
        ({"name": "x", "inner": {"v_max": True}}, "f.toml: inner.v_max: must be a number, got True"),
        ({"name": "x", "inner": {"v_max": float("nan")}}, "f.toml: inner.v_max: must be finite, got nan"),
        ({"name": "x", "inner": {"mode": "warp"}}, "f.toml: inner.mode: must be one of 'fast', 'slow', got 'warp'"),
        ({"name": "x", "inner": 3}, "f.toml: inner: must be a table, got int"),
        ({"name": "x", "shapes": [{"r": 1}, {"type": "cone"}]}, "f.toml: shapes[1].type: must be one of"),
        ({"name": "x", "shapes": [{"r": -1}]}, "f.toml: shapes[0].r = -1.0 is outside [0, 10] m"),
        ({"name": "x", "shapes": [{"r": 0}]}, "f.toml: shapes[0].r: must be > 0 m, got 0"),
        ({"name": "x", "shapes": [{"type": "box"}]}, "f.toml: shapes[0].length: missing"),
        ({"name": "x", "pos": [1]}, "f.toml: pos: must be an array of 2, got [1]"),
        ({"name": "x", "pos": [1, "a"]}, "f.toml: pos[1]: must be a number, got 'a'"),
        ({"name": "x", "count": 2.5}, "f.toml: count: must be an integer, got 2.5"),
        ({"name": "x", "tags": {"a": 1}}, "f.toml: tags.a: must be a string, got 1"),
        ({"name": "x", "kind": "c"}, "f.toml: kind: must be one of 'a', 'b', got 'c'"),
    ],
)
def test_each_error_is_one_line_naming_the_full_key(data, message):
    with pytest.raises(SchemaError) as ei:
        read(Doc, data, "f.toml")
    assert "\n" not in str(ei.value) and str(ei.value).startswith(message), str(ei.value)


def test_from_file(tmp_path):
    p = tmp_path / "d.toml"
    p.write_text('name = "z"\n[inner]\nv_max = 0.5\n')
    assert from_file(Doc, p).inner.v_max == 0.5
    with pytest.raises(SchemaError, match="no such file"):
        from_file(Doc, tmp_path / "missing.toml")
    p.write_text("name = = 1")
    with pytest.raises(SchemaError, match=r"d.toml: not valid TOML"):
        from_file(Doc, p)
