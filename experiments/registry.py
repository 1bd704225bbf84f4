"""Registries of the evaluation: name -> entry, with ``load(name, **overrides)``.

:data:`CONDITIONS` holds the generalization conditions (``experiments.config.CONDITIONS`` by name);
``CONDITIONS.load("trolley_light", payload_kg=20.0)`` is that condition with the overrides. The
experiment tasks register themselves in ``experiments.tasks.TASKS`` the same way. An unknown name
is a :class:`KeyError` whose message is one line naming the valid ones.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Iterator, Mapping
from typing import Any, Generic, TypeVar

from training.residual import Weighting

from .config import CONDITIONS as _CONDITIONS
from .config import Condition

T = TypeVar("T")


class ModelKind(enum.StrEnum):
    """The MPC's model in tracking (eq. 7d): the nominal f, eq. 8's weighted f + lambda_e e, or the
    adaptive per-step lambda_e(k) (training.residual "Adaptive weighting")."""

    NOMINAL = "nominal"
    WEIGHTED = "weighted"
    ADAPTIVE = "adaptive"

    @classmethod
    def parse(cls, text: str) -> ModelKind:
        try:
            return cls(text)
        except ValueError:
            raise ValueError(f"model_kind must be one of {tuple(k.value for k in cls)}, got {text!r}") from None

    @property
    def learns(self) -> bool:
        """Whether the online residual trains (nominal: e = 0, it only reports sigma_f)."""
        return self is not ModelKind.NOMINAL

    @property
    def weighting(self) -> Weighting:
        """training.residual.ResidualConfig.weighting of this kind."""
        return Weighting.ADAPTIVE if self is ModelKind.ADAPTIVE else Weighting.EQ8

    def s_e(self, res: Any) -> int:
        """The residual switch the MPC gets: eq. 8's s_e, the adaptive weights' activity, or 0."""
        if self is ModelKind.WEIGHTED:
            return int(res.s_e)
        if self is ModelKind.ADAPTIVE:
            return int(res.active)
        return 0

    def lambdas(self, res: Any, horizon_n: int) -> Any:
        """Per-step lambda_e(k) for the MPC (adaptive only; None: the MPC's own eq. 8)."""
        return res.lambdas(horizon_n) if self is ModelKind.ADAPTIVE else None


class Registry(Generic[T]):
    """Named entries; ``load(name, **overrides)`` returns the entry, with ``overrides`` applied
    through ``dataclasses.replace`` (entries are frozen dataclasses)."""

    def __init__(self, what: str, entries: Mapping[str, T] | None = None) -> None:
        self.what = what
        self._entries: dict[str, T] = dict(entries or {})

    def register(self, name: str, entry: T) -> T:
        if name in self._entries:
            raise ValueError(f"{self.what} {name!r} is registered twice")
        self._entries[name] = entry
        return entry

    def __getitem__(self, name: str) -> T:
        try:
            return self._entries[name]
        except KeyError:
            raise KeyError(f"unknown {self.what} {name!r} (valid: {', '.join(self._entries)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def load(self, name: str, /, **overrides: Any) -> T:
        entry = self[name]
        return dataclasses.replace(entry, **overrides) if overrides else entry  # type: ignore[type-var]


CONDITIONS: Registry[Condition] = Registry("condition", {c.name: c for c in _CONDITIONS})
