"""The loop's side of reversing (nav.loop.planning.PathManager), without a twin: a plan with a cusp
is tracked one segment at a time; a reverse segment's reference is the trailer's axle along the
planned trailer yaw at the planner's reverse speed, ending (speed 0) at the cusp; the next segment
is taken only standing at the cusp; a hitch past the planner's limit while backing up drops the
reverse segment for a forward straightening run. The NavStack's residual pauses after reverse ticks.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from nav.config import LoopConfig
from nav.loop.planning import PathManager
from nav.planner.path import Path
from twin.params import system_params
from twin.state import IV, IX, IZETA, STATE_DIM

PARAMS = system_params("platform_trolley")
N = 30
DT = 0.1


def cusp_path() -> Path:
    """Back 3 m along -x from (5, 0) facing +x, then drive 4 m forward again (a cusp at x = 2)."""
    xr = np.linspace(5.0, 2.0, 31)
    xf = np.linspace(2.0, 6.0, 41)[1:]
    x = np.concatenate([xr, xf])
    poses = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    direction = np.concatenate([[-1], -np.ones(30), np.ones(40)])
    return Path(
        poses=poses,
        length_m=7.0,
        spacing_m=0.1,
        trailer_yaw_rad=np.zeros(len(x)),
        curvature_1_m=np.zeros(len(x)),
        expansions=10,
        plan_ms=1.0,
        trailer_aware=True,
        direction=direction,
    )


class OneShot:
    """A planner executor that delivers one path at the first poll, then nothing."""

    busy = False

    def __init__(self, path) -> None:
        self.out = SimpleNamespace(path=path, plan_ms=1.0, grid=None, expansions=10, failure="")
        self.submitted = 0

    def poll(self, tick):
        out, self.out = self.out, None
        return out

    def submit(self, *a, **k):
        self.submitted += 1

    def work(self):
        pass

    def close(self):
        pass


class Stack:
    params = PARAMS
    hitch_plan_limit_rad = 1.04

    def grid(self):
        return None

    def path_blocked(self, path, grid, from_index):
        return False

    def straighten(self, grid, pose, zeta):
        d = np.linspace(0.0, 1.5, 16)
        return np.stack([pose[0] + d * math.cos(pose[2]), pose[1] + d * math.sin(pose[2]), np.full(16, pose[2])], 1)


def obs(x: float, v: float, theta: float = 0.0, t: float = 0.0):
    s = np.zeros(STATE_DIM)
    s[IX], s[IZETA] = x, -theta
    return SimpleNamespace(state=s, input_meas=np.array([v, 0.0]), t_s=t)


@pytest.fixture
def pm():
    m = PathManager(LoopConfig(), np.array([6.0, 0.0, 0.0]), DT, OneShot(cusp_path()), reverse_speed_m_s=0.3)
    m.update(Stack(), obs(5.0, 0.0))
    return m


def test_reverse_segment_reference_is_the_trailer_axle_at_reverse_speed(pm):
    assert pm.direction == -1 and pm.segments == [(0, 30, -1), (30, 70, 1)] and pm.n_reverse_plans == 1
    assert pm.tracker.length_m == pytest.approx(3.0)  # the reverse segment only
    ref, speeds, x_ter = pm.reference(obs(5.0, 0.0).state, N, params=PARAMS)
    assert ref.shape == (N + 1, 3)
    back = PARAMS.l_fh_m + PARAMS.l_pivot_m
    # the axle leads, l_fh + l_pivot behind the rear axle (train straight, facing +x), moving to -x
    assert ref[0, 0] == pytest.approx(5.0 - back) and np.all(np.diff(ref[:, 0]) <= 1e-12)
    assert np.allclose(ref[:, 1], 0.0) and np.allclose(ref[:, 2], 0.0)  # zeta* = the planned trailer yaw
    assert speeds.max() == pytest.approx(0.3) and x_ter[IX] == pytest.approx(ref[-1, 0] + back)
    with pytest.raises(ValueError, match="params"):
        pm.reference(obs(5.0, 0.0).state, N)
    # near the cusp the reference ends on it, at speed 0
    pm.update(Stack(), obs(2.4, -0.2))
    ref, speeds, _ = pm.reference(obs(2.4, -0.2).state, N, params=PARAMS)
    assert speeds[-1] == 0.0 and ref[-1, 0] == pytest.approx(2.0 - back)


def test_next_segment_only_standing_at_the_cusp(pm):
    pm.update(Stack(), obs(2.1, -0.2))  # at the cusp but still backing: keep the reverse segment
    assert pm.direction == -1 and pm.n_cusps == 0
    pm.update(Stack(), obs(2.1, -0.01))  # stopped within cusp_tolerance_m: forward now
    assert pm.direction == 1 and pm.n_cusps == 1 and pm.seg_first == 30
    ref, speeds, _ = pm.reference(obs(2.1, 0.0).state, N, params=PARAMS)
    assert ref[0, 0] == pytest.approx(2.1) and np.all(np.diff(ref[:, 0]) >= 0.0)  # the rear axle, forward
    assert speeds.max() == pytest.approx(LoopConfig().cruise_speed_m_s)
    # the last segment is forward: it keeps the goal overrun
    assert pm.tracker.length_m == pytest.approx(4.0 + LoopConfig().goal_overrun_m)


def test_hitch_past_the_planner_limit_while_reversing_straightens_forward(pm):
    pm.update(Stack(), obs(4.0, -0.3, theta=0.9))  # inside the limit: keep going
    assert pm.direction == -1 and pm.n_reverse_aborts == 0
    pm.update(Stack(), obs(3.8, -0.3, theta=1.1))
    assert pm.n_reverse_aborts == 1 and pm.direction == 1 and pm.replan_flag
    assert pm.tracker.poses[-1, 0] > 3.8  # the straightening run, forward
    assert pm.n_straighten == 1


def test_residual_pauses_while_a_reverse_tick_is_in_its_window():
    from nav.loop.stack import NavStack

    st = NavStack.__new__(NavStack)  # only the residual gating, no model
    st._residual_window, st._since_reverse = 5, 5
    st._u_prev = np.zeros(2)
    st.latency_s = (0.0, 0.0, 0.0, 0.0)
    calls = []
    st.residual = SimpleNamespace(observe=lambda s, u: None, update=lambda: calls.append(1))
    st.residual_update()
    assert calls == [1]
    u = np.zeros(2)
    u[IV] = -0.2
    st.residual_observe(np.zeros(STATE_DIM), u)
    st.residual_update()
    assert calls == [1] and st.residual_paused
    for _ in range(5):
        st.residual_observe(np.zeros(STATE_DIM), np.array([0.3, 0.0]))
    st.residual_update()
    assert calls == [1, 1] and not st.residual_paused


def test_forward_plans_keep_one_segment():
    pm = PathManager(
        LoopConfig(),
        np.array([6.0, 0.0, 0.0]),
        DT,
        OneShot(np.stack([np.linspace(0, 6, 61), np.zeros(61), np.zeros(61)], 1)),
    )
    pm.update(Stack(), obs(0.0, 0.0))
    assert pm.direction == 1 and pm.segments == [(0, 60, 1)] and pm.n_reverse_plans == 0
    ref, _, _ = pm.reference(obs(0.0, 0.0).state, N)
    assert ref.shape == (N + 1, 3) and ref[0, 0] == 0.0 and ref[0, 2] == 0.0  # rear-axle poses


def test_standing_still_on_a_reverse_segment_straightens_forward(pm):
    lc = LoopConfig()
    n = int(round(lc.stop_replan_s / DT))
    for k in range(n - 2):  # the fixture's first update stood still too
        pm.update(Stack(), obs(4.5, 0.0, theta=0.4, t=0.1 * k))
    assert pm.direction == -1 and pm.n_reverse_stuck == 0
    pm.update(Stack(), obs(4.5, 0.0, theta=0.4, t=0.1 * n))
    assert pm.n_reverse_stuck == 1 and pm.direction == 1 and pm.n_straighten == 1 and pm.n_reverse_aborts == 0
