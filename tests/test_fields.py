"""ttutil.fields: a declared field carries its range, and the range check names the key."""

from __future__ import annotations

from dataclasses import dataclass, fields

import pytest

from ttutil.fields import param, spec_of, specs


@dataclass(frozen=True)
class _Limits:
    v_max: float = param(1.5, "speed limit", unit="m/s", lo=0.0, hi=3.0)
    names: tuple[str, ...] = param(default_factory=tuple, help="who")
    plain: int = 3


def test_declared_fields_carry_their_spec() -> None:
    assert list(specs(_Limits)) == ["v_max", "names"]
    assert spec_of(fields(_Limits)[2]) is None
    assert _Limits().v_max == 1.5 and _Limits().names == ()


def test_range_check_names_the_key_and_unit() -> None:
    s = specs(_Limits)["v_max"]
    s.check("nav.v_max", 3.0)
    with pytest.raises(ValueError, match=r"^nav.v_max = 3.5 is outside \[0, 3\] m/s$"):
        s.check("nav.v_max", 3.5)
    s.check("nav.v_max", "not a number")  # types are the reader's job, not the range's
