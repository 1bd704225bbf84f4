"""ROS 2 message definitions, topic names and message builders shared by every MCAP writer and reader.

One place for the ROS 2 side of the recordings: ``nav.recording`` (closed-loop runs),
``datagen.mcap_export`` (dataset rollouts) and ``datagen.mcap_import`` (bags -> datasets) all take
their schema texts, topic names, frame ids and joint names from here, so a twin run, a recorded
rollout and a real robot bag share one layout. It lives in ``datagen`` because the arrows point
``nav -> training -> datagen -> twin``: the importer must not import ``nav``.

Schema texts are complete ``ros2msg`` definitions in the concatenated form rosbag2 writes: the
top-level message, then one ``====...\\nMSG: pkg/Type`` block per dependency (depth first, each once),
so ``mcap_ros2``, Foxglove and ROS 2 tools decode them without any installed message packages.
Messages are built as plain dicts (what ``mcap_ros2.writer.Writer.write_message`` encodes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

# --------------------------------------------------------------------------------------------
# Message definitions (ROS 2 Humble+ field lists; comments dropped, constants kept where used).
# Types inside a definition are written as in the .msg files: bare names are in the same package.

MSG_DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride",
    "std_msgs/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset",
    "std_msgs/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data",
    "std_msgs/String": "string data",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\nTwist twist",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped": ("std_msgs/Header header\nstring child_frame_id\nTransform transform"),
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist"
    ),
    "nav_msgs/MapMetaData": (
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n"
        "geometry_msgs/Pose origin"
    ),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nMapMetaData info\nint8[] data",
    "sensor_msgs/Imu": (
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance"
    ),
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort"
    ),
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities"
    ),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "ackermann_msgs/AckermannDrive": (
        "float32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\nfloat32 acceleration\nfloat32 jerk"
    ),
    "ackermann_msgs/AckermannDriveStamped": "std_msgs/Header header\nAckermannDrive drive",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "rosgraph_msgs/Clock": "builtin_interfaces/Time clock",
    # ROS 2's graph (rmw_dds_common 4.0): what ``ros2 node list`` reads from ``ros_discovery_info``;
    # the strings are bounded (<= 256) there, which changes nothing on the wire
    "rmw_dds_common/Gid": "char[16] data",
    "rmw_dds_common/NodeEntitiesInfo": (
        "string node_namespace\nstring node_name\nGid[] reader_gid_seq\nGid[] writer_gid_seq"
    ),
    "rmw_dds_common/ParticipantEntitiesInfo": "Gid gid\nNodeEntitiesInfo[] node_entities_info_seq",
    "visualization_msgs/UVCoordinate": "float64 u\nfloat64 v",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data",
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
        "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
        "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
        "int32 ARROW_STRIP=12\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\n"
        "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n"
        "string texture_resource\nsensor_msgs/CompressedImage texture\n"
        "UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n"
        "bool mesh_use_embedded_materials"
    ),
    "visualization_msgs/MarkerArray": "Marker[] markers",
}

_PRIMITIVES = frozenset(
    [
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    ]
)
_SEPARATOR = "=" * 80

MARKER_CUBE, MARKER_CYLINDER, MARKER_LINE_STRIP, MARKER_POINTS = 1, 3, 4, 8
MARKER_ADD, MARKER_DELETEALL = 0, 3


def short_type(type_name: str) -> str:
    """``"nav_msgs/msg/Odometry"`` -> ``"nav_msgs/Odometry"``."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 2:
        return type_name
    raise KeyError(f"not a ROS 2 message type name: {type_name!r}")


@dataclass(frozen=True)
class MsgField:
    """One field of a ros2msg definition (constants are not fields)."""

    name: str
    base: str  # primitive name, or the package-qualified complex type
    size: int | None  # None scalar, -1 unbounded sequence, N fixed array
    complex: bool
    default: Any  # a primitive's default from the definition (numbers converted), else None


def message_fields(short_name: str) -> list[MsgField]:
    """The fields of one definition of :data:`MSG_DEFINITIONS`, in order (the one parser of the
    definitions: schemas here, CDR encoders in :mod:`ros2wire.cdr`, DDS types in :mod:`ros2wire.dds`)."""
    pkg = short_name.split("/")[0]
    out: list[MsgField] = []
    for raw in MSG_DEFINITIONS[short_name].splitlines():
        line = raw.split("#")[0].strip()
        if not line:
            continue
        parts = line.split()
        if "=" in parts[1]:
            continue  # constant (``int32 ADD=0``)
        ftype, fname = parts[0], parts[1]
        size: int | None = None
        if ftype.endswith("]"):
            base, _, n = ftype[:-1].partition("[")
            ftype, size = base, (int(n) if n else -1)
        is_complex = ftype not in _PRIMITIVES
        if is_complex and "/" not in ftype:
            ftype = f"{pkg}/{ftype}"
        default: Any = None
        if len(parts) > 2 and not is_complex:
            text = parts[2]
            default = text if ftype == "string" else float(text) if ftype.startswith("float") else int(text)
        out.append(MsgField(fname, ftype, size, is_complex, default))
    return out


def _dependencies(short_name: str) -> list[str]:
    """Complex field types of one definition, fully qualified, in field order."""
    return [f.base for f in message_fields(short_name) if f.complex]


def schema_text(type_name: str) -> str:
    """Complete ros2msg schema for ``type_name`` (``pkg/msg/Type`` or ``pkg/Type``).

    The top-level definition first, then every dependency once, depth first, each behind the
    80-``=`` separator and a ``MSG: pkg/Type`` line (the rosbag2 / Foxglove convention).
    """
    top = short_type(type_name)
    if top not in MSG_DEFINITIONS:
        raise KeyError(f"no message definition for {type_name!r}")
    order: list[str] = []

    def visit(name: str) -> None:
        for dep in _dependencies(name):
            if dep not in MSG_DEFINITIONS:
                raise KeyError(f"{name}: dependency {dep} has no definition")
            if dep != top and dep not in order:
                order.append(dep)
                visit(dep)

    visit(top)
    blocks = [MSG_DEFINITIONS[top]]
    blocks += [f"{_SEPARATOR}\nMSG: {dep}\n{MSG_DEFINITIONS[dep]}" for dep in order]
    return "\n".join(blocks) + "\n"


# --------------------------------------------------------------------------------------------
# Topics and frames


@dataclass(frozen=True)
class TopicSpec:
    topic: str
    type: str  # full ROS 2 type name, e.g. "nav_msgs/msg/Odometry"
    what: str  # one line for the README table


# key -> spec. The keys are what ``--topics key=/name`` remaps in ``import-mcap``.
TOPICS: dict[str, TopicSpec] = {
    "odom": TopicSpec(
        "/odom",
        "nav_msgs/msg/Odometry",
        "vehicle rear-axle pose (x_f, y_f, psi) in map; twist: measured v, kinematic yaw rate",
    ),
    "imu": TopicSpec(
        "/hitch/imu",
        "sensor_msgs/msg/Imu",
        "hitch IMU on the trailer: orientation = trailer yaw zeta, angular_velocity.z = omega_zeta",
    ),
    "joint_states": TopicSpec(
        "/joint_states",
        "sensor_msgs/msg/JointState",
        "measured hitch angle theta and virtual steering angle delta (rad)",
    ),
    "cmd": TopicSpec(
        "/cmd_ackermann",
        "ackermann_msgs/msg/AckermannDriveStamped",
        "command: speed = v, steering_angle = delta, held until the next one",
    ),
    "scan": TopicSpec("/scan", "sensor_msgs/msg/LaserScan", "2D LiDAR sweep in the lidar frame"),
    "tf": TopicSpec(
        "/tf", "tf2_msgs/msg/TFMessage", "map->base_link, map->trailer (each tick), base_link->lidar (each scan)"
    ),
    "tf_static": TopicSpec(
        "/tf_static", "tf2_msgs/msg/TFMessage", "base_link->lidar, the LiDAR's mount, once (before the first scan)"
    ),
    "markers": TopicSpec(
        "/nav/markers",
        "visualization_msgs/msg/MarkerArray",
        "planner view: obstacle circles, reference path, MPC horizon (vehicle and trailer)",
    ),
    "footprints": TopicSpec(
        "/nav/footprints",
        "visualization_msgs/msg/MarkerArray",
        "vehicle and trailer footprints (boxes) and tow bar, each tick",
    ),
    "map": TopicSpec("/map", "nav_msgs/msg/OccupancyGrid", "occupancy grid the planner used (when it changes)"),
    "state": TopicSpec(
        "/trailer_twin/state",
        "std_msgs/msg/Float64MultiArray",
        "measured state [x_f, y_f, psi, zeta, omega_zeta] (psi, zeta unwrapped)",
    ),
    "state_true": TopicSpec(
        "/trailer_twin/state_true",
        "std_msgs/msg/Float64MultiArray",
        "ground-truth state (twin only; absent on a real robot)",
    ),
    "obstacles_true": TopicSpec(
        "/trailer_twin/obstacles_true",
        "std_msgs/msg/Float64MultiArray",
        "ground-truth moving obstacles (D, 3) [x, y, r], row-major (twin only)",
    ),
    "horizon": TopicSpec(
        "/nav/mpc/horizon", "std_msgs/msg/Float64MultiArray", "MPC predicted states (N+1, 5), row-major"
    ),
    "omega_pred": TopicSpec(
        "/nav/mpc/omega_pred",
        "std_msgs/msg/Float64MultiArray",
        "MPC predicted trailer yaw rate over the horizon (N,), step 1..N",
    ),
    "mpc_stats": TopicSpec(
        "/nav/mpc/stats",
        "std_msgs/msg/Float64MultiArray",
        "[s_e, sigma_w, solve_ms, ok] of each solve (ok = 1 when status is ok)",
    ),
    "mpc_status": TopicSpec("/nav/mpc/status", "std_msgs/msg/String", "solver status string"),
}

MPC_STATS_LABELS: tuple[str, ...] = ("s_e", "sigma_w", "solve_ms", "ok")
HITCH_JOINT = "hitch_joint"  # JointState name of the measured hitch angle theta
STEER_JOINT = "steering_joint"  # JointState name of the virtual (bicycle) steering angle delta
METADATA_NAME = "trailer_twin"  # MCAP metadata record holding params / run info (str -> str)


@dataclass(frozen=True)
class FrameIds:
    """TF frame ids. ``base_link`` is the rear-axle centre (ROS Ackermann convention, x forward)."""

    map: str = "map"
    base_link: str = "base_link"
    lidar: str = "lidar"
    trailer: str = "trailer"  # trailer reference point x_r (footprint centre), x along e_zeta


# --------------------------------------------------------------------------------------------
# Small conversions


def ns_from_s(t_s: float, t0_ns: int = 0) -> int:
    """Seconds since the run start -> integer nanoseconds on the bag's clock."""
    return int(t0_ns) + int(round(float(t_s) * 1e9))


def stamp(t_ns: int) -> dict[str, int]:
    """builtin_interfaces/Time from integer nanoseconds."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": int(sec), "nanosec": int(nsec)}


def stamp_ns(st: Any) -> int:
    """Integer nanoseconds from a decoded builtin_interfaces/Time."""
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def header(t_ns: int, frame_id: str) -> dict[str, Any]:
    return {"stamp": stamp(t_ns), "frame_id": frame_id}


def quat_from_yaw(yaw_rad: float) -> dict[str, float]:
    """Rotation about +z by ``yaw_rad`` as geometry_msgs/Quaternion."""
    h = 0.5 * float(yaw_rad)
    return {"x": 0.0, "y": 0.0, "z": math.sin(h), "w": math.cos(h)}


def yaw_from_quat(q: Any) -> float:
    """Yaw (rotation about +z, wrapped) of a quaternion (ZYX convention; any roll/pitch ignored)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _point(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def pose2d(x: float, y: float, yaw: float, z: float = 0.0) -> dict[str, Any]:
    return {"position": _point(x, y, z), "orientation": quat_from_yaw(yaw)}


# --------------------------------------------------------------------------------------------
# Message builders (plain dicts in the field layout above)


def odometry_msg(
    t_ns: int, frames: FrameIds, x_m: float, y_m: float, yaw_rad: float, v_m_s: float, yaw_rate_rad_s: float
) -> dict[str, Any]:
    """nav_msgs/Odometry: pose of base_link in map, twist in base_link."""
    return {
        "header": header(t_ns, frames.map),
        "child_frame_id": frames.base_link,
        "pose": {"pose": pose2d(x_m, y_m, yaw_rad), "covariance": [0.0] * 36},
        "twist": {
            "twist": {"linear": _point(v_m_s, 0.0), "angular": _point(0.0, 0.0, yaw_rate_rad_s)},
            "covariance": [0.0] * 36,
        },
    }


def imu_msg(t_ns: int, frames: FrameIds, yaw_rad: float, yaw_rate_rad_s: float) -> dict[str, Any]:
    """sensor_msgs/Imu of the hitch IMU: trailer yaw and yaw rate; no acceleration (cov[0] = -1)."""
    return {
        "header": header(t_ns, frames.trailer),
        "orientation": quat_from_yaw(yaw_rad),
        "orientation_covariance": [0.0] * 9,
        "angular_velocity": _point(0.0, 0.0, yaw_rate_rad_s),
        "angular_velocity_covariance": [0.0] * 9,
        "linear_acceleration": _point(0.0, 0.0, 0.0),
        "linear_acceleration_covariance": [-1.0] + [0.0] * 8,  # REP 145: not provided
    }


def joint_state_msg(t_ns: int, frames: FrameIds, hitch_rad: float, steer_rad: float) -> dict[str, Any]:
    return {
        "header": header(t_ns, frames.base_link),
        "name": [HITCH_JOINT, STEER_JOINT],
        "position": [float(hitch_rad), float(steer_rad)],
        "velocity": [],
        "effort": [],
    }


def ackermann_msg(t_ns: int, frames: FrameIds, v_m_s: float, delta_rad: float) -> dict[str, Any]:
    return {
        "header": header(t_ns, frames.base_link),
        "drive": {
            "steering_angle": float(delta_rad),
            "steering_angle_velocity": 0.0,
            "speed": float(v_m_s),
            "acceleration": 0.0,
            "jerk": 0.0,
        },
    }


def laser_scan_msg(
    t_ns: int,
    frames: FrameIds,
    angle_min_rad: float,
    angle_increment_rad: float,
    range_min_m: float,
    range_max_m: float,
    ranges,
    scan_time_s: float,
) -> dict[str, Any]:
    rs = [float(r) for r in ranges]
    return {
        "header": header(t_ns, frames.lidar),
        "angle_min": float(angle_min_rad),
        "angle_max": float(angle_min_rad + angle_increment_rad * max(len(rs) - 1, 0)),
        "angle_increment": float(angle_increment_rad),
        "time_increment": 0.0,
        "scan_time": float(scan_time_s),
        "range_min": float(range_min_m),
        "range_max": float(range_max_m),
        "ranges": rs,
        "intensities": [],
    }


def transform_stamped(t_ns: int, parent: str, child: str, x_m: float, y_m: float, yaw_rad: float) -> dict[str, Any]:
    return {
        "header": header(t_ns, parent),
        "child_frame_id": child,
        "transform": {"translation": _point(x_m, y_m), "rotation": quat_from_yaw(yaw_rad)},
    }


def tf_msg(transforms: list[dict[str, Any]]) -> dict[str, Any]:
    return {"transforms": transforms}


def float64_array_msg(
    values, labels: tuple[str, ...] | None = None, shape: tuple[int, ...] | None = None
) -> dict[str, Any]:
    """std_msgs/Float64MultiArray; ``labels`` name the columns of a vector (stored in dim[0].label
    joined by ``,``), ``shape`` lays out a matrix row-major."""
    flat = [float(v) for v in values]
    if shape is None:
        shape = (len(flat),)
    dims = []
    stride = len(flat)
    for i, n in enumerate(shape):
        label = ",".join(labels) if (labels is not None and i == len(shape) - 1) else f"dim{i}"
        dims.append({"label": label, "size": int(n), "stride": int(stride)})
        stride = stride // max(int(n), 1)
    return {"layout": {"dim": dims, "data_offset": 0}, "data": flat}


def string_msg(text: str) -> dict[str, str]:
    return {"data": str(text)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def marker(
    t_ns: int,
    frame: str,
    ns: str,
    mid: int,
    mtype: int,
    *,
    pose=None,
    scale=(1.0, 1.0, 1.0),
    rgba=(1.0, 1.0, 1.0, 1.0),
    points=None,
    action: int = MARKER_ADD,
) -> dict[str, Any]:
    """visualization_msgs/Marker (unused texture / mesh fields left empty)."""
    return {
        "header": header(t_ns, frame),
        "ns": ns,
        "id": int(mid),
        "type": int(mtype),
        "action": int(action),
        "pose": pose if pose is not None else pose2d(0.0, 0.0, 0.0),
        "scale": _point(*scale),
        "color": color(*rgba),
        "lifetime": {"sec": 0, "nanosec": 0},
        "frame_locked": False,
        "points": [_point(p[0], p[1], p[2] if len(p) > 2 else 0.0) for p in (points if points is not None else [])],
        "colors": [],
        "texture_resource": "",
        "texture": {"header": header(0, ""), "format": "", "data": b""},
        "uv_coordinates": [],
        "text": "",
        "mesh_resource": "",
        "mesh_file": {"filename": "", "data": b""},
        "mesh_use_embedded_materials": False,
    }


def delete_all_marker(t_ns: int, frame: str) -> dict[str, Any]:
    return marker(t_ns, frame, "", 0, MARKER_CUBE, action=MARKER_DELETEALL)


def occupancy_grid_msg(t_ns: int, frames: FrameIds, origin_xy, resolution_m: float, occupied) -> dict[str, Any]:
    """nav_msgs/OccupancyGrid from a bool (ny, nx) array (100 = occupied, 0 = free)."""
    import numpy as np

    occ = np.asarray(occupied, dtype=bool)
    ny, nx = occ.shape
    data = np.where(occ, 100, 0).astype(np.int8).ravel()
    return {
        "header": header(t_ns, frames.map),
        "info": {
            "map_load_time": stamp(t_ns),
            "resolution": float(resolution_m),
            "width": int(nx),
            "height": int(ny),
            "origin": pose2d(float(origin_xy[0]), float(origin_xy[1]), 0.0),
        },
        "data": data.tolist(),
    }
