"""Wall-clock operation of the 10 Hz loop against a live robot (``nav run --robot ros2``).

The tick itself is :mod:`nav.loop.runner`'s; this module adds what a robot that does not wait for
the stack needs, as a :class:`WallClockIO` wrapped around the live adapter (:class:`ros2edge.ros2_io.Ros2IO`):

- **Deadlines.** The robot's ``/odom`` starts a tick; its command is due one control period later
  (on the robot's clock: wall time, or ``/clock`` scaled to wall time). A tick whose command goes
  out later is *late*: counted, logged (one line, the first few and then every 50th), and its
  command still sent; nothing is skipped silently.
- **Stale or refused data.** Before a command goes out, the adapter takes in what has arrived
  (``poll``) and the age of the newest accepted pose, scan, hitch IMU and joint states is checked
  on the robot's clock against each input's bound (2.5 periods of its nominal 10 Hz rate: one lost
  message is tolerated, the second brakes), and whether the newest message of each was refused at
  the wire (:mod:`nav.io.validate`). A stale or refused input replaces the command by a brake
  (speed 0, steering held) and the stack says which input and why (a log line when braking starts
  and when good data returns; counts and episodes in ``result.json``). The stack never drives on
  stale or refused data. An episode longer than ``fail_after_s`` ends the run with
  ``failure_reason`` ``stale_<input>`` or ``bad_<input>`` (:class:`nav.io.validate.InputFault`;
  the adapter publishes the zero command on close).
- **Robot lost.** The adapter raises :class:`nav.io.types.RobotLost` when ``/odom`` stops; the run
  ends as ``failure_reason = "robot_lost"``.
- **Clean stop.** SIGINT and SIGTERM (:mod:`ttutil.shutdown`) end the run as ``"interrupted"``; on
  every end (goal, failure, signal, lost robot) the adapter publishes a zero command before the
  process exits and ``result.json`` is written with the reason.

:func:`run_ros2` runs one scenario that way (``result.json`` gains a ``wallclock`` section).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

from nav.io.types import Command, Observation
from nav.io.validate import INPUTS, InputFault, Refusal
from nav.loop.runner import run_scenario
from ros2edge.ros2_io import Ros2Config, Ros2IO
from ros2wire.robot import robot_topics
from twin.params import SystemParams, system_params
from twin.scenario import Scenario

_LOG_FIRST = 5  # late ticks logged one by one, then every _LOG_EVERY-th
_LOG_EVERY = 50


@dataclass(frozen=True)
class WallClockConfig:
    period_s: float = 0.1  # control period (robot seconds), the twin's control_dt_s
    # newest accepted message older than this when a command goes out: brake. 2.5 periods of each
    # input's nominal rate (10 Hz for all four on the twin and the Hunter): one lost message passes,
    # the second brakes within 0.3 s of the first that was missing.
    pose_stale_s: float = 0.25  # /odom
    scan_stale_s: float = 0.25  # /scan
    hitch_stale_s: float = 0.25  # /hitch/imu
    joint_states_stale_s: float = 0.25  # /joint_states
    fail_after_s: float = 1.0  # braked this long (wall) for one input: the run ends, naming it

    def stale_s(self, key: str) -> float:
        bounds = {
            "pose": self.pose_stale_s,
            "scan": self.scan_stale_s,
            "hitch": self.hitch_stale_s,
            "joint_states": self.joint_states_stale_s,
        }
        return float(bounds.get(key, self.pose_stale_s))


class LiveIO(Protocol):
    """What :class:`WallClockIO` needs of the live adapter (:class:`ros2edge.ros2_io.Ros2IO`)."""

    @property
    def params(self) -> SystemParams | None: ...
    @property
    def uses_clock(self) -> bool: ...  # stamps come from the robot's /clock (else the system clock)
    @property
    def n_commands(self) -> int: ...
    @property
    def lost_after_s(self) -> float | None: ...  # wall s from the last /odom to robot_lost, if declared
    @property
    def stopped_after_s(self) -> float | None: ...  # wall s from the last /odom to the final zero command

    def reset(self) -> Observation: ...
    def observe(self) -> Observation: ...
    def send(self, cmd: Command) -> Observation: ...
    def publish(self, cmd: Command) -> None: ...
    def poll(self) -> None: ...  # take in what has arrived (no waiting)
    def ages_s(self) -> dict[str, float]: ...  # the watched inputs' ages on the robot's clock
    def faults(self) -> dict[str, Refusal]: ...  # inputs whose newest message was refused
    def robot_now_s(self) -> float: ...
    def now_s(self) -> float: ...
    def wire_summary(self) -> dict[str, Any]: ...
    def close(self) -> None: ...


class WallClockIO:
    """A :class:`nav.io.types.RobotIO` that adds deadlines and stale-data braking to a live adapter
    (:class:`LiveIO`)."""

    realtime = True  # the world does not wait for the loop: plan in a worker thread (nav.loop.async_plan)

    def __init__(self, io: LiveIO, config: WallClockConfig | None = None, log: Callable[[str], None] | None = None):
        self.io = io
        self.cfg = config or WallClockConfig()
        self._log = log if log is not None else (lambda line: print(f"nav: {line}", file=sys.stderr))
        self.params = io.params
        self.n_ticks = self.late_ticks = self.stale_ticks = 0
        self.worst_late_ms = 0.0
        self.stale_episodes: list[dict[str, Any]] = []
        self._stale: dict[str, Any] | None = None
        self._stale_since: dict[str, float] = {}  # input -> wall time it went bad (this episode)
        self._obs_wall = time.monotonic()  # when the current observation was handed to the stack
        self._obs_robot_s = 0.0
        self.end_reason = ""

    # the tick's budget in wall seconds: one period of robot time
    def _budget_wall_s(self) -> float:
        if not self.io.uses_clock:
            return self.cfg.period_s
        dt_robot = self.io.robot_now_s() - self._obs_robot_s
        dt_wall = time.monotonic() - self._obs_wall
        rate = dt_robot / dt_wall if dt_wall > 1e-3 and dt_robot > 0 else 1.0
        return self.cfg.period_s / max(rate, 1e-3)

    def _handed(self, obs: Observation) -> Observation:
        self._obs_wall = time.monotonic()
        self._obs_robot_s = self.io.robot_now_s()
        return obs

    def reset(self) -> Observation:
        return self._handed(self.io.reset())

    def observe(self) -> Observation:
        return self.io.observe()

    def send(self, cmd: Command) -> Observation:
        self.n_ticks += 1
        used_s = time.monotonic() - self._obs_wall
        budget_s = self._budget_wall_s()
        if used_s > budget_s:
            self.late_ticks += 1
            self.worst_late_ms = max(self.worst_late_ms, 1e3 * (used_s - budget_s))
            if self.late_ticks <= _LOG_FIRST or self.late_ticks % _LOG_EVERY == 0:
                self._log(
                    f"late tick {self.n_ticks}: command {1e3 * used_s:.0f} ms after its observation "
                    f"(budget {1e3 * budget_s:.0f} ms; {self.late_ticks} late so far)"
                )
        bad = self._bad_inputs()
        if bad:
            self.stale_ticks += 1
            now = time.monotonic()
            if self._stale is None:
                what = ", ".join(f"{k} {why}" for k, (_, why) in bad.items())
                self._log(f"bad input at t = {cmd.t_s:.1f} s ({what}): braking")
                self._stale = {
                    "t_s": round(float(cmd.t_s), 3),
                    "what": sorted(bad),
                    "why": {k: why for k, (_, why) in bad.items()},
                    "ticks": 0,
                }
                self._stale_since = {}
                self.stale_episodes.append(self._stale)
            self._stale["ticks"] += 1
            for k in bad:
                self._stale_since.setdefault(k, now)
                if k not in self._stale["what"]:
                    self._stale["what"] = sorted([*self._stale["what"], k])
                    self._stale["why"][k] = bad[k][1]
            self._stale_since = {k: t for k, t in self._stale_since.items() if k in bad}
            cmd = Command(t_s=cmd.t_s, v_m_s=0.0, delta_rad=cmd.delta_rad)  # brake, hold the steering
            first = min(self._stale_since, key=lambda k: (self._stale_since[k], INPUTS.index(k)))
            if now - self._stale_since[first] >= self.cfg.fail_after_s:
                self.io.publish(cmd)  # the brake goes out now; close() follows with the zero command
                kind, why = bad[first]
                self.end_reason = f"{kind}_{first}"
                raise InputFault(
                    self.end_reason,
                    f"{self.end_reason}: {first} {why} for {now - self._stale_since[first]:.2f} s "
                    f"(> {self.cfg.fail_after_s:g} s)",
                )
        elif self._stale is not None:
            self._log(f"good data again at t = {cmd.t_s:.1f} s: resuming")
            self._stale = None
            self._stale_since = {}
        return self._handed(self.io.send(cmd))

    def _bad_inputs(self) -> dict[str, tuple[str, str]]:
        """{input: ("stale" | "bad", why)} for the inputs that must stop the robot now."""
        self.io.poll()  # what arrived while the stack computed: ages as of now
        out: dict[str, tuple[str, str]] = {}
        for k, r in self.io.faults().items():
            out[k] = ("bad", f"refused ({r.reason}: {r.detail})")
        for k, a in self.io.ages_s().items():
            if k not in out and a > self.cfg.stale_s(k):
                out[k] = ("stale", f"{a:.2f} s old (> {self.cfg.stale_s(k):g} s)")
        return {k: out[k] for k in INPUTS if k in out}

    def now_s(self) -> float:
        return self.io.now_s()

    def ground_truth(self):
        return None

    def close(self) -> None:
        self.io.close()

    def result_extras(self) -> dict[str, Any]:
        """The ``wallclock`` section of result.json."""
        io = self.io
        return {
            "wallclock": {
                "period_s": self.cfg.period_s,
                "clock": "/clock" if io.uses_clock else "wall",
                "ticks": self.n_ticks,
                "late_ticks": self.late_ticks,
                "worst_late_ms": round(self.worst_late_ms, 3),
                "stale_ticks": self.stale_ticks,
                "stale_episodes": self.stale_episodes[:50],
                "pose_stale_s": self.cfg.pose_stale_s,
                "scan_stale_s": self.cfg.scan_stale_s,
                "hitch_stale_s": self.cfg.hitch_stale_s,
                "joint_states_stale_s": self.cfg.joint_states_stale_s,
                "fail_after_s": self.cfg.fail_after_s,
                "end_reason": self.end_reason,
                "commands_published": int(io.n_commands),
                # wall seconds from the robot's last /odom to: robot_lost declared, the final zero command
                "lost_after_s": _round(io.lost_after_s),
                "zero_command_after_s": _round(io.stopped_after_s),
            },
            "wire": io.wire_summary(),
        }


def _round(v: float | None) -> float | None:
    return None if v is None else round(float(v), 4)


def run_ros2(
    scenario: Scenario,
    out_dir: str | os.PathLike,
    model_dir: str | os.PathLike | None = None,
    residual: bool = True,
    rerun: bool = False,
    progress: bool = False,
    config: WallClockConfig | None = None,
    ros2_config: Ros2Config | None = None,
) -> dict:
    """Run ``scenario`` closed loop against the ROS 2 robot on the DDS domain (``ROS_DOMAIN_ID``).

    The robot's parameters (geometry, limits) are the scenario's trailer/payload records
    (:func:`twin.params.system_params`); the topic map is the scenario's ``[ros2]`` table. Raises
    :class:`ttutil.shutdown.Interrupted` after writing ``result.json`` when a signal stopped it.
    """
    params = system_params(scenario.trailer, scenario.payload_kg)
    topics = robot_topics(scenario.ros2, f"{scenario.source or scenario.name}: ros2")
    rcfg = ros2_config if ros2_config is not None else Ros2Config()
    rcfg = replace(rcfg, topics=topics)
    cfg = config or WallClockConfig(period_s=float(params.control_dt_s))
    io = WallClockIO(Ros2IO(params, rcfg), cfg)
    return run_scenario(scenario, out_dir, model_dir, residual=residual, rerun=rerun, io=io, progress=progress)
