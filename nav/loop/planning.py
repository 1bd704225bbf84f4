"""When to (re)plan the hybrid-A* reference, and the MPC's reference from it (paper Sec. III(c)).

Planning is asynchronous (:mod:`nav.loop.async_plan`): a request made at one tick is delivered at a
later one, and until then the MPC keeps tracking the last valid path (with no path yet, the loop
brakes). Plans at the start; replans when the remaining path is blocked on the latest static map, when the
rear axle strays more than ``replan_deviation_m`` from it, after a solver fallback, or after
standing still away from the goal for ``stop_replan_s``; never more often than
``replan_min_interval_s``. Counts planning failures since the trailer last got closer to the goal
(an unreachable goal).

Reverse segments (a rigid-axle trailer's plan, nav.planner): the path is split at its cusps and one
segment is tracked at a time, its reference ending (speed 0) at the cusp. When the rear axle is
within ``cusp_tolerance_m`` of the segment's end and the measured speed is below ``stop_speed_m_s``,
the next segment (the other direction) becomes the reference. A reverse segment's reference is the
trailer's axle along the planned trailer yaw at the planner's reverse speed (nav.mpc: it leads when
backing up); yielding to walkers applies to either direction (the trailer leads on a reverse
segment, nav.loop.yielding). If the hitch angle passes the
planner's own limit while reversing (it grows when backing up), the reverse segment is dropped: a
forward straightening run (the hitch decays along it), then a new plan from there.

A search that ran and found no path while the train stands or creeps (a long trailer stopped with its
body inside the margin of the corner it turns round) is followed, for a rigid-axle trailer, by a short
reverse arc that brings the hitch back (nav.planner ``back_off``), then a new plan from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nav.config import LoopConfig
from nav.loop.async_plan import LockstepPlanner
from nav.loop.reference import PathTracker, sample_arc, yaw_near
from nav.loop.yielding import train_extent_m, yield_stop_m
from nav.planner.config import PlannerConfig
from twin.state import IPSI, IV, IX, IY, IZETA, STATE_DIM, wrap_angle


@dataclass
class PlanStep:
    """What planning did this tick."""

    planned: bool = False  # a finished plan was delivered this tick (a new path, or a failure)
    plan_ms: float | None = None  # wall time of that search (it ran outside the tick)
    grid: object | None = None  # the map it ran on
    requested: bool = False  # a new search was requested this tick
    expansions: int = 0


class PathManager:
    def __init__(
        self,
        loop: LoopConfig,
        goal_pose_f: np.ndarray,
        dt_s: float,
        executor=None,
        reverse_speed_m_s: float | None = None,
    ) -> None:
        self.lc = loop
        # a reverse segment's reference speed: the speed the planner timed it at (PlannerConfig)
        rv = PlannerConfig().reverse_speed_m_s if reverse_speed_m_s is None else float(reverse_speed_m_s)
        self.reverse_speed_m_s = min(rv, loop.cruise_speed_m_s)
        self.segments: list[tuple[int, int, int]] = [(0, 0, 1)]  # (first, last, direction) of self.path
        self.seg_i = 0
        self.seg_first = 0  # index of the tracked segment's first pose in self.path
        self.direction = 1  # of the tracked segment: +1 forward, -1 reverse
        self.n_cusps = 0  # direction changes driven (segment switches)
        self.n_reverse_plans = 0  # delivered paths with a reverse segment
        self.n_reverse_aborts = 0  # reverse segments dropped: hitch past the planner's limit
        self.n_reverse_stuck = 0  # ... and because the train stood still on one for stop_replan_s
        self.executor = executor  # nav.loop.async_plan executor; None: lock-step, built on first use
        self._lockstep = LockstepPlanner
        self.goal_f = np.asarray(goal_pose_f, dtype=float)
        self.dt_s = float(dt_s)
        self.tracker: PathTracker | None = None
        self.path = None  # the planner's own path object (for its blocked check)
        self._overrun_m = 0.0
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
        self.n_back_off = 0  # short reverse arcs driven after a failed search (rigid-axle trailers)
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
            self.executor = self._lockstep(stack, PlannerConfig().expansions_per_tick)
        pose = np.array([state[IX], state[IY], state[IPSI]], dtype=float)
        # stopped short of the goal for a while: plan again from here; standing on a reverse segment
        # (the MPC found no way back from the trailer's angle within its horizon): drive the
        # forward straightening run first, then plan again from the straighter state
        if abs(float(obs.input_meas[IV])) < lc.stop_speed_m_s:
            self._stopped_s += self.dt_s
            if self._stopped_s >= lc.stop_replan_s and self.tracker is not None:
                self.replan_flag, self._stopped_s = True, 0.0
                if self.direction < 0:
                    self.n_reverse_stuck += 1
                    self._drop_reverse(stack, pose, float(state[IZETA]))
        else:
            self._stopped_s = 0.0
        step = PlanStep()
        out = self.executor.poll(tick)
        if out is not None:
            step = self._install(out, pose, stack)
            if out.path is None and not self._straighten(stack, pose, float(state[IZETA])):
                # a search that ran and found no path while the train stands or creeps (not waiting for a
                # walker); a failure that needed no search (the goal or the start on an obstacle, no
                # passage at all) is not one a manoeuvre mends
                slow = abs(float(obs.input_meas[IV])) < lc.creep_speed_m_s
                if out.expansions > 0 and slow and not self._was_yielding:
                    self._back_off(stack, pose, float(state[IZETA]))
        dev = math.inf
        if self.tracker is not None:
            self.s0_m, dev = self.tracker.project(pose[:2])
            if self._at_cusp(float(obs.input_meas[IV])):
                self._set_segment(self.seg_i + 1)
                self.n_cusps += 1
                self._stopped_s = 0.0
                self.s0_m, dev = self.tracker.project(pose[:2])
        if self.direction < 0 and self._reverse_hitch_guard(stack, pose, float(state[IZETA])):
            dev = 0.0
        if self.executor.busy or obs.t_s - self.last_plan_t < lc.replan_min_interval_s:
            return step
        grid = stack.grid()
        need = (
            self.tracker is None
            or self.replan_flag
            or dev > lc.replan_deviation_m
            or stack.path_blocked(self.path, grid, self.seg_first + self.tracker.index)
        )
        if need:
            mv = None
            if movers is not None and len(movers):
                mv = (np.asarray(movers, dtype=float), float(obs.input_meas[IV]))
            self.executor.submit(tick, grid, pose, self.goal_f, float(state[IZETA]), movers=mv)
            self.last_plan_t = obs.t_s
            step.requested = True
        return step

    def _straighten(self, stack, pose: np.ndarray, zeta_rad: float) -> bool:
        """No path from a state with the hitch swung out beyond the planner's limit: drive a short
        straight run (the hitch angle decays along it) and plan again from there. True when it does."""
        limit = getattr(stack, "hitch_plan_limit_rad", None)
        theta = math.atan2(math.sin(pose[2] - zeta_rad), math.cos(pose[2] - zeta_rad))
        if limit is None or abs(theta) <= float(limit):
            return False
        path = stack.straighten(stack.grid(), pose, zeta_rad)
        if path is None:
            return False
        self._track(path, overrun_m=0.0)
        self.replan_flag = True  # plan again as soon as the interval allows, from the straighter state
        self.n_straighten += 1
        return True

    def _back_off(self, stack, pose: np.ndarray, zeta_rad: float) -> bool:
        """With a rigid-axle trailer, back up a short arc that brings the hitch back and the trailer off
        what it closes on (nav.planner ``back_off``), then plan again from there. True when it does."""
        back_off = getattr(stack, "back_off", None)  # optional: a test's stand-in stack may lack it
        path = None if back_off is None else back_off(stack.grid(), pose, zeta_rad)
        if path is None:
            return False
        self._track(path, overrun_m=0.0)  # a reverse segment (nav.planner Path.direction -1)
        self.replan_flag = True
        self.n_back_off += 1
        return True

    def _reverse_hitch_guard(self, stack, pose: np.ndarray, zeta_rad: float) -> bool:
        """Backing up with the hitch past the planner's own limit (the plan never asked for it; in
        reverse it only grows): drop the reverse segment, drive the forward straightening run (or
        brake, without one) and plan again. True when it did."""
        limit = getattr(stack, "hitch_plan_limit_rad", None)
        theta = wrap_angle(float(pose[2]) - zeta_rad)
        if limit is None or abs(theta) <= float(limit):
            return False
        self.n_reverse_aborts += 1
        self._drop_reverse(stack, pose, zeta_rad)
        return True

    def _drop_reverse(self, stack, pose: np.ndarray, zeta_rad: float) -> None:
        """Give the reverse segment up: the forward straightening run (or no reference, braking,
        without one), and a new plan as soon as the interval allows."""
        path = stack.straighten(stack.grid(), pose, zeta_rad)
        if path is not None:
            self._track(path, overrun_m=0.0)
            self.n_straighten += 1
        else:  # no room ahead either: no reference, the loop brakes until a new plan arrives
            self.tracker, self.path = None, None
            self.segments, self.seg_i, self.seg_first, self.direction = [(0, 0, 1)], 0, 0, 1
        self.replan_flag = True

    def _track(self, path, overrun_m: float) -> None:
        """Make ``path`` (a planner Path, or bare (K, 3) poses) the reference, from its first segment."""
        self.path = path
        self._overrun_m = float(overrun_m)
        seg = getattr(path, "segments", None)
        n = len(getattr(path, "poses", path))
        self.segments = seg() if callable(seg) else [(0, n - 1, 1)]
        self._set_segment(0)

    def _set_segment(self, i: int) -> None:
        """Track segment ``i`` of the path: its poses (and planned trailer yaws), the goal overrun
        on the last one only when it is driven forward."""
        first, last, d = self.segments[i]
        poses = np.asarray(getattr(self.path, "poses", self.path), dtype=float)
        zeta = getattr(self.path, "trailer_yaw_rad", None)
        final = i == len(self.segments) - 1
        self.tracker = PathTracker.from_poses(
            poses[first : last + 1],
            overrun_m=self._overrun_m if final and d > 0 else 0.0,
            zeta_rad=None if zeta is None else np.asarray(zeta)[first : last + 1],
        )
        self.seg_i, self.seg_first, self.direction = i, first, int(d)

    def _at_cusp(self, v_meas_m_s: float) -> bool:
        """At the end of a segment that another (of the other direction) follows, standing still."""
        if self.tracker is None or self.seg_i >= len(self.segments) - 1:
            return False
        near = self.tracker.length_m - self.s0_m <= self.lc.cusp_tolerance_m
        return near and abs(v_meas_m_s) < self.lc.stop_speed_m_s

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
            self._track(out.path, overrun_m=lc.goal_overrun_m)
            self.replan_flag = False
            self.n_mover_plans += int(getattr(out.path, "n_movers", 0) > 0)
            self.n_reverse_plans += int(bool(getattr(out.path, "reverses", False)))
            if self.n_plans == 0:  # the first plan spans the whole course (all its segments)
                poses = np.asarray(getattr(out.path, "poses", out.path), dtype=float).reshape(-1, 3)
                self.planned_length_m = float(
                    np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))[-1:].sum()
                )
            self.n_plans += 1
        else:
            # a search that failed while the train stood waiting for a walker is no evidence of an
            # unreachable goal: the map round walkers is still changing (their traces on it clear
            # as the LiDAR sees through them), so it does not count towards no_path
            self.failures += 0 if self._was_yielding else 1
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
        behind (psi = zeta).

        On a reverse segment (``direction`` -1, needs ``params``) the reference is the trailer's axle
        along the planned trailer yaw, ``(N+1, 3)`` rows ``[x_p, y_p, zeta*]``, at the planner's
        reverse speed; x_ter is the rear-axle pose there with the planned trailer yaw."""
        lc = self.lc
        if self.tracker is None:
            raise RuntimeError("PathManager.reference: no path to follow yet (check .tracker first)")
        rev = self.direction < 0
        if rev and params is None:
            raise ValueError("PathManager.reference: a reverse segment needs the SystemParams (params)")
        cruise = self.reverse_speed_m_s if rev else lc.cruise_speed_m_s
        stop = None
        self.yielding = False
        if movers is not None and len(movers) and params is not None:
            ext = train_extent_m(params, self.direction)
            stop = yield_stop_m(self.tracker, self.s0_m, movers, ext, cruise, lc)
            if stop is not None and not self._was_yielding:
                self.request_replan()  # a walker will cross the path: look for a way behind it
            self.yielding = stop is not None
        self._was_yielding = self.yielding
        s, speeds = sample_arc(
            self.tracker,
            self.s0_m,
            n_steps,
            self.dt_s,
            cruise,
            lc.goal_slowdown_m * cruise / lc.cruise_speed_m_s,  # the same braking time at either speed
            min(lc.creep_speed_m_s, cruise),
            stop_m=stop,
        )
        ref = self.tracker.pose_at(s)
        ref[:, 2] = yaw_near(ref[:, 2], float(state[IPSI]))
        x_ter = np.zeros(STATE_DIM)
        x_ter[IX], x_ter[IY], x_ter[IPSI] = ref[-1]
        x_ter[IZETA] = ref[-1, 2]
        if rev:
            zeta = yaw_near(self.tracker.zeta_at(s), float(state[IZETA]))
            x_ter[IZETA] = zeta[-1]
            e_psi = np.stack([np.cos(ref[:, 2]), np.sin(ref[:, 2])], axis=1)
            e_zeta = np.stack([np.cos(zeta), np.sin(zeta)], axis=1)
            axle = ref[:, :2] - float(params.l_fh_m) * e_psi - float(params.l_pivot_m) * e_zeta
            ref = np.column_stack([axle, zeta])
        return ref, speeds, x_ter

    def map_for_recording(self, grid, margin_m: float):
        """The map the planner used, cropped around the path (recorders draw /map at replans only:
        serialising the whole 80 m map every tick would cost ~0.5 s)."""
        if grid is None or self.tracker is None or not hasattr(grid, "crop"):
            return None
        lo = self.tracker.poses[:, :2].min(axis=0) - margin_m
        hi = self.tracker.poses[:, :2].max(axis=0) + margin_m
        return grid.crop(lo[0], lo[1], hi[0], hi[1])
