"""The robot's ROS 2 interface: topic names, message types, frames and joints in one record.

Both ends read it: ``python -m twin serve`` publishes and obeys these topics, ``nav run --robot
ros2`` (:class:`ros2edge.ros2_io.Ros2IO`) subscribes and commands. The defaults are docs/ros2.md's;
a scenario's ``[ros2]`` table overrides any field (e.g. a driver's ``/hunter/odom``), see
:func:`robot_topics`.

Command mapping. ``ackermann_msgs/AckermannDriveStamped`` on ``cmd_ackermann``: ``drive.speed``
= v (rear-axle speed, m/s), ``drive.steering_angle`` = delta (virtual central / bicycle steering
angle, rad). ``geometry_msgs/Twist`` on ``cmd_vel`` (``command = "twist"``, for drivers such as
AgileX's that take one): ``linear.x`` = v, and ``angular.z`` either the yaw rate
v tan(delta) / L (``twist_angular = "yaw_rate"``, the REP 103/119 meaning of a Twist, default)
or the steering angle delta itself (``twist_angular = "steering_angle"``, what some car-like
drivers read from angular.z: check your driver). From a yaw rate at standstill (|v| < 1 mm/s) the
steering angle cannot be recovered, so the receiver holds its previous one.
``geometry_msgs/TwistStamped`` on ``cmd_vel`` (``command = "twist_stamped"``, what Nav2 publishes
by default since Jazzy) carries the same Twist under a header.

Driver profiles (``profile`` in the ``[ros2]`` table) set the command fields a known driver needs:
``hunter_se`` is AgileX's ROS 2 driver of the HUNTER SE (``hunter_ros2``, ``hunter_base``): it
subscribes to ``geometry_msgs/Twist`` on ``/cmd_vel`` and reads ``angular.z`` as a yaw rate, turning
it into the inner front wheel's angle ``atan(L / (|v / angular.z| - W / 2))`` (the central angle
``atan(L angular.z / v)`` of the bicycle model here), full lock where the radius is below the
wheelbase; ``nav2`` is a ``TwistStamped`` yaw-rate driver. Fields set in the table win over the profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

TYPES: dict[str, str] = {  # field of RobotTopics -> ROS 2 message type
    "odom": "nav_msgs/msg/Odometry",
    "scan": "sensor_msgs/msg/LaserScan",
    "imu": "sensor_msgs/msg/Imu",
    "joint_states": "sensor_msgs/msg/JointState",
    "tf": "tf2_msgs/msg/TFMessage",
    "clock": "rosgraph_msgs/msg/Clock",
    "cmd_ackermann": "ackermann_msgs/msg/AckermannDriveStamped",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "tf_static": "tf2_msgs/msg/TFMessage",
}
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"

MIN_TWIST_SPEED_M_S = 1e-3  # below it a yaw rate says nothing about the steering angle


@dataclass(frozen=True)
class RobotTopics:
    odom: str = "/odom"  # vehicle rear-axle pose in odom_frame (x_f, y_f, psi), twist.linear.x = v
    scan: str = "/scan"  # 2D LiDAR in laser_frame
    imu: str = "/hitch/imu"  # hitch IMU on the trailer: orientation = zeta, angular_velocity.z = omega
    joint_states: str = "/joint_states"  # hitch_joint = theta; steering_joint = measured delta (optional)
    tf: str = "/tf"  # odom->base_link, odom->trailer
    tf_static: str = "/tf_static"  # base_link->laser (transient local)
    clock: str = "/clock"  # simulated time, when the robot is not in real time
    cmd_ackermann: str = "/cmd_ackermann"
    cmd_vel: str = "/cmd_vel"
    command: str = "ackermann"  # what nav publishes: "ackermann" (cmd_ackermann), "twist" or "twist_stamped" (cmd_vel)
    twist_angular: str = "yaw_rate"  # meaning of Twist angular.z: "yaw_rate" or "steering_angle"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "laser"
    trailer_frame: str = "trailer"
    hitch_joint: str = "hitch"
    steering_joint: str = "steering"

    def type_of(self, key: str) -> str:
        if key == "cmd_vel" and self.command == "twist_stamped":
            return TWIST_STAMPED
        return TYPES[key]

    @property
    def command_key(self) -> str:
        """The field naming the topic nav publishes its commands on."""
        return "cmd_ackermann" if self.command == "ackermann" else "cmd_vel"

    @property
    def command_topic(self) -> str:
        """The topic nav publishes its commands on."""
        return self.cmd_ackermann if self.command == "ackermann" else self.cmd_vel


_CHOICES = {"command": ("ackermann", "twist", "twist_stamped"), "twist_angular": ("yaw_rate", "steering_angle")}
PROFILES: dict[str, dict[str, str]] = {
    "hunter_se": {"command": "twist", "twist_angular": "yaw_rate", "cmd_vel": "/cmd_vel"},
    "nav2": {"command": "twist_stamped", "twist_angular": "yaw_rate", "cmd_vel": "/cmd_vel"},
}


def robot_topics(overrides: dict[str, Any] | None = None, where: str = "[ros2]") -> RobotTopics:
    """Defaults with ``overrides`` (a scenario's ``[ros2]`` table) applied; a bad key or value
    raises ``ValueError`` with one line naming it."""
    t = RobotTopics()
    if not overrides:
        return t
    overrides = dict(overrides)
    profile = overrides.pop("profile", None)
    if profile is not None:
        if profile not in PROFILES:
            raise ValueError(f"{where}.profile: must be one of {', '.join(PROFILES)}, got {profile!r}")
        overrides = {**PROFILES[profile], **overrides}
    names = {f.name for f in fields(RobotTopics)}
    kw: dict[str, str] = {}
    for key, value in overrides.items():
        if key not in names:
            raise ValueError(f"{where}.{key}: unknown field (allowed: {', '.join(sorted(names | {'profile'}))})")
        if not isinstance(value, str) or not value:
            raise ValueError(f"{where}.{key}: must be a non-empty string, got {value!r}")
        if key in _CHOICES and value not in _CHOICES[key]:
            raise ValueError(f"{where}.{key}: must be one of {', '.join(_CHOICES[key])}, got {value!r}")
        if key in TYPES and not value.startswith("/"):
            raise ValueError(f"{where}.{key}: a topic name must start with '/', got {value!r}")
        kw[key] = value
    return replace(t, **kw)


def twist_from_command(v_m_s: float, delta_rad: float, wheelbase_m: float, angular: str) -> dict[str, Any]:
    """geometry_msgs/Twist for (v, delta) under the ``twist_angular`` convention."""
    wz = v_m_s * math.tan(delta_rad) / wheelbase_m if angular == "yaw_rate" else delta_rad
    return {"linear": {"x": float(v_m_s), "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": float(wz)}}


def command_from_twist(
    linear_x: float, angular_z: float, wheelbase_m: float, angular: str, previous_delta_rad: float
) -> tuple[float, float]:
    """(v, delta) from a Twist under the ``twist_angular`` convention (inverse of the above).

    Checked before and after the conversion: a non-finite ``linear.x`` or ``angular.z`` (an
    ``inf`` yaw rate would turn into ``atan(inf) = pi/2``, full lock) or a non-finite result
    raises ``ValueError``; the receiver drops such a command."""
    v, wz = float(linear_x), float(angular_z)
    if not (math.isfinite(v) and math.isfinite(wz)):
        raise ValueError(f"non-finite Twist: linear.x={v} angular.z={wz}")
    if angular == "steering_angle":
        out = (v, wz)
    elif abs(v) < MIN_TWIST_SPEED_M_S:
        out = (v, float(previous_delta_rad))
    else:
        out = (v, math.atan(wheelbase_m * wz / v))
    if not (math.isfinite(out[0]) and math.isfinite(out[1])):
        raise ValueError(f"Twist linear.x={v} angular.z={wz} gives a non-finite command {out}")
    return out
