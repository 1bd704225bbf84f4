"""The ROS 2 backend of the I/O layer: a robot reached over DDS (Cyclone DDS, ROS 2's naming).

:class:`Ros2IO` is a ROS 2 node as far as the robot can tell (``ros2wire.dds``): it subscribes to
the robot's ``/odom``, ``/scan``, ``/hitch/imu``, ``/joint_states``, ``/tf``, ``/tf_static`` and
``/clock``, and publishes ``/cmd_ackermann`` (or ``/cmd_vel``, Twist or TwistStamped); names,
frames and the Twist convention come from
:class:`ros2wire.robot.RobotTopics` (a scenario's ``[ros2]`` table). The robot's odometry is the
heartbeat: ``send`` publishes the command and returns the observation assembled when the next
``/odom`` arrives, so the stack ticks at the robot's rate (10 Hz) on the robot's clock.

Observation from topics (the same semantics as the twin's, nav.io.types):

    state[x_f, y_f, psi]   /odom pose (rear axle, odom frame); psi unwrapped across calls
    state[zeta, omega]     /hitch/imu orientation yaw (unwrapped), angular_velocity.z
    input_meas             [/odom twist.linear.x, /joint_states steering (else the last command)]
    hitch_angle_rad        /joint_states hitch (else psi - zeta)
    scan                   newest /scan since the previous observation (None if none); its
                           lidar_pose = the /odom pose composed with /tf base_link -> laser
    t_s                    the /odom stamp, seconds since the first pose (or first scan if older)

Validation: every message is checked once, on arrival, by :mod:`nav.io.validate` (finite fields,
unit quaternions, scan geometry and beam bound, joint names against positions with the hitch
present, stamps against the robot's clock, pose jumps against the robot's reach). A refused
message is never used: its input keeps the last good message, counts as faulty until the next good
one (:meth:`faults`), and the refusal is counted per topic and reason (:meth:`wire_summary`, the
``wire`` section of result.json) and logged once per reason (rate-limited).

Time: message stamps are the robot's clock: the latest ``/clock`` when the robot publishes one
(simulation), else the system clock (robot and this computer must be time-synchronised, as ROS
assumes). :meth:`ages_s` gives the age of the newest accepted pose, scan, hitch IMU and joint
states on that clock (never negative); the wall-clock driver (:mod:`ros2edge.wallclock`) brakes on
stale or refused data. ``send`` never blocks for long: it returns at the next accepted ``/odom``
or, without one, at once when an ``/odom`` was refused or after ``1.5`` periods of robot time
(the same observation again, so the driver can brake). When no ``/odom`` at all arrives for
``lost_s`` (wall seconds), ``send`` raises :class:`nav.io.types.RobotLost`. ``close`` always
publishes a zero command first (and waits briefly for it to be acknowledged).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nav.io import validate as wire
from nav.io.types import Command, Observation, RobotLost, Scan
from ros2wire import dds, msgs
from ros2wire.robot import RobotTopics, twist_from_command
from twin.params import SystemParams


@dataclass(frozen=True)
class Ros2Config:
    topics: RobotTopics = field(default_factory=RobotTopics)
    lost_s: float = 0.4  # no /odom for this long (wall, 4 periods): the robot is lost
    connect_timeout_s: float = 30.0  # reset(): wait this long for the robot's first messages
    need_scan: bool = True  # reset() also waits for a first scan and the base_link -> laser transform
    limits: wire.WireLimits = field(default_factory=wire.WireLimits)  # what a message may hold
    wait_periods: float = 1.5  # send(): without a new /odom, return after this many periods (robot time)


def _wrap(a: float) -> float:
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


_yaw = wire.yaw_of
_stamp_s = wire.stamp_s


class Ros2IO:
    """:class:`nav.io.types.RobotIO` over DDS (see the module docstring)."""

    def __init__(
        self, params: SystemParams, config: Ros2Config | None = None, log: Callable[[str], None] | None = None
    ) -> None:
        self.params = params
        self.cfg = config or Ros2Config()
        self._log = log if log is not None else (lambda line: print(f"nav: {line}", file=sys.stderr))
        T = self.cfg.topics
        self.topics = T
        self.node = dds.Node("trailer_twin_nav")
        self.gate = wire.WireGate(self.cfg.limits, self._log)
        self._pose: wire.PoseSample | None = None  # the last accepted pose (jump check)
        vmax = float(params.max_speed_m_s)
        self._vmax = vmax
        self._yaw_rate_max = vmax * math.tan(min(float(params.max_steer_rad), 1.4)) / float(params.wheelbase_m)
        self._hitch_limit = float(params.hitch_limit_rad)
        self._period_s = float(params.control_dt_s)
        self._odom: Any = None
        self._odom_recv = -math.inf
        self._n_odom = 0
        self._imu: Any = None
        self._joints: dict[str, float] = {}
        self._scan: Any = None  # newest scan not yet handed out
        self._scan_stamp_s = -math.inf  # stamp of the newest scan received (robot clock)
        self._laser: tuple[float, float, float] | None = None
        self._clock_s: float | None = None
        self.node.subscription(T.odom, T.type_of("odom"), self._on_odom, qos=dds.SENSOR_READER)
        self.node.subscription(T.scan, T.type_of("scan"), self._on_scan, qos=dds.SENSOR_READER)
        self.node.subscription(T.imu, T.type_of("imu"), self._on_imu, qos=dds.SENSOR_READER)
        self.node.subscription(T.joint_states, T.type_of("joint_states"), self._on_joints, qos=dds.SENSOR_READER)
        self.node.subscription(T.tf, T.type_of("tf"), self._on_tf, qos=dds.SENSOR_READER)
        self.node.subscription(T.tf_static, T.type_of("tf_static"), self._on_tf, qos=dds.STATIC_TF_READER)
        self.node.subscription(T.clock, T.type_of("clock"), self._on_clock, qos=dds.SENSOR_READER)
        key = T.command_key
        self._cmd_pub = self.node.publisher(T.command_topic, T.type_of(key), qos=dds.COMMAND_WRITER)
        self._t0_s: float | None = None
        self._psi: float | None = None
        self._zeta: float | None = None
        self._last: Observation | None = None
        self._last_odom_stamp = -math.inf
        self._last_delta = 0.0
        self.n_commands = 0
        self.last_sent: Command | None = None
        self.lost_after_s: float | None = None  # silence (wall s) when the robot was declared lost
        self.stopped_after_s: float | None = None  # silence when the final zero command went out
        self._closed = False

    # ----------------------------------------------------------------------------- callbacks
    # Each callback checks its message (nav.io.validate) before any of it is kept.
    def _dup(self, key: str, topic: str, m: Any) -> bool:
        if wire.is_duplicate(m.header, self.gate.last_stamp(key)):
            self.gate.duplicate(topic)
            return True
        return False

    def _on_odom(self, m: Any) -> None:
        self._odom_recv = time.monotonic()  # silence (robot_lost) counts from any /odom, good or not
        self._n_odom += 1
        T = self.topics
        if self._dup("pose", T.odom, m):
            return
        bad = wire.check_odom(m, self.robot_now_s(), self._pose, self.gate.limits, self._vmax, self._yaw_rate_max)
        if bad is not None:
            self.gate.refuse("pose", T.odom, bad)
            return
        p = m.pose.pose
        self._pose = wire.PoseSample(_stamp_s(m.header), float(p.position.x), float(p.position.y), _yaw(p.orientation))
        self._odom = m
        self.gate.accept("pose", T.odom, self._pose.t_s)

    def _on_scan(self, m: Any) -> None:
        T = self.topics
        n = len(m.ranges)
        if n <= self.gate.limits.max_beams and self._dup("scan", T.scan, m):
            return
        bad = wire.check_scan(m, self.robot_now_s(), self.gate.last_stamp("scan"), self.gate.limits)
        if bad is not None:
            self.gate.refuse("scan", T.scan, bad)
            return
        self._scan = m
        self._scan_stamp_s = _stamp_s(m.header)
        self.gate.accept("scan", T.scan, self._scan_stamp_s)

    def _on_imu(self, m: Any) -> None:
        T = self.topics
        if self._dup("hitch", T.imu, m):
            return
        bad = wire.check_imu(m, self.robot_now_s(), self.gate.last_stamp("hitch"), self.gate.limits)
        if bad is not None:
            self.gate.refuse("hitch", T.imu, bad)
            return
        self._imu = m
        self.gate.accept("hitch", T.imu, _stamp_s(m.header))

    def _on_joints(self, m: Any) -> None:
        T = self.topics
        if self._dup("joint_states", T.joint_states, m):
            return
        bad = wire.check_joints(
            m,
            self.robot_now_s(),
            self.gate.last_stamp("joint_states"),
            self.gate.limits,
            T.hitch_joint,
            T.steering_joint,
            self._hitch_limit,
        )
        if bad is not None:
            self.gate.refuse("joint_states", T.joint_states, bad)
            return
        self._joints = {str(n): float(p) for n, p in zip(m.name, m.position, strict=True)}
        self.gate.accept("joint_states", T.joint_states, _stamp_s(m.header))

    def _on_tf(self, m: Any) -> None:
        T = self.topics
        for tr in m.transforms:
            if tr.header.frame_id == T.base_frame and tr.child_frame_id == T.laser_frame:
                t = tr.transform
                bad = wire.check_laser_mount(t, self.gate.limits)
                if bad is not None:
                    self.gate.refuse("tf", T.tf, bad)
                    continue
                self._laser = (float(t.translation.x), float(t.translation.y), _yaw(t.rotation))
                self.gate.accept("tf", T.tf, -math.inf)

    def _on_clock(self, m: Any) -> None:
        T = self.topics
        t = float(m.clock.sec) + 1e-9 * float(m.clock.nanosec)
        if not math.isfinite(t):
            self.gate.refuse("clock", T.clock, wire.Refusal("non_finite", "clock is not finite"))
            return
        if self._clock_s is not None and t < self._clock_s:
            self.gate.refuse("clock", T.clock, wire.Refusal("stamp_backwards", f"clock {t - self._clock_s:+.3f} s"))
            return
        self._clock_s = t
        self.gate.accept("clock", T.clock, t)

    # ----------------------------------------------------------------------------- time
    def robot_now_s(self) -> float:
        """Now on the robot's clock (absolute seconds): the latest /clock, else the system clock."""
        return self._clock_s if self._clock_s is not None else time.time()

    @property
    def uses_clock(self) -> bool:
        return self._clock_s is not None

    def now_s(self) -> float:
        """Robot time since the first /odom (the observations' t_s clock)."""
        return self.robot_now_s() - (self._t0_s if self._t0_s is not None else self.robot_now_s())

    def ages_s(self) -> dict[str, float]:
        """Age (robot seconds, never negative; inf before the first) of the newest accepted pose,
        scan (when ``need_scan``), hitch IMU and joint states at this moment."""
        now = self.robot_now_s()
        keys = [k for k in wire.INPUTS if k != "scan" or self.cfg.need_scan]
        return {k: float(self.gate.age_s(k, now)) for k in keys}

    def faults(self) -> dict[str, wire.Refusal]:
        """The watched inputs whose newest message was refused, with the refusal."""
        out = {}
        for k in wire.INPUTS:
            r = self.gate.fault(k)
            if r is not None and (k != "scan" or self.cfg.need_scan):
                out[k] = r
        return out

    def poll(self) -> None:
        """Take in what has arrived (no waiting): the driver checks ages and faults right after."""
        self.node.spin_once(0.0)

    def wire_summary(self) -> dict[str, Any]:
        return self.gate.summary()

    def silence_s(self) -> float:
        """Wall seconds since the last /odom arrived."""
        return time.monotonic() - self._odom_recv

    # ----------------------------------------------------------------------------- RobotIO
    def reset(self) -> Observation:
        """Wait for the robot's first pose, hitch IMU, joint states (and scan + laser mount), and for
        the robot's command subscription: the command writer is volatile, so a first command written
        before discovery has matched a subscriber would never reach the robot."""
        t_end = time.monotonic() + self.cfg.connect_timeout_s
        while True:
            missing = self._missing()
            deaf = not self._cmd_pub.matched()
            if not missing and not deaf:
                break
            if time.monotonic() > t_end:
                what = [f"nothing on {', '.join(missing)}"] if missing else []
                what += [f"no subscriber on {self._cmd_pub.topic}"] if deaf else []
                raise RobotLost(
                    f"no robot: {'; '.join(what)} within "
                    f"{self.cfg.connect_timeout_s:g} s (DDS domain {self.node.domain})"
                )
            self.node.spin_once(0.05)
        self._last_odom_stamp = _stamp_s(self._odom.header)
        # time zero: the first pose, or the first scan if that was taken earlier (no negative times)
        self._t0_s = (
            min(self._last_odom_stamp, self._scan_stamp_s)
            if math.isfinite(self._scan_stamp_s)
            else self._last_odom_stamp
        )
        self._last = self._observation()
        return self._last

    def _missing(self) -> list[str]:
        T = self.topics
        miss = [T.odom] if self._odom is None else []
        miss += [T.imu] if self._imu is None else []
        miss += [f"{T.joint_states} ({T.hitch_joint})"] if T.hitch_joint not in self._joints else []
        if self.cfg.need_scan:
            miss += [T.scan] if not math.isfinite(self._scan_stamp_s) else []
            miss += [f"{T.tf} ({T.base_frame}->{T.laser_frame})"] if self._laser is None else []
        refused = {t: ", ".join(sorted(r)) for t, r in self.gate.refused.items()}
        return [f"{m} (refused: {refused[m.split()[0]]})" if m.split()[0] in refused else m for m in miss]

    def observe(self) -> Observation:
        return self._last if self._last is not None else self.reset()

    def publish(self, cmd: Command) -> None:
        """Put one command on the wire (no waiting)."""
        v, delta = float(cmd.v_m_s), float(cmd.delta_rad)
        if not (math.isfinite(v) and math.isfinite(delta)):
            raise ValueError(f"non-finite command v={v} delta={delta}")
        T = self.topics
        t_ns = int(round(self.robot_now_s() * 1e9))
        if T.command == "ackermann":
            self._cmd_pub.publish(msgs.ackermann_msg(t_ns, msgs.FrameIds(base_link=T.base_frame), v, delta))
        else:
            twist = twist_from_command(v, delta, self.params.wheelbase_m, T.twist_angular)
            stamped = {"header": msgs.header(t_ns, T.base_frame), "twist": twist}
            self._cmd_pub.publish(stamped if T.command == "twist_stamped" else twist)
        self._last_delta = delta
        self.n_commands += 1
        self.last_sent = cmd

    def send(self, cmd: Command) -> Observation:
        """Publish ``cmd`` and return the observation of the robot's next accepted /odom (or, when
        none comes within ``wait_periods`` of robot time, the last one again)."""
        if self._last is None:
            raise RuntimeError("Ros2IO.send before reset()")
        self.publish(cmd)
        self.wait_for_odom()
        self._last = self._observation()
        return self._last

    def wait_for_odom(self) -> bool:
        """Spin until an accepted /odom newer than the last one arrives (True), an /odom is refused,
        or ``wait_periods`` of robot time have passed since it was due, at least one period from now
        (False: the caller ticks on the last data and the driver brakes on its age or refusal);
        :class:`RobotLost` after ``lost_s`` wall seconds without any /odom."""
        now = self.robot_now_s()
        deadline = max(self._last_odom_stamp + self.cfg.wait_periods * self._period_s, now + self._period_s)
        pose = self.gate.inputs.get("pose")
        refused0 = pose.refused_since_accepted if pose is not None else 0
        while True:
            if self._odom is not None and _stamp_s(self._odom.header) > self._last_odom_stamp:
                self.node.spin_once(0.0)  # the period's other topics, published before /odom
                self._last_odom_stamp = _stamp_s(self._odom.header)
                return True
            if pose is not None and pose.refused_since_accepted > refused0:
                return False  # the robot's /odom came and was refused: tick now, so the brake goes out
            silent = self.silence_s()
            if silent > self.cfg.lost_s:
                self.lost_after_s = silent
                raise RobotLost(f"robot lost: no {self.topics.odom} for {silent:.2f} s (> {self.cfg.lost_s:g} s)")
            if self.robot_now_s() >= deadline:
                return False
            self.node.spin_once(min(0.02, max(0.0, self.cfg.lost_s - silent) + 1e-3))

    def _observation(self) -> Observation:
        T, o, imu = self.topics, self._odom, self._imu
        x, y = float(o.pose.pose.position.x), float(o.pose.pose.position.y)
        psi_w = _yaw(o.pose.pose.orientation)
        self._psi = psi_w if self._psi is None else self._psi + _wrap(psi_w - self._psi)
        zeta_w = _yaw(imu.orientation)
        self._zeta = zeta_w if self._zeta is None else self._zeta + _wrap(zeta_w - self._zeta)
        omega = float(imu.angular_velocity.z)
        theta = self._joints.get(T.hitch_joint, _wrap(self._psi - self._zeta))
        delta_meas = self._joints.get(T.steering_joint, self._last_delta)
        t0 = self._t0_s if self._t0_s is not None else 0.0
        t_s = _stamp_s(o.header) - t0
        scan = None
        if self._scan is not None:
            scan = self._scan_obs(self._scan, x, y, psi_w, t0)
            self._scan = None
        return Observation(
            t_s=t_s,
            state=np.array([x, y, self._psi, self._zeta, omega]),
            input_meas=np.array([float(o.twist.twist.linear.x), float(delta_meas)]),
            hitch_angle_rad=float(_wrap(theta)),
            imu_yaw_rad=float(_wrap(zeta_w)),
            imu_yaw_rate_rad_s=omega,
            scan=scan,
        )

    def _scan_obs(self, m: Any, x: float, y: float, psi: float, t0: float) -> Scan:
        lx, ly, lyaw = self._laser if self._laser is not None else (0.0, 0.0, 0.0)
        c, s = math.cos(psi), math.sin(psi)
        rmin, rmax = float(m.range_min), float(m.range_max)
        ranges = wire.rep117_ranges(m.ranges, rmin, rmax)  # NaN / -inf / +inf kept (REP 117)
        # LaserScan's stamp is the first beam's time (most drivers); nav.io.types.Scan's is the last
        # beam's: moved by the sweep, (n - 1) time_increment. A negative or non-finite increment
        # (unknown order) is read as 0: no deskew.
        inc = float(getattr(m, "time_increment", 0.0))
        inc = inc if math.isfinite(inc) and inc > 0.0 else 0.0
        scan_time = float(getattr(m, "scan_time", 0.0))
        return Scan(
            t_s=_stamp_s(m.header) - t0 + inc * max(len(ranges) - 1, 0),
            angle_min_rad=float(m.angle_min),
            angle_increment_rad=float(m.angle_increment),
            range_min_m=rmin,
            range_max_m=rmax,
            ranges=ranges,
            lidar_pose=(x + c * lx - s * ly, y + s * lx + c * ly, _wrap(psi + lyaw)),
            time_increment_s=inc,
            scan_time_s=scan_time if math.isfinite(scan_time) and scan_time > 0.0 else 0.0,
        )

    def ground_truth(self):
        """A robot has no ground truth: the judge works from measurements (twin serve's report has it)."""
        return None

    def stop(self) -> None:
        """Publish a zero command (speed 0, steering 0) and wait briefly until it is acknowledged."""
        self.publish(Command(t_s=self.now_s(), v_m_s=0.0, delta_rad=0.0))
        self._cmd_pub.flush(0.1 if self.lost_after_s is not None else 0.3)  # a lost robot may never ack

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.stop()
            self.stopped_after_s = self.silence_s()
            self._log("published a zero command")
        finally:
            self.node.close()
