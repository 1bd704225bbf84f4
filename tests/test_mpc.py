"""MPC (paper Sec. V, eq. 7-10): constraints, soft/fallback path, warm start, parameters, closed loop.

Runs on stand-in CasADi MLPs with the training package's signatures (tests/mpc_standin.py); the compiled
code is cached on disk and shared by all tests of the session (one MPC per mode).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from mpc_oracle import checked_solve
from mpc_standin import bench_params, random_residual_weights, standin_mpc, standin_nominal, standin_residual

from benchmarks.mpc_bench import KinematicPlant, bench_course, closed_loop
from nav.mpc import MPC, MPCConfig, MPCSolution, codegen
from nav.mpc.reference import path_window, terminal_state
from twin.geometry import circle_centres
from twin.state import IDELTA, IPSI, IV, IX, IY, IZETA, STATE_DIM


@pytest.fixture(autouse=True)
def _numpy_oracle(monkeypatch):
    """Every compiled-glue solve of these tests is repeated by the numpy path and compared (mpc_oracle)."""
    checked_solve(monkeypatch)


N = MPCConfig().N
N_F = MPCConfig().n_f


@pytest.fixture(scope="module")
def nav_mpc():
    return standin_mpc(cfg=MPCConfig())


@pytest.fixture(scope="module")
def converged_mpc():
    """Same compiled code (same structure), more SQP iterations: converged solutions to check."""
    return standin_mpc(cfg=MPCConfig(sqp_iters=15, sqp_tol=1e-8))


def _history(v: float = 0.6, y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Driving straight along +x at v: x_hist (n_f+1, 5) oldest first, u_hist (n_f, 2)."""
    dt = MPCConfig().dt_s
    xh = np.zeros((N_F + 1, STATE_DIM))
    xh[:, IX] = v * dt * np.arange(-N_F, 1)
    xh[:, IY] = y
    uh = np.zeros((N_F, 2))
    uh[:, IV] = v
    return xh, uh


def _straight_ref(x0: float = 0.0, spacing: float = 0.08) -> np.ndarray:
    return np.stack([x0 + spacing * np.arange(N + 1), np.zeros(N + 1)], axis=1)


def _pair_clearance(states: np.ndarray, mpc: MPC, obs: np.ndarray) -> np.ndarray:
    """True eq. 10 distances (without d_safe) of every body circle to every obstacle, per state."""
    vc, rf, tc, rr = circle_centres(states, mpc.params, mpc.cfg.vehicle_circles, mpc.cfg.trailer_circles)
    cent = np.concatenate([vc, tc], axis=-2)
    rad = np.array([rf] * vc.shape[-2] + [rr] * tc.shape[-2])
    d = np.linalg.norm(cent[..., :, None, :] - obs[None, None, :, :2], axis=-1)
    return d - rad[None, :, None] - obs[None, None, :, 2]


def test_solution_respects_constraints(converged_mpc):
    mpc, w = converged_mpc
    mpc.reset_warm_start()
    xh, uh = _history()
    ref = _straight_ref()
    obs = np.array([[1.6, 0.25, 0.3], [2.6, -1.2, 0.3]])
    sol = mpc.solve(xh, uh, ref, terminal_state(ref), obs, s_e=1.0, sigma_w=1e-3, w_res=w)
    assert isinstance(sol, MPCSolution) and sol.ok and not sol.fallback, sol.status
    assert sol.x_pred.shape == (N + 1, STATE_DIM) and sol.u_pred.shape == (N, 2)
    assert np.all(np.isfinite(sol.x_pred)) and np.isfinite(sol.cost)
    tol = 1e-5
    v, delta = sol.u_pred[:, IV], sol.u_pred[:, IDELTA]
    assert np.all(v >= mpc.u_lb[IV] - tol) and np.all(v <= mpc.u_ub[IV] + tol)
    assert np.all(np.abs(delta) <= mpc.params.max_steer_rad + tol)
    du = np.diff(np.vstack([uh[-1], sol.u_pred]), axis=0)
    assert np.all(np.abs(du) <= mpc.rate + tol)  # steering rate from SystemParams, accel bound
    theta = sol.x_pred[1:, IPSI] - sol.x_pred[1:, IZETA]
    assert np.max(np.abs(theta)) <= mpc.hitch_max_rad + 1e-4  # 7f
    yaw = v * np.tan(delta) / mpc.params.wheelbase_m
    assert np.max(np.abs(yaw)) <= mpc.yaw_max_rad_s + 1e-4  # 7g
    # 7e / eq. 9-10: the model states keep d_safe from every obstacle (converged, hard QP feasible)
    clearance = _pair_clearance(sol.x_pred[1:], mpc, obs)
    assert sol.max_slack < 1e-6
    assert clearance.min() >= mpc.cfg.d_safe_m - 1e-3, clearance.min()
    # the obstacle on the path forces a swerve: the plan leaves the reference line
    assert np.max(np.abs(sol.x_pred[:, IY])) > 0.1


def test_prediction_equals_model_rollout_with_lambda_e(nav_mpc):
    mpc, w = nav_mpc
    mpc.reset_warm_start()
    xh, uh = _history()
    ref = _straight_ref()
    for s_e in (0.0, 1.0):
        sol = mpc.solve(xh, uh, ref, terminal_state(ref), None, s_e=s_e, sigma_w=0.0, w_res=w)
        xi = ca.SX.sym("xi", mpc.layout.nx)
        u = ca.SX.sym("u", 2)
        lam = ca.SX.sym("lam")
        wsym = ca.SX.sym("w", mpc.n_w)
        step = ca.Function("s", [xi, u, lam, wsym], [mpc.model.step(xi, u, lam, wsym)])
        x = mpc.layout.lift(xh, uh)
        for k in range(N):
            lam_k = s_e * max(1.0 - k / mpc.cfg.n_c, 0.0)  # eq. 8
            np.testing.assert_allclose(sol.x_pred[k], x[:STATE_DIM], atol=1e-9)
            x = np.asarray(step(x, sol.u_pred[k], lam_k, w)).ravel()
        np.testing.assert_allclose(sol.x_pred[N], x[:STATE_DIM], atol=1e-9)


def test_per_step_lambdas_parameter_is_the_model_weight(nav_mpc):
    """solve(lambdas=...) (the adaptive weighting) enters eq. 7d per step like eq. 8's lambda_e(k):
    eq. 8's own vector reproduces the s_e path; any other vector gives its own model rollout."""
    mpc, w = nav_mpc
    xh, uh = _history()
    ref = _straight_ref()
    mpc.reset_warm_start()
    a = mpc.solve(xh, uh, ref, terminal_state(ref), None, s_e=1.0, sigma_w=0.0, w_res=w)
    mpc.reset_warm_start()
    b = mpc.solve(
        xh, uh, ref, terminal_state(ref), None, s_e=0.0, sigma_w=0.0, w_res=w, lambdas=np.asarray(mpc.cfg.lambda_e(1.0))
    )
    np.testing.assert_allclose(a.x_pred, b.x_pred, atol=1e-12)
    lam = np.linspace(1.0, 0.2, N)
    mpc.reset_warm_start()
    sol = mpc.solve(xh, uh, ref, terminal_state(ref), None, sigma_w=0.0, w_res=w, lambdas=lam)
    xi, u, lsym, wsym = (ca.SX.sym("xi", mpc.layout.nx), ca.SX.sym("u", 2), ca.SX.sym("lam"), ca.SX.sym("w", mpc.n_w))
    step = ca.Function("s", [xi, u, lsym, wsym], [mpc.model.step(xi, u, lsym, wsym)])
    x = mpc.layout.lift(xh, uh)
    for k in range(N):
        x = np.asarray(step(x, sol.u_pred[k], lam[k], w)).ravel()
    np.testing.assert_allclose(sol.x_pred[N], x[:STATE_DIM], atol=1e-9)
    with pytest.raises(ValueError, match="lambdas"):
        mpc.solve(xh, uh, ref, terminal_state(ref), None, w_res=w, lambdas=np.ones(N - 1))


def test_obstacle_on_robot_is_soft_and_finite(nav_mpc):
    mpc, w = nav_mpc
    mpc.reset_warm_start()
    xh, uh = _history()
    ref = _straight_ref()
    obs = np.array([[xh[-1, IX], xh[-1, IY], 0.5]])  # on top of the rear axle: infeasible
    sol = mpc.solve(xh, uh, ref, terminal_state(ref), obs, s_e=1.0, sigma_w=1e-3, w_res=w)
    assert np.all(np.isfinite(sol.u0)) and np.all(np.isfinite(sol.x_pred))
    assert sol.soft and sol.max_slack > 0.1  # the exact-penalty slack absorbed the violation
    assert "soft" in sol.status or sol.fallback


def test_qp_failure_gives_brake_and_hold_fallback(monkeypatch):
    mpc, w = standin_mpc(cfg=MPCConfig())
    xh, uh = _history(v=0.7)
    uh[:, IDELTA] = 0.2
    ref = _straight_ref()
    from nav.mpc.qp import QPResult

    def broken(d):
        return QPResult(
            dU=np.full(mpc.condenser.nU, np.nan), slack=np.zeros(N), ok=False, status="forced failure", soft=True
        )

    monkeypatch.setattr(mpc.condenser, "solve_hard", broken)
    monkeypatch.setattr(mpc.condenser, "solve_soft", broken)
    sol = mpc.solve(xh, uh, ref, terminal_state(ref), None, s_e=0.0, sigma_w=0.0, w_res=w)
    assert sol.fallback and not sol.ok and "fallback" in sol.status
    assert sol.u0[IV] == pytest.approx(mpc.cfg.fallback_v_m_s)  # brake
    assert sol.u0[IDELTA] == pytest.approx(0.2)  # hold steering
    assert np.all(np.isfinite(sol.x_pred))


def test_warm_start_needs_fewer_iterations(converged_mpc):
    mpc, w = converged_mpc
    path, goal, obs = bench_course(mpc.cfg.M)
    plant = KinematicPlant(mpc, 0.5, w)
    xh, uh = _history(v=0.5)
    mpc.reset_warm_start()
    ref = path_window(path, xh[-1, :2], N + 1, 0.08)
    first = mpc.solve(xh, uh, ref, terminal_state(ref), obs, 1.0, 1e-3, w)
    x_next = plant.step(xh, uh, first.u0)
    xh2 = np.vstack([xh[1:], x_next])
    uh2 = np.vstack([uh[1:], first.u0])
    ref2 = path_window(path, xh2[-1, :2], N + 1, 0.08)
    warm = mpc.solve(xh2, uh2, ref2, terminal_state(ref2), obs, 1.0, 1e-3, w)
    mpc.reset_warm_start()
    cold = mpc.solve(xh2, uh2, ref2, terminal_state(ref2), obs, 1.0, 1e-3, w)
    assert warm.ok and cold.ok
    assert warm.iterations < cold.iterations, (warm.iterations, cold.iterations)
    # both converge to the same local solution
    np.testing.assert_allclose(warm.u_pred, cold.u_pred, atol=1e-3)


def test_parameter_updates_reuse_the_compiled_code(nav_mpc):
    mpc, w = nav_mpc
    compiled_before = codegen.BUILD_COUNT["compiled"]
    lin_before, calls_before = mpc._lin.f, mpc.compiled_calls
    xh, uh = _history()
    ref = _straight_ref()
    xt = terminal_state(ref)

    def pred(s_e, w_res, sigma_w=1e-3):
        mpc.reset_warm_start()
        return mpc.solve(xh, uh, ref, xt, None, s_e=s_e, sigma_w=sigma_w, w_res=w_res).x_pred

    w2 = random_residual_weights(mpc.n_w, seed=7, scale=0.3)
    on1, on2 = pred(1.0, w), pred(1.0, w2)
    off1, off2 = pred(0.0, w), pred(0.0, w2)
    assert np.max(np.abs(on1[:, 4] - on2[:, 4])) > 1e-4  # new residual weights change omega
    np.testing.assert_allclose(off1, off2, atol=1e-12)  # s_e = 0: residual switched off (eq. 8)
    assert np.max(np.abs(on1 - off1)) > 1e-5  # s_e switches it on
    # sigma_w scales Q_u / Q_du (sigma_w law): smoother, different inputs
    mpc.reset_warm_start()
    u_lo = mpc.solve(xh, uh, ref, xt, None, 1.0, 0.0, w).u_pred
    mpc.reset_warm_start()
    u_hi = mpc.solve(xh, uh, ref, xt, None, 1.0, 0.05, w).u_pred
    assert np.max(np.abs(u_lo - u_hi)) > 1e-4
    assert codegen.BUILD_COUNT["compiled"] == compiled_before
    assert mpc._lin.f is lin_before and mpc.compiled_calls > calls_before
    # a second MPC with the same structure loads the cached library instead of compiling
    again, _ = standin_mpc(cfg=MPCConfig(Q_ref=(3.0, 3.0)))  # weights are run-time parameters
    assert codegen.BUILD_COUNT["compiled"] == compiled_before
    assert again.code_key == mpc.code_key


def test_fixed_u0_history_form(nav_mpc):
    mpc, w = nav_mpc
    mpc.reset_warm_start()
    xh, uh = _history()
    u_now = np.array([0.6, 0.05])
    ref = _straight_ref()
    sol = mpc.solve(xh, np.vstack([uh, u_now]), ref, terminal_state(ref), None, 1.0, 1e-3, w)
    np.testing.assert_allclose(sol.u_pred[0], u_now)  # eq. 7c: u_0 is the measured input
    np.testing.assert_allclose(sol.u0, sol.u_pred[1])  # the command is the first free input


def test_bad_input_is_one_clear_error(nav_mpc):
    mpc, w = nav_mpc
    xh, uh = _history()
    with pytest.raises(ValueError, match="ref_xy"):
        mpc.solve(xh, uh, np.zeros((N, 2)), np.zeros(5), None, 0.0, 0.0, w)
    with pytest.raises(ValueError, match="x_hist"):
        mpc.solve(xh[:2], uh, _straight_ref(), np.zeros(5), None, 0.0, 0.0, w)


def test_closed_loop_reaches_goal_on_straight_reference(nav_mpc):
    mpc, w = nav_mpc
    mpc.reset_warm_start()
    path = np.stack([np.linspace(0.0, 6.0, 61), np.zeros(61)], axis=1)
    goal = np.zeros(STATE_DIM)
    goal[IX] = 6.0
    obs = np.array([[3.0, 1.8, 0.3], [4.5, -1.8, 0.3]])  # beside the corridor
    res = closed_loop(mpc, path, goal, obs, 160, w, s_e=1.0, sigma_w=1e-3)
    final = res.states[-1]
    assert np.hypot(final[IX] - 6.0, final[IY]) < 0.2, final
    assert all(s.ok for s in res.solutions)
    assert np.max(np.abs(res.states[:, IY])) < 0.15  # stays on the straight reference
    assert _pair_clearance(res.states, mpc, obs).min() > 0.0  # no collision (true geometry)
    assert np.max(np.abs(res.states[:, IPSI] - res.states[:, IZETA])) < mpc.hitch_max_rad


@pytest.mark.slow
def test_closed_loop_bench_course_is_collision_free(nav_mpc):
    mpc, w = nav_mpc
    mpc.reset_warm_start()
    path, goal, obs = bench_course(mpc.cfg.M)
    res = closed_loop(mpc, path, goal, obs, 260, w, s_e=1.0, sigma_w=2e-3)
    assert np.hypot(*(res.states[-1, :2] - goal[:2])) < 0.2
    assert _pair_clearance(res.states, mpc, obs).min() > 0.0
    assert np.all(np.isfinite(res.solve_ms))  # how fast: make bench (mpc_ms), not a test on shared cores


def test_tracking_mode_follows_trailer_reference():
    cfg = MPCConfig(mode="tracking")
    params = bench_params()
    f = standin_nominal(cfg.n_f, params.l_fh_m + params.l_hr_m)
    e, n_w = standin_residual(cfg.n_f)
    mpc = MPC(params, f, e, n_w, cfg)
    w = random_residual_weights(n_w)
    plant = KinematicPlant(mpc, 0.0, w)
    l_tot = params.l_fh_m + params.l_hr_m
    xh, uh = _history(v=0.5)
    xs, us = list(xh), list(uh)
    errs = []
    for _ in range(60):
        x_hist, u_hist = np.array(xs[-(N_F + 1) :]), np.array(us[-N_F:])
        x_r = x_hist[-1, IX] - l_tot  # trailer point (straight) x
        # trailer reference: a line y = 0.5 ahead of the trailer
        ref = np.stack([x_r + 0.05 * np.arange(1, N + 2), np.full(N + 1, 0.5)], axis=1)
        sol = mpc.solve(x_hist, u_hist, ref, np.zeros(STATE_DIM), None, 0.0, 1e-3, w)
        assert sol.ok, sol.status
        xs.append(plant.step(x_hist, u_hist, sol.u0))
        us.append(sol.u0)
        st = xs[-1]
        tr_y = st[IY] - params.l_fh_m * np.sin(st[IPSI]) - params.l_hr_m * np.sin(st[IZETA])
        errs.append(abs(tr_y - 0.5))
    assert errs[-1] < 0.1 and errs[-1] < 0.5 * errs[0], (errs[0], errs[-1])


def test_with_training_casadi_functions_matches_torch_model():
    """The MPC on the training package's real Function builders: x_pred[1] omega equals the torch
    nominal model plus lambda_e(0) times the residual at the lifted feature vector."""
    import torch

    from training.casadi_model import nominal_casadi, residual_casadi
    from training.features import frame_features, stack_history
    from training.model import NominalModel

    params = bench_params()
    cfg = MPCConfig()
    torch.manual_seed(0)
    model = NominalModel(n_f=cfg.n_f, dt_s=cfg.dt_s, wheelbase_m=params.wheelbase_m, out_std=0.05)
    F = nominal_casadi(model)
    E = residual_casadi(model)
    n_w = E.size1_in(1)
    mpc = MPC(params, F, E, n_w, cfg)
    w = random_residual_weights(n_w, seed=3, scale=0.1)
    xh, uh = _history()
    xh[:, IZETA] = -0.05  # a small hitch angle so theta enters the features
    ref = _straight_ref()
    sol = mpc.solve(xh, uh, ref, terminal_state(ref), None, s_e=1.0, sigma_w=1e-3, w_res=w)
    assert sol.ok, sol.status
    frames = frame_features(xh, np.vstack([uh, sol.u_pred[0]]))
    z0 = stack_history(frames, cfg.n_f)[-1]
    with torch.no_grad():
        om_nom = float(model.f_omega(torch.tensor(z0[None], dtype=torch.float64))[0])
    om_res = float(E(z0, w))
    assert sol.x_pred[1, 4] == pytest.approx(om_nom + 1.0 * om_res, abs=1e-9)  # lambda_e(0) = s_e


def test_condensed_sensitivities_match_finite_differences(nav_mpc):
    """S_k from the compiled stage Jacobians (condensing) equals d rollout / dU."""
    mpc, w = nav_mpc
    xh, uh = _history()
    xi0 = mpc.layout.lift(xh, uh)
    rng = np.random.default_rng(0)
    U = np.vstack([rng.uniform(0.2, 0.8, N), rng.uniform(-0.3, 0.3, N)])
    lam = np.asarray(mpc.cfg.lambda_e(1.0))[None, :]
    from nav.mpc.ocp import weight_vector

    tail = (
        lam,
        mpc._reference(_straight_ref(), xi0),
        weight_vector(mpc.cfg, 1e-3),
        mpc._obstacles(None, xi0),
        w,
        np.zeros(5),
        np.zeros((1, N)),  # KIN: the learned omega row
    )
    out = mpc._unpack_lin(mpc._lin(xi0, U, *tail))
    mpc.condenser.sensitivities(out["A"], out["B"])
    S = mpc.condenser.T[:, : mpc.layout.nx, :].copy()  # (N+1, nx, 2N)
    dU = rng.normal(0.0, 1.0, U.shape)
    eps = 1e-6
    Xp = mpc._unpack_eval(mpc._eval(xi0, U + eps * dU, *tail))[0]
    Xm = mpc._unpack_eval(mpc._eval(xi0, U - eps * dU, *tail))[0]
    fd = (Xp - Xm) / (2 * eps)
    lin = S @ dU.reshape(-1, order="F")
    np.testing.assert_allclose(lin, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_condensed_gradient_matches_finite_differences_of_the_cost(nav_mpc):
    """The QP gradient (Gauss-Newton, condensed) is the exact gradient of eq. 7a w.r.t. U."""
    mpc, w = nav_mpc
    xh, uh = _history()
    xi0 = mpc.layout.lift(xh, uh)
    rng = np.random.default_rng(1)
    U = np.vstack([rng.uniform(0.2, 0.8, N), rng.uniform(-0.3, 0.3, N)])
    from nav.mpc.ocp import weight_vector

    obs = mpc._obstacles(np.array([[1.5, 0.4, 0.3], [2.0, -0.8, 0.2]]), xi0)
    ref = _straight_ref()
    tail = (
        np.asarray(mpc.cfg.lambda_e(1.0))[None, :],
        mpc._reference(ref, xi0),
        weight_vector(mpc.cfg, 1e-3),
        obs,
        w,
        terminal_state(ref),
        np.zeros((1, N)),
    )
    out = mpc._unpack_lin(mpc._lin(xi0, U, *tail))
    d = mpc.condenser.build(out, U, mpc.u_lb, mpc.u_ub, mpc.rate, uh[-1], mpc.hitch_max_rad, mpc.yaw_max_rad_s, None)
    dU = rng.normal(0.0, 1.0, U.shape)
    eps = 1e-6
    cp = mpc._unpack_eval(mpc._eval(xi0, U + eps * dU, *tail))[1]
    cm = mpc._unpack_eval(mpc._eval(xi0, U - eps * dU, *tail))[1]
    assert d["g"] @ dU.reshape(-1, order="F") == pytest.approx((cp - cm) / (2 * eps), rel=1e-5)
    assert np.all(np.linalg.eigvalsh(d["H"]) > 0.0)  # Gauss-Newton + Levenberg: positive definite


# --- regression: the tracking-mode stall (the flight case once stopped for good on the figure-8) --


@pytest.fixture(scope="module")
def tracking_mpc():
    return standin_mpc(cfg=MPCConfig(mode="tracking"))


def _trailer_point(st: np.ndarray, params) -> np.ndarray:
    return np.array(
        [
            st[IX] - params.l_fh_m * np.cos(st[IPSI]) - params.l_hr_m * np.cos(st[IZETA]),
            st[IY] - params.l_fh_m * np.sin(st[IPSI]) - params.l_hr_m * np.sin(st[IZETA]),
        ]
    )


def test_state_outside_hitch_bound_gives_finite_forward_command(tracking_mpc):
    """A measured hitch angle beyond the bound (7f) must not make the QP infeasible or stop the
    robot: the bound is relative to the measured state, the solve is hard-feasible and drives on."""
    mpc, w = tracking_mpc
    mpc.reset_warm_start()
    xh, uh = _history(v=0.5)
    theta0 = mpc.hitch_max_rad + 0.15
    xh[:, IZETA] = -theta0  # psi = 0: theta = psi - zeta beyond the bound over the whole history
    params = mpc.params
    x_r = _trailer_point(xh[-1], params)
    ref = np.stack([x_r[0] + 0.05 * np.arange(N + 1), np.full(N + 1, x_r[1])], axis=1)
    sol = mpc.solve(xh, uh, ref, np.zeros(STATE_DIM), None, 0.0, 1e-3, w)
    assert sol.ok and not sol.fallback, sol.status
    assert np.all(np.isfinite(sol.u0)) and np.all(np.isfinite(sol.x_pred))
    assert sol.u0[IV] > 0.2  # drives on (the old fixed bound: slack QP, braking)
    assert sol.max_slack < 1e-6  # feasible without slack: never tighter than the measured state
    theta = sol.x_pred[1:, IPSI] - sol.x_pred[1:, IZETA]
    assert np.max(np.abs(theta)) <= theta0 + 1e-4  # and not made worse


def test_fallback_recovers_from_a_forward_guess(tracking_mpc, monkeypatch):
    """After a fallback (brake, hold steering) the next solve starts from a forward guess and
    drives on instead of braking forever."""
    mpc, w = tracking_mpc
    mpc.reset_warm_start()
    xh, uh = _history(v=0.5)
    ref = np.stack([xh[-1, IX] - 0.85 + 0.05 * np.arange(N + 1), np.zeros(N + 1)], axis=1)
    from nav.mpc.qp import QPResult

    def broken(d):
        return QPResult(dU=np.full(mpc.condenser.nU, np.nan), slack=np.zeros(N), ok=False, status="forced", soft=True)

    with monkeypatch.context() as m:
        m.setattr(mpc.condenser, "solve_hard", broken)
        m.setattr(mpc.condenser, "solve_soft", broken)
        sol = mpc.solve(xh, uh, ref, np.zeros(STATE_DIM), None, 0.0, 1e-3, w)
    assert sol.fallback and sol.u0[IV] == pytest.approx(0.0)
    uh2 = np.vstack([uh[1:], sol.u0])  # the robot applied the brake
    xh2 = np.vstack([xh[1:], xh[-1]])
    sol2 = mpc.solve(xh2, uh2, ref, np.zeros(STATE_DIM), None, 0.0, 1e-3, w)
    assert sol2.ok and not sol2.fallback, sol2.status
    # drives on at the drive's speed ramp (SystemParams.max_accel_m_s2, read from the MJCF)
    assert sol2.u0[IV] >= mpc.rate[IV] - 1e-9 and sol2.u_pred[:, IV].max() > 0.3


def _stall_course(cfg: MPCConfig, ticks: int = 80):
    """Closed loop on the stand-in plant from rest, vehicle and trailer pointing 0.4 rad away from
    a straight trailer reference 0.3 m to the side (the geometry of the measured flight-case stall:
    trailer off the path, rig pointing away from it)."""
    mpc, w = standin_mpc(cfg=cfg)
    plant = KinematicPlant(mpc, 0.0, w)
    x0 = np.zeros(STATE_DIM)
    x0[IPSI] = x0[IZETA] = 0.4
    y_line = _trailer_point(x0, mpc.params)[1] - 0.3
    xs, us = [x0.copy()] * (N_F + 1), [np.zeros(2)] * N_F
    v_ref, dt = 0.5, cfg.dt_s
    vs = []
    for _ in range(ticks):
        tr = _trailer_point(xs[-1], mpc.params)
        # sampled from the trailer's projection at the reference speed, as experiments.tracking
        ref = np.stack([tr[0] + v_ref * dt * np.arange(N + 1), np.full(N + 1, y_line)], axis=1)
        sol = mpc.solve(np.array(xs[-(N_F + 1) :]), np.array(us[-N_F:]), ref, np.zeros(STATE_DIM), None, 0.0, 1e-3, w)
        assert sol.ok, sol.status
        xs.append(plant.step(np.array(xs[-(N_F + 1) :]), np.array(us[-N_F:]), sol.u0))
        us.append(sol.u0.copy())
        vs.append(sol.u0[IV])
    return abs(_trailer_point(xs[-1], mpc.params)[1] - y_line), float(np.mean(vs))


def test_tracking_never_stalls_off_the_path():
    """The trailer-position objective alone makes standing still the horizon optimum here (the old
    formulation stalls for good); the trailer-yaw and speed terms and the speed floor (tracking
    mode defaults) drive the trailer back onto the path."""
    err_new, v_new = _stall_course(MPCConfig(mode="tracking"))
    assert v_new > 0.4 and err_new < 0.2, (v_new, err_new)
    err_old, v_old = _stall_course(
        MPCConfig(mode="tracking", Q_v_ref=0.0, Q_sway=0.0, Q_yaw_ref=0.0, tracking_min_speed_fraction=0.0)
    )
    assert v_old < 0.15 and err_old > 0.3, (v_old, err_old)  # the failure this guards against


def test_cold_start_converges_before_real_time_iteration(nav_mpc):
    """A cold start (no solution to shift) runs up to cold_start_sqp_iters SQP steps, RTI one.

    One Gauss-Newton step from a guess can leave the horizon far from the optimum; converging the
    first solve lands on the same solution a fully converged SQP finds."""
    mpc, w = nav_mpc
    assert mpc.cfg.sqp_iters == 1 and mpc.cfg.cold_start_sqp_iters > 1
    path, goal, obs = bench_course(mpc.cfg.M)
    xh, uh = _history(v=0.5)
    ref = path_window(path, xh[-1, :2], N + 1, 0.08)
    mpc.reset_warm_start()
    cold = mpc.solve(xh, uh, ref, terminal_state(ref), obs, 1.0, 1e-3, w)
    warm = mpc.solve(xh, uh, ref, terminal_state(ref), obs, 1.0, 1e-3, w)
    assert cold.ok and warm.ok
    assert 1 < cold.iterations <= mpc.cfg.cold_start_sqp_iters, cold.iterations
    assert warm.iterations == 1
    # re-solving the same problem from the converged cold start barely moves the inputs
    np.testing.assert_allclose(warm.u_pred[1:], cold.u_pred[1:], atol=2e-2)


def test_input_rate_weight_is_per_mode():
    """Q_du is the navigation value; the tracking experiment packs Q_du_tracking (its figures' value)."""
    from nav.mpc.ocp import WEIGHT_FIELDS, weight_vector

    start = sum(n for name, n in WEIGHT_FIELDS[: [f for f, _ in WEIGHT_FIELDS].index("Q_du")])
    sigma_w = 2e-3
    nav, trk = MPCConfig(Q_du=(5.0, 30.0)), MPCConfig(mode="tracking", Q_du=(5.0, 30.0), Q_du_tracking=(4.0, 20.0))
    s = nav.sigma_scale(sigma_w)
    np.testing.assert_allclose(weight_vector(nav, sigma_w)[start : start + 2], np.array([5.0, 30.0]) * s)
    np.testing.assert_allclose(weight_vector(trk, sigma_w)[start : start + 2], np.array([4.0, 20.0]) * s)


def test_steering_rate_weight_smooths_the_steering(nav_mpc):
    """A heavier steering-rate weight (run-time parameter, same compiled code) turns in more gently
    towards a reference 0.4 m to the side: a smaller first steering step and horizon steering rates,
    every step within the servo's rate bound read from SystemParams."""
    mpc, w = nav_mpc
    heavy, _ = standin_mpc(cfg=MPCConfig(Q_du=(mpc.cfg.Q_du[0], 4.0 * mpc.cfg.Q_du[1])))
    assert heavy.code_key == mpc.code_key
    xh, uh = _history(v=0.6, y=0.4)
    ref = _straight_ref(x0=0.3)
    rates = []
    for m in (mpc, heavy):
        m.reset_warm_start()
        sol = m.solve(xh, uh, ref, terminal_state(ref), None, s_e=1.0, sigma_w=1e-3, w_res=w)
        assert sol.ok, sol.status
        d = np.diff(np.concatenate([[uh[-1, IDELTA]], sol.u_pred[:, IDELTA]]))
        assert np.all(np.abs(d) <= mpc.params.max_steer_rate_rad_s * mpc.cfg.dt_s + 1e-6)
        rates.append(d)
    assert np.abs(rates[0]).max() > 1e-3  # the light weight does steer towards the reference
    assert np.sqrt(np.mean(rates[1] ** 2)) < 0.9 * np.sqrt(np.mean(rates[0] ** 2))
