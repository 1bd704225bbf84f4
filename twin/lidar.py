"""2D LiDAR (paper Sec. III-a, OS0 used as a planar scanner): one mj_multiRay call per scan.

Rays leave the LiDAR site in its x-y plane. Only geom group GROUP_OBSTACLE is visible, so the
robot's own geoms (vehicle and trailer, groups 2-4) and the ground (group 0) are excluded.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twin import names as tn
from twin.collision import xy_radius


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
        self.geomgroup[tn.GROUP_OBSTACLE] = 1
        self.geomid = np.zeros(self.n, dtype=np.int32)
        self.dist = np.zeros(self.n, dtype=np.float64)
        self.vec = np.zeros(3 * self.n, dtype=np.float64)
        self.targets = np.array([g for g in range(m.ngeom) if m.geom_group[g] == tn.GROUP_OBSTACLE], dtype=int)

        self.r_xy_list = [xy_radius(m, g) for g in self.targets]
        self._targets_list: list[int] = self.targets.tolist()
        self._xy_rows = 1 + max(self._targets_list, default=-1)  # geom_xpos rows scan reads
        self.mask = np.zeros(self.n, dtype=bool)
        self.no_return = np.full(self.n, np.inf)
        self._d: mujoco.MjData | None = None
        self._R = np.eye(3)
        self._pnt = np.zeros(3)

    def scan(self, d: mujoco.MjData) -> tuple[np.ndarray, tuple[float, float, float]]:
        """Ranges by REP 117 (+inf: no return within range_max; -inf: an object nearer than range_min)
        and the LiDAR's world (x, y, yaw)."""
        if d is not self._d:  # views into this MjData's fixed-size arrays (they update in place), made once
            self._d, self._R, self._pnt = d, d.site_xmat[self.site].reshape(3, 3), d.site_xpos[self.site]
        R, pnt = self._R, self._pnt
        px, py = pnt.item(0), pnt.item(1)
        yaw = math.atan2(R.item(1, 0), R.item(0, 0))
        r = self.no_return.copy()
        if len(self.targets) == 0:
            return r, (px, py, yaw)
        # Only beams whose xy projection can pass an obstacle's xy circle are cast; obstacles are
        # vertical prisms, so the others miss. Beam headings in the xy plane are yaw + beam angle
        # up to second order in the LiDAR tilt (bumpy terrain); one beam and 0.02 rad of slack cover it.
        xy = d.geom_xpos[: self._xy_rows, :2].tolist()  # rows up to the last target, one read: cheaper than fancy
        n, inc, amin = self.n, self.angle_increment_rad, self.angle_min_rad
        mask = self.mask
        mask[:] = False
        reach = self.range_max_m
        for g, rb in zip(self._targets_list, self.r_xy_list, strict=True):
            gx, gy = xy[g]
            dx, dy = gx - px, gy - py
            dist = math.hypot(dx, dy)
            if dist - rb > reach:
                continue
            if dist <= rb:
                mask[:] = True
                break
            half = math.asin(rb / dist) + 0.02
            centre = (math.atan2(dy, dx) - yaw - amin) / inc
            lo = int(math.floor(centre - half / inc)) - 1
            hi = int(math.ceil(centre + half / inc)) + 1
            if hi - lo >= n:
                mask[:] = True
                break
            lo %= n
            hi %= n
            if lo <= hi:
                mask[lo : hi + 1] = True
            else:
                mask[lo:] = True
                mask[: hi + 1] = True
        cand = mask.nonzero()[0]
        k = len(cand)
        if k == 0:
            return r, (px, py, yaw)
        vec = (self.local_dirs[cand] @ R.T).ravel()
        geomid = self.geomid[:k]
        dst = self.dist[:k]
        mujoco.mj_multiRay(self.m, d, pnt, vec, self.geomgroup, 1, -1, geomid, dst, None, k, self.range_max_m)
        # REP 117: a beam without a hit (distance -1, geom id -1) is +inf, no return within range_max;
        # a hit nearer than range_min is -inf, an object too close to measure (never free space)
        r[cand] = np.where(geomid < 0, np.inf, np.where(dst < self.range_min_m, -np.inf, dst))
        return r, (px, py, yaw)
