"""The planner's lattice from the trailer's geometry (nav.planner.lattice), a long trailer planned
on the bench's maps, the hitch checked along the analytic expansion, the bench's maps passable by
construction, and the compiled core equal to the Python search with the hitch-angle key."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from test_planner import true_clearance
from test_planner_core import _pair, _same
from test_planner_reverse import hitch_along

from nav.perception import OccupancyGrid
from nav.planner import HybridAStar, PlannerConfig, native, trailer_goal_to_vehicle_goal
from nav.planner.lattice import lattice_for, steady_turn_radius_m
from nav.planner.trailer import theta_along_arc
from twin.params import system_params

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `benchmarks` is a top-level folder run from the repo root
    sys.path.insert(0, str(REPO))

from benchmarks.planner_bench import box_map, box_map_drawn, passable  # noqa: E402


@pytest.fixture(scope="module")
def trolley():
    return system_params("platform_trolley")


def long_variant(params, axle_m: float = 2.5):
    """The trolley with its tow bar lengthened so that the rigid axle is ``axle_m`` behind the hitch
    (footprint and axle moved back together), as a generated long variant of the MJCF reads."""
    d = axle_m - params.l_axle_m
    return dataclasses.replace(params, l_axle_m=axle_m, l_hr_m=params.l_hr_m + d)


def test_lattice_scales_with_the_trailer(trolley):
    cfg = PlannerConfig()
    lat = [lattice_for(long_variant(trolley, a), cfg) for a in (0.5, 1.22, 2.5)]
    r = [x.steady_radius_m for x in lat]
    m = [x.turn_margin_m for x in lat]
    assert r[0] < r[1] < r[2] and m[0] < m[1] < m[2]
    assert r[1] == pytest.approx(1.56, abs=0.01) and m[1] == pytest.approx(0.28, abs=0.01)
    assert r[2] == pytest.approx(3.05, abs=0.01) and m[2] == pytest.approx(0.64, abs=0.01)
    # R_ss is where the kinematic trailer settles at theta_max: driven long enough on that arc, the
    # hitch angle converges to the limit (from straight behind)
    p = long_variant(trolley, 2.5)
    th = theta_along_arc(0.0, 1.0 / r[2], np.array([40.0]), p.l_fh_m, p.l_pivot_m)
    assert th[0] == pytest.approx(lat[2].theta_max, abs=1e-3)
    assert steady_turn_radius_m(p, 0.0) == math.inf
    # the vehicle's own limits do not depend on the trailer
    assert len({x.kappa_towing for x in lat}) == 1
    # the closed set bins the hitch angle for a long pivot only (odd: straight behind is mid-bin)
    assert [x.hitch_bins for x in lat] == [1, 1, 3]
    assert lattice_for(system_params("luggage_cart"), cfg).hitch_bins == 1
    assert lattice_for(long_variant(trolley, 2.5), PlannerConfig(hitch_bins=1)).hitch_bins == 1


def test_shot_checks_the_hitch_along_it(trolley):
    """A Dubins shot is refused where it would jackknife the trailer: a quarter turn at the shot
    radius (1.14 m) then 1 m straight is fine for the trolley and swings a 2.5 m trailer beyond its
    limit (steady radius 3 m); a U-turn is too much for both."""
    grid = OccupancyGrid.empty((-10.0, -10.0), (20.0, 20.0), 0.1)
    pose = (0.0, 0.0, 0.0)
    for params, ok in ((trolley, True), (long_variant(trolley, 2.5), False)):
        pl = HybridAStar(params)
        chk = pl.checker(grid)
        r = pl.lattice.shot_radius_m
        q = 1.57  # a quarter turn, then 1 m straight
        target = np.array([r * math.sin(q) + math.cos(q), r * (1.0 - math.cos(q)) + math.sin(q), q])
        shot = pl._shot(chk, pose, 0.0, target, r, True, pl.theta_max())
        assert (shot is not None) == ok
        u_turn = np.array([0.0, 2.0 * r, math.pi])
        assert pl._shot(chk, pose, 0.0, u_turn, r, True, pl.theta_max()) is None
        if shot is not None:
            poses, zeta = shot[0], shot[1]
            assert np.abs(np.angle(np.exp(1j * (poses[:, 2] - zeta)))).max() <= pl.theta_max() + 1e-9
        # the vehicle alone has no hitch to refuse it
        assert pl._shot(chk, pose, 0.0, u_turn, r, False, pl.theta_max()) is not None


def test_long_trailer_plans_the_bench_maps(trolley):
    """The 2.5 m variant on bench maps (laid out for its own, wider passage): paths found, clear of
    the obstacles (independent check) and within the hitch limit (independent integration). On
    384^2 / 17 % seeds 0 and 2 the plain key (one hitch bin) exhausts the search space."""
    p = long_variant(trolley, 2.5)
    pl = HybridAStar(p)
    plain = HybridAStar(p, PlannerConfig(hitch_bins=1))
    for seed in (0, 2):
        grid, start, tgoal = box_map(384, 0.17, seed, p)
        assert plain.plan(grid, start, trailer_goal_to_vehicle_goal(tgoal, p), wall_budget_s=math.inf) is None
    for cells, cover, seed in ((384, 0.07, 0), (587, 0.17, 1), (384, 0.17, 0), (384, 0.17, 2)):
        grid, start, tgoal = box_map(cells, cover, seed, p)
        path = pl.plan(grid, start, trailer_goal_to_vehicle_goal(tgoal, p), wall_budget_s=math.inf)
        assert path is not None, (cells, cover, seed, pl.last_failure)
        dv, dt = true_clearance(grid, path, p)
        assert dv.min() > 0.0 and dt.min() > 0.0
        assert np.abs(hitch_along(path, p)).max() <= pl.theta_max() + 0.02


def test_bench_maps_are_passable_by_construction(trolley):
    # a wall across the arena with a gap: passable only when the gap leaves the turning train room
    def walled(gap_m: float) -> OccupancyGrid:
        g = OccupancyGrid.empty((0.0, 0.0), (20.0, 10.0), 0.1).with_border()
        lo = 5.0 - 0.5 * gap_m
        return g.with_boxes([[10.0, 0.5 * lo, 0.0, 0.4, lo], [10.0, 10.0 - 0.5 * lo, 0.0, 0.4, lo]])

    start, goal = np.array([3.0, 5.0, 0.0]), np.array([17.0, 5.0, 0.0])
    pl = HybridAStar(trolley)
    need = 2.0 * (max(pl.vehicle.radius_m, pl.trailer.radius_m) + 0.05 + pl.lattice.turn_margin_m)
    assert passable(walled(need + 0.3), start, goal, trolley)
    assert not passable(walled(need - 0.3), start, goal, trolley)
    assert not passable(walled(0.0), start, goal, trolley)
    # 384^2 / 17 % seed 12 has no such passage: it is drawn again, and the redraw is solved
    grid, start, tgoal, attempt = box_map_drawn(384, 0.17, 12, trolley)
    assert attempt > 0
    goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
    assert passable(grid, start, goal, trolley)
    assert pl.plan(grid, start, goal, wall_budget_s=math.inf) is not None, pl.last_failure
    # the first draw is the seed's own generator: maps that pass are the maps they always were
    assert box_map_drawn(384, 0.17, 0, trolley)[3] == 0


def test_core_matches_with_the_hitch_key_and_the_plain_heuristic(trolley):
    native.load()
    for cfg in (PlannerConfig(hitch_bins=3), PlannerConfig(narrow_passage_cost=0.0)):
        c, py = _pair(trolley, cfg)
        for cells, cover, seed in ((384, 0.17, 1), (587, 0.07, 2)):
            grid, start, tgoal = box_map(cells, cover, seed, trolley)
            goal = trailer_goal_to_vehicle_goal(tgoal, trolley)
            a = c.plan(grid, start, goal, wall_budget_s=math.inf)
            b = py.plan(grid, start, goal, wall_budget_s=math.inf)
            assert a is not None and c.last_core == "c" and py.last_core == "python"
            _same(a, b)
    with pytest.raises(ValueError, match="hitch_bins"):
        PlannerConfig(hitch_bins=0)
    with pytest.raises(ValueError, match="narrow_passage_cost"):
        PlannerConfig(narrow_passage_cost=-1.0)
