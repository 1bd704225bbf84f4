"""Declared parameters: one place states a config field's meaning, unit and valid range.

A config dataclass declares each field with :func:`param`; the TOML reader checks the range and
names the key on a bad value, the command-line generator turns the meaning into ``--help`` text,
and the parameter tables in ``docs/`` are rendered from the same record::

    @dataclass(frozen=True)
    class Limits:
        v_max: float = param(1.5, "speed limit", unit="m/s", lo=0.0, hi=3.0)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["Spec", "param", "spec_of", "specs"]


@dataclass(frozen=True)
class Spec:
    """What a field means, its unit and its closed range (``None``: unbounded on that side)."""

    help: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None

    def check(self, name: str, value: Any) -> None:
        """Raise ``ValueError`` with one line naming ``name`` when a number lies outside the range."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            unit = f" {self.unit}" if self.unit else ""
            lo = "-inf" if self.lo is None else f"{self.lo:g}"
            hi = "inf" if self.hi is None else f"{self.hi:g}"
            raise ValueError(f"{name} = {value!r} is outside [{lo}, {hi}]{unit}")


def param(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field carrying its :class:`Spec` in ``metadata["spec"]``."""
    meta = {"spec": Spec(help, unit, lo, hi)}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def spec_of(f: dataclasses.Field) -> Spec | None:
    """The :class:`Spec` a field was declared with, or ``None`` for a plain field."""
    spec = f.metadata.get("spec")
    return spec if isinstance(spec, Spec) else None


def specs(cls: type) -> dict[str, Spec]:
    """Every declared field of a dataclass type, by name, in declaration order."""
    return {f.name: s for f in dataclasses.fields(cls) if (s := spec_of(f)) is not None}
