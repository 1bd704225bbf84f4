"""Command lines generated from options dataclasses: a command's flags are the fields of one record.

A command declares its options once, as a frozen dataclass whose fields carry their meaning
(:func:`option`, a :func:`ttutil.fields.param` with the command-line extras), and gets an argparse
parser from it (:func:`add_options`) and a typed record back from the parsed command line
(:func:`options_from`). Library functions take that record, never an ``argparse.Namespace``::

    @dataclass(frozen=True)
    class TrainOptions:
        data: str = option(help="schema-v1 HDF5 dataset")            # no default: required
        epochs: int | None = option(None, "max epochs")
        loss: Literal["rolling", "single"] = option("rolling", "the training loss")
        quiet: bool = option(False, "no progress bars")              # bool: a --flag

    p = add_options(argparse.ArgumentParser(prog="train"), TrainOptions)
    opts = options_from(TrainOptions, p.parse_args(argv))

Field ``name_x`` is the flag ``--name-x`` (or a positional argument with ``positional=True``);
the type comes from the annotation (``int``, ``float``, ``str``, ``Path``, ``X | None``, a
``Literal`` gives the choices, ``bool`` a store-true flag), the help text from the spec. Plain
argparse underneath, so ``--help`` (``ttutil.helpfmt``), one-line errors and start-up time stay
those of the hand-written parsers: the module imports nothing but the standard library.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

from ttutil.fields import Spec, spec_of

__all__ = ["Cli", "add_options", "option", "options_from"]

T = TypeVar("T")


@dataclass(frozen=True)
class Cli:
    """How a field appears on the command line, beside its :class:`ttutil.fields.Spec`."""

    positional: bool = False
    metavar: str | None = None
    parse: Callable[[str], Any] | None = None  # argparse's type=: text -> value (ArgumentTypeError on bad text)
    choices: tuple[Any, ...] | None = None  # when the annotation is not a Literal
    flag: str | None = None  # the flag's name when it is not --field-name


def option(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    positional: bool = False,
    metavar: str | None = None,
    parse: Callable[[str], Any] | None = None,
    choices: tuple[Any, ...] | None = None,
    flag: str | None = None,
) -> Any:
    """A dataclass field for an options record: its spec (help, unit, range) and its :class:`Cli`.
    No ``default``: a required option (or a positional argument)."""
    meta = {"spec": Spec(help, unit, lo, hi), "cli": Cli(positional, metavar, parse, choices, flag)}
    return dataclasses.field(default=default, metadata=meta)


def _cli_of(f: dataclasses.Field) -> Cli:
    cli = f.metadata.get("cli")
    return cli if isinstance(cli, Cli) else Cli()


def _unwrap_optional(tp: Any) -> Any:
    """``X | None`` -> ``X``; anything else as it is."""
    args = get_args(tp)
    if args and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return tp


def flag_name(f: dataclasses.Field) -> str:
    """The option string of a field: ``--name-x`` for ``name_x`` (or its :class:`Cli` ``flag``)."""
    cli = _cli_of(f)
    return cli.flag or "--" + f.name.replace("_", "-")


def add_options(parser: argparse.ArgumentParser, cls: type) -> argparse.ArgumentParser:
    """Add one argument per field of the options dataclass ``cls`` to ``parser``; returns it."""
    # the names an options record's annotations use, also where its module is not importable by
    # name (a command run with runpy, whose __main__ is not the module the class was made in)
    hints = typing.get_type_hints(cls, localns={"Literal": Literal, "Path": Path, "Any": Any})
    for f in dataclasses.fields(cls):
        spec, cli = spec_of(f) or Spec(""), _cli_of(f)
        tp = _unwrap_optional(hints[f.name])
        text = spec.help
        if spec.unit and spec.unit not in text:
            text += f" [{spec.unit}]"
        kw: dict[str, Any] = {"help": text or None}
        if tp is bool and not cli.positional:
            kw["action"] = "store_true"
        else:
            if get_origin(tp) is Literal:
                kw["choices"] = get_args(tp)
            elif cli.choices is not None:
                kw["choices"] = cli.choices
            if cli.parse is not None:
                kw["type"] = cli.parse
            elif tp in (int, float, Path):
                kw["type"] = tp
            if cli.metavar is not None:
                kw["metavar"] = cli.metavar
        required = f.default is dataclasses.MISSING
        if cli.positional:
            if not required:
                kw.update(nargs="?", default=f.default)
            parser.add_argument(f.name, **kw)
            continue
        if required:
            kw["required"] = True
        else:
            kw["default"] = f.default
        parser.add_argument(flag_name(f), dest=f.name, **kw)
    return parser


def options_from(cls: type[T], ns: argparse.Namespace, parser: argparse.ArgumentParser | None = None) -> T:
    """The options record of a parsed command line; a number outside its field's range is
    ``parser.error`` (one line naming the flag), or ``ValueError`` without a parser."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]  # an options dataclass
        value = getattr(ns, f.name)
        spec = spec_of(f)
        if spec is not None and value is not None:
            try:
                spec.check(flag_name(f) if not _cli_of(f).positional else f.name, value)
            except ValueError as exc:
                if parser is None:
                    raise
                parser.error(str(exc))
        values[f.name] = value
    return cls(**values)
