"""When to (re)plan the hybrid-A* reference, and the MPC's reference from it (paper Sec. III(c)).

Planning is asynchronous (:mod:`nav.loop.async_plan`): a request made at one tick is delivered at a
later one, and until then the MPC keeps tracking the last valid path (with no path yet, the loop
brakes). Plans at the start; replans when the remaining path is blocked on the latest static map, when the
rear axle strays more than ``replan_deviation_m`` from it, after a solver fallback, or after
standing still away from the goal for ``stop_replan_s``; never more often than
``replan_min_interval_s``. Counts planning failures since the trailer last got closer to the goal
(an unreachable goal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nav.config import LoopConfig
from nav.loop.reference import PathTracker, sample_reference, yaw_near
from twin.state import IPSI, IV, IX, IY, IZETA, STATE_DIM


@dataclass
class PlanStep:
    """What planning did this tick."""

    planned: bool = False  # a finished plan was delivered this tick (a new path, or a failure)
    plan_ms: float | None = None  # wall time of that search (it ran outside the tick)
    grid: object | None = None  # the map it ran on
    requested: bool = False  # a new search was requested this tick
    expansions: int = 0


class PathManager:
    def __init__(self, loop: LoopConfig, goal_pose_f: np.ndarray, dt_s: float, executor=None) -> None:
        from nav.loop.async_plan import LockstepPlanner

        self.lc = loop
        self.executor = executor  # nav.loop.async_plan executor; None: lock-step, built on first use
        self._lockstep = LockstepPlanner
        self.goal_f = np.asarray(goal_pose_f, dtype=float)
        self.dt_s = float(dt_s)
        self.tracker: PathTracker | None = None
        self.path = None  # the planner's own path object (for its blocked check)
        self.replan_flag = True
        self.failures = 0  # since the trailer last got closer to the goal
        self.last_failure = ""
        self.last_plan_t = -math.inf
        self.n_plans = 0
        self.n_mover_plans = 0  # delivered paths that keep clear of the walkers' predictions
        self.planned_length_m = 0.0
        self._stopped_s = 0.0
        self.s0_m = 0.0  # projection of the rear axle on the path this tick
        self.yielding = False  # this tick's reference waits for a crossing walker
        self._was_yielding = False
        self.n_straighten = 0  # straightening manoeuvres driven
        self.plan_ms: list[float] = []  # per delivered search
        self.expansions: list[int] = []

    def request_replan(self) -> None:
        self.replan_flag = True

    def note_progress(self) -> None:
        """The trailer got closer to the goal: earlier planning failures were transient (a
        pedestrian on the path). Failures without progress in between mean the goal is
        unreachable, even if the planner now and then finds a path into still unseen space."""
        self.failures = 0

    def update(self, stack, obs, tick: int = 0, movers: np.ndarray | None = None) -> PlanStep:
        """Deliver a finished plan whose time has come, then request a new one when needed.

        ``movers`` (K, 5) ``[x, y, r, vx, vy]``: tracked moving obstacles; a new search avoids them
        at the time it reaches each node (the planner passes behind a crossing walker where it can,
        else the loop yields)."""
        lc, state = self.lc, obs.state
        if self.executor is None:
            from nav.planner.config import PlannerConfig

            self.executor = self._lockstep(stack, PlannerConfig().expansions_per_tick)
        pose = np.array([state[IX], state[IY], state[IPSI]], dtype=float)
        # stopped short of the goal for a while: plan again from here
        if abs(float(obs.input_meas[IV])) < lc.stop_speed_m_s:
            self._stopped_s += self.dt_s
            if self._stopped_s >= lc.stop_replan_s and self.tracker is not None:
                self.replan_flag, self._stopped_s = True, 0.0
        else:
            self._stopped_s = 0.0
        step = PlanStep()
        out = self.executor.poll(tick)
        if out is not None:
            step = self._install(out, pose, stack)
            if out.path is None:
                self._straighten(stack, pose, float(state[IZETA]))
        dev = math.inf
        if self.tracker is not None:
            self.s0_m, dev = self.tracker.project(pose[:2])
        if self.executor.busy or obs.t_s - self.last_plan_t < lc.replan_min_interval_s:
            return step
        grid = stack.grid()
        need = (
            self.tracker is None
            or self.replan_flag
            or dev > lc.replan_deviation_m
            or stack.path_blocked(self.path, grid, self.tracker.index)
        )
        if need:
            mv = None
            if movers is not None and len(movers):
                mv = (np.asarray(movers, dtype=float), float(obs.input_meas[IV]))
            self.executor.submit(tick, grid, pose, self.goal_f, float(state[IZETA]), movers=mv)
            self.last_plan_t = obs.t_s
            step.requested = True
        return step

    def _straighten(self, stack, pose: np.ndarray, zeta_rad: float) -> None:
        """No path from a state with the hitch swung out beyond the planner's limit: drive a short
        straight run (the hitch angle decays along it) and plan again from there."""
        limit = getattr(stack, "hitch_plan_limit_rad", None)
        theta = math.atan2(math.sin(pose[2] - zeta_rad), math.cos(pose[2] - zeta_rad))
        if limit is None or abs(theta) <= float(limit):
            return
        path = stack.straighten(stack.grid(), pose, zeta_rad)
        if path is None:
            return
        self.path = path
        self.tracker = PathTracker.from_poses(path.poses, overrun_m=0.0)
        self.replan_flag = True  # plan again as soon as the interval allows, from the straighter state
        self.n_straighten += 1

    def work(self) -> None:
        """Let a lock-step executor run its pending search (between ticks)."""
        if self.executor is not None:
            self.executor.work()

    def close(self) -> None:
        if self.executor is not None:
            self.executor.close()

    def _install(self, out, pose: np.ndarray, stack) -> PlanStep:
        lc = self.lc
        step = PlanStep(planned=True, plan_ms=out.plan_ms, grid=out.grid, expansions=out.expansions)
        self.plan_ms.append(out.plan_ms)
        self.expansions.append(out.expansions)
        if out.path is not None:
            poses = getattr(out.path, "poses", out.path)
            self.path = out.path
            self.tracker = PathTracker.from_poses(poses, overrun_m=lc.goal_overrun_m)
            self.replan_flag = False
            self.n_mover_plans += int(getattr(out.path, "n_movers", 0) > 0)
            if self.n_plans == 0:  # the first plan spans the whole course
                self.planned_length_m = self.tracker.length_m - lc.goal_overrun_m
            self.n_plans += 1
        else:
            self.failures += 1
            self.last_failure = out.failure
        return step

    @property
    def unreachable(self) -> bool:
        return self.failures >= self.lc.max_plan_failures

    def reference(
        self, state: np.ndarray, n_steps: int, movers: np.ndarray | None = None, params=None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ref poses (N+1, 3), speeds (N,), x_ter (5,))`` for the MPC (l_s, l_t).

        ``movers`` (K, 5) ``[x, y, r, vx, vy]``: moving obstacles; when one will cross the path
        where the train is about to be, the reference stops short of it (nav.loop.yielding;
        needs ``params``). x_ter is the horizon's last reference pose with the trailer straight
        behind (psi = zeta)."""
        lc = self.lc
        if self.tracker is None:
            raise RuntimeError("PathManager.reference: no path to follow yet (check .tracker first)")
        stop = None
        self.yielding = False
        if movers is not None and len(movers) and params is not None:
            from nav.loop.yielding import train_extent_m, yield_stop_m

            stop = yield_stop_m(self.tracker, self.s0_m, movers, train_extent_m(params), lc.cruise_speed_m_s, lc)
            if stop is not None and not self._was_yielding:
                self.request_replan()  # a walker will cross the path: look for a way behind it
            self.yielding = stop is not None
        self._was_yielding = self.yielding
        ref, speeds = sample_reference(
            self.tracker,
            self.s0_m,
            n_steps,
            self.dt_s,
            lc.cruise_speed_m_s,
            lc.goal_slowdown_m,
            lc.creep_speed_m_s,
            stop_m=stop,
        )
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
