"""The real robot's delays and actuator dynamics that the lock-step twin otherwise lacks.

The ideal twin applies the command computed from the observation at t_k from t_k on and measures
every signal at the instant the control step ends. The paper's robot (Sec. VI-A: HUNTER SE, OS0-128
LiDAR, DLIO SLAM, a hitch IMU, two NUCs, MPC ~20 ms, ROS) does neither. :class:`ErrorSources` names
each difference as a parameter with its source; :class:`RobotErrors` applies them inside
:class:`twin.sim.Twin` (command path at the low-level rate, sensor path from a history of true
signals sampled every low-level sub-step, linearly interpolated), deterministic given the seed.

Sources of the defaults (``ErrorSources.robot()``). Where no datasheet gives a number it is an
estimate from the named mechanism, marked "estimate":

- ``command_latency_s = 0.06``: the MPC's ~20 ms solve (paper Sec. VI-A: the command computed from the
  state at t_k cannot act before the solve ends), the ROS hop between the two NUCs (~5-10 ms,
  estimate) and the AgileX driver / CAN path: the command frame is sent in the driver's 50 Hz loop
  (up to 20 ms wait) and taken by the motor controllers in their next cycle (estimate, ~10-20 ms).
  Quantised to the low-level period (20 ms at 50 Hz).
- ``steer_servo_tau_s = 0.08``: the steering motor's position loop as a first-order lag of the
  rate-limited steering reference (the twin's servo alone follows the rate-limited reference
  with a stiff position actuator). 80 ms is an estimate for a geared DC steering motor under load.
- ``odom_latency_s = 0.02``: wheel speeds and steering angle come back over CAN at 50 Hz
  (estimate: one feedback period).
- ``pose_latency_s = 0.05``, ``pose_jitter_s = 0.01``: DLIO's pose refers to the end of the LiDAR
  sweep it processed; packetisation and transport of an OS0-128 frame (~10-20 ms) plus the
  registration (~10-20 ms on an i7 NUC, DLIO paper) and the NUC-to-NUC hop (estimates). The
  jitter (uniform +-) is the variation of that processing time.
- ``lidar_latency_s = 0.02``, ``lidar_sweep_s = 0.1``: the OS0 spins at 10 Hz (paper: LiDAR rate =
  dt), so one scan's beams are captured over 100 ms; the 2D occupancy grid is built from the
  scan as if every beam left the pose at the end of the sweep (no deskew): motion distortion.
  The scan reaches perception ~20 ms after its last beam (transport, estimate).
- ``imu_latency_s = 0.015``, ``imu_jitter_s = 0.005``: the hitch IMU's yaw / yaw rate over
  USB-serial at 100-200 Hz plus its on-board filter (estimate).

Implementation notes: command latency and the servo lag act on the low-level sub-steps; the
measured signals at the end of step k are the true ones at ``t_k - latency (+ jitter)``, read from a
ring of sub-step samples (exact at sample times, linear between; a latency longer than the ring is
clamped to its oldest sample). The LiDAR sweep is cast in ``lidar_chunks`` groups of beams, each
from the LiDAR pose at its capture time within the sweep, against the scene as it is now (static
obstacles are exact; a moving obstacle is where it is at the end of the step, at most
``speed x (sweep + latency)`` off). Jitter draws come from their own generator (seeded from the
twin's seed), so switching a source on or off leaves the sensor-noise stream untouched.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from twin.errors import TwinConfigError

# the signals the sensor path reads, per sub-step sample
_T, _X, _Y, _PSI, _ZETA, _OMEGA, _THETA, _V, _DELTA, _LX, _LY, _LYAW = range(12)
_N_SIG = 12


@dataclass(frozen=True)
class ErrorSources:
    """The robot's error sources (seconds; 0 switches one off). Defaults: all off (the ideal twin);
    :meth:`robot` gives the documented robot values (module docstring)."""

    command_latency_s: float = 0.0
    steer_servo_tau_s: float = 0.0
    odom_latency_s: float = 0.0
    pose_latency_s: float = 0.0
    pose_jitter_s: float = 0.0
    lidar_latency_s: float = 0.0
    lidar_sweep_s: float = 0.0
    imu_latency_s: float = 0.0
    imu_jitter_s: float = 0.0
    lidar_chunks: int = 12  # beam groups per sweep (each cast from its own pose): 30 deg, 8 ms at 10 Hz

    @staticmethod
    def robot() -> ErrorSources:
        """The paper's robot as documented in the module docstring."""
        return ErrorSources(
            command_latency_s=0.06,
            steer_servo_tau_s=0.08,
            odom_latency_s=0.02,
            pose_latency_s=0.05,
            pose_jitter_s=0.01,
            lidar_latency_s=0.02,
            lidar_sweep_s=0.1,
            imu_latency_s=0.015,
            imu_jitter_s=0.005,
        )

    # the groups the ablation switches off one at a time (name -> fields)
    GROUPS = {
        "command_latency": ("command_latency_s",),
        "steer_servo": ("steer_servo_tau_s",),
        "odom_latency": ("odom_latency_s",),
        "pose_latency": ("pose_latency_s", "pose_jitter_s"),
        "lidar": ("lidar_latency_s", "lidar_sweep_s"),
        "imu_latency": ("imu_latency_s", "imu_jitter_s"),
    }

    def without(self, group: str) -> ErrorSources:
        """This record with one group (``GROUPS``) switched off."""
        if group not in self.GROUPS:
            raise TwinConfigError(f"unknown error-source group {group!r}; valid: {', '.join(self.GROUPS)}")
        off: dict[str, Any] = {f: 0.0 for f in self.GROUPS[group]}
        return dataclasses.replace(self, **off)

    @property
    def enabled(self) -> bool:
        return any(getattr(self, f.name) > 0.0 for f in dataclasses.fields(self) if f.name != "lidar_chunks")

    def validate(self, control_dt_s: float) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise TwinConfigError(f"errors.{f.name} must be a finite number >= 0, got {v!r}")
        if self.lidar_chunks < 1:
            raise TwinConfigError(f"errors.lidar_chunks must be >= 1, got {self.lidar_chunks}")
        for name in ("command_latency_s", "odom_latency_s", "pose_latency_s", "lidar_latency_s", "imu_latency_s"):
            if getattr(self, name) > 5.0 * control_dt_s:
                raise TwinConfigError(f"errors.{name} must be <= 5 control periods ({5 * control_dt_s:g} s)")
        if self.pose_jitter_s > self.pose_latency_s or self.imu_jitter_s > self.imu_latency_s:
            raise TwinConfigError("errors: a jitter must not exceed its latency (no measurement from the future)")
        if self.lidar_sweep_s > control_dt_s:
            raise TwinConfigError(f"errors.lidar_sweep_s must be <= the control period {control_dt_s:g} s")


def _yaw(xmat: np.ndarray) -> float:
    return math.atan2(xmat[3], xmat[0])


class RobotErrors:
    """Applies :class:`ErrorSources` inside one twin (see the module docstring)."""

    def __init__(
        self, src: ErrorSources, sub_dt_s: float, n_sub: int, seed: int, max_steer_rate_rad_s: float = math.inf
    ) -> None:
        self.src = src
        self.steer_step_rad = float(max_steer_rate_rad_s) * float(sub_dt_s)
        self.sub_dt_s = float(sub_dt_s)
        self.n_sub = int(n_sub)
        self.cmd_delay_sub = int(round(src.command_latency_s / self.sub_dt_s))
        self.servo_alpha = 1.0 - math.exp(-self.sub_dt_s / src.steer_servo_tau_s) if src.steer_servo_tau_s > 0 else 1.0
        longest = max(
            src.command_latency_s,
            src.odom_latency_s,
            src.pose_latency_s + src.pose_jitter_s,
            src.lidar_latency_s + src.lidar_sweep_s,
            src.imu_latency_s + src.imu_jitter_s,
        )
        self._ring_len = int(math.ceil(longest / self.sub_dt_s)) + self.n_sub + 2
        self._seed = int(seed)
        self.reset_state()

    def reset_state(self) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence([self._seed, 0x1A7E]))
        self._cmds: deque[tuple[float, float]] = deque(
            [(0.0, 0.0)] * (self.cmd_delay_sub + 1), maxlen=self.cmd_delay_sub + 1
        )
        self._servo = 0.0
        self._steer_ref = 0.0
        self._ring = np.zeros((self._ring_len, _N_SIG))
        self._n = 0
        self._head = -1
        self._ord: np.ndarray | None = None

    # ------------------------------------------------------------------ command path
    def setpoint(self, v: float, delta: float) -> tuple[float, float]:
        """The [v, delta] setpoint the low level sees this sub-step, given the command now being sent.

        Call once per sub-step: the command is queued, the one sent ``cmd_delay_sub`` sub-steps
        ago comes out, and its steering angle, rate-limited as the low level does, passes the
        servo's first-order lag (so the lag acts beyond the rate limit, not hidden by it)."""
        self._cmds.append((v, delta))
        v_d, d_d = self._cmds[0]
        if self.servo_alpha >= 1.0:
            return v_d, d_d
        s = self.steer_step_rad
        err = d_d - self._steer_ref
        self._steer_ref += s if err > s else (-s if err < -s else err)
        self._servo += self.servo_alpha * (self._steer_ref - self._servo)
        return v_d, self._servo

    # ------------------------------------------------------------------ sensor path
    def record(
        self,
        t_s: float,
        x: float,
        y: float,
        psi: float,
        zeta: float,
        omega: float,
        theta: float,
        v: float,
        delta: float,
        lidar_pose: tuple[float, float, float],
    ) -> None:
        """Append one sample of the true signals (unwrapped yaws); a sample at the newest sample's
        time replaces it (the exact end-of-step kinematics after the sub-step's)."""
        if not (self._n and self._ring[self._head, _T] == t_s):
            self._head = (self._head + 1) % self._ring_len
            self._n = min(self._n + 1, self._ring_len)
        row = self._ring[self._head]
        row[:] = (t_s, x, y, psi, zeta, omega, theta, v, delta, *lidar_pose)
        if self._n > 1:
            prev = self._ring[(self._head - 1) % self._ring_len]
            row[_LYAW] = prev[_LYAW] + math.remainder(row[_LYAW] - prev[_LYAW], 2.0 * math.pi)
        self._ord = None

    def _ordered(self) -> np.ndarray:
        if self._ord is None:
            idx = (self._head - np.arange(self._n)[::-1]) % self._ring_len
            self._ord = self._ring[idx]
        return self._ord

    def at(self, t_s, cols: tuple[int, ...]) -> np.ndarray:
        """The true signals ``cols`` at time(s) t_s (linear between samples, clamped to the ring):
        ``(len(cols),)`` for a scalar time, ``(len(cols), T)`` for T times."""
        r = self._ordered()
        ts = r[:, _T]
        return np.array([np.interp(t_s, ts, r[:, c]) for c in cols])

    def delays(self) -> tuple[float, float, float]:
        """This tick's (pose, IMU, odometry) latencies: the means plus the jitter draws."""
        s = self.src
        j = self._rng.uniform(-1.0, 1.0, 2)  # always two draws: keeps the stream aligned
        return s.pose_latency_s + s.pose_jitter_s * j[0], s.imu_latency_s + s.imu_jitter_s * j[1], s.odom_latency_s

    def measured_truth(self, t_s: float) -> tuple[float, float, float, float, float, float, float, float]:
        """(x, y, psi, zeta, omega, theta, v, delta) as the robot's sensors deliver them at t_s."""
        d_pose, d_imu, d_odom = self.delays()
        x, y, psi = self.at(t_s - d_pose, (_X, _Y, _PSI))
        zeta, omega, theta = self.at(t_s - d_imu, (_ZETA, _OMEGA, _THETA))
        v, delta = self.at(t_s - d_odom, (_V, _DELTA))
        return x, y, psi, zeta, omega, theta, v, delta

    # ------------------------------------------------------------------ LiDAR
    def scan(
        self, lidar, m: mujoco.MjModel, d: mujoco.MjData, t_s: float
    ) -> tuple[np.ndarray, tuple[float, float, float], float]:
        """(ranges, LiDAR pose at the end of the sweep, stamp = end of the sweep) of the scan that
        reaches perception at t_s: beams captured over ``lidar_sweep_s`` ending ``lidar_latency_s``
        ago, each chunk cast from the LiDAR pose at its capture time."""
        s = self.src
        t_end = max(t_s - s.lidar_latency_s, 0.0)  # the first scan after reset: no time before t = 0
        ex, ey, eyaw = self.at(t_end, (_LX, _LY, _LYAW))
        n = lidar.n
        r = np.full(n, np.inf)
        chunks = max(1, int(s.lidar_chunks)) if s.lidar_sweep_s > 0 else 1
        bounds = np.linspace(0, n, chunks + 1).astype(int)
        z = float(d.site_xpos[lidar.site][2])
        geomid = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n)
        # beam i (angle_min + i inc) is captured at t_end - sweep (1 - (i + 0.5) / n): per chunk, its middle
        t_c = t_end - s.lidar_sweep_s * (1.0 - 0.5 * (bounds[:-1] + bounds[1:]) / n)
        poses = self.at(t_c, (_LX, _LY, _LYAW)).T
        for c in range(chunks):
            lo, hi = int(bounds[c]), int(bounds[c + 1])
            if hi <= lo:
                continue
            px, py, yaw = poses[c]
            a = lidar.angle_min_rad + lidar.angle_increment_rad * np.arange(lo, hi) + yaw
            k = hi - lo
            vec = np.stack([np.cos(a), np.sin(a), np.zeros(k)], axis=1).ravel()
            pnt = np.array([px, py, z])
            mujoco.mj_multiRay(m, d, pnt, vec, lidar.geomgroup, 1, -1, geomid[:k], dist[:k], None, k, lidar.range_max_m)
            r[lo:hi] = np.where((geomid[:k] < 0) | (dist[:k] < lidar.range_min_m), np.inf, dist[:k])
        return r, (float(ex), float(ey), float(math.remainder(eyaw, 2.0 * math.pi))), float(t_end)


def lidar_pose_of(d: mujoco.MjData, site: int) -> tuple[float, float, float]:
    """World (x, y, yaw) of a LiDAR site."""
    R = d.site_xmat[site]
    p = d.site_xpos[site]
    return float(p[0]), float(p[1]), math.atan2(R[3], R[0])


__all__ = ["ErrorSources", "RobotErrors", "lidar_pose_of"]
