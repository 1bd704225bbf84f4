"""Messages that cross the I/O layer between the navigation stack and a robot (twin or real).

These types are robot-agnostic: the twin adapter converts the twin's observations into them, a
ROS 2 backend would convert topics into them, and the recorders write exactly these to MCAP.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Scan:
    """One 2D LiDAR sweep in the LiDAR frame (sensor_msgs/LaserScan semantics).

    Time convention: ``t_s`` and ``lidar_pose`` are the **end of the sweep**, the last beam's capture
    time (the twin's stamp). Beam ``i`` of ``n`` was captured at ``t_s - (n - 1 - i) * time_increment_s``
    (LaserScan's ``time_increment``, the time between two beams); 0 = every beam at ``t_s``, no
    deskew. ROS drivers mostly stamp the *first* beam; the ROS 2 adapter (``ros2edge.ros2_io``)
    moves such a stamp to the end. ``scan_time_s`` is LaserScan's ``scan_time``, the time between
    two scans (0 = unknown); nothing in the stack needs it yet."""

    t_s: float
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges: np.ndarray  # (n,) REP 117: +inf no return, -inf closer than range_min, NaN no information
    lidar_pose: tuple[float, float, float]  # (x, y, yaw) of the LiDAR in the map frame at t_s
    time_increment_s: float = 0.0  # between two beams (s); the sweep lasts (n - 1) of them
    scan_time_s: float = 0.0  # between two scans (s)


@dataclass(frozen=True)
class Observation:
    """What the robot reports each control tick."""

    t_s: float
    state: np.ndarray  # (5,) measured [x_f, y_f, psi, zeta, omega_zeta] (pose from SLAM, trailer from hitch IMU)
    input_meas: np.ndarray  # (2,) measured [v, delta]
    hitch_angle_rad: float  # measured theta
    imu_yaw_rad: float  # hitch IMU trailer yaw
    imu_yaw_rate_rad_s: float  # hitch IMU trailer yaw rate
    scan: Scan | None = None


class RobotLost(RuntimeError):
    """A live robot stopped answering (no pose within the adapter's bound); the run ends with
    ``failure_reason`` "robot_lost" (a subclass names its own, :class:`nav.io.validate.InputFault`)."""

    failure_reason: str = "robot_lost"


@dataclass(frozen=True)
class Command:
    """Ackermann command, held until the next one (ackermann_msgs/AckermannDriveStamped)."""

    t_s: float
    v_m_s: float
    delta_rad: float


@dataclass(frozen=True)
class PlanInfo:
    """What the planner decided this tick, for recordings and viewers (never fed back to a robot)."""

    t_s: float
    obstacles: np.ndarray  # (M, 3) [x, y, r] circles used in this solve
    ref_path: np.ndarray  # (K, 2) or (K, 3) reference path (rear axle)
    horizon: np.ndarray  # (N+1, 5) predicted states
    omega_pred: np.ndarray  # (N,) predicted trailer yaw rate
    s_e: float
    sigma_w: float
    solve_ms: float
    status: str = "ok"
    extra: dict = field(default_factory=dict)


class RobotIO(Protocol):
    """The only way nav reaches a robot. A twin, a log replay or a ROS 2 node implements it."""

    def reset(self) -> Observation: ...

    def observe(self) -> Observation: ...

    def send(self, cmd: Command) -> Observation:
        """Apply cmd for one control period and return the observation at its end."""
        ...

    def now_s(self) -> float: ...

    def close(self) -> None: ...


class Recorder(Protocol):
    """Hook for run recorders (MCAP, Rerun): every message that crosses the I/O layer goes here.

    ``close()`` finishes the recording (a file is renamed into place). A recorder that writes files
    should also have ``abort()`` (optional, not in the protocol): called instead of ``close()`` when
    the run was interrupted or crashed, it removes the unfinished file (docs/reliability.md)."""

    def observation(self, obs: Observation) -> None: ...

    def command(self, cmd: Command) -> None: ...

    def plan(self, info: PlanInfo) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class GroundTruth:
    """Judge-only truth from a simulator (never fed to perception, planner or MPC).

    A real robot has no such thing; adapters that cannot provide it return None from
    ``ground_truth()``.
    """

    t_s: float
    state_true: np.ndarray  # (5,) true [x_f, y_f, psi, zeta, omega_zeta]
    collision: bool  # vehicle or trailer touches an obstacle
    jackknife: bool  # vehicle touches the trailer or the hitch sits at its mechanical limit
    min_clearance_m: float  # vehicle/trailer to the nearest obstacle, true geometry
    contacts: tuple[str, ...] = ()
    # (D, 3) [x, y, r] true positions of the moving obstacles at t_s (recordings draw them as ground
    # truth beside the perceived circles; the static ones are in the run info's "scene")
    moving_obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    stall: bool = False  # the twin's health report: drive wheels turning, body not moving (twin.health)
