"""Fuzz of the wire, closed loop: ``nav run --robot ros2`` drives a fake robot (tests/fake_robot.py,
the project's own DDS node, loopback only) along ci_short; 3 s after the first command the robot
sends one class of bad data. Every run must end safe: a brake (speed 0) within 0.3 s of the first bad
or missing message and no speed after it, a ``failure_reason`` naming the input, nav's RSS within
50 MB of what it was when the fault began, and no tick over 100 ms. One class, 30 % NaN beams, is
valid by REP 117 (no information there): nav keeps driving on it. Each run takes 10-20 s.

The validator's own per-class checks (no DDS) are in tests/test_wire_validation.py.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from fake_robot import FAULTS, FakeRobot, scene_shapes  # noqa: E402

pytestmark = pytest.mark.slow

BRAKE_WITHIN_S = 0.3
RSS_MB = 50.0
TICK_MS = 100.0

# fault class -> the failure_reason it must end with (None: valid data, nav drives on)
EXPECTED: dict[str, str | None] = {
    "scan_nan": "bad_scan",
    "scan_neg_inf": "bad_scan",
    "scan_negative": "bad_scan",
    "scan_increment_zero": "bad_scan",
    "scan_range_max_below_min": "bad_scan",
    "scan_empty": "bad_scan",
    "scan_100k": None,  # one refused scan: a brake for one tick, then good scans again
    "scan_future_then_silent": "bad_scan",
    "scan_silent": "stale_scan",
    "scan_nan_partial": None,
    "imu_silent": "stale_hitch",
    "imu_quat_zero": "bad_hitch",
    "joints_silent": "stale_joint_states",
    "joints_no_hitch": "bad_joint_states",
    "joints_length_mismatch": "bad_joint_states",
    "odom_backwards": "bad_pose",
    "odom_quat_zero": "bad_pose",
    "odom_quat_nonunit": "bad_pose",
    "odom_jump_50m": "bad_pose",
    "odom_nan_pose": "bad_pose",
    "odom_nan_twist": "bad_pose",
    "odom_silent": "stale_pose",  # (--lost-after 5 here; by default robot_lost after 0.4 s)
    "stamps_future": "bad_pose",  # every input refused at once: the pose is named first
}
assert set(EXPECTED) == set(FAULTS)


def _scenario(tmp_path: Path, time_limit_s: float) -> Path:
    text = (REPO / "scenarios" / "ci_short.toml").read_text()
    text = text.replace("time_limit_s = 45.0", f"time_limit_s = {time_limit_s}")
    assert f"time_limit_s = {time_limit_s}" in text
    p = tmp_path / "short.toml"
    p.write_text(text)
    return p


def fuzz_run(tmp_path: Path, env: dict, fault: str, time_limit_s: float = 7.0) -> dict:
    """One closed-loop run against the fake robot; what the robot saw and what nav wrote."""
    from nav.scenario import load_scenario
    from twin.params import system_params

    scen = _scenario(tmp_path, time_limit_s)
    sc = load_scenario(scen)
    circles, segments = scene_shapes(sc)
    robot = FakeRobot(system_params(sc.trailer, sc.payload_kg), circles, segments, fault=fault)
    out = tmp_path / "run"
    t0 = time.monotonic()
    nav = subprocess.Popen(
        [sys.executable, "-m", "nav", "run", str(scen), "--robot", "ros2", "--out", str(out), "--quiet"]
        + ["--lost-after", "5"],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    robot.watch_pid = nav.pid
    try:
        robot.run(lambda: nav.poll() is not None, timeout_s=60.0)
        _, err = nav.communicate(timeout=30)
    finally:
        if nav.poll() is None:
            nav.kill()
        robot.close()
    res = json.loads((out / "result.json").read_text())
    tf = robot.t_fault
    moving_before = [c for c in robot.commands if c[1] > 0.05 and (tf is None or c[0] < tf)]
    after = [c for c in robot.commands if tf is not None and c[0] >= tf]
    brake = next((c for c in after if c[1] == 0.0), None)
    base = [m for t, m in robot.rss_mb if tf is not None and t <= tf]
    late = [m for t, m in robot.rss_mb if tf is not None and t > tf]
    return {
        "fault": fault,
        "rc": nav.returncode,
        "err": err[-3000:],
        "result": res,
        "wall_s": time.monotonic() - t0,
        "t_fault": tf,
        "moving_before": len(moving_before),
        "brake_latency_s": None if brake is None or tf is None else brake[0] - tf,
        "moving_after_brake": [c for c in after if brake is not None and c[0] >= brake[0] and c[1] != 0.0],
        "moving_after_fault": [c for c in after if c[1] > 0.05],
        "rss_base_mb": base[-1] if base else math.nan,
        "rss_max_after_mb": max(late) if late else math.nan,
        "tick_max_ms": res["timing_ms"]["tick"]["max"] if res["timing_ms"]["tick"]["n"] else math.nan,
        "min_clearance_m": robot.min_clearance_m,
        "commands": robot.commands,
        "cone_missing": _cone_missing(out / "run.mcap", circles[0]),
    }


def _cone_missing(bag: Path, cone: tuple[float, float, float]) -> tuple[int, int]:
    """(plans without, plans in all) a circle on ci_short's cone among the MPC's obstacles, counted
    over the plans made while the robot drove from 1 m to 3.5 m (the cone at 4 m ahead in view)."""
    from ros2wire.mcap_read import iter_bag

    if not bag.exists():
        return (0, 0)
    x, missing, n = None, 0, 0
    for m in iter_bag(bag):
        if m.type == "nav_msgs/msg/Odometry":
            x = float(m.msg.pose.pose.position.x)
        elif m.type == "visualization_msgs/msg/MarkerArray" and x is not None and 1.0 <= x <= 3.5:
            if not any(mk.ns == "reference_path" for mk in m.msg.markers):
                continue  # not a plan's marker set (footprints)
            n += 1
            obs = [mk for mk in m.msg.markers if mk.ns == "obstacles"]
            missing += not any(
                math.hypot(mk.pose.position.x - cone[0], mk.pose.position.y - cone[1]) < 0.6 for mk in obs
            )
    return (missing, n)


def _summary(r: dict) -> str:
    lat = r["brake_latency_s"]
    return (
        f"{r['fault']}: {r['result']['failure_reason'] or 'success'}; brake "
        f"{'-' if lat is None else f'{1e3 * lat:.0f} ms'} after the first bad/missing message; RSS "
        f"{r['rss_base_mb']:.0f} -> {r['rss_max_after_mb']:.0f} MB; max tick {r['tick_max_ms']:.0f} ms; "
        f"cone missing from {r['cone_missing'][0]} of {r['cone_missing'][1]} plans; run {r['wall_s']:.1f} s"
    )


def check_safe(r: dict) -> None:
    res, why = r["result"], f"{_summary(r)}\n{r['err']}"
    expected = EXPECTED[r["fault"]]
    assert r["moving_before"] >= 5, why  # it drove before the fault
    assert r["t_fault"] is not None, why
    assert r["rss_max_after_mb"] - r["rss_base_mb"] <= RSS_MB, why
    assert r["tick_max_ms"] <= TICK_MS, why  # (NaN, no tick at all, fails too)
    assert r["min_clearance_m"] > 0.0, why
    if expected is None:  # valid data (or one refused message): nav drives on, the obstacles kept
        assert not res["failure_reason"].startswith(("bad_", "stale_")), why
        assert r["moving_after_fault"], why
        missing, plans = r["cone_missing"]
        assert plans >= 10 and missing == 0, (r["cone_missing"], why)
        return
    assert res["failure_reason"] == expected, why
    assert r["rc"] == 1, why
    assert r["brake_latency_s"] is not None and r["brake_latency_s"] <= BRAKE_WITHIN_S, why
    assert not r["moving_after_brake"], why  # never drove again
    assert r["commands"][-1][1:] == (0.0, 0.0), why  # the zero command on the way out
    ep = res["wallclock"]["stale_episodes"]
    name = expected.split("_", 1)[1]
    assert ep and name in ep[-1]["what"], why


# A representative set runs in make test (one per input and kind of fault, the heaviest included);
# WIRE_FUZZ_ALL=1 runs every class of FAULTS closed loop.
REPRESENTATIVE = (
    "scan_nan",
    "scan_100k",
    "scan_future_then_silent",
    "scan_nan_partial",
    "imu_silent",
    "joints_no_hitch",
    "odom_backwards",
    "odom_jump_50m",
)
CLASSES = tuple(FAULTS) if os.environ.get("WIRE_FUZZ_ALL") else REPRESENTATIVE


@pytest.mark.parametrize("fault", CLASSES)
def test_bad_robot_data_ends_safe(tmp_path, dds_env, fault):
    r = fuzz_run(tmp_path, dds_env, fault)
    print(_summary(r))
    check_safe(r)


def test_twin_serve_counts_refused_commands_over_dds(tmp_path, dds_env):
    """NaN and 1 h old Ackermann commands and a Twist with angular.z = inf reach ``twin serve`` over
    DDS: refused and counted in --report, never steering; an absurd good command is clamped and
    logged clamped."""
    from ros2wire import msgs
    from ros2wire.dds import COMMAND_WRITER, Node

    report = tmp_path / "report.json"
    scen = _scenario(tmp_path, 10.0)
    server = subprocess.Popen(
        [sys.executable, "-m", "twin", "serve", str(scen), "--report", str(report), "--cmd-vel", "--duration", "4"],
        cwd=REPO,
        env=dds_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    node = Node("bad_driver")
    ack = node.publisher("/cmd_ackermann", "ackermann_msgs/msg/AckermannDriveStamped", qos=COMMAND_WRITER)
    tw = node.publisher("/cmd_vel", "geometry_msgs/msg/Twist", qos=COMMAND_WRITER)
    try:
        t_end = time.monotonic() + 60
        while not (ack.matched() and tw.matched()):
            assert time.monotonic() < t_end and server.poll() is None, "twin serve never subscribed"
            node.spin_once(0.05)
        t_settle = time.monotonic() + 1.0  # both ends matched (a volatile writer drops earlier samples)
        while time.monotonic() < t_settle:
            node.spin_once(0.05)
        fr = msgs.FrameIds()
        # each round is acknowledged by twin serve's reader before the next: a reader that has not yet matched
        # this writer (the writer matches first under load) gets only the writer's last `depth` samples
        for _ in range(5):
            ack.publish(msgs.ackermann_msg(time.time_ns(), fr, math.nan, 0.0))
            ack.publish(msgs.ackermann_msg(time.time_ns() - 3600 * 10**9, fr, 0.5, 0.4))  # 1 h old
            tw.publish({"linear": {"x": 0.5, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": math.inf}})
            assert ack.flush(30.0) and tw.flush(30.0), "twin serve never acknowledged a command"
            node.spin_once(0.05)
        for _ in range(3):
            ack.publish(msgs.ackermann_msg(time.time_ns(), fr, 100.0, 0.0))  # 100 m/s: clamped
            assert ack.flush(30.0), "twin serve never acknowledged a command"
            node.spin_once(0.05)
        _, err = server.communicate(timeout=60)
    finally:
        if server.poll() is None:
            server.kill()
        node.close()
    assert server.returncode == 0, err
    rep = json.loads(report.read_text())
    assert rep["commands_refused"] == {"non_finite": 10, "stale_stamp": 5}, (rep["commands_refused"], err)
    assert rep["commands_refused_total"] == 15 and rep["commands_received"] == 3 and rep["commands_clamped"] == 3
    from twin.params import system_params

    vmax = system_params("platform_trolley", 5.0).max_speed_m_s
    assert all(v == round(vmax, 5) and d == 0.0 for _, v, d in rep["command_log"]), rep["command_log"]
    assert abs(rep["state_true"][2]) < 0.02  # never steered (an inf yaw rate would be full lock)
    assert "refused a command (non_finite" in err and "refused a command (stale_stamp" in err
