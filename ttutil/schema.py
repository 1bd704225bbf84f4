"""One reader from a decoded TOML document (``tomllib``) to a tree of frozen dataclasses.

The dataclass is the schema: its annotations give the types, :func:`ttutil.fields.param` gives
each field's meaning, unit and range, a default makes a key optional, and a key no field names is
refused (a typo such as ``tolerence_m`` must not silently fall back to a default). Every error is
one :class:`SchemaError` line naming the source and the full key::

    scenario.toml: payload_kg = -3.0 is outside [0, 300] kg
    scenario.toml: goal.tolerence_m: unknown field (allowed: tolerance_m, x, y, yaw)
    scenario.toml: obstacles[2].type: must be one of 'circle', 'box', got 'cone'

Types understood: ``bool``, ``int``, ``float`` (finite; an integer is converted), ``str``,
``Literal[...]``, :class:`enum.Enum` (by value), ``X | None``, ``tuple[X, ...]`` and fixed
``tuple[X, Y]``, ``dict[str, X]``, ``Any`` (taken as it is), nested dataclasses, and unions of
dataclasses told apart by a ``Literal`` field (the tag, e.g. ``type = "box"``; a tag with a default
may be left out). A field whose metadata has ``toml=False`` is not read from the file; one with
``file_default`` may be left out of the file although code must pass it (a positional field).

Checks beyond one field's range (``x_max > x_min``, an open bound ``r > 0``) live in the
dataclass's ``__post_init__``: a ``ValueError`` it raises is reported as one line with the table's
key in front of its message, so a message ``"r: must be > 0 m, got -0.4"`` from ``obstacles[0]``
reads ``obstacles[0].r: must be > 0 m, got -0.4``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
import tomllib
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar, Union

from ttutil.fields import Spec, spec_of

__all__ = ["SchemaError", "from_file", "load_toml", "read", "table_keys"]

T = TypeVar("T")


class SchemaError(ValueError):
    """A document does not fit its schema. The message is one line: ``where: key: what``."""


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _join(key: str, sub: str) -> str:
    return f"{key}.{sub}" if key else sub


def _describe(hint: Any) -> str:
    if hint is bool:
        return "true or false"
    if hint is int:
        return "an integer"
    if hint is float:
        return "a number"
    if hint is str:
        return "a string"
    return getattr(hint, "__name__", str(hint))


def table_keys(cls: type) -> list[str]:
    """The keys a table read into ``cls`` may hold, sorted."""
    return sorted(f.name for f in dataclasses.fields(cls) if f.metadata.get("toml", True))


class _Reader:
    def __init__(self, where: str, error: type[ValueError]) -> None:
        self.where = where
        self.error = error

    def fail(self, key: str, what: str) -> ValueError:
        return self.error(f"{self.where}: {key}: {what}" if key else f"{self.where}: {what}")

    def value(self, hint: Any, v: Any, key: str, spec: Spec | None) -> Any:
        origin = typing.get_origin(hint)
        if hint is Any or hint is object:
            return v
        if origin in (Union, types.UnionType):
            return self.union(typing.get_args(hint), v, key, spec)
        if origin is Literal:
            choices = typing.get_args(hint)
            if not any(type(v) is type(c) and v == c for c in choices):
                raise self.fail(key, f"must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
            return v
        if isinstance(hint, type) and issubclass(hint, enum.Enum):
            try:
                return hint(v)
            except (TypeError, ValueError):
                names = ", ".join(repr(m.value) for m in hint)
                raise self.fail(key, f"must be one of {names}, got {v!r}") from None
        if origin is tuple:
            return self.array(typing.get_args(hint), v, key, spec)
        if origin in (dict, Mapping):
            return self.mapping(typing.get_args(hint), v, key, spec)
        if dataclasses.is_dataclass(hint) and isinstance(hint, type):
            return self.dataclass(hint, v, key)
        return self.scalar(hint, v, key, spec)

    def scalar(self, hint: Any, v: Any, key: str, spec: Spec | None) -> Any:
        if hint is bool:
            if not isinstance(v, bool):
                raise self.fail(key, f"must be true or false, got {v!r}")
            return v
        if hint is str:
            if not isinstance(v, str):
                raise self.fail(key, f"must be a string, got {v!r}")
            return v
        if hint is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.fail(key, f"must be an integer, got {v!r}")
        elif hint is float:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.fail(key, f"must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise self.fail(key, f"must be finite, got {v}")
        else:
            raise TypeError(f"ttutil.schema cannot read {hint!r} ({key})")
        if spec is not None:
            try:
                spec.check(key, v)
            except ValueError as exc:
                raise self.error(f"{self.where}: {exc}") from None
        return v

    def union(self, args: tuple, v: Any, key: str, spec: Spec | None) -> Any:
        alts = [a for a in args if a is not type(None)]
        if v is None and len(alts) < len(args):
            return None
        if len(alts) == 1:
            return self.value(alts[0], v, key, spec)
        if all(dataclasses.is_dataclass(a) for a in alts):
            return self.tagged(alts, v, key)
        for a in alts:  # plain scalars: the first alternative that takes the value
            try:
                return self.value(a, v, key, spec)
            except self.error:
                continue
        raise self.fail(key, f"must be {' or '.join(_describe(a) for a in alts)}, got {v!r}")

    def tagged(self, alts: list, v: Any, key: str) -> Any:
        if not isinstance(v, dict):
            raise self.fail(key, f"must be a table, got {type(v).__name__}")
        by_tag: dict[Any, type] = {}
        tag_name = ""
        default_tag: Any = None
        for a in alts:
            hints = typing.get_type_hints(a)
            for f in dataclasses.fields(a):
                if typing.get_origin(hints[f.name]) is Literal:
                    tag_name = f.name
                    for c in typing.get_args(hints[f.name]):
                        by_tag[c] = a
                    if f.default is not dataclasses.MISSING and default_tag is None:
                        default_tag = f.default
                    break
            else:
                raise TypeError(f"ttutil.schema: {a.__name__} has no Literal tag field ({key})")
        tag = v.get(tag_name, default_tag)
        if not isinstance(tag, str | int) or tag not in by_tag:
            choices = ", ".join(repr(c) for c in by_tag)
            raise self.fail(_join(key, tag_name), f"must be one of {choices}, got {tag!r}")
        return self.dataclass(by_tag[tag], v, key)

    def array(self, args: tuple, v: Any, key: str, spec: Spec | None) -> tuple:
        if not isinstance(v, list | tuple):
            raise self.fail(key, f"must be an array, got {v!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            elems = [args[0]] * len(v)
        else:
            if len(v) != len(args):
                raise self.fail(key, f"must be an array of {len(args)}, got {v!r}")
            elems = list(args)
        return tuple(self.value(h, x, f"{key}[{i}]", spec) for i, (h, x) in enumerate(zip(elems, v, strict=True)))

    def mapping(self, args: tuple, v: Any, key: str, spec: Spec | None) -> dict:
        if not isinstance(v, dict):
            raise self.fail(key, f"must be a table, got {type(v).__name__}")
        vh = args[1] if len(args) == 2 else Any
        return {str(k): self.value(vh, x, _join(key, str(k)), spec) for k, x in v.items()}

    def dataclass(self, cls: type, v: Any, key: str) -> Any:
        if not isinstance(v, dict):
            raise self.fail(key, f"must be a table, got {type(v).__name__}")
        fields = [f for f in dataclasses.fields(cls) if f.metadata.get("toml", True)]
        allowed = {f.name for f in fields}
        extra = sorted(set(v) - allowed)
        if extra:
            raise self.fail(_join(key, str(extra[0])), f"unknown field (allowed: {', '.join(sorted(allowed))})")
        hints = typing.get_type_hints(cls)
        kw: dict[str, Any] = {}
        for f in fields:
            sub = _join(key, f.name)
            if f.name not in v:
                if "file_default" in f.metadata:  # optional in the file, positional in code
                    kw[f.name] = f.metadata["file_default"]
                    continue
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    spec = spec_of(f)
                    hint = f" ({spec.help})" if spec is not None and spec.help else ""
                    raise self.fail(sub, f"missing{hint}")
                continue
            kw[f.name] = self.value(hints[f.name], v[f.name], sub, spec_of(f))
        try:
            return cls(**kw)
        except self.error:
            raise
        except (ValueError, TypeError) as exc:
            msg = _one_line(exc)
            raise self.error(f"{self.where}: {key}.{msg}" if key else f"{self.where}: {msg}") from None


def read(cls: type[T], data: Any, where: str = "<input>", *, key: str = "", error: type[ValueError] = SchemaError) -> T:
    """``data`` (a decoded TOML table) read into the dataclass ``cls``; ``error`` (a ``ValueError``
    subclass, one line ``where: key: what``) on the first key that does not fit."""
    return _Reader(where, error).dataclass(cls, data, key)


def load_toml(path: str | os.PathLike, *, error: type[ValueError] = SchemaError) -> dict[str, Any]:
    """The decoded TOML file at ``path``; one-line ``error`` when it is missing, unreadable or not TOML."""
    where = str(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{where}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: not valid TOML ({_one_line(exc)})") from None
    except UnicodeDecodeError as exc:  # a binary file, or text in another encoding
        raise error(f"{where}: not UTF-8 text (byte {exc.start}: {exc.reason}); expected a TOML file") from None
    except RecursionError:
        raise error(f"{where}: not valid TOML (nested too deeply)") from None
    except OSError as exc:
        raise error(f"{where}: unreadable ({exc.strerror})") from None


def from_file(cls: type[T], path: str | os.PathLike, *, error: type[ValueError] = SchemaError) -> T:
    """The TOML file at ``path`` read into ``cls`` (:func:`load_toml`, then :func:`read`)."""
    return read(cls, load_toml(path, error=error), str(path), error=error)
