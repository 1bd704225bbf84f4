"""Perception settings. The paper names the pipeline (occupancy grid, DBSCAN, enclosing circles) but
not its numbers; each default below says why it was chosen."""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class PerceptionConfig:
    # --- occupancy grid ---
    resolution_m: float = 0.1  # resolves a 0.3 m pedestrian in 3 cells; 0.1 m is the planner's grid too
    map_size_xy_m: tuple[float, float] = (120.0, 120.0)  # centred on the start, it holds a 50 m leg
    #                                                      in any direction plus the planner's margins
    recentre_margin_m: float = 15.0  # re-centre before the LiDAR range (~10-20 m) leaves the window
    l_hit: float = 0.85  # log-odds of a hit (p = 0.7)
    l_miss: float = -0.4  # log-odds of a pass-through (p = 0.4): clearing is slower than marking
    l_min: float = -2.0  # clamps: a cell flips within ~5-8 scans after the world changes
    l_max: float = 3.5
    l_occupied: float = 1.5  # "confirmed static": 2 consecutive hits; a walker rarely hits a cell twice
    clear_range_m: float = 12.0  # free-space ray casting limit (cost grows with it)
    # Deskew (nav.perception.perception.scan_to_world): each beam cast from the LiDAR pose at its capture
    # time (the scan's time_increment_s), the twist from the previous scan's pose. Off, a 0.1 s sweep
    # while turning at 0.5 rad/s puts a point 5 m away up to 25 cm off, differently every scan, and
    # static wall fragments were tracked as walkers (docs/navigation.md). Instantaneous scans
    # (time_increment_s = 0, the twin's ideal LiDAR) are never deskewed.
    deskew: bool = True
    # --- own returns ---
    own_margin_m: float = 0.12  # grow vehicle/trailer footprints: pose noise + wheel/bar returns
    # --- clustering (DBSCAN, Ester et al. 1996) ---
    cluster_range_m: float = 10.0  # MPC horizon reach: N*dt*v_max = 30*0.1*1.5 = 4.5 m plus the train
    memory_radius_m: float = 6.0  # confirmed grid cells this close join the clusters (seen earlier,
    #                               maybe occluded by the trailer now)
    dbscan_eps_m: float = 0.3  # > beam spacing at 10 m with 1 deg beams (0.17 m), < a 0.6 m gap
    dbscan_min_samples: int = 1  # a thin pole at range gives one return; missing it is worse
    # --- circles (paper eq. 9-10, r^obs) ---
    circle_margin_m: float = 0.10  # the LiDAR sees the near side only; grid noise of one cell
    max_circle_radius_m: float = 0.6  # longer clusters (walls) are split: a wall is many circles
    # A wall slice's circle is centred this many half-lengths behind the face the LiDAR sees (away
    # from the sensor; nav.perception.clusters): centred on the face, a 1.2 m slice's circle reached
    # 0.7 m into the free space in front of the wall and the MPC's eq. 9-10 kept the train that far off
    # it. In scenarios/nav_reverse_bay.toml with the robot's error sources on, the trailer's planned
    # swing round the bay mouth's wall end was blocked by it and the run stood still there (11 stuck
    # reverse segments, the 60 s limit). At 1 the circle reaches (sqrt(2) - 1) 0.6 + 0.1 = 0.35 m in front.
    # 0 = centred on the face.
    wall_circle_setback: float = 1.0
    # How many circles go to the MPC (nearest first) and where the padding dummies sit are the MPC's
    # obstacle slots (nav.mpc.MPCConfig.M, dummy_offset_m), passed to Perception, not set here.
    # --- moving obstacles (nav.perception.tracking: constant-velocity Kalman filter per cluster) ---
    track_max_extent_m: float = 1.0  # only clusters this compact (bbox diagonal of the scan's points)
    #                                  are tracked: a person (~0.5 m), not a wall slice that slides
    track_gate_m: float = 0.6  # association gate: 0.1 s at 2 m/s is 0.2 m, plus centroid jitter
    track_accel_psd_m2_s3: float = 0.5  # white-noise acceleration q: a walker changes speed by ~1 m/s
    #                                     within ~2 s; larger q doubled the velocity noise (measured)
    track_meas_std_m: float = 0.05  # the near-side centroid of a 0.3 m person jitters by a few cm
    track_confirm_hits: int = 4  # scans before a track's velocity is used (0.4 s at 10 Hz)
    track_max_misses: int = 3  # scans a track survives unseen (occlusion by the trailer, a pole)
    track_min_speed_m_s: float = 0.25  # slower tracks report v = 0: a static obstacle stays static
    #                                    (centroid jitter and slice drift stay well below this)
    track_max_speed_m_s: float = 2.5  # a running person; faster estimates are association errors
    # A compact cluster whose scan points lie mostly on cells at this log-odds is static: l_max is
    # reached after ~5 hits in a row (0.5 s), which a walker's cells do not get (a person at
    # 0.5 m/s moves 0.25 m in that time), while a wall end seen from a moving robot, whose visible
    # part slides along (a false velocity), does.
    track_static_log_odds: float = 3.4

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "deskew":
                if not isinstance(v, bool):
                    raise ValueError(f"PerceptionConfig.deskew must be a bool, got {v!r}")
            elif f.name == "map_size_xy_m":
                if len(v) != 2 or min(v) <= 0:
                    raise ValueError(f"PerceptionConfig.map_size_xy_m must be two positive sizes, got {v}")
            elif f.name in ("l_miss", "l_min"):
                if v >= 0:
                    raise ValueError(f"PerceptionConfig.{f.name} must be negative, got {v}")
            elif f.name in ("dbscan_min_samples", "track_confirm_hits"):
                if int(v) != v or v < 1:
                    raise ValueError(f"PerceptionConfig.{f.name} must be an integer >= 1, got {v}")
            elif f.name in (
                "own_margin_m",
                "memory_radius_m",
                "circle_margin_m",
                "wall_circle_setback",
                "track_max_misses",
                "track_min_speed_m_s",
            ):
                if v < 0:
                    raise ValueError(f"PerceptionConfig.{f.name} must be >= 0, got {v}")
            elif v <= 0:
                raise ValueError(f"PerceptionConfig.{f.name} must be > 0, got {v}")
        if self.l_occupied > self.l_max:
            raise ValueError(f"PerceptionConfig.l_occupied ({self.l_occupied}) exceeds l_max ({self.l_max})")
