"""``nav run --robot NAME``: the robots the stack can drive.

``twin`` is built in (the lock-step twin in process, :func:`nav.loop.run_scenario`). Every other
robot is a plugin: an entry point in the group ``trailer_twin.robots`` (pyproject.toml) naming a
:class:`RobotBackend`; ``ros2`` (a ROS 2 robot over DDS in wall-clock time) is
``ros2edge.navrun:BACKEND``. ``nav`` never imports a backend's package (the ROS 2 edge sits above
it, docs/architecture.md); it finds it here, by name, with a one-line error when it is missing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ttutil.plugins import ROBOTS, PluginUnavailable, entry_points, load

if TYPE_CHECKING:  # twin.scenario imports MuJoCo (about 1 s): not at `nav run --help` time
    from twin.scenario import Scenario

TWIN = "twin"  # built in
PLUGINS = {"ros2": "a ROS 2 robot over DDS (the ROS 2 edge, package ros2edge)"}  # documented plugins


class RobotInputError(ValueError):
    """Bad input for a backend (a flag, the environment): one line, exit status 2."""


@dataclass(frozen=True)
class RobotBackend:
    """A robot ``nav run`` can drive besides the built-in twin."""

    name: str
    # the backend's own checks of the command line and environment, before the model loads;
    # raises RobotInputError
    check: Callable[[Any], None]
    # (scenario, out_dir, model_dir, args) -> the run's result dict (result.json); RobotInputError
    # for bad input found on the way (e.g. DDS refused), KeyboardInterrupt on a stop signal
    run: Callable[[Scenario, Path, Path, Any], dict[str, Any]]
    # leave the interpreter without its teardown once the run is on record (a live robot's run
    # ends promptly; torch alone takes seconds to tear down)
    fast_exit: bool = True


def robot_names() -> tuple[str, ...]:
    """The built-in twin, the documented plugins and any installed one (reads the entry points)."""
    return (TWIN, *sorted(set(PLUGINS) | set(entry_points(ROBOTS))))


def robot_backend(name: str) -> RobotBackend:
    """The backend of ``--robot name``; :class:`RobotInputError` (one line) when it is unknown or
    not installed."""
    if name not in PLUGINS and name not in entry_points(ROBOTS):
        raise RobotInputError(f"--robot {name}: unknown robot (one of: {', '.join(robot_names())})")
    what = f"--robot {name}: {PLUGINS.get(name, 'that robot backend')}"
    try:
        backend = load(ROBOTS, name, what)
    except PluginUnavailable as exc:
        raise RobotInputError(str(exc)) from None
    if not isinstance(backend, RobotBackend):
        raise RobotInputError(f"--robot {name}: entry point is not a nav.robots.RobotBackend ({backend!r})")
    return backend
