"""``python -m nav replay run.mcap [--out run.rrd] [--spawn]``: render a recorded bag into Rerun.

The bag is read back into the I/O layer's own types (:class:`Observation`, :class:`Command`,
:class:`PlanInfo`) and pushed through :class:`RerunRecorder`, so a replayed run has exactly the
blueprint and entity paths of a live ``nav run --rerun``. Works on twin bags and on real robot
bags with the standard topics (pose from /odom, trailer from /hitch/imu, LiDAR pose from /tf).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from types import SimpleNamespace
from typing import Any, NoReturn

import numpy as np

from nav.io.types import Command, GroundTruth, Observation, PlanInfo, Scan
from ros2wire import msgs as R
from ros2wire.mcap_read import BagMessage, McapImportError, bag_metadata, iter_bag
from ttutil.cli import add_options, option, options_from
from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.outpath import check_output_file
from ttutil.shutdown import Interrupted, graceful_shutdown
from twin.params import SystemParams, system_params
from twin.state import IDELTA, INPUT_DIM, IOMEGA, IPSI, IV, IX, IY, IZETA, STATE_DIM, unwrap_continue


def params_from_bag(meta: dict[str, str], trailer: str | None = None, payload_kg: float | None = None) -> SystemParams:
    """SystemParams stored in the bag, or built for ``trailer`` (a real robot bag)."""
    if trailer is not None:
        return system_params(trailer, payload_kg=payload_kg or 0.0)
    if "params" not in meta:
        raise McapImportError("bag has no trailer_twin params; pass --trailer NAME [--payload KG]")
    d = json.loads(meta["params"])
    names = {f.name for f in fields(SystemParams)}
    required = {f.name for f in fields(SystemParams) if f.default is MISSING}
    missing = sorted(required - set(d))
    if missing:
        raise McapImportError(f"bag params lack {', '.join(missing)}; pass --trailer NAME")
    return SystemParams(**{k: d[k] for k in names if k in d})


def run_info_from_bag(meta: dict[str, str]) -> dict[str, Any]:
    """The run info a ``nav run`` bag carries (its ``scene`` frames the replayed map); {} if none."""
    try:
        info = json.loads(meta.get("run_info", "{}"))
    except json.JSONDecodeError:
        return {}
    return info if isinstance(info, dict) else {}


def _compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose b (in a's frame) composed onto pose a: the SE(2) product a * b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


class _Assembler:
    """Turns the bag's messages, grouped by stamp, back into Observation / Command / PlanInfo."""

    def __init__(self, frames: R.FrameIds, t0_ns: int | None = None) -> None:
        self.frames = frames
        self.t0_ns = t0_ns  # bag time of t_s = 0: the bag's t0_ns, else its first stamp
        self.tf: dict[tuple[str, str], tuple[float, float, float]] = {}
        self.imu: tuple[float, float] | None = None  # (yaw wrapped, yaw rate)
        self.joints: dict[str, float] = {}
        self.psi: float | None = None
        self.zeta: float | None = None
        self.grid: Any = None

    def group(self, t_ns: int, msgs: list[BagMessage]) -> Iterable[tuple[str, Any]]:
        by = {R.short_type(m.type): m.msg for m in msgs if m.type}
        by_topic = {m.topic: m.msg for m in msgs}
        if self.t0_ns is None:
            self.t0_ns = t_ns
        t_s = (t_ns - self.t0_ns) * 1e-9
        for m in msgs:
            if R.short_type(m.type) == "tf2_msgs/TFMessage":
                for tr in m.msg.transforms:
                    q = tr.transform
                    self.tf[(tr.header.frame_id, tr.child_frame_id)] = (
                        float(q.translation.x),
                        float(q.translation.y),
                        R.yaw_from_quat(q.rotation),
                    )
        if "sensor_msgs/Imu" in by:
            imu = by["sensor_msgs/Imu"]
            self.imu = (R.yaw_from_quat(imu.orientation), float(imu.angular_velocity.z))
        if "sensor_msgs/JointState" in by:
            js = by["sensor_msgs/JointState"]
            self.joints.update({str(n): float(p) for n, p in zip(js.name, js.position, strict=False)})
        if "nav_msgs/OccupancyGrid" in by:
            g = by["nav_msgs/OccupancyGrid"]
            occ = np.asarray(g.data, dtype=np.int16).reshape(int(g.info.height), int(g.info.width)) >= 50
            self.grid = SimpleNamespace(
                origin_xy=(g.info.origin.position.x, g.info.origin.position.y),
                resolution_m=float(g.info.resolution),
                occupied=occ,
            )
        if "nav_msgs/Odometry" in by:
            obs = self._observation(t_s, by["nav_msgs/Odometry"], by_topic, by.get("sensor_msgs/LaserScan"))
            if obs is not None:
                yield "observation", obs
        elif "sensor_msgs/LaserScan" in by:
            scan = self._scan(t_s, by["sensor_msgs/LaserScan"])
            if scan is not None:
                yield "scan", scan
        if "ackermann_msgs/AckermannDriveStamped" in by:
            d = by["ackermann_msgs/AckermannDriveStamped"].drive
            yield "command", Command(t_s=t_s, v_m_s=float(d.speed), delta_rad=float(d.steering_angle))
        plan = self._plan(t_s, by_topic)
        if plan is not None:
            yield "plan", plan
        truth = by_topic.get(R.TOPICS["obstacles_true"].topic)
        if truth is not None:  # the twin's moving obstacles (ground truth), for the recorder's hook
            st = by_topic.get(R.TOPICS["state_true"].topic)
            state = (
                np.asarray(st.data, dtype=float)
                if st is not None and len(st.data) == STATE_DIM
                else np.full(STATE_DIM, np.nan)
            )
            yield (
                "ground_truth",
                GroundTruth(
                    t_s=t_s,
                    state_true=state,
                    collision=False,
                    jackknife=False,
                    min_clearance_m=float("nan"),
                    moving_obstacles=np.asarray(truth.data, dtype=float).reshape(-1, 3),
                ),
            )

    def _observation(self, t_s: float, odom, by_topic: dict[str, Any], scan_msg) -> Observation | None:
        state_msg = by_topic.get(R.TOPICS["state"].topic)
        p = odom.pose.pose
        psi_w = R.yaw_from_quat(p.orientation)
        self.psi = psi_w if self.psi is None else unwrap_continue(self.psi, psi_w)
        if self.imu is None:
            return None  # no trailer yet
        self.zeta = self.imu[0] if self.zeta is None else unwrap_continue(self.zeta, self.imu[0])
        if state_msg is not None and len(state_msg.data) == STATE_DIM:
            state = np.asarray(state_msg.data, dtype=float)
        else:
            state = np.zeros(STATE_DIM)
            state[IX], state[IY] = p.position.x, p.position.y
            state[IPSI], state[IZETA], state[IOMEGA] = self.psi, self.zeta, self.imu[1]
        u = np.zeros(INPUT_DIM)
        u[IV] = float(odom.twist.twist.linear.x)
        u[IDELTA] = self.joints.get(R.STEER_JOINT, 0.0)
        hitch = self.joints.get(R.HITCH_JOINT, float(state[IPSI] - state[IZETA]))
        scan = self._scan(t_s, scan_msg) if scan_msg is not None else None
        return Observation(
            t_s=t_s,
            state=state,
            input_meas=u,
            hitch_angle_rad=hitch,
            imu_yaw_rad=self.imu[0],
            imu_yaw_rate_rad_s=self.imu[1],
            scan=scan,
        )

    def _scan(self, t_s: float, m) -> Scan | None:
        fr = self.frames
        base = self.tf.get((fr.map, fr.base_link))
        mount = self.tf.get((fr.base_link, m.header.frame_id))
        if base is None:
            return None
        pose = _compose(base, mount) if mount is not None else base
        return Scan(
            t_s=t_s,
            angle_min_rad=float(m.angle_min),
            angle_increment_rad=float(m.angle_increment),
            range_min_m=float(m.range_min),
            range_max_m=float(m.range_max),
            ranges=np.asarray(m.ranges, dtype=float),
            lidar_pose=pose,
        )

    def _plan(self, t_s: float, by_topic: dict[str, Any]) -> PlanInfo | None:
        T = R.TOPICS
        hz_msg, om_msg = by_topic.get(T["horizon"].topic), by_topic.get(T["omega_pred"].topic)
        mk, stats = by_topic.get(T["markers"].topic), by_topic.get(T["mpc_stats"].topic)
        if hz_msg is None and mk is None and stats is None:
            return None
        obstacles, ref = [], np.zeros((0, 2))
        for m in mk.markers if mk is not None else []:
            if m.ns == "obstacles":
                obstacles.append((m.pose.position.x, m.pose.position.y, 0.5 * m.scale.x))
            elif m.ns == "reference_path":
                ref = np.array([(q.x, q.y) for q in m.points], dtype=float).reshape(-1, 2)
        hz = np.asarray(hz_msg.data, dtype=float).reshape(-1, STATE_DIM) if hz_msg is not None else np.zeros((0, 5))
        om = np.asarray(om_msg.data, dtype=float) if om_msg is not None else np.zeros(0)
        st = dict(zip(R.MPC_STATS_LABELS, stats.data, strict=False)) if stats is not None else {}
        status_msg = by_topic.get(T["mpc_status"].topic)
        return PlanInfo(
            t_s=t_s,
            obstacles=np.asarray(obstacles, dtype=float).reshape(-1, 3),
            ref_path=ref,
            horizon=hz,
            omega_pred=om,
            s_e=float(st.get("s_e", float("nan"))),
            sigma_w=float(st.get("sigma_w", float("nan"))),
            solve_ms=float(st.get("solve_ms", float("nan"))),
            status=str(status_msg.data) if status_msg is not None else "ok",
            extra={"grid": self.grid} if self.grid is not None else {},
        )


def replay_mcap(mcap_path: str | Path, recorder, frames: R.FrameIds | None = None, progress=None) -> dict[str, int]:
    """Feed a bag through any :class:`nav.io.types.Recorder`; returns how many of each were sent.
    ``progress(n_messages)`` is called every 1000 messages when given."""
    meta = bag_metadata(mcap_path)
    if frames is None:
        frames = R.FrameIds(**json.loads(meta["frames"])) if "frames" in meta else R.FrameIds()
    asm = _Assembler(frames, int(meta["t0_ns"]) if "t0_ns" in meta else None)
    sent = {"observation": 0, "scan": 0, "command": 0, "plan": 0, "ground_truth": 0}
    group: list[BagMessage] = []
    t_cur: int | None = None

    def flush() -> None:
        assert t_cur is not None  # set with the group's first message
        for kind, item in asm.group(t_cur, group):
            hook = getattr(recorder, kind, None)  # ground_truth is an optional hook
            if hook is not None:
                hook(item)
                sent[kind] += 1

    for n, m in enumerate(iter_bag(mcap_path), 1):
        if progress is not None and n % 1000 == 0:
            progress(n)
        t = _stamp(m)
        if t_cur is not None and t != t_cur:
            flush()
            group = []
        t_cur = t
        group.append(m)
    if group:
        flush()
    return sent


class _Until:
    """A recorder that forwards only what is stamped up to ``s`` seconds after the first message
    (``--until``; replayed times start at the run's start, so that is the run's time)."""

    def __init__(self, recorder, s: float) -> None:
        self.recorder, self.s = recorder, float(s)
        self.t0: float | None = None

    def __getattr__(self, kind: str):
        hook = getattr(self.recorder, kind, None)
        if hook is None:
            raise AttributeError(kind)

        def forward(item) -> None:
            t = float(item.t_s)
            self.t0 = t if self.t0 is None else self.t0
            if t - self.t0 <= self.s + 1e-9:
                hook(item)

        return forward


def _stamp(m: BagMessage) -> int:
    h = getattr(m.msg, "header", None)
    if h is not None:
        ns = R.stamp_ns(h.stamp)
        if ns:
            return ns
    return m.log_time_ns


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, not argparse's usage block
        print(f"replay: error: {message}", file=sys.stderr)
        raise SystemExit(2)


@dataclass(frozen=True)
class ReplayOptions:
    """``python -m nav replay``: one field per flag (``ttutil.cli`` makes the parser)."""

    mcap: str = option(help="run.mcap (from nav run, a dataset rollout or a robot)", positional=True)
    out: str | None = option(None, "write this .rrd (default: beside the bag, same name)")
    spawn: bool = option(False, "stream to a spawned Rerun viewer instead")
    trailer: str | None = option(None, "trailer name when the bag carries no trailer_twin params")
    payload: float | None = option(None, "payload [kg] with --trailer")
    quiet: bool = option(False, "no progress lines")
    until: float | None = option(
        None, "render only the first S seconds (the viewer then opens on that moment)", metavar="S"
    )


def main(argv: Sequence[str] | None = None) -> int:
    ap = add_options(
        _Parser(prog="python -m nav replay", description="Render a recorded run (ROS 2 MCAP) into Rerun."),
        ReplayOptions,
    )
    args = options_from(ReplayOptions, ap.parse_args(list(argv) if argv is not None else None))
    mcap = Path(args.mcap)
    out = None if args.spawn else Path(args.out) if args.out else mcap.with_suffix(".rrd")
    try:
        with graceful_shutdown():
            sent = _replay(mcap, out, args)
    except Interrupted as exc:
        print(f"replay: {exc.message()}; no recording written ({out or 'viewer'} untouched)", file=sys.stderr)
        return exc.exit_code
    except (McapImportError, OSError, ValueError) as exc:  # ValueError: TwinConfigError, OutputPathError
        print(f"replay: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return 2
    where = "the viewer" if out is None else str(out)
    print(
        f"replay: {mcap} -> {where} ({sent['observation']} observations, {sent['command']} commands, "
        f"{sent['plan']} plans)"
    )
    return 0


def _replay(mcap: Path, out: Path | None, args: ReplayOptions) -> dict[str, int]:
    from nav.recording.rerun_recorder import RerunRecorder  # lazy, optional: Rerun may not be installed

    if not mcap.is_file():
        raise McapImportError(f"{mcap}: no such file")
    if out is not None:
        if out.resolve() == mcap.resolve():
            raise McapImportError(f"--out {out} is the bag itself")
        check_output_file(out, overwrite=True)  # never a folder, device or FIFO; writable folder
    meta = bag_metadata(mcap)
    params = params_from_bag(meta, args.trailer, args.payload)

    def progress(n: int) -> None:
        if not args.quiet:
            print(f"replay: {mcap}: {n} messages", file=sys.stderr, flush=True)

    rec = RerunRecorder(out, params, spawn=args.spawn, run_info=run_info_from_bag(meta))
    try:
        sent = replay_mcap(mcap, rec if args.until is None else _Until(rec, args.until), progress=progress)
        if sent["observation"] == 0:
            raise McapImportError(
                f"{mcap}: no robot state in the bag (no /odom with /hitch/imu and "
                f"/joint_states); nothing to render, nothing written"
            )
    except BaseException:
        rec.abort()
        raise
    rec.close()
    return sent


if __name__ == "__main__":
    raise SystemExit(main())
