"""The loop's own logic (nav.loop), fast: a kinematic stand-in robot and a stand-in stack.

Judging (success / time limit / unreachable / collision), the fallback on solver failure, the
result record (docs/architecture.md keys, atomic write) and the recorder hooks, without the twin or the MPC.
The real closed loop against the twin is tested in tests/test_closed_loop.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from stand_ins import stand_in_log_attrs, stand_in_params

from nav.io.types import Command, GroundTruth, Observation
from nav.loop import run_scenario
from nav.loop.reference import PathTracker, reference_speed, sample_reference, yaw_near
from nav.loop.result import RESULT_KEYS
from nav.loop.stack import SolveResult
from nav.planner import Path
from nav.scenario import parse_scenario
from twin.state import IOMEGA, IPSI, IX, IY, IZETA, hitch_angle

PARAMS = stand_in_params()


class KinematicIO:
    """Ackermann vehicle + one-axle trailer, exact kinematics, Euler at 1 ms (a RobotIO)."""

    def __init__(self, start=(0.0, 0.0, 0.0), obstacles=()):
        self.params = PARAMS
        self.x0 = np.array([start[0], start[1], start[2], start[2], 0.0])
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        self.closed = False

    def _obs(self) -> Observation:
        return Observation(
            t_s=self.t,
            state=self.x.copy(),
            input_meas=self.u.copy(),
            hitch_angle_rad=float(hitch_angle(self.x)),
            imu_yaw_rad=float(self.x[IZETA]),
            imu_yaw_rate_rad_s=float(self.x[IOMEGA]),
            scan=None,
        )

    def reset(self):
        self.x, self.u, self.t = self.x0.copy(), np.zeros(2), 0.0
        return self._obs()

    def observe(self):
        return self._obs()

    def send(self, cmd: Command):
        p, dt = self.params, 1e-3
        v, d = cmd.v_m_s, cmd.delta_rad
        for _ in range(100):
            x = self.x
            th = x[IPSI] - x[IZETA]
            w_psi = v * math.tan(d) / p.wheelbase_m
            w_zeta = (v * math.sin(th) - p.l_fh_m * w_psi * math.cos(th)) / p.l_hr_m
            x[IX] += dt * v * math.cos(x[IPSI])
            x[IY] += dt * v * math.sin(x[IPSI])
            x[IPSI] += dt * w_psi
            x[IZETA] += dt * w_zeta
            x[IOMEGA] = w_zeta
        self.t = round(self.t + 0.1, 9)
        self.u = np.array([v, d])
        return self._obs()

    def now_s(self):
        return self.t

    def ground_truth(self):
        from twin.geometry import circle_centres

        vc, rf, tc, rr = circle_centres(self.x, self.params)
        clear = math.inf
        for ox, oy, r in self.obstacles:
            for c, rad in ((vc, rf), (tc, rr)):
                clear = min(clear, float(np.min(np.linalg.norm(c - [ox, oy], axis=1)) - rad - r))
        return GroundTruth(
            t_s=self.t,
            state_true=self.x.copy(),
            collision=clear < 0.0,
            jackknife=abs(hitch_angle(self.x)) > self.params.hitch_limit_rad,
            min_clearance_m=clear if math.isfinite(clear) else 1e3,
        )

    def close(self):
        self.closed = True


class StandInStack:
    """Straight-line planner, pure-pursuit "MPC"; optionally failing solves or no path.
    A :class:`nav.loop.stack.Stack` (the members the loop uses), without perception."""

    n_f, N, dt_s = 3, 30, 0.1
    params = PARAMS
    codegen_s, codegen_compiled = 0.0, False
    n_obstacles = 0
    obstacle_velocities = np.zeros((0, 2))
    plan_expansion_cap = None

    def __init__(self, plan_ok=True, fail_ticks=(), speed=0.8):
        self.plan_ok, self.fail_ticks, self.speed = plan_ok, set(fail_ticks), speed
        self.tick = 0
        self.plans = 0
        self.s_e = 0
        self.sigma_w = 0.0
        self.hist_shapes = []
        self.plan_failure = ""
        self.last_plan_expansions = 0

    def perceive(self, scan, state):
        return np.zeros((0, 3))

    def grid(self):
        return None

    def plan(self, grid, start, goal, zeta, wall_budget_s=None, movers=None, start_speed_m_s=0.0):
        self.plans += 1
        if not self.plan_ok:
            self.plan_failure = "no path (stand-in)"
            return None
        n = max(int(np.hypot(goal[0] - start[0], goal[1] - start[1]) / 0.1), 2)
        s = np.linspace(0.0, 1.0, n)
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        poses = np.stack(
            [start[0] + s * (goal[0] - start[0]), start[1] + s * (goal[1] - start[1]), np.full(n, yaw)], axis=1
        )
        length = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
        return Path(poses, length, length / (n - 1), None, np.zeros(n), 0, 0.0, False)

    def path_blocked(self, poses, grid, from_index):
        return False

    def residual_update(self):
        self.s_e = int(self.tick % 2 == 0)

    def residual_observe(self, state, u):
        pass

    def solve(self, x_hist, u_hist, ref, speeds, x_ter, obstacles, direction=1):
        self.hist_shapes.append((x_hist.shape, u_hist.shape, ref.shape, x_ter.shape))
        self.tick += 1
        if self.tick in self.fail_ticks:
            return SolveResult(False, np.zeros(2), np.zeros((0, 5)), np.zeros(0), "infeasible", 1.0)
        x = x_hist[-1]
        tgt = ref[min(10, len(ref) - 1)]
        alpha = math.atan2(tgt[1] - x[IY], tgt[0] - x[IX]) - x[IPSI]
        ld = max(math.hypot(tgt[1] - x[IY], tgt[0] - x[IX]), 0.3)
        delta = float(np.clip(math.atan2(2 * PARAMS.wheelbase_m * math.sin(alpha), ld), -0.6, 0.6))
        v = float(min(self.speed, speeds[0] + 0.05)) if len(speeds) else 0.0
        return SolveResult(True, np.array([v, delta]), np.zeros((31, 5)), np.zeros(30), "ok", 2.0)


def _scenario(goal=(8.0, 0.0), time_limit=60.0, **kw):
    return parse_scenario(
        {
            "name": "unit",
            "trailer": "platform_trolley",
            "start": {"x": 0.0, "y": 0.0, "yaw": 0.0},
            "goal": {"x": goal[0], "y": goal[1], "tolerance_m": 0.4},
            "time_limit_s": time_limit,
            **kw,
        },
        "unit.toml",
    )


def test_reaches_goal_and_writes_design_result(tmp_path):
    rec = []

    class Rec:
        def observation(self, o):
            rec.append("obs")

        def command(self, c):
            rec.append("cmd")

        def plan(self, i):
            rec.append("plan")

        def close(self):
            rec.append("close")

    io = KinematicIO()
    stack = StandInStack()
    res = run_scenario(_scenario(), tmp_path, "unused", io=io, stack=stack, recorder=Rec())
    assert res["success"] and res["failure_reason"] == ""
    assert list(res)[: len(RESULT_KEYS)] == list(RESULT_KEYS)
    on_disk = json.loads((tmp_path / "result.json").read_text())
    assert on_disk["success"] is True and set(RESULT_KEYS) <= set(on_disk)
    assert set(on_disk["mpc_ms"]) == {"median", "p99", "max"}
    assert on_disk["goal_error_m"] <= 0.4
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["scenario"]["name"] == "unit" and cfg["loop"]["cruise_speed_m_s"] > 0
    # trailer centre started ~1.25 m behind the axle: 8 m + 1.25 m of travel, roughly
    assert 8.0 < res["path_length_m"] < 10.5
    assert 0.3 < res["residual_active_fraction"] < 0.7
    assert res["timing_ms"]["tick"]["n"] == res["ticks"] > 0
    assert rec[0] == "obs" and rec[-1] == "close" and rec.count("cmd") == res["ticks"]
    assert rec.count("plan") == res["ticks"] and rec.count("obs") == res["ticks"] + 1
    assert io.closed
    # MPC got the lifted history: n_f + 1 states, n_f inputs, N + 1 reference poses, x_ter (5,)
    assert stack.hist_shapes[0] == ((4, 5), (3, 2), (31, 3), (5,))
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary left behind


def test_time_limit_is_a_clean_failure(tmp_path):
    res = run_scenario(
        _scenario(goal=(30.0, 0.0), time_limit=5.0), tmp_path, "unused", io=KinematicIO(), stack=StandInStack()
    )
    assert not res["success"] and res["failure_reason"] == "time_limit"
    assert res["time_s"] == pytest.approx(5.0, abs=0.11)


def test_unreachable_goal_ends_as_no_path_not_a_hang(tmp_path):
    stack = StandInStack(plan_ok=False)
    res = run_scenario(_scenario(time_limit=100.0), tmp_path, "unused", io=KinematicIO(), stack=stack)
    assert not res["success"] and res["failure_reason"] == "no_path"
    assert res["time_s"] < 10.0  # max_plan_failures x replan interval, not the 100 s time limit
    assert res["path_length_m"] < 1e-6  # braked in place while no path exists


def test_solver_failure_brakes_holds_steering_and_replans(tmp_path):
    stack = StandInStack(fail_ticks=range(20, 26))
    cmds = []

    class Rec:
        def observation(self, o):
            pass

        def command(self, c):
            cmds.append(c)

        def plan(self, i):
            pass

        def close(self):
            pass

    res = run_scenario(_scenario(goal=(10.0, 2.0)), tmp_path, "unused", io=KinematicIO(), stack=stack, recorder=Rec())
    assert res["success"] and res["fallbacks"] == 6
    # the first plan is delivered one tick after it was requested (nav.loop.async_plan): tick 0
    # brakes without a path, so the stand-in's solve k (1-based) is command k
    assert cmds[0].v_m_s == 0.0
    for k in range(20, 26):  # the stand-in's solves 20..25 failed
        assert cmds[k].v_m_s == 0.0
        assert cmds[k].delta_rad == cmds[19].delta_rad  # steering held
    assert stack.plans >= 2  # replanned after the fallback
    assert res["solver_status"]["infeasible"] == 6


def test_collision_ends_the_run(tmp_path):
    io = KinematicIO(obstacles=[(5.0, 0.0, 0.3)])  # on the straight line, the stand-in ignores it
    res = run_scenario(_scenario(), tmp_path, "unused", io=io, stack=StandInStack())
    assert not res["success"] and res["collision"] and res["failure_reason"] == "collision"
    assert res["min_clearance_m"] < 0.0


def test_stack_error_is_recorded_then_raised(tmp_path):
    class Broken(StandInStack):
        def solve(self, *a, **kw):
            raise FloatingPointError("nan in the QP")

    with pytest.raises(FloatingPointError):
        run_scenario(_scenario(), tmp_path, "unused", io=KinematicIO(), stack=Broken())
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["failure_reason"] == "error" and "nan in the QP" in res["error"]
    assert res["success"] is False


def test_reference_sampling_ramps_and_stops_at_path_end():
    poses = np.stack([np.linspace(0, 10, 101), np.zeros(101), np.zeros(101)], axis=1)
    tr = PathTracker.from_poses(poses)
    s, d = tr.project(np.array([2.0, 0.3]))
    assert s == pytest.approx(2.0, abs=1e-9) and d == pytest.approx(0.3)
    ref, v = sample_reference(tr, 2.0, 30, 0.1, 0.8, 3.0, 0.15, v_now_m_s=0.0, accel_m_s2=0.5)
    assert ref.shape == (31, 3) and v.shape == (30,)
    assert np.all(np.diff(v[:16]) > 0) and v.max() <= 0.8 + 1e-12  # rises at <= accel from rest
    ref, v = sample_reference(tr, 9.7, 30, 0.1, 0.8, 3.0, 0.15, v_now_m_s=0.8)
    assert ref[-1, 0] == pytest.approx(10.0) and v[-1] == 0.0  # horizon bunches up on the goal
    assert reference_speed(5.0, 0.8, 3.0, 0.15) == 0.8
    assert reference_speed(1.5, 0.8, 3.0, 0.15) == pytest.approx(0.4)
    assert reference_speed(0.0, 0.8, 3.0, 0.15) == 0.0
    y = yaw_near(np.array([0.1, 0.2]), 2 * np.pi + 0.05)
    assert y[0] == pytest.approx(2 * np.pi + 0.1) and y[1] - y[0] == pytest.approx(0.1)


def test_stack_runs_against_a_replayed_log(tmp_path):
    """The same loop on nav.io.ReplayIO: open loop over a log, ends cleanly at its end."""
    from datagen.io import Dataset, Trajectory, write_dataset
    from nav.io import ReplayIO

    n = 25
    t = np.arange(n) * 0.1
    state = np.zeros((n, 5))
    state[:, IX] = 0.5 * t
    tr = Trajectory(
        id="straight",
        t=t,
        state=state,
        state_true=state,
        input=np.tile([0.5, 0.0], (n, 1)),
        input_meas=np.tile([0.5, 0.0], (n, 1)),
        attrs=stand_in_log_attrs(),
    )
    write_dataset(tmp_path / "log.h5", Dataset(dt_s=0.1, config={}, trajectories=[tr]))
    io = ReplayIO(tmp_path / "log.h5")
    io.params = PARAMS  # a log carries no parameter record of this test robot
    res = run_scenario(
        _scenario(goal=(30.0, 0.0)), tmp_path / "out", "unused", io=io, stack=StandInStack(), recorder=_NoRec()
    )
    assert res["failure_reason"] == "end_of_log" and not res["success"]
    assert len(io.sent) == n - 1 and res["ticks"] == n
    assert all(c.v_m_s > 0.0 for c in io.sent[1:])  # the stand-in stack drove towards the goal
    assert res["collision"] is False and res["min_clearance_m"] is None  # nothing to judge with


class _NoRec:
    def observation(self, o):
        pass

    def command(self, c):
        pass

    def plan(self, i):
        pass

    def close(self):
        pass


def test_one_time_setup_and_mpc_codegen_stay_out_of_wall_time_and_realtime_factor(tmp_path, monkeypatch):
    """A stack whose build (MPC code generation + compile) takes 100 s on the run's clock: wall_s
    and realtime_factor cover the loop only; the build is reported as setup_s / mpc_codegen_s."""
    from pathlib import Path

    from nav.loop import runner

    clock = {"t": 1000.0}

    def now():
        clock["t"] += 1e-4  # every reading of the clock costs 0.1 ms of "time"
        return clock["t"]

    class CompilingStack(StandInStack):
        def __init__(self, params, cfg, model_dir, residual_on=True):
            super().__init__()
            clock["t"] += 100.0  # the one-time MPC code generation and compile
            self.codegen_s, self.codegen_compiled = 100.0, True

    monkeypatch.setattr(runner, "_now", now)
    monkeypatch.setattr(runner, "NavStack", CompilingStack)  # the stack the runner builds
    model = Path(__file__).resolve().parents[1] / "models" / "nominal"
    import dataclasses

    io = KinematicIO()  # the robot the checkpoint was made for (training.compat checks it)
    spec = json.loads((model / "model.json").read_text())["spec"]
    io.params = dataclasses.replace(PARAMS, wheelbase_m=spec["wheelbase_m"])
    res = run_scenario(_scenario(), tmp_path, model, io=io, recorder=_NoRec())
    assert res["success"]
    assert res["setup_s"] >= 100.0 and res["mpc_codegen_s"] == 100.0 and res["mpc_compiled"] is True
    assert res["wall_s"] < 1.0  # the loop's clock readings only, not the 100 s build
    assert res["realtime_factor"] == pytest.approx(res["time_s"] / res["wall_s"])
    on_disk = json.loads((tmp_path / "result.json").read_text())
    assert on_disk["setup_s"] == res["setup_s"] and on_disk["wall_s"] == res["wall_s"]
