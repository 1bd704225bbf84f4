"""Write trailer-twin runs as ROS 2 MCAP bags (cdr + ros2msg), one layout for twin, rollouts and robots.

:class:`TrailerMcapWriter` turns the quantities that cross the I/O layer (measured state, hitch
sensors, commands, LiDAR sweeps, planner output) into standard ROS 2 messages on the topics of
:data:`ros2wire.msgs.TOPICS`. ``nav.recording.McapRecorder`` drives it from a closed loop and
:func:`record_rollout_mcap` from a dataset trajectory, so both produce the same bag a real robot
would, and ``datagen.mcap_import`` reads all of them back the same way.

The file is written to a hidden temporary file beside the destination and renamed onto it on
:meth:`TrailerMcapWriter.close` (atomic): an interrupted run never leaves a bag that looks whole.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from ros2wire import msgs as R
from ros2wire.cdr import encoder_for
from ttutil.atomic import AtomicWriterMixin, temp_path_beside
from ttutil.outpath import OutputPathError, file_kind, replace_into_place
from twin.geometry import hitch_xy, kinematic_yaw_rate, trailer_xy, vehicle_box_centre
from twin.params import SystemParams
from twin.state import IDELTA, IOMEGA, IPSI, IV, IX, IY, IZETA, STATE_NAMES, hitch_angle

FORMAT_VERSION = "1"  # of the topic layout; stored in the bag's metadata
LIBRARY = "trailer-twin datagen.mcap_export"


def grid_fingerprint(grid: Any) -> int:
    """Hash of an occupancy grid's content (origin_xy, resolution_m, occupied): publish on change."""
    occ = np.asarray(grid.occupied, dtype=bool)
    return hash(
        (tuple(float(v) for v in grid.origin_xy), float(grid.resolution_m), occ.shape, np.packbits(occ).tobytes())
    )


# --------------------------------------------------------------------------------------------


_QOS_YAML = (  # rosbag2's offered_qos_profiles (ROS 2 enums: keep last 1, reliable 1, transient local 1 / volatile 2)
    "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n"
    "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false\n"
)


def channel_metadata(key: str) -> dict[str, str]:
    """A channel's metadata as ``ros2 bag record`` writes it (``offered_qos_profiles``, so ``ros2 bag
    play`` offers /tf_static transient local), plus a one-line ``description`` of the topic."""
    static = key == "tf_static"
    return {
        "offered_qos_profiles": _QOS_YAML.format(depth=1 if static else 10, durability=1 if static else 2),
        "description": R.TOPICS[key].what,
    }


class TrailerMcapWriter(AtomicWriterMixin):
    """Typed, atomic ROS 2 MCAP writer for one run.

    Times are seconds since the run start (``t_s``) and land on the bag clock as
    ``t0_ns + t_s * 1e9``; log time, publish time and header stamp are the same instant.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        params: SystemParams,
        frames: R.FrameIds = R.FrameIds(),
        t0_ns: int = 0,
        run_info: Mapping[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        if file_kind(self.path) == "folder":
            raise OutputPathError(f"cannot write {self.path}: it is a folder, expected an .mcap file path")
        self.params = params
        self.frames = frames
        self.t0_ns = int(t0_ns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp_path: Path | None = temp_path_beside(self.path)
        self._fh = open(self.tmp_path, "wb")  # noqa: SIM115 - held open for the writer's lifetime; close()/abort()
        try:
            self._start(params, frames, run_info)
        except BaseException:
            self.abort()
            raise

    def _start(self, params: SystemParams, frames: R.FrameIds, run_info: Mapping[str, Any] | None) -> None:
        # mcap's own writer with the ros2 profile; messages encoded by ros2wire.cdr (the same
        # bytes as mcap_ros2.writer.Writer, ~10x faster, see ros_cdr).
        self._writer = McapWriter(self._fh, chunk_size=1024 * 1024, compression=CompressionType.ZSTD, enable_crcs=True)
        self._writer.start(profile="ros2", library=LIBRARY)
        self._channels: dict[str, tuple[int, Any]] = {}  # topic -> (channel id, encoder)
        self._schema_ids: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._last_grid_key: int | None = None
        info = {k: v for k, v in dict(run_info or {}).items()}
        self._writer.add_metadata(
            R.METADATA_NAME,
            {
                "format_version": FORMAT_VERSION,
                "params": json.dumps(params.to_dict(), sort_keys=True),
                "frames": json.dumps(frames.__dict__, sort_keys=True),
                "t0_ns": str(self.t0_ns),
                "run_info": json.dumps(info, sort_keys=True, default=str),
                "state_names": ",".join(STATE_NAMES),
            },
        )

    # ---- low level -------------------------------------------------------------------------

    def ns(self, t_s: float) -> int:
        return R.ns_from_s(t_s, self.t0_ns)

    def write(self, key: str, t_ns: int, msg: Mapping[str, Any]) -> None:
        """Write one message on ``TOPICS[key]`` at bag time ``t_ns``."""
        if self.tmp_path is None:
            raise RuntimeError(f"{self.path}: writer is closed")
        spec = R.TOPICS[key]
        chan = self._channels.get(spec.topic)
        if chan is None:
            sid = self._schema_ids.get(spec.type)
            if sid is None:
                sid = self._writer.register_schema(spec.type, SchemaEncoding.ROS2, R.schema_text(spec.type).encode())
                self._schema_ids[spec.type] = sid
            cid = self._writer.register_channel(spec.topic, MessageEncoding.CDR, sid, metadata=channel_metadata(key))
            chan = self._channels[spec.topic] = (cid, encoder_for(spec.type))
        seq = self._seq.get(spec.topic, 0)
        self._writer.add_message(chan[0], log_time=int(t_ns), data=chan[1](msg), publish_time=int(t_ns), sequence=seq)
        self._seq[spec.topic] = seq + 1
        self.counts[spec.topic] = self.counts.get(spec.topic, 0) + 1

    # ---- what crosses the I/O layer ----------------------------------------------------------

    def write_measurement(
        self,
        t_s: float,
        state: np.ndarray,
        input_meas: np.ndarray,
        hitch_angle_rad: float,
        imu_yaw_rad: float,
        imu_yaw_rate_rad_s: float,
        state_true: np.ndarray | None = None,
    ) -> None:
        """One observation tick: /odom, /hitch/imu, /joint_states, /tf, /nav/footprints, state."""
        s = np.asarray(state, dtype=float)
        u = np.asarray(input_meas, dtype=float)
        t_ns, fr, p = self.ns(t_s), self.frames, self.params
        v, delta = float(u[IV]), float(u[IDELTA])
        self.write("odom", t_ns, R.odometry_msg(t_ns, fr, s[IX], s[IY], s[IPSI], v, kinematic_yaw_rate(v, delta, p)))
        self.write("imu", t_ns, R.imu_msg(t_ns, fr, imu_yaw_rad, imu_yaw_rate_rad_s))
        self.write("joint_states", t_ns, R.joint_state_msg(t_ns, fr, hitch_angle_rad, delta))
        xr = trailer_xy(s, p)
        self.write(
            "tf",
            t_ns,
            R.tf_msg(
                [
                    R.transform_stamped(t_ns, fr.map, fr.base_link, s[IX], s[IY], s[IPSI]),
                    R.transform_stamped(t_ns, fr.map, fr.trailer, xr[0], xr[1], s[IZETA]),
                ]
            ),
        )
        self.write("state", t_ns, R.float64_array_msg(s, labels=STATE_NAMES))
        if state_true is not None:
            self.write("state_true", t_ns, R.float64_array_msg(np.asarray(state_true, float), labels=STATE_NAMES))
        self.write("footprints", t_ns, self._footprint_markers(t_ns, s))

    def _footprint_markers(self, t_ns: int, s: np.ndarray) -> dict[str, Any]:
        p, fr = self.params, self.frames
        vc, xh, xr = vehicle_box_centre(s, p), hitch_xy(s, p), trailer_xy(s, p)
        height_m = 0.3
        return {
            "markers": [
                R.marker(
                    t_ns,
                    fr.map,
                    "vehicle",
                    0,
                    R.MARKER_CUBE,
                    pose=R.pose2d(vc[0], vc[1], s[IPSI], 0.5 * height_m),
                    scale=(p.vehicle_length_m, p.vehicle_width_m, height_m),
                    rgba=(0.2, 0.4, 0.9, 0.6),
                ),
                R.marker(
                    t_ns,
                    fr.map,
                    "trailer",
                    0,
                    R.MARKER_CUBE,
                    pose=R.pose2d(xr[0], xr[1], s[IZETA], 0.5 * height_m),
                    scale=(p.trailer_length_m, p.trailer_width_m, height_m),
                    rgba=(0.9, 0.6, 0.1, 0.6),
                ),
                R.marker(
                    t_ns,
                    fr.map,
                    "tow_bar",
                    0,
                    R.MARKER_LINE_STRIP,
                    scale=(0.03, 0.0, 0.0),
                    rgba=(0.3, 0.3, 0.3, 1.0),
                    points=[(s[IX], s[IY]), tuple(xh), tuple(xr)],
                ),
            ]
        }

    def write_command(self, t_s: float, v_m_s: float, delta_rad: float) -> None:
        t_ns = self.ns(t_s)
        self.write("cmd", t_ns, R.ackermann_msg(t_ns, self.frames, v_m_s, delta_rad))

    def write_scan(
        self,
        t_s: float,
        angle_min_rad: float,
        angle_increment_rad: float,
        range_min_m: float,
        range_max_m: float,
        ranges: np.ndarray,
        lidar_pose: Sequence[float],
        base_pose: Sequence[float],
    ) -> None:
        """/scan and base_link->lidar at the scan stamp (and once, before the first scan, on /tf_static).

        ``lidar_pose`` is the LiDAR's (x, y, yaw) in map at scan time, ``base_pose`` the
        base_link pose published on /tf for the same tick; the transform between them makes
        map->base_link->lidar land exactly on ``lidar_pose``, so the sweep is drawn where it was
        taken.
        """
        t_ns, fr = self.ns(t_s), self.frames
        bx, by, byaw = (float(v) for v in base_pose)
        lx, ly, lyaw = (float(v) for v in lidar_pose)
        c, s = math.cos(byaw), math.sin(byaw)
        dx, dy = lx - bx, ly - by
        rel = (c * dx + s * dy, -s * dx + c * dy, math.atan2(math.sin(lyaw - byaw), math.cos(lyaw - byaw)))
        if "/tf_static" not in self.counts:  # the mount, for tools that read the static tree
            self.write("tf_static", t_ns, R.tf_msg([R.transform_stamped(t_ns, fr.base_link, fr.lidar, *rel)]))
        self.write("tf", t_ns, R.tf_msg([R.transform_stamped(t_ns, fr.base_link, fr.lidar, *rel)]))
        self.write(
            "scan",
            t_ns,
            R.laser_scan_msg(
                t_ns, fr, angle_min_rad, angle_increment_rad, range_min_m, range_max_m, ranges, self.params.control_dt_s
            ),
        )

    def write_plan(
        self,
        t_s: float,
        obstacles: np.ndarray,
        ref_path: np.ndarray,
        horizon: np.ndarray,
        omega_pred: np.ndarray,
        s_e: float,
        sigma_w: float,
        solve_ms: float,
        status: str = "ok",
        grid: Any = None,
    ) -> None:
        """Planner output of one tick: markers, horizon, predicted yaw rates, solver stats, map."""
        t_ns = self.ns(t_s)
        hz = np.asarray(horizon, dtype=float).reshape(-1, len(STATE_NAMES))
        self.write(
            "markers", t_ns, self._plan_markers(t_ns, np.asarray(obstacles, float), np.asarray(ref_path, float), hz)
        )
        self.write("horizon", t_ns, R.float64_array_msg(hz.ravel(), labels=STATE_NAMES, shape=hz.shape))
        self.write("omega_pred", t_ns, R.float64_array_msg(np.asarray(omega_pred, float).ravel()))
        ok = 1.0 if status == "ok" else 0.0
        self.write("mpc_stats", t_ns, R.float64_array_msg([s_e, sigma_w, solve_ms, ok], labels=R.MPC_STATS_LABELS))
        self.write("mpc_status", t_ns, R.string_msg(status))
        if grid is not None:
            self._write_map_if_changed(t_ns, grid)

    def _write_map_if_changed(self, t_ns: int, grid: Any) -> None:
        """/map only when the grid's content changes (CDR of int8[] is pure Python, ~1 us a cell)."""
        key = grid_fingerprint(grid)
        if key == self._last_grid_key:
            return
        self._last_grid_key = key
        self.write(
            "map", t_ns, R.occupancy_grid_msg(t_ns, self.frames, grid.origin_xy, grid.resolution_m, grid.occupied)
        )

    def _plan_markers(self, t_ns: int, obstacles: np.ndarray, ref_path: np.ndarray, hz: np.ndarray) -> dict[str, Any]:
        fr, p = self.frames, self.params
        markers = [R.delete_all_marker(t_ns, fr.map)]
        for i, (x, y, r) in enumerate(obstacles.reshape(-1, 3)):
            if r <= 0.0:  # padding rows (r = 0) are not obstacles
                continue
            markers.append(
                R.marker(
                    t_ns,
                    fr.map,
                    "obstacles",
                    i,
                    R.MARKER_CYLINDER,
                    pose=R.pose2d(x, y, 0.0, 0.25),
                    scale=(2 * r, 2 * r, 0.5),
                    rgba=(0.9, 0.1, 0.1, 0.5),
                )
            )
        if ref_path.size:
            markers.append(
                R.marker(
                    t_ns,
                    fr.map,
                    "reference_path",
                    0,
                    R.MARKER_LINE_STRIP,
                    scale=(0.04, 0.0, 0.0),
                    rgba=(0.1, 0.8, 0.2, 1.0),
                    points=[(q[0], q[1]) for q in ref_path.reshape(len(ref_path), -1)],
                )
            )
        if hz.size:
            markers.append(
                R.marker(
                    t_ns,
                    fr.map,
                    "mpc_horizon",
                    0,
                    R.MARKER_LINE_STRIP,
                    scale=(0.05, 0.0, 0.0),
                    rgba=(0.1, 0.5, 1.0, 1.0),
                    points=[(q[IX], q[IY]) for q in hz],
                )
            )
            trailer_pts = [tuple(trailer_xy(q, p)) for q in hz]
            markers.append(
                R.marker(
                    t_ns,
                    fr.map,
                    "mpc_horizon_trailer",
                    0,
                    R.MARKER_LINE_STRIP,
                    scale=(0.05, 0.0, 0.0),
                    rgba=(1.0, 0.6, 0.1, 1.0),
                    points=trailer_pts,
                )
            )
        return {"markers": markers}

    # ---- lifetime ---------------------------------------------------------------------------

    def close(self, path: str | os.PathLike | None = None) -> Path:
        """Finish the MCAP (summary, index) and rename it onto ``path`` (default: the path it was
        opened for; another, e.g. ``run.partial.mcap``, for the bag of a run cut short). Idempotent."""
        if self.tmp_path is None:
            return self.path
        dest = self.path if path is None else Path(path)
        try:
            self._writer.finish()
            self._fh.close()
            replace_into_place(self.tmp_path, dest)
        except BaseException:
            self.abort()
            raise
        self.tmp_path = None
        self.path = dest
        return dest

    def abort(self) -> None:
        """Drop the temporary file; nothing is left at ``path``. Idempotent."""
        if self.tmp_path is None:
            return
        with contextlib.suppress(Exception):
            self._fh.close()
        with contextlib.suppress(FileNotFoundError):
            self.tmp_path.unlink()
        self.tmp_path = None


def record_rollout_mcap(
    path: str | os.PathLike,
    trajectory: Any,
    params: SystemParams,
    frames: R.FrameIds = R.FrameIds(),
    t0_ns: int = 0,
) -> Path:
    """Write a dataset trajectory (``datagen.io.Trajectory``) as the same ROS 2 topics a run has.

    Per tick: the measured state as /odom (pose), /hitch/imu (zeta, omega_zeta), /joint_states
    (theta = wrap(psi - zeta), measured delta), /tf, the state vectors, and the command on
    /cmd_ackermann. The trajectory's attributes go into the bag's metadata, so ``import-mcap``
    restores them.
    """
    attrs = {k: v for k, v in dict(getattr(trajectory, "attrs", {})).items()}
    attrs.setdefault("trajectory_id", str(getattr(trajectory, "id", "")))
    t = np.asarray(trajectory.t, dtype=float)
    state = np.asarray(trajectory.state, dtype=float)
    state_true = np.asarray(trajectory.state_true, dtype=float)
    u_cmd = np.asarray(trajectory.input, dtype=float)
    u_meas = np.asarray(trajectory.input_meas, dtype=float)
    with TrailerMcapWriter(path, params, frames, t0_ns, run_info=attrs) as w:
        for k in range(len(t)):
            s = state[k]
            w.write_measurement(
                float(t[k]),
                s,
                u_meas[k],
                float(hitch_angle(s)),
                float(s[IZETA]),
                float(s[IOMEGA]),
                state_true=state_true[k],
            )
            w.write_command(float(t[k]), float(u_cmd[k, IV]), float(u_cmd[k, IDELTA]))
    return Path(path)
