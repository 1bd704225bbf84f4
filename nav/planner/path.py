"""The planner's output record and the goal conversion for trailer goals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.geometry import state_from_vehicle_pose, vehicle_pose_from_trailer_pose
from twin.params import SystemParams
from twin.state import IZETA


@dataclass(frozen=True)
class Path:
    """A path of the vehicle's rear axle (forward, or with reverse segments for a rigid-axle trailer).

    ``poses`` (K, 3) ``[x_f, y_f, psi]`` with unwrapped yaw, ``spacing_m`` apart along the path (the
    first pose is the start); ``trailer_yaw_rad`` (K,) the kinematic trailer's zeta along it (None for
    a vehicle-only plan); ``curvature_1_m`` (K,) signed curvature of the segment ending at each pose;
    ``direction`` (K,) +1 where the rear axle reaches the pose driving forward, -1 in reverse (None:
    all forward). Arc length (``length_m``, ``spacing_m``) counts distance travelled. ``n_movers``:
    how many tracked moving obstacles it keeps clear of at the times it reaches them (0: none given,
    or no such path existed and it was planned against the static map only).
    """

    poses: np.ndarray
    length_m: float
    spacing_m: float
    trailer_yaw_rad: np.ndarray | None
    curvature_1_m: np.ndarray
    expansions: int
    plan_ms: float
    trailer_aware: bool
    direction: np.ndarray | None = None
    n_movers: int = 0  # moving obstacles the path was checked against at its arrival times

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def reverses(self) -> bool:
        """Whether any part of the path is driven in reverse."""
        return self.direction is not None and bool(np.any(self.direction < 0))

    def segments(self) -> list[tuple[int, int, int]]:
        """``(first, last, direction)`` pose indices (inclusive) of each stretch driven in one
        direction; consecutive stretches share their cusp pose."""
        d = np.ones(len(self.poses)) if self.direction is None else np.asarray(self.direction)
        if len(d) < 2:
            return [(0, len(d) - 1, 1)]
        out, first = [], 0
        for k in range(2, len(d)):
            if d[k] != d[k - 1]:
                out.append((first, k - 1, int(d[k - 1])))
                first = k - 1
        out.append((first, len(d) - 1, int(d[-1])))
        return out

    @property
    def states(self) -> np.ndarray:
        """(K, 5) states along the path (omega_zeta = 0), trailer straight if vehicle-only."""
        s = state_from_vehicle_pose(self.poses)
        if self.trailer_yaw_rad is not None:
            s[:, IZETA] = self.trailer_yaw_rad
        return s


def trailer_goal_to_vehicle_goal(trailer_goal_xyyaw, params: SystemParams) -> np.ndarray:
    """Scenario goals are for the trailer centre; the planner plans the rear axle to the pose straight
    ahead of it: ``x_f = x_r + (l_hr + l_fh) e_yaw`` (``twin.geometry.vehicle_pose_from_trailer_pose``)."""
    return vehicle_pose_from_trailer_pose(np.asarray(trailer_goal_xyyaw, dtype=float), params)
