"""The MPC on a reverse segment (``solve(direction=-1)``): speed bound [-v_max_reverse, 0], the omega
row of the prediction from the kinematic rigid-axle trailer, and closed-loop tracking of a straight
reverse line against an independently integrated kinematic trailer (pivot at the MJCF's axle) whose
hitch angle, left alone, grows (jackknife).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from mpc_oracle import checked_solve
from mpc_standin import standin_mpc

from nav.mpc import MPCConfig
from twin.state import IDELTA, IOMEGA, IPSI, IV, IX, IY, IZETA, STATE_DIM


@pytest.fixture(autouse=True)
def _numpy_oracle(monkeypatch):
    """Every compiled-glue solve of these tests is repeated by the numpy path and compared (mpc_oracle)."""
    checked_solve(monkeypatch)


N = MPCConfig().N
N_F = MPCConfig().n_f
DT = MPCConfig().dt_s


@pytest.fixture(scope="module")
def mpc_w():
    return standin_mpc(cfg=MPCConfig())


def kinematic_trailer_step(x: np.ndarray, u: np.ndarray, p, dt: float, n_sub: int = 20) -> np.ndarray:
    """The rigid-axle trailer (no side slip at its axle, l_pivot behind the hitch), the Ackermann
    vehicle, RK4 over ``n_sub`` substeps with u held: an integrator independent of the MPC's model."""
    v, delta = float(u[IV]), float(u[IDELTA])
    w_psi = v * math.tan(delta) / p.wheelbase_m

    def f(s):
        th = s[IPSI] - s[IZETA]
        d = np.zeros(STATE_DIM)
        d[IX], d[IY], d[IPSI] = v * math.cos(s[IPSI]), v * math.sin(s[IPSI]), w_psi
        d[IZETA] = (v * math.sin(th) - p.l_fh_m * w_psi * math.cos(th)) / p.l_pivot_m
        return d

    s = np.asarray(x, dtype=float).copy()
    h = dt / n_sub
    for _ in range(n_sub):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
    s[IOMEGA] = f(s)[IZETA]
    return s


def _reverse_ref(params, x_axle: float, v: float = 0.3) -> np.ndarray:
    """A reverse segment's reference on the line y = 0, the train facing +x and backing towards -x:
    N + 1 points of the trailer's axle (it leads), spaced v dt, and the trailer yaw zeta* = 0."""
    x = x_axle - params.l_fh_m - params.l_pivot_m - v * DT * np.arange(N + 1)
    return np.stack([x, np.zeros(N + 1), np.zeros(N + 1)], axis=1)


def _x_ter(params, ref: np.ndarray) -> np.ndarray:
    """The rear-axle state at the horizon's end, train straight."""
    x = np.zeros(STATE_DIM)
    x[IX] = ref[-1, 0] + params.l_fh_m + params.l_pivot_m
    return x


def test_reverse_prediction_is_the_kinematic_trailer_and_speed_is_negative(mpc_w):
    mpc, w = mpc_w
    mpc.reset_warm_start()
    p = mpc.params
    xh = np.zeros((N_F + 1, STATE_DIM))
    xh[:, IZETA] = -0.1  # hitch angle 0.1 rad
    uh = np.zeros((N_F, 2))
    ref = _reverse_ref(p, 0.0)
    sol = mpc.solve(xh, uh, ref, _x_ter(p, ref), None, s_e=1.0, w_res=w, direction=-1)
    assert sol.ok, sol.status
    assert np.all(sol.u_pred[:, IV] <= 1e-9) and np.all(sol.u_pred[:, IV] >= -mpc.v_rev_max_m_s - 1e-9)
    assert sol.u_pred[:, IV].min() < -0.1  # it does back up
    # x_pred is the rollout of the kinematic omega row (whatever the learned MLPs would say)
    xi, u, lam, ws, kin = (
        ca.SX.sym("xi", mpc.layout.nx),
        ca.SX.sym("u", 2),
        ca.SX.sym("l"),
        ca.SX.sym("w", mpc.n_w),
        ca.SX.sym("k"),
    )
    step = ca.Function("s", [xi, u, lam, ws, kin], [mpc.model.step(xi, u, lam, ws, kin)])
    x = mpc.layout.lift(xh, uh)
    for k in range(N):
        np.testing.assert_allclose(sol.x_pred[k], x[:STATE_DIM], atol=1e-9)
        x_learned = np.asarray(step(x, sol.u_pred[k], 1.0, w, 0.0)).ravel()
        x = np.asarray(step(x, sol.u_pred[k], 1.0, w, 1.0)).ravel()
        th = x[IPSI] - x[IZETA]
        w_psi = sol.u_pred[k, IV] * math.tan(sol.u_pred[k, IDELTA]) / p.wheelbase_m
        kin_om = (sol.u_pred[k, IV] * math.sin(th) - p.l_fh_m * w_psi * math.cos(th)) / p.l_pivot_m
        assert x[IOMEGA] == pytest.approx(kin_om, abs=1e-12)
        assert np.allclose(x[:IOMEGA], x_learned[:IOMEGA])  # the Ackermann rows are the same
    # forward solves are untouched by the new row: direction 1 is the learned model
    mpc.reset_warm_start()
    fwd_ref = np.stack([0.6 * DT * np.arange(N + 1), np.zeros(N + 1)], axis=1)
    fwd = mpc.solve(xh, uh, fwd_ref, np.zeros(STATE_DIM), None, s_e=1.0, w_res=w)
    assert fwd.ok and np.all(fwd.u_pred[:, IV] >= -1e-9)
    with pytest.raises(ValueError, match="direction"):
        mpc.solve(xh, uh, ref, _x_ter(p, ref), None, w_res=w, direction=0)


def test_reverse_switch_from_forward_speed_is_feasible(mpc_w):
    """At a cusp the applied speed may still be forward: the reverse bound is reached at the
    acceleration limit (no infeasible QP, no fallback)."""
    mpc, w = mpc_w
    mpc.reset_warm_start()
    xh = np.zeros((N_F + 1, STATE_DIM))
    uh = np.zeros((N_F, 2))
    uh[:, IV] = 0.3
    ref = _reverse_ref(mpc.params, 0.0)
    sol = mpc.solve(xh, uh, ref, _x_ter(mpc.params, ref), None, w_res=w, direction=-1)
    assert sol.ok and not sol.fallback, sol.status
    v = np.concatenate([[0.3], sol.u_pred[:, IV]])
    assert np.all(np.abs(np.diff(v)) <= mpc.rate[IV] + 1e-6)
    assert v[-1] < 0.0


def _back_along_the_line(mpc, w, x0: np.ndarray, steps: int, **solve_kw):
    """``steps`` reverse solves along the line y = 0 from ``x0`` (history: x0 held, inputs zero), the plant the
    MPC's kinematic trailer: the states ``(steps + 1, STATE_DIM)`` from x0 on and each tick's solution."""
    p = mpc.params
    mpc.reset_warm_start()
    xs = [x0.copy() for _ in range(N_F + 1)]
    us = [np.zeros(2) for _ in range(N_F)]
    sols = []
    for _ in range(steps):
        ref = _reverse_ref(p, float(xs[-1][IX]))
        sol = mpc.solve(
            np.array(xs[-(N_F + 1) :]),
            np.array(us[-N_F:]),
            ref,
            _x_ter(p, ref),
            None,
            w_res=w,
            direction=-1,
            **solve_kw,
        )
        sols.append(sol)
        xs.append(kinematic_trailer_step(xs[-1], sol.u0, p, DT))
        us.append(sol.u0.copy())
    return np.array(xs[N_F:]), sols


def _axle_y(X: np.ndarray, p) -> np.ndarray:
    """The trailer axle's offset from the line y = 0."""
    return X[:, IY] - p.l_fh_m * np.sin(X[:, IPSI]) - p.l_pivot_m * np.sin(X[:, IZETA])


@pytest.mark.parametrize("theta0", [0.15, -0.3])
def test_tracks_a_straight_reverse_line_and_keeps_the_hitch_bounded(mpc_w, theta0):
    """Rear axle on the line, trailer swung out by theta0 (its axle l_pivot sin(theta0) off the line)."""
    mpc, w = mpc_w
    p = mpc.params
    x0 = np.zeros(STATE_DIM)
    x0[IZETA] = -theta0
    # left alone (straight back, no steering), the hitch angle runs away
    free = x0.copy()
    for _ in range(100):
        free = kinematic_trailer_step(free, np.array([-0.3, 0.0]), p, DT)
    assert abs(free[IPSI] - free[IZETA]) > 2.0 * abs(theta0)
    X, sols = _back_along_the_line(mpc, w, x0, 150, s_e=0.0)  # 15 s at about 0.3 m/s: some 4.5 m backwards
    for sol in sols:
        assert sol.ok, sol.status
        assert -mpc.v_rev_max_m_s - 1e-9 <= sol.u0[IV] <= 1e-9
    hitch = np.abs(X[:, IPSI] - X[:, IZETA])
    axle_y = _axle_y(X, p)
    assert hitch.max() < 2.5 * abs(theta0) + 0.1 < mpc.hitch_max_rad  # held, far from the bound
    assert hitch[-20:].max() < 0.1  # straightened out
    assert abs(axle_y[-20:]).max() < 0.1 < abs(axle_y[0])  # the trailer's axle is back on the line
    assert X[-1, IX] < -3.5  # and it went back


def test_a_tighter_reverse_hitch_bound_holds_in_closed_loop(mpc_w):
    """``solve(hitch_max_rad=...)`` tightens 7f (the loop passes the planner's reverse limit on a
    reverse segment): from a hitch of 0.3 rad, which peaks at ~0.7 rad under the default bound while
    the MPC swings the trailer back onto the line, a 0.45 rad bound holds and the line is still reached."""
    mpc, w = mpc_w
    p = mpc.params
    x0 = np.zeros(STATE_DIM)
    x0[IZETA] = 0.3

    def run(bound):
        X, sols = _back_along_the_line(mpc, w, x0, 200, hitch_max_rad=bound)  # 20 s: the tighter bound is slower
        for sol in sols:
            assert sol.ok, sol.status
            assert bound is None or sol.max_abs_hitch_rad <= bound + 0.01  # RTI: one linearisation per solve
        return np.abs(X[:, IPSI] - X[:, IZETA]), X

    free, _ = run(None)
    assert free.max() > 0.55
    held, X = run(0.45)
    assert held.max() <= 0.45 + 0.01  # the plant is the model here: only RTI's linearisation error
    axle_y = _axle_y(X, p)
    assert held[-20:].max() < 0.1 and abs(axle_y[-20:]).max() < 0.1 and X[-1, IX] < -3.5


def test_reverse_solves_scale_only_the_obstacle_cost():
    """``MPCConfig.obstacle_cost_reverse_scale`` multiplies l_o's weights (lambda_f, lambda_r) and nothing else
    on a reverse solve's weight vector: the MPC had crept back at 0.04-0.1 m/s beside a wall with l_o at full
    weight (docs/navigation.md "Reversing")."""
    from nav.mpc.ocp import LAMBDAS, WEIGHT_FIELDS, weight_vector

    cfg = MPCConfig()
    fwd, rev = weight_vector(cfg, 2e-3), weight_vector(cfg, 2e-3, cfg.obstacle_cost_reverse_scale)
    i = 0
    for name, n in WEIGHT_FIELDS:
        want = fwd[i : i + n] * (cfg.obstacle_cost_reverse_scale if name in LAMBDAS else 1.0)
        assert np.allclose(rev[i : i + n], want), name
        i += n
    assert 0.0 < cfg.obstacle_cost_reverse_scale < 1.0
    with pytest.raises(ValueError, match="obstacle_cost_reverse_scale"):
        MPCConfig(obstacle_cost_reverse_scale=-1.0)
