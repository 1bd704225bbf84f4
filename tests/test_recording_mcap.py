"""McapRecorder: a synthetic run written to MCAP and read back with the generic mcap reader and the
ROS 2 decoder (topics, types, counts, monotonic stamps, values), complete ros2msg schemas, atomic
writes."""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string
from mcap_ros2.decoder import DecoderFactory
from test_recording_synth import PARAMS, RUN_INFO, play, synthetic_run

from nav.recording import McapRecorder, MultiRecorder, NullRecorder
from ros2wire import msgs as R
from twin.geometry import trailer_xy as trailer_point
from twin.state import IOMEGA, IPSI, IX, IY, IZETA, wrap_angle

REPO = Path(__file__).resolve().parents[1]

N_STEPS = 40
EXPECTED_TYPES = {
    "/odom": "nav_msgs/msg/Odometry",
    "/hitch/imu": "sensor_msgs/msg/Imu",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/cmd_ackermann": "ackermann_msgs/msg/AckermannDriveStamped",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/nav/markers": "visualization_msgs/msg/MarkerArray",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/trailer_twin/state": "std_msgs/msg/Float64MultiArray",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    truth, events = synthetic_run(N_STEPS)
    rec = McapRecorder(path, PARAMS, run_info=RUN_INFO)
    play(events, rec)
    return path, events, rec.counts


def _observations(events):
    return [m for k, m in events if k == "observation"]


def test_generic_reader_sees_ros2_profile_topics_types_and_counts(run):
    path, events, counts = run
    n_obs = len(_observations(events))
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        topics = {ch.topic: ch for ch in summary.channels.values()}
        for topic, typ in EXPECTED_TYPES.items():
            assert topic in topics, topic
            ch = topics[topic]
            assert ch.message_encoding == "cdr"
            schema = summary.schemas[ch.schema_id]
            assert schema.name == typ and schema.encoding == "ros2msg"
        per_channel = summary.statistics.channel_message_counts
        got = {ch.topic: per_channel[cid] for cid, ch in summary.channels.items()}
        assert got == counts
        assert got["/odom"] == got["/hitch/imu"] == got["/joint_states"] == n_obs
        assert got["/scan"] == n_obs and got["/cmd_ackermann"] == N_STEPS and got["/nav/markers"] == N_STEPS
        assert got["/tf"] == 2 * n_obs  # map->base_link + map->trailer per tick, base_link->lidar per scan
        assert got["/tf_static"] == 1  # the LiDAR's mount, once
        assert got["/map"] == 1  # a fresh grid object each plan, same content: published once
        # stamps: non-decreasing per topic in file order, exactly the run's tick times
        last: dict[str, int] = {}
        times: dict[str, list[int]] = defaultdict(list)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            assert message.log_time >= last.get(channel.topic, -1), channel.topic
            last[channel.topic] = message.log_time
            times[channel.topic].append(message.log_time)
        obs_ns = [round(o.t_s * 1e9) for o in _observations(events)]
        assert times["/odom"] == obs_ns
        assert np.all(np.diff(times["/odom"]) == 100_000_000)


def test_ros2_decoder_reads_values_back(run):
    path, events, _ = run
    obs = _observations(events)
    cmds = [m for k, m in events if k == "command"]
    decoded = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
            decoded[channel.topic].append((message.log_time, msg))
    for o, (t_ns, od) in zip(obs, decoded["/odom"], strict=False):
        assert R.stamp_ns(od.header.stamp) == t_ns
        assert od.header.frame_id == "map" and od.child_frame_id == "base_link"
        assert od.pose.pose.position.x == o.state[IX] and od.pose.pose.position.y == o.state[IY]
        assert math.isclose(R.yaw_from_quat(od.pose.pose.orientation), wrap_angle(o.state[IPSI]), abs_tol=1e-12)
        assert od.twist.twist.linear.x == o.input_meas[0]
    for o, (_, imu) in zip(obs, decoded["/hitch/imu"], strict=False):
        assert math.isclose(R.yaw_from_quat(imu.orientation), o.imu_yaw_rad, abs_tol=1e-12)
        assert imu.angular_velocity.z == o.imu_yaw_rate_rad_s
    for o, (_, js) in zip(obs, decoded["/joint_states"], strict=False):
        assert list(js.name) == [R.HITCH_JOINT, R.STEER_JOINT]
        assert list(js.position) == [o.hitch_angle_rad, o.input_meas[1]]
    for c, (t_ns, ak) in zip(cmds, decoded["/cmd_ackermann"], strict=False):
        assert t_ns == round(c.t_s * 1e9)
        assert math.isclose(ak.drive.speed, c.v_m_s, rel_tol=1e-6)
        assert math.isclose(ak.drive.steering_angle, c.delta_rad, rel_tol=1e-6)
    o, (_, sc) = obs[3], decoded["/scan"][3]
    assert sc.header.frame_id == "lidar" and len(sc.ranges) == len(o.scan.ranges)
    assert np.array_equal(np.isinf(sc.ranges), np.isinf(o.scan.ranges))
    assert np.allclose(
        np.asarray(sc.ranges)[np.isfinite(o.scan.ranges)], o.scan.ranges[np.isfinite(o.scan.ranges)], rtol=1e-6
    )
    # TF: map->base_link and map->trailer each tick; map->base_link->lidar lands on the scan's pose
    tfs = {}
    for t_ns, m in decoded["/tf"]:
        for tr in m.transforms:
            tfs[(t_ns, tr.header.frame_id, tr.child_frame_id)] = tr.transform
    t3 = round(o.t_s * 1e9)
    base, mount = tfs[(t3, "map", "base_link")], tfs[(t3, "base_link", "lidar")]
    yaw_b = R.yaw_from_quat(base.rotation)
    lx = base.translation.x + math.cos(yaw_b) * mount.translation.x - math.sin(yaw_b) * mount.translation.y
    ly = base.translation.y + math.sin(yaw_b) * mount.translation.x + math.cos(yaw_b) * mount.translation.y
    assert np.allclose([lx, ly], o.scan.lidar_pose[:2], atol=1e-9)
    # /tf_static: base_link->lidar once, at the first scan, equal to that scan's transform on /tf
    [(t_static, st)] = decoded["/tf_static"]
    [static] = st.transforms
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", "lidar")
    first = tfs[(t_static, "base_link", "lidar")]
    assert static.transform.translation.x == first.translation.x and static.transform.rotation.w == first.rotation.w
    tr = tfs[(t3, "map", "trailer")]
    assert np.allclose([tr.translation.x, tr.translation.y], trailer_point(o.state, PARAMS), atol=1e-12)
    assert math.isclose(R.yaw_from_quat(tr.rotation), wrap_angle(o.state[IZETA]), abs_tol=1e-12)
    # markers: DELETEALL, then the two real obstacles (padding row r = 0 dropped), path and horizon
    _, ma = decoded["/nav/markers"][0]
    ns = [m.ns for m in ma.markers]
    assert ma.markers[0].action == R.MARKER_DELETEALL
    assert ns.count("obstacles") == 2 and "reference_path" in ns and "mpc_horizon" in ns
    cyl = [m for m in ma.markers if m.ns == "obstacles"][0]
    assert cyl.type == R.MARKER_CYLINDER and math.isclose(cyl.scale.x, 0.8)
    # the state vector topic carries the unwrapped state bit for bit
    _, st = decoded["/trailer_twin/state"][-1]
    assert np.array_equal(np.asarray(st.data), obs[-1].state) and st.layout.dim[0].label.startswith("x_f")
    assert obs[-1].state[IPSI] > math.pi  # (unwrapped)
    _, om = decoded["/nav/mpc/omega_pred"][0]
    plans = [m for k, m in events if k == "plan"]
    assert np.array_equal(np.asarray(om.data), plans[0].omega_pred)
    assert np.isfinite(obs[0].state[IOMEGA])


def test_schemas_are_complete_ros2msg_definitions():
    for spec in R.TOPICS.values():
        text = R.schema_text(spec.type)
        blocks = text.split("=" * 80 + "\n")
        defined = {R.short_type(spec.type)}
        referenced = set()
        for i, block in enumerate(blocks):
            if i:
                first, _, block = block.partition("\n")
                assert first.startswith("MSG: "), first
                defined.add(first[5:].strip())
            name = R.short_type(spec.type) if i == 0 else first[5:].strip()
            pkg, msg = name.split("/")
            parsed = parse_message_string(pkg, msg, block)
            for fld in parsed.fields:
                if not fld.type.is_primitive_type():
                    referenced.add(f"{fld.type.pkg_name}/{fld.type.type}")
        assert referenced <= defined, (spec.type, referenced - defined)
    ack = R.schema_text("ackermann_msgs/msg/AckermannDriveStamped")
    assert ack.startswith("std_msgs/Header header\nAckermannDrive drive\n")
    for dep in ("std_msgs/Header", "ackermann_msgs/AckermannDrive", "builtin_interfaces/Time"):
        assert f"\n{'=' * 80}\nMSG: {dep}\n" in ack


def test_write_is_atomic_and_abort_leaves_nothing(tmp_path):
    truth, events = synthetic_run(5)
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, PARAMS)
    for kind, msg in events[:6]:
        getattr(rec, kind)(msg)
    assert not path.exists()  # still in the hidden temp file
    rec.abort()
    assert list(tmp_path.iterdir()) == []
    with McapRecorder(path, PARAMS) as rec2:
        for kind, msg in events:
            getattr(rec2, kind)(msg)
    assert path.exists() and [p.name for p in tmp_path.iterdir()] == ["run.mcap"]


def test_multi_recorder_fans_out_to_each(tmp_path):
    truth, events = synthetic_run(4)
    a, b = McapRecorder(tmp_path / "a.mcap", PARAMS), McapRecorder(tmp_path / "b.mcap", PARAMS)
    play(events, MultiRecorder([a, NullRecorder(), b]))
    assert a.counts == b.counts and a.counts["/odom"] == 5
    assert (tmp_path / "a.mcap").stat().st_size > 0 and (tmp_path / "b.mcap").exists()


def test_rerun_native_ros2_loader_decodes_every_topic(run):
    """A third, independent decoder: Rerun's own MCAP/ROS 2 loader (Rust reflection on the ros2msg
    schema text) turns every topic into typed components, e.g. /tf into Transform3D."""
    import rerun.chunk as rc

    path, _, counts = run
    decoded: dict[str, set[str]] = defaultdict(set)
    for chunk in rc.McapReader(path).stream():
        names = chunk.to_record_batch().schema.names
        decoded[chunk.entity_path].update(
            n for n in names if not n.startswith(("McapChannel", "McapSchema", "rerun.controls", "message_"))
        )
    for topic in counts:
        payload = decoded[topic] - {"ros2_timestamp"}
        assert payload, (topic, decoded[topic])
    assert "Transform3D:translation" in decoded["/tf"]
    assert "nav_msgs.msg.Odometry:message" in decoded["/odom"]
    assert "ackermann_msgs.msg.AckermannDriveStamped:message" in decoded["/cmd_ackermann"]


def test_recording_doc_topic_table_lists_every_topic():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "recording.md").read_text()
    for key, spec in R.TOPICS.items():
        assert f"| `{spec.topic}` | `{spec.type}` | `{key}` |" in doc, spec.topic


def test_fast_cdr_encoder_is_byte_identical_to_mcap_ros2():
    """ros2wire.cdr (what the recorders use) vs mcap_ros2's reference encoder, every type."""
    from types import SimpleNamespace

    from mcap_ros2._dynamic import serialize_dynamic
    from test_recording_synth import plan_info, simulate

    from datagen.mcap_export import TrailerMcapWriter
    from ros2wire.cdr import encoder_for

    fr = R.FrameIds(map="wörld")  # non-ASCII frame id: UTF-8 length counts bytes
    t_ns = 1_234_567_890_123
    info = plan_info(simulate(1.0), 0.5, 3)
    w = TrailerMcapWriter.__new__(TrailerMcapWriter)  # only for its marker builders
    w.params, w.frames = PARAMS, fr
    msgs = {
        "odom": R.odometry_msg(t_ns, fr, 1.5, -2.25, 3.1, -0.4, 0.7),
        "imu": R.imu_msg(t_ns, fr, -3.0, 0.12),
        "joint_states": R.joint_state_msg(t_ns, fr, 0.3, -0.2),
        "cmd": R.ackermann_msg(t_ns, fr, 1.1, 0.33),
        "scan": R.laser_scan_msg(t_ns, fr, -3.14, 0.0175, 0.05, 12.0, [1.0, math.inf, 2.5, 0.3], 0.1),
        "tf": R.tf_msg(
            [
                R.transform_stamped(t_ns, "map", "base_link", 1, 2, 3),
                R.transform_stamped(t_ns, "base_link", "lidar", 0.3, 0, 0),
            ]
        ),
        "tf_static": R.tf_msg([R.transform_stamped(t_ns, "base_link", "lidar", 0.3, 0, 0)]),
        "markers": w._plan_markers(t_ns, info.obstacles, info.ref_path, info.horizon),
        "footprints": w._footprint_markers(t_ns, info.horizon[0]),
        "map": R.occupancy_grid_msg(t_ns, fr, (-1.0, 2.0), 0.1, np.eye(7, 5, dtype=bool)),
        "state": R.float64_array_msg(info.horizon[0], labels=("x_f", "y_f", "psi", "zeta", "omega_zeta")),
        "state_true": R.float64_array_msg([]),
        "obstacles_true": R.float64_array_msg([1.0, -2.0, 0.3], shape=(1, 3)),
        "horizon": R.float64_array_msg(info.horizon.ravel(), shape=info.horizon.shape),
        "omega_pred": R.float64_array_msg(info.omega_pred),
        "mpc_stats": R.float64_array_msg([1.0, 0.5, 12.0, 1.0], labels=R.MPC_STATS_LABELS),
        "mpc_status": R.string_msg("max_iter ✓"),
    }
    assert set(msgs) == set(R.TOPICS)
    for key, msg in msgs.items():
        typ = R.TOPICS[key].type
        ref = serialize_dynamic(typ, R.schema_text(typ))[typ](msg)
        assert encoder_for(typ)(msg) == ref, key
    # attribute-style messages (decoded ones) encode the same as dicts
    ns = SimpleNamespace(layout=SimpleNamespace(dim=[], data_offset=0), data=[1.0, 2.0])
    assert encoder_for("std_msgs/msg/Float64MultiArray")(ns) == encoder_for("std_msgs/msg/Float64MultiArray")(
        {"layout": {"dim": [], "data_offset": 0}, "data": [1.0, 2.0]}
    )


def _message_path(msg, path: str):
    """Evaluate a Foxglove message path's field part (``.twist.twist.linear.x``, ``.position[0]``)."""
    import re

    value = msg
    for name, index in re.findall(r"\.(\w+)(?:\[(\d+)\])?", path):
        value = getattr(value, name)
        if index:
            value = value[int(index)]
    return value


def test_foxglove_layout_reads_only_what_a_run_bag_has(run):
    """docs/foxglove-layout.json: every panel's topic is a channel of the bag and every plotted path
    resolves to a number on a recorded message of that topic."""
    path, _, _ = run
    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        first = {}
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            first.setdefault(channel.topic, msg)
    panels = layout["configById"]
    for topic in panels["3D!map"]["topics"]:
        assert topic in first, topic
    plotted = [p["value"] for cfg in panels.values() for p in cfg.get("paths", [])]
    assert len(plotted) >= 6
    for value in plotted:
        topic, _, fields = value.partition(".")
        assert topic in first, value
        assert isinstance(_message_path(first[topic], "." + fields), float), value
    assert panels["RawMessages!status"]["topicPath"] in first


def test_channels_carry_rosbag2_qos_metadata(run):
    path, _, _ = run
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    chans = {ch.topic: ch.metadata for ch in summary.channels.values()}
    assert "durability: 1" in chans["/tf_static"]["offered_qos_profiles"]  # transient local
    assert "durability: 2" in chans["/odom"]["offered_qos_profiles"]  # volatile
    assert all(m["description"] for m in chans.values())


def test_nav_run_bags_are_on_unix_time_and_replay_from_zero(tmp_path):
    """open_recorders (nav run's recorders) puts t = 0 on the wall clock of the run's start (kept as
    t0_ns in the metadata); the replay turns the stamps back into seconds since the start."""
    from nav.recording import open_recorders
    from nav.recording.replay import replay_mcap
    from ros2wire.mcap_read import bag_metadata

    _, events = synthetic_run(N_STEPS)
    before = time.time_ns()
    rec = open_recorders(tmp_path, PARAMS, run_info=RUN_INFO)
    play(events, rec)
    bag = tmp_path / "run.mcap"
    t0 = int(bag_metadata(bag)["t0_ns"])
    assert before <= t0 <= time.time_ns()
    with open(bag, "rb") as f:
        start = make_reader(f).get_summary().statistics.message_start_time
    first_obs = min(float(m.t_s) for k, m in events if k == "observation")
    assert start == t0 + round(first_obs * 1e9)

    class Times:
        def __init__(self) -> None:
            self.t: list[float] = []

        def observation(self, obs) -> None:
            self.t.append(obs.t_s)

    got = Times()
    replay_mcap(bag, got)
    want = [float(m.t_s) for k, m in events if k == "observation"]
    assert np.allclose(got.t, want, atol=1e-9)
