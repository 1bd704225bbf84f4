"""ROS 2 over DDS without ROS 2: Cyclone DDS participants that speak ROS 2's names and layouts.

A ROS 2 node on Cyclone DDS (``rmw_cyclonedds_cpp``) puts topic ``/odom`` on the DDS topic
``rt/odom`` with the DDS type ``nav_msgs::msg::dds_::Odometry_`` whose members are the ``.msg``
fields in order, serialised as XCDR1 (plain CDR, little endian, encapsulation ``00 01 00 00``).
This module builds those DDS types (:func:`idl_type`) from the one set of message definitions in
:mod:`ros2wire.msgs` (the same text the MCAP recorder writes as schemas), so a DDS sample and an
MCAP record of one message are the same bytes (tests/test_ros2_wire.py compares them with
:mod:`ros2wire.cdr` and ``mcap_ros2``).

Network: :func:`ensure_dds_config` points ``CYCLONEDDS_URI`` at the shipped loopback-only
configuration (``resources/cyclonedds-loopback.xml``: 127.0.0.1, no multicast, unicast peer
127.0.0.1) unless the user has set ``CYCLONEDDS_URI``; a set one is always respected. Every
participant made here calls it first. The DDS domain is ``ROS_DOMAIN_ID`` (ROS 2's variable,
default 0).

Interoperability with ROS 2 nodes on Fast DDS (``rmw_fastrtps_cpp``, ROS 2's default): the shipped
configuration sets ``<Compatibility><IgnoreTypeInformation>1.15</IgnoreTypeInformation>``, without
which Cyclone refuses Fast DDS's type information for every type with an array or a sequence and
those topics never match; :func:`check_interop_config` warns (one line) when a user's own
configuration lacks it. Each :class:`Node` announces itself on ``ros_discovery_info`` (ROS 2's graph:
``ros2 node list``, ``get_node_names_and_namespaces``) and warns once per remote endpoint whose QoS
can never match its own on a topic it uses.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any

from ros2wire.msgs import MSG_DEFINITIONS, message_fields, short_type

LOOPBACK_CONFIG_NAME = "cyclonedds-loopback.xml"
ENV_URI = "CYCLONEDDS_URI"
ENV_DOMAIN = "ROS_DOMAIN_ID"


class DdsError(RuntimeError):
    """DDS is unusable here (library missing, bad configuration, participant refused)."""


def loopback_config_path() -> str:
    """Filesystem path of the shipped loopback-only Cyclone DDS configuration (package data)."""
    ref = resources.files("ros2wire").joinpath("resources", LOOPBACK_CONFIG_NAME)
    path = str(ref)
    if not os.path.isfile(path):
        raise DdsError(f"ros2wire: {LOOPBACK_CONFIG_NAME} is missing from the installed package")
    return path


def loopback_config_uri() -> str:
    return "file://" + loopback_config_path()


INTEROP_SETTING = "IgnoreTypeInformation"
_warned_config: set[str] = set()


def ensure_dds_config(environ: dict[str, str] | None = None) -> str:
    """Set ``CYCLONEDDS_URI`` to the loopback configuration when it is unset or empty; return the
    value in force. A user's own ``CYCLONEDDS_URI`` is left exactly as it is (and checked once by
    :func:`check_interop_config`)."""
    env = os.environ if environ is None else environ
    if not env.get(ENV_URI, "").strip():
        env[ENV_URI] = loopback_config_uri()
    else:
        warning = check_interop_config(env[ENV_URI])
        if warning and env[ENV_URI] not in _warned_config:
            _warned_config.add(env[ENV_URI])
            print(warning, file=sys.stderr, flush=True)
    return env[ENV_URI]


def check_interop_config(uri: str) -> str | None:
    """One warning line when the Cyclone DDS configuration ``uri`` (``CYCLONEDDS_URI``: files,
    ``file://`` URIs or inline XML, comma separated) lacks ``IgnoreTypeInformation``, else None."""
    texts = [uri]
    for part in uri.split(","):
        path = part.strip()
        path = path[len("file://") :] if path.startswith("file://") else path
        if path and not path.lstrip().startswith("<") and os.path.isfile(path):
            with contextlib.suppress(OSError):
                texts.append(open(path, encoding="utf-8", errors="replace").read())  # noqa: SIM115
    if any(INTEROP_SETTING in t for t in texts):
        return None
    return (
        f"ros2wire: warning: {ENV_URI}={uri} has no <Compatibility><{INTEROP_SETTING}>1.15"
        f"</{INTEROP_SETTING}>: ROS 2 nodes on Fast DDS (rmw_fastrtps_cpp, ROS 2's default) will not "
        "hear /odom, /scan, /hitch/imu or /joint_states, nor be heard (docs/ros2.md, Interoperability)"
    )


def domain_id(environ: dict[str, str] | None = None) -> int:
    """The DDS domain: ``ROS_DOMAIN_ID`` (ROS 2's convention), default 0."""
    env = os.environ if environ is None else environ
    raw = env.get(ENV_DOMAIN, "").strip() or "0"
    try:
        did = int(raw)
    except ValueError:
        raise DdsError(f"{ENV_DOMAIN}={raw!r}: must be an integer 0..232") from None
    if not 0 <= did <= 232:
        raise DdsError(f"{ENV_DOMAIN}={did}: must be in 0..232")
    return did


# ---------------------------------------------------------------------------------------------
# DDS types from the ros2msg definitions


def dds_type_name(type_name: str) -> str:
    """``nav_msgs/msg/Odometry`` (or ``nav_msgs/Odometry``) -> ``nav_msgs::msg::dds_::Odometry_``."""
    pkg, name = short_type(type_name).split("/")
    return f"{pkg}::msg::dds_::{name}_"


DISCOVERY_TOPIC = "ros_discovery_info"  # ROS 2's graph topic (no "rt/" prefix)
DISCOVERY_TYPE = "rmw_dds_common/msg/ParticipantEntitiesInfo"


def dds_topic_name(topic: str) -> str:
    """ROS 2 topic ``/odom`` -> DDS topic ``rt/odom`` (ROS 2's prefix for topics)."""
    if topic == DISCOVERY_TOPIC:
        return topic
    if not topic.startswith("/"):
        raise ValueError(f"ROS 2 topic names here are absolute, got {topic!r}")
    return "rt" + topic


_TYPES: dict[str, Any] = {}
_TYPES_LOCK = threading.Lock()


def idl_type(type_name: str) -> Any:
    """The ``cyclonedds.idl.IdlStruct`` class of a ROS 2 message type (built once, cached)."""
    short = short_type(type_name)
    with _TYPES_LOCK:
        return _idl_type_locked(short)


def _idl_type_locked(short: str) -> Any:
    cls = _TYPES.get(short)
    if cls is not None:
        return cls
    if short not in MSG_DEFINITIONS:
        raise KeyError(f"no message definition for {short!r}")
    import cyclonedds.idl as idl
    import cyclonedds.idl.types as t

    prim = {
        "bool": bool,
        "byte": t.uint8,
        "char": t.uint8,
        "int8": t.int8,
        "uint8": t.uint8,
        "int16": t.int16,
        "uint16": t.uint16,
        "int32": t.int32,
        "uint32": t.uint32,
        "int64": t.int64,
        "uint64": t.uint64,
        "float32": t.float32,
        "float64": t.float64,
        "string": str,
    }
    annotations: dict[str, Any] = {}
    for f in message_fields(short):
        base = _idl_type_locked(f.base) if f.complex else prim[f.base]
        if f.size is None:
            annotations[f.name] = base
        elif f.size == -1:
            annotations[f.name] = t.sequence[base]  # type: ignore[misc]
        else:
            annotations[f.name] = t.array[base, f.size]  # type: ignore[misc]
    if not annotations:
        # ROS 2 gives an empty message one member (rosidl's structure_needs_at_least_one_member)
        annotations["structure_needs_at_least_one_member"] = t.uint8
    pkg, name = short.split("/")
    cls = idl.make_idl_struct(f"{pkg}_{name}", dds_type_name(short), annotations)
    cls.__ros_type__ = short  # type: ignore[attr-defined]
    _TYPES[short] = cls
    return cls


def to_idl(type_name: str, msg: Any) -> Any:
    """A message as a plain dict (the :mod:`ros2wire.msgs` builders) or an attribute object ->
    an instance of :func:`idl_type`; missing fields take the definition's default (0, "", [])."""
    return _to_idl(short_type(type_name), msg)


def _get(msg: Any, name: str) -> Any:
    if msg is None:
        return None
    if isinstance(msg, dict):
        return msg.get(name)
    return getattr(msg, name, None)


def _prim_value(base: str, v: Any, default: Any) -> Any:
    if v is None:
        v = default
    if base == "string":
        return "" if v is None else str(v)
    if base == "bool":
        return bool(v) if v is not None else False
    if base.startswith("float"):
        return float(v) if v is not None else 0.0
    return int(v) if v is not None else 0


def _to_idl(short: str, msg: Any) -> Any:
    cls = idl_type(short)
    kw: dict[str, Any] = {}
    fields = message_fields(short)
    if not fields:
        return cls(structure_needs_at_least_one_member=0)
    for f in fields:
        v = _get(msg, f.name)
        if f.size is None:
            kw[f.name] = _to_idl(f.base, v) if f.complex else _prim_value(f.base, v, f.default)
            continue
        items = [] if v is None else list(v)
        if f.size >= 0 and len(items) != f.size:
            raise ValueError(f"{short}.{f.name}: expected {f.size} elements, got {len(items)}")
        if f.complex:
            kw[f.name] = [_to_idl(f.base, it) for it in items]
        elif f.base.startswith("float"):
            kw[f.name] = [float(x) for x in items]
        elif f.base == "string":
            kw[f.name] = [str(x) for x in items]
        elif f.base == "bool":
            kw[f.name] = [bool(x) for x in items]
        else:
            kw[f.name] = [int(x) for x in items]
    return cls(**kw)


def serialize(type_name: str, msg: Any) -> bytes:
    """What a :class:`Node` publisher hands to the DDS writer for ``msg``: XCDR1 little endian with
    the 4-byte encapsulation header, zero-padded to a multiple of 4 (DDS serialised payloads are
    4-byte aligned; the encapsulation's padding bits say how much)."""
    sample = to_idl(type_name, msg)
    ser = sample.serialize(use_version_2=False)
    return ser.ljust((len(ser) + 3) & ~3, b"\0")


# ---------------------------------------------------------------------------------------------
# Participants


@dataclass(frozen=True)
class QosProfile:
    """The few QoS settings that decide matching with ROS 2 nodes.

    ``reliable`` False (best effort) on a reader matches both reliable and best-effort writers
    (ROS 2's sensor-data profile publishes best effort); ``reliable`` True on a writer matches
    both kinds of reader. Durability is volatile (ROS 2's default) unless ``transient_local``
    (``/tf_static``, ``ros_discovery_info``): such a writer keeps its last ``depth`` samples for
    readers that join later, and such a reader matches only transient-local writers."""

    reliable: bool = True
    depth: int = 10
    transient_local: bool = False

    def describe(self) -> str:
        """ROS 2's words for it, as ``ros2 topic info -v`` prints them."""
        return (
            f"{'reliable' if self.reliable else 'best effort'}, "
            f"{'transient local' if self.transient_local else 'volatile'}, keep last {self.depth}"
        )


def can_match(writer: QosProfile, reader: QosProfile) -> bool:
    """DDS's requested/offered rule for the two policies ROS 2 profiles differ in."""
    return (writer.reliable or not reader.reliable) and (writer.transient_local or not reader.transient_local)


SENSOR_READER = QosProfile(reliable=False, depth=5)
COMMAND_WRITER = QosProfile(reliable=True, depth=10)
STATIC_TF_WRITER = QosProfile(reliable=True, depth=1, transient_local=True)  # tf2's StaticBroadcasterQoS
STATIC_TF_READER = QosProfile(reliable=True, depth=100, transient_local=True)  # tf2's StaticListenerQoS
DISCOVERY_QOS = QosProfile(reliable=True, depth=1, transient_local=True)  # rmw_dds_common's graph


def _qos(profile: QosProfile):
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    rel = (
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if profile.reliable
        else Policy.Reliability.BestEffort
    )
    return Qos(
        rel,
        Policy.History.KeepLast(int(profile.depth)),
        Policy.Durability.TransientLocal if profile.transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True, use_xcdrv2_representation=False),
    )


def _profile_of(qos: Any) -> QosProfile:
    """The :class:`QosProfile` of a discovered endpoint's Cyclone ``Qos`` (depth as announced)."""
    from cyclonedds.core import Policy

    def get(policy: Any) -> str:
        try:
            return str(qos[policy])
        except (KeyError, TypeError):
            return ""

    depth = 1
    with contextlib.suppress(KeyError, TypeError, AttributeError):
        depth = int(qos[Policy.History].depth)
    return QosProfile(
        reliable="BestEffort" not in get(Policy.Reliability),
        depth=depth,
        transient_local="TransientLocal" in get(Policy.Durability) or "Transient" in get(Policy.Durability),
    )


class Publisher:
    """Writes ROS 2 messages (dicts in :mod:`ros2wire.msgs` layout) on one ROS 2 topic."""

    def __init__(self, writer: Any, type_name: str, topic: str) -> None:
        self._writer, self.type_name, self.topic = writer, short_type(type_name), topic

    def publish(self, msg: Any) -> None:
        self._writer.write(to_idl(self.type_name, msg))

    def matched(self) -> int:
        """Number of readers matched right now (0 until discovery has found one)."""
        return len(self._writer.get_matched_subscriptions())

    def wait_for_readers(self, timeout_s: float, n: int = 1) -> bool:
        """Block until at least ``n`` readers are matched (True) or ``timeout_s`` has passed (False).

        Durability is volatile: a sample goes to the readers this writer has matched when it is
        written, so a message written before discovery has found a reader never reaches that reader.
        Call this before a first message that matters. The other direction needs nothing: a reliable
        Cyclone reader that matches this writer later still asks for every sample kept for it.
        (A best-effort reader gets only what arrives after it has matched the writer.)"""
        from cyclonedds.core import DDSStatus, WaitSet
        from cyclonedds.util import duration

        if self.matched() >= n:
            return True
        t_end = time.monotonic() + float(timeout_s)
        ws = WaitSet(self._writer.get_participant())
        self._writer.set_status_mask(DDSStatus.PublicationMatched)
        ws.attach(self._writer)
        try:
            while self.matched() < n:
                left = t_end - time.monotonic()
                if left <= 0:
                    return False
                ws.wait(duration(seconds=left))  # wakes on every change of the matched set
                self._writer.take_status(DDSStatus.PublicationMatched)
            return True
        finally:
            ws.detach(self._writer)
            ws.__del__()  # cyclonedds keeps entities in a registry: delete it explicitly

    def flush(self, timeout_s: float = 0.2) -> bool:
        """Wait until every reliable reader has acknowledged what was written (True) or timeout."""
        from cyclonedds.util import duration

        try:
            return bool(self._writer.wait_for_acks(duration(seconds=float(timeout_s))))
        except Exception:  # best effort readers never acknowledge; a timeout is not an error here
            return False


class Subscription:
    """The reader of one ROS 2 topic: ``take()`` returns the new samples (IdlStruct objects with
    the message's fields as attributes), oldest first."""

    def __init__(self, reader: Any, type_name: str, topic: str) -> None:
        self._reader, self.type_name, self.topic = reader, short_type(type_name), topic

    def take(self, n: int = 64) -> list[Any]:
        from cyclonedds.internal import InvalidSample

        # a writer that goes away leaves an "invalid sample" (instance state only): not a message
        return [s for s in self._reader.take(N=n) if not isinstance(s, InvalidSample)]


class Node:
    """One DDS participant with ROS 2 naming (what a ROS 2 node is on the wire).

    ``spin_once(timeout_s)`` waits for data on any subscription and hands each new sample to its
    callback, in the calling thread (no DDS listener callbacks, so no Python code runs on DDS's
    receive threads)."""

    def __init__(self, name: str = "trailer_twin", domain: int | None = None) -> None:
        ensure_dds_config()
        try:
            from cyclonedds.core import WaitSet
            from cyclonedds.domain import DomainParticipant
        except ImportError as exc:  # pragma: no cover - a required dependency
            raise DdsError(f"cyclonedds is not importable ({exc})") from None
        self.name = name
        self.domain = domain_id() if domain is None else int(domain)
        try:
            self._dp = DomainParticipant(self.domain)
        except Exception as exc:
            raise DdsError(
                f"DDS participant on domain {self.domain} refused ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0] if str(exc) else ''}; CYCLONEDDS_URI="
                f"{os.environ.get(ENV_URI, '')})"
            ) from None
        self._topics: dict[str, Any] = {}
        self._entities: list[Any] = []  # readers, writers, conditions: deleted before the participant
        self._subs: list[tuple[Subscription, Callable[[Any], None] | None, Any]] = []
        self._waitset = WaitSet(self._dp)
        self._closed = False
        self.warn: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True)
        # ROS 2's graph: this participant's node and its endpoints on ros_discovery_info
        self._gid = self._dp.guid.bytes
        self._reader_gids: list[bytes] = []
        self._writer_gids: list[bytes] = []
        self._discovery = self._writer(DISCOVERY_TOPIC, DISCOVERY_TYPE, DISCOVERY_QOS)
        # what this node uses, for the QoS check against the endpoints discovered on the same topics
        self._mine: dict[str, tuple[str, QosProfile]] = {}  # DDS topic -> ("writer"|"reader", profile)
        self._builtin: list[Any] = []
        self._qos_warned: set[tuple[str, str]] = set()
        self._next_qos_check = 0.0
        self._announce()

    def _topic(self, topic: str, type_name: str) -> Any:
        from cyclonedds.topic import Topic

        key = dds_topic_name(topic)
        tp = self._topics.get(key)
        if tp is None:
            tp = Topic(self._dp, key, idl_type(type_name))
            self._topics[key] = tp
        return tp

    def _writer(self, topic: str, type_name: str, qos: QosProfile) -> Any:
        from cyclonedds.pub import DataWriter

        writer = DataWriter(self._dp, self._topic(topic, type_name), qos=_qos(qos))
        self._entities.append(writer)
        return writer

    def publisher(self, topic: str, type_name: str, qos: QosProfile = COMMAND_WRITER) -> Publisher:
        writer = self._writer(topic, type_name, qos)
        self._writer_gids.append(writer.guid.bytes)
        self._mine[dds_topic_name(topic)] = ("writer", qos)
        self._announce()
        return Publisher(writer, type_name, topic)

    def _announce(self) -> None:
        """Publish this node on ``ros_discovery_info`` (transient local: late joiners get it too)."""
        gid = {"data": list(self._gid)}
        info = {
            "node_namespace": "/",
            "node_name": self.name,
            "reader_gid_seq": [{"data": list(g)} for g in self._reader_gids],
            "writer_gid_seq": [{"data": list(g)} for g in self._writer_gids],
        }
        self._discovery.write(to_idl(DISCOVERY_TYPE, {"gid": gid, "node_entities_info_seq": [info]}))

    def _check_qos(self) -> None:
        """Warn once per remote endpoint on one of this node's topics whose QoS can never match."""
        from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription

        if not self._builtin:
            self._builtin = [
                ("writer", BuiltinDataReader(self._dp, BuiltinTopicDcpsPublication)),
                ("reader", BuiltinDataReader(self._dp, BuiltinTopicDcpsSubscription)),
            ]
        own = self._gid[:12]
        for kind, rd in self._builtin:
            for ep in rd.take(N=256):
                topic = str(ep.topic_name or "")
                mine = self._mine.get(topic) if topic else None
                if mine is None or mine[0] == kind or ep.participant_key.bytes[:12] == own:
                    continue
                theirs = _profile_of(ep.qos)
                w, r = (theirs, mine[1]) if kind == "writer" else (mine[1], theirs)
                key = (str(topic), str(ep.key))
                if not can_match(w, r) and key not in self._qos_warned:
                    self._qos_warned.add(key)
                    ros_topic = topic[2:] if topic.startswith("rt/") else topic
                    self.warn(
                        f"ros2wire: warning: {ros_topic}: QoS can never match: writer {w.describe()}"
                        f"{' (this node)' if kind == 'reader' else ''}, reader {r.describe()}"
                        f"{' (this node)' if kind == 'writer' else ''}"
                    )

    def subscription(
        self, topic: str, type_name: str, callback: Callable[[Any], None] | None = None, qos: QosProfile = SENSOR_READER
    ) -> Subscription:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.sub import DataReader

        reader = DataReader(self._dp, self._topic(topic, type_name), qos=_qos(qos))
        cond = ReadCondition(reader, SampleState.NotRead | ViewState.Any | InstanceState.Any)
        self._waitset.attach(cond)
        self._entities += [reader, cond]
        sub = Subscription(reader, type_name, topic)
        self._subs.append((sub, callback, cond))
        self._reader_gids.append(reader.guid.bytes)
        self._mine[dds_topic_name(topic)] = ("reader", qos)
        self._announce()
        return sub

    def spin_once(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for data, then deliver everything new; the number delivered."""
        from cyclonedds.util import duration

        if self._closed:
            return 0
        self._waitset.wait(duration(seconds=max(0.0, float(timeout_s))))
        if time.monotonic() >= self._next_qos_check:
            self._next_qos_check = time.monotonic() + 0.5
            self._check_qos()
        n = 0
        for sub, cb, _ in self._subs:
            for sample in sub.take():
                n += 1
                if cb is not None:
                    cb(sample)
        return n

    def spin_until(self, deadline_monotonic_s: float) -> int:
        """Deliver samples until ``time.monotonic()`` reaches the deadline."""
        n = 0
        while True:
            left = deadline_monotonic_s - time.monotonic()
            if left <= 0:
                return n + self.spin_once(0.0)
            n += self.spin_once(left)

    def close(self) -> None:
        """Delete the participant (and everything it owns); idempotent."""
        if self._closed:
            return
        self._closed = True
        self._subs.clear()
        # cyclonedds keeps every entity in a class-level registry, so dropping the Python objects
        # does not delete them: delete children first, then the participant (its remote peers see
        # the writers go at once instead of after the lease expires)
        builtin = [rd for _, rd in self._builtin]
        for ent in [self._waitset, *builtin, *reversed(self._entities), *self._topics.values(), self._dp]:
            with contextlib.suppress(Exception):  # already gone with its parent
                ent.__del__()
        self._entities.clear()
        self._topics.clear()
