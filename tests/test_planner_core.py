"""The hybrid A*'s compiled search core (nav.planner.native) against the pure-Python search, its
oracle: the same paths on the bench's courses, and the fallback when the core cannot be built."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from test_planner_reverse import dead_end_bay

from nav.planner import HybridAStar, PlannerConfig, native, trailer_goal_to_vehicle_goal
from twin.params import system_params

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `benchmarks` is a top-level folder run from the repo root
    sys.path.insert(0, str(REPO))

from benchmarks.planner_bench import bench_course, box_map  # noqa: E402


@pytest.fixture(scope="module")
def trolley():
    return system_params("platform_trolley")


@pytest.fixture(scope="module")
def core():
    """The compiled core, built now: a machine without a compiler fails here, as the MPC's tests do
    (the planner itself falls back to the Python search: test_no_compiler_falls_back_with_one_line)."""
    native.load()


@pytest.fixture
def fresh_core(monkeypatch, tmp_path):
    """An empty cache and no loaded core; restored afterwards."""
    monkeypatch.setenv("TRAILER_TWIN_CACHE", str(tmp_path))
    saved = dict(native._STATE)
    native.reset()
    yield
    native._STATE.clear()
    native._STATE.update(saved)


def _pair(params, cfg=None):
    c, py = HybridAStar(params, cfg), HybridAStar(params, cfg)
    c.core, py.core = "c", "python"
    return c, py


def _same(a, b):
    assert (a is None) == (b is None)
    if a is None:
        return
    assert np.array_equal(a.poses, b.poses)
    assert (a.trailer_yaw_rad is None) == (b.trailer_yaw_rad is None)
    if a.trailer_yaw_rad is not None:
        assert np.array_equal(a.trailer_yaw_rad, b.trailer_yaw_rad)
    assert np.array_equal(a.direction, b.direction)
    assert a.expansions == b.expansions


def _courses(params):
    for seed in range(5):
        grid, start, tgoal = bench_course(seed)
        yield f"course{seed}", grid, start, tgoal
    for cells, cover in ((384, 0.17), (587, 0.17)):
        for seed in range(3):
            grid, start, tgoal = box_map(cells, cover, seed, params)
            yield f"box{cells}_{seed}", grid, start, tgoal


def test_core_plans_the_python_searchs_paths_on_the_bench_courses(trolley, core):
    c, py = _pair(trolley)
    for name, grid, start, tgoal in _courses(trolley):
        goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
        a = c.plan(grid, start, goal, wall_budget_s=math.inf)
        assert c.last_core == "c", name
        b = py.plan(grid, start, goal, wall_budget_s=math.inf)
        assert py.last_core == "python", name
        assert a is not None, (name, c.last_failure)
        _same(a, b)
        # the vehicle alone (trailer_aware=False) too
        _same(
            c.plan(grid, start, goal, trailer_aware=False, wall_budget_s=math.inf),
            py.plan(grid, start, goal, trailer_aware=False, wall_budget_s=math.inf),
        )


def test_core_matches_in_reverse_and_in_failure(trolley, core):
    c, py = _pair(trolley, PlannerConfig(time_budget_s=600.0))
    grid, start, goal = dead_end_bay(trolley)
    a = c.plan(grid, start, goal, start_zeta_rad=0.0)
    b = py.plan(grid, start, goal, start_zeta_rad=0.0)
    assert a is not None and a.reverses
    _same(a, b)
    # forward only: both spend the same search and fail for the same reason
    assert c.plan(grid, start, goal, start_zeta_rad=0.0, allow_reverse=False) is None
    assert py.plan(grid, start, goal, start_zeta_rad=0.0, allow_reverse=False) is None
    assert c.last_failure == py.last_failure and c.last_expansions == py.last_expansions
    # a small expansion budget runs out at the same count
    c, py = _pair(trolley, PlannerConfig(max_expansions=40, reverse="off"))
    grid, start, tgoal = box_map(587, 0.17, 3, trolley)
    goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
    assert c.plan(grid, start, goal) is None and py.plan(grid, start, goal) is None
    assert c.last_failure == py.last_failure == "expansion budget (40) spent"


def test_environment_variable_chooses_the_search(trolley, monkeypatch, core):
    grid, start, tgoal = bench_course(1)
    goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
    pl = HybridAStar(trolley)
    monkeypatch.setenv(native.ENV, "python")
    a = pl.plan(grid, start, goal)
    assert pl.last_core == "python"
    monkeypatch.setenv(native.ENV, "c")
    b = pl.plan(grid, start, goal)
    assert pl.last_core == "c"
    _same(b, a)
    monkeypatch.setenv(native.ENV, "numba")
    with pytest.raises(ValueError, match="TRAILER_TWIN_PLANNER must be one of auto, c, python"):
        pl.plan(grid, start, goal)


@pytest.mark.parametrize("cc", ["/nonexistent/cc", "false"])
def test_no_compiler_falls_back_with_one_line(trolley, monkeypatch, capsys, fresh_core, cc):
    monkeypatch.setenv("CC", cc)
    monkeypatch.delenv(native.ENV, raising=False)
    grid, start, tgoal = bench_course(2)
    goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
    pl = HybridAStar(trolley)
    path = pl.plan(grid, start, goal)
    assert path is not None and pl.last_core == "python"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("nav.planner: compiled search core unavailable (planner search core compilation failed")
    assert "using the Python search" in err[0] and "TRAILER_TWIN_PLANNER=python" in err[0]
    pl.plan(grid, start, goal)
    assert capsys.readouterr().err == ""  # said once per process
    # asked for explicitly, the core's absence is an error of one line
    monkeypatch.setenv(native.ENV, "c")
    with pytest.raises(RuntimeError) as exc:
        pl.plan(grid, start, goal)
    assert "\n" not in str(exc.value) and "compiled search core unavailable" in str(exc.value)


def test_map_set_up_is_made_once_per_map_and_never_served_stale(trolley):
    grid, start, tgoal = bench_course(3)
    goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
    pl = HybridAStar(trolley)
    a = pl.plan(grid, start, goal)
    ((chk, heuristics),) = pl._maps.values()
    b = pl.plan(grid, start, goal)  # a replan on the same map: the same distance transform and heuristic
    assert len(pl._maps) == 1 and next(iter(pl._maps.values()))[0] is chk and len(heuristics) == 1
    _same(a, b)
    # the same map with a box on the planned path: a new entry, and the plan a fresh planner makes
    mid = a.poses[len(a.poses) // 2]
    blocked = grid.with_boxes([[mid[0], mid[1], 0.0, 1.0, 1.0]])
    c = pl.plan(blocked, start, goal)
    assert len(pl._maps) == 2
    _same(c, HybridAStar(trolley).plan(blocked, start, goal))
    assert c is not None and not np.array_equal(c.poses, a.poses)


def test_core_matches_around_walkers(trolley, core):
    """The walker-aware search (time-aware checks against each walker's prediction) in both cores."""
    from nav.perception import OccupancyGrid

    grid = OccupancyGrid.empty((0.0, 0.0), (30.0, 20.0), 0.1).with_border()
    start, goal = [2.0, 10.0, 0.0], trailer_goal_to_vehicle_goal([26.0, 10.0, 0.0], trolley)
    cases = [
        np.array([[7.0, 14.5, 0.25, 0.0, -0.9]]),  # crossing, timed to meet the train
        np.array([[7.0, 5.5, 0.25, 0.0, 0.9], [15.0, 14.0, 0.3, 0.1, -0.8]]),
        np.array([[12.0, 10.0, 0.3, -0.6, 0.05]]),  # head-on
    ]
    c, py = _pair(trolley)
    for w in cases:
        for speed, v0 in ((0.8, 0.0), (0.5, 0.4)):
            kw = dict(start_zeta_rad=0.0, movers=w, speed_m_s=speed, start_speed_m_s=v0, wall_budget_s=math.inf)
            a, b = c.plan(grid, start, goal, **kw), py.plan(grid, start, goal, **kw)
            assert c.last_core == "c" and py.last_core == "python"
            _same(a, b)
            assert a is not None and a.n_movers == b.n_movers
    # in a box map, with reverse allowed and a walker near the goal
    grid, start, tgoal = box_map(384, 0.17, 1, trolley)
    goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
    w = np.array([[goal[0] - 3.0, goal[1] + 1.0, 0.3, 0.2, -0.3]])
    kw = dict(movers=w, speed_m_s=0.8, wall_budget_s=math.inf)
    _same(c.plan(grid, start, goal, **kw), py.plan(grid, start, goal, **kw))
