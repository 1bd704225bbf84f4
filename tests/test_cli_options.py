"""ttutil.cli: command lines generated from options dataclasses."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest

from ttutil.cli import add_options, option, options_from
from ttutil.helpfmt import DefaultsHelpFormatter, undocumented_defaults


@dataclass(frozen=True)
class _Opts:
    src: str = option(help="input", positional=True)
    out: str = option(help="output")
    n_steps: int = option(10, "steps", lo=1)
    gain: float | None = option(None, "gain", unit="m/s")
    mode: Literal["a", "b"] = option("a", "mode")
    folder: Path | None = option(None, "a folder")
    quiet: bool = option(False, "say nothing")


class _Raising(argparse.ArgumentParser):
    def error(self, message: str):  # type: ignore[override]
        raise ValueError(message)


def _parser() -> argparse.ArgumentParser:
    return add_options(_Raising(prog="x", formatter_class=DefaultsHelpFormatter), _Opts)


def test_fields_become_flags_and_a_typed_record():
    p = _parser()
    o = options_from(_Opts, p.parse_args(["in", "--out", "o", "--n-steps", "3", "--gain", "0.5", "--quiet"]), p)
    assert o == _Opts(src="in", out="o", n_steps=3, gain=0.5, mode="a", folder=None, quiet=True)
    o = options_from(_Opts, p.parse_args(["in", "--out", "o", "--mode", "b", "--folder", "d"]), p)
    assert o.mode == "b" and o.folder == Path("d") and o.n_steps == 10 and not o.quiet


def test_required_choices_and_range_are_one_line_errors():
    p = _parser()
    with pytest.raises(ValueError, match="--out"):
        p.parse_args(["in"])
    with pytest.raises(ValueError, match="invalid choice"):
        p.parse_args(["in", "--out", "o", "--mode", "c"])
    with pytest.raises(ValueError, match=r"--n-steps = 0 is outside \[1, inf\]"):
        options_from(_Opts, p.parse_args(["in", "--out", "o", "--n-steps", "0"]), p)


def test_help_shows_defaults_units_and_choices():
    p = _parser()
    assert undocumented_defaults(p) == []
    text = p.format_help()
    assert "gain [m/s]" in text and "{a,b}" in text and "(default: 10)" in text
