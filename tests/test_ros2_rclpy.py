"""Interop with a real ROS 2 client library: rclpy 9.1 on Fast DDS (``rmw_fastrtps_cpp``, ROS 2's
default middleware), from PyPI's ROS 2 wheels (``make install``'s ``ros2`` extra).

Both directions: an rclpy node hears ``twin serve``'s topics (rates, content) and drives it with
``Twist`` and ``TwistStamped``; ``nav run --robot ros2`` drives a robot reached through an rclpy
relay, and declares ``robot_lost`` when an rclpy robot goes silent; rclpy's graph lists the project's
nodes; the QoS profiles real drivers use match (or are reported as never matching). Every process
runs in the loopback-only network namespace (tests/loopback_netns.sh), rclpy on the shipped
loopback-only Fast DDS profile. The rclpy side is tests/rclpy_peer.py in a subprocess: it imports
nothing of the project.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_ros2_loop import _serve

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
PY = sys.executable
PEER = str(REPO / "tests" / "rclpy_peer.py")

pytestmark = pytest.mark.slow

RELAY_GOAL_SLACK_M = 0.15  # the trailer moves <= 0.1 m in a 0.2 s relay hop at its approach speed, plus odometry noise
RELAY_TABLE = """
[ros2]
odom = "/relay/odom"
scan = "/relay/scan"
imu = "/relay/hitch/imu"
joint_states = "/relay/joint_states"
command = "twist"
cmd_vel = "/relay/cmd_vel"
"""


@pytest.fixture
def env(dds_env, monkeypatch):
    """dds_env (conftest: loopback-only namespace, a DDS domain per test, Cyclone on the shipped
    loopback configuration) plus rclpy on Fast DDS with the shipped loopback-only profile."""
    try:
        import rclpy  # noqa: F401  (make install installs it: the ros2 extra)
    except ImportError as exc:
        pytest.fail(f"rclpy is not importable ({exc}): make install installs it (pyproject.toml, extra ros2)")
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    monkeypatch.setenv("FASTDDS_DEFAULT_PROFILES_FILE", str(REPO / "ros2wire" / "resources" / "fastdds-loopback.xml"))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return dict(os.environ)


def _peer(env: dict, mode: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [PY, PEER, mode, *args], cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _result(proc: subprocess.Popen, timeout: float = 60.0) -> dict:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


def _stop(proc: subprocess.Popen, report: Path | None = None) -> tuple[dict, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err[-2000:]
    return (json.loads(report.read_text()) if report is not None else {}), err


def _static_mount():
    """The laser mount on /tf_static, as a robot's robot_state_publisher sends it (the rclpy wheels
    have no tf2_msgs, so the project's own node stands in); close it after the test."""
    from ros2wire import msgs
    from ros2wire.dds import STATIC_TF_WRITER, Node

    node = Node("robot_state_publisher")
    node.publisher("/tf_static", "tf2_msgs/msg/TFMessage", qos=STATIC_TF_WRITER).publish(
        msgs.tf_msg([msgs.transform_stamped(time.time_ns(), "base_link", "laser", 0.3, 0.0, 0.0)])
    )
    return node


def _scenario(tmp_path: Path, extra: str = "", time_limit_s: float | None = None, name: str = "scenario") -> Path:
    text = (SCEN / "ci_short.toml").read_text()
    if time_limit_s is not None:
        text = text.replace("time_limit_s = 45.0", f"time_limit_s = {time_limit_s}")
    p = tmp_path / f"{name}.toml"
    p.write_text(text + extra)
    return p


@pytest.mark.parametrize(
    ("odom_qos", "drive"), [("reliable", "twist"), ("best_effort", "twist_stamped")], ids=["Twist", "TwistStamped"]
)
def test_rclpy_hears_every_sensor_topic_and_drives_the_twin(tmp_path, env, odom_qos, drive):
    """5 of 5 sensor topics at >= 90 % of 10 Hz (messages per second of the robot's clock, so a dropped
    message shows and machine load does not) with sane content; Twist / TwistStamped move the twin."""
    report = tmp_path / "report.json"
    cmd_vel = ["--cmd-vel"] if drive == "twist" else ["--cmd-vel", "twist_stamped"]
    server = _serve(env, _scenario(tmp_path), report, "--rtf", "1", "--no-wait", *cmd_vel)
    try:
        peer = _peer(env, "listen", "--seconds", "9", "--odom-qos", odom_qos, "--drive", drive, "--drive-after", "4")
        got = _result(peer)
    finally:
        rep, _ = _stop(server, report)
    print(f"rclpy {drive}: counts {got['counts']}, rates {got['rates_hz']} (wall {got['wall_rates_hz']})")
    assert not got["bad"], got["bad"]
    for topic in ("odom", "scan", "imu", "joint_states", "clock"):
        assert got["counts"][topic] >= 40, (topic, got["counts"])
        assert got["rates_hz"][topic] >= 9.0, (topic, got["rates_hz"])
    assert got["odom_stamps_increasing"] and got["odom_stamps_on_clock"]
    assert got["moved_m"] > 0.8, got  # 0.5 m/s for the last ~5 s
    assert rep["commands_received"] > 20 and not rep["collision"]


def test_rclpy_graph_lists_the_nodes_and_tf_static(tmp_path, env):
    """ros_discovery_info: rclpy's graph names twin serve's and nav's nodes; /tf_static is offered."""
    from ros2edge.ros2_io import Ros2Config, Ros2IO
    from twin.params import system_params

    report = tmp_path / "report.json"
    server = _serve(env, _scenario(tmp_path), report, "--rtf", "1", "--no-wait")
    io = Ros2IO(system_params("platform_trolley", 5.0), Ros2Config(connect_timeout_s=30.0, lost_s=5.0))
    try:
        io.reset()  # the laser mount came from /tf_static (transient local: published before we joined)
        assert io._laser is not None
        peer = _peer(env, "graph", "--seconds", "20", "--expect", "twin_serve,trailer_twin_nav", "--name", "probe")
        deadline = time.monotonic() + 25
        while peer.poll() is None and time.monotonic() < deadline:
            io.node.spin_once(0.05)  # keep nav's node alive and answering while rclpy looks
        got = _result(peer)
    finally:
        io.close()
        _stop(server, report)
    names = {n for n, _ in got["nodes"]}
    assert {"twin_serve", "trailer_twin_nav"} <= names, got["nodes"]
    assert got["topics"].get("/tf_static") == ["tf2_msgs/msg/TFMessage"], got["topics"]
    assert got["topics"].get("/cmd_ackermann") == ["ackermann_msgs/msg/AckermannDriveStamped"]
    assert "_CREATED_BY_BARE_DDS_APP_" not in names


def test_nav_run_through_an_rclpy_relay_reaches_the_goal(tmp_path, env):
    """twin serve <-> rclpy relay <-> nav run --robot ros2 on ci_short: the server's truth says goal, no collision."""
    scen = _scenario(tmp_path, RELAY_TABLE, name="nav")
    report = tmp_path / "report.json"
    server = _serve(env, _scenario(tmp_path, name="robot"), report, "--cmd-vel")
    relay = _peer(env, "relay", "--seconds", "55")
    try:
        nav = subprocess.Popen(
            [
                PY,
                "-m",
                "nav",
                "run",
                str(scen),
                "--robot",
                "ros2",
                "--out",
                str(tmp_path / "run"),
                "--quiet",
                "--lost-after",
                "5",
            ],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        _, err = nav.communicate(timeout=120)
    finally:
        rep, _ = _stop(server, report)
        relay.send_signal(signal.SIGINT)
        relay.communicate(timeout=30)
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    print(
        f"relay run: {res['failure_reason']} t={res.get('time_s')} goal_reached={rep['goal_reached']}"
        f" truth error {rep['goal_error_m']:.3f} m, nav error {res.get('goal_error_m')}"
    )
    assert nav.returncode == 0 and res["success"], f"{res['failure_reason']} {res['error']}\n{err[-2000:]}"
    assert not rep["collision"] and not rep["jackknife"], rep["contacts"]
    # nav stops when its *measured* trailer point is within the 0.5 m tolerance; what reaches it went through the
    # relay (odom and joint_states each delayed by their own hop), so the truth may end a little outside the circle
    assert rep["goal_error_m"] <= 0.5 + RELAY_GOAL_SLACK_M, (rep["goal_error_m"], res.get("goal_error_m"))
    assert rep["commands_received"] >= res["ticks"]


def test_nav_declares_robot_lost_when_an_rclpy_robot_goes_silent(tmp_path, env):
    """An rclpy robot of fixed messages stops publishing 6 s in: robot_lost within 1 s, zero command out."""

    static = _static_mount()
    robot = _peer(env, "robot", "--seconds", "30", "--silent-after", "6", "--name", "fake_robot")
    try:
        scen = _scenario(tmp_path, '\n[ros2]\ncommand = "twist"\n', time_limit_s=40.0)
        nav = subprocess.Popen(
            [PY, "-m", "nav", "run", str(scen), "--robot", "ros2", "--out", str(tmp_path / "run"), "--quiet"],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        _, err = nav.communicate(timeout=60)
    finally:
        robot.send_signal(signal.SIGINT)
        robot.communicate(timeout=30)
        static.close()
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    wc = res["wallclock"]
    assert nav.returncode == 1 and res["failure_reason"] == "robot_lost", (res["failure_reason"], err[-1500:])
    print(
        f"rclpy robot silent: lost after {wc['lost_after_s']:.2f} s, "
        f"zero command after {wc['zero_command_after_s']:.2f} s"
    )
    assert wc["lost_after_s"] <= 1.0 and wc["zero_command_after_s"] <= 1.0, wc


@pytest.mark.parametrize(
    ("odom_qos", "scan_qos", "cmd_qos"),
    [("reliable", "sensor", "reliable"), ("best_effort", "sensor", "best_effort"), ("sensor", "reliable", "reliable")],
    ids=["odom-reliable", "odom-best-effort", "scan-reliable"],
)
def test_qos_matrix_nav_hears_rclpy_publishers_and_commands_reach_rclpy(env, odom_qos, scan_qos, cmd_qos):
    """/scan SensorDataQoS (or reliable), /odom reliable or best effort -> nav's readers; nav's reliable
    command writer -> rclpy subscribers reliable and best effort."""
    from nav.io.types import Command
    from ros2edge.ros2_io import Ros2Config, Ros2IO
    from ros2wire.robot import robot_topics
    from twin.params import system_params

    static = _static_mount()
    robot = _peer(env, "robot", "--seconds", "12", "--odom-qos", odom_qos, "--scan-qos", scan_qos, "--cmd-qos", cmd_qos)
    io = Ros2IO(
        system_params("platform_trolley", 5.0),
        Ros2Config(topics=robot_topics({"command": "twist"}), connect_timeout_s=20.0, lost_s=5.0),
    )
    try:
        obs = io.reset()
        assert obs.scan is not None and len(obs.scan.ranges) == 360
        for k in range(10):
            obs = io.send(Command(t_s=obs.t_s, v_m_s=0.3, delta_rad=0.0 if k < 9 else 0.1))
        io.close()
        got = _result(robot, timeout=30)
    finally:
        io.close()
        static.close()
        if robot.poll() is None:
            robot.kill()
    assert got["n_commands"] >= 8, got
    assert got["commands"][-1][0] == 0.0  # close() sent the zero command last


def test_best_effort_command_publisher_never_matches_and_twin_serve_says_so(tmp_path, env):
    """A /cmd_vel publisher on best effort against the robot's reliable subscription (as real drivers
    have) can never match: the twin obeys nothing and logs one warning naming the topic and both profiles."""
    report = tmp_path / "report.json"
    server = _serve(env, _scenario(tmp_path), report, "--rtf", "1", "--no-wait", "--cmd-vel")
    try:
        got = _result(_peer(env, "publish", "--seconds", "5", "--cmd-qos", "best_effort"))
    finally:
        rep, err = _stop(server, report)
    assert got["published"] >= 30
    assert rep["commands_received"] == 0
    warnings = [line for line in err.splitlines() if "QoS can never match" in line]
    assert len(warnings) == 1, err[-2000:]
    assert "/cmd_vel" in warnings[0] and "writer best effort" in warnings[0] and "reader reliable" in warnings[0]
