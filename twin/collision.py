"""Ground-truth collision and clearance: vehicle/trailer vs obstacles, vehicle vs trailer (jackknife)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin.compose import Ids

JACKKNIFE_MARGIN_RAD = 0.02  # |hitch yaw| within this of the mechanical stop counts as jackknife
CLEARANCE_MAX_M = 50.0

_VEH, _TRL, _OBS = 1, 2, 4


@dataclass(frozen=True)
class CollisionReport:
    collision: bool  # vehicle or trailer touches an obstacle
    self_collision: bool  # vehicle touches trailer, or hitch at its mechanical limit (jackknife)
    min_clearance_m: float  # vehicle/trailer to the nearest obstacle (ground-truth geometry), inf if none
    contacts: tuple[str, ...]  # "geomA|geomB" for every non-ground contact seen since the last step


class CollisionMonitor:
    def __init__(self, m: mujoco.MjModel, ids: Ids, hitch_limit_rad: float) -> None:
        self.m = m
        self.ids = ids
        cls = np.zeros(m.ngeom, dtype=np.int8)
        cls[list(ids.vehicle_collision_geoms)] = _VEH
        cls[list(ids.trailer_collision_geoms)] = _TRL
        if ids.obstacle_geoms:
            cls[list(ids.obstacle_geoms)] = _OBS
        self.cls = cls
        self.mask = cls != 0  # geoms whose contacts matter (everything but tyres/skids vs ground)
        self.limit = hitch_limit_rad - JACKKNIFE_MARGIN_RAD
        self.robot_geoms = ids.vehicle_collision_geoms + ids.trailer_collision_geoms
        self.reset()

    def reset(self) -> None:
        self.collision = False
        self.self_collision = False
        self.pairs: set[tuple[int, int]] = set()

    def begin_step(self) -> None:
        self.reset()

    def latch(self, d: mujoco.MjData) -> None:
        n = d.ncon
        if n == 0:
            return
        g = d.contact.geom[:n]
        if not self.mask[g].any():
            if abs(d.qpos[self.ids.hitch_yaw_qpos]) >= self.limit:
                self.self_collision = True
            return
        c = self.cls[g]
        code = c[:, 0] | c[:, 1]
        hit = (code == (_VEH | _OBS)) | (code == (_TRL | _OBS))
        selfhit = code == (_VEH | _TRL)
        if hit.any() or selfhit.any():
            self.collision |= bool(hit.any())
            self.self_collision |= bool(selfhit.any())
            for a, b in g[hit | selfhit]:
                self.pairs.add((int(min(a, b)), int(max(a, b))))
        hq = self.ids.hitch_yaw_qpos
        if abs(d.qpos[hq]) >= self.limit:
            self.self_collision = True

    def min_clearance(self, d: mujoco.MjData) -> float:
        best = np.inf
        for o in self.ids.obstacle_geoms:
            for r in self.robot_geoms:
                best = min(best, mujoco.mj_geomDistance(self.m, d, r, o, CLEARANCE_MAX_M, None))
        return float(best)

    def report(self, d: mujoco.MjData) -> CollisionReport:
        self.latch(d)
        names = tuple(sorted(f"{self.m.geom(a).name}|{self.m.geom(b).name}" for a, b in self.pairs))
        return CollisionReport(collision=self.collision, self_collision=self.self_collision,
                               min_clearance_m=self.min_clearance(d), contacts=names)
