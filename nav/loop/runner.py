"""The 10 Hz receding-horizon loop (paper Sec. III Fig. 1, Sec. V): ``run_scenario``.

One tick, with the measured observation x_t from the robot (through :mod:`nav.io` only)::

    perception    scan -> occupancy grid -> DBSCAN -> obstacle circles (fixed within the solve)
    residual      online update of e_omega on the latest n_t ticks -> s_e, sigma_w, weights (eq. 8)
    planner       hybrid A* rear-axle path to the vehicle goal (trailer goal moved forward by
                  l_hr + l_fh), requested at the start, when the remaining path is blocked on the
                  static map, when the vehicle strays from it, or after a solver fallback; it runs
                  beside the loop (nav.loop.async_plan) and is delivered at a later tick
    reference     N + 1 path poses ahead of the vehicle at the reference speed (l_s, l_t)
    MPC           eq. 7 from the measured history (7b-c), obstacles, s_e, sigma_w, w
    command       u_0, or the fallback (brake, hold steering) when the solver fails

The run is judged with the adapter's ground truth (the twin's collision report), never fed to the
stack: success when the trailer centre is within the goal tolerance, failure on collision,
jackknife, time limit, an unreachable goal (repeated planning failures) or a stall.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nav.config import RunConfig, resolve_config
from nav.io.recorders import RecordingIO
from nav.io.twin_io import TwinIO
from nav.io.types import Command, Observation, PlanInfo, Recorder, RobotIO, RobotLost
from nav.loop.async_plan import make_planner_executor
from nav.loop.judge import Judge
from nav.loop.planning import PathManager
from nav.loop.result import TickTimes, order_result, stats_ms
from nav.loop.stack import NavStack, Stack
from nav.recording import MCAP_NAME, RRD_NAME, open_recorders
from nav.recording.scene import scene_info
from training.paths import shipped_model_dir
from ttutil.atomic import write_json_atomic
from ttutil.outpath import check_output_dir, file_kind
from ttutil.progress import Waiting
from ttutil.shutdown import Interrupted, as_interrupted, graceful_shutdown
from twin.geometry import vehicle_pose_from_trailer_pose
from twin.params import SystemParams, system_params
from twin.state import IDELTA, INPUT_DIM, IV, STATE_DIM

# The clock of the run's wall time (a module attribute so tests can drive it).
_now = time.perf_counter


def make_recorder(out_dir: Path, rerun: bool, meta: dict[str, Any], params=None) -> tuple[Recorder, dict[str, str]]:
    """The run's recorders (nav.recording): MCAP always (out_dir/run.mcap), Rerun with ``rerun``
    (out_dir/run.rrd). ``meta`` (scenario, trailer, payload_kg, ...) goes into the bag's run info.
    Returns ``(recorder, {"mcap": path[, "rrd": path]})``."""
    out = Path(out_dir)
    if params is None:
        params = system_params(meta["trailer"], float(meta.get("payload_kg", 0.0)))
    rec = open_recorders(out, params, mcap=True, rerun=rerun, run_info=meta)
    files = {"mcap": str(out / MCAP_NAME)}
    if rerun:
        files["rrd"] = str(out / RRD_NAME)
    return rec, files


RESULT_NAME, CONFIG_NAME = "result.json", "config.json"
# The files of one run in its folder, and where an earlier complete run goes when a new one is
# interrupted or crashes (docs/reliability.md "nav run").
RUN_FILES: tuple[str, ...] = ("run.mcap", "run.rrd", "summary.png", CONFIG_NAME, RESULT_NAME)
PREVIOUS_DIR = "previous"
PARTIAL_MCAP_NAME = "run.partial.mcap"  # the bag of a run stopped by SIGINT/SIGTERM, as far as it got


def earlier_run_outputs(out: Path) -> set[str]:
    """Names of the files the run recorded in ``out/result.json`` wrote (result.json, config.json and
    run.mcap, which every finished run writes, and its ``outputs``); empty when there is no such record.
    A member of RUN_FILES that is not in it was written by someone else (``nav replay`` writes a
    run.rrd beside the bag): never deleted."""
    try:
        res = json.loads((out / RESULT_NAME).read_text())
    except (OSError, ValueError):
        return set()
    if not isinstance(res, dict):
        return set()
    names = {RESULT_NAME, CONFIG_NAME, "run.mcap"}  # every finished nav run writes these three
    outputs = res.get("outputs")
    if isinstance(outputs, dict):  # and lists what else it wrote (run.rrd, summary.png, ...)
        names |= {Path(str(v)).name for v in outputs.values()}
    return names


def foreign_run_files(out: Path) -> list[str]:
    """The run's file names present in ``out`` that no earlier nav run there wrote (see
    :func:`earlier_run_outputs`): a new run would replace or remove them."""
    ours = earlier_run_outputs(out)
    return [n for n in RUN_FILES if file_kind(out / n) == "regular file" and n not in ours]


def run_scenario(
    scenario,
    out_dir: str | os.PathLike,
    model_dir: str | os.PathLike | None = None,
    residual: bool = True,
    rerun: bool = False,
    io: RobotIO | None = None,
    *,
    stack: Stack | None = None,
    recorder: Recorder | None = None,
    progress: bool = False,
    summary: bool = False,
) -> dict:
    """Run one scenario closed loop; write ``out_dir/result.json`` (+ config.json, run.mcap).

    ``model_dir``: default the shipped model (:func:`training.paths.shipped_model_dir`).
    ``io``: any :class:`RobotIO` (default: :class:`nav.io.TwinIO` on ``scenario.twin_config()``);
    it is always closed on the way out (also on error and interruption). ``stack``: a prebuilt
    :class:`nav.loop.stack.Stack` (default a :class:`NavStack` on the model); ``recorder``
    replaces the default MCAP/Rerun recorders. Returns the result dict (docs/architecture.md keys first).

    Outputs (docs/reliability.md): a run that the judge ended (success or a judged failure) renames
    its bag into place, then writes config.json and result.json (last). A run stopped by SIGINT /
    SIGTERM (:class:`ttutil.shutdown.Interrupted`, re-raised) or by an exception in the loop
    (re-raised after it is on record) keeps no bag: its recorders are aborted, an earlier complete
    run in ``out_dir`` is moved intact into ``out_dir/previous/``, and result.json says
    ``failure_reason`` "interrupted" / "error". Bad input (an unusable ``out_dir``, a checkpoint
    for another robot, a bad ``[nav.*]`` override) raises before anything is written.
    """
    if model_dir is None:
        model_dir = shipped_model_dir()
    out = check_output_dir(out_dir, RUN_FILES)
    with graceful_shutdown():  # SIGTERM takes the same path as Ctrl-C, also for library callers
        return _run_scenario(scenario, out, model_dir, residual, rerun, io, stack, recorder, progress, summary)


@dataclass
class _Setup:
    """What one run is built from: the robot, its parameters, the resolved config, the stack, the
    recorder (``own_recorder``: the default MCAP/Rerun one, whose earlier files this run may remove)."""

    io: RobotIO
    params: SystemParams
    cfg: RunConfig
    stack: Stack
    recorder: Recorder
    own_recorder: bool


@dataclass
class _Ending:
    """How the loop ended beyond the judge's verdict: an error line, the exception to re-raise
    after the run is on record (a crash), or the interruption (SIGINT/SIGTERM)."""

    error: str = ""
    raised: BaseException | None = None
    interrupted: Interrupted | None = None

    @property
    def clean(self) -> bool:
        """The judge ended the run: its bag is complete."""
        return self.raised is None and self.interrupted is None

    def interrupt(self, exc: KeyboardInterrupt, judge: Judge) -> None:
        self.interrupted = as_interrupted(exc)
        self.error = self.interrupted.message()
        judge.fail("interrupted")


def _run_scenario(
    scenario,
    out: Path,
    model_dir,
    residual: bool,
    rerun: bool,
    io: RobotIO | None,
    stack: Stack | None,
    recorder: Recorder | None,
    progress: bool,
    summary: bool = False,
) -> dict:
    """Set up, drive the loop until the judge ends it, finish the recordings, write the record."""
    setup0 = _now()  # one-time setup (robot, model, MPC code generation/compile, recorders) ...
    files: dict[str, str] = {"result": str(out / RESULT_NAME), "config": str(out / CONFIG_NAME)}
    run = _set_up(scenario, out, model_dir, residual, rerun, io, stack, recorder, files, setup0)
    judge = Judge(
        run.params,
        np.array([scenario.goal.x, scenario.goal.y]),
        scenario.goal.tolerance_m,
        scenario.time_limit_s,
        run.cfg.loop,
    )
    loop = _Loop(run.stack, RecordingIO(run.io, run.recorder), run.recorder, _paths(scenario, run), run.cfg)
    wall0 = _now()  # ... is reported as setup_s, apart from the run's wall_s and realtime_factor
    ending = _drive(loop, judge, _progress(progress, scenario))
    removed = _finish_recordings(run, ending, judge, out, rerun, summary, progress, files)
    moved = None
    if not ending.clean:  # no bag kept: an earlier complete run is moved aside, never mixed in
        moved = _move_earlier_run_aside(out)
        for k in ("mcap", "rrd"):
            files.pop(k, None)
    wall_s = _now() - wall0
    setup = {  # the MPC's one-time code generation + compile (or cached-library load) is part of setup_s
        "setup_s": float(wall0 - setup0),
        "mpc_codegen_s": float(run.stack.codegen_s),
        "mpc_compiled": bool(run.stack.codegen_compiled),
    }
    result = _result(scenario, judge, loop, residual, model_dir, ending.error, wall_s, files, setup)
    extras = getattr(run.io, "result_extras", None)  # optional RobotIO member: ros2edge.wallclock's, a replay's wire
    if callable(extras):
        result.update(extras())
    if moved is not None:
        result["previous_run"] = str(moved)
    if removed:
        result["removed"] = removed
    if summary and "mcap" in files:  # summary.png from the finished bag (nav.recording.summary)
        with _tty_wait("drawing summary.png", progress):
            _write_summary(out, run.params, result)
    _write_run_record(out, run.cfg, result)
    if ending.interrupted is not None:
        raise ending.interrupted
    if ending.raised is not None:
        raise ending.raised  # the failed run is on record; the caller still sees the error
    return result


def _set_up(
    scenario,
    out: Path,
    model_dir,
    residual: bool,
    rerun: bool,
    io: RobotIO | None,
    stack: Stack | None,
    recorder: Recorder | None,
    files: dict[str, str],
    setup0: float,
) -> _Setup:
    """The robot (default the twin), the config resolved against the model, the stack and the
    recorders. Interrupted here, the run is on record (no bag) and the robot closed; any other
    error closes the robot and propagates (bad input: nothing written)."""
    cfg: RunConfig | None = None
    try:
        if io is None:
            io = TwinIO(scenario.twin_config())
        params = getattr(io, "params", None)  # optional RobotIO member: the twin's and a replay's own
        if params is None:
            params = system_params(scenario.trailer, scenario.payload_kg)
        # n_f and dt_s are the model's: read from the checkpoint, or from a prebuilt stack (tests)
        n_f, dt_s = (None, None) if stack is None else (int(stack.n_f), float(stack.dt_s))
        cfg = resolve_config(scenario, Path(model_dir), residual, rerun, params, model_n_f=n_f, model_dt_s=dt_s)
        if stack is None:
            from training.compat import check_checkpoint_robot  # lazy: torch (training.checkpoint)

            check_checkpoint_robot(model_dir, params)  # a model made for another vehicle: refused
            stack = NavStack(params, cfg, str(model_dir), residual_on=residual)  # imports torch, CasADi
        out.mkdir(parents=True, exist_ok=True)
        own_recorder = recorder is None
        if recorder is None:
            recorder, rec_files = make_recorder(out, rerun, _run_info(scenario, residual, model_dir), params)
            files.update(rec_files)
        return _Setup(io, params, cfg, stack, recorder, own_recorder)
    except KeyboardInterrupt as exc:  # stopped while building the twin / stack: on record, no bag
        _close_quietly(io)
        if cfg is not None or out.is_dir():
            moved = _move_earlier_run_aside(out)
            message = as_interrupted(exc).message()
            result = _setup_result(scenario, residual, model_dir, message, _now() - setup0, files, moved)
            _write_run_record(out, cfg, result)
        raise
    except BaseException:
        _close_quietly(io)
        raise


def _run_info(scenario, residual: bool, model_dir) -> dict[str, Any]:
    """The bag's run info (scenario, trailer, payload, ...)."""
    return {
        "scenario": scenario.name,
        "trailer": scenario.trailer,
        "payload_kg": scenario.payload_kg,
        "friction": scenario.friction,
        "terrain": scenario.terrain,
        "seed": scenario.seed,
        "residual": bool(residual),
        "model_dir": str(model_dir),
        # start, goal and the TRUE static obstacles, for the recordings' ground-truth layer
        "scene": scene_info(scenario),
    }


def _paths(scenario, run: _Setup) -> PathManager:
    """The path manager towards the vehicle's goal pose (the trailer's goal moved forward), with the
    planner beside the loop: in a thread on a wall clock, in lock step otherwise."""
    goal_f = np.asarray(
        vehicle_pose_from_trailer_pose(np.array([scenario.goal.x, scenario.goal.y, scenario.goal.yaw]), run.params),
        dtype=float,
    )
    realtime = bool(getattr(run.io, "realtime", False))  # optional RobotIO member: a wall-clock robot's
    executor = make_planner_executor(run.stack, run.cfg.planner, realtime=realtime)
    return PathManager(
        run.cfg.loop, goal_f, run.stack.dt_s, executor, reverse_speed_m_s=run.cfg.planner.reverse_speed_m_s
    )


def _drive(loop: _Loop, judge: Judge, bar) -> _Ending:
    """Run the loop until the judge ends it; a lost robot, a crash or a signal is a judged failure.
    The robot is closed on the way out (its zero command first), then the planner thread."""
    ending = _Ending()
    try:
        try:
            loop.run(judge, bar)
        except RobotLost as exc:  # a live robot went silent (or sent bad data): a run outcome, not a crash
            ending.error = str(exc).splitlines()[0] if str(exc) else "robot lost"
            judge.fail(exc.failure_reason)  # robot_lost, or the input nav.io.validate.InputFault names
        except Exception as exc:  # a crash of the stack or the robot ends the run as a failure
            ending.error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            judge.fail("error")
            ending.raised = exc
    except KeyboardInterrupt as exc:  # Interrupted (SIGINT/SIGTERM): on record, then raised; no bag kept
        ending.interrupt(exc, judge)
    finally:
        try:
            loop.rio.close()  # first: a live robot gets its zero command before the recording is finished
            loop.paths.close()  # a planner thread still searching is waited for (bounded)
        except Exception as exc:  # noqa: BLE001 - keep the first error; report this one too
            ending.error = ending.error or f"robot close failed: {type(exc).__name__}: {exc}"
            if ending.clean:
                ending.raised = exc
                judge.fail("error")
    return ending


def _finish_recordings(
    run: _Setup,
    ending: _Ending,
    judge: Judge,
    out: Path,
    rerun: bool,
    summary: bool,
    progress: bool,
    files: dict[str, str],
) -> list[str]:
    """A judged run renames its bag into place and removes the earlier run's files it did not
    write again; an interrupted one keeps its bag so far as run.partial.mcap; a crashed one none.
    Returns the removed files."""
    recorder, removed = run.recorder, []
    try:
        if ending.clean:
            with _tty_wait("writing the recordings", progress):
                recorder.close()  # the judge ended the run: the bag is complete, rename it into place
            stale = (
                (("run.rrd",) if not rerun else ()) + (("summary.png",) if not summary else ()) + (PARTIAL_MCAP_NAME,)
            )
            for name in (n for n in stale if run.own_recorder and n in earlier_run_outputs(out)):
                (out / name).unlink(missing_ok=True)  # the earlier run's, not this run's (result.json says so)
                removed.append(str(out / name))
        elif ending.interrupted is not None and hasattr(recorder, "keep_partial"):  # optional Recorder member
            kept = recorder.keep_partial(out / PARTIAL_MCAP_NAME)  # the bag so far, never as run.mcap
            if kept is not None:
                files["partial_mcap"] = str(kept)
        else:
            _abort_recorder(recorder)
    except KeyboardInterrupt as exc:  # a signal while the bag was being finished: it was aborted
        _abort_recorder(recorder)
        ending.interrupt(exc, judge)
    return removed


def _tty_wait(what: str, progress: bool):
    """With progress on a terminal, a spinner while the run's files are finished (a second or two);
    in a log nothing (the summary follows)."""
    if not (progress and sys.stderr.isatty()):
        return contextlib.nullcontext()
    return Waiting(what, prefix="nav: ", after_s=1.0, force=True)


def _write_summary(out: Path, params, result: dict) -> None:
    """``summary.png`` beside the bag, named in ``outputs``; a failure to draw is a note in the result
    (``summary_error``), never a failed run."""
    from nav.recording.summary import SUMMARY_NAME, write_run_summary  # lazy: matplotlib

    try:
        result["outputs"]["summary"] = str(write_run_summary(out / "run.mcap", out / SUMMARY_NAME, params, result))
    except Exception as exc:  # noqa: BLE001 - the run and its bag stand without the picture
        result["summary_error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"


def _close_quietly(io) -> None:
    if io is not None:
        with contextlib.suppress(Exception):  # the original error is the one to report
            io.close()


def _abort_recorder(recorder) -> None:
    """Drop what a recorder was writing (its temp files); close it if it cannot abort."""
    abort = getattr(recorder, "abort", None)
    try:
        if abort is not None:
            abort()
        else:
            recorder.close()
    except Exception:  # noqa: BLE001 - aborting must not hide why the run stopped
        pass


def _move_earlier_run_aside(out: Path) -> Path | None:
    """If ``out`` holds an earlier complete run (a run.mcap), move its files intact into
    ``out/previous/`` (replacing an older one there) so they are never mixed with this run's
    record. Returns the folder, or None when there was nothing to keep."""
    if file_kind(out / "run.mcap") != "regular file" or file_kind(out / PREVIOUS_DIR) not in (None, "folder"):
        return None
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=f".{PREVIOUS_DIR}.", suffix=".tmp"))
    for name in RUN_FILES:
        if file_kind(out / name) == "regular file":
            os.replace(out / name, tmp / name)
    prev = out / PREVIOUS_DIR
    if prev.exists():
        shutil.rmtree(prev)
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; a plain folder has the usual mode
    os.replace(tmp, prev)
    return prev


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _write_run_record(out: Path, cfg: RunConfig | None, result: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if cfg is not None:
        write_json_atomic(out / CONFIG_NAME, cfg.to_dict())
    write_json_atomic(out / RESULT_NAME, result)  # last: result.json says the set is complete


def _setup_result(
    scenario, residual: bool, model_dir, error: str, wall_s: float, files: dict[str, str], moved: Path | None
) -> dict[str, Any]:
    """The record of a run interrupted before its first tick."""
    nan = float("nan")
    result: dict[str, Any] = {
        "scenario": scenario.name,
        "trailer": scenario.trailer,
        "payload_kg": float(scenario.payload_kg),
        "success": False,
        "collision": False,
        "jackknife": False,
        "min_clearance_m": None,
        "time_s": 0.0,
        "goal_error_m": nan,
        "path_length_m": 0.0,
        "mpc_ms": {"median": nan, "p99": nan, "max": nan},
        "residual_active_fraction": 0.0,
        "failure_reason": "interrupted",
        "error": error + " (during setup)",
        "residual": bool(residual),
        "model_dir": str(model_dir),
        "terrain": scenario.terrain,
        "ticks": 0,
        "wall_s": float(wall_s),
        "outputs": {k: v for k, v in files.items() if k in ("result", "config")},
    }
    if moved is not None:
        result["previous_run"] = str(moved)
    return order_result(result)


class _Loop:
    """The tick: observe -> perception -> residual -> (re)plan -> MPC -> command."""

    def __init__(self, stack: Stack, rio: RecordingIO, recorder: Recorder, paths: PathManager, cfg: RunConfig) -> None:
        self.stack, self.rio, self.recorder, self.paths, self.cfg = stack, rio, recorder, paths, cfg
        self.times = TickTimes()
        self.n_ticks = self.n_active = self.n_fallbacks = 0
        self.statuses: dict[str, int] = {}
        self.t_run_s = 0.0
        self.cmd_u = np.zeros(INPUT_DIM)
        self.commands: list[np.ndarray] = []  # every command sent (smoothness)
        self.n_yield = 0  # ticks whose reference waited for a crossing walker
        self.n_no_path = 0  # ticks without a path to track (braking; no MPC solve)
        self.hitch_reverse_max_rad = 0.0  # largest measured |hitch| on a reverse segment

    def run(self, judge: Judge, bar) -> None:
        n_f = int(self.stack.n_f)  # the stack's horizon record
        obs = self.rio.reset()
        t_start = obs.t_s
        # standing start: the history (eq. 7b-c) is the first state, the inputs zero
        x_hist: deque[np.ndarray] = deque([obs.state.copy()] * (n_f + 1), maxlen=n_f + 1)
        u_hist: deque[np.ndarray] = deque([np.zeros(INPUT_DIM)] * max(n_f, 1), maxlen=max(n_f, 1))
        while True:
            self.t_run_s = obs.t_s - t_start
            if judge.update(self.t_run_s, obs, self.rio.ground_truth()):
                return
            if judge.progressed:
                self.paths.note_progress()
            if self.paths.unreachable:
                judge.fail("no_path")
                return
            cmd_u, status = self.tick(obs, np.asarray(x_hist), np.asarray(u_hist)[len(u_hist) - n_f :])
            if self.paths.direction < 0:
                self.hitch_reverse_max_rad = max(self.hitch_reverse_max_rad, abs(float(obs.hitch_angle_rad)))
                if abs(float(obs.input_meas[IV])) >= self.cfg.loop.stop_speed_m_s:
                    judge.hold_stall(self.t_run_s)  # backing up along the plan is no stall, even away from the goal
            t0 = time.perf_counter()
            try:
                obs = self.rio.send(Command(t_s=obs.t_s, v_m_s=float(cmd_u[IV]), delta_rad=float(cmd_u[IDELTA])))
            except EOFError:  # a replayed log ran out (nav.io.ReplayFinished)
                judge.fail("end_of_log")
                return
            self.times.io.append((time.perf_counter() - t0) * 1e3)
            self.commands.append(cmd_u.copy())
            self.paths.work()  # a requested search runs here, outside the tick (lock-step robots)
            # history: the state measured now, the command applied from the previous one
            x_hist.append(obs.state.copy())
            u_hist.append(cmd_u.copy())
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"goal {judge.goal_error_m:5.1f} m  {status}")

    def tick(self, obs: Observation, x_hist: np.ndarray, u_hist: np.ndarray) -> tuple[np.ndarray, str]:
        stack, paths, times = self.stack, self.paths, self.times
        tick0 = time.perf_counter()
        state = obs.state
        circles = stack.perceive(obs.scan, state)  # fixed within this solve
        t_per = (time.perf_counter() - tick0) * 1e3

        t0 = time.perf_counter()
        stack.residual_update()  # eq. 5, 8: s_e, sigma_w, w for this solve
        t_res = (time.perf_counter() - t0) * 1e3

        movers = _movers(stack, circles)
        plan = paths.update(stack, obs, self.n_ticks, movers)  # delivers / requests; never searches here

        t0 = time.perf_counter()
        sol, ref = None, np.zeros((0, 3))
        if paths.tracker is not None:
            ref, speeds, x_ter = paths.reference(state, int(stack.N), movers, stack.params)
            # direction -1: a reverse segment (ref = the trailer's axle, nav.loop.planning)
            sol = stack.solve(x_hist, u_hist, ref, speeds, x_ter, circles, -1 if paths.direction < 0 else 1)
        t_mpc = (time.perf_counter() - t0) * 1e3

        if sol is not None and sol.ok:
            cmd_u, status = np.asarray(sol.u0, dtype=float).copy(), sol.status
        else:
            # safe fallback: brake, hold the steering; replan at the next opportunity
            cmd_u = np.array([0.0, self.cmd_u[IDELTA]])
            status = sol.status if sol is not None else "no_path"
            if sol is not None:
                self.n_fallbacks += 1
                paths.request_replan()
        if sol is not None:
            times.mpc.append(sol.solve_ms)
        else:
            self.n_no_path += 1
        self.cmd_u = cmd_u
        self.statuses[status] = self.statuses.get(status, 0) + 1
        self.n_yield += int(paths.yielding)
        stack.residual_observe(state, cmd_u)  # frame (x_t, u_t): u_t is applied from t on
        self.n_ticks += 1
        self.n_active += int(stack.s_e == 1)

        tick_ms = (time.perf_counter() - tick0) * 1e3
        times.perception.append(t_per)
        times.residual.append(t_res)
        if plan.planned and plan.plan_ms is not None:  # a delivered plan always carries its search time
            times.planner.append(plan.plan_ms)
        times.stack.append(t_per + t_res + t_mpc)
        times.tick.append(tick_ms)

        n_valid = int(stack.n_obstacles)
        self.recorder.plan(
            PlanInfo(
                t_s=obs.t_s,
                obstacles=np.asarray(circles)[:n_valid],
                ref_path=paths.tracker.poses if paths.tracker is not None else np.zeros((0, 3)),
                horizon=sol.horizon if sol is not None else np.zeros((0, STATE_DIM)),
                omega_pred=sol.omega_pred if sol is not None else np.zeros(0),
                s_e=float(stack.s_e),
                sigma_w=float(stack.sigma_w),
                solve_ms=float(sol.solve_ms) if sol is not None else 0.0,
                status=status,
                extra={
                    "ref_horizon": ref,
                    "replanned": plan.planned,
                    "grid": paths.map_for_recording(plan.grid, self.cfg.loop.record_map_margin_m)
                    if plan.planned
                    else None,
                    "timing_ms": {
                        "perception": t_per,
                        "residual": t_res,
                        "mpc": t_mpc,
                        "planner": plan.plan_ms or 0.0,
                        "tick": tick_ms,
                    },
                },
            )
        )
        return cmd_u, status


def _result(
    scenario,
    judge: Judge,
    loop: _Loop,
    residual: bool,
    model_dir,
    error: str,
    wall_s: float,
    files: dict[str, str],
    setup: dict[str, Any],
) -> dict[str, Any]:
    mpc = stats_ms(loop.times.mpc)
    t_end = loop.t_run_s
    result: dict[str, Any] = {
        "scenario": scenario.name,
        "trailer": scenario.trailer,
        "payload_kg": float(scenario.payload_kg),
        "success": bool(judge.success),
        "collision": bool(judge.collision),
        "jackknife": bool(judge.jackknife),
        "min_clearance_m": float(judge.min_clearance_m) if math.isfinite(judge.min_clearance_m) else None,
        "time_s": round(float(t_end), 6),
        "goal_error_m": float(judge.goal_error_m),
        "path_length_m": float(judge.travelled_m),
        "mpc_ms": {"median": mpc["median"], "p99": mpc["p99"], "max": mpc["max"]},
        "residual_active_fraction": float(loop.n_active / loop.n_ticks) if loop.n_ticks else 0.0,
        # extras
        "failure_reason": "" if judge.success else judge.reason,
        "error": error,
        "contacts": list(judge.contacts),  # ground-truth contacts that ended the run
        "residual": bool(residual),
        "model_dir": str(model_dir),
        "terrain": scenario.terrain,
        "ticks": loop.n_ticks,
        "plans": loop.paths.n_plans,
        "plan_failures_at_end": loop.paths.failures,
        "last_plan_failure": loop.paths.last_failure,
        "fallbacks": loop.n_fallbacks,
        "solver_status": loop.statuses,
        "trailer_path_length_m": float(judge.trailer_travelled_m),
        "planned_path_length_m": float(loop.paths.planned_length_m),  # first plan (whole course)
        "max_abs_hitch_rad": float(judge.hitch_max_rad),
        "timing_ms": loop.times.summary(),
        "smoothness": smoothness(np.asarray(loop.commands).reshape(-1, INPUT_DIM), loop.stack.dt_s),
        "yield_ticks": int(loop.n_yield),
        "ticks_without_path": int(loop.n_no_path),
        "straightening_manoeuvres": int(loop.paths.n_straighten),
        "back_off_manoeuvres": int(loop.paths.n_back_off),
        # reversing (rigid-axle trailers): rear-axle distance driven backwards (twin ground truth when
        # the robot has it), cusps driven, plans with a reverse segment, reverse segments dropped
        # because the hitch passed the planner's limit / because the train stood still on one
        "reverse_m": float(judge.reversed_m),
        "cusps": int(loop.paths.n_cusps),
        "reverse_plans": int(loop.paths.n_reverse_plans),
        "reverse_hitch_aborts": int(loop.paths.n_reverse_aborts),
        "reverse_stuck_aborts": int(loop.paths.n_reverse_stuck),
        "speed_command_min_m_s": float(min((float(u[IV]) for u in loop.commands), default=0.0)),
        "max_abs_hitch_reverse_rad": float(loop.hitch_reverse_max_rad),
        "planner": {
            "mode": type(loop.paths.executor).__name__,
            "requests_delivered": len(loop.paths.plan_ms),
            "expansions": [int(n) for n in loop.paths.expansions],
            "mover_aware_plans": int(loop.paths.n_mover_plans),
        },
        # the closed loop only: setup (robot, model, MPC codegen/compile, recorders) is reported apart
        "wall_s": float(wall_s),
        "realtime_factor": float(t_end / wall_s) if wall_s > 0 else None,
        **setup,
        "outputs": files,
    }
    return order_result(result)


def _movers(stack: Stack, circles: np.ndarray) -> np.ndarray:
    """(K, 5) [x, y, r, vx, vy] of the circles perception gave a velocity (moving obstacles)."""
    vel = np.asarray(stack.obstacle_velocities, dtype=float)
    c = np.asarray(circles, dtype=float)
    if vel.shape != (len(c), 2) or len(c) == 0:
        return np.zeros((0, 5))
    moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.0
    return np.hstack([c[moving], vel[moving]])


def smoothness(commands: np.ndarray, dt_s: float) -> dict[str, float]:
    """How smooth the commands were: per axis, the RMS and max of the command rate
    ``(u_t - u_{t-1}) / dt`` (speed: m/s^2, steering: rad/s) and the RMS of its change
    ``(u_t - 2 u_{t-1} + u_{t-2}) / dt^2`` (tick-to-tick chatter: m/s^3, rad/s^2), over every
    command sent, from the standing start (u_{-1} = 0). Lower is smoother. Across a cusp the speed
    command passes through 0 within the MPC's acceleration bound (the loop switches direction only
    at a standstill), so the figures stay those of one continuous, signed command."""
    u = np.vstack([np.zeros((1, INPUT_DIM)), np.asarray(commands, dtype=float).reshape(-1, INPUT_DIM)])
    out: dict[str, float] = {}
    for name, i, unit_1, unit_2 in (("v", IV, "m_s2", "m_s3"), ("delta", IDELTA, "rad_s", "rad_s2")):
        r = np.diff(u[:, i]) / dt_s
        a = np.diff(r) / dt_s
        out[f"{name}_rate_rms_{unit_1}"] = float(np.sqrt(np.mean(r**2))) if r.size else 0.0
        out[f"{name}_rate_max_{unit_1}"] = float(np.max(np.abs(r))) if r.size else 0.0
        out[f"{name}_rate_change_rms_{unit_2}"] = float(np.sqrt(np.mean(a**2))) if a.size else 0.0
    return out


def _progress(enabled: bool, scenario):
    """A tqdm bar on a terminal; otherwise (a log, a test, a service) a line every 10 s of run time."""
    if not enabled:
        return None
    if sys.stderr.isatty():
        from tqdm import tqdm  # lazy: a terminal's bar only

        return tqdm(total=int(round(scenario.time_limit_s * 10)), unit="tick", leave=False, file=sys.stderr)
    return _LineProgress(scenario.name)


class _LineProgress:
    """``nav: NAME: t = 10.0 s, goal 12.3 m, ok`` on stderr every ``every`` ticks (first at tick 1)."""

    def __init__(self, name: str, every: int = 100) -> None:
        self.name, self.every, self.n, self.text = name, every, 0, ""

    def update(self, n: int) -> None:
        self.n += n
        if self.n == 1 or self.n % self.every == 0:
            print(
                f"nav: {self.name}: tick {self.n}{', ' + self.text if self.text else ''}", file=sys.stderr, flush=True
            )

    def set_postfix_str(self, text: str) -> None:
        self.text = " ".join(text.split())
