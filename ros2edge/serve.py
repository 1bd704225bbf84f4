"""``python -m twin serve SCENARIO.toml`` (also ``python -m ros2edge serve``): the scenario's twin as a
ROS 2 robot over DDS. The twin finds this module through its entry point (``twin.serve`` in the group
``trailer_twin.commands``, pyproject.toml); the simulator never imports the wire.

Each control period (``control_dt_s``, 0.1 s) the server steps the twin with the latest command
and publishes what the robot's drivers would (topics and frames from
:class:`ros2wire.robot.RobotTopics`, names overridable in the scenario's ``[ros2]`` table)::

    /scan          sensor_msgs/LaserScan      frame laser, each LiDAR sweep (10 Hz)
    /hitch/imu     sensor_msgs/Imu            frame trailer: orientation = zeta, angular_velocity.z = omega
    /joint_states  sensor_msgs/JointState     hitch = measured theta, steering = measured delta
    /tf            tf2_msgs/TFMessage         odom->base_link, odom->trailer
    /tf_static     tf2_msgs/TFMessage         base_link->laser, once (transient local, as tf2's static broadcaster)
    /odom          nav_msgs/Odometry          rear-axle pose in odom (SLAM-grade, measured), twist v, yaw rate
    /clock         rosgraph_msgs/Clock        simulated time, only with --rtf

and obeys ``/cmd_ackermann`` (and ``/cmd_vel`` with ``--cmd-vel``: ``geometry_msgs/Twist``, or
``TwistStamped`` with ``--cmd-vel twist_stamped``). With no command for
``COMMAND_TIMEOUT_S`` (0.5 s robot time) it brakes (speed 0, steering held), as a real driver's
watchdog does. A command that is not finite, a Twist whose ``linear.x`` or ``angular.z`` is not,
or an ``AckermannDriveStamped`` stamped more than ``COMMAND_STALE_S`` from the robot's clock is
refused (counted per reason in the report, logged once per reason per 5 s); a good one is clamped
to the robot's top speed and steering limit and logged as obeyed. Until the first command arrives
the twin holds at t = 0 and republishes its first observation each period (``--no-wait``: the
clock runs from the start). ``/odom`` goes last in each period, so a subscriber that waits for
it has the period's other messages too.

Time: without ``--rtf`` the twin runs in real time and stamps carry the wall clock (system time,
as on a real robot); with ``--rtf X`` it runs X simulated seconds per wall second and publishes
``/clock`` (stamps are simulated time, from 0). A period the server cannot finish in time is
counted (``late_steps``), never skipped: simulated time then runs slower than asked.

Ground truth (collision, jackknife, clearance, the true trailer position against the goal) stays
on this side: it goes into ``--report FILE`` (JSON, written when the server stops), never onto a
topic. The server stops on SIGINT/SIGTERM or after ``--duration`` simulated seconds.

``--lockstep`` (benchmarks): no clock of its own; each command received steps the twin once and
publishes at once, the DDS analogue of the in-process lock-step twin.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ros2wire import dds, msgs
from ros2wire.robot import TWIST_STAMPED, command_from_twist, robot_topics
from ttutil.atomic import write_json_atomic
from ttutil.outpath import check_output_file
from ttutil.shutdown import Interrupted, graceful_shutdown
from twin.collision import CollisionReport
from twin.geometry import kinematic_yaw_rate, trailer_pose, trailer_xy
from twin.scenario import Scenario, ScenarioError, load_scenario
from twin.sim import LaserScan, Observation, Twin
from twin.state import IPSI, IV, IX, IY

COMMAND_TIMEOUT_S = 0.5  # no command for this long (robot time): brake
COMMAND_STALE_S = 0.5  # an AckermannDriveStamped stamped further from the robot's clock is refused
_REFUSAL_LOG_S = 5.0  # a refusal reason is logged at most this often
_LOG_EVERY_S = 0.1


@dataclass
class ServeOptions:
    rtf: float | None = None  # None: real time, wall-clock stamps, no /clock
    cmd_vel: bool = False  # also obey geometry_msgs/Twist (or TwistStamped) on the cmd_vel topic
    cmd_vel_stamped: bool = False  # cmd_vel carries TwistStamped (Nav2's default) instead of Twist
    duration_s: float | None = None  # simulated seconds (default: scenario time limit + 30 s)
    report: Path | None = None
    scan_delay_s: float = 0.0  # fault injection: publish each scan this late (stamped when taken)
    drop_scans_after_s: float | None = None  # fault injection: no scan after this simulated time
    quiet: bool = False
    wait_for_command: bool = True  # hold at t = 0 (publishing) until the first command arrives
    lockstep: bool = False  # no clock of its own: each command received steps the twin once (benchmarks)


@dataclass
class _Judge:
    goal_xy: np.ndarray
    tolerance_m: float
    collision: bool = False
    jackknife: bool = False
    min_clearance_m: float = math.inf
    contacts: list[str] = field(default_factory=list)
    goal_reached: bool = False
    first_contact_t_s: float | None = None

    def update(self, t_s: float, rep: CollisionReport, trailer_xy: np.ndarray) -> None:
        self.min_clearance_m = min(self.min_clearance_m, float(rep.min_clearance_m))
        hit = bool(rep.collision) or bool(rep.self_collision)
        self.collision |= bool(rep.collision)
        self.jackknife |= bool(rep.self_collision)
        if hit:
            if self.first_contact_t_s is None:
                self.first_contact_t_s = t_s
            for c in rep.contacts:
                if c not in self.contacts and len(self.contacts) < 20:
                    self.contacts.append(c)
        if float(np.linalg.norm(trailer_xy - self.goal_xy)) <= self.tolerance_m:
            self.goal_reached = True


class TwinServer:
    """The twin of one scenario behind :class:`ros2wire.dds.Node` (see the module docstring)."""

    def __init__(self, scenario: Scenario, options: ServeOptions) -> None:
        self.sc, self.opt = scenario, options
        self.topics = robot_topics(scenario.ros2, f"{scenario.source or scenario.name}: ros2")
        self.twin = Twin(scenario.twin_config())
        self.params = self.twin.params
        self.dt_s = float(self.twin.cfg.control_dt_s)
        self.obs = self.twin.reset()
        self.laser_mount = self._laser_mount()
        T = self.topics
        self.node = dds.Node("twin_serve")
        sensor = dds.COMMAND_WRITER  # reliable writers match best-effort and reliable readers
        published = {"odom": T.odom, "scan": T.scan, "imu": T.imu, "joint_states": T.joint_states, "tf": T.tf}
        self.pub = {k: self.node.publisher(topic, T.type_of(k), qos=sensor) for k, topic in published.items()}
        if options.rtf is not None:
            self.pub["clock"] = self.node.publisher(T.clock, T.type_of("clock"), qos=sensor)
        self.pub["tf_static"] = self.node.publisher(T.tf_static, T.type_of("tf_static"), qos=dds.STATIC_TF_WRITER)
        cmd_qos = dds.QosProfile(reliable=True, depth=10)  # as a robot driver's default-QoS subscription
        self.node.subscription(T.cmd_ackermann, T.type_of("cmd_ackermann"), self._on_ackermann, qos=cmd_qos)
        if options.cmd_vel_stamped or T.command == "twist_stamped":
            self.node.subscription(T.cmd_vel, TWIST_STAMPED, lambda m: self._on_twist(m.twist), qos=cmd_qos)
        elif options.cmd_vel or T.command == "twist":
            self.node.subscription(T.cmd_vel, T.type_of("cmd_vel"), self._on_twist, qos=cmd_qos)
        goal = scenario.goal
        self.judge = _Judge(np.array([goal.x, goal.y], dtype=float), float(goal.tolerance_m))
        self.cmd = (0.0, 0.0)
        self.cmd_t_s: float | None = None  # robot time of the latest command
        self.n_commands = 0
        self.command_log: list[list[float]] = []  # [t_s, v, delta] of each command obeyed (clamped)
        self.commands_refused: dict[str, int] = {}  # reason -> count (non_finite, stale_stamp)
        self.commands_clamped = 0  # obeyed after clamping to max_speed_m_s / max_steer_rad
        self._refusal_logged: dict[str, float] = {}
        self.late_steps = self.brake_steps = self.steps = 0
        self.scans_published = self.scans_dropped = 0
        self._scan_queue: deque[tuple[float, dict]] = deque()  # (due monotonic, msg), --scan-delay
        self._pending = 0  # --lockstep: commands received and not yet stepped
        self.step_ms: list[float] = []  # wall time of each twin step (physics + LiDAR)
        self.stopped_by = ""
        self._wall0 = self._wall_run0 = time.monotonic()  # start; start of the clock (first command)
        self._epoch0_ns = time.time_ns()
        self._publish_static()

    # ----------------------------------------------------------------------------- commands
    def _now_s(self) -> float:
        return float(self.twin.time_s)

    def _on_ackermann(self, msg: Any) -> None:
        h = msg.header.stamp
        stamp_s = float(h.sec) + 1e-9 * float(h.nanosec)
        if stamp_s != 0.0:  # an unstamped command (zero stamp, e.g. `ros2 topic pub`) is not aged
            age = self._stamp_ns() * 1e-9 - stamp_s
            if not math.isfinite(age) or abs(age) > COMMAND_STALE_S:
                self._refuse("stale_stamp", f"command stamped {-age:+.3f} s from the robot's clock")
                return
        self._command(msg.drive.speed, msg.drive.steering_angle)

    def _on_twist(self, msg: Any) -> None:
        try:
            v, delta = command_from_twist(
                msg.linear.x, msg.angular.z, self.params.wheelbase_m, self.topics.twist_angular, self.cmd[1]
            )
        except ValueError as exc:  # non-finite linear.x / angular.z
            self._refuse("non_finite", str(exc))
            return
        self._command(v, delta)

    def _refuse(self, reason: str, detail: str) -> None:
        """A command a driver would drop: counted per reason (report), logged once per reason per
        ``_REFUSAL_LOG_S``; the watchdog brakes if no good command follows."""
        self.commands_refused[reason] = n = self.commands_refused.get(reason, 0) + 1
        now = time.monotonic()
        if now - self._refusal_logged.get(reason, -math.inf) >= _REFUSAL_LOG_S:
            self._refusal_logged[reason] = now
            if not self.opt.quiet:
                print(f"twin serve: refused a command ({reason}: {detail}; {n} so far)", file=sys.stderr)

    def _command(self, v: Any, delta: Any) -> None:
        v, delta = float(v), float(delta)
        if not (math.isfinite(v) and math.isfinite(delta)):
            self._refuse("non_finite", f"v={v} delta={delta}")
            return
        vmax, dmax = float(self.params.max_speed_m_s), float(self.params.max_steer_rad)
        vc, dc = min(max(v, -vmax), vmax), min(max(delta, -dmax), dmax)  # what the drive can do
        if (vc, dc) != (v, delta):
            self.commands_clamped += 1
        self.cmd = (vc, dc)
        self.cmd_t_s = self._now_s()
        self._pending += 1
        self.n_commands += 1
        self.command_log.append([round(self.cmd_t_s, 4), round(vc, 5), round(dc, 5)])

    def _applied(self) -> tuple[float, float]:
        if self.cmd_t_s is None or self._now_s() - self.cmd_t_s > COMMAND_TIMEOUT_S + 1e-9:
            self.brake_steps += 1
            return 0.0, self.cmd[1]
        return self.cmd

    # ----------------------------------------------------------------------------- publishing
    def _stamp_ns(self) -> int:
        if self.opt.rtf is not None:
            return int(round(self._now_s() * 1e9))
        return time.time_ns()

    def _laser_mount(self) -> tuple[float, float, float]:
        """base_link -> laser (x, y, yaw) from the compiled model (the LiDAR site on the body)."""
        d, ids = self.twin.data, self.twin.ids
        R = d.xmat[ids.base_body].reshape(3, 3)
        rel = R.T @ (d.site_xpos[ids.lidar_site] - d.xpos[ids.base_body])
        Rs = R.T @ d.site_xmat[ids.lidar_site].reshape(3, 3)
        return float(rel[0]), float(rel[1]), math.atan2(Rs[1, 0], Rs[0, 0])

    def _publish_static(self) -> None:
        """/tf_static: the fixed transforms (the LiDAR's mount), once; late subscribers get it too."""
        T = self.topics
        lx, ly, lyaw = self.laser_mount
        self.pub["tf_static"].publish(
            msgs.tf_msg([msgs.transform_stamped(self._stamp_ns(), T.base_frame, T.laser_frame, lx, ly, lyaw)])
        )

    def _publish(self, obs: Observation) -> None:
        T, t_ns = self.topics, self._stamp_ns()
        frames = msgs.FrameIds(map=T.odom_frame, base_link=T.base_frame, lidar=T.laser_frame, trailer=T.trailer_frame)
        x = obs.state
        v_meas, delta_meas = float(obs.input_meas[IV]), float(obs.input_meas[1])
        if "clock" in self.pub:
            self.pub["clock"].publish({"clock": msgs.stamp(t_ns)})
        if obs.scan is not None:
            self._scan(obs.scan, t_ns, frames)
        self.pub["imu"].publish(msgs.imu_msg(t_ns, frames, float(obs.imu_yaw_rad), float(obs.imu_yaw_rate_rad_s)))
        self.pub["joint_states"].publish(
            {
                "header": msgs.header(t_ns, T.base_frame),
                "name": [T.hitch_joint, T.steering_joint],
                "position": [float(obs.hitch_angle_rad), delta_meas],
                "velocity": [],
                "effort": [],
            }
        )
        tp = trailer_pose(x, self.params)
        self.pub["tf"].publish(
            msgs.tf_msg(
                [
                    msgs.transform_stamped(t_ns, T.odom_frame, T.base_frame, x[IX], x[IY], x[IPSI]),
                    msgs.transform_stamped(t_ns, T.odom_frame, T.trailer_frame, tp[0], tp[1], tp[2]),
                ]
            )
        )
        self.pub["odom"].publish(
            msgs.odometry_msg(
                t_ns, frames, x[IX], x[IY], x[IPSI], v_meas, kinematic_yaw_rate(v_meas, delta_meas, self.params)
            )
        )

    def _scan(self, scan: LaserScan, t_ns: int, frames: msgs.FrameIds) -> None:
        drop = self.opt.drop_scans_after_s
        if drop is not None and self._now_s() >= drop:
            self.scans_dropped += 1
            return
        rng = np.asarray(scan.ranges, dtype=float)
        msg = msgs.laser_scan_msg(
            t_ns,
            frames,
            scan.angle_min_rad,
            scan.angle_increment_rad,
            scan.range_min_m,
            scan.range_max_m,
            rng,
            1.0 / float(self.twin.cfg.lidar_rate_hz),
        )
        if self.opt.scan_delay_s > 0:
            self._scan_queue.append((time.monotonic() + self.opt.scan_delay_s / self._rate(), msg))
            return
        self.pub["scan"].publish(msg)
        self.scans_published += 1

    def _flush_delayed_scans(self) -> None:
        now = time.monotonic()
        while self._scan_queue and self._scan_queue[0][0] <= now:
            self.pub["scan"].publish(self._scan_queue.popleft()[1])
            self.scans_published += 1

    def _rate(self) -> float:
        return 1.0 if self.opt.rtf is None else float(self.opt.rtf)

    # ----------------------------------------------------------------------------- loop
    def run(self) -> None:
        """Serve until ``duration_s`` simulated seconds have passed (or a signal interrupts)."""
        duration = self.opt.duration_s if self.opt.duration_s is not None else self.sc.time_limit_s + 30.0
        period_wall = self.dt_s / self._rate()
        self._publish(self.obs)
        if self.opt.lockstep:
            self._run_lockstep(duration)
            return
        deadline = time.monotonic() + period_wall
        while self.opt.wait_for_command and self.cmd_t_s is None:  # a robot at rest, waiting for a driver
            self._spin_until(deadline)
            if self.cmd_t_s is None:
                self._publish(self.obs)
            deadline = max(deadline + period_wall, time.monotonic())
        self._wall_run0 = time.monotonic()
        while self._now_s() < duration - 1e-9:
            self._spin_until(deadline)
            self._step(*self._applied())
            deadline += period_wall
            if time.monotonic() > deadline:  # this period overran: count it, start the next at once
                self.late_steps += 1
                deadline = time.monotonic()
        self.stopped_by = "duration"

    def _step(self, v: float, delta: float) -> None:
        t0 = time.perf_counter()
        self.obs = self.twin.step(v, delta)
        self.step_ms.append(1e3 * (time.perf_counter() - t0))
        self.steps += 1
        self.judge.update(
            self._now_s(),
            self.twin.collision_report(),
            np.asarray(trailer_xy(self.obs.state_true, self.params), dtype=float),
        )
        self._publish(self.obs)

    def _run_lockstep(self, duration: float) -> None:
        """Each command steps the twin once, at once (no watchdog: nothing moves between commands)."""
        self._wall_run0 = time.monotonic()
        while self._now_s() < duration - 1e-9:
            if self._pending == 0:
                self.node.spin_once(0.05)
                continue
            self._pending = 0
            self._step(*self.cmd)
        self.stopped_by = "duration"

    def _spin_until(self, deadline: float) -> None:
        while True:
            self._flush_delayed_scans()
            left = deadline - time.monotonic()
            if left <= 0:
                self.node.spin_once(0.0)
                return
            wait = left
            if self._scan_queue:
                wait = min(wait, max(0.0, self._scan_queue[0][0] - time.monotonic()))
            self.node.spin_once(wait)

    def report(self) -> dict[str, Any]:
        j = self.judge
        wall = time.monotonic() - self._wall_run0
        tr = np.asarray(trailer_xy(self.obs.state_true, self.params), dtype=float)
        return {
            "scenario": self.sc.name,
            "trailer": self.sc.trailer,
            "payload_kg": float(self.sc.payload_kg),
            "time_s": round(self._now_s(), 6),
            "steps": self.steps,
            "late_steps": self.late_steps,
            "rtf_target": self.opt.rtf if self.opt.rtf is not None else 1.0,
            "rtf_achieved": float(self._now_s() / wall) if wall > 0 else None,
            "collision": bool(j.collision),
            "jackknife": bool(j.jackknife),
            "min_clearance_m": float(j.min_clearance_m) if math.isfinite(j.min_clearance_m) else None,
            "first_contact_t_s": j.first_contact_t_s,
            "contacts": list(j.contacts),
            "goal_reached": bool(j.goal_reached),
            "goal_error_m": float(np.linalg.norm(tr - j.goal_xy)),
            "state_true": [float(v) for v in self.obs.state_true],
            "commands_received": self.n_commands,
            "commands_refused": dict(self.commands_refused),
            "commands_refused_total": int(sum(self.commands_refused.values())),
            "commands_clamped": self.commands_clamped,
            "brake_steps": self.brake_steps,
            "scans_published": self.scans_published,
            "scans_dropped": self.scans_dropped,
            "step_ms": _stats_ms(self.step_ms),
            "stopped_by": self.stopped_by,
            "command_log": self.command_log,
        }

    def close(self) -> None:
        self.node.close()


def _stats_ms(xs: list[float]) -> dict[str, float | None]:
    if not xs:
        return {"median": None, "p99": None}
    a = np.asarray(xs, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99))}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m twin serve", description="the scenario's twin as a ROS 2 robot over DDS (see docs/ros2.md)"
    )
    p.add_argument("scenario", help="scenario TOML (see scenarios/)")
    p.add_argument("--report", help="ground-truth report (JSON), written when the server stops")
    p.add_argument(
        "--rtf",
        type=float,
        default=None,
        help="real-time factor (simulated s per wall s); publishes /clock. Default: real time",
    )
    p.add_argument(
        "--cmd-vel",
        nargs="?",
        const="twist",
        default=None,
        choices=("twist", "twist_stamped"),
        help="also obey /cmd_vel: geometry_msgs/Twist (the default with no value) or TwistStamped (Nav2's)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop after this many simulated seconds (default: the scenario's time limit + 30 s)",
    )
    p.add_argument(
        "--no-wait",
        action="store_true",
        help="start the clock at once (default: hold at t = 0, publishing, until the first command)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="no clock of its own: each command steps the twin once, at once (benchmarks)",
    )
    p.add_argument("--quiet", action="store_true", help="no start/stop lines")
    f = p.add_argument_group("fault injection (tests)")
    f.add_argument("--scan-delay", type=float, default=0.0, help="publish each scan this many robot seconds late")
    f.add_argument("--drop-scans-after", type=float, default=None, help="publish no scan after this simulated time")
    return p


def _options(args: argparse.Namespace) -> tuple[Scenario, ServeOptions]:
    """The scenario and the options from the command line; ScenarioError / ValueError / OSError (one line)."""
    sc = load_scenario(args.scenario)
    robot_topics(sc.ros2, f"{sc.source}: ros2")  # the [ros2] table (the twin's loader keeps it opaque)
    if args.rtf is not None and not (math.isfinite(args.rtf) and 0.05 <= args.rtf <= 20.0):
        raise ScenarioError(f"--rtf: must be in 0.05..20, got {args.rtf:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ScenarioError(f"--duration: must be > 0, got {args.duration:g}")
    if args.scan_delay < 0 or not math.isfinite(args.scan_delay):
        raise ScenarioError(f"--scan-delay: must be >= 0, got {args.scan_delay:g}")
    report = Path(args.report) if args.report else None
    if report is not None:
        check_output_file(report, overwrite=True)
    return sc, ServeOptions(
        rtf=args.rtf,
        cmd_vel=args.cmd_vel is not None,
        cmd_vel_stamped=args.cmd_vel == "twist_stamped",
        duration_s=args.duration,
        report=report,
        scan_delay_s=args.scan_delay,
        drop_scans_after_s=args.drop_scans_after,
        quiet=args.quiet,
        wait_for_command=not args.no_wait,
        lockstep=args.lockstep,
    )


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    try:
        sc, opts = _options(args)
    except (ScenarioError, ValueError, OSError) as exc:
        print(f"twin serve: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    with graceful_shutdown():
        return _serve(sc, opts)


def _serve(sc: Scenario, opts: ServeOptions) -> int:
    """Build the server, serve until the duration or a signal, write the report; the exit status."""
    server = None
    try:
        try:
            server = TwinServer(sc, opts)
        except ValueError as exc:  # [ros2] table, twin config
            print(f"twin serve: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2
        if not opts.quiet:
            print(
                f"twin serve: {sc.name} on DDS domain {server.node.domain} "
                f"({'real time' if opts.rtf is None else f'rtf {opts.rtf:g}, /clock'}; "
                f"{dds.ENV_URI}={os.environ.get(dds.ENV_URI)})",
                file=sys.stderr,
                flush=True,
            )
        server.run()
    except Interrupted as exc:
        if server is not None:
            server.stopped_by = exc.signal_name
        # a stop request is this command's normal end
    finally:
        if server is not None:
            rep = server.report()
            server.close()
            if opts.report is not None:
                write_json_atomic(opts.report, rep)
            if not opts.quiet:
                print(
                    f"twin serve: stopped ({rep['stopped_by']}) at t = {rep['time_s']:.1f} s, "
                    f"collision {rep['collision']}, jackknife {rep['jackknife']}, late steps "
                    f"{rep['late_steps']}" + (f"; wrote {opts.report}" if opts.report else ""),
                    file=sys.stderr,
                )
    return 0
