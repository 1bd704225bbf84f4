"""The planner's cuts of the map round the train (HybridAStar.crop_for): they reach as far as the train's
covering circles do (nav.planner.lattice.train_reach_m), so a check on a cut reads as on the whole map.

Outside a cut counts as blocked (nav.planner.collision); a cut of a fixed width round the path read the long
trailers' circles behind the rear axle as blocked on an empty map, and the loop replanned every tick.
"""

from __future__ import annotations

import numpy as np
import pytest

from nav.perception.grid import OccupancyGrid
from nav.planner import HybridAStar
from twin.params import system_params

LONG = ("luggage_cart", "baggage_dolly")


def _empty() -> OccupancyGrid:
    return OccupancyGrid((-20.0, -20.0), 0.1, np.zeros((400, 600), dtype=bool))


@pytest.mark.parametrize("trailer", ("platform_trolley", *LONG))
def test_the_reach_holds_every_covering_circle(trailer):
    p = system_params(trailer)
    pl = HybridAStar(p)
    v, t = pl.vehicle, pl.trailer
    assert pl.reach_m >= max(abs(v.offsets_m)) + v.radius_m
    # the trailer straight behind: its rearmost circle's edge
    assert pl.reach_m >= p.l_fh_m + p.l_hr_m - min(t.offsets_m) + t.radius_m - 1e-12


@pytest.mark.parametrize("trailer", LONG)
def test_a_path_on_an_empty_map_is_not_blocked(trailer):
    """The trailer's circles reach ~2.3 m (cart) and ~3.7 m (dolly) behind the rear axle: more than the
    2 m the blocked check once cut round the path."""
    pl = HybridAStar(system_params(trailer))
    g = _empty()
    path = pl.plan(g, (0.0, 0.0, 0.0), (15.0, 3.0, 0.0), wall_budget_s=30.0)
    assert path is not None
    assert not any(pl.replan_needed(path, g, i) for i in range(0, len(path.poses), 10))


@pytest.mark.parametrize("trailer", LONG)
def test_straighten_on_an_empty_map_drives_its_whole_length(trailer):
    p = system_params(trailer)
    pl = HybridAStar(p)
    run = pl.straighten(_empty(), (0.0, 0.0, 0.0), 0.3)
    assert run is not None and run.length_m == pytest.approx(p.l_fh_m + p.l_pivot_m, abs=0.11)


@pytest.mark.parametrize("trailer", ("platform_trolley", *LONG))
def test_the_blocked_check_on_its_cut_is_the_whole_maps(trailer):
    """With boxes near the path, the cut gives the answer a check on the whole map gives, at every index."""
    pl = HybridAStar(system_params(trailer))
    g = _empty()
    path = pl.plan(g, (0.0, 0.0, 0.0), (15.0, 3.0, 0.0), wall_budget_s=30.0)
    assert path is not None
    rng = np.random.default_rng(3)
    whole = pl.checker  # on the uncut grid
    n_blocked = 0
    for _ in range(12):
        occ = np.zeros_like(g.occupied)
        for _ in range(4):
            i, j = int(rng.integers(0, 600)), int(rng.integers(150, 260))
            occ[j : j + 6, i : i + 6] = True
        gi = OccupancyGrid(g.origin_xy, g.resolution_m, occ)
        chk = whole(gi)
        for k in range(0, len(path.poses), 25):
            P, Z = path.poses[k:], path.trailer_yaw_rad[k:]
            bad = ~chk.vehicle_free(P[:, 0], P[:, 1], P[:, 2], 0.0)
            bad |= ~chk.trailer_free(P[:, 0], P[:, 1], P[:, 2], Z, 0.0)
            assert pl.replan_needed(path, gi, k) == bool(bad.any())
            n_blocked += int(bad.any())
    assert n_blocked > 0  # the boxes did block some of it


def _final_straight_m(path, yaw: float) -> float:
    """Length of the path's last run at the goal yaw (its straight lead-in)."""
    off = np.abs(path.poses[:, 2] - yaw) > 1e-6
    k = int(np.flatnonzero(off)[-1]) + 1 if off.any() else 0
    return float(np.sum(np.hypot(*np.diff(path.poses[k:, :2], axis=0).T)))


@pytest.mark.parametrize("start, lead_m", [((0.0, 0.0, 0.0), 0.9), ((5.0, -1.2, 0.3), 3.1)])
def test_an_obstacle_beside_the_goal_line_leaves_the_trailer_its_lead_in(start, lead_m):
    """ci_short's planter (1.2 x 0.6 m at (8.0, 1.6)) lies where the dolly's trailer would be, straight on the
    goal line, a pivot length (3.25 m lead-in) before the goal. From beside the planter the whole lead-in is
    kept (the trailer, arriving from below, passes it; checked exactly); from the start, where the trailer as
    the search brings it does not, the part a straight trailer keeps free (~1 m). Either way the trailer
    arrives aligned: once the lead-in was dropped, and the trailer arrived 15 deg swung out, its centre 0.6 m
    off its goal."""
    p = system_params("baggage_dolly")
    pl = HybridAStar(p)
    occ = np.zeros((400, 600), dtype=bool)
    occ[200 + 13 : 200 + 19, 200 + 74 : 200 + 86] = True  # x 7.4-8.6, y 1.3-1.9
    g = OccupancyGrid((-20.0, -20.0), 0.1, occ)
    trailer_goal = np.array([11.0, 0.8])
    goal = (trailer_goal[0] + p.l_fh_m + p.l_hr_m, trailer_goal[1], 0.0)
    path = pl.plan(g, start, goal, start_zeta_rad=0.0, wall_budget_s=30.0)
    assert path is not None
    assert _final_straight_m(path, 0.0) >= lead_m
    x, y, yaw = path.poses[-1]
    z = path.trailer_yaw_rad[-1]
    centre = np.array(
        [x - p.l_fh_m * np.cos(yaw) - p.l_hr_m * np.cos(z), y - p.l_fh_m * np.sin(yaw) - p.l_hr_m * np.sin(z)]
    )
    assert np.linalg.norm(centre - trailer_goal) <= pl.cfg.goal_tolerance_m
    assert not pl.replan_needed(path, g)
