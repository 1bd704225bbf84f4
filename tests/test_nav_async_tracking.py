"""Planning beside the loop (lock-step delivery from the expansion count, thread executor), moving
obstacles tracked with a constant-velocity Kalman filter (static ones stay static), and the MPC's
per-stage predicted obstacle positions."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from mpc_standin import standin_mpc
from test_perception import lidar_pose, raycast, state_at
from test_planner_geometry import nav_test_params

from nav.loop.async_plan import LockstepPlanner, ThreadPlanner, make_planner_executor
from nav.loop.runner import smoothness
from nav.mpc import MPCConfig
from nav.mpc.reference import terminal_state
from nav.perception import Perception, PerceptionConfig
from nav.perception.perception import tracker_config
from nav.perception.tracking import ConstantVelocityTracker
from nav.planner import PlannerConfig
from twin.state import IV, IX, STATE_DIM


class _Path:
    def __init__(self, n_exp: int) -> None:
        self.poses = np.zeros((5, 3))
        self.expansions = n_exp


class _Stack:
    """Counts searches; the n-th search reports ``expansions[n]`` node expansions (the planning
    members of :class:`nav.loop.stack.Stack`)."""

    def __init__(self, expansions, release: threading.Event | None = None) -> None:
        self.expansions, self.release, self.calls = list(expansions), release, []
        self.last_plan_expansions = 0

    plan_failure = "none"
    plan_expansion_cap = None

    def plan(self, grid, pose, goal, zeta, wall_budget_s=None):
        self.calls.append(wall_budget_s)
        if self.release is not None:  # a long search: it ends when the test says so
            assert self.release.wait(timeout=60.0), "the test never released the search"
        n = self.expansions[len(self.calls) - 1]
        self.last_plan_expansions = max(n, 0)
        return _Path(n) if n >= 0 else None


def test_lockstep_delivery_tick_follows_the_expansion_count_not_the_clock():
    stack = _Stack([2500, 10, -1])
    ex = LockstepPlanner(stack, expansions_per_tick=1000)
    ex.submit(7, None, np.zeros(3), np.ones(3), 0.0)
    assert ex.busy and ex.poll(7) is None
    ex.work()  # between ticks
    assert stack.calls == [None]  # no wall-clock budget in lock step
    assert [ex.poll(t) is not None for t in (8, 9)] == [False, False]
    out = ex.poll(10)  # ceil(2500 / 1000) = 3 ticks after the request
    assert out is not None and out.deliver_tick == 10 and out.expansions == 2500 and not ex.busy
    ex.submit(11, None, np.zeros(3), np.ones(3), 0.0)
    ex.work()
    out = ex.poll(12)  # at least one tick, however small the search
    assert out is not None and out.path is not None
    ex.submit(12, None, np.zeros(3), np.ones(3), 0.0)
    ex.work()
    out = ex.poll(13)
    assert out is not None and out.path is None and out.failure == "none"


def test_thread_executor_keeps_the_loop_running_while_it_plans():
    release = threading.Event()
    stack = _Stack([100], release=release)
    ex = ThreadPlanner(stack, wall_budget_s=1.5)
    ex.submit(0, None, np.zeros(3), np.ones(3), 0.0)
    for tick in range(10):  # the caller goes on ticking while the search (blocked) runs
        assert ex.poll(tick) is None and ex.busy
    release.set()
    deadline = time.monotonic() + 60.0
    out = None
    while out is None:
        assert time.monotonic() < deadline, "the released search never delivered"
        out = ex.poll(10)
        time.sleep(0.01)
    assert out.path is not None and out.deliver_tick == 10 and not ex.busy
    assert stack.calls == [1.5]  # real time: the wall-clock net is passed


def test_executor_choice():
    assert isinstance(make_planner_executor(None, PlannerConfig(), realtime=False), LockstepPlanner)
    assert isinstance(make_planner_executor(None, PlannerConfig(), realtime=True), ThreadPlanner)
    assert isinstance(make_planner_executor(None, PlannerConfig(async_mode="thread"), realtime=False), ThreadPlanner)
    with pytest.raises(ValueError, match="async_mode"):
        PlannerConfig(async_mode="sometimes")


def _tracker() -> ConstantVelocityTracker:
    return ConstantVelocityTracker(tracker_config(PerceptionConfig(), 0.1))


def test_kalman_tracker_estimates_a_walker_and_keeps_a_noisy_static_obstacle_static():
    tr = _tracker()
    rng = np.random.default_rng(0)
    vel = None
    for k in range(30):
        walker = np.array([5.0, -3.0 + 0.9 * 0.1 * k]) + rng.normal(0, 0.03, 2)
        cone = np.array([2.0, 1.0]) + rng.normal(0, 0.03, 2)
        vel = tr.update(np.array([cone, walker]))
        if k < PerceptionConfig().track_confirm_hits - 1:
            assert np.all(vel == 0.0)  # not confirmed yet
    assert np.all(vel[0] == 0.0)  # the static cone reports exactly zero
    assert vel[1] == pytest.approx([0.0, 0.9], abs=0.25)
    assert len(tr.tracks) == 2


def test_perception_gives_a_crossing_walker_a_velocity_and_walls_none(params):
    """Through the whole perception pipeline (scan -> grid -> DBSCAN -> tracks)."""
    per = Perception(params, PerceptionConfig())
    s = state_at(0.0, 0.0, 0.0)
    wall = [((-2.0, 2.5), (12.0, 2.5))]
    for k in range(25):
        s[IX] = 0.05 * k  # the robot creeps forward, the wall's visible slices slide along
        walker = (6.0, -3.0 + 0.8 * 0.1 * k, 0.3)
        per.update(raycast(lidar_pose(s), circles=[walker], segments=wall, t_s=0.1 * k), s)
    n = per.n_valid
    vel = per.velocities[:n]
    circ = per._obstacles[:n]
    i = int(np.argmin(np.hypot(circ[:, 0] - walker[0], circ[:, 1] - walker[1])))
    assert vel[i] == pytest.approx([0.0, 0.8], abs=0.2)
    on_wall = np.abs(circ[:, 1] - 2.5) < 0.5
    assert on_wall.any() and np.all(vel[on_wall] == 0.0)


@pytest.fixture(scope="module")
def params():
    return nav_test_params()


def test_mpc_gets_each_obstacle_predicted_per_stage():
    mpc, w = standin_mpc(cfg=MPCConfig())
    N, M, dt = mpc.cfg.N, mpc.cfg.M, mpc.cfg.dt_s
    xi0 = np.zeros(mpc.layout.nx)
    ob = np.array([[3.0, -2.0, 0.3], [5.0, 1.0, 0.4]])
    v = np.array([[0.0, 1.0], [0.0, 0.0]])
    obs = mpc._obstacles(ob, xi0, v).reshape(3, N + 1, M)
    for k in (0, 1, N):
        np.testing.assert_allclose(obs[:, k, 0], [3.0, -2.0 + k * dt, 0.3])
        np.testing.assert_allclose(obs[:, k, 1], ob[1])  # static: the same position at every stage
    with pytest.raises(ValueError, match="obstacle_velocities"):
        mpc._obstacles(ob, xi0, np.zeros((3, 2)))


def test_mpc_yields_to_a_walker_about_to_cross():
    """A walker 1.5 m to the right of the line, crossing at 1 m/s towards it 2 m ahead: with its
    velocity the MPC's horizon keeps clear of where the walker will be; treated as fixed it drives on."""
    mpc, w = standin_mpc(cfg=MPCConfig())
    N = mpc.cfg.N
    dt = mpc.cfg.dt_s
    v0 = 0.8
    xh = np.zeros((mpc.cfg.n_f + 1, STATE_DIM))
    xh[:, IX] = v0 * dt * np.arange(-mpc.cfg.n_f, 1)
    uh = np.zeros((mpc.cfg.n_f, 2))
    uh[:, IV] = v0
    ref = np.stack([0.08 * np.arange(N + 1), np.zeros(N + 1)], axis=1)
    walker = np.array([[2.2, -1.5, 0.4]])
    vel = np.array([[0.0, 1.0]])
    runs = {}
    for name, vv in (("fixed", None), ("predicted", vel)):
        mpc.reset_warm_start()
        runs[name] = mpc.solve(
            xh, uh, ref, terminal_state(ref), walker, s_e=0.0, sigma_w=0.0, w_res=w, obstacle_velocities=vv
        )
    k = np.arange(N + 1)
    pos = walker[0, :2][None, :] + vel[0][None, :] * (k * dt)[:, None]
    gap = {n: np.min(np.hypot(r.x_pred[:, 0] - pos[:, 0], r.x_pred[:, 1] - pos[:, 1])) for n, r in runs.items()}
    assert runs["predicted"].ok
    assert gap["predicted"] > gap["fixed"] + 0.2  # it plans round (or waits for) the walker's future


def test_smoothness_definition():
    u = np.array([[0.1, 0.0], [0.2, 0.05], [0.2, -0.05]])
    s = smoothness(u, 0.1)
    rv = np.array([1.0, 1.0, 0.0])
    assert s["v_rate_rms_m_s2"] == pytest.approx(math.sqrt(np.mean(rv**2)))
    assert s["delta_rate_max_rad_s"] == pytest.approx(1.0)
    assert s["v_rate_change_rms_m_s3"] == pytest.approx(math.sqrt(np.mean(np.array([0.0, -10.0]) ** 2)))


def test_planner_recovers_from_a_hitch_angle_beyond_its_limit(params):
    """From theta = 1.15 rad (planner limit 0.8 x 1.3 = 1.04) the search plans on, the hitch never
    grows beyond where it started and comes back under the limit; a straightening run is free."""
    from nav.perception import OccupancyGrid
    from nav.planner import HybridAStar, trailer_goal_to_vehicle_goal
    from twin.state import hitch_angle

    planner = HybridAStar(params, PlannerConfig())
    grid = OccupancyGrid.empty((-5.0, -8.0), (25.0, 16.0), 0.1).with_border()
    theta0 = 1.15
    assert theta0 > planner.theta_max()
    goal = trailer_goal_to_vehicle_goal([12.0, 0.0, 0.0], params)
    path = planner.plan(grid, [0.0, 0.0, 0.0], goal, start_zeta_rad=-theta0)
    assert path is not None, planner.last_failure
    th = np.abs(hitch_angle(path.states))
    assert th[0] == pytest.approx(theta0) and th.max() <= theta0 + 1e-6
    assert th[-1] <= planner.theta_max()
    run = planner.straighten(grid, (0.0, 0.0, 0.0), -theta0)
    assert run is not None and run.length_m == pytest.approx(params.l_fh_m + params.l_pivot_m, abs=0.11)
    assert abs(hitch_angle(run.states[-1])) < theta0 * 0.6  # decays ~e^-1 over the pivot length
    walled = grid.with_boxes([[0.9, 0.0, 0.0, 0.2, 3.0]])  # a wall 0.9 m ahead: not even 0.3 m free
    assert planner.straighten(walled, (0.0, 0.0, 0.0), -theta0) is None
