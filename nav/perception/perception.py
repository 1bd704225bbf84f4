"""Perception (paper Sec. III(a)): LiDAR scan -> world points -> own returns removed -> rolling
occupancy grid -> DBSCAN clusters -> enclosing circles for the MPC's obstacle constraints (eq. 9-10).

The circles are rebuilt from scratch every cycle from the current scan (plus confirmed grid cells
close to the vehicle), so a moving obstacle is re-clustered where it now is. Compact clusters are
also tracked over time (nav.perception.tracking, a constant-velocity Kalman filter each), and every
circle carries a velocity estimate (zero for static obstacles) from which the MPC predicts its
position at each stage of its horizon.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from nav.perception.clusters import cluster_circles, cluster_points
from nav.perception.config import PerceptionConfig
from nav.perception.grid import OccupancyGrid
from nav.perception.occupancy import RollingLogOddsMap
from nav.perception.tracking import ConstantVelocityTracker, TrackerConfig
from twin import geometry
from twin.params import SystemParams
from twin.state import IX, IY

# the previous scan's pose gives the sweep's twist only if it is at most this many sweeps old (a
# scan or two dropped); older, the motion since is no longer one constant twist: no deskew
DESKEW_MAX_GAP_SWEEPS = 3.0


def tracker_config(cfg: PerceptionConfig, dt_s: float) -> TrackerConfig:
    """The obstacle tracker's settings from the perception config's ``track_*`` fields."""
    return TrackerConfig(
        dt_s=dt_s,
        accel_psd_m2_s3=cfg.track_accel_psd_m2_s3,
        meas_std_m=cfg.track_meas_std_m,
        gate_m=cfg.track_gate_m,
        confirm_hits=cfg.track_confirm_hits,
        max_misses=cfg.track_max_misses,
        min_speed_m_s=cfg.track_min_speed_m_s,
        max_speed_m_s=cfg.track_max_speed_m_s,
    )


class ScanLike(Protocol):
    """What perception reads from a scan (``twin.sim.LaserScan`` has these fields)."""

    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges: np.ndarray
    lidar_pose: tuple[float, float, float]


def beam_classes(scan: ScanLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(hit, too_close, no_return)`` masks (B,) of a scan's beams by REP 117: a finite range in
    [range_min, range_max] is a return; -inf an object closer than range_min; +inf no return within
    range_max. Everything else (NaN, finite out of range, negative) carries no information."""
    ranges = np.asarray(scan.ranges, dtype=float)
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(ranges) & (ranges >= scan.range_min_m) & (ranges <= scan.range_max_m)
    return hit, np.isneginf(ranges), np.isposinf(ranges)


def beam_time_offsets(scan: ScanLike) -> np.ndarray:
    """``(B,)`` capture time of each beam relative to the scan's stamp ``t_s`` (seconds, <= 0).

    The project's convention (:class:`nav.io.types.Scan`): ``t_s`` and ``lidar_pose`` are the end of
    the sweep (the last beam's time); beam ``i`` was captured ``(B - 1 - i) * time_increment_s``
    earlier. A scan without ``time_increment_s`` (or 0) is instantaneous: all offsets 0."""
    n = len(scan.ranges)
    inc = float(getattr(scan, "time_increment_s", 0.0) or 0.0)
    return -inc * (n - 1 - np.arange(n, dtype=float))


def _se2_v(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sin a / a, (1 - cos a) / a)``: SE(2)'s left Jacobian ``V(a) = [[A, -B], [B, A]]`` (safe at 0)."""
    return np.sinc(a / np.pi), 0.5 * a * np.sinc(a / (2.0 * np.pi)) ** 2


def lidar_twist(
    prev_pose: tuple[float, float, float], pose: tuple[float, float, float], dt_s: float
) -> tuple[float, float, float]:
    """The constant body-frame twist ``(v_x, v_y, omega)`` (m/s, rad/s, in the LiDAR's own frame) that
    moves the LiDAR from ``prev_pose`` to ``pose`` (world (x, y, yaw)) in ``dt_s`` (SE(2) log)."""
    px, py, pyaw = (float(v) for v in prev_pose)
    x, y, yaw = (float(v) for v in pose)
    c, s = np.cos(pyaw), np.sin(pyaw)
    dx, dy = c * (x - px) + s * (y - py), -s * (x - px) + c * (y - py)
    th = float(np.remainder(yaw - pyaw + np.pi, 2.0 * np.pi) - np.pi)
    a, b = _se2_v(np.array(th))
    den = float(a * a + b * b)
    rho_x, rho_y = (float(a) * dx + float(b) * dy) / den, (-float(b) * dx + float(a) * dy) / den
    return rho_x / dt_s, rho_y / dt_s, th / dt_s


def beam_poses(scan: ScanLike, twist: tuple[float, float, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """``(origins (B, 2), yaws (B,))`` of the LiDAR at each beam's capture time, moved back from the
    end-of-sweep pose ``scan.lidar_pose`` by the constant body-frame ``twist`` over
    :func:`beam_time_offsets` (SE(2) exp). ``twist=None``: every beam from the end pose."""
    x, y, yaw = (float(v) for v in scan.lidar_pose)
    n = len(scan.ranges)
    if twist is None:
        return np.tile([x, y], (n, 1)), np.full(n, yaw)
    tau = beam_time_offsets(scan)
    vx, vy, w = (float(v) for v in twist)
    a = w * tau  # the rotation from the end of the sweep back to the beam (<= 0 turning left)
    ca, sa = _se2_v(a)
    tx = ca * vx * tau - sa * vy * tau  # V(a) (v tau), in the end-of-sweep LiDAR frame
    ty = sa * vx * tau + ca * vy * tau
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([x + c * tx - s * ty, y + s * tx + c * ty], axis=1), yaw + a


def scan_to_world(
    scan: ScanLike, twist: tuple[float, float, float] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(sensor_xy (2,), beam_dirs (B, 2), free_m (B,), hits_xy (H, 2))`` of a scan in world.

    REP 117 (:func:`beam_classes`): free space is cleared only along a beam with a return (up to
    it) or an explicit ``+inf`` (up to ``range_max_m``); ``-inf`` (too close) is an occupied point
    at ``range_min_m`` and clears nothing; NaN and finite ranges outside [range_min, range_max]
    carry no information (no free space, no point). ``hits_xy`` holds the returns, then the
    too-close points, in beam order within each.

    Deskew: with the LiDAR's body-frame ``twist`` (:func:`lidar_twist`; None = every beam left the
    end-of-sweep pose) each beam is cast from the pose at its capture time (:func:`beam_poses`), so
    its end point is where it was seen; the free-space rays then run from the end-of-sweep sensor
    position to those end points (``sensor_xy`` is ``scan.lidar_pose``'s position)."""
    ranges = np.asarray(scan.ranges, dtype=float)
    x, y, yaw = (float(v) for v in scan.lidar_pose)
    hit, close, no_return = beam_classes(scan)
    free_m = np.where(hit, ranges, np.where(no_return, scan.range_max_m, 0.0))
    sensor = np.array([x, y])
    if twist is None or not np.any(beam_time_offsets(scan)):
        ang = yaw + scan.angle_min_rad + scan.angle_increment_rad * np.arange(len(ranges))  # this order: bit-identical
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        hits = np.vstack([sensor + ranges[hit, None] * dirs[hit], sensor + float(scan.range_min_m) * dirs[close]])
        return sensor, dirs, free_m, hits
    origins, yaws = beam_poses(scan, twist)
    ang = yaws + scan.angle_min_rad + scan.angle_increment_rad * np.arange(len(ranges))
    own_dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    ends = origins + np.where(close, float(scan.range_min_m), free_m)[:, None] * own_dirs
    hits = np.vstack([ends[hit], ends[close]])
    vec = ends - sensor
    length = np.hypot(vec[:, 0], vec[:, 1])
    ok = (free_m > 0) & (length > 1e-9)
    dirs = np.where(ok[:, None], vec / np.where(ok, length, 1.0)[:, None], own_dirs)
    return sensor, dirs, np.where(ok, length, 0.0), hits


class Perception:
    """Stateful scan processor; one instance per run."""

    def __init__(
        self,
        params: SystemParams,
        cfg: PerceptionConfig | None = None,
        n_slots: int | None = None,
        pad_offset_m: float | None = None,
    ) -> None:
        """``n_slots`` / ``pad_offset_m``: the MPC's obstacle slots (``MPCConfig.M``,
        ``MPCConfig.dummy_offset_m``; None = that config's defaults), their one owner.
        ``cfg``: None = ``PerceptionConfig()``."""
        cfg = PerceptionConfig() if cfg is None else cfg
        if n_slots is None or pad_offset_m is None:
            from nav.mpc.config import MPCConfig  # lazy: the nav.mpc package imports CasADi

            n_slots = MPCConfig.M if n_slots is None else n_slots
            pad_offset_m = MPCConfig.dummy_offset_m if pad_offset_m is None else pad_offset_m
        if int(n_slots) != n_slots or n_slots < 1:
            raise ValueError(f"Perception: n_slots must be an integer >= 1, got {n_slots}")
        self.params = params
        self.cfg = cfg
        self.n_slots = int(n_slots)
        self.pad_offset_m = float(pad_offset_m)
        self.map = RollingLogOddsMap(cfg)
        self._obstacles = np.zeros((0, 3))
        self.n_valid = 0
        self.points_xy = np.zeros((0, 2))  # last points that were clustered (for logging/plots)
        self.labels = np.zeros(0, dtype=int)
        self.circles = np.zeros((0, 3))  # every circle of the last cycle, unsorted, unpadded
        self.circle_velocities = np.zeros((0, 2))  # their velocity estimates (m/s)
        self.velocities = np.zeros((self.n_slots, 2))  # of the returned circles, same order
        self.tracker = ConstantVelocityTracker(tracker_config(cfg, float(params.control_dt_s)))
        self._last_scan_t: float | None = None
        self._last_pose: tuple[float, float, float, float] | None = None  # (t_s, x, y, yaw) of the last scan

    def reset(self) -> None:
        Perception.__init__(self, self.params, self.cfg, self.n_slots, self.pad_offset_m)

    def update(self, scan: ScanLike | None, state) -> np.ndarray:
        """Process one scan at the measured state ``(5,)``; returns ``(n_slots, 3)`` circles
        ``[x, y, r]`` nearest first, padded with far dummies of radius 0 (``self.n_valid`` real).

        ``scan=None`` (no new scan this tick) re-sorts and returns the previous circles."""
        s = np.asarray(state, dtype=float)
        self.map.follow(s[[IX, IY]])
        if scan is not None:
            self._integrate(scan, s)
        return self._nearest(s)

    def grid(self) -> OccupancyGrid:
        """Static occupancy map for the planner (confirmed cells of the rolling window)."""
        return self.map.grid()

    # ---------------------------------------------------------------------------------------------
    def _integrate(self, scan: ScanLike, s: np.ndarray) -> None:
        cfg = self.cfg
        twist, skewed = self._sweep_twist(scan)
        sensor, dirs, free_m, hits = scan_to_world(scan, twist)
        own = geometry.points_in_system(hits, s, self.params, cfg.own_margin_m)
        # Own returns are neither obstacles nor free-space evidence beyond them: shorten those beams.
        hits = hits[~own]
        self.map.integrate(sensor, dirs, _own_beams_blocked(free_m, scan, own), hits)

        near = hits[np.sum((hits - sensor) ** 2, axis=1) <= cfg.cluster_range_m**2]
        memory = self.map.confirmed_cells_near(s[[IX, IY]], cfg.memory_radius_m)
        if len(memory):
            memory = memory[~geometry.points_in_system(memory, s, self.params, cfg.own_margin_m)]
        pts = np.vstack([near, memory]) if len(memory) else near
        from_scan = np.arange(len(pts)) < len(near)
        if len(pts):
            # one point per grid cell keeps DBSCAN cost bounded however dense the scan is
            ij = np.floor(pts / cfg.resolution_m).astype(np.int64)
            _, first = np.unique(ij[:, 0] * (1 << 32) + ij[:, 1], return_index=True)
            keep = np.sort(first)
            pts, from_scan = pts[keep], from_scan[keep]
        self.points_xy = pts
        self.labels = cluster_points(pts, cfg.dbscan_eps_m, cfg.dbscan_min_samples)
        circles: list[np.ndarray] = []  # (k, 3) covering circles per cluster
        owner: list[int] = []  # index into centres of the cluster's track, -1 = static
        centres: list[np.ndarray] = []  # (2,) centroid of each tracked (compact, moving) cluster
        for k in np.unique(self.labels):
            if k < 0:
                continue
            mine = self.labels == k
            # a wall's circles are set back behind the face the sensor sees (PerceptionConfig)
            c = cluster_circles(
                pts[mine], cfg.max_circle_radius_m, cfg.circle_margin_m, sensor, cfg.wall_circle_setback
            )
            circles.append(c)
            seen = pts[mine & from_scan]
            compact = len(seen) > 0 and float(np.hypot(*np.ptp(seen, axis=0))) <= cfg.track_max_extent_m
            if compact:  # cells hit scan after scan (saturated log-odds) are static, not a walker
                settled = self.map.log_odds_at(seen) >= cfg.track_static_log_odds
                compact = float(np.mean(settled)) < 0.5
            owner.append(len(centres) if compact else -1)
            if compact:
                centres.append(seen.mean(axis=0))
        self.circles = np.vstack(circles) if circles else np.zeros((0, 3))
        if skewed:  # a sweep that moved and could not be deskewed is no velocity evidence: tracks coast
            self.circle_velocities = np.zeros((len(self.circles), 2))
            return
        t_scan = getattr(scan, "t_s", None)
        dt = None if t_scan is None or self._last_scan_t is None else float(t_scan) - self._last_scan_t
        self._last_scan_t = None if t_scan is None else float(t_scan)
        vel = self.tracker.update(np.asarray(centres).reshape(-1, 2), dt)
        per = [np.tile(vel[o] if o >= 0 else np.zeros(2), (len(c), 1)) for c, o in zip(circles, owner, strict=True)]
        self.circle_velocities = np.vstack(per) if per else np.zeros((0, 2))

    def _sweep_twist(self, scan: ScanLike) -> tuple[tuple[float, float, float] | None, bool]:
        """``(twist, skewed)``: the LiDAR's body-frame twist over this scan's sweep (for
        :func:`scan_to_world`'s deskew), from the pose history: the constant twist from the previous
        scan's end-of-sweep pose to this one's (with the sweep as long as the scan period, that
        interval is the sweep itself). None (no deskew) when ``cfg.deskew`` is off, the scan is
        instantaneous (``time_increment_s`` 0: the twin's ideal scans), or there is no usable pose
        history: no previous scan, or one older than ``DESKEW_MAX_GAP_SWEEPS`` sweeps; in that last
        case ``skewed`` is True (deskew on, a sweep with a duration left as it was captured)."""
        t = getattr(scan, "t_s", None)
        prev, pose = self._last_pose, tuple(float(v) for v in scan.lidar_pose)
        self._last_pose = None if t is None else (float(t), pose[0], pose[1], pose[2])
        sweep = -float(beam_time_offsets(scan)[0]) if len(scan.ranges) else 0.0
        if not self.cfg.deskew or sweep <= 0.0:
            return None, False
        dt = None if prev is None or t is None else float(t) - prev[0]
        if prev is None or dt is None or not 0.0 < dt <= DESKEW_MAX_GAP_SWEEPS * sweep:
            return None, True
        return lidar_twist(prev[1:], (pose[0], pose[1], pose[2]), dt), False

    def _nearest(self, s: np.ndarray) -> np.ndarray:
        """The ``n_slots`` circles closest to the vehicle/trailer, padded."""
        m = self.n_slots
        out = np.empty((m, 3))
        out[:, 0] = s[IX] + self.pad_offset_m
        out[:, 1] = s[IY] + self.pad_offset_m
        out[:, 2] = 0.0
        self.velocities = np.zeros((m, 2))
        if len(self.circles):
            vc, rf, tc, rr = geometry.circle_centres(s, self.params)
            body = np.vstack([vc, tc])
            body_r = np.concatenate([np.full(len(vc), rf), np.full(len(tc), rr)])
            gap = (
                np.linalg.norm(self.circles[:, None, :2] - body[None], axis=-1) - self.circles[:, 2:3] - body_r[None]
            ).min(axis=1)
            order = np.argsort(gap, kind="stable")[:m]
            out[: len(order)] = self.circles[order]
            self.velocities[: len(order)] = self.circle_velocities[order]
            self.n_valid = len(order)
        else:
            self.n_valid = 0
        self._obstacles = out
        return out.copy()


def _own_beams_blocked(free_m: np.ndarray, scan: ScanLike, own: np.ndarray) -> np.ndarray:
    """Free-space length per beam with beams that hit the own vehicle/trailer cut to zero
    (``own``: per point of :func:`scan_to_world`'s hits, returns first, then too-close points)."""
    hit, close, _ = beam_classes(scan)
    out = free_m.copy()
    idx = np.concatenate([np.flatnonzero(hit), np.flatnonzero(close)])
    out[idx[own]] = 0.0
    return out
