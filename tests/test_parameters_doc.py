"""``docs/parameters.md`` is the configs' tables as they are: regenerated, it is unchanged, and no
field of any component config lacks a meaning."""

from __future__ import annotations

import dataclasses

import pytest

from trailer_twin import paramtable
from ttutil.fields import param
from ttutil.paramtable import comment_meanings, render_section, rows


def test_parameters_md_matches_the_configs():
    assert paramtable.DOC.read_text() == paramtable.render(), (
        "docs/parameters.md is out of date: run python -m trailer_twin.paramtable"
    )


@pytest.mark.parametrize("title, cls", [(t, c) for t, c, _ in paramtable.sections()], ids=lambda v: str(v))
def test_every_field_has_a_meaning(title, cls):
    empty = [r.name for r in rows(cls) if not r.meaning.strip()]
    assert not empty, f"{title} ({cls.__qualname__}): no meaning for {', '.join(empty)} (param(help=...) or a comment)"


def test_the_component_configs_are_all_listed():
    titles = {t for t, _, _ in paramtable.sections()}
    for need in (
        "Shared horizon",
        "Twin",
        "Datagen",
        "Training",
        "Residual",
        "MPC",
        "Planner",
        "Nav loop",
        "Evaluation",
    ):
        assert need in titles


@dataclasses.dataclass(frozen=True)
class _Probe:
    # the group's comment
    a_m: float = 1.0
    b_s: float = 2.0  # b's own comment

    c: int = param(3, "declared help", unit="kg")
    d: tuple[int, ...] = (1, 2)


def test_meaning_unit_and_default_come_from_the_declaration_or_the_comment():
    assert comment_meanings(_Probe) == {"a_m": "the group's comment", "b_s": "b's own comment", "c": "", "d": ""}
    got = {r.name: (r.type, r.default, r.unit, r.meaning) for r in rows(_Probe)}
    assert got["a_m"] == ("float", "1.0", "m", "the group's comment")
    assert got["b_s"] == ("float", "2.0", "s", "b's own comment")
    assert got["c"] == ("int", "3", "kg", "declared help")
    assert got["d"][3] == ""  # a blank line ended the group: no meaning (the test above catches it)
    assert "| `c` | `int` | `3` | kg | declared help |" in render_section("Probe", _Probe)
