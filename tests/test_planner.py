"""Hybrid A*: collision-free (vehicle and kinematic trailer), curvature-limited, reaches the goal,
fails fast on enclosed goals, detects blocked paths; Dubins and trailer kinematics checked alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree
from test_planner_geometry import nav_test_params

from benchmarks.planner_bench import bench_course, run_astar_bench
from nav.perception import OccupancyGrid
from nav.planner import HybridAStar, PlannerConfig, trailer_goal_to_vehicle_goal
from nav.planner.dubins import dubins_length, dubins_length_scalar, dubins_path, dubins_path_scalar, sample_dubins
from nav.planner.trailer import PrimitiveThetaTable, dtheta_ds, theta_along_arc
from twin import geometry as g
from twin.state import hitch_angle


@pytest.fixture(scope="module")
def params():
    return nav_test_params()


@pytest.fixture(scope="module")
def planner(params):
    return HybridAStar(params)


def course_with_wall():
    """30 m x 12 m arena; a wall across the straight line with a gap near the top, and posts."""
    grid = OccupancyGrid.empty((0.0, 0.0), (30.0, 12.0), 0.1).with_border()
    grid = grid.with_boxes([[12.0, 4.0, 0.0, 0.4, 8.0]])  # wall from y=0 to y=8
    circles = np.array([[20.0, 6.0, 0.5], [22.0, 9.5, 0.4], [6.0, 6.5, 0.4]])
    return grid.with_circles(circles), circles


def true_clearance(grid: OccupancyGrid, path, params):
    """Independent check: distance from every covering circle to the nearest occupied cell *square*
    (cell centre distance minus half a diagonal), minus the circle's radius."""
    cx, cy = grid.cell_centres_xy()
    jj, ii = np.nonzero(grid.occupied)
    tree = cKDTree(np.stack([cx[ii], cy[jj]], axis=1))
    vc, rf, tc, rr = g.circle_centres(path.states, params)
    half_diag = grid.resolution_m / math.sqrt(2.0)
    dv = tree.query(vc.reshape(-1, 2))[0].reshape(vc.shape[:-1]) - half_diag - rf
    dt = tree.query(tc.reshape(-1, 2))[0].reshape(tc.shape[:-1]) - half_diag - rr
    return dv.min(axis=1), dt.min(axis=1)


def test_path_around_obstacles_is_collision_free(planner, params):
    grid, circles = course_with_wall()
    start = np.array([2.0, 3.0, 0.0])
    tgoal = np.array([26.0, 3.0, 0.0])
    goal = trailer_goal_to_vehicle_goal(tgoal, params)
    path = planner.plan(grid, start, goal)
    assert path is not None, planner.last_failure
    # must really have gone around the wall (through the gap above y = 8)
    at_wall = np.abs(path.poses[:, 0] - 12.0) < 0.3
    assert at_wall.any() and np.all(path.poses[at_wall, 1] > 8.0)
    dv, dt = true_clearance(grid, path, params)
    assert dv.min() >= 0.0, dv.min()
    assert dt.min() >= 0.0, dt.min()
    # and against the ground-truth discs, with the safety margin
    vc, rf, tc, rr = g.circle_centres(path.states, params)
    for cxy, r in ((vc, rf), (tc, rr)):
        d = np.linalg.norm(cxy[:, :, None, :] - circles[None, None, :, :2], axis=-1) - circles[:, 2] - r
        assert d.min() >= planner.cfg.safety_margin_m - 1e-6
    # the planner's own clearance agrees that it is a lower bound
    assert planner.path_clearance_m(path, grid).min() >= planner.cfg.safety_margin_m - 1e-9


def test_reaches_goal_respects_curvature_and_hitch(planner, params):
    grid, _ = course_with_wall()
    start = np.array([2.0, 3.0, 0.0])
    tgoal = np.array([26.0, 6.0, math.pi / 2])
    goal = trailer_goal_to_vehicle_goal(tgoal, params)
    path = planner.plan(grid, start, goal)
    assert path is not None, planner.last_failure
    np.testing.assert_allclose(path.poses[0], start, atol=1e-9)
    end = path.poses[-1]
    assert math.hypot(*(end[:2] - goal[:2])) < 0.05
    assert abs(math.remainder(end[2] - goal[2], 2 * math.pi)) < 0.05
    # trailer centre at its goal: the lead-in straightens the hitch
    st = path.states
    assert np.linalg.norm(g.trailer_xy(st[-1], params) - tgoal[:2]) < 0.3
    # spacing and curvature (discrete yaw change per metre), from the poses alone
    ds = np.hypot(*np.diff(path.poses[:, :2], axis=0).T)
    assert np.all(ds <= planner.cfg.path_spacing_m + 1e-6)
    kappa = np.abs(np.diff(path.poses[:, 2])) / ds
    assert kappa.max() <= planner.kappa_max(True) * 1.02
    assert planner.kappa_max(True) < math.tan(params.max_steer_rad) / params.wheelbase_m
    assert np.abs(hitch_angle(st)).max() <= planner.theta_max() + 1e-6
    assert abs(path.length_m - ds.sum()) < 1e-6


def test_trailer_yaw_matches_independent_integration(planner, params):
    grid, _ = course_with_wall()
    path = planner.plan(grid, [2.0, 3.0, 0.0], trailer_goal_to_vehicle_goal([26.0, 3.0, 0.0], params))
    assert path is not None
    # integrate dtheta/ds along the path's own curvature with small Euler steps
    p = path.poses
    ds = np.hypot(*np.diff(p[:, :2], axis=0).T)
    kappa = np.diff(p[:, 2]) / ds
    th = hitch_angle(path.states[0])
    ths = [th]
    for k in range(len(ds)):
        n = 10
        for _ in range(n):
            th += ds[k] / n * dtheta_ds(th, kappa[k], params.l_fh_m, params.l_pivot_m)  # the rigid axle: the pivot
        ths.append(th)
    assert np.max(np.abs(np.array(ths) - hitch_angle(path.states))) < 0.03


def test_vehicle_only_mode_uses_full_curvature(planner, params):
    grid = OccupancyGrid.empty((0.0, 0.0), (20.0, 20.0), 0.1).with_border()
    path = planner.plan(grid, [5.0, 5.0, 0.0], [5.0, 8.0, math.pi], trailer_aware=False)
    assert path is not None and path.trailer_yaw_rad is None
    kappa = np.abs(np.diff(path.poses[:, 2])) / np.hypot(*np.diff(path.poses[:, :2], axis=0).T)
    assert kappa.max() <= planner.kappa_max(False) * 1.02
    assert kappa.max() > planner.kappa_max(True)  # a U-turn this tight needs more than the towing limit


def test_enclosed_goal_returns_none_quickly(planner, params):
    grid = OccupancyGrid.empty((0.0, 0.0), (30.0, 12.0), 0.1).with_border()
    # a closed box around the goal
    grid = grid.with_boxes(
        [[22.0, 6.0, 0.0, 6.0, 0.3], [22.0, 9.0, 0.0, 6.0, 0.3], [19.0, 7.5, 0.0, 0.3, 3.3], [25.0, 7.5, 0.0, 0.3, 3.3]]
    )
    path = planner.plan(grid, [2.0, 3.0, 0.0], [22.0, 7.5, 0.0])
    assert path is None and "unreachable" in planner.last_failure
    assert planner.last_expansions == 0  # decided by the 2D heuristic before any search (how long: make bench)


def test_dead_end_needing_a_u_turn_hits_the_budget(params):
    """2D-reachable but not drivable forward: a dead-end slot whose goal faces the way in
    (forward-only: reversing switched off; tests/test_planner_reverse.py reverses)."""
    # an expansion budget, not a time budget, so the outcome does not depend on the machine's load
    cfg = PlannerConfig(max_expansions=1500, time_budget_s=600.0, reverse="off")
    pl = HybridAStar(params, cfg)
    grid = OccupancyGrid.empty((0.0, 0.0), (30.0, 12.0), 0.1).with_border()
    grid = grid.with_boxes([[22.0, 5.0, 0.0, 8.0, 0.3], [22.0, 7.0, 0.0, 8.0, 0.3], [26.0, 6.0, 0.0, 0.3, 2.3]])
    path = pl.plan(grid, [2.0, 6.0, 0.0], [22.0, 6.0, math.pi])
    assert path is None, "a forward-only train cannot turn around in a 1.7 m slot"
    assert pl.last_failure.startswith(("expansion budget", "search space exhausted")), pl.last_failure
    assert 0 < pl.last_expansions <= cfg.max_expansions


def test_goal_in_collision_and_bad_input(planner):
    grid, circles = course_with_wall()
    assert planner.plan(grid, [2.0, 3.0, 0.0], [20.0, 6.0, 0.0]) is None
    assert "goal" in planner.last_failure
    with pytest.raises(ValueError, match="start_pose"):
        planner.plan(grid, [2.0, float("nan"), 0.0], [26.0, 3.0, 0.0])


def test_replan_needed_detects_a_new_blockage(planner, params):
    grid = OccupancyGrid.empty((0.0, 0.0), (30.0, 12.0), 0.1).with_border()
    path = planner.plan(grid, [2.0, 6.0, 0.0], trailer_goal_to_vehicle_goal([26.0, 6.0, 0.0], params))
    assert path is not None
    assert not planner.replan_needed(path, grid)
    far = grid.with_circles([[15.0, 10.5, 0.3]])
    assert not planner.replan_needed(path, far)
    k = len(path) // 2
    blocked = grid.with_circles([[path.poses[k, 0], path.poses[k, 1], 0.3]])
    assert planner.replan_needed(path, blocked)
    # an obstacle only behind the current index no longer matters
    behind = grid.with_circles([[path.poses[5, 0], path.poses[5, 1], 0.2]])
    assert planner.replan_needed(path, behind)
    assert not planner.replan_needed(path, behind, from_index=len(path) // 2)
    # and the blocked grid yields a new path around the obstacle
    new = planner.plan(blocked, path.poses[0], path.poses[-1])
    assert new is not None and not planner.replan_needed(new, blocked)


def test_dubins_paths_end_at_the_goal():
    rng = np.random.default_rng(3)
    for _ in range(300):
        s = rng.uniform([-6, -6, -np.pi], [6, 6, np.pi])
        t = rng.uniform([-6, -6, -np.pi], [6, 6, np.pi])
        r = rng.uniform(0.5, 2.0)
        word, lengths = dubins_path(s, t, r)
        poses, kappa, arcs = sample_dubins(s, word, lengths, r, 0.1)
        assert np.hypot(*(poses[-1, :2] - t[:2])) < 1e-6
        assert abs(math.remainder(poses[-1, 2] - t[2], 2 * math.pi)) < 1e-6
        assert np.all(np.abs(kappa) <= 1.0 / r + 1e-12)
        L = dubins_length(s[None], t, r)[0]
        assert abs(L - lengths.sum()) < 1e-9 and abs(arcs[-1] - L) < 1e-9
        assert np.hypot(*(t[:2] - s[:2])) - 1e-9 <= L
        # the scalar version the search uses agrees
        w2, l2 = dubins_path_scalar(s, t, r)
        assert w2 == word and np.allclose(l2, lengths, atol=1e-9)
        assert abs(dubins_length_scalar(s, t, r) - L) < 1e-9


def test_trailer_kinematics(params):
    lf, lr = params.l_fh_m, params.l_hr_m
    # straight driving: closed form equals numerical integration, theta decays
    s = np.linspace(0.0, 3.0, 31)
    closed = theta_along_arc(0.6, 0.0, s, lf, lr)
    num = theta_along_arc(0.6, 1e-300, s, lf, lr)  # RK4 branch with ~zero curvature
    np.testing.assert_allclose(closed, num, atol=1e-6)
    assert abs(closed[-1]) < 0.6 * math.exp(-2.0)
    # turning left from straight: the off-axle hitch first swings the trailer right (theta grows)
    kappa = 1.0
    th = theta_along_arc(0.0, kappa, np.array([0.3, 10.0]), lf, lr)
    assert th[0] > 0.0
    # steady state: dtheta/ds = 0
    assert abs(dtheta_ds(th[1], kappa, lf, lr)) < 1e-3
    # table lookup equals direct integration
    kappas = np.array([-1.0, 0.0, 1.0])
    samples = np.array([0.2, 0.4, 0.8])
    table = PrimitiveThetaTable(kappas, samples, lf, lr)
    for th0 in (-0.7, 0.0, 0.33):
        direct = np.array([theta_along_arc(th0, k, samples, lf, lr) for k in kappas])
        np.testing.assert_allclose(table.lookup(th0), direct, atol=2e-4)


def test_bench_course_and_search_effort(params):
    grid, start, tgoal = bench_course(0)
    assert grid.shape == (200, 500)  # 50 m x 20 m at 0.1 m
    res = run_astar_bench(params, seeds=(0, 1), repeats=1)
    assert res["solved"] == 2
    # how long a plan takes (target median <= 100 ms) is `make bench`'s hybrid_astar_ms, not a test
    # on shared cores; the search effort is machine-independent, and a 10x regression fails here
    assert 0 < res["expansions"] <= 1000, res
    assert res["median"] > 0.0 and res["path_length_m"] > 45.0


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="n_steer"):
        PlannerConfig(n_steer=4)
    with pytest.raises(ValueError, match="heuristic_weight"):
        PlannerConfig(heuristic_weight=0.5)


def test_start_inside_the_margin_can_still_leave(planner, params):
    """After a fallback stop close to a post the planner must still find a way out."""
    grid = OccupancyGrid.empty((0.0, 0.0), (30.0, 12.0), 0.1).with_border()
    start = np.array([3.0, 6.0, 0.0])
    vc, rf, _, _ = g.circle_centres(g.state_from_vehicle_pose(start), params)
    # a post beside the front circle, 2 cm beyond its radius: inside the 5 cm safety margin
    post = np.array([vc[-1, 0], vc[-1, 1] + rf + 0.02 + 0.2 + grid.lookup_slack_m + 0.05, 0.2])
    grid = grid.with_circles([post])
    chk = planner.checker(grid)
    assert chk.vehicle_clearance(*start) < planner.cfg.safety_margin_m
    path = planner.plan(grid, start, trailer_goal_to_vehicle_goal([20.0, 6.0, 0.0], params))
    assert path is not None, planner.last_failure
    c = planner.path_clearance_m(path, grid)
    # never closer than it started (within half a cell of lookup quantisation)
    assert c.min() >= chk.vehicle_clearance(*start) - 0.5 * grid.resolution_m - 1e-9
    assert c[len(c) // 2 :].min() >= planner.cfg.safety_margin_m
