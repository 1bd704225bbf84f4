"""The wire's validation layer: every message a robot sends is checked once, on arrival, before any
of it is used (docs/reliability.md "Bad data from a robot").

The checks are plain functions of a decoded message (ROS 2 field names, read by attribute: the
``ros2wire`` types, or anything shaped like them) and return ``None`` (accepted) or a
:class:`Refusal` (a short reason and a detail line). :class:`WireGate` keeps what the backends
need around them: per input the newest accepted stamp (for staleness), whether the newest message
was refused (a refused message is never half-used: the input keeps its last good message and
counts as faulty until the next good one), refusal counts per topic and reason, and one log line
per topic and reason (then at most one every ``log_every_s``, with the count).

Scans follow REP 117: NaN = no information, -inf = an object closer than ``range_min``, +inf = no
return within ``range_max``; a finite range outside [range_min, range_max] carries no information
either. A scan is refused when its geometry is malformed, it has more beams than ``max_beams``
(checked first, before any work on the ranges), or more than ``max_invalid_fraction`` of its beams
carry no information (NaN, -inf, out of range: a LiDAR that cannot see).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from nav.io.types import RobotLost

# the inputs watched for staleness and the failure_reason words derived from them
INPUTS: tuple[str, ...] = ("pose", "scan", "hitch", "joint_states")


@dataclass(frozen=True)
class WireLimits:
    max_beams: int = 8192  # a 2D LiDAR at 0.05 deg over 360 deg has 7200; more is refused unread
    quat_tol: float = 0.05  # | |q| - 1 | above this: not a rotation (an all-zero quaternion included)
    future_s: float = 0.5  # stamps this far ahead of the robot's clock are refused
    max_invalid_fraction: float = 0.5  # a scan with more NaN / -inf / out-of-range beams is refused
    speed_factor: float = 1.5  # a pose may move max_speed_m_s times this between two stamps ...
    pose_slack_m: float = 0.5  # ... plus this (odometry noise, one SLAM correction)
    yaw_slack_rad: float = 0.5  # likewise the heading: max yaw rate x speed_factor x dt + this
    log_every_s: float = 5.0  # a refusal reason is logged at once, then at most this often

    def __post_init__(self) -> None:
        if int(self.max_beams) != self.max_beams or self.max_beams < 1:
            raise ValueError(f"WireLimits.max_beams must be an integer >= 1, got {self.max_beams}")
        for name in ("quat_tol", "future_s", "speed_factor", "pose_slack_m", "yaw_slack_rad", "log_every_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"WireLimits.{name} must be > 0, got {v}")
        if not 0.0 <= self.max_invalid_fraction < 1.0:
            raise ValueError(f"WireLimits.max_invalid_fraction must be in [0, 1), got {self.max_invalid_fraction}")


@dataclass(frozen=True)
class Refusal:
    reason: str  # one word: non_finite, quat_nonunit, stamp_future, stamp_backwards, ...
    detail: str  # one line for the log


class InputFault(RobotLost):
    """An input stayed stale or refused beyond its bound: the run ends with ``failure_reason``
    ``stale_<input>`` or ``bad_<input>`` (the robot is braked and then stopped)."""

    def __init__(self, failure_reason: str, message: str) -> None:
        super().__init__(message)
        self.failure_reason = failure_reason


# ----------------------------------------------------------------------------------------- helpers
def stamp_s(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def yaw_of(q: Any) -> float:
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def _finite(*vals: Any) -> bool:
    try:
        return all(math.isfinite(float(v)) for v in vals)
    except (TypeError, ValueError):
        return False


def check_stamp(header: Any, now_s: float, last_s: float, limits: WireLimits) -> Refusal | None:
    """Finite, not beyond ``future_s`` ahead of the robot's clock, not older than the newest
    accepted stamp of the topic (``last_s``; an equal stamp is a duplicate, see :func:`is_duplicate`)."""
    t = stamp_s(header)
    if not math.isfinite(t):
        return Refusal("non_finite", "stamp is not finite")
    if t > now_s + limits.future_s:
        return Refusal(
            "stamp_future", f"stamp {t - now_s:+.3f} s from the robot's clock (> {limits.future_s:g} s ahead)"
        )
    if t < last_s:
        return Refusal("stamp_backwards", f"stamp {t - last_s:+.3f} s before the newest accepted one")
    return None


def is_duplicate(header: Any, last_s: float) -> bool:
    return stamp_s(header) == last_s


def check_quat(q: Any, limits: WireLimits, what: str = "orientation") -> Refusal | None:
    if not _finite(q.x, q.y, q.z, q.w):
        return Refusal("non_finite", f"{what} is not finite")
    n = math.sqrt(float(q.x) ** 2 + float(q.y) ** 2 + float(q.z) ** 2 + float(q.w) ** 2)
    if abs(n - 1.0) > limits.quat_tol:
        return Refusal("quat_nonunit", f"{what} |q| = {n:.3g} (not 1 within {limits.quat_tol:g})")
    return None


@dataclass(frozen=True)
class PoseSample:
    t_s: float
    x: float
    y: float
    yaw: float


def check_odom(
    m: Any, now_s: float, last: PoseSample | None, limits: WireLimits, max_speed_m_s: float, max_yaw_rate_rad_s: float
) -> Refusal | None:
    """nav_msgs/Odometry: stamp, finite pose and twist, a unit quaternion, a plausible speed, and no
    jump beyond what the robot can drive since the last accepted pose."""
    r = check_stamp(m.header, now_s, last.t_s if last is not None else -math.inf, limits)
    if r is not None:
        return r
    p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    if not _finite(p.x, p.y, p.z):
        return Refusal("non_finite", "pose position is not finite")
    r = check_quat(q, limits)
    if r is not None:
        return r
    if not _finite(tw.linear.x, tw.linear.y, tw.angular.z):
        return Refusal("non_finite", "twist is not finite")
    v_reach = limits.speed_factor * max_speed_m_s
    if abs(float(tw.linear.x)) > v_reach + limits.pose_slack_m:
        return Refusal("speed_implausible", f"twist.linear.x {float(tw.linear.x):.3g} m/s (max {max_speed_m_s:g})")
    if last is not None:
        dt = max(stamp_s(m.header) - last.t_s, 0.0)
        d = math.hypot(float(p.x) - last.x, float(p.y) - last.y)
        if d > v_reach * dt + limits.pose_slack_m:
            return Refusal(
                "pose_jump", f"pose moved {d:.2f} m in {dt:.2f} s (reach {v_reach * dt + limits.pose_slack_m:.2f} m)"
            )
        dyaw = abs(_wrap(yaw_of(q) - last.yaw))
        reach = limits.speed_factor * max_yaw_rate_rad_s * dt + limits.yaw_slack_rad
        if dyaw > reach:
            return Refusal("pose_jump", f"heading turned {dyaw:.2f} rad in {dt:.2f} s (reach {reach:.2f} rad)")
    return None


def check_imu(m: Any, now_s: float, last_s: float, limits: WireLimits) -> Refusal | None:
    """sensor_msgs/Imu of the hitch: stamp, a unit orientation, a finite yaw rate."""
    r = check_stamp(m.header, now_s, last_s, limits)
    if r is not None:
        return r
    r = check_quat(m.orientation, limits)
    if r is not None:
        return r
    if not _finite(m.angular_velocity.z):
        return Refusal("non_finite", "angular_velocity.z is not finite")
    return None


def check_joints(
    m: Any, now_s: float, last_s: float, limits: WireLimits, hitch: str, steering: str, hitch_limit_rad: float
) -> Refusal | None:
    """sensor_msgs/JointState: stamp, names and positions of equal length, the hitch joint present,
    finite and within its travel (plus 0.2 rad); the steering joint, if present, finite."""
    r = check_stamp(m.header, now_s, last_s, limits)
    if r is not None:
        return r
    names, pos = list(m.name), list(m.position)
    if len(names) != len(pos):
        return Refusal("length_mismatch", f"{len(names)} names, {len(pos)} positions")
    if len(names) > 64:
        return Refusal("too_many_joints", f"{len(names)} joints")
    joints = dict(zip((str(n) for n in names), pos, strict=True))
    if hitch not in joints:
        return Refusal("no_hitch", f"no '{hitch}' joint (have {', '.join(sorted(joints))[:80]})")
    if not _finite(joints[hitch]):
        return Refusal("non_finite", f"'{hitch}' position is not finite")
    if abs(float(joints[hitch])) > hitch_limit_rad + 0.2:
        return Refusal("out_of_range", f"'{hitch}' at {float(joints[hitch]):.3g} rad (limit {hitch_limit_rad:.3g})")
    if steering in joints and not _finite(joints[steering]):
        return Refusal("non_finite", f"'{steering}' position is not finite")
    return None


def check_scan(m: Any, now_s: float, last_s: float, limits: WireLimits) -> Refusal | None:
    """sensor_msgs/LaserScan: the beam count first (nothing else is read from a scan over
    ``max_beams``), then stamp, geometry and the share of beams without information."""
    n = len(m.ranges)
    if n > limits.max_beams:
        return Refusal("too_many_beams", f"{n} ranges (max {limits.max_beams})")
    if n == 0:
        return Refusal("no_ranges", "0 ranges")
    if len(m.intensities) not in (0, n):
        return Refusal("beam_count_mismatch", f"{len(m.intensities)} intensities for {n} ranges")
    r = check_stamp(m.header, now_s, last_s, limits)
    if r is not None:
        return r
    a0, a1, inc = m.angle_min, m.angle_max, m.angle_increment
    rmin, rmax = m.range_min, m.range_max
    if not _finite(a0, a1, inc, rmin, rmax):
        return Refusal("non_finite", "scan geometry is not finite")
    a0, a1, inc, rmin, rmax = float(a0), float(a1), float(inc), float(rmin), float(rmax)
    if not inc > 0.0:
        return Refusal("bad_geometry", f"angle_increment {inc:g} (must be > 0)")
    if not (0.0 <= rmin < rmax):
        return Refusal("bad_geometry", f"range_min {rmin:g}, range_max {rmax:g} (need 0 <= min < max)")
    if inc * (n - 1) > 2.0 * math.pi + inc:
        return Refusal("bad_geometry", f"{n} beams of {inc:g} rad span more than a turn")
    expected = (a1 - a0) / inc + 1.0
    if abs(n - expected) > 1.0 + 1e-6 * n:
        return Refusal("beam_count_mismatch", f"{n} ranges, angles say {expected:.1f}")
    rng = np.asarray(m.ranges, dtype=float)
    informative = np.isposinf(rng) | ((rng >= rmin) & (rng <= rmax))
    bad = 1.0 - float(np.count_nonzero(informative)) / n
    if bad > limits.max_invalid_fraction:
        return Refusal("invalid_ranges", f"{100 * bad:.0f} % of the beams NaN, -inf or out of range")
    return None


def check_laser_mount(t: Any, limits: WireLimits) -> Refusal | None:
    """geometry_msgs/Transform base_link -> laser."""
    if not _finite(t.translation.x, t.translation.y, t.translation.z):
        return Refusal("non_finite", "translation is not finite")
    return check_quat(t.rotation, limits, "rotation")


def check_observation(obs: Any) -> Refusal | None:
    """An :class:`nav.io.types.Observation` from a log (the replay): finite time, state, inputs,
    hitch and IMU values; its scan, if any, by the scan's geometry."""
    if not _finite(obs.t_s, obs.hitch_angle_rad, obs.imu_yaw_rad, obs.imu_yaw_rate_rad_s):
        return Refusal("non_finite", "time, hitch or IMU value is not finite")
    if not (np.all(np.isfinite(obs.state)) and np.all(np.isfinite(obs.input_meas))):
        return Refusal("non_finite", "state or measured input is not finite")
    sc = obs.scan
    if sc is not None:
        inc, rmin, rmax = sc.angle_increment_rad, sc.range_min_m, sc.range_max_m
        if not (_finite(sc.angle_min_rad, inc, rmin, rmax) and inc > 0 and 0 <= rmin < rmax):
            return Refusal("bad_geometry", "scan geometry is malformed")
    return None


def rep117_ranges(ranges: Any, range_min: float, range_max: float) -> np.ndarray:
    """The ranges a scan hands to perception (REP 117): kept as given, except finite values outside
    [range_min, range_max] (negative ones included) become NaN (no information)."""
    r = np.asarray(ranges, dtype=float)
    out = r.copy()
    out[np.isfinite(r) & ((r < range_min) | (r > range_max))] = np.nan
    return out


# ----------------------------------------------------------------------------------------- the gate
@dataclass
class _Input:
    stamp_s: float = -math.inf  # newest accepted stamp (robot clock)
    accepted: int = 0
    refused_since_accepted: int = 0
    last_refusal: Refusal | None = None


class WireGate:
    """Per-input accept/refuse bookkeeping, counts and rate-limited log lines (module docstring)."""

    def __init__(self, limits: WireLimits | None = None, log=None) -> None:
        self.limits = limits or WireLimits()
        self._log = log if log is not None else (lambda line: print(f"nav: {line}", file=sys.stderr))
        self.inputs: dict[str, _Input] = {}
        self.accepted: dict[str, int] = {}
        self.refused: dict[str, dict[str, int]] = {}
        self.duplicates: dict[str, int] = {}
        self._logged: dict[tuple[str, str], tuple[float, int]] = {}  # (topic, reason) -> (when, count then)

    def _input(self, key: str) -> _Input:
        return self.inputs.setdefault(key, _Input())

    def last_stamp(self, key: str) -> float:
        return self._input(key).stamp_s

    def accept(self, key: str, topic: str, stamp: float) -> None:
        s = self._input(key)
        s.stamp_s = max(s.stamp_s, float(stamp)) if math.isfinite(stamp) else s.stamp_s
        s.accepted += 1
        s.refused_since_accepted = 0
        s.last_refusal = None
        self.accepted[topic] = self.accepted.get(topic, 0) + 1

    def duplicate(self, topic: str) -> None:
        self.duplicates[topic] = self.duplicates.get(topic, 0) + 1

    def refuse(self, key: str, topic: str, refusal: Refusal) -> None:
        s = self._input(key)
        s.refused_since_accepted += 1
        s.last_refusal = refusal
        per = self.refused.setdefault(topic, {})
        per[refusal.reason] = n = per.get(refusal.reason, 0) + 1
        now = time.monotonic()
        when, n_then = self._logged.get((topic, refusal.reason), (-math.inf, 0))
        if now - when >= self.limits.log_every_s:
            more = f" ({n - n_then} since the last line, {n} in all)" if n_then else ""
            self._log(f"refused {topic}: {refusal.reason}: {refusal.detail}{more}")
            self._logged[(topic, refusal.reason)] = (now, n)

    def age_s(self, key: str, now_s: float) -> float:
        """Age of the newest accepted message on the robot's clock, never negative (inf before any)."""
        t = self._input(key).stamp_s
        return max(0.0, now_s - t) if math.isfinite(t) else math.inf

    def fault(self, key: str) -> Refusal | None:
        """The refusal of the input's newest message, if it was refused (None when it was accepted)."""
        s = self._input(key)
        return s.last_refusal if s.refused_since_accepted else None

    def summary(self) -> dict[str, Any]:
        """The ``wire`` section of result.json."""
        return {
            "accepted": dict(self.accepted),
            "refused": {t: dict(r) for t, r in self.refused.items()},
            "refused_total": int(sum(sum(r.values()) for r in self.refused.values())),
            "duplicates": dict(self.duplicates),
            "max_beams": int(self.limits.max_beams),
        }
