"""Perception's deskew: a LiDAR sweep taken while the robot drives and turns, each beam cast from the
pose at its own capture time, is put back where the beams were seen (nav.perception.scan_to_world
with the twist from the pose history), so a static wall stays on its line and is never tracked as a
walker, while a walker's velocity is still measured."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_planner_geometry import nav_test_params

from nav.io.twin_io import TwinIO
from nav.io.types import Command, Scan
from nav.perception import Perception, PerceptionConfig, scan_to_world
from nav.perception.perception import lidar_twist
from ros2edge.ros2_io import Ros2IO
from twin.config import TwinConfig
from twin.latency import ErrorSources
from twin.state import IPSI, IX, IY, IZETA, STATE_DIM

N_BEAMS = 360
SWEEP_S = 0.1  # the robot's OS0 at 10 Hz (twin.latency.ErrorSources.robot())
INC_S = SWEEP_S / (N_BEAMS - 1)  # Scan convention: the sweep lasts (n - 1) increments
SCAN_DT_S = 0.1
FINE_DT_S = 1e-4  # the trajectory's integration step
LIDAR_AHEAD_M = 0.3  # LiDAR ahead of the rear axle (as tests/test_perception.py)


class Motion:
    """A LiDAR trajectory integrated finely from ``pose0`` with speed ``v`` along its heading and yaw
    rate ``w(t)``; ``mirror`` flips the turn (the world mirrored about the start heading)."""

    def __init__(self, pose0, v, w, t_end_s):
        t = np.arange(0.0, t_end_s + 2 * FINE_DT_S, FINE_DT_S)
        yaw = pose0[2] + np.concatenate([[0.0], np.cumsum(0.5 * (w(t[1:]) + w(t[:-1])) * FINE_DT_S)])
        mid = 0.5 * (yaw[1:] + yaw[:-1])
        x = pose0[0] + np.concatenate([[0.0], np.cumsum(v * np.cos(mid) * FINE_DT_S)])
        y = pose0[1] + np.concatenate([[0.0], np.cumsum(v * np.sin(mid) * FINE_DT_S)])
        self.t, self.x, self.y, self.yaw = t, x, y, yaw

    def pose(self, t_s):
        return tuple(np.interp(t_s, self.t, c) for c in (self.x, self.y, self.yaw))


def _ray_segment(o, d, a, b):
    """Per-beam range from origins ``o`` (B, 2) along ``d`` (B, 2) to segment a-b."""
    e = np.asarray(b, float) - np.asarray(a, float)
    den = d[:, 0] * (-e[1]) + d[:, 1] * e[0]
    rhs = np.asarray(a, float) - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rhs[:, 0] * (-e[1]) + rhs[:, 1] * e[0]) / den
        u = (d[:, 0] * rhs[:, 1] - d[:, 1] * rhs[:, 0]) / den
    return np.where((np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf)


def _ray_circle(o, d, c, r):
    oc = o - c
    b = np.sum(d * oc, axis=1)
    disc = b * b - (np.sum(oc * oc, axis=1) - r * r)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def sweep(motion, t_end, segments=(), walkers=(), range_max=8.0):
    """A scan stamped at the end of its sweep: beam i cast at ``t_end - (n - 1 - i) INC_S`` from the
    LiDAR pose then, against the segments and the walkers (``(p0, vel, r)``) where they are then."""
    i = np.arange(N_BEAMS)
    tb = t_end - (N_BEAMS - 1 - i) * INC_S
    x, y, yaw = (np.asarray(c) for c in motion.pose(tb))
    ang = -math.pi + 2 * math.pi * i / N_BEAMS
    o = np.stack([x, y], axis=1)
    d = np.stack([np.cos(yaw + ang), np.sin(yaw + ang)], axis=1)
    rng = np.full(N_BEAMS, np.inf)
    for a, b in segments:
        rng = np.minimum(rng, _ray_segment(o, d, a, b))
    for p0, vel, r in walkers:
        c = np.asarray(p0, float)[None] + tb[:, None] * np.asarray(vel, float)[None]
        rng = np.minimum(rng, _ray_circle(o, d, c, r))
    rng[rng > range_max] = np.inf
    return Scan(
        t_s=float(t_end),
        angle_min_rad=-math.pi,
        angle_increment_rad=2 * math.pi / N_BEAMS,
        range_min_m=0.1,
        range_max_m=range_max,
        ranges=rng,
        lidar_pose=tuple(float(c) for c in motion.pose(t_end)),
        time_increment_s=INC_S,
        scan_time_s=SCAN_DT_S,
    )


def line_distance(pts, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    return np.abs((pts - a) @ n)


def world(rot_rad, shift, mirror):
    """A map of the local scene into a rotated, shifted and (optionally) mirrored world: points, yaws."""
    c, s = math.cos(rot_rad), math.sin(rot_rad)
    m = -1.0 if mirror else 1.0

    def point(p):
        x, y = p[0], m * p[1]
        return (shift[0] + c * x - s * y, shift[1] + s * x + c * y)

    def yaw(a):
        return rot_rad + m * a

    return point, yaw, m


@pytest.mark.parametrize(
    "rot_rad, shift, mirror", [(0.0, (0.0, 0.0), False), (2.3, (-7.0, 11.0), False), (-0.9, (4.0, -3.0), True)]
)
def test_deskewed_wall_stays_on_its_line(rot_rad, shift, mirror):
    """A straight wall 2 m to the right, swept while turning left at 0.5 rad/s and driving at 0.5 m/s:
    the raw points lie up to ~20 cm off the wall, the deskewed ones within 2 cm (the same in a rotated
    and in a mirrored world, where the turn is to the right)."""
    point, yaw, m = world(rot_rad, shift, mirror)
    x0, y0 = point((0.0, 0.0))
    motion = Motion((x0, y0, yaw(0.0)), 0.5, lambda t: m * 0.5 + 0.0 * t, 1.0)
    wall = (point((-10.0, -2.0)), point((10.0, -2.0)))
    t_end = 0.5
    scan = sweep(motion, t_end, segments=[wall], range_max=5.0)
    twist = lidar_twist(motion.pose(t_end - SCAN_DT_S), scan.lidar_pose, SCAN_DT_S)
    assert twist == pytest.approx((0.5, 0.0, m * 0.5), abs=0.01)  # the LiDAR's own frame: v ahead, w
    raw = scan_to_world(scan)[3]
    fixed = scan_to_world(scan, twist)[3]
    assert len(raw) == len(fixed) > 50
    # turning away from the wall (mirrored) it is seen by the sweep's late beams: less raw error
    assert (0.06 if mirror else 0.12) < line_distance(raw, *wall).max() < 0.3
    assert line_distance(fixed, *wall).max() < 0.02


def test_instantaneous_scan_is_not_deskewed():
    """time_increment 0 (the twin's ideal LiDAR): the same points as without a twist, bit for bit."""
    motion = Motion((1.0, 2.0, 0.3), 0.5, lambda t: 0.5 + 0.0 * t, 1.0)
    scan = sweep(motion, 0.5, segments=[((-10.0, -1.0), (10.0, -1.0))])
    ideal = Scan(**{**scan.__dict__, "time_increment_s": 0.0})
    a, b = scan_to_world(ideal), scan_to_world(ideal, (0.5, 0.0, 0.5))
    for u, v in zip(a, b, strict=True):
        np.testing.assert_array_equal(u, v)


def _state(pose):
    """The rear-axle state under a LiDAR pose (LiDAR LIDAR_AHEAD_M ahead, trailer straight behind)."""
    s = np.zeros(STATE_DIM)
    s[IX] = pose[0] - LIDAR_AHEAD_M * math.cos(pose[2])
    s[IY] = pose[1] - LIDAR_AHEAD_M * math.sin(pose[2])
    s[IPSI] = s[IZETA] = pose[2]
    return s


def _run(deskew, walkers=()):
    """20 scans of a 0.8 m wall fragment 3.5 m to the right while driving at 0.5 m/s with a yaw rate
    that swings between -0.2 and 0.7 rad/s; per scan, the circles and their velocities."""
    per = Perception(nav_test_params(), PerceptionConfig(deskew=deskew))
    motion = Motion((0.0, 0.0, 0.0), 0.5, lambda t: 0.25 + 0.45 * np.sin(2 * math.pi * t / 1.3), 2.5)
    fragment = ((1.5, -3.5), (2.3, -3.5))
    out = []
    for k in range(1, 21):
        scan = sweep(motion, k * SCAN_DT_S, segments=[fragment], walkers=walkers)
        per.update(scan, _state(scan.lidar_pose))
        out.append((scan.t_s, per.circles.copy(), per.circle_velocities.copy()))
    return out


def _near(circles, p, d=0.6):
    return np.hypot(circles[:, 0] - p[0], circles[:, 1] - p[1]) < d


def test_static_fragment_never_moves_while_turning():
    """The fragment's circles report velocity 0 on every one of the 20 scans with the deskew; without
    it the misplacement that changes from scan to scan makes a walker of it."""
    centre = (1.9, -3.5)
    for _, circles, vel in _run(True):
        mine = _near(circles, centre)
        assert mine.any()
        assert np.all(vel[mine] == 0.0)
    raw_speed = max(float(np.hypot(*v[_near(c, centre)].T).max(initial=0.0)) for _, c, v in _run(False))
    assert raw_speed > 0.25


def test_walker_velocity_still_measured():
    """A walker at 0.78 m/s beside the fragment: its circle's velocity within 0.1 m/s of the truth on
    the last five scans (the track confirmed), the fragment still static."""
    p0, vel = np.array([3.0, 3.5]), np.array([0.6, -0.5])
    runs = _run(True, walkers=[(p0, vel, 0.25)])
    for t_s, circles, v in runs[-5:]:
        mine = _near(circles, p0 + t_s * vel)
        assert mine.any()
        assert np.abs(v[mine] - vel).max() < 0.1
        assert np.all(v[_near(circles, (1.9, -3.5))] == 0.0)


def test_twin_adapter_fills_the_sweep():
    """The twin's scans carry its sweep as time_increment (the robot's 0.1 s over the beams), the
    ideal twin's none: those are never deskewed."""
    for errors, inc in ((ErrorSources.robot(), 0.1), (ErrorSources(), 0.0)):
        io = TwinIO(TwinConfig(trailer="suitcase", errors=errors, seed=1))
        try:
            scan = io.reset().scan
            for _ in range(3):  # the next scan within a LiDAR period
                scan = scan if scan is not None else io.send(Command(t_s=0.0, v_m_s=0.0, delta_rad=0.0)).scan
            assert scan is not None
            assert scan.time_increment_s * len(scan.ranges) == pytest.approx(inc)
            assert scan.scan_time_s == pytest.approx(0.1)  # 10 Hz
        finally:
            io.close()


def _laser_scan(sec, time_increment, n=360):
    stamp = SimpleNamespace(sec=sec, nanosec=0)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=stamp, frame_id="laser"),
        angle_min=-math.pi,
        angle_increment=2 * math.pi / n,
        time_increment=time_increment,
        scan_time=0.1,
        range_min=0.1,
        range_max=10.0,
        ranges=[2.0] * n,
    )


def test_ros2_adapter_moves_the_first_beam_stamp_to_the_end_of_the_sweep():
    """A LaserScan stamped at its first beam with 0.1 s over 360 beams becomes a Scan stamped at its
    last beam, (n - 1) increments later; without a usable increment the stamp stays and nothing is
    deskewed."""
    me = SimpleNamespace(_laser=(0.2, 0.0, 0.0))
    scan = Ros2IO._scan_obs(me, _laser_scan(10, 0.1 / 359), 1.0, 2.0, 0.0, 4.0)  # type: ignore[arg-type]
    assert scan.t_s == pytest.approx(6.1)
    assert scan.time_increment_s == pytest.approx(0.1 / 359)
    assert scan.scan_time_s == pytest.approx(0.1)
    assert scan.lidar_pose == pytest.approx((1.2, 2.0, 0.0))
    for bad in (0.0, -0.1 / 359, math.nan):
        scan = Ros2IO._scan_obs(me, _laser_scan(10, bad), 1.0, 2.0, 0.0, 4.0)  # type: ignore[arg-type]
        assert scan.t_s == pytest.approx(6.0)
        assert scan.time_increment_s == 0.0
