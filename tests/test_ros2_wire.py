"""ROS 2 over DDS, on the wire: type and topic names, CDR bytes, loopback-only networking.

The byte-equality tests capture exactly what cyclonedds' DataWriter hands to the DDS library
(``cyclonedds.pub.ddspy_write``) and compare it with ROS 2's serialisation of the same message as
``mcap_ros2`` produces it and with :mod:`ros2wire.cdr` (what the MCAP recorder writes).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import require_loopback_only

from ros2wire import cdr, dds, msgs

REPO = Path(__file__).resolve().parents[1]
F = msgs.FrameIds(map="odom", lidar="laser")


def _twist():
    return {"linear": {"x": 0.45, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": -0.3}}


# every type the ROS 2 backend and twin serve put on DDS, with awkward values (negative, inf, nan
# in a scan, unicode-free strings of odd lengths so that padding is exercised)
MESSAGES = {
    "nav_msgs/msg/Odometry": msgs.odometry_msg(1_234_567_890_123, F, 1.5, -2.25, 2.9, 0.8, -0.1),
    "sensor_msgs/msg/LaserScan": msgs.laser_scan_msg(
        5, F, -math.pi, 2 * math.pi / 360, 0.3, 20.0, [1.0, math.inf, 2.5, math.nan, 0.31], 0.1
    ),
    "sensor_msgs/msg/Imu": msgs.imu_msg(7, F, -0.2, 0.05),
    "sensor_msgs/msg/JointState": {
        "header": msgs.header(9, "base_link"),
        "name": ["hitch", "steering"],
        "position": [0.1, -0.2],
        "velocity": [0.01],
        "effort": [],
    },
    "ackermann_msgs/msg/AckermannDriveStamped": msgs.ackermann_msg(11, F, -0.7, 0.1),
    "tf2_msgs/msg/TFMessage": msgs.tf_msg(
        [
            msgs.transform_stamped(13, "odom", "base_link", 1.0, 2.0, 0.5),
            msgs.transform_stamped(13, "base_link", "laser", 0.31, 0.0, 0.0),
            msgs.transform_stamped(13, "odom", "trailer", -0.4, 2.1, 0.45),
        ]
    ),
    "rosgraph_msgs/msg/Clock": {"clock": msgs.stamp(1_500_000_001)},
    "geometry_msgs/msg/Twist": _twist(),
}

DDS_NAMES = {
    "nav_msgs/msg/Odometry": "nav_msgs::msg::dds_::Odometry_",
    "sensor_msgs/msg/LaserScan": "sensor_msgs::msg::dds_::LaserScan_",
    "sensor_msgs/msg/Imu": "sensor_msgs::msg::dds_::Imu_",
    "sensor_msgs/msg/JointState": "sensor_msgs::msg::dds_::JointState_",
    "ackermann_msgs/msg/AckermannDriveStamped": "ackermann_msgs::msg::dds_::AckermannDriveStamped_",
    "tf2_msgs/msg/TFMessage": "tf2_msgs::msg::dds_::TFMessage_",
    "rosgraph_msgs/msg/Clock": "rosgraph_msgs::msg::dds_::Clock_",
    "geometry_msgs/msg/Twist": "geometry_msgs::msg::dds_::Twist_",
}


def _mcap_ros2_bytes(type_name: str, msg) -> bytes:
    from mcap_ros2._dynamic import serialize_dynamic

    short = msgs.short_type(type_name)
    return serialize_dynamic(short, msgs.schema_text(type_name))[short](msg)


@pytest.fixture
def loopback_env(monkeypatch, tmp_path):
    """A private DDS domain on the loopback config (parallel test runs do not see each other), in a
    loopback-only network namespace."""
    require_loopback_only()
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    return tmp_path


@pytest.mark.parametrize("type_name", sorted(MESSAGES))
def test_type_names_follow_ros2_dds_naming(type_name):
    assert dds.dds_type_name(type_name) == DDS_NAMES[type_name]
    assert dds.idl_type(type_name).__idl_typename__ == DDS_NAMES[type_name]


def test_topic_names_carry_ros2_prefix():
    assert dds.dds_topic_name("/odom") == "rt/odom"
    assert dds.dds_topic_name("/hitch/imu") == "rt/hitch/imu"
    with pytest.raises(ValueError):
        dds.dds_topic_name("odom")


@pytest.mark.parametrize("type_name", sorted(MESSAGES))
def test_writer_bytes_equal_ros2_serialisation(type_name, loopback_env, monkeypatch):
    import cyclonedds.pub

    msg = MESSAGES[type_name]
    sent: list[bytes] = []
    real_write = cyclonedds.pub.ddspy_write

    def capture(ref, data):
        sent.append((ref, bytes(data)))
        return real_write(ref, data)

    monkeypatch.setattr(cyclonedds.pub, "ddspy_write", capture)
    node = dds.Node("wire_test")
    try:
        pub = node.publisher("/wire_test", type_name)
        pub.publish(msg)
        ours = [data for ref, data in sent if ref == pub._writer._ref]  # not the node's ros_discovery_info
    finally:
        node.close()
    assert len(ours) == 1
    wire = ours[0]
    ros2 = _mcap_ros2_bytes(type_name, msg)
    assert ros2 == cdr.encoder_for(type_name)(msg)  # the recorder's encoder: the same bytes
    assert wire[:4] == b"\x00\x01\x00\x00"  # CDR_LE encapsulation (XCDR1), as ROS 2 writes it
    # DDS payloads are 4-byte aligned: the writer appends 0..3 zero bytes after ROS 2's bytes
    assert wire[: len(ros2)] == ros2
    assert len(wire) - len(ros2) < 4 and set(wire[len(ros2) :]) <= {0} and len(wire) % 4 == 0
    assert wire == dds.serialize(type_name, msg)


@pytest.mark.parametrize("type_name", sorted(MESSAGES))
def test_ros2_bytes_decode_into_the_dds_type(type_name):
    """The other direction: what a ROS 2 node sends (mcap_ros2's bytes) our reader type decodes."""
    msg = MESSAGES[type_name]
    obj = dds.idl_type(type_name).deserialize(_mcap_ros2_bytes(type_name, msg))
    assert dds.serialize(type_name, obj)[: len(_mcap_ros2_bytes(type_name, msg))] == _mcap_ros2_bytes(type_name, msg)


def test_default_config_is_loopback_and_user_config_is_respected(monkeypatch):
    env: dict[str, str] = {}
    uri = dds.ensure_dds_config(env)
    assert uri.startswith("file://") and uri.endswith("cyclonedds-loopback.xml")
    text = Path(uri[len("file://") :]).read_text()
    assert re.search(r'<NetworkInterface address="127\.0\.0\.1" multicast="false"/>', text)
    assert "<AllowMulticast>false</AllowMulticast>" in text
    assert '<Peer address="127.0.0.1"/>' in text
    own = {"CYCLONEDDS_URI": "file:///etc/robot/cyclonedds.xml"}
    assert dds.ensure_dds_config(own) == "file:///etc/robot/cyclonedds.xml"
    assert own["CYCLONEDDS_URI"] == "file:///etc/robot/cyclonedds.xml"


def test_two_processes_exchange_only_over_loopback_unicast(loopback_env):
    """A publisher and a subscriber in two processes: every sample arrives, in order, and Cyclone's
    own trace of both shows only 127.0.0.1 as an address (own address, peers, every locator used)
    and no multicast SPDP.

    Why no sample can be lost, however loaded the machine: the writer writes only once it has
    matched the reader (wait_for_readers; a volatile writer sends nothing to a reader it has not
    found yet); both ends are reliable, so a reader whose own side of discovery finishes later still
    asks for every sample kept for it (a best-effort reader would silently miss those: the old flake
    lost the first sample that way); both histories hold all samples, so a process that is not
    scheduled for a while overwrites none; and the writer stays until the reader has acknowledged
    everything (flush) instead of a fixed time."""
    script = textwrap.dedent("""
        import sys, time
        from ros2wire import dds, msgs
        role, n_msgs = sys.argv[1], 20
        node = dds.Node(role)
        qos = dds.QosProfile(reliable=True, depth=n_msgs)
        if role == "pub":
            pub = node.publisher("/cmd_ackermann", "ackermann_msgs/msg/AckermannDriveStamped", qos=qos)
            if not pub.wait_for_readers(30.0):
                sys.exit("pub: no reader matched within 30 s")
            for i in range(n_msgs):
                pub.publish(msgs.ackermann_msg(i, msgs.FrameIds(), 0.1 * i, 0.0))
                time.sleep(0.02)
            print("acked", pub.flush(30.0))
        else:
            got = []
            node.subscription("/cmd_ackermann", "ackermann_msgs/msg/AckermannDriveStamped",
                              lambda m: got.append(round(m.drive.speed, 3)), qos=qos)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 60 and len(got) < n_msgs:
                node.spin_once(0.1)
            print(got)
        node.close()
    """)
    base = dds.ensure_dds_config({})
    procs, logs = [], []
    for role in ("sub", "pub"):
        log = loopback_env / f"{role}.log"
        logs.append(log)
        env = dict(
            os.environ,
            PYTHONPATH=str(REPO),
            CYCLONEDDS_URI=(f"{base},<Tracing><Verbosity>finest</Verbosity><OutputFile>{log}</OutputFile></Tracing>"),
        )
        procs.append(
            subprocess.Popen([sys.executable, "-c", script, role], env=env, cwd=REPO, stdout=subprocess.PIPE, text=True)
        )
    out = procs[0].communicate(timeout=120)[0]
    pub_out = procs[1].communicate(timeout=120)[0]
    assert procs[1].returncode == 0 and pub_out.strip().splitlines()[-1] == "acked True", pub_out
    assert [round(0.1 * i, 3) for i in range(20)] == eval(out.strip().splitlines()[-1])
    for log in logs:
        text = log.read_text()
        assert "ownip: udp/127.0.0.1" in text
        assert "No multicast SPDP" in text
        used = {
            m
            for line in text.splitlines()
            if " config: " not in line
            for m in re.findall(r"udp/(\d+\.\d+\.\d+\.\d+):\d+", line)
        }
        assert used == {"127.0.0.1"}, used


def test_topic_map_overrides_and_twist_mapping():
    from ros2wire.robot import RobotTopics, command_from_twist, robot_topics, twist_from_command

    assert robot_topics() == RobotTopics()
    t = robot_topics({"odom": "/hunter/odom", "command": "twist"})
    assert t.odom == "/hunter/odom" and t.command == "twist" and t.scan == "/scan"
    for bad, word in [
        ({"odm": "/x"}, "odm"),
        ({"odom": "odom"}, "start with '/'"),
        ({"command": "cmd_vel"}, "ackermann, twist"),
        ({"scan": 3}, "string"),
    ]:
        with pytest.raises(ValueError, match=word):
            robot_topics(bad)
    wheelbase_m = 0.5  # any wheelbase: this checks the arithmetic of the mapping
    for angular in ("yaw_rate", "steering_angle"):
        tw = twist_from_command(0.4, 0.2, wheelbase_m, angular)
        v, d = command_from_twist(tw["linear"]["x"], tw["angular"]["z"], wheelbase_m, angular, 0.0)
        assert v == pytest.approx(0.4) and d == pytest.approx(0.2)
    tw = twist_from_command(0.4, 0.2, wheelbase_m, "yaw_rate")
    assert tw["angular"]["z"] == pytest.approx(0.4 * math.tan(0.2) / wheelbase_m)  # yaw rate v tan(delta) / L
    assert command_from_twist(0.0, 0.3, wheelbase_m, "yaw_rate", -0.1) == (0.0, -0.1)  # standstill: held


@pytest.mark.parametrize(
    "args, env_extra, words",
    [
        (["-m", "twin", "serve", "no/such.toml"], {}, ["no/such.toml", "no such file"]),
        (["-m", "twin", "serve", "scenarios/ci_short.toml", "--rtf", "0"], {}, ["--rtf"]),
        (["-m", "twin", "serve", "scenarios/ci_short.toml", "--report", "scenarios"], {}, ["scenarios", "folder"]),
        (
            ["-m", "nav", "run", "scenarios/ci_short.toml", "--robot", "ros2", "--out", "OUT"],
            {"ROS_DOMAIN_ID": "999"},
            ["ROS_DOMAIN_ID", "999"],
        ),
    ],
)
def test_ros2_cli_bad_input_is_one_line(tmp_path, args, env_extra, words):
    args = [a.replace("OUT", str(tmp_path / "out")) for a in args]
    env = dict(os.environ, PYTHONPATH=str(REPO), **env_extra)
    env.pop("CYCLONEDDS_URI", None)
    p = subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), p.stderr
    assert not (tmp_path / "out" / "result.json").exists()


def test_scenario_ros2_table_is_validated(tmp_path):
    from nav.scenario import ScenarioError, load_scenario

    text = (REPO / "scenarios" / "ci_short.toml").read_text()
    p = tmp_path / "s.toml"
    p.write_text(text + '\n[ros2]\nodom = "/hunter/odom"\n')
    assert load_scenario(p).ros2 == {"odom": "/hunter/odom"}
    p.write_text(text + '\n[ros2]\ncomand = "twist"\n')
    with pytest.raises(ScenarioError, match=r"s\.toml: ros2\.comand: unknown field"):
        load_scenario(p)


def test_wait_for_readers_blocks_until_discovery_has_matched_one(loopback_env):
    a, b = dds.Node("wait_pub"), dds.Node("wait_sub")
    try:
        pub = a.publisher("/wait_test", "geometry_msgs/msg/Twist")
        assert pub.matched() == 0 and pub.wait_for_readers(0.2) is False  # nobody there: times out
        b.subscription("/wait_test", "geometry_msgs/msg/Twist", qos=dds.QosProfile(reliable=True))
        assert pub.wait_for_readers(30.0) is True and pub.matched() == 1
        assert pub.wait_for_readers(0.0) is True  # already matched: no wait
    finally:
        a.close()
        b.close()


def _fake_robot_without_command_subscriber(stop):
    """Odometry, hitch IMU and joint states every 20 ms, but no /cmd_ackermann subscriber."""
    import threading
    import time

    node = dds.Node("deaf_robot")
    pubs = {
        "odom": node.publisher("/odom", "nav_msgs/msg/Odometry"),
        "imu": node.publisher("/hitch/imu", "sensor_msgs/msg/Imu"),
        "joints": node.publisher("/joint_states", "sensor_msgs/msg/JointState"),
    }

    def run() -> None:
        while not stop.is_set():
            t_ns = time.time_ns()
            pubs["odom"].publish(msgs.odometry_msg(t_ns, F, 0.0, 0.0, 0.0, 0.0, 0.0))
            pubs["imu"].publish(msgs.imu_msg(t_ns, F, 0.0, 0.0))
            pubs["joints"].publish({"header": msgs.header(t_ns, "base_link"), "name": ["hitch"], "position": [0.0]})
            stop.wait(0.02)
        node.close()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_nav_does_not_start_before_its_commands_have_a_subscriber(loopback_env):
    """Ros2IO.reset() waits for the robot's command subscription too: a command written before
    discovery has matched one is lost (volatile). A robot that never subscribes is refused by name."""
    import threading

    from stand_ins import stand_in_params

    from ros2edge.ros2_io import RobotLost, Ros2Config, Ros2IO

    stop = threading.Event()
    th = _fake_robot_without_command_subscriber(stop)
    io = Ros2IO(stand_in_params(), Ros2Config(connect_timeout_s=3.0, need_scan=False))
    try:
        with pytest.raises(RobotLost, match=r"^no robot: no subscriber on /cmd_ackermann within 3 s"):
            io.reset()
        # the same robot once it listens: reset returns (the sensors were there all along)
        listener = dds.Node("late_listener")
        listener.subscription("/cmd_ackermann", "ackermann_msgs/msg/AckermannDriveStamped", qos=dds.QosProfile())
        try:
            assert io.reset().hitch_angle_rad == pytest.approx(0.0)
            assert io._cmd_pub.matched() == 1
        finally:
            listener.close()
    finally:
        io.node.close()
        stop.set()
        th.join(timeout=10)
