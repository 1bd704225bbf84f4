"""When to (re)plan the hybrid-A* reference, and the MPC's reference from it (paper Sec. III(c)).

Plans at the start; replans when the remaining path is blocked on the latest static map, when the
rear axle strays more than ``replan_deviation_m`` from it, after a solver fallback, or after
standing still away from the goal for ``stop_replan_s``; never more often than
``replan_min_interval_s``. Counts planning failures since the trailer last got closer to the goal
(an unreachable goal).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from nav.config import LoopConfig
from nav.loop.reference import PathTracker, sample_reference, yaw_near
from twin.state import IPSI, IV, IX, IY, IZETA, STATE_DIM


@dataclass
class PlanStep:
    """What planning did this tick."""

    planned: bool = False  # the planner ran
    plan_ms: float | None = None
    grid: object | None = None  # the map it ran on


class PathManager:
    def __init__(self, loop: LoopConfig, goal_pose_f: np.ndarray, dt_s: float) -> None:
        self.lc = loop
        self.goal_f = np.asarray(goal_pose_f, dtype=float)
        self.dt_s = float(dt_s)
        self.tracker: PathTracker | None = None
        self.path = None  # the planner's own path object (for its blocked check)
        self.replan_flag = True
        self.failures = 0  # since the trailer last got closer to the goal
        self.last_failure = ""
        self.last_plan_t = -math.inf
        self.n_plans = 0
        self.planned_length_m = 0.0
        self._stopped_s = 0.0
        self.s0_m = 0.0  # projection of the rear axle on the path this tick

    def request_replan(self) -> None:
        self.replan_flag = True

    def note_progress(self) -> None:
        """The trailer got closer to the goal: earlier planning failures were transient (a
        pedestrian on the path). Failures without progress in between mean the goal is
        unreachable, even if the planner now and then finds a path into still unseen space."""
        self.failures = 0

    def update(self, stack, obs) -> PlanStep:
        lc, state = self.lc, obs.state
        pose = np.array([state[IX], state[IY], state[IPSI]], dtype=float)
        # stopped short of the goal for a while: plan again from here
        if abs(float(obs.input_meas[IV])) < lc.stop_speed_m_s:
            self._stopped_s += self.dt_s
            if self._stopped_s >= lc.stop_replan_s and self.tracker is not None:
                self.replan_flag, self._stopped_s = True, 0.0
        else:
            self._stopped_s = 0.0
        dev = math.inf
        if self.tracker is not None:
            self.s0_m, dev = self.tracker.project(pose[:2])
        step = PlanStep()
        if obs.t_s - self.last_plan_t < lc.replan_min_interval_s:
            return step
        grid = stack.grid()
        need = (self.tracker is None or self.replan_flag or dev > lc.replan_deviation_m
                or stack.path_blocked(self.path, grid, self.tracker.index))
        if not need:
            return step
        t0 = time.perf_counter()
        new_path = stack.plan(grid, pose, self.goal_f, float(state[IZETA]))
        step = PlanStep(planned=True, plan_ms=(time.perf_counter() - t0) * 1e3, grid=grid)
        self.last_plan_t = obs.t_s
        poses = getattr(new_path, "poses", new_path)
        if poses is not None and len(poses) >= 1:
            self.path = new_path
            self.tracker = PathTracker.from_poses(poses, overrun_m=lc.goal_overrun_m)
            self.s0_m, _ = self.tracker.project(pose[:2])
            self.replan_flag = False
            if self.n_plans == 0:  # the first plan spans the whole course
                self.planned_length_m = self.tracker.length_m - lc.goal_overrun_m
            self.n_plans += 1
        else:
            self.failures += 1
            self.last_failure = str(getattr(stack, "plan_failure", ""))
        return step

    @property
    def unreachable(self) -> bool:
        return self.failures >= self.lc.max_plan_failures

    def reference(self, state: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ref poses (N+1, 3), speeds (N,), x_ter (5,))`` for the MPC (l_s, l_t).

        x_ter is the horizon's last reference pose with the trailer straight behind (psi = zeta)."""
        lc = self.lc
        ref, speeds = sample_reference(self.tracker, self.s0_m, n_steps, self.dt_s, lc.cruise_speed_m_s,
                                       lc.goal_slowdown_m, lc.creep_speed_m_s)
        ref[:, 2] = yaw_near(ref[:, 2], float(state[IPSI]))
        x_ter = np.zeros(STATE_DIM)
        x_ter[IX], x_ter[IY], x_ter[IPSI] = ref[-1]
        x_ter[IZETA] = ref[-1, 2]
        return ref, speeds, x_ter

    def map_for_recording(self, grid, margin_m: float):
        """The map the planner used, cropped around the path (recorders draw /map at replans only:
        serialising the whole 80 m map every tick would cost ~0.5 s)."""
        if grid is None or self.tracker is None or not hasattr(grid, "crop"):
            return None
        lo = self.tracker.poses[:, :2].min(axis=0) - margin_m
        hi = self.tracker.poses[:, :2].max(axis=0) + margin_m
        return grid.crop(lo[0], lo[1], hi[0], hi[1])
