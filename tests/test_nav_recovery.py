"""A way out for a long trailer: the planner's short reverse arc (``HybridAStar.back_off``) from a state with no
forward plan, which the loop drives after a failed search (nav.loop.planning)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from nav.config import LoopConfig
from nav.loop.planning import PathManager
from nav.perception.grid import OccupancyGrid
from nav.planner import HybridAStar
from nav.planner.trailer import dtheta_ds
from twin.params import system_params
from twin.state import IPSI, IX, IY, IZETA, STATE_DIM


def _corner() -> OccupancyGrid:
    """A 4 m service corridor turning 90 deg left (inner corner at (8, 2)), as scenarios/course_dolly_corner.toml."""
    res, ox, oy = 0.1, -6.0, -4.0
    occ = np.zeros((200, 200), dtype=bool)
    xs = ox + (np.arange(200) + 0.5) * res
    ys = oy + (np.arange(200) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)
    occ |= (Y >= 2.0) & (Y <= 2.2) & (X <= 8.0)  # inner wall, first leg
    occ |= (X >= 7.8) & (X <= 8.0) & (Y >= 2.0)  # inner wall, second leg
    occ |= (Y <= -2.0) & (Y >= -2.2)  # outer wall, first leg
    occ |= (X >= 12.0) & (X <= 12.2)  # outer wall, second leg
    return OccupancyGrid((ox, oy), res, occ)


# the baggage dolly stopped in the turn, its trailer swung in towards the inner corner (a closed-loop
# state of the corner course, error sources off, seed 2: no forward plan, ``no_path``)
STUCK = (10.233, 2.864, 1.606)
STUCK_ZETA = 0.698
GOAL = (10.0, 11.4, 1.5708)  # the vehicle's goal: the trailer centre at (10, 9) heading north


def test_the_dolly_stuck_at_the_inner_corner_backs_off_and_then_plans_forward():
    p = system_params("baggage_dolly", 40.0)
    pl = HybridAStar(p)
    g = _corner()
    assert pl.plan(g, STUCK, GOAL, start_zeta_rad=STUCK_ZETA, allow_reverse=False) is None  # no forward way
    path = pl.back_off(g, STUCK, STUCK_ZETA)
    assert path is not None and path.reverses and (path.direction < 0).all()
    assert 0.3 <= path.length_m <= 0.5 * p.l_pivot_m + 1e-9
    theta = path.poses[:, 2] - path.trailer_yaw_rad
    assert abs(theta[-1]) < abs(theta[0]) - 0.3  # the hitch came back
    # the trailer yaw is the kinematic trailer's, backing up (signed arc length), sample to sample
    h = path.spacing_m
    pred = theta[:-1] - h * dtheta_ds(theta[:-1], path.curvature_1_m[0], p.l_fh_m, p.l_pivot_m)  # ds = -h
    assert np.max(np.abs(pred - theta[1:])) < 5e-3  # Euler against the RK2 steps
    chk = pl.checker(g)
    P = path.poses
    assert chk.vehicle_free(P[:, 0], P[:, 1], P[:, 2], 0.0).all()
    assert chk.trailer_free(P[:, 0], P[:, 1], P[:, 2], path.trailer_yaw_rad, 0.0).all()
    after = pl.plan(g, tuple(P[-1]), GOAL, start_zeta_rad=float(path.trailer_yaw_rad[-1]), allow_reverse=False)
    assert after is not None  # from there the forward search finds its way round the corner


@pytest.mark.parametrize("trailer", ["flight_case"])
def test_a_castor_trailer_never_backs_off(trailer):
    p = system_params(trailer)
    assert p.l_axle_m is None
    assert HybridAStar(p).back_off(_corner(), STUCK, STUCK_ZETA) is None


def test_back_off_needs_room_behind():
    """Backed against a wall, there is no reverse arc to drive."""
    p = system_params("baggage_dolly", 40.0)
    res = 0.1
    occ = np.zeros((100, 100), dtype=bool)
    occ[:, 38:40] = True  # a wall across, x = 3.8-4.0, just behind the trailer's rear
    g = OccupancyGrid((0.0, -5.0), res, occ)
    start = (7.6, 0.0, 0.0)  # rear axle; the dolly's axle 3 m behind the hitch, its deck ends at ~4.1 m
    pl = HybridAStar(p)
    assert pl.back_off(OccupancyGrid((0.0, -5.0), res, np.zeros_like(occ)), start, -0.5) is not None  # no wall: room
    assert pl.back_off(g, start, -0.5) is None


class _Failed:
    """A planner executor whose one search ran (``expansions``) and found no path."""

    busy = False

    def __init__(self, expansions: int) -> None:
        self.out = SimpleNamespace(path=None, plan_ms=1.0, grid=None, expansions=expansions, failure="exhausted")

    def poll(self, tick):
        out, self.out = self.out, None
        return out

    def submit(self, *a, **k):
        pass

    def work(self):
        pass

    def close(self):
        pass


class _Stack:
    """The dolly stopped at the corridor's inner corner: the planner's back-off on the corner map."""

    params = system_params("baggage_dolly", 40.0)
    hitch_plan_limit_rad = 1.04

    def __init__(self) -> None:
        self.planner = HybridAStar(self.params)

    def grid(self):
        return _corner()

    def path_blocked(self, path, grid, from_index):
        return False

    def back_off(self, grid, pose, zeta):
        return self.planner.back_off(grid, pose, zeta)


def _obs(v: float):
    s = np.zeros(STATE_DIM)
    s[IX], s[IY], s[IPSI], s[IZETA] = STUCK[0], STUCK[1], STUCK[2], STUCK_ZETA
    return SimpleNamespace(state=s, input_meas=np.array([v, 0.0]), t_s=0.0)


@pytest.mark.parametrize(
    ("expansions", "v", "backs"),
    [(4, 0.0, True), (4, 0.1, True), (0, 0.0, False), (4, 0.5, False)],
    ids=["standing", "creeping", "no_search_ran", "still_driving"],
)
def test_a_failed_search_while_standing_backs_the_train_off(expansions, v, backs):
    pm = PathManager(LoopConfig(), np.array(GOAL), 0.1, _Failed(expansions))
    pm.update(_Stack(), _obs(v))
    assert pm.n_back_off == int(backs) and pm.failures == 1
    if backs:  # the reverse arc is the tracked segment, and a new plan follows it
        assert pm.direction == -1 and pm.replan_flag and pm.tracker.length_m >= 0.3
    else:
        assert pm.tracker is None
