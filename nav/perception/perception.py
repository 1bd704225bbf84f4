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


def scan_to_world(scan: ScanLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(sensor_xy (2,), beam_dirs (B, 2), free_m (B,), hits_xy (H, 2))`` of a scan in world.

    REP 117 (:func:`beam_classes`): free space is cleared only along a beam with a return (up to
    it) or an explicit ``+inf`` (up to ``range_max_m``); ``-inf`` (too close) is an occupied point
    at ``range_min_m`` and clears nothing; NaN and finite ranges outside [range_min, range_max]
    carry no information (no free space, no point). ``hits_xy`` holds the returns, then the
    too-close points, in beam order within each."""
    ranges = np.asarray(scan.ranges, dtype=float)
    x, y, yaw = (float(v) for v in scan.lidar_pose)
    ang = yaw + scan.angle_min_rad + scan.angle_increment_rad * np.arange(len(ranges))
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    hit, close, no_return = beam_classes(scan)
    free_m = np.where(hit, ranges, np.where(no_return, scan.range_max_m, 0.0))
    sensor = np.array([x, y])
    hits = np.vstack([sensor + ranges[hit, None] * dirs[hit], sensor + float(scan.range_min_m) * dirs[close]])
    return sensor, dirs, free_m, hits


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
        sensor, dirs, free_m, hits = scan_to_world(scan)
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
        t_scan = getattr(scan, "t_s", None)
        dt = None if t_scan is None or self._last_scan_t is None else float(t_scan) - self._last_scan_t
        self._last_scan_t = None if t_scan is None else float(t_scan)
        vel = self.tracker.update(np.asarray(centres).reshape(-1, 2), dt)
        per = [np.tile(vel[o] if o >= 0 else np.zeros(2), (len(c), 1)) for c, o in zip(circles, owner, strict=True)]
        self.circle_velocities = np.vstack(per) if per else np.zeros((0, 2))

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
