"""``python -m datagen import-mcap BAG.mcap [BAG2.mcap ...] --out X.h5``: ROS 2 bags -> dataset schema v1.

Works on any ROS 2 MCAP (cdr + ros2msg schemas) that carries the standard topics of
:data:`ros2wire.msgs.TOPICS` (names remappable with ``--topics key=/name``), whether it was
recorded from the twin (``nav run``'s ``run.mcap``, :func:`datagen.mcap_export.record_rollout_mcap`)
or on the real robot with ``ros2 bag record -s mcap``. Each bag becomes one trajectory:

- the measured state from the standard topics only, so a twin bag takes the same path as a robot
  bag: ``x_f, y_f, psi`` from ``/odom`` (pose of base_link = rear-axle centre, in map),
  ``zeta`` from the hitch IMU orientation (or ``psi - theta`` with ``--zeta-from hitch``),
  ``omega_zeta`` from the hitch IMU ``angular_velocity.z``;
- ``input_meas``: ``v`` from the ``/odom`` twist, ``delta`` from ``/joint_states``;
- ``input``: the ``/cmd_ackermann`` command, zero-order held (the command in force at ``t_k``);
- ``state_true`` from ``/trailer_twin/state_true`` when the bag has it (twin), else the measured
  state (attribute ``state_true_source = "measured"``).

Every stream is resampled to the grid ``t_k = t_start + k dt`` (from the latest first stamp to the
earliest last stamp; the last command counts for one period past its stamp, so a bag that goes on
after teleoperation stopped is cut there) by linear interpolation, angles unwrapped first (``zeta`` is
put on the same 2 pi branch as ``psi``). Header stamps are the time
base (log time when a driver leaves stamps at zero). The bag is refused with one line when it is
truncated or corrupt, a topic is missing or has the wrong type, a stream goes back in time, or a
stream has a gap longer than ``--max-gap`` seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NoReturn

import numpy as np

from datagen.io import Dataset, DatasetError, Trajectory, TrajectoryMeta, check_writable, read_dataset, write_dataset
from ros2wire import msgs as R
from ros2wire.mcap_read import BagMessage, McapImportError, bag_channels, bag_metadata, iter_bag
from ttutil.errors import one_line_reason
from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.shutdown import Interrupted, graceful_shutdown
from ttutil.words import counted
from twin import TRAILERS, paper
from twin.config import FRICTION_MAX, check_payload_kg
from twin.errors import TwinConfigError
from twin.params import system_params
from twin.state import IDELTA, INPUT_DIM, IOMEGA, IPSI, IV, IX, IY, IZETA, STATE_DIM

REQUIRED_KEYS: tuple[str, ...] = ("odom", "imu", "joint_states", "cmd")
OPTIONAL_KEYS: tuple[str, ...] = ("state_true",)
DEFAULT_DT_S = paper.CONTROL_DT_S
DEFAULT_MAX_GAP_S = 0.5  # five control periods without a message is a hole, not jitter


# --------------------------------------------------------------------------------------------
# Streams


@dataclass
class Stream:
    topic: str
    t_ns: np.ndarray  # (n,) int64, strictly increasing
    values: np.ndarray  # (n, k) float64


def _stamp_or_log(msg: Any, log_ns: int) -> int:
    h = getattr(msg, "header", None)
    if h is not None:
        ns = R.stamp_ns(h.stamp)
        if ns != 0:
            return ns
    return log_ns


def _extract(key: str, m: BagMessage, joints: tuple[str, str]) -> list[float] | None:
    msg = m.msg
    if key == "odom":
        p = msg.pose.pose
        return [p.position.x, p.position.y, R.yaw_from_quat(p.orientation), msg.twist.twist.linear.x]
    if key == "imu":
        return [R.yaw_from_quat(msg.orientation), msg.angular_velocity.z]
    if key == "joint_states":
        names = list(msg.name)
        if joints[0] not in names or joints[1] not in names:
            return None
        pos = list(msg.position)
        return [pos[names.index(joints[0])], pos[names.index(joints[1])]]
    if key == "cmd":
        return [msg.drive.speed, msg.drive.steering_angle]
    if key == "state_true":
        data = list(msg.data)
        return data if len(data) == STATE_DIM else None
    raise KeyError(key)


def read_streams(
    path: str | Path, topics: dict[str, str], joints: tuple[str, str] = (R.HITCH_JOINT, R.STEER_JOINT)
) -> dict[str, Stream]:
    """Read the import streams of a bag (``topics``: key -> topic); checks presence and types."""
    channels = bag_channels(path)
    wanted: dict[str, str] = {}
    for key in REQUIRED_KEYS + OPTIONAL_KEYS:
        topic = topics[key]
        want = R.TOPICS[key].type
        if topic not in channels:
            if key in OPTIONAL_KEYS:
                continue
            have = ", ".join(sorted(channels)) or "none"
            raise McapImportError(
                f"{path}: missing topic {topic} ({want}) for '{key}'; bag has: {have} (remap with --topics {key}=/name)"
            )
        if R.short_type(channels[topic]) != R.short_type(want):
            raise McapImportError(f"{path}: topic {topic} has type {channels[topic]}, expected {want}")
        wanted[topic] = key
    rows: dict[str, list[tuple[int, list[float]]]] = {k: [] for k in wanted.values()}
    skipped_joint = 0
    for m in iter_bag(path, list(wanted)):
        key = wanted[m.topic]
        vals = _extract(key, m, joints)
        if vals is None:
            if key == "joint_states":
                skipped_joint += 1
                continue
            raise McapImportError(f"{path}: malformed message on {m.topic} at log time {m.log_time_ns} ns")
        rows[key].append((_stamp_or_log(m.msg, m.log_time_ns), [float(v) for v in vals]))
    out: dict[str, Stream] = {}
    for key, rr in rows.items():
        topic = topics[key]
        if not rr:
            if key == "joint_states" and skipped_joint:
                raise McapImportError(
                    f"{path}: {topic} never names joints {joints[0]!r} and "
                    f"{joints[1]!r} (set --hitch-joint / --steer-joint)"
                )
            if key in OPTIONAL_KEYS:
                continue
            raise McapImportError(f"{path}: topic {topic} has no messages")
        t = np.array([r[0] for r in rr], dtype=np.int64)
        v = np.array([r[1] for r in rr], dtype=np.float64)
        out[key] = _checked_stream(path, topic, t, v)
    return out


def _checked_stream(path, topic: str, t: np.ndarray, v: np.ndarray) -> Stream:
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0])
        raise McapImportError(
            f"{path}: time jump on {topic}: stamp goes back {-dt[i] * 1e-9:.3f} s after "
            f"t = {(t[i] - t[0]) * 1e-9:.3f} s into the topic (message {i + 1})"
        )
    keep = np.concatenate([dt > 0, [True]])  # repeated stamps: keep the last message of each
    t, v = t[keep], v[keep]
    if not np.all(np.isfinite(v)):
        raise McapImportError(f"{path}: non-finite values on {topic}")
    return Stream(topic, t, v)


def _check_gaps(path, s: Stream, t0_ns: int, t1_ns: int, max_gap_ns: int) -> None:
    """No hole longer than max_gap inside [t0, t1] (the held command may run past its last stamp)."""
    inside = s.t_ns[(s.t_ns >= t0_ns) & (s.t_ns <= t1_ns)]
    edges = np.concatenate([[s.t_ns[s.t_ns <= t0_ns].max()], inside, [t1_ns]])
    edges = np.unique(edges)
    gaps = np.diff(edges)
    big = np.flatnonzero(gaps > max_gap_ns)
    if big.size:
        i = int(big[0])
        raise McapImportError(
            f"{path}: gap of {gaps[i] * 1e-9:.3f} s on {s.topic} at t = {(edges[i] - t0_ns) * 1e-9:.3f} s "
            f"(max {max_gap_ns * 1e-9:.3f} s; raise --max-gap or cut the bag)"
        )


# --------------------------------------------------------------------------------------------
# Resampling


@dataclass
class Resampled:
    t_ns: np.ndarray  # absolute grid (bag clock)
    state: np.ndarray
    state_true: np.ndarray | None
    input: np.ndarray
    input_meas: np.ndarray


def _interp(grid_s: np.ndarray, s: Stream, t0_ns: int, col: int, angle: bool = False) -> np.ndarray:
    x = (s.t_ns - t0_ns) * 1e-9
    y = s.values[:, col]
    if angle:
        y = np.unwrap(y)
    return np.interp(grid_s, x, y)


def resample(path, streams: dict[str, Stream], dt_s: float, max_gap_s: float, zeta_from: str = "imu") -> Resampled:
    """Streams -> states and inputs on ``t_k = t_start + k dt`` (integer-ns grid)."""
    if not dt_s > 0.0:
        raise McapImportError(f"dt must be positive, got {dt_s}")
    meas = [streams[k] for k in ("odom", "imu", "joint_states")]
    t0 = max(int(s.t_ns[0]) for s in meas + [streams["cmd"]])
    dt_ns = int(round(dt_s * 1e9))
    # the window ends where a stream ends; the last command is held for one period, not forever
    t1 = min(min(int(s.t_ns[-1]) for s in meas), int(streams["cmd"].t_ns[-1]) + dt_ns)
    if t1 - t0 < dt_ns:
        raise McapImportError(
            f"{path}: topics overlap for {max(t1 - t0, 0) * 1e-9:.3f} s only, shorter than one step of {dt_s} s"
        )
    max_gap_ns = int(round(max_gap_s * 1e9))
    for s in meas + [streams["cmd"]]:  # each starts at or before t0
        _check_gaps(path, s, t0, t1, max_gap_ns)
    grid_ns = t0 + dt_ns * np.arange((t1 - t0) // dt_ns + 1, dtype=np.int64)
    g = (grid_ns - t0) * 1e-9
    odom, imu, js = streams["odom"], streams["imu"], streams["joint_states"]

    state = np.zeros((len(g), STATE_DIM))
    state[:, IX] = _interp(g, odom, t0, 0)
    state[:, IY] = _interp(g, odom, t0, 1)
    state[:, IPSI] = _interp(g, odom, t0, 2, angle=True)
    if zeta_from == "imu":
        zeta = _interp(g, imu, t0, 0, angle=True)
        # Same 2 pi branch as psi: the hitch angle psi - zeta starts in (-pi, pi].
        zeta += 2.0 * math.pi * np.round((state[0, IPSI] - zeta[0]) / (2.0 * math.pi))
    elif zeta_from == "hitch":
        zeta = state[:, IPSI] - _interp(g, js, t0, 0, angle=True)  # theta = psi - zeta
    else:
        raise McapImportError(f"--zeta-from must be imu or hitch, got {zeta_from!r}")
    state[:, IZETA] = zeta
    state[:, IOMEGA] = _interp(g, imu, t0, 1)

    input_meas = np.zeros((len(g), INPUT_DIM))
    input_meas[:, IV] = _interp(g, odom, t0, 3)
    input_meas[:, IDELTA] = _interp(g, js, t0, 1)

    cmd = streams["cmd"]
    k = np.searchsorted(cmd.t_ns, grid_ns, side="right") - 1  # command in force at t_k (held)
    u = np.zeros((len(g), INPUT_DIM))
    u[:, IV] = cmd.values[k, 0]
    u[:, IDELTA] = cmd.values[k, 1]

    state_true = None
    st = streams.get("state_true")
    if st is not None and st.t_ns[0] <= t0 and st.t_ns[-1] >= t1:
        state_true = np.stack([np.interp(g, (st.t_ns - t0) * 1e-9, st.values[:, j]) for j in range(STATE_DIM)], axis=1)
    return Resampled(grid_ns, state, state_true, u, input_meas)


# --------------------------------------------------------------------------------------------
# Attributes and the dataset


_GEOMETRY_KEYS = ("wheelbase_m", "l_fh_m", "l_hr_m")


@dataclass(frozen=True)
class BagOptions:
    """How one bag is read (``import-mcap``'s flags, at their defaults): the JointState names, the
    resampling, and what to record where the bag does not say (trailer, payload, friction, terrain,
    seed; ``params_json``: a custom robot's ``SystemParams``)."""

    dt: float = DEFAULT_DT_S
    max_gap: float = DEFAULT_MAX_GAP_S
    zeta_from: Literal["imu", "hitch"] = "imu"
    hitch_joint: str = R.HITCH_JOINT
    steer_joint: str = R.STEER_JOINT
    trailer: str | None = None
    payload: float | None = None
    params_json: str | None = None
    friction: float | None = None
    terrain: str | None = None
    seed: int | None = None

    @classmethod
    def from_namespace(cls, ns: argparse.Namespace) -> BagOptions:
        """The record of a parsed ``import-mcap`` command line."""
        return cls(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(cls)})


def check_flag_values(opts: BagOptions) -> None:
    """Refuse flag values that are not physical, before any bag is read (one line each)."""
    if opts.trailer is not None and opts.trailer not in TRAILERS:
        raise McapImportError(f"--trailer: unknown trailer {opts.trailer!r}; valid: {', '.join(TRAILERS)}")
    if opts.payload is not None:
        try:
            check_payload_kg(opts.payload, "--payload")
        except TwinConfigError as exc:
            raise McapImportError(str(exc)) from None
    if opts.friction is not None and not (math.isfinite(opts.friction) and 0.0 < opts.friction <= FRICTION_MAX):
        raise McapImportError(f"--friction must be in (0, {FRICTION_MAX:g}], got {opts.friction:g}")
    if opts.seed is not None and opts.seed < 0:
        raise McapImportError(f"--seed must be >= 0, got {opts.seed}")
    if not (math.isfinite(opts.dt) and 0.0 < opts.dt <= 10.0):
        raise McapImportError(f"--dt must be in (0, 10] s, got {opts.dt:g}")
    if not (math.isfinite(opts.max_gap) and opts.max_gap > 0.0):
        raise McapImportError(f"--max-gap must be a positive number of seconds, got {opts.max_gap:g}")


def _contradiction(path, what: str, bag_value: Any, flag: str, flag_value: Any) -> McapImportError:
    return McapImportError(
        f"{path}: the bag's metadata says {what} {bag_value}; {flag} {flag_value} contradicts "
        f"it (the flags only fill in what a bag does not say)"
    )


def _params_from(meta: dict[str, str], opts: BagOptions, path) -> dict[str, Any]:
    """The robot/trailer geometry: the bag's own ``params`` record wins; ``--trailer`` /
    ``--params-json`` apply only to a bag without one (a real robot's), and must agree with it."""
    params: dict[str, Any] = {}
    if "params" in meta:
        try:
            params = json.loads(meta["params"])
        except ValueError as exc:
            raise McapImportError(f"{path}: bag metadata 'params' is not JSON ({one_line_reason(exc)})") from None
        if not isinstance(params, dict):
            raise McapImportError(f"{path}: bag metadata 'params' is not a JSON object")
    flagged: dict[str, Any] | None = None
    flag = ""
    if opts.params_json:
        try:
            flagged = json.loads(Path(opts.params_json).read_text())
        except (OSError, ValueError) as exc:
            raise McapImportError(f"{opts.params_json}: cannot read params JSON ({one_line_reason(exc)})") from None
        if not isinstance(flagged, dict):
            raise McapImportError(f"{opts.params_json}: params JSON is not an object")
        flag = f"--params-json {opts.params_json}"
    if opts.trailer:
        if params and str(params.get("trailer")) != opts.trailer:
            raise _contradiction(path, "trailer", params.get("trailer"), "--trailer", opts.trailer)
        if not params:
            flagged = system_params(
                opts.trailer, payload_kg=opts.payload if opts.payload is not None else 0.0
            ).to_dict()
            flag = f"--trailer {opts.trailer}"
    if params and flagged is not None:
        for key in ("trailer",) + _GEOMETRY_KEYS:
            if key in flagged and key in params and flagged[key] != params[key]:
                raise _contradiction(path, key, params[key], flag, f"({key} {flagged[key]})")
    elif flagged is not None:
        params = flagged
    missing = [k for k in ("trailer",) + _GEOMETRY_KEYS if k not in params]
    if missing:
        raise McapImportError(
            f"{path}: bag has no trailer_twin params; pass --trailer NAME [--payload KG] "
            f"or --params-json FILE (python -m twin info output)"
        )
    return params


def _bag_payload(meta: dict[str, str], params: dict[str, Any], info: dict[str, Any], args, path) -> float:
    """The payload: the bag's (its params record, else its run info); ``--payload`` only where the bag
    says none, or the same."""
    bag_payload = params.get("payload_kg", info.get("payload_kg"))
    if args.payload is not None:
        bag_own = json.loads(meta["params"]).get("payload_kg") if "params" in meta else None
        if bag_own is None:
            bag_own = info.get("payload_kg")
        if bag_own is not None and float(bag_own) != float(args.payload):
            raise _contradiction(path, "payload_kg", f"{float(bag_own):g}", "--payload", f"{args.payload:g}")
        return float(args.payload)
    return float(bag_payload) if bag_payload is not None else 0.0


def _bag_or_flag(info: dict[str, Any], args, path, key: str, typ: type) -> Any:
    """``friction`` / ``terrain`` / ``seed``: the bag's run info, else the flag; both: they must agree."""
    flag_val = getattr(args, key)
    val = info.get(key)
    if val is not None and flag_val is not None and typ(val) != typ(flag_val):
        raise _contradiction(path, key, val, f"--{key}", flag_val)
    if val is None:
        val = flag_val
    if val is None:
        raise McapImportError(f"{path}: bag metadata does not say its {key}; pass --{key}")
    try:
        return typ(val)
    except (TypeError, ValueError):
        raise McapImportError(f"{path}: bag metadata {key} {val!r} is not a {typ.__name__}") from None


def trajectory_meta(meta: dict[str, str], opts: BagOptions, path) -> tuple[TrajectoryMeta, dict[str, Any]]:
    """What the bag was run with (:class:`datagen.io.TrajectoryMeta`, checked like a dataset's) and the
    provenance attributes (``source_*``)."""
    check_flag_values(opts)
    params = _params_from(meta, opts, path)
    try:
        info = json.loads(meta.get("run_info", "{}"))
    except ValueError as exc:
        raise McapImportError(f"{path}: bag metadata 'run_info' is not JSON ({one_line_reason(exc)})") from None
    if not isinstance(info, dict):
        raise McapImportError(f"{path}: bag metadata 'run_info' is not a JSON object")
    try:
        geometry = {k: float(params[k]) for k in _GEOMETRY_KEYS}
        payload_kg = _bag_payload(meta, params, info, opts, path)
    except (TypeError, ValueError) as exc:
        raise McapImportError(f"{path}: bad trailer_twin params ({one_line_reason(exc)})") from None
    values = {
        "trailer": str(params["trailer"]),
        "payload_kg": payload_kg,
        **geometry,
        **{
            key: _bag_or_flag(info, opts, path, key, typ)
            for key, typ in (("friction", float), ("terrain", str), ("seed", int))
        },
    }
    try:
        record = TrajectoryMeta.from_attrs(values, str(path))
    except DatasetError as exc:
        raise McapImportError(str(exc)) from None
    extra = {f"source_{key}": str(info[key]) for key in ("scenario", "trajectory_id") if key in info}
    extra["source_bag"] = str(Path(path).name)
    return record, extra


def trajectory_attrs(meta: dict[str, str], opts: BagOptions, path) -> dict[str, Any]:
    """A bag's trajectory attributes: :func:`trajectory_meta`'s record, then its provenance."""
    record, extra = trajectory_meta(meta, opts, path)
    return {**record.to_attrs(), **extra}


def import_bag(path: str | Path, opts: BagOptions, topics: dict[str, str]):
    """One bag -> ``datagen.io.Trajectory`` (id from the file name)."""
    meta = bag_metadata(path)
    attrs = trajectory_attrs(meta, opts, path)
    streams = read_streams(path, topics, (opts.hitch_joint, opts.steer_joint))
    rs = resample(path, streams, opts.dt, opts.max_gap, opts.zeta_from)
    attrs["start_time_ns"] = int(rs.t_ns[0])
    if rs.state_true is None:
        attrs["state_true_source"] = "measured"
    t = (rs.t_ns - rs.t_ns[0]) * 1e-9
    tid = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(path).stem) or "bag"
    return Trajectory(
        id=tid,
        t=t,
        state=rs.state,
        state_true=rs.state if rs.state_true is None else rs.state_true,
        input=rs.input,
        input_meas=rs.input_meas,
        attrs=attrs,
    )


def parse_topics(items: Sequence[str] | None) -> dict[str, str]:
    """``["odom=/robot/odom", "imu=/imu/data"]`` (or comma-joined) -> full key -> topic map."""
    topics = {k: spec.topic for k, spec in R.TOPICS.items()}
    for item in items or []:
        for part in filter(None, item.split(",")):
            if "=" not in part:
                raise McapImportError(
                    f"--topics: expected key=/topic, got {part!r} (keys: {', '.join(REQUIRED_KEYS + OPTIONAL_KEYS)})"
                )
            key, topic = (s.strip() for s in part.split("=", 1))
            if key not in REQUIRED_KEYS + OPTIONAL_KEYS:
                raise McapImportError(
                    f"--topics: unknown key {key!r} (keys: {', '.join(REQUIRED_KEYS + OPTIONAL_KEYS)})"
                )
            topics[key] = topic
    return topics


class _OneLineParser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, not argparse's usage block
        print(f"import-mcap: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    ap = _OneLineParser(
        prog="python -m datagen import-mcap",
        description="Turn ROS 2 MCAP bags (twin or real robot) into a schema-v1 dataset.",
    )
    ap.add_argument("bags", nargs="+", metavar="BAG.mcap")
    ap.add_argument("--out", required=True, help="output .h5 dataset")
    ap.add_argument(
        "--topics",
        nargs="*",
        metavar="KEY=/TOPIC",
        help="remap topics: " + ", ".join(f"{k}={R.TOPICS[k].topic}" for k in REQUIRED_KEYS + OPTIONAL_KEYS),
    )
    ap.add_argument("--dt", type=float, default=DEFAULT_DT_S, help=f"resampling period [s] (default {DEFAULT_DT_S:g})")
    ap.add_argument(
        "--max-gap",
        type=float,
        default=DEFAULT_MAX_GAP_S,
        help="refuse a stream silent for longer than this [s] (default 0.5)",
    )
    ap.add_argument(
        "--zeta-from",
        choices=("imu", "hitch"),
        default="imu",
        help="trailer yaw from the hitch IMU orientation or psi - hitch angle",
    )
    ap.add_argument(
        "--trailer",
        help=f"trailer name when the bag has no trailer_twin params (real robot); one of: {', '.join(TRAILERS)}",
    )
    ap.add_argument("--payload", type=float, help="payload [kg] (overrides the bag's)")
    ap.add_argument("--params-json", help="SystemParams JSON (python -m twin info) for a custom robot")
    ap.add_argument("--friction", type=float, help="floor friction (when the bag does not say)")
    ap.add_argument("--terrain", help="terrain label (when the bag does not say), e.g. flat or lab_floor")
    ap.add_argument("--seed", type=int, help="seed attribute (when the bag does not say)")
    ap.add_argument("--hitch-joint", default=R.HITCH_JOINT, help="JointState name of the hitch angle")
    ap.add_argument("--steer-joint", default=R.STEER_JOINT, help="JointState name of the steering angle")
    ap.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    return ap


def import_mcap(
    bags: Sequence[str],
    out_path: str,
    opts: BagOptions,
    topic_map: Sequence[str] | None = None,
    overwrite: bool = False,
) -> Path:
    """Every bag -> one schema-v1 dataset at ``out_path`` (``topic_map``: ``--topics`` remaps)."""
    check_flag_values(opts)
    out = check_writable(out_path, overwrite)
    topics = parse_topics(topic_map)
    trajs = []
    seen: set[str] = set()
    for k, bag in enumerate(bags, 1):
        tr = import_bag(bag, opts, topics)
        if len(bags) > 1:  # progress for a long import (one line per bag)
            print(f"import-mcap: read {bag} ({k}/{len(bags)}, {len(tr)} steps)", file=sys.stderr, flush=True)
        base, i = tr.id, 1
        while tr.id in seen:
            i += 1
            tr.id = f"{base}_{i}"
        seen.add(tr.id)
        trajs.append(tr)
    config = {
        "source": "import-mcap",
        "bags": [str(b) for b in bags],
        "topics": topics,
        "dt_s": opts.dt,
        "max_gap_s": opts.max_gap,
        "zeta_from": opts.zeta_from,
    }
    ds = Dataset(dt_s=float(opts.dt), config=config, trajectories=trajs, generator="trailer-twin datagen import-mcap")
    return write_dataset(out, ds, overwrite=overwrite)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(list(argv) if argv is not None else None)
    try:
        with graceful_shutdown():
            out = import_mcap(args.bags, args.out, BagOptions.from_namespace(args), args.topics, args.overwrite)
    except Interrupted as exc:
        print(f"import-mcap: {exc.message()}; no dataset written ({args.out} untouched)", file=sys.stderr)
        return exc.exit_code
    except (McapImportError, DatasetError, OSError, ValueError) as exc:  # ValueError: TwinConfigError
        print(f"import-mcap: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return 2

    ds = read_dataset(out)
    steps = sum(len(t) for t in ds.trajectories)
    print(
        f"import-mcap: wrote {out} ({counted(len(ds.trajectories), 'trajectory')}, {counted(steps, 'step')} "
        f"at dt={ds.dt_s} s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
