"""``--help`` that shows every option's default: the help formatter of the project's command lines.

argparse's own :class:`argparse.ArgumentDefaultsHelpFormatter` also prints ``(default: None)`` and
``(default: False)`` (a flag that is off, an option that is unset) and repeats a default the help
text already states; this one appends ``(default: X)`` only where there is a value to show and the
text does not already say ``default``. :func:`undocumented_defaults` is the check the tests use.
"""

from __future__ import annotations

import argparse

__all__ = ["DefaultsHelpFormatter", "shows_default", "undocumented_defaults"]


def shows_default(action: argparse.Action) -> bool:
    """True when ``action`` has a default worth printing (not None, False, a flag's off, or SUPPRESS)."""
    d = action.default
    if d is None or d is False or d is argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
        return False
    return not (isinstance(action, argparse._StoreConstAction) and d in (False, None))


class DefaultsHelpFormatter(argparse.HelpFormatter):
    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if shows_default(action) and "default" not in text.lower() and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


def undocumented_defaults(parser: argparse.ArgumentParser) -> list[str]:
    """The options of ``parser`` (and of its subcommands) whose ``--help`` hides a default or its choices."""
    bad = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                bad += undocumented_defaults(sub)
            continue
        name = "/".join(action.option_strings) or action.dest
        if action.help is argparse.SUPPRESS:
            continue
        text = parser._get_formatter()._get_help_string(action) or ""
        if shows_default(action) and "default" not in text.lower():
            bad.append(f"{parser.prog} {name}: default not shown")
        if action.choices and action.metavar is not None and not all(str(c) in text for c in action.choices):
            bad.append(f"{parser.prog} {name}: choices hidden by metavar {action.metavar!r}")
    return bad
