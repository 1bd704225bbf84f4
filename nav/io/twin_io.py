"""The twin adapter: the ONLY module of ``nav`` that imports ``twin.sim``.

Lock-step and faster than real time: ``send`` holds the command for one control period of
simulated physics and returns the observation at its end; the clock is the twin's simulated time.
The twin's own observation/scan types are converted into the robot-agnostic :mod:`nav.io.types`
here, so nothing above this layer knows it is talking to a simulator. ``ground_truth()`` exposes
the twin's collision report for judging a run; the stack never feeds it to perception, the planner
or the MPC.
"""

from __future__ import annotations

import numpy as np

from nav.io.clock import SimClock
from nav.io.types import Command, GroundTruth, Observation, Scan
from twin.obstacles import WaypointPath
from twin.sim import Twin  # the one place nav reaches the simulator
from twin.state import wrap_angle


def scan_from_twin(scan, sweep_s: float = 0.0, scan_time_s: float = 0.0) -> Scan | None:
    """twin.sim.LaserScan -> nav.io.types.Scan (same LiDAR-frame semantics, stamp and pose at the end
    of the sweep). ``sweep_s``: the twin's LiDAR sweep (``ErrorSources.lidar_sweep_s``; 0 = the ideal
    scan, every beam at the stamp), spread over the beams as ``time_increment_s = sweep / n``: the
    twin captures beam i at ``t_end - sweep (1 - (i + 0.5) / n)``, half an increment before the
    Scan convention's ``t_s - (n - 1 - i) * increment`` (0.14 ms at 360 beams and 0.1 s).
    ``scan_time_s``: the time between two scans (1 / lidar_rate_hz)."""
    if scan is None:
        return None
    n = len(scan.ranges)
    lx, ly, lyaw = scan.lidar_pose  # (x, y, yaw) of the LiDAR in the world
    return Scan(
        t_s=float(scan.t_s),
        angle_min_rad=float(scan.angle_min_rad),
        angle_increment_rad=float(scan.angle_increment_rad),
        range_min_m=float(scan.range_min_m),
        range_max_m=float(scan.range_max_m),
        ranges=np.asarray(scan.ranges, dtype=float).copy(),
        lidar_pose=(float(lx), float(ly), float(lyaw)),
        time_increment_s=float(sweep_s) / n if n else 0.0,
        scan_time_s=float(scan_time_s),
    )


def observation_from_twin(obs, sweep_s: float = 0.0, scan_time_s: float = 0.0) -> Observation:
    """twin.sim.Observation -> nav.io.types.Observation (measured values only, no ground truth);
    ``sweep_s``, ``scan_time_s``: :func:`scan_from_twin`'s."""
    return Observation(
        t_s=float(obs.t_s),
        state=np.asarray(obs.state, dtype=float).copy(),
        input_meas=np.asarray(obs.input_meas, dtype=float).copy(),
        hitch_angle_rad=float(wrap_angle(obs.hitch_angle_rad)),
        imu_yaw_rad=float(obs.imu_yaw_rad),
        imu_yaw_rate_rad_s=float(obs.imu_yaw_rate_rad_s),
        scan=scan_from_twin(obs.scan, sweep_s, scan_time_s),
    )


class TwinIO:
    """:class:`nav.io.types.RobotIO` backed by :class:`twin.sim.Twin` (lock-step)."""

    def __init__(self, twin_config) -> None:
        self.config = twin_config
        self.twin = Twin(twin_config)
        self._walkers = [(WaypointPath(o), float(o.r)) for o in getattr(twin_config, "dynamic", ())]
        self.clock = SimClock(lambda: self.twin.time_s)
        self._last: Observation | None = None
        # the LiDAR's sweep (the error sources' lidar_sweep_s; 0 = ideal) and period, for the Scans
        self._scan_timing = (float(twin_config.errors.lidar_sweep_s), 1.0 / float(twin_config.lidar_rate_hz))

    @property
    def params(self):
        """The composed system's :class:`twin.params.SystemParams`."""
        return self.twin.params

    def reset(self) -> Observation:
        self._last = observation_from_twin(self.twin.reset(), *self._scan_timing)
        return self._last

    def observe(self) -> Observation:
        if self._last is None:
            return self.reset()
        return self._last

    def send(self, cmd: Command) -> Observation:
        if self._last is None:
            raise RuntimeError("TwinIO.send before reset()")
        if not (np.isfinite(cmd.v_m_s) and np.isfinite(cmd.delta_rad)):
            raise ValueError(f"non-finite command v={cmd.v_m_s} delta={cmd.delta_rad}")
        self._last = observation_from_twin(self.twin.step(float(cmd.v_m_s), float(cmd.delta_rad)), *self._scan_timing)
        return self._last

    def now_s(self) -> float:
        return self.clock.now_s()

    def ground_truth(self) -> GroundTruth:
        rep = self.twin.collision_report()
        return GroundTruth(
            t_s=float(self.twin.time_s),
            state_true=np.asarray(self.twin.state_true(), dtype=float).copy(),
            collision=bool(rep.collision),
            jackknife=bool(rep.self_collision),
            min_clearance_m=float(rep.min_clearance_m),
            contacts=tuple(rep.contacts),
            moving_obstacles=self.moving_obstacles(),
            stall=bool(self.twin.health_report().stall) if hasattr(self.twin, "health_report") else False,
        )

    def moving_obstacles(self) -> np.ndarray:
        """(D, 3) [x, y, r] of the twin's moving obstacles now (the paths the twin moves them on)."""
        t = float(self.twin.time_s)
        if not self._walkers:
            return np.zeros((0, 3))
        return np.array([[*path.position(t), r] for path, r in self._walkers], dtype=float)

    def close(self) -> None:
        close = getattr(self.twin, "close", None)
        if close is not None:
            close()
