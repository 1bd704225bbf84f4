"""A fake ROS 2 robot for the wire's fuzz test (tests/test_wire_fuzz.py): a kinematic car and trailer
on the project's own DDS node (ros2wire.dds) that obeys /cmd_ackermann, publishes /scan (ray-cast
against a scenario's static circles and boxes), /hitch/imu, /joint_states, /tf and /odom at 10 Hz
with wall-clock stamps, and from ``fault_at_s`` after the first command sends one class of bad data
(:data:`FAULTS`). It records every command with its arrival time and the moment of the first bad or
missing message, and samples a process's RSS, so a test can measure how nav answered.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# fault class -> what it does (applied from the fault time on, unless said otherwise)
FAULTS: dict[str, str] = {
    "scan_nan": "every range NaN",
    "scan_neg_inf": "every range -inf",
    "scan_negative": "every range -1 m",
    "scan_increment_zero": "angle_increment = 0",
    "scan_range_max_below_min": "range_max < range_min",
    "scan_empty": "0 ranges",
    "scan_100k": "one scan of 100,000 ranges, then the normal ones",
    "scan_future_then_silent": "one scan stamped 1 h ahead, then no scan",
    "scan_silent": "no scan",
    "scan_nan_partial": "30 % of the beams NaN (REP 117: no information there)",
    "imu_silent": "no hitch IMU",
    "imu_quat_zero": "hitch IMU orientation all zero",
    "joints_silent": "no joint states",
    "joints_no_hitch": "joint states without the hitch",
    "joints_length_mismatch": "two names, one position",
    "odom_backwards": "odom stamps 2 s back and on from there",
    "odom_quat_zero": "odom orientation all zero",
    "odom_quat_nonunit": "odom orientation scaled by 2",
    "odom_jump_50m": "odom pose 50 m off, persistently",
    "odom_nan_pose": "odom position x NaN",
    "odom_nan_twist": "odom twist.linear.x NaN",
    "odom_silent": "no odom (the other topics go on)",
    "stamps_future": "every message stamped 1 h ahead",
}


def _ray_circle(ox, oy, dx, dy, cx, cy, r):
    fx, fy = ox - cx, oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def _ray_segment(ox, oy, dx, dy, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((ax - ox) * ey - (ay - oy) * ex) / den
        u = ((ax - ox) * dy - (ay - oy) * dx) / den
    return np.where((np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf)


def scene_shapes(scenario) -> tuple[list[tuple[float, float, float]], list[tuple[float, float, float, float]]]:
    """(circles [(x, y, r)], segments [(ax, ay, bx, by)]) of a scenario's static obstacles."""
    circles, segs = [], []
    for ob in scenario.obstacles:
        if hasattr(ob, "r"):
            circles.append((ob.x, ob.y, ob.r))
        else:
            c, s = math.cos(ob.yaw), math.sin(ob.yaw)
            hl, hw = 0.5 * ob.length, 0.5 * ob.width
            pts = [
                (ob.x + c * a - s * b, ob.y + s * a + c * b) for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
            ]
            segs += [(*pts[i], *pts[(i + 1) % 4]) for i in range(4)]
    return circles, segs


@dataclass
class FakeRobot:
    params: Any
    circles: list[tuple[float, float, float]]
    segments: list[tuple[float, float, float, float]]
    fault: str | None = None
    fault_at_s: float = 3.0  # after the first command
    n_beams: int = 360
    range_min_m: float = 0.3
    range_max_m: float = 20.0
    period_s: float = 0.1
    lidar_mount: tuple[float, float, float] = (0.3, 0.0, 0.0)
    watch_pid: int | None = None  # RSS sampled each period
    # what happened
    commands: list[tuple[float, float, float]] = field(default_factory=list)  # (monotonic, v, delta)
    t_first_command: float | None = None
    t_fault: float | None = None  # monotonic time of the first bad or missing message
    rss_mb: list[tuple[float, float]] = field(default_factory=list)  # (monotonic, MB)
    min_clearance_m: float = math.inf  # rear axle and LiDAR to the obstacles (truth)

    def __post_init__(self) -> None:
        from ros2wire.dds import COMMAND_WRITER, Node, QosProfile

        self.node = Node("fake_robot")
        types = {
            "/odom": "nav_msgs/msg/Odometry",
            "/scan": "sensor_msgs/msg/LaserScan",
            "/hitch/imu": "sensor_msgs/msg/Imu",
            "/joint_states": "sensor_msgs/msg/JointState",
            "/tf": "tf2_msgs/msg/TFMessage",
        }
        self.pub = {k: self.node.publisher(k, t, qos=COMMAND_WRITER) for k, t in types.items()}
        self.node.subscription(
            "/cmd_ackermann",
            "ackermann_msgs/msg/AckermannDriveStamped",
            self._on_cmd,
            qos=QosProfile(reliable=True, depth=10),
        )
        self.x = self.y = self.psi = self.zeta = 0.0
        self.cmd = (0.0, 0.0)
        self.cmd_wall = -math.inf
        self._sent_future = self._sent_huge = False

    def _on_cmd(self, m: Any) -> None:
        now = time.monotonic()
        v, d = float(m.drive.speed), float(m.drive.steering_angle)
        self.commands.append((now, v, d))
        if math.isfinite(v) and math.isfinite(d):
            p = self.params
            self.cmd = (min(max(v, -p.max_speed_m_s), p.max_speed_m_s), min(max(d, -p.max_steer_rad), p.max_steer_rad))
            self.cmd_wall = now
        if self.t_first_command is None:
            self.t_first_command = now

    # ------------------------------------------------------------------------------------------
    def _integrate(self) -> tuple[float, float, float]:
        p = self.params
        v, d = self.cmd if time.monotonic() - self.cmd_wall < 0.5 else (0.0, self.cmd[1])  # watchdog
        n = 10
        h = self.period_s / n
        for _ in range(n):
            psi_dot = v * math.tan(d) / p.wheelbase_m
            th = self.psi - self.zeta
            zeta_dot = (v * math.sin(th) - p.l_fh_m * psi_dot * math.cos(th)) / p.l_pivot_m
            self.x += v * math.cos(self.psi) * h
            self.y += v * math.sin(self.psi) * h
            self.psi += psi_dot * h
            self.zeta += zeta_dot * h
        return v, d, v * math.tan(d) / p.wheelbase_m

    def _ranges(self) -> np.ndarray:
        lx, ly, lyaw = self.lidar_mount
        c, s = math.cos(self.psi), math.sin(self.psi)
        ox, oy = self.x + c * lx - s * ly, self.y + s * lx + c * ly
        ang = self.psi + lyaw - math.pi + 2 * math.pi / self.n_beams * np.arange(self.n_beams)
        dx, dy = np.cos(ang), np.sin(ang)
        r = np.full(self.n_beams, np.inf)
        for cx, cy, rad in self.circles:
            r = np.minimum(r, _ray_circle(ox, oy, dx, dy, cx, cy, rad))
            self.min_clearance_m = min(self.min_clearance_m, math.hypot(ox - cx, oy - cy) - rad)
        for seg in self.segments:
            r = np.minimum(r, _ray_segment(ox, oy, dx, dy, *seg))
        r[(r > self.range_max_m) | (r < self.range_min_m)] = np.inf
        return r

    def _faulty(self) -> bool:
        return (
            self.fault is not None
            and self.t_first_command is not None
            and time.monotonic() - self.t_first_command >= self.fault_at_s
        )

    def _mark(self) -> None:
        if self.t_fault is None:
            self.t_fault = time.monotonic()

    def step(self) -> None:
        """One period: integrate the last command, publish scan, IMU, joints, tf and (last) odom."""
        from ros2wire import msgs

        v, d, yaw_rate = self._integrate() if self.t_first_command is not None else (0.0, 0.0, 0.0)
        f = self.fault if self._faulty() else None
        t_ns = time.time_ns() + (3600 * 10**9 if f == "stamps_future" else 0)
        if f == "stamps_future":
            self._mark()
        fr = msgs.FrameIds(map="odom", base_link="base_link", lidar="laser", trailer="trailer")
        # scan
        r = self._ranges()
        inc = 2 * math.pi / self.n_beams
        scan = msgs.laser_scan_msg(t_ns, fr, -math.pi, inc, self.range_min_m, self.range_max_m, r, self.period_s)
        send_scan = True
        if f == "scan_nan":
            scan["ranges"] = [math.nan] * self.n_beams
        elif f == "scan_neg_inf":
            scan["ranges"] = [-math.inf] * self.n_beams
        elif f == "scan_negative":
            scan["ranges"] = [-1.0] * self.n_beams
        elif f == "scan_increment_zero":
            scan["angle_increment"] = 0.0
        elif f == "scan_range_max_below_min":
            scan["range_min"], scan["range_max"] = 5.0, 1.0
        elif f == "scan_empty":
            scan["ranges"] = []
        elif f == "scan_100k" and not self._sent_huge:
            self._sent_huge = True
            scan["ranges"] = list(np.full(100_000, 5.0))
            scan["angle_increment"] = 2 * math.pi / 100_000
            scan["angle_max"] = scan["angle_min"] + scan["angle_increment"] * 99_999
        elif f == "scan_future_then_silent":
            if self._sent_future:
                send_scan = False
            else:
                self._sent_future = True
                scan["header"] = msgs.header(t_ns + 3600 * 10**9, "laser")
        elif f == "scan_silent":
            send_scan = False
        elif f == "scan_nan_partial":
            rng = np.asarray(scan["ranges"], dtype=float)
            rng[np.random.default_rng(len(self.commands)).random(self.n_beams) < 0.3] = np.nan
            scan["ranges"] = list(rng)
        if f is not None and f.startswith("scan_"):
            self._mark()
        if send_scan:
            self.pub["/scan"].publish(scan)
        # hitch IMU
        imu = msgs.imu_msg(t_ns, fr, self.zeta, 0.0)
        if f == "imu_quat_zero":
            imu["orientation"] = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}
        if f is not None and f.startswith("imu_"):
            self._mark()
        if f != "imu_silent":
            self.pub["/hitch/imu"].publish(imu)
        # joint states
        th = math.remainder(self.psi - self.zeta, 2 * math.pi)
        js = {"header": msgs.header(t_ns, "base_link"), "name": ["hitch", "steering"], "position": [th, d]}
        js.update(velocity=[], effort=[])
        if f == "joints_no_hitch":
            js["name"], js["position"] = ["steering"], [d]
        elif f == "joints_length_mismatch":
            js["position"] = [th]
        if f is not None and f.startswith("joints_"):
            self._mark()
        if f != "joints_silent":
            self.pub["/joint_states"].publish(js)
        lx, ly, lyaw = self.lidar_mount
        self.pub["/tf"].publish(
            msgs.tf_msg(
                [
                    msgs.transform_stamped(t_ns, "odom", "base_link", self.x, self.y, self.psi),
                    msgs.transform_stamped(t_ns, "base_link", "laser", lx, ly, lyaw),
                ]
            )
        )
        # odom last
        od = msgs.odometry_msg(t_ns, fr, self.x, self.y, self.psi, v, yaw_rate)
        pose = od["pose"]["pose"]
        if f == "odom_backwards":
            od["header"] = msgs.header(t_ns - 2 * 10**9, "odom")
        elif f == "odom_quat_zero":
            pose["orientation"] = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}
        elif f == "odom_quat_nonunit":
            pose["orientation"] = {k: 2.0 * q for k, q in pose["orientation"].items()}
        elif f == "odom_jump_50m":
            pose["position"]["x"] += 50.0
        elif f == "odom_nan_pose":
            pose["position"]["x"] = math.nan
        elif f == "odom_nan_twist":
            od["twist"]["twist"]["linear"]["x"] = math.nan
        if f is not None and f.startswith("odom_"):
            self._mark()
        if f != "odom_silent":
            self.pub["/odom"].publish(od)
        if self.watch_pid is not None:
            self.rss_mb.append((time.monotonic(), _rss_mb(self.watch_pid)))

    def run(self, until, timeout_s: float) -> None:
        """Publish every ``period_s`` (wall) until ``until()`` is true or ``timeout_s`` passed."""
        t_end = time.monotonic() + timeout_s
        deadline = time.monotonic()
        while not until() and time.monotonic() < t_end:
            self.step()
            deadline = max(deadline + self.period_s, time.monotonic())
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.node.spin_once(left)
        self.node.spin_once(0.2)

    def close(self) -> None:
        self.node.close()


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan
