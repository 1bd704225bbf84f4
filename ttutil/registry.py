"""Name -> default-config registries: ``load(name, **overrides)`` (as mujoco_playground's environments)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

C = TypeVar("C")


def load_config(registry: Mapping[Any, Callable[[], C]], name: Any, what: str, **overrides: Any) -> C:
    """The default config registered under ``name`` (a string enum member or its value) with
    ``overrides`` replaced; an unknown name is a ``ValueError`` naming ``what`` and the known ones."""
    if name not in registry:
        raise ValueError(f"unknown {what} {name!r} (one of {', '.join(str(k) for k in registry)})")
    return dataclasses.replace(registry[name](), **overrides)  # type: ignore[type-var]
