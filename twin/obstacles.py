"""Moving obstacles: constant-speed travel along a polyline of waypoints (mocap bodies)."""

from __future__ import annotations

import numpy as np

from twin.config import DynamicObstacle


class WaypointPath:
    def __init__(self, obs: DynamicObstacle) -> None:
        pts = np.asarray(obs.waypoints, dtype=float).reshape(-1, 2)
        if obs.loop and len(pts) > 1:
            pts = np.vstack([pts, pts[:1]])  # closed loop back to the first waypoint
        self.pts = pts
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1) if len(pts) > 1 else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.cum[-1])
        self.speed = float(obs.speed)
        self.loop = bool(obs.loop)

    def position(self, t_s: float) -> tuple[float, float]:
        if self.length <= 0.0:
            return float(self.pts[0, 0]), float(self.pts[0, 1])
        s = self.speed * t_s
        s = s % self.length if self.loop else min(s, self.length)
        k = int(np.searchsorted(self.cum, s, side="right") - 1)
        k = min(max(k, 0), len(self.pts) - 2)
        seg = self.cum[k + 1] - self.cum[k]
        a = 0.0 if seg <= 0 else (s - self.cum[k]) / seg
        p = self.pts[k] + a * (self.pts[k + 1] - self.pts[k])
        return float(p[0]), float(p[1])
