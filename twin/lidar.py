"""2D LiDAR (paper Sec. III-a, OS0 used as a planar scanner): one mj_multiRay call per scan.

Rays leave the LiDAR site in its x-y plane. Only geom group GROUP_OBSTACLE is visible, so the
robot's own geoms (vehicle and trailer, groups 2-4) and the ground (group 0) are excluded.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twin import names as N


class Lidar:
    def __init__(self, m: mujoco.MjModel, site_id: int, n_beams: int, range_min_m: float, range_max_m: float) -> None:
        self.m = m
        self.site = site_id
        self.n = int(n_beams)
        self.range_min_m = float(range_min_m)
        self.range_max_m = float(range_max_m)
        self.angle_min_rad = -math.pi
        self.angle_increment_rad = 2.0 * math.pi / self.n
        a = self.angle_min_rad + self.angle_increment_rad * np.arange(self.n)
        self.local_dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)  # (n, 3)
        self.geomgroup = np.zeros(6, dtype=np.uint8)
        self.geomgroup[N.GROUP_OBSTACLE] = 1
        self.geomid = np.zeros(self.n, dtype=np.int32)
        self.dist = np.zeros(self.n, dtype=np.float64)
        self.vec = np.zeros(3 * self.n, dtype=np.float64)

    def scan(self, d: mujoco.MjData) -> tuple[np.ndarray, tuple[float, float, float]]:
        """Ranges (inf = no return within [range_min, range_max]) and the LiDAR's world (x, y, yaw)."""
        R = d.site_xmat[self.site].reshape(3, 3)
        np.matmul(self.local_dirs, R.T, out=self.vec.reshape(self.n, 3))
        pnt = d.site_xpos[self.site]
        mujoco.mj_multiRay(self.m, d, pnt, self.vec, self.geomgroup, 1, -1, self.geomid, self.dist, None,
                           self.n, self.range_max_m)
        r = self.dist.copy()
        r[(self.geomid < 0) | (r < self.range_min_m) | (r > self.range_max_m)] = np.inf
        pose = (float(pnt[0]), float(pnt[1]), math.atan2(R[1, 0], R[0, 0]))
        return r, pose
