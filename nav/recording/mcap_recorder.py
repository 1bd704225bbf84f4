"""MCAP recorder: every message crossing the I/O layer as a ROS 2 bag (``DIR/run.mcap``).

A thin adapter from :mod:`nav.io.types` to :class:`datagen.mcap_export.TrailerMcapWriter`, which
owns the topic layout (shared with dataset rollouts and with the importer, see
README.md ("Recordings")). The bag is written to a temporary file and renamed on :meth:`close`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from datagen.mcap_export import TrailerMcapWriter
from nav.io.types import Command, GroundTruth, Observation, PlanInfo
from ros2wire.msgs import FrameIds, float64_array_msg
from ttutil.atomic import AtomicWriterMixin
from twin.params import SystemParams
from twin.state import IPSI, IX, IY, STATE_NAMES


class McapRecorder(AtomicWriterMixin):
    """:class:`nav.io.types.Recorder` writing a ROS 2 MCAP (cdr + ros2msg) bag.

    ``run_info`` (e.g. scenario, friction, terrain, seed, payload_kg) goes into the bag's
    ``trailer_twin`` metadata record next to ``params``, so ``import-mcap`` can label the
    trajectory without flags. Frame ids default to map / base_link / lidar / trailer.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        params: SystemParams,
        *,
        map_frame: str = "map",
        base_frame: str = "base_link",
        lidar_frame: str = "lidar",
        trailer_frame: str = "trailer",
        t0_ns: int = 0,
        run_info: Mapping[str, Any] | None = None,
    ) -> None:
        self.frames = FrameIds(map=map_frame, base_link=base_frame, lidar=lidar_frame, trailer=trailer_frame)
        self.writer = TrailerMcapWriter(path, params, self.frames, t0_ns, run_info)
        self.path = Path(path)
        self._last_truth_ns: int | None = None

    def observation(self, obs: Observation) -> None:
        s = np.asarray(obs.state, dtype=float)
        self.writer.write_measurement(
            obs.t_s,
            s,
            np.asarray(obs.input_meas, dtype=float),
            obs.hitch_angle_rad,
            obs.imu_yaw_rad,
            obs.imu_yaw_rate_rad_s,
        )
        sc = obs.scan
        if sc is not None:
            self.writer.write_scan(
                sc.t_s,
                sc.angle_min_rad,
                sc.angle_increment_rad,
                sc.range_min_m,
                sc.range_max_m,
                np.asarray(sc.ranges, dtype=float),
                sc.lidar_pose,
                (float(s[IX]), float(s[IY]), float(s[IPSI])),
            )

    def ground_truth(self, gt: GroundTruth) -> None:
        """Optional (not in the Recorder protocol): the twin's true state on /trailer_twin/state_true
        and its moving obstacles on /trailer_twin/obstacles_true."""
        t_ns = self.writer.ns(gt.t_s)
        if t_ns == self._last_truth_ns:
            return  # the loop may ask for the truth more than once per tick
        self._last_truth_ns = t_ns
        msg = float64_array_msg(np.asarray(gt.state_true, dtype=float), labels=STATE_NAMES)
        self.writer.write("state_true", t_ns, msg)
        mv = np.asarray(getattr(gt, "moving_obstacles", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
        if mv.size:  # the walkers where they truly are (the static obstacles: run_info["scene"])
            self.writer.write("obstacles_true", t_ns, float64_array_msg(mv.ravel(), shape=mv.shape))

    def command(self, cmd: Command) -> None:
        self.writer.write_command(cmd.t_s, cmd.v_m_s, cmd.delta_rad)

    def plan(self, info: PlanInfo) -> None:
        self.writer.write_plan(
            info.t_s,
            info.obstacles,
            info.ref_path,
            info.horizon,
            info.omega_pred,
            info.s_e,
            info.sigma_w,
            info.solve_ms,
            info.status,
            grid=(info.extra or {}).get("grid"),
        )

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return dict(self.writer.counts)

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        self.writer.abort()

    def keep_as(self, path: str | os.PathLike) -> Path:
        """Finish the bag so far under another name (``run.partial.mcap``: a run cut short), never
        under the complete run's ``run.mcap``."""
        return self.writer.close(path)
