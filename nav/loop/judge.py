"""Judging a run (docs/architecture.md "Run result"): success, collision, jackknife, time limit, stall.

The judge reads the adapter's ground truth (the twin's collision report and true state) when it
has one, else the measured state; nothing it sees is fed back to the stack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from nav.config import LoopConfig
from twin.geometry import trailer_xy
from twin.state import IPSI, IX, IY

if TYPE_CHECKING:
    from twin.params import SystemParams


@dataclass
class Judge:
    params: SystemParams
    goal_xy: np.ndarray  # trailer-centre goal
    tolerance_m: float
    time_limit_s: float
    loop: LoopConfig
    success: bool = False
    collision: bool = False
    jackknife: bool = False
    reason: str = ""  # failure reason ("" while running or on success)
    contacts: tuple[str, ...] = ()
    goal_error_m: float = math.nan
    min_clearance_m: float = math.inf
    hitch_max_rad: float = 0.0
    travelled_m: float = 0.0  # rear axle
    reversed_m: float = 0.0  # rear axle, moving against its heading (reverse driving)
    trailer_travelled_m: float = 0.0
    progressed: bool = False  # this update got the trailer stall_progress_m closer than ever before
    _prev: tuple[np.ndarray, np.ndarray] | None = None
    _best: tuple[float, float] = field(default=(math.inf, 0.0))  # (goal distance, t) of last progress

    def update(self, t_run_s: float, obs, gt) -> bool:
        """Account one observation (+ ground truth or None); True when the run must end."""
        x = gt.state_true if gt is not None else obs.state
        axle = np.array([x[IX], x[IY]], dtype=float)
        tr = np.asarray(trailer_xy(x, self.params), dtype=float)
        self.goal_error_m = float(np.linalg.norm(tr - self.goal_xy))
        if self._prev is not None:
            step = axle - self._prev[0]
            self.travelled_m += float(np.linalg.norm(step))
            if float(step @ np.array([math.cos(x[IPSI]), math.sin(x[IPSI])])) < 0.0:
                self.reversed_m += float(np.linalg.norm(step))
            self.trailer_travelled_m += float(np.linalg.norm(tr - self._prev[1]))
        self._prev = (axle, tr)
        self.hitch_max_rad = max(self.hitch_max_rad, abs(float(obs.hitch_angle_rad)))
        if gt is not None:
            self.min_clearance_m = min(self.min_clearance_m, float(gt.min_clearance_m))
            if gt.collision or gt.jackknife:
                self.collision = self.collision or bool(gt.collision)
                self.jackknife = self.jackknife or bool(gt.jackknife)
                self.reason = "collision" if gt.collision else "jackknife"
                self.contacts = tuple(gt.contacts)
                return True
            if getattr(gt, "stall", False):  # the twin's wheels spin while the robot stands (twin.health)
                self.reason = "stall"
                return True
        if self.goal_error_m <= self.tolerance_m:
            self.success = True
            return True
        if t_run_s >= self.time_limit_s - 1e-9:
            self.reason = "time_limit"
            return True
        best_d, best_t = self._best
        self.progressed = self.goal_error_m < best_d - self.loop.stall_progress_m
        if self.progressed:
            self._best = (self.goal_error_m, t_run_s)
        elif t_run_s - best_t > self.loop.stall_s:
            self.reason = "stalled"
            return True
        return False

    def hold_stall(self, t_run_s: float) -> None:
        """The train is driving a reverse segment of its plan: no stall while it does (backing up may
        take it away from the goal for a while); the goal distance to beat stays the best so far."""
        self._best = (self._best[0], float(t_run_s))

    def fail(self, reason: str) -> None:
        self.reason = reason
