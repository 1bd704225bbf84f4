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
