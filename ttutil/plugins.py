"""Plugins by entry point: how a lower package reaches code that sits above it without importing it.

``twin serve`` (the DDS server) and ``nav run --robot ros2`` (the ROS 2 backend) live in
``ros2edge``, a package above ``twin`` and ``nav``; the simulator and the stack find them through
entry points (``pyproject.toml``, ``[project.entry-points."GROUP"]``), read with
:func:`importlib.metadata.entry_points`. In a source checkout (``PYTHONPATH``, or an editable
install made before an entry point was added) the installed metadata may be stale, so the
checkout's own ``pyproject.toml`` is read as well and wins on a name both declare.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from importlib.metadata import EntryPoint

PROJECT = "trailer-twin"
COMMANDS = "trailer_twin.commands"  # a package's extra subcommands, named "PACKAGE.COMMAND" (twin.serve)
ROBOTS = "trailer_twin.robots"  # nav run --robot NAME backends


class PluginUnavailable(LookupError):
    """An entry point that is not declared, or whose module does not import (one line)."""


def _checkout_pyproject() -> Path | None:
    """The ``pyproject.toml`` of the checkout this package is imported from, if it is one."""
    path = Path(__file__).resolve().parent.parent / "pyproject.toml"
    return path if path.is_file() else None


def _declared_in_checkout(group: str) -> dict[str, str]:
    path = _checkout_pyproject()
    if path is None:
        return {}
    try:
        project = tomllib.loads(path.read_text()).get("project", {})
    except (OSError, tomllib.TOMLDecodeError):
        return {}
    if project.get("name") != PROJECT:  # some other project's pyproject beside an installed package
        return {}
    table = project.get("entry-points", {}).get(group, {})
    return {str(k): str(v) for k, v in table.items()} if isinstance(table, dict) else {}


def entry_points(group: str) -> dict[str, EntryPoint]:
    """Every entry point of ``group``: the installed distributions', then the checkout's over them."""
    import importlib.metadata  # lazy: about 0.1 s to import, paid only when a plugin is looked up

    found = {ep.name: ep for ep in importlib.metadata.entry_points(group=group)}
    for name, value in _declared_in_checkout(group).items():
        found[name] = importlib.metadata.EntryPoint(name=name, value=value, group=group)
    return found


def load(group: str, name: str, what: str) -> Any:
    """The object entry point ``name`` of ``group`` names; :class:`PluginUnavailable` with one line
    (``what`` says what it is for) when none is declared or its module does not import."""
    ep = entry_points(group).get(name)
    if ep is None:
        raise PluginUnavailable(f"{what} is not installed (no entry point {name!r} in {group})")
    try:
        return ep.load()
    except ImportError as exc:  # declared, but its package (or a dependency of it) is missing
        raise PluginUnavailable(f"{what} is not installed ({ep.value}: {exc})") from None
