"""The hybrid-A* planner beside the 10 Hz loop, not inside it.

A plan is *requested* at one tick and *delivered* at a later one; until then the MPC keeps tracking
the last valid plan (or brakes when there is none). Two executors share one interface
(``busy``, ``submit``, ``work``, ``poll``):

- :class:`LockstepPlanner` (the twin, log replay: any robot whose clock only advances when the loop
  sends a command). The search runs between two ticks, while the simulated world is paused, and its
  result is delivered ``max(1, ceil(expansions / expansions_per_tick))`` ticks after the request:
  the delivery tick is a function of the search's own node count, so the same scenario and seed
  give the same run on an idle or a loaded machine (bit for bit), and the tick's own time never
  contains the search. ``expansions_per_tick`` models the planner's throughput on the robot's
  computer (PlannerConfig documents the measured number).
- :class:`ThreadPlanner` (a real robot on a wall clock). The search runs in a worker thread and is
  delivered at the first tick after it finished; its wall-clock cap (``PlannerConfig.time_budget_s``)
  is the real-time safety net. Outcomes then depend on timing, as they must on a real robot.

Both bound the search by ``PlannerConfig.max_expansions`` (node expansions), the budget that decides
the outcome; the lockstep executor passes no wall-clock budget at all.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ttutil.progress import Waiting

if TYPE_CHECKING:  # types only: the planner package imports its search at import time
    from nav.loop.stack import Stack
    from nav.planner import Path, PlannerConfig

# a search longer than this says so on stderr (ttutil.progress, on in nav run): the lock-step twin
# waits for it with the world paused, so a long one is a silent stop otherwise
LONG_SEARCH_S = 2.0


@dataclass
class PlanOutcome:
    """A finished search, handed to the loop at its delivery tick."""

    request_tick: int
    path: Path | None  # the planner's path, None on failure
    failure: str  # why there is no path ("" on success)
    expansions: int
    plan_ms: float  # wall time of the search itself (for the timing report only)
    grid: object | None  # the map it ran on
    deliver_tick: int = 0


def _run_search(
    stack: Stack, grid, pose, goal, zeta, wall_budget_s: float | None, movers=None
) -> tuple[Path | None, str, int, float]:
    t0 = time.perf_counter()
    kw: dict = {} if wall_budget_s is None else {"wall_budget_s": wall_budget_s}
    if movers is not None:  # (moving obstacles, start speed): only passed when there are any
        kw["movers"], kw["start_speed_m_s"] = movers
    cap = stack.plan_expansion_cap
    cap_text = "" if cap is None else f", up to {cap} expansions"
    with Waiting(f"planning: a long hybrid-A* search{cap_text}", after_s=LONG_SEARCH_S, prefix="nav: ", done="search"):
        path = stack.plan(grid, pose, goal, zeta, **kw)
    ms = (time.perf_counter() - t0) * 1e3
    ok = path is not None and len(path.poses) >= 1
    failure = "" if ok else (stack.plan_failure or "no path")
    return (path if ok else None), failure, int(stack.last_plan_expansions), ms


class LockstepPlanner:
    """Deterministic asynchronous planning for a lock-step robot (see the module docstring)."""

    def __init__(self, stack: Stack, expansions_per_tick: int) -> None:
        if expansions_per_tick < 1:
            raise ValueError(f"expansions_per_tick must be >= 1, got {expansions_per_tick}")
        self.stack = stack
        self.rate = int(expansions_per_tick)
        self._request: tuple | None = None
        self._done: PlanOutcome | None = None

    @property
    def busy(self) -> bool:
        return self._request is not None or self._done is not None

    def submit(self, tick: int, grid, pose: np.ndarray, goal: np.ndarray, zeta_rad: float, movers=None) -> None:
        """``movers``: None, or ``((K, 5) [x, y, r, vx, vy], start speed m/s)`` for the planner's
        moving-obstacle check (``NavStack.plan``)."""
        if self.busy:
            raise RuntimeError("LockstepPlanner.submit: a plan is already in progress")
        self._request = _snapshot(tick, grid, pose, goal, zeta_rad, movers)

    def work(self) -> None:
        """Run a pending search now: call it between ticks (outside the tick's timed section)."""
        if self._request is None:
            return
        tick, grid, pose, goal, zeta, movers = self._request
        self._request = None
        path, failure, n_exp, ms = _run_search(self.stack, grid, pose, goal, zeta, None, movers)
        delay = max(1, math.ceil(n_exp / self.rate))
        self._done = PlanOutcome(tick, path, failure, n_exp, ms, grid, deliver_tick=tick + delay)

    def poll(self, tick: int) -> PlanOutcome | None:
        """The finished plan if its delivery tick has come, else None."""
        if self._request is not None:  # submitted but not yet worked (a caller that skipped work())
            self.work()
        if self._done is not None and tick >= self._done.deliver_tick:
            out, self._done = self._done, None
            return out
        return None

    def close(self) -> None:
        self._request = self._done = None


class ThreadPlanner:
    """Planning in a worker thread for a robot on a wall clock (see the module docstring)."""

    def __init__(self, stack: Stack, wall_budget_s: float) -> None:
        self.stack = stack
        self.wall_budget_s = float(wall_budget_s)
        self._thread: threading.Thread | None = None
        self._result: PlanOutcome | None = None
        self._lock = threading.Lock()

    @property
    def busy(self) -> bool:
        with self._lock:
            return self._thread is not None

    def submit(self, tick: int, grid, pose: np.ndarray, goal: np.ndarray, zeta_rad: float, movers=None) -> None:
        if self.busy:
            raise RuntimeError("ThreadPlanner.submit: a plan is already in progress")
        args = _snapshot(tick, grid, pose, goal, zeta_rad, movers)

        def target() -> None:
            tick_, grid_, pose_, goal_, zeta_, movers_ = args
            try:
                path, failure, n_exp, ms = _run_search(
                    self.stack, grid_, pose_, goal_, zeta_, self.wall_budget_s, movers_
                )
            except Exception as exc:  # a crash in the search is a failed plan, reported, never silent
                path, failure, n_exp, ms = None, f"planner error: {type(exc).__name__}: {exc}", 0, 0.0
            with self._lock:
                self._result = PlanOutcome(tick_, path, failure, n_exp, ms, grid_)

        t = threading.Thread(target=target, name="hybrid-astar", daemon=True)
        with self._lock:
            self._thread, self._result = t, None
        t.start()

    def work(self) -> None:  # the thread does the work
        return None

    def poll(self, tick: int) -> PlanOutcome | None:
        with self._lock:
            if self._thread is None or self._result is None:
                return None
            out, self._result, self._thread = self._result, None, None
        out.deliver_tick = int(tick)
        return out

    def close(self) -> None:
        with self._lock:
            t = self._thread
        if t is not None:
            t.join(timeout=self.wall_budget_s + 1.0)


def _snapshot(tick: int, grid, pose: np.ndarray, goal: np.ndarray, zeta_rad: float, movers):
    """A plan request with its own copies of the caller's arrays (the loop goes on changing them)."""
    if movers is not None:
        mv, v0 = movers
        mv = np.asarray(mv, dtype=float).reshape(-1, 5)
        movers = (mv.copy(), float(v0)) if len(mv) else None
    pose_c, goal_c = np.asarray(pose, dtype=float).copy(), np.asarray(goal, dtype=float).copy()
    return int(tick), grid, pose_c, goal_c, float(zeta_rad), movers


def make_planner_executor(stack: Stack, planner_cfg: PlannerConfig, realtime: bool) -> LockstepPlanner | ThreadPlanner:
    """The executor for this robot: threads on a wall clock, lock-step otherwise."""
    mode = planner_cfg.async_mode
    if mode == "thread" or (mode == "auto" and realtime):
        return ThreadPlanner(stack, float(planner_cfg.time_budget_s))
    return LockstepPlanner(stack, int(planner_cfg.expansions_per_tick))
