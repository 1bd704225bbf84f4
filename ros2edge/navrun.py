"""``nav run --robot ros2``: the navigation stack against a ROS 2 robot over DDS, in wall-clock time.

The backend :data:`BACKEND` is found by ``nav`` through its entry point (``ros2`` in the group
``trailer_twin.robots``, pyproject.toml, :mod:`nav.robots`); the run itself is
:func:`ros2edge.wallclock.run_ros2`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from nav.robots import RobotBackend, RobotInputError
from ros2edge.ros2_io import Ros2Config
from ros2edge.wallclock import run_ros2
from ros2wire.dds import DdsError, domain_id
from twin.scenario import Scenario


def check(args: Any) -> None:
    """A bad ``ROS_DOMAIN_ID`` or ``--lost-after`` is bad input: one line, before the model loads."""
    try:
        domain_id()
    except DdsError as exc:
        raise RobotInputError(str(exc)) from None
    lost = args.lost_after
    if lost is not None and not (math.isfinite(lost) and 0.05 <= lost <= 60.0):
        raise RobotInputError(f"--lost-after: must be in 0.05..60 s, got {lost:g}")


def run(sc: Scenario, out: Path, model: Path, args: Any) -> dict[str, Any]:
    """One run against the robot on the DDS domain; DDS refused or misconfigured: RobotInputError."""
    ros2_config = Ros2Config(lost_s=args.lost_after) if args.lost_after is not None else None
    try:
        return run_ros2(
            sc,
            out,
            model_dir=model,
            residual=args.residual == "on",
            rerun=args.rerun,
            progress=not args.quiet,
            ros2_config=ros2_config,
        )
    except DdsError as exc:  # ROS_DOMAIN_ID, DDS refused
        raise RobotInputError(str(exc).splitlines()[0]) from None


BACKEND = RobotBackend(name="ros2", check=check, run=run)
