"""Type- and range-checked overrides of a frozen config dataclass (a scenario's ``[nav.loop]``,
``[nav.mpc]``, ... tables), so a bad value is refused at load time with one line instead of
failing ticks later (``stall_s = "long"`` used to load, then end the run in a TypeError).

Rules, from the field's annotation and its default:

- the value must have the field's type: ``bool`` for a bool, an integer for an ``int`` (not a bool,
  not 2.5), a number for a ``float`` (ints accepted, converted), a string for ``str`` (one of the
  choices for a ``Literal``), a list/tuple of the element type for ``tuple[...]`` (of the right
  length for a fixed-size tuple), ``None`` only where the annotation allows it;
- numbers must be finite and must keep the default's sign: a field whose default is >= 0 (a time,
  a distance, a weight, a count) does not take a negative value; one whose default is > 0 does not
  take 0 either when its name says it is a period, step, resolution or size;
- then the dataclass's own ``__post_init__`` validation runs on the result.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, Union

_POSITIVE_HINTS = ("dt_s", "period", "resolution", "step_m", "spacing", "size", "interval", "_hz")


class OverrideError(ValueError):
    """One line: ``where: section.field: what is wrong``."""


def _type_ok(value: Any, hint: Any) -> tuple[bool, Any, str]:
    """(ok, converted value, expected-type text)."""
    origin = typing.get_origin(hint)
    if hint is Any or hint is object:
        return True, value, "any"
    if origin in (Union, types.UnionType):
        args = typing.get_args(hint)
        texts = []
        for a in args:
            if a is type(None):
                if value is None:
                    return True, None, "none"
                texts.append("none")
                continue
            ok, conv, text = _type_ok(value, a)
            if ok:
                return True, conv, text
            texts.append(text)
        return False, value, " or ".join(texts)
    if origin is Literal:
        choices = typing.get_args(hint)
        return value in choices, value, "one of " + ", ".join(repr(c) for c in choices)
    if hint is bool:
        return isinstance(value, bool), value, "true or false"
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool), value, "an integer"
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, value, "a number"
        return True, float(value), "a number"
    if hint is str:
        return isinstance(value, str), value, "a string"
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            return False, value, "an array"
        if len(args) == 2 and args[1] is Ellipsis:
            elem = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                return False, value, f"an array of {len(args)}"
            elem = list(args)
        out = []
        for v, h in zip(value, elem, strict=False):
            ok, conv, text = _type_ok(v, h)
            if not ok:
                return False, value, f"an array of {text}"
            out.append(conv)
        return True, tuple(out), "an array"
    if isinstance(hint, type) and issubclass(hint, enum.Enum):  # a config file names a member by its value
        values = [m.value for m in hint]
        ok = isinstance(value, hint) or (isinstance(value, str) and value in values)
        return ok, hint(value) if ok else value, "one of " + ", ".join(repr(v) for v in values)
    if isinstance(hint, type):
        return isinstance(value, hint), value, hint.__name__
    return True, value, str(hint)  # an annotation this checker does not know: the dataclass decides


def _numbers(value: Any) -> list[float]:
    if isinstance(value, bool):
        return []
    if isinstance(value, (int, float)):
        return [float(value)]
    if isinstance(value, tuple):
        return [x for v in value for x in _numbers(v)]
    return []


def check_override(default: Any, name: str, value: Any, hint: Any, label: str) -> Any:
    """The checked (converted) value of one override; raises :class:`OverrideError`."""
    ok, conv, text = _type_ok(value, hint)
    if not ok:
        raise OverrideError(f"{label}: must be {text}, got {value!r}")
    nums, dnums = _numbers(conv), _numbers(default)
    for x in nums:
        if not math.isfinite(x):
            raise OverrideError(f"{label}: must be finite, got {value!r}")
    if nums and dnums and len(nums) == len(dnums):
        for x, d in zip(nums, dnums, strict=False):
            if d >= 0.0 and x < 0.0:
                raise OverrideError(f"{label}: must be >= 0, got {value!r}")
            if d > 0.0 and x == 0.0 and any(h in name for h in _POSITIVE_HINTS):
                raise OverrideError(f"{label}: must be > 0, got {value!r}")
    elif nums and dnums and all(d >= 0.0 for d in dnums) and any(x < 0.0 for x in nums):
        raise OverrideError(f"{label}: must be >= 0, got {value!r}")
    return conv


def apply_overrides(default: Any, overrides: Mapping[str, Any], section: str, where: str) -> Any:
    """``dataclasses.replace(default, **overrides)`` with every value checked first (one line)."""
    if not overrides:
        return default
    cls = type(default)
    fields = {f.name: f for f in dataclasses.fields(default)}
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # noqa: BLE001 - an unresolvable annotation: fall back to the default's type
        hints = {}
    checked: dict[str, Any] = {}
    for k, v in overrides.items():
        label = f"{where}: {section}.{k}"
        if k not in fields:
            raise OverrideError(f"{label}: unknown field (allowed: {', '.join(sorted(fields))})")
        cur = getattr(default, k)
        hint = hints.get(k, type(cur) if cur is not None else Any)
        checked[k] = check_override(cur, k, v, hint, label)
    try:
        return dataclasses.replace(default, **checked)
    except (TypeError, ValueError) as exc:
        text = str(exc).strip().splitlines()
        raise OverrideError(f"{where}: {section}: {text[0] if text else type(exc).__name__}") from None


__all__ = ["OverrideError", "apply_overrides", "check_override"]
