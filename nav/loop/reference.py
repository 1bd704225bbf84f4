"""The MPC's reference from the hybrid-A* path (paper Sec. V-C, l_s and l_t).

The planner returns rear-axle poses ``(K, 3)`` at a fixed spacing. Each tick the loop projects the
measured rear axle onto the path (searching forward from the last projection, so a path that
passes near itself is not short-cut), then samples ``N + 1`` poses ahead of it at the distances a
vehicle would cover at the reference speed: cruise speed, ramped down over the last
``goal_slowdown_m`` metres and zero at the path's end, so the horizon bunches up on the goal and
the MPC brakes onto it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.state import wrap_angle


@dataclass
class PathTracker:
    """A planned path with its arc length, and the running projection of the vehicle onto it."""

    poses: np.ndarray  # (K, 3) rear-axle [x, y, yaw]
    s_m: np.ndarray  # (K,) arc length
    index: int = 0  # last projection (segment start index)
    zeta: np.ndarray | None = None  # (K,) the planned trailer yaw at each pose (None: not planned)

    @classmethod
    def from_poses(
        cls, poses: np.ndarray, overrun_m: float = 0.0, spacing_m: float = 0.1, zeta_rad: np.ndarray | None = None
    ) -> PathTracker:
        """Track ``poses``; ``overrun_m`` > 0 continues the path straight on along its final yaw,
        so the reference does not force the vehicle to stop exactly on the goal pose (the run ends
        when the trailer is within the goal tolerance, usually while still on the path).
        ``zeta_rad`` (K,): the planner's trailer yaw along the poses (kept straight on the overrun)."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3).copy()
        p[:, 2] = np.unwrap(p[:, 2])
        z = None if zeta_rad is None else np.unwrap(np.asarray(zeta_rad, dtype=float).reshape(-1).copy())
        if z is not None and len(z) != len(p):
            raise ValueError(f"PathTracker: {len(z)} trailer yaws for {len(p)} poses")
        if overrun_m > 0.0:
            n = max(1, int(math.ceil(overrun_m / spacing_m)))
            d = overrun_m * np.arange(1, n + 1) / n
            yaw = p[-1, 2]
            ext = np.stack([p[-1, 0] + d * math.cos(yaw), p[-1, 1] + d * math.sin(yaw), np.full(n, yaw)], axis=1)
            p = np.concatenate([p, ext], axis=0)
            if z is not None:
                z = np.concatenate([z, np.full(n, z[-1])])
        ds = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)
        return cls(poses=p, s_m=np.concatenate([[0.0], np.cumsum(ds)]), zeta=z)

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def project(self, xy: np.ndarray, window_m: float = 3.0) -> tuple[float, float]:
        """Arc length of the nearest point within ``window_m`` ahead of (or just behind) the last
        projection, and the distance to it. Advances ``index``."""
        k = len(self.poses)
        if k == 1:
            return 0.0, float(np.linalg.norm(xy - self.poses[0, :2]))
        s_here = self.s_m[self.index]
        lo = int(np.searchsorted(self.s_m, s_here - 0.5 * window_m, side="left"))
        hi = int(np.searchsorted(self.s_m, s_here + window_m, side="right"))
        lo, hi = max(lo - 1, 0), min(max(hi, lo + 2), k)
        a = self.poses[lo : hi - 1, :2]
        b = self.poses[lo + 1 : hi, :2]
        ab = b - a
        den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        t = np.clip(np.einsum("ij,ij->i", xy - a, ab) / den, 0.0, 1.0)
        near = a + t[:, None] * ab
        d = np.linalg.norm(near - xy, axis=1)
        j = int(np.argmin(d))
        self.index = lo + j
        s = float(self.s_m[lo + j] + t[j] * (self.s_m[lo + j + 1] - self.s_m[lo + j]))
        return s, float(d[j])

    def pose_at(self, s_m: np.ndarray) -> np.ndarray:
        """Interpolated poses ``(n, 3)`` at arc lengths ``s_m`` (clamped to the path)."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        x = np.interp(s, self.s_m, self.poses[:, 0])
        y = np.interp(s, self.s_m, self.poses[:, 1])
        yaw = np.interp(s, self.s_m, self.poses[:, 2])
        return np.stack([x, y, yaw], axis=-1)

    def zeta_at(self, s_m: np.ndarray) -> np.ndarray:
        """The planned trailer yaw at arc lengths ``s_m`` (the pose's yaw where none was planned)."""
        if self.zeta is None:
            return self.pose_at(s_m)[..., 2]
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return np.interp(s, self.s_m, self.zeta)


def reference_speed(remaining_m: float, cruise_m_s: float, slowdown_m: float, creep_m_s: float) -> float:
    """Cruise, ramped linearly to creep speed over the last ``slowdown_m``, 0 at the path's end."""
    if remaining_m <= 0.0:
        return 0.0
    if remaining_m >= slowdown_m:
        return cruise_m_s
    return max(creep_m_s, cruise_m_s * remaining_m / slowdown_m)


def sample_reference(
    tracker: PathTracker,
    s0_m: float,
    n_steps: int,
    dt_s: float,
    cruise_m_s: float,
    slowdown_m: float,
    creep_m_s: float,
    v_now_m_s: float = 0.0,
    accel_m_s2: float = math.inf,
    stop_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``N + 1`` reference poses from arc length ``s0_m`` and the speeds between them.

    ``accel_m_s2`` optionally limits how fast the reference speed rises from ``v_now_m_s``. The loop
    leaves it unlimited: a reference that starts at the current speed lets a standing vehicle
    "plan to start later" every tick under RTI (the MPC's own acceleration bound keeps the
    solution feasible when the reference runs ahead). ``stop_m``: an arc length the reference does
    not pass (waiting for a crossing walker; it slows over ``slowdown_m`` before it, as onto the
    goal). Returns ``(poses (N+1, 3), speeds (N,))``.
    """
    s, v = sample_arc(tracker, s0_m, n_steps, dt_s, cruise_m_s, slowdown_m, creep_m_s, v_now_m_s, accel_m_s2, stop_m)
    return tracker.pose_at(s), v


def sample_arc(
    tracker: PathTracker,
    s0_m: float,
    n_steps: int,
    dt_s: float,
    cruise_m_s: float,
    slowdown_m: float,
    creep_m_s: float,
    v_now_m_s: float = 0.0,
    accel_m_s2: float = math.inf,
    stop_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The arc lengths ``(N+1,)`` and speeds ``(N,)`` of :func:`sample_reference` (same arguments)."""
    end_m = tracker.length_m if stop_m is None else min(tracker.length_m, max(float(stop_m), s0_m))
    s = np.empty(n_steps + 1)
    v = np.empty(n_steps)
    s[0] = s0_m
    v_prev = max(v_now_m_s, 0.0)
    for k in range(n_steps):
        v_goal = reference_speed(end_m - s[k], cruise_m_s, slowdown_m, creep_m_s)
        v[k] = min(v_goal, v_prev + accel_m_s2 * dt_s)
        s[k + 1] = min(s[k] + v[k] * dt_s, end_m)
        v_prev = v[k]
    return s, v


def yaw_near(yaw_rad: np.ndarray, ref_rad: float) -> np.ndarray:
    """Shift an (unwrapped) yaw sequence by 2 pi k so its first element is nearest ``ref_rad``."""
    y = np.asarray(yaw_rad, dtype=float)
    return y + (wrap_angle(y[0] - ref_rad) + ref_rad - y[0])
