"""The wire's validation layer without DDS: each fault class of tests/fake_robot.py refused by its
check (nav.io.validate), scans by REP 117 in perception, Ros2IO's callbacks, staleness and its
non-blocking wait on a stand-in node, the wall-clock driver's brake and failure, the replay's
checks, and twin serve's command checks (tests/test_wire_fuzz.py runs them closed loop over DDS).
"""

from __future__ import annotations

import copy
import math
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from nav.io import validate as wire
from nav.io.types import Command, Scan
from ros2wire import msgs

FR = msgs.FrameIds(map="odom", base_link="base_link", lidar="laser", trailer="trailer")
NOW_NS = 1_700_000_000 * 10**9
NOW = NOW_NS * 1e-9
LIM = wire.WireLimits()


def ns(d: Any) -> Any:
    """A message dict as the attribute object the decoder hands out."""
    if isinstance(d, dict):
        return SimpleNamespace(**{k: ns(v) for k, v in d.items()})
    if isinstance(d, list) and d and isinstance(d[0], dict):
        return [ns(v) for v in d]
    return d


def odom(t_ns=NOW_NS, x=1.0, y=0.0, yaw=0.0, v=0.5):
    return msgs.odometry_msg(t_ns, FR, x, y, yaw, v, 0.0)


def scan(t_ns=NOW_NS, n=360, r=5.0):
    return msgs.laser_scan_msg(t_ns, FR, -math.pi, 2 * math.pi / n, 0.3, 20.0, np.full(n, r), 0.1)


def imu(t_ns=NOW_NS, yaw=0.0):
    return msgs.imu_msg(t_ns, FR, yaw, 0.0)


def joints(t_ns=NOW_NS, names=("hitch", "steering"), pos=(0.1, 0.0)):
    return {"header": msgs.header(t_ns, "base_link"), "name": list(names), "position": list(pos), "velocity": []}


def last_pose(t=NOW - 0.1, x=1.0, y=0.0, yaw=0.0):
    return wire.PoseSample(t, x, y, yaw)


def check_odom(m, last=None):
    return wire.check_odom(ns(m), NOW, last if last is not None else last_pose(), LIM, 1.5, 3.0)


def check_scan(m, last_s=-math.inf):
    return wire.check_scan(ns(m), NOW, last_s, LIM)


# ------------------------------------------------------------------------------------- per class
def test_good_messages_pass():
    assert check_odom(odom()) is None
    assert check_scan(scan()) is None
    assert wire.check_imu(ns(imu()), NOW, -math.inf, LIM) is None
    assert wire.check_joints(ns(joints()), NOW, -math.inf, LIM, "hitch", "steering", 1.4) is None


def _mod(msg, path, value):
    m = copy.deepcopy(msg)
    cur = m
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    return m


ZERO_Q = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}


@pytest.mark.parametrize(
    "fault, msg, reason",
    [
        ("odom_nan_pose", _mod(odom(), ["pose", "pose", "position", "x"], math.nan), "non_finite"),
        ("odom_nan_twist", _mod(odom(), ["twist", "twist", "linear", "x"], math.nan), "non_finite"),
        ("odom_quat_zero", _mod(odom(), ["pose", "pose", "orientation"], ZERO_Q), "quat_nonunit"),
        ("odom_quat_nonunit", _mod(odom(), ["pose", "pose", "orientation", "w"], 2.0), "quat_nonunit"),
        ("odom_jump_50m", odom(x=51.0), "pose_jump"),
        ("odom_yaw_jump", odom(yaw=2.5), "pose_jump"),
        ("odom_backwards", odom(t_ns=NOW_NS - 2 * 10**9), "stamp_backwards"),
        ("odom_future", odom(t_ns=NOW_NS + 3600 * 10**9), "stamp_future"),
        ("odom_speed", odom(v=40.0), "speed_implausible"),
    ],
)
def test_odom_faults_are_refused(fault, msg, reason):
    r = check_odom(msg)
    assert r is not None and r.reason == reason, (fault, r)


def test_pose_jump_bound_grows_with_time():
    # 2 m in 0.1 s is a jump; 2 m in 2 s at 1.5 m/s is within reach
    assert check_odom(odom(x=3.0)).reason == "pose_jump"
    assert check_odom(odom(x=3.0), last_pose(t=NOW - 2.0)) is None


@pytest.mark.parametrize(
    "fault, msg, reason",
    [
        ("scan_nan", _mod(scan(), ["ranges"], [math.nan] * 360), "invalid_ranges"),
        ("scan_neg_inf", _mod(scan(), ["ranges"], [-math.inf] * 360), "invalid_ranges"),
        ("scan_negative", _mod(scan(), ["ranges"], [-1.0] * 360), "invalid_ranges"),
        ("scan_increment_zero", _mod(scan(), ["angle_increment"], 0.0), "bad_geometry"),
        ("scan_increment_nan", _mod(scan(), ["angle_increment"], math.nan), "non_finite"),
        ("scan_range_max_below_min", _mod(scan(), ["range_max"], 0.1), "bad_geometry"),
        ("scan_empty", _mod(scan(), ["ranges"], []), "no_ranges"),
        ("scan_angles_mismatch", _mod(scan(), ["angle_max"], 0.0), "beam_count_mismatch"),
        ("scan_future", scan(t_ns=NOW_NS + 3600 * 10**9), "stamp_future"),
        ("scan_too_many", scan(n=100_000), "too_many_beams"),
    ],
)
def test_scan_faults_are_refused(fault, msg, reason):
    r = check_scan(msg)
    assert r is not None and r.reason == reason, (fault, r)


def test_scan_stamp_backwards_and_partial_nan():
    assert check_scan(scan(), last_s=NOW + 0.1).reason == "stamp_backwards"
    rng = np.full(360, 5.0)
    rng[::3] = np.nan  # a third of the beams: REP 117 says no information there, the scan is usable
    assert check_scan(_mod(scan(), ["ranges"], list(rng))) is None


def test_huge_scan_is_refused_before_any_work():
    m = ns(scan(n=100_000))
    m.ranges = _Untouchable(100_000)  # only its length may be read
    t0 = time.perf_counter()
    r = wire.check_scan(m, NOW, -math.inf, LIM)
    assert r.reason == "too_many_beams" and time.perf_counter() - t0 < 0.01


class _Untouchable:
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        raise AssertionError("the ranges of a refused scan were read")

    def __array__(self, *a, **k):
        raise AssertionError("the ranges of a refused scan were read")


@pytest.mark.parametrize(
    "fault, msg, reason",
    [
        ("imu_quat_zero", _mod(imu(), ["orientation"], ZERO_Q), "quat_nonunit"),
        ("imu_nan_rate", _mod(imu(), ["angular_velocity", "z"], math.inf), "non_finite"),
        ("imu_future", imu(t_ns=NOW_NS + 3600 * 10**9), "stamp_future"),
    ],
)
def test_imu_faults_are_refused(fault, msg, reason):
    r = wire.check_imu(ns(msg), NOW, -math.inf, LIM)
    assert r is not None and r.reason == reason, (fault, r)


@pytest.mark.parametrize(
    "fault, msg, reason",
    [
        ("joints_no_hitch", joints(names=("steering",), pos=(0.0,)), "no_hitch"),
        ("joints_length_mismatch", joints(pos=(0.1,)), "length_mismatch"),
        ("joints_nan_hitch", joints(pos=(math.nan, 0.0)), "non_finite"),
        ("joints_hitch_beyond_travel", joints(pos=(3.0, 0.0)), "out_of_range"),
    ],
)
def test_joint_faults_are_refused(fault, msg, reason):
    r = wire.check_joints(ns(msg), NOW, -math.inf, LIM, "hitch", "steering", 1.4)
    assert r is not None and r.reason == reason, (fault, r)


def test_gate_counts_logs_once_and_ages_never_negative():
    lines: list[str] = []
    g = wire.WireGate(wire.WireLimits(log_every_s=60.0), lines.append)
    for _ in range(5):
        g.refuse("scan", "/scan", wire.Refusal("invalid_ranges", "100 % NaN"))
    assert g.refused == {"/scan": {"invalid_ranges": 5}} and len(lines) == 1 and "invalid_ranges" in lines[0]
    assert g.fault("scan").reason == "invalid_ranges"
    g.accept("scan", "/scan", NOW + 0.2)  # a little ahead (within future_s): age 0, not negative
    assert g.fault("scan") is None and g.age_s("scan", NOW) == 0.0
    assert g.age_s("pose", NOW) == math.inf
    s = g.summary()
    assert s["refused_total"] == 5 and s["accepted"] == {"/scan": 1}


# ------------------------------------------------------------------------------------- REP 117
def _scan_obj(ranges) -> Scan:
    n = len(ranges)
    return Scan(0.0, -0.5 * math.pi, math.pi / max(n - 1, 1), 0.3, 10.0, np.asarray(ranges, float), (0.0, 0.0, 0.0))


def test_scan_to_world_by_rep117():
    from nav.perception import scan_to_world

    sc = _scan_obj([5.0, math.nan, -math.inf, math.inf, 12.0, 0.1, -1.0])
    _, _, free, hits = scan_to_world(sc)
    # a return clears up to it, +inf up to range_max; NaN, -inf and out-of-range clear nothing
    assert list(free) == [5.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    # the return and the too-close point (at range_min) are occupied; nothing else
    assert len(hits) == 2 and np.isclose(np.hypot(*hits[1]), 0.3)


def test_nan_beams_never_clear_a_seen_obstacle():
    from nav.perception import Perception
    from twin.params import system_params

    params = system_params("platform_trolley", 5.0)
    per = Perception(params)
    state = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    n = 181
    good = np.full(n, np.inf)
    good[85:96] = 4.0  # an obstacle 4 m ahead
    for _ in range(4):
        per.update(_scan_obj(good), state)
    occupied = per.map.confirmed().sum()
    assert occupied > 0
    blind = np.full(n, np.nan)  # a dusty LiDAR: no information anywhere
    for _ in range(20):
        per.update(_scan_obj(blind), state)
    assert per.map.confirmed().sum() == occupied  # nothing cleared
    assert per.n_valid > 0  # the obstacle is still before the MPC (map memory)


# ------------------------------------------------------------------------------------- Ros2IO
class _Pub:
    def __init__(self, topic: str) -> None:
        self.topic, self.sent = topic, []

    def publish(self, m) -> None:
        self.sent.append(m)

    def matched(self) -> bool:
        return True

    def flush(self, timeout_s: float) -> None:
        pass


class _Node:
    """ros2wire.dds.Node's surface for Ros2IO; ``queue`` holds (topic, msg) delivered on spin."""

    domain = 0

    def __init__(self, name: str) -> None:
        self.cbs: dict[str, Any] = {}
        self.queue: list[tuple[str, Any]] = []
        self.pubs: dict[str, _Pub] = {}

    def subscription(self, topic, type_name, cb, qos=None) -> None:
        self.cbs[topic] = cb

    def publisher(self, topic, type_name, qos=None) -> _Pub:
        self.pubs[topic] = _Pub(topic)
        return self.pubs[topic]

    def spin_once(self, timeout_s: float) -> None:
        if not self.queue:
            time.sleep(min(timeout_s, 0.01))
        while self.queue:
            topic, m = self.queue.pop(0)
            self.cbs[topic](ns(m))

    def close(self) -> None:
        pass


@pytest.fixture
def io(monkeypatch):
    import ros2wire.dds
    from ros2edge.ros2_io import Ros2Config, Ros2IO
    from twin.params import system_params

    monkeypatch.setattr(ros2wire.dds, "Node", _Node)
    lines: list[str] = []
    rio = Ros2IO(system_params("platform_trolley", 5.0), Ros2Config(lost_s=2.0), log=lines.append)
    rio.lines = lines
    return rio


def _period(io, t_ns, **faults):
    q = io.node.queue
    q.append(("/scan", faults.get("scan", scan(t_ns))))
    q.append(("/hitch/imu", faults.get("imu", imu(t_ns))))
    q.append(("/joint_states", faults.get("joints", joints(t_ns))))
    q.append(("/tf", msgs.tf_msg([msgs.transform_stamped(t_ns, "base_link", "laser", 0.3, 0.0, 0.0)])))
    q.append(("/odom", faults.get("odom", odom(t_ns))))


def test_ros2io_refuses_and_never_blocks_on_backwards_odom(io):
    t = time.time_ns()
    _period(io, t)
    io.reset()
    assert io.faults() == {} and all(a >= 0.0 for a in io.ages_s().values())
    # odom stamps jump 2 s back: refused, and send returns at once (it waited 3 s for a newer stamp)
    _period(io, t + 10**8, odom=odom(t - 2 * 10**9))
    t0 = time.monotonic()
    io.send(Command(0.0, 0.5, 0.0))
    assert time.monotonic() - t0 < 0.1
    # no /odom at all: send returns after 1.5 periods of robot time, before robot_lost (2 s here)
    t0 = time.monotonic()
    io.send(Command(0.0, 0.5, 0.0))
    assert 0.05 < time.monotonic() - t0 < 0.5
    assert io.faults()["pose"].reason == "stamp_backwards"
    assert io.wire_summary()["refused"]["/odom"] == {"stamp_backwards": 1}
    assert any("refused /odom: stamp_backwards" in line for line in io.lines)


def test_ros2io_never_half_uses_a_message(io):
    t = time.time_ns()
    _period(io, t)
    obs0 = io.reset()
    # joint states without the hitch: refused, the last good hitch angle stays; a NaN IMU before
    # the period's good one: refused, the good one taken
    _period(io, t + 10**8, joints=joints(t + 10**8, names=("steering",), pos=(0.3,)))
    io.node.queue.insert(1, ("/hitch/imu", _mod(imu(t + 10**8), ["angular_velocity", "z"], math.nan)))
    obs = io.send(Command(0.0, 0.5, 0.0))
    assert obs.hitch_angle_rad == pytest.approx(obs0.hitch_angle_rad)
    assert np.isfinite(obs.state).all() and set(io.faults()) == {"joint_states"}
    # a scan stamped 1 h ahead is refused and cannot make the scan look fresh later
    _period(io, t + 2 * 10**8, scan=scan(t + 3600 * 10**9))
    io.send(Command(0.0, 0.5, 0.0))
    assert io.faults()["scan"].reason == "stamp_future"
    time.sleep(0.5)  # the newest good scan was stamped 0.1 s after t
    assert io.ages_s()["scan"] > 0.25


# ------------------------------------------------------------------------------------- driver
class _StubIO:
    """ros2edge.wallclock.LiveIO's surface, with ages and refusals set by the test."""

    params = None
    uses_clock = False
    lost_after_s = stopped_after_s = None

    def __init__(self) -> None:
        self.ages = {"pose": 0.0, "scan": 0.0, "hitch": 0.0, "joint_states": 0.0}
        self.bad: dict[str, wire.Refusal] = {}
        self.sent: list[Command] = []
        self.n_commands = 0

    def poll(self) -> None:
        pass

    def wire_summary(self):
        return {}

    def now_s(self) -> float:
        return 0.0

    def robot_now_s(self) -> float:
        return time.time()

    def ages_s(self):
        return dict(self.ages)

    def faults(self):
        return dict(self.bad)

    def reset(self):
        return None

    def send(self, cmd):
        self.sent.append(cmd)

    def publish(self, cmd):
        self.sent.append(cmd)


def test_wallclock_brakes_on_stale_or_refused_and_ends_naming_the_input():
    from ros2edge.wallclock import WallClockConfig, WallClockIO

    stub = _StubIO()
    lines: list[str] = []
    w = WallClockIO(stub, WallClockConfig(fail_after_s=0.2), log=lines.append)
    w.send(Command(0.0, 0.8, 0.1))
    assert stub.sent[-1].v_m_s == 0.8
    stub.ages["hitch"] = 0.4  # a silent hitch IMU
    w.send(Command(0.1, 0.8, 0.1))
    assert stub.sent[-1].v_m_s == 0.0 and "hitch 0.40 s old" in lines[-1]
    stub.ages["hitch"] = 0.0
    w.send(Command(0.2, 0.8, 0.1))
    assert stub.sent[-1].v_m_s == 0.8 and "resuming" in lines[-1]
    stub.bad["scan"] = wire.Refusal("invalid_ranges", "100 % NaN")
    w.send(Command(0.3, 0.8, 0.1))
    assert stub.sent[-1].v_m_s == 0.0
    time.sleep(0.25)
    with pytest.raises(wire.InputFault) as exc:
        w.send(Command(0.4, 0.8, 0.1))
    assert exc.value.failure_reason == "bad_scan" and "invalid_ranges" in str(exc.value)
    assert stub.sent[-1].v_m_s == 0.0
    ex = w.result_extras()["wallclock"]
    assert ex["end_reason"] == "bad_scan" and ex["stale_episodes"][0]["what"] == ["hitch"]


# ------------------------------------------------------------------------------------- replay
def test_replay_refuses_non_finite_steps(tmp_path):
    from test_io import _arc_dataset

    from nav.io.replay import ReplayIO

    _arc_dataset(tmp_path / "log.h5", n=10)
    rio = ReplayIO(tmp_path / "log.h5")
    rio.traj.state[3, 0] = np.nan  # a corrupt step in memory (the file reader refuses NaN itself)
    obs = [rio.reset()] + [rio.send(Command(0.0, 0.0, 0.0)) for _ in range(4)]
    assert all(np.isfinite(o.state).all() for o in obs)
    assert obs[3].t_s == pytest.approx(0.3) and np.array_equal(obs[3].state, obs[2].state)  # the last good one
    assert obs[4].state[0] != obs[2].state[0]  # good steps again
    assert rio.result_extras()["wire"]["refused"] == {"log": {"non_finite": 1}}


# ------------------------------------------------------------------------------------- twin serve
def _server():
    from ros2edge.serve import ServeOptions, TwinServer
    from twin.params import system_params

    s = TwinServer.__new__(TwinServer)
    s.opt = ServeOptions(quiet=True)
    s.params = system_params("platform_trolley", 5.0)
    s.topics = SimpleNamespace(twist_angular="yaw_rate")
    s.cmd, s.cmd_t_s, s._pending, s.n_commands = (0.0, 0.0), None, 0, 0
    s.command_log, s.commands_refused, s.commands_clamped, s._refusal_logged = [], {}, 0, {}
    s.twin = SimpleNamespace(time_s=0.0)
    return s


def test_twin_serve_counts_refused_commands_and_logs_the_clamped_one():
    s = _server()
    now = time.time_ns()
    s._on_ackermann(ns(msgs.ackermann_msg(now, FR, math.nan, 0.0)))
    s._on_ackermann(ns(msgs.ackermann_msg(now - 3600 * 10**9, FR, 0.5, 0.0)))  # 1 h old
    s._on_twist(ns({"linear": {"x": 0.5, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": math.inf}}))
    assert s.commands_refused == {"non_finite": 2, "stale_stamp": 1} and s.n_commands == 0 and s.cmd == (0.0, 0.0)
    s._on_ackermann(ns(msgs.ackermann_msg(now, FR, 100.0, 10.0)))
    vmax, dmax = s.params.max_speed_m_s, s.params.max_steer_rad
    assert s.cmd == (vmax, dmax) and s.command_log[-1][1:] == [round(vmax, 5), round(dmax, 5)]
    assert s.commands_clamped == 1


def test_inf_yaw_rate_never_steers():
    from ros2wire.robot import command_from_twist

    for wz in (math.inf, -math.inf, math.nan):
        with pytest.raises(ValueError, match="non-finite"):
            command_from_twist(0.5, wz, 0.5, "yaw_rate", 0.0)
    with pytest.raises(ValueError):
        command_from_twist(math.nan, 0.1, 0.5, "steering_angle", 0.0)
