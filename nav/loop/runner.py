"""The 10 Hz receding-horizon loop (paper Sec. III Fig. 1, Sec. V): ``run_scenario``.

One tick, with the measured observation x_t from the robot (through :mod:`nav.io` only)::

    perception    scan -> occupancy grid -> DBSCAN -> obstacle circles (fixed within the solve)
    residual      online update of e_omega on the latest n_t ticks -> s_e, sigma_w, weights (eq. 8)
    planner       hybrid A* rear-axle path to the vehicle goal (trailer goal moved forward by
                  l_hr + l_fh); at the start, when the remaining path is blocked on the static
                  map, when the vehicle strays from it, or after a solver fallback
    reference     N + 1 path poses ahead of the vehicle at the reference speed (l_s, l_t)
    MPC           eq. 7 from the measured history (7b-c), obstacles, s_e, sigma_w, w
    command       u_0, or the fallback (brake, hold steering) when the solver fails

The run is judged with the adapter's ground truth (the twin's collision report), never fed to the
stack: success when the trailer centre is within the goal tolerance, failure on collision,
jackknife, time limit, an unreachable goal (repeated planning failures) or a stall.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from nav.config import RunConfig, resolve_config
from nav.io.recorders import NullRecorder, RecordingIO
from nav.io.types import Command, Observation, PlanInfo, Recorder, RobotIO
from nav.loop.reference import PathTracker, sample_reference, yaw_near
from nav.loop.result import TickTimes, order_result, stats_ms, write_json_atomic
from twin.state import IDELTA, IPSI, IV, IX, IY, IZETA, STATE_DIM, INPUT_DIM


def _pose(state: np.ndarray) -> np.ndarray:
    return np.array([state[IX], state[IY], state[IPSI]], dtype=float)


def make_recorder(out_dir: Path, rerun: bool, meta: dict[str, Any],
                  params=None) -> tuple[Recorder, dict[str, str]]:
    """The run's recorders (nav.recording): MCAP always (out_dir/run.mcap), Rerun with ``rerun``
    (out_dir/run.rrd). ``meta`` (scenario, trailer, payload_kg, ...) goes into the bag's run info.
    Returns ``(recorder, {"mcap": path[, "rrd": path]})``."""
    from nav.recording import MCAP_NAME, RRD_NAME, open_recorders

    out = Path(out_dir)
    if params is None:
        from twin.params import system_params

        params = system_params(meta["trailer"], float(meta.get("payload_kg", 0.0)))
    rec = open_recorders(out, params, mcap=True, rerun=rerun, run_info=meta)
    files = {"mcap": str(out / MCAP_NAME)}
    if rerun:
        files["rrd"] = str(out / RRD_NAME)
    return rec, files


def run_scenario(scenario, out_dir: str | os.PathLike, model_dir: str | os.PathLike = "models/nominal",
                 residual: bool = True, rerun: bool = False, io: RobotIO | None = None, *,
                 stack=None, recorder: Recorder | None = None, progress: bool = False) -> dict:
    """Run one scenario closed loop; write ``out_dir/result.json`` (+ config.json, run.mcap).

    ``io``: any :class:`RobotIO` (default: :class:`nav.io.TwinIO` on ``scenario.twin_config()``).
    ``stack``: a prebuilt :class:`nav.loop.stack.NavStack` (tests); ``recorder`` replaces the
    default MCAP/Rerun recorders. Returns the result dict (DESIGN.md keys first).
    """
    from nav.geometry import trailer_xy, vehicle_pose_from_trailer_pose

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()

    if io is None:
        from nav.io.twin_io import TwinIO

        io = TwinIO(scenario.twin_config())
    params = getattr(io, "params", None)
    if params is None:
        from twin.params import system_params

        params = system_params(scenario.trailer, scenario.payload_kg)
    cfg: RunConfig = resolve_config(scenario, model_dir, residual, rerun, params)
    lc = cfg.loop
    if stack is None:
        from nav.loop.stack import NavStack

        stack = NavStack(params, cfg, str(model_dir), residual_on=residual)
    n_f, N, dt_s = stack.n_f, stack.N, stack.dt_s

    files: dict[str, str] = {"result": str(out / "result.json"), "config": str(out / "config.json")}
    meta = {"scenario": scenario.name, "trailer": scenario.trailer, "payload_kg": scenario.payload_kg,
            "friction": scenario.friction, "terrain": scenario.terrain, "seed": scenario.seed,
            "residual": bool(residual), "model_dir": str(model_dir)}
    if recorder is None:
        recorder, rec_files = make_recorder(out, rerun, meta, params)
        files.update(rec_files)
    rio = RecordingIO(io, recorder)

    goal_tr = np.array([scenario.goal.x, scenario.goal.y])
    goal_f = np.asarray(vehicle_pose_from_trailer_pose(
        np.array([scenario.goal.x, scenario.goal.y, scenario.goal.yaw]), params), dtype=float)

    times = TickTimes()
    tracker: PathTracker | None = None
    path_obj = None  # the planner's own path object (for its blocked check)
    last_plan_failure = ""
    stopped_s = 0.0
    replan_flag, plan_failures, last_plan_t = True, 0, -math.inf
    n_plans, n_fallbacks, n_ticks, n_active = 0, 0, 0, 0
    statuses: dict[str, int] = {}
    min_clear, hitch_max = math.inf, 0.0
    collision = jackknife = success = False
    reason = ""
    prev_true_xy: np.ndarray | None = None
    prev_trailer_xy: np.ndarray | None = None
    travelled_m = trailer_travelled_m = 0.0
    best_goal_dist, best_goal_t = math.inf, 0.0
    planned_length_m = 0.0
    cmd_u = np.zeros(INPUT_DIM)
    x_hist: deque[np.ndarray] = deque(maxlen=n_f + 1)
    u_hist: deque[np.ndarray] = deque(maxlen=max(n_f, 1))
    goal_err = math.nan
    obs: Observation | None = None
    error: str = ""

    try:
        obs = rio.reset()
        for _ in range(n_f + 1):  # standing start: the history is the first state, inputs zero
            x_hist.append(obs.state.copy())
        for _ in range(max(n_f, 1)):
            u_hist.append(np.zeros(INPUT_DIM))
        t_start = obs.t_s
        bar = _progress(progress, scenario.time_limit_s)

        while True:
            # ---- judge (ground truth, never fed to the stack) ------------------------------
            gt = rio.ground_truth() if hasattr(rio, "ground_truth") else None
            x_judge = gt.state_true if gt is not None else obs.state
            tr_xy = np.asarray(trailer_xy(x_judge, params), dtype=float)
            goal_err = float(np.linalg.norm(tr_xy - goal_tr))
            if prev_true_xy is not None:
                travelled_m += float(np.linalg.norm(x_judge[[IX, IY]] - prev_true_xy))
                trailer_travelled_m += float(np.linalg.norm(tr_xy - prev_trailer_xy))
            prev_true_xy, prev_trailer_xy = x_judge[[IX, IY]].copy(), tr_xy
            hitch_max = max(hitch_max, abs(float(obs.hitch_angle_rad)))
            t_run = obs.t_s - t_start
            if gt is not None:
                min_clear = min(min_clear, float(gt.min_clearance_m))
                if gt.collision:
                    collision, reason = True, "collision"
                if gt.jackknife:
                    jackknife, reason = True, reason or "jackknife"
            if collision or jackknife:
                break
            if goal_err <= scenario.goal.tolerance_m:
                success = True
                break
            if t_run >= scenario.time_limit_s - 1e-9:
                reason = "time_limit"
                break
            if goal_err < best_goal_dist - lc.stall_progress_m:
                best_goal_dist, best_goal_t = goal_err, t_run
            elif t_run - best_goal_t > lc.stall_s:
                reason = "stalled"
                break
            if plan_failures >= lc.max_plan_failures:
                reason = "no_path"
                break

            # ---- one tick of the stack -----------------------------------------------------
            tick0 = time.perf_counter()
            state = obs.state
            t0 = time.perf_counter()
            circles = stack.perceive(obs.scan, state)
            t_per = (time.perf_counter() - t0) * 1e3

            t0 = time.perf_counter()
            stack.residual_update()
            t_res = (time.perf_counter() - t0) * 1e3

            # stopped short of the goal for a while: plan again from here
            if abs(float(obs.input_meas[IV])) < lc.stop_speed_m_s:
                stopped_s += dt_s
                if stopped_s >= lc.stop_replan_s and tracker is not None:
                    replan_flag, stopped_s = True, 0.0
            else:
                stopped_s = 0.0
            # planning: at start, after a fallback, when strayed or blocked (rate limited)
            t_plan = None
            pose = _pose(state)
            s0, dev = (tracker.project(pose[:2]) if tracker is not None else (0.0, math.inf))
            can_plan = (obs.t_s - last_plan_t) >= lc.replan_min_interval_s
            if can_plan:
                grid = stack.grid()
                need = (tracker is None or replan_flag or dev > lc.replan_deviation_m
                        or stack.path_blocked(path_obj, grid, tracker.index))
                if need:
                    t0 = time.perf_counter()
                    new_path = stack.plan(grid, pose, goal_f, float(state[IZETA]))
                    t_plan = (time.perf_counter() - t0) * 1e3
                    last_plan_t = obs.t_s
                    poses = getattr(new_path, "poses", new_path)
                    if poses is not None and len(poses) >= 1:
                        path_obj = new_path
                        tracker = PathTracker.from_poses(poses, overrun_m=lc.goal_overrun_m)
                        s0, dev = tracker.project(pose[:2])
                        plan_failures, replan_flag = 0, False
                        n_plans += 1
                        planned_length_m = tracker.length_m
                    else:
                        plan_failures += 1
                        last_plan_failure = str(getattr(stack, "plan_failure", ""))

            # MPC (eq. 7) on the sampled reference, or brake while there is no path
            t0 = time.perf_counter()
            if tracker is not None:
                ref, _speeds = sample_reference(
                    tracker, s0, N, dt_s, lc.cruise_speed_m_s, lc.goal_slowdown_m,
                    lc.creep_speed_m_s)
                ref[:, 2] = yaw_near(ref[:, 2], float(state[IPSI]))
                x_ter = np.zeros(STATE_DIM)
                x_ter[IX], x_ter[IY], x_ter[IPSI] = ref[-1]
                x_ter[IZETA] = ref[-1, 2]
                sol = stack.solve(np.asarray(x_hist), np.asarray(u_hist)[-n_f:] if n_f else
                                  np.zeros((0, INPUT_DIM)), ref, _speeds, x_ter, circles)
            else:
                ref = np.zeros((0, 3))
                sol = None
            t_mpc = (time.perf_counter() - t0) * 1e3

            if sol is not None and sol.ok:
                cmd_u = np.asarray(sol.u0, dtype=float).copy()
                status = sol.status
                times.mpc.append(sol.solve_ms)
            else:
                # safe fallback: brake, hold the steering; replan at the next opportunity
                cmd_u = np.array([0.0, cmd_u[IDELTA]])
                status = sol.status if sol is not None else "no_path"
                if sol is not None:
                    n_fallbacks += 1
                    times.mpc.append(sol.solve_ms)
                    replan_flag = True
            statuses[status] = statuses.get(status, 0) + 1
            stack.residual_observe(state, cmd_u)
            n_ticks += 1
            n_active += int(stack.s_e == 1)

            tick_ms = (time.perf_counter() - tick0) * 1e3
            times.perception.append(t_per)
            times.residual.append(t_res)
            if t_plan is not None:
                times.planner.append(t_plan)
            times.stack.append(t_per + t_res + t_mpc)
            times.tick.append(tick_ms)

            recorder.plan(PlanInfo(
                t_s=obs.t_s, obstacles=circles[: max(stack.n_obstacles, 0)] if len(circles) else circles,
                ref_path=tracker.poses if tracker is not None else np.zeros((0, 3)),
                horizon=sol.horizon if sol is not None else np.zeros((0, STATE_DIM)),
                omega_pred=sol.omega_pred if sol is not None else np.zeros(0),
                s_e=float(stack.s_e), sigma_w=float(stack.sigma_w),
                solve_ms=float(sol.solve_ms) if sol is not None else 0.0, status=status,
                extra={"ref_horizon": ref, "replanned": t_plan is not None,
                       "timing_ms": {"perception": t_per, "residual": t_res, "mpc": t_mpc,
                                     "planner": t_plan or 0.0, "tick": tick_ms}},
            ))

            # history for eq. 7b-c: the state measured now and the command applied from now
            t0 = time.perf_counter()
            obs = rio.send(Command(t_s=obs.t_s, v_m_s=float(cmd_u[IV]), delta_rad=float(cmd_u[IDELTA])))
            times.io.append((time.perf_counter() - t0) * 1e3)
            x_hist.append(obs.state.copy())
            u_hist.append(cmd_u.copy())
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"goal {goal_err:5.1f} m  {status}")
    except Exception as exc:  # a crash of the stack or the robot ends the run as a failure
        error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        reason = "error"
        raise_after = exc
    else:
        raise_after = None
    finally:
        try:
            recorder.close()
        finally:
            rio.close()

    t_end = (obs.t_s - t_start) if obs is not None else 0.0
    wall_s = time.perf_counter() - wall0
    timing = times.summary()
    mpc = stats_ms(times.mpc)
    result: dict[str, Any] = {
        "scenario": scenario.name,
        "trailer": scenario.trailer,
        "payload_kg": float(scenario.payload_kg),
        "success": bool(success),
        "collision": bool(collision),
        "jackknife": bool(jackknife),
        "min_clearance_m": float(min_clear) if math.isfinite(min_clear) else None,
        "time_s": float(t_end),
        "goal_error_m": float(goal_err),
        "path_length_m": float(travelled_m),
        "mpc_ms": {"median": mpc["median"], "p99": mpc["p99"], "max": mpc["max"]},
        "residual_active_fraction": float(n_active / n_ticks) if n_ticks else 0.0,
        # extras
        "failure_reason": "" if success else reason,
        "error": error,
        "residual": bool(residual),
        "model_dir": str(model_dir),
        "terrain": scenario.terrain,
        "ticks": n_ticks,
        "plans": n_plans,
        "plan_failures_at_end": plan_failures,
        "last_plan_failure": last_plan_failure,
        "fallbacks": n_fallbacks,
        "solver_status": statuses,
        "trailer_path_length_m": float(trailer_travelled_m),
        "planned_path_length_m": float(planned_length_m),
        "max_abs_hitch_rad": float(hitch_max),
        "timing_ms": timing,
        "wall_s": float(wall_s),
        "realtime_factor": float(t_end / wall_s) if wall_s > 0 else None,
        "outputs": files,
    }
    result = order_result(result)
    write_json_atomic(out / "config.json", cfg.to_dict())
    write_json_atomic(out / "result.json", result)
    if raise_after is not None:
        # the failed run is on record (failure_reason "error"); the caller still sees the error
        raise raise_after
    return result


def _progress(enabled: bool, time_limit_s: float):
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=int(round(time_limit_s * 10)), unit="tick", leave=False, file=sys.stderr)
