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
        self.targets = np.array([g for g in range(m.ngeom) if m.geom_group[g] == N.GROUP_OBSTACLE], dtype=int)
        from twin.collision import xy_radius

        self.r_xy = np.array([xy_radius(m, g) for g in self.targets])

    def scan(self, d: mujoco.MjData) -> tuple[np.ndarray, tuple[float, float, float]]:
        """Ranges (inf = no return within [range_min, range_max]) and the LiDAR's world (x, y, yaw)."""
        R = d.site_xmat[self.site].reshape(3, 3)
        pnt = d.site_xpos[self.site]
        pose = (float(pnt[0]), float(pnt[1]), math.atan2(R[1, 0], R[0, 0]))
        r = np.full(self.n, np.inf)
        if len(self.targets) == 0:
            return r, pose
        dirs = self.vec.reshape(self.n, 3)
        np.matmul(self.local_dirs, R.T, out=dirs)
        # Only beams whose xy projection passes an obstacle's xy circle are cast. Obstacles are
        # vertical prisms, so this is exact for any LiDAR tilt: the other beams miss.
        rel = d.geom_xpos[self.targets, :2] - pnt[:2]  # (k, 2)
        dist = np.sqrt((rel * rel).sum(axis=1))
        near = dist < self.range_max_m + self.r_xy
        if not near.any():
            return r, pose
        rel, dist, rb = rel[near], dist[near], self.r_xy[near]
        inside = dist <= rb
        cos_lim = np.where(inside, -2.0, np.sqrt(np.clip(1.0 - (rb / np.maximum(dist, 1e-9)) ** 2, 0.0, 1.0)))
        dxy = dirs[:, :2]
        norm = np.sqrt((dxy * dxy).sum(axis=1))
        cosang = (dxy @ (rel / np.maximum(dist, 1e-9)[:, None]).T) / np.maximum(norm, 1e-9)[:, None]  # (n, k)
        cand = np.flatnonzero((cosang >= cos_lim[None, :] - 1e-6).any(axis=1))
        if len(cand) == 0:
            return r, pose
        k = len(cand)
        vec = np.ascontiguousarray(dirs[cand]).ravel()
        geomid = self.geomid[:k]
        dst = self.dist[:k]
        mujoco.mj_multiRay(self.m, d, pnt, vec, self.geomgroup, 1, -1, geomid, dst, None, k, self.range_max_m)
        hit = dst.copy()
        hit[(geomid < 0) | (hit < self.range_min_m) | (hit > self.range_max_m)] = np.inf
        r[cand] = hit
        return r, pose
