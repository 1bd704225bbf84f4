"""ROS 2 over DDS, closed loop: ``python -m twin serve`` in one process, ``nav run --robot ros2`` in
another, over loopback DDS (the shipped loopback-only Cyclone DDS configuration, each test on a
DDS domain of its own). The server's ``--report`` is the ground truth.

Fault tests: the server killed mid-run (robot_lost, non-zero exit, zero command published), scans
dropped or delayed (the stack brakes: no command with speed after the data went stale), SIGINT and
SIGTERM to ``nav run`` (zero command published, result.json says why it ended).
"""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
PY = sys.executable

pytestmark = pytest.mark.slow


def _short_scenario(tmp_path: Path, time_limit_s: float) -> Path:
    text = (SCEN / "ci_short.toml").read_text().replace("time_limit_s = 45.0", f"time_limit_s = {time_limit_s}")
    assert f"time_limit_s = {time_limit_s}" in text
    p = tmp_path / "short.toml"
    p.write_text(text)
    return p


def _serve(env: dict, scenario: Path, report: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [PY, "-m", "twin", "serve", str(scenario), "--report", str(report), "--quiet", *extra],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


# Tests that are not about a lost robot allow a long silence: on a loaded 2-core machine a process can
# be starved for longer than the 0.4 s default (the robot_lost test uses the default).
PATIENT = ("--lost-after", "5")


def _nav(env: dict, scenario: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [PY, "-m", "nav", "run", str(scenario), "--robot", "ros2", "--out", str(out), "--quiet", *extra],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop_server(proc: subprocess.Popen, report: Path) -> dict:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    return json.loads(report.read_text())


class CommandWatch:
    """A third DDS participant in the test process that records every /cmd_ackermann (wall time, v, delta)."""

    def __init__(self) -> None:
        from ros2wire.dds import Node, QosProfile

        self.node = Node("cmd_watch")
        self.seen: list[tuple[float, float, float]] = []
        self.last_odom = -1.0  # wall time the last /odom arrived here
        self.node.subscription(
            "/cmd_ackermann",
            "ackermann_msgs/msg/AckermannDriveStamped",
            lambda m: self.seen.append((time.monotonic(), float(m.drive.speed), float(m.drive.steering_angle))),
            qos=QosProfile(reliable=True, depth=100),
        )
        self.node.subscription("/odom", "nav_msgs/msg/Odometry", lambda m: setattr(self, "last_odom", time.monotonic()))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.node.spin_once(0.02)

    def wait_moving(self, n: int, timeout_s: float = 120.0) -> None:
        t_end = time.monotonic() + timeout_s
        while sum(1 for _, v, _ in self.seen if v > 0.05) < n:
            assert time.monotonic() < t_end, f"nav never drove ({len(self.seen)} commands seen)"
            time.sleep(0.05)

    def close(self) -> None:
        time.sleep(0.3)  # let the last samples in
        self._stop.set()
        self._thread.join(timeout=5)
        self.node.close()


def test_twin_serve_and_nav_ros2_reach_the_goal_over_loopback_dds(tmp_path, dds_env):
    from nav.loop import run_scenario
    from nav.scenario import load_scenario
    from ros2wire import msgs
    from ros2wire.mcap_read import bag_channels

    scen = SCEN / "ci_short.toml"  # two static obstacles and a pedestrian pacing towards the course
    sc = load_scenario(scen)
    assert sc.obstacles and sc.dynamic
    report = tmp_path / "report.json"
    server = _serve(dds_env, scen, report)
    nav = _nav(dds_env, scen, tmp_path / "ros2", *PATIENT)
    out, err = nav.communicate(timeout=300)
    rep = _stop_server(server, report)
    res = json.loads((tmp_path / "ros2" / "result.json").read_text())
    why = f"nav rc={nav.returncode} {res['failure_reason']} {res['error']}\n{err[-2000:]}"
    assert nav.returncode == 0 and res["success"], why
    # ground truth from the server's side: nav stops on its measured trailer point (a DDS hop and odometry noise
    # behind the truth), so the truth ends within the tolerance plus that slack, inside or just outside the circle
    assert rep["goal_error_m"] <= sc.goal.tolerance_m + 0.1, rep
    assert not rep["collision"] and not rep["jackknife"], rep["contacts"]
    assert rep["min_clearance_m"] is not None and rep["min_clearance_m"] > 0.0
    assert rep["commands_received"] >= res["ticks"]
    assert rep["command_log"][-1][1:] == [0.0, 0.0]  # the zero command on goal
    assert res["wallclock"]["ticks"] == res["ticks"] and res["wallclock"]["clock"] == "wall"
    assert res["collision"] is False and res["min_clearance_m"] is None  # no truth on the robot's side
    # the run's MCAP has the topics of a twin run (less the twin's ground truth, which a robot lacks)
    run_scenario(dataclasses.replace(sc, time_limit_s=1.0), tmp_path / "twin", REPO / "models" / "nominal")
    twin_topics = set(bag_channels(tmp_path / "twin" / "run.mcap"))
    ros2_topics = set(bag_channels(tmp_path / "ros2" / "run.mcap"))
    truth = {spec.topic for spec in msgs.TOPICS.values() if "twin only" in spec.what}  # ground truth: twin runs only
    assert "/trailer_twin/state_true" in truth
    assert ros2_topics == twin_topics - truth
    assert {"/odom", "/scan", "/hitch/imu", "/joint_states", "/tf", "/cmd_ackermann"} <= ros2_topics


def test_server_killed_mid_run_is_robot_lost(tmp_path, dds_env):
    scen = _short_scenario(tmp_path, 40.0)
    server = _serve(dds_env, scen, tmp_path / "report.json")
    watch = CommandWatch()
    try:
        nav = _nav(dds_env, scen, tmp_path / "run")
        watch.wait_moving(20)
        server.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        server.wait(timeout=30)
        _, err = nav.communicate(timeout=60)
        t_exit = time.monotonic()
        exit_after_s = t_exit - watch.last_odom
    finally:
        watch.close()
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    assert nav.returncode == 1, err
    assert res["failure_reason"] == "robot_lost" and "no /odom" in res["error"], res["error"]
    # detected within the 0.5 s bound (measured by nav itself), well inside 1 s of the last message
    wc = res["wallclock"]
    # declared after the 0.4 s bound, zero command out within 1 s of the last /odom (nav's own clock)
    assert 0.4 <= wc["lost_after_s"] <= 1.0 and wc["zero_command_after_s"] <= 1.0, wc
    print(
        f"robot_lost: declared {wc['lost_after_s']:.2f} s after the last /odom, zero command at "
        f"{wc['zero_command_after_s']:.2f} s; nav exited {exit_after_s:.2f} s after the last /odom "
        f"(SIGKILL at {t_kill - watch.last_odom:+.2f} s)"
    )
    # (the process's exit time is printed, not asserted: wall-clock numbers belong to make bench)
    last_v, last_delta = watch.seen[-1][1:]
    assert last_v == 0.0 and last_delta == 0.0  # the zero command went out before exit


@pytest.mark.parametrize("fault", [("--drop-scans-after", "4.0"), ("--scan-delay", "0.6")], ids=["dropped", "delayed"])
def test_stale_scans_make_the_stack_brake(tmp_path, dds_env, fault):
    scen = _short_scenario(tmp_path, 9.0)
    report = tmp_path / "report.json"
    server = _serve(dds_env, scen, report, *fault)
    nav = _nav(dds_env, scen, tmp_path / "run", *PATIENT)
    _, err = nav.communicate(timeout=300)
    rep = _stop_server(server, report)
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    wc = res["wallclock"]
    # (a slow tick may also brake on a stale pose; the fault makes the scan stale)
    assert wc["stale_ticks"] > 0 and any("scan" in e["what"] for e in wc["stale_episodes"]), (wc, err[-1500:])
    log = rep["command_log"]  # [t_s, v, delta] as the robot received them
    if fault[0] == "--drop-scans-after":
        t_stale = float(fault[1]) + wc["scan_stale_s"] + 0.25  # detection plus one tick
        assert any(v > 0.05 for t, v, _ in log if t < float(fault[1])), "drove before the fault"
        after = [v for t, v, _ in log if t > t_stale]
        assert after and all(v == 0.0 for v in after), after[:20]
        assert rep["scans_dropped"] > 0
    else:  # every scan arrives 0.6 s old: the stack never drives
        assert all(v == 0.0 for _, v, _ in log), [v for _, v, _ in log if v != 0.0][:10]
        assert abs(rep["state_true"][0] - 0.0) < 0.05  # the rear axle stayed at the start
    assert not rep["collision"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_nav_with_zero_command_and_result(tmp_path, dds_env, signum):
    scen = _short_scenario(tmp_path, 40.0)
    report = tmp_path / "report.json"
    server = _serve(dds_env, scen, report)
    watch = CommandWatch()
    try:
        nav = _nav(dds_env, scen, tmp_path / "run", *PATIENT)
        watch.wait_moving(3)
        nav.send_signal(signum)
        _, err = nav.communicate(timeout=60)
    finally:
        watch.close()
    rep = _stop_server(server, report)
    assert nav.returncode == 128 + int(signum), err
    assert f"interrupted by {signal.Signals(signum).name}" in err
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    assert res["failure_reason"] == "interrupted" and signal.Signals(signum).name in res["error"]
    assert watch.seen[-1][1:] == (0.0, 0.0)
    assert rep["command_log"][-1][1:] == [0.0, 0.0]


def test_rtf_publishes_clock_and_cmd_vel_twist_is_obeyed(tmp_path, dds_env, monkeypatch):
    """``--rtf 2`` (simulated time on /clock) and a ``[ros2] command = "twist"`` scenario: Ros2IO runs
    on /clock (observations 0.1 s of robot time apart) and its Twists reach the twin as (v, delta)."""
    import math

    from nav.io.types import Command
    from nav.scenario import load_scenario
    from ros2edge.ros2_io import Ros2Config, Ros2IO
    from ros2wire.robot import robot_topics
    from twin.params import system_params

    scen = tmp_path / "twist.toml"
    scen.write_text(_short_scenario(tmp_path, 30.0).read_text() + '\n[ros2]\ncommand = "twist"\n')
    sc = load_scenario(scen)
    report = tmp_path / "report.json"
    server = _serve(dds_env, scen, report, "--rtf", "2.0", "--cmd-vel")
    params = system_params(sc.trailer, sc.payload_kg)
    io = Ros2IO(params, Ros2Config(topics=robot_topics(sc.ros2), connect_timeout_s=60.0, lost_s=5.0))
    try:
        obs = io.reset()
        assert io.uses_clock and obs.scan is not None
        ts = [obs.t_s]
        for _ in range(20):
            obs = io.send(Command(t_s=obs.t_s, v_m_s=0.4, delta_rad=0.2))
            ts.append(obs.t_s)
        assert io.ages_s()["pose"] < 0.3
    finally:
        io.close()
    rep = _stop_server(server, report)
    assert rep["rtf_target"] == 2.0
    steps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
    assert all(abs(dt - 0.1) < 1e-6 for dt in steps[1:]), steps  # one odom per 0.1 s of robot time
    moving = [(v, d) for _, v, d in rep["command_log"] if v > 0]
    assert len(moving) >= 19
    assert all(abs(v - 0.4) < 1e-6 and abs(d - 0.2) < 1e-5 for v, d in moving), moving[:3]  # atan(L wz / v)
    assert rep["command_log"][-1][1] == 0.0
    assert rep["state_true"][0] > 0.2  # it drove
    assert math.isfinite(rep["goal_error_m"])
