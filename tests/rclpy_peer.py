"""A real ROS 2 node (rclpy on Fast DDS, ``rmw_fastrtps_cpp``) for the interop tests.

Run by tests/test_ros2_rclpy.py as a subprocess (``python tests/rclpy_peer.py MODE ...``) with the
environment of :func:`rclpy_env`; it prints one JSON object on stdout when it ends. It imports
nothing of the project: what it sees is what any ROS 2 node would see.

Modes:
    listen   subscribe to the robot's topics, optionally drive it with Twist / TwistStamped
    robot    a robot of fixed messages (odom, scan, hitch IMU, joint states); goes silent on request
    relay    the robot's sensor topics -> /relay/*, /relay/cmd_vel -> /cmd_vel
    graph    the node names rclpy's graph lists
    publish  a /cmd_vel publisher of a given QoS, for the QoS matrix
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time


def _qos(kind: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    if kind == "sensor":  # SensorDataQoS: best effort, keep last 5
        return qos_profile_sensor_data
    if kind == "static":  # tf2's static listener / broadcaster
        return QoSProfile(
            depth=1,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
    rel = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}[kind]
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=rel)


def _stamp(h) -> float:
    return h.stamp.sec + 1e-9 * h.stamp.nanosec


def _quat_norm(q) -> float:
    return math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)


def listen(node, a) -> dict:
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState, LaserScan

    seen: dict[str, list[float]] = {k: [] for k in ("odom", "scan", "imu", "joint_states", "clock")}
    bad: list[str] = []
    stamps: dict[str, list[float]] = {k: [] for k in seen}
    clocks: set[float] = set()
    xs: list[float] = []

    def check(cond: bool, what: str) -> None:
        if not cond and what not in bad:
            bad.append(what)

    def on_odom(m) -> None:
        check(m.header.frame_id == "odom" and m.child_frame_id == "base_link", "odom frames")
        check(abs(_quat_norm(m.pose.pose.orientation) - 1.0) < 1e-6, "odom quaternion not unit")
        xs.append(m.pose.pose.position.x)

    def on_scan(m) -> None:
        check(m.header.frame_id == "laser", "scan frame")
        check(len(m.ranges) == 360, f"scan has {len(m.ranges)} ranges")
        check(m.angle_increment > 0 and m.range_min < m.range_max, "scan geometry")

    def on_imu(m) -> None:
        check(m.header.frame_id == "trailer", "imu frame")
        check(abs(_quat_norm(m.orientation) - 1.0) < 1e-6, "imu quaternion not unit")

    def on_joints(m) -> None:
        check({"hitch", "steering"} <= set(m.name) and len(m.name) == len(m.position), "joint names")

    handlers = {"odom": on_odom, "scan": on_scan, "imu": on_imu, "joint_states": on_joints}
    types = {"odom": Odometry, "scan": LaserScan, "imu": Imu, "joint_states": JointState}
    topics = {"odom": "/odom", "scan": "/scan", "imu": "/hitch/imu", "joint_states": "/joint_states"}

    def make(key: str):
        def cb(m) -> None:
            seen[key].append(time.monotonic())
            stamps[key].append(_stamp(m.header))
            handlers[key](m)

        return cb

    for key, ty in types.items():
        node.create_subscription(ty, topics[key], make(key), _qos(a.odom_qos if key == "odom" else "sensor"))

    def on_clock(m) -> None:
        seen["clock"].append(time.monotonic())
        t = m.clock.sec + 1e-9 * m.clock.nanosec
        stamps["clock"].append(t)
        clocks.add(round(t, 6))

    node.create_subscription(Clock, "/clock", on_clock, _qos("sensor"))
    pub = None
    if a.drive != "none":
        pub = node.create_publisher(TwistStamped if a.drive == "twist_stamped" else Twist, "/cmd_vel", _qos("reliable"))
    t0 = time.monotonic()
    while time.monotonic() - t0 < a.seconds:
        _spin(node, 0.02)
        if pub is not None and time.monotonic() - t0 > a.drive_after:
            tw = Twist()
            tw.linear.x = a.speed
            if a.drive == "twist_stamped":
                msg = TwistStamped()
                msg.header.frame_id = "base_link"
                msg.twist = tw
                pub.publish(msg)
            else:
                pub.publish(tw)
    rates, wall = {}, {}
    for key, ts in stamps.items():  # messages per second of the robot's clock: drops show, load does not
        rates[key] = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0
    for key, ts in seen.items():
        wall[key] = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0
    odom_st = stamps["odom"]
    increasing = all(b > c for b, c in zip(odom_st[1:], odom_st[:-1], strict=False))
    on_clock_grid = all(round(t, 6) in clocks for t in odom_st if t <= max(clocks, default=-1.0)) if clocks else None
    return {
        "counts": {k: len(v) for k, v in seen.items()},
        "rates_hz": rates,
        "wall_rates_hz": wall,
        "bad": bad,
        "odom_stamps_increasing": increasing,
        "odom_stamps_on_clock": on_clock_grid,
        "moved_m": (max(xs) - xs[0]) if xs else 0.0,
    }


def robot(node, a) -> dict:
    """Fixed messages at 10 Hz, wall-clock stamps; silent from ``silent_after`` on (the process stays)."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState, LaserScan

    pubs = {
        "odom": node.create_publisher(Odometry, "/odom", _qos(a.odom_qos)),
        "scan": node.create_publisher(LaserScan, "/scan", _qos(a.scan_qos)),
        "imu": node.create_publisher(Imu, "/hitch/imu", _qos("sensor")),
        "joint_states": node.create_publisher(JointState, "/joint_states", _qos("sensor")),
    }
    cmds: list[list[float]] = []
    node.create_subscription(Twist, "/cmd_vel", lambda m: cmds.append([m.linear.x, m.angular.z]), _qos(a.cmd_qos))
    t0 = time.monotonic()
    next_t = t0
    sent = 0
    silent_at = None
    while time.monotonic() - t0 < a.seconds:
        _spin(node, max(0.0, min(0.02, next_t - time.monotonic())))
        now = time.monotonic()
        if now < next_t:
            continue
        next_t += 0.1
        if a.silent_after is not None and now - t0 >= a.silent_after:
            silent_at = silent_at if silent_at is not None else time.time()
            continue
        st = node.get_clock().now().to_msg()
        od = Odometry()
        od.header.stamp, od.header.frame_id, od.child_frame_id = st, "odom", "base_link"
        od.pose.pose.orientation.w = 1.0
        sc = LaserScan()
        sc.header.stamp, sc.header.frame_id = st, "laser"
        sc.angle_min, sc.angle_increment = -math.pi, 2 * math.pi / 360
        sc.angle_max = sc.angle_min + 359 * sc.angle_increment
        sc.range_min, sc.range_max, sc.scan_time = 0.1, 12.0, 0.1
        sc.ranges = [float("inf")] * 360
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = st, "trailer"
        imu.orientation.w = 1.0
        js = JointState()
        js.header.stamp = st
        js.name, js.position = ["hitch", "steering"], [0.0, 0.0]
        for key, msg in (("scan", sc), ("imu", imu), ("joint_states", js), ("odom", od)):
            pubs[key].publish(msg)
        sent += 1
    return {"sent": sent, "silent_at_unix_s": silent_at, "commands": cmds[-5:], "n_commands": len(cmds)}


def relay(node, a) -> dict:
    """The robot's sensor topics onto /relay/*, and /relay/cmd_vel onto the robot's /cmd_vel."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState, LaserScan

    counts: dict[str, int] = {}
    for topic, ty in (("/odom", Odometry), ("/scan", LaserScan), ("/hitch/imu", Imu), ("/joint_states", JointState)):
        out = node.create_publisher(ty, "/relay" + topic, _qos("reliable"))

        def fwd(m, out=out, topic=topic) -> None:
            out.publish(m)
            counts[topic] = counts.get(topic, 0) + 1

        node.create_subscription(ty, topic, fwd, _qos("sensor"))
    cmd_out = node.create_publisher(Twist, "/cmd_vel", _qos("reliable"))

    def fwd_cmd(m) -> None:
        cmd_out.publish(m)
        counts["/relay/cmd_vel"] = counts.get("/relay/cmd_vel", 0) + 1

    node.create_subscription(Twist, "/relay/cmd_vel", fwd_cmd, _qos("reliable"))
    t0 = time.monotonic()
    while time.monotonic() - t0 < a.seconds:
        _spin(node, 0.05)
    return {"forwarded": counts}


def graph(node, a) -> dict:
    want = set(a.expect.split(",")) if a.expect else set()
    t0 = time.monotonic()
    names: list[list[str]] = []
    topics: dict[str, list[str]] = {}
    while time.monotonic() - t0 < a.seconds:
        _spin(node, 0.1)
        names = [[n, ns] for n, ns in node.get_node_names_and_namespaces()]
        topics = {t: list(ty) for t, ty in node.get_topic_names_and_types()}
        if want and want <= {n for n, _ in names}:
            break
    return {"nodes": names, "topics": topics}


def publish(node, a) -> dict:
    from geometry_msgs.msg import Twist

    pub = node.create_publisher(Twist, "/cmd_vel", _qos(a.cmd_qos))
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < a.seconds:
        _spin(node, 0.1)
        tw = Twist()
        tw.linear.x = a.speed
        pub.publish(tw)
        n += 1
    return {"published": n}


def _spin(node, timeout_s: float) -> None:
    import rclpy

    rclpy.spin_once(node, timeout_sec=timeout_s)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=("listen", "robot", "relay", "graph", "publish"))
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--name", default="rclpy_peer")
    p.add_argument("--odom-qos", default="sensor", choices=("sensor", "reliable", "best_effort"))
    p.add_argument("--scan-qos", default="sensor", choices=("sensor", "reliable", "best_effort"))
    p.add_argument("--cmd-qos", default="reliable", choices=("reliable", "best_effort"))
    p.add_argument("--drive", default="none", choices=("none", "twist", "twist_stamped"))
    p.add_argument("--drive-after", type=float, default=2.0)
    p.add_argument("--speed", type=float, default=0.5)
    p.add_argument("--silent-after", type=float, default=None)
    p.add_argument("--expect", default="")
    a = p.parse_args()
    import rclpy

    rclpy.init()
    node = rclpy.create_node(a.name)
    print(json.dumps({"ready": True}), flush=True)
    try:
        out = {"listen": listen, "robot": robot, "relay": relay, "graph": graph, "publish": publish}[a.mode](node, a)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
