"""The I/O layer: the only way the navigation stack reaches a robot (twin, log replay; ROS 2 through
the ROS 2 edge's ``ros2edge.ros2_io.Ros2IO``, a :class:`RobotIO` that nav does not import, see
:mod:`nav.robots`)."""

from nav.io.clock import Clock, SimClock, WallClock
from nav.io.recorders import FanoutRecorder, NullRecorder, RecordingIO
from nav.io.types import Command, GroundTruth, Observation, PlanInfo, Recorder, RobotIO, RobotLost, Scan

# name -> the module that defines it, imported when the name is first asked for
_LAZY = {"TwinIO": "nav.io.twin_io", "ReplayIO": "nav.io.replay", "ReplayFinished": "nav.io.replay"}


def __getattr__(name: str) -> type:
    # Lazy: importing nav.io must not import the simulator (twin.sim, for TwinIO) nor the dataset
    # reader (h5py, for ReplayIO); each backend is loaded when it is first asked for.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'nav.io' has no attribute {name!r}")


__all__ = [
    "Clock",
    "Command",
    "FanoutRecorder",
    "GroundTruth",
    "NullRecorder",
    "Observation",
    "PlanInfo",
    "Recorder",
    "RecordingIO",
    "ReplayFinished",
    "ReplayIO",
    "RobotIO",
    "RobotLost",
    "Scan",
    "SimClock",
    "TwinIO",
    "WallClock",
]
