"""The optimal-control problem of eq. 7 as per-stage CasADi functions mapped over the horizon.

Nothing here solves anything: it builds two functions that the solver module code-generates once
and calls every sample,

* ``roll(xi0, U, LAM, w, KIN) -> X``: the rollout of eq. 7d (mapaccum over the compiled step), so the
  reported prediction *is* the model rollout with lambda_e(k) (KIN (1, N): per stage, 0 = the learned
  omega row, 1 = the kinematic rigid-axle trailer of a reverse segment, nav.mpc.model.TrailerModel.step);
* ``evaluate(...)``: rollout, cost and constraint values at a point (the reported solution);
* ``lin(xi0, U, LAM, REF, wts, obs, w, x_ter, KIN) -> (...)``: everything one Gauss-Newton SQP step needs
  at a linearisation point (X, stage Jacobians A_k, B_k, reduced Gauss-Newton Hessians/gradients
  of the cost, constraint values and Jacobians), evaluated as *maps* of small SX stage functions
  (never expand the whole NLP into one SX).

Per-stage functions are over v = (xi_k, u_k). Their outputs are *reduced* to the coordinates the
term depends on (found from the symbolic sparsity, not typed), which the condensing uses.

Costs (eq. 7a), each written as a least-squares residual r with cost |r|^2 (Gauss-Newton):
  l_s = |x^f_k - x^f*_k|^2_{Q_ref}           k = 1..N-1   (tracking: trailer point x^r, k = 1..N;
        reverse stages, KIN = 1: the trailer's axle x^p, + |zeta_k - zeta*_k|^2_{Q_zeta_reverse})
  l_i = |u_k|^2_{Q_u} + |u_k - u_{k-1}|^2_{Q_du}   k = 0..N-1 (u_{-1} = measured, from the lifting;
        Q_du per mode: MPCConfig.Q_du in navigation, Q_du_tracking in the tracking experiment)
        + |u_k - 2 u_{k-1} + u_{k-2}|^2_{Q_ddu}     (input-rate change, navigation mode; u_{-2} lifted)
  l_o = sum_pairs lambda s(sigma_w) exp(-d / gamma)  -> r = sqrt(lambda s) exp(-d / (2 gamma))
  l_t = |x_N - x_ter|^2_{Q_t}
Constraints: hitch |psi - zeta| (7f), yaw rate v tan(delta) / l (7g), circle pairs d >= 0 (7e, eq. 9-10).

Obstacles are a per-stage parameter: OBS (3, M (N + 1)), block k = columns k M .. (k + 1) M - 1 holds
every obstacle circle's *predicted* position at stage k (a moving obstacle's constant-velocity
prediction from perception's tracker; a static one repeats its position), so eq. 9-10 and l_o at
stage k see where a walker will be then, not where it was at the solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from nav.mpc.config import MPCConfig, MPCMode
from nav.mpc.model import BodyCircles, TrailerModel
from twin.state import IOMEGA, IV, IZETA, STATE_DIM

# Run-time weight vector (a parameter of the generated code, so weights and the sigma_w scaling
# never recompile). Order fixed here and only here.
WEIGHT_FIELDS: tuple[tuple[str, int], ...] = (
    ("Q_t", STATE_DIM),
    ("Q_ref", 2),
    ("Q_u", 2),
    ("Q_du", 2),
    ("Q_ddu", 2),
    ("lambda_f", 1),
    ("lambda_r", 1),
    ("gamma_f_m", 1),
    ("gamma_r_m", 1),
    ("d_safe_m", 1),
    ("Q_yaw_ref", 1),
    ("Q_v_ref", 1),
    ("Q_sway", 1),
    ("Q_zeta_reverse", 1),
)
# Rows of the per-stage reference parameter REF (4, N+1): the point x*_k (rear axle in navigation,
# trailer point in tracking), the path heading at it and the reference speed into it (tracking only).
REF_ROWS = 4
REF_XY, REF_HEADING, REF_SPEED = slice(0, 2), 2, 3
SIGMA_SCALED = ("Q_u", "Q_du", "lambda_f", "lambda_r")  # eq. 7a: scaled by s(sigma_w)
LAMBDAS = ("lambda_f", "lambda_r")  # l_o's weights


def weight_vector(cfg: MPCConfig, sigma_w: float, obstacle_scale: float = 1.0) -> np.ndarray:
    """Pack the run-time weights, applying the sigma_w scaling law to Q_u, Q_du, lambda_f, lambda_r;
    ``obstacle_scale`` multiplies lambda_f and lambda_r as well (a reverse solve's
    ``MPCConfig.obstacle_cost_reverse_scale``)."""
    s = cfg.sigma_scale(sigma_w)
    out = []
    for name, n in WEIGHT_FIELDS:
        # the input-rate weight is per mode (MPCConfig.Q_du navigation, Q_du_tracking the experiment's)
        src = "Q_du_tracking" if name == "Q_du" and cfg.mode is MPCMode.TRACKING else name
        val = np.atleast_1d(np.asarray(getattr(cfg, src), dtype=float))
        if val.size != n:
            raise ValueError(f"MPCConfig.{name} must have {n} entries")
        out.append(val * (s if name in SIGMA_SCALED else 1.0) * (obstacle_scale if name in LAMBDAS else 1.0))
    return np.concatenate(out)


def _unpack(wts) -> dict:
    out, i = {}, 0
    for name, n in WEIGHT_FIELDS:
        out[name] = wts[i : i + n]
        i += n
    return out


def n_weights() -> int:
    return sum(n for _, n in WEIGHT_FIELDS)


@dataclass
class OCPFunctions:
    roll: ca.Function
    lin: ca.Function
    evaluate: ca.Function  # (same inputs as lin) -> (X, cost, hs, ht) at a point, no derivatives
    idx_cost_stage: np.ndarray  # coordinates of v = (xi, u) the stage cost depends on
    idx_con_stage: np.ndarray  # ... the stage constraints depend on
    idx_cost_term: np.ndarray  # coordinates of xi the terminal cost depends on
    idx_con_term: np.ndarray
    n_pairs: int  # body circles x obstacle slots
    row_hitch: int  # row indices inside the stage constraint vector h
    row_yaw: int
    rows_obs: slice


def _cols(sp: ca.Sparsity) -> np.ndarray:
    """Columns with any structural non-zero."""
    return np.unique(np.asarray(sp.get_col(), dtype=int)) if sp.nnz() else np.zeros(0, dtype=int)


def _reduced_gn(r, v, idx):
    """Gauss-Newton Hessian 2 J^T J and gradient 2 J^T r of |r|^2, on coordinates idx of v."""
    J = ca.jacobian(r, v)[:, idx.tolist()]
    return 2.0 * ca.mtimes(J.T, J), 2.0 * ca.mtimes(J.T, r), ca.sumsqr(r)


class _Builder:
    """The symbols of one stage node and the terms of eq. 7 over them (build_ocp's parts)."""

    def __init__(self, model: TrailerModel, cfg: MPCConfig, circles: BodyCircles, tracking: bool) -> None:
        self.model, self.cfg, self.circles = model, cfg, circles
        lay = model.layout
        self.nx, self.nu, self.N, self.M = lay.nx, lay.nu, cfg.N, cfg.M
        self.xi = ca.SX.sym("xi", self.nx)
        self.u = ca.SX.sym("u", self.nu)
        self.v = ca.vertcat(self.xi, self.u)
        self.lam = ca.SX.sym("lam")
        self.kin = ca.SX.sym("kin")  # 0: learned omega row, 1: kinematic trailer (reverse segments)
        self.w = ca.SX.sym("w", model.n_w)
        self.ref = ca.SX.sym("ref", REF_ROWS)
        self.wts = ca.SX.sym("wts", n_weights())
        self.obs = ca.SX.sym("obs", 3, self.M)
        self.x_ter = ca.SX.sym("x_ter", STATE_DIM)
        self.W = _unpack(self.wts)
        self.tracking = tracking

    # --- dynamics (eq. 7d) ------------------------------------------------------------------------
    def dynamics(self) -> tuple[ca.Function, ca.Function]:
        model, xi, u, v, nx, nu = self.model, self.xi, self.u, self.v, self.nx, self.nu
        args = [xi, u, self.lam, self.w, self.kin]
        xi_next = model.step(*args)
        step = ca.Function("mpc_step", args, [xi_next])
        # Jacobian of eq. 7d. Only the omega row goes through the MLPs: take it by one reverse sweep
        # (ca.gradient) instead of letting a 17-column forward-mode Jacobian evaluate the MLP 19 times.
        row_omega = model.omega_row()
        others = [i for i in range(nx) if i != row_omega]
        J_others = ca.jacobian(xi_next[others], v)
        g_omega = ca.gradient(xi_next[row_omega], v).T
        row_of = {i: J_others[r, :] for r, i in enumerate(others)}
        row_of[row_omega] = g_omega
        J_step = ca.densify(ca.vertcat(*[row_of[i] for i in range(nx)]))
        step_jac = ca.Function("mpc_step_jac", args, [J_step[:, 0:nx], J_step[:, nx : nx + nu]])
        return step, step_jac

    # --- geometry terms -----------------------------------------------------------------------------
    def pair_distances(self, x):
        """d for every (body circle, obstacle) pair, eq. 10; vehicle circles first, obstacle-major."""
        ds, which = [], []
        obs, W = self.obs, self.W
        for ib, (c, r_body) in enumerate(self.model.circle_centres(x, self.circles)):
            for j in range(self.M):
                dx = c - obs[0:2, j]
                # smooth norm (eps avoids the NaN gradient at zero distance on top of an obstacle)
                dist = ca.sqrt(ca.sumsqr(dx) + 1e-9)
                ds.append(dist - r_body - obs[2, j] - W["d_safe_m"])
                which.append(ib < len(self.circles.vehicle_offsets_m))
        return ds, which

    def obstacle_residuals(self, x):
        if self.tracking:
            return []
        ds, is_vehicle = self.pair_distances(x)
        W, out = self.W, []
        for d, veh in zip(ds, is_vehicle, strict=True):
            lam_o = W["lambda_f"] if veh else W["lambda_r"]
            gam = W["gamma_f_m"] if veh else W["gamma_r_m"]
            out.append(ca.sqrt(lam_o) * ca.exp(-d / (2.0 * gam)))  # r^2 = lambda s exp(-d / gamma)
        return out

    def position_residual(self, x, rf):
        # navigation: the rear axle forward; on reverse stages (KIN = 1) the trailer's axle, which leads
        m, kin = self.model, self.kin
        pos = m.trailer_point(x) if self.tracking else (1.0 - kin) * x[0:2] + kin * m.pivot_point(x)
        return ca.sqrt(self.W["Q_ref"]) * (pos - rf[REF_XY])

    def tracking_regularisers(self, x, rf, uu=None):
        """Tracking mode: trailer yaw to the path heading, speed to the reference speed (config)."""
        if not self.tracking:
            return []
        W = self.W
        out = [ca.sqrt(W["Q_yaw_ref"]) * (x[IZETA] - rf[REF_HEADING])]
        if uu is not None:
            out.append(ca.sqrt(W["Q_v_ref"]) * (uu[IV] - rf[REF_SPEED]))
            # hitch rate d theta / dt = v tan(delta) / l - omega_zeta: zero in a steady turn, the
            # trailer's swing relative to the vehicle otherwise
            out.append(ca.sqrt(W["Q_sway"]) * (self.model.yaw_rate(uu) - x[IOMEGA]))
        return out

    def reverse_residuals(self, x, rf):
        """Navigation mode, reverse stages (KIN = 1): the trailer's yaw to its reference (REF_HEADING
        holds zeta* there), a damping term next to the trailer-axle position error. Backing up,
        the trailer leads and its hitch angle is unstable. Zero on forward stages (KIN = 0)."""
        if self.tracking:
            return []
        return [ca.sqrt(self.W["Q_zeta_reverse"] * self.kin) * (x[IZETA] - rf[REF_HEADING])]

    def state_constraints(self, x):
        h = [self.model.hitch_angle(x)]
        if not self.tracking:
            h += self.pair_distances(x)[0]
        return h

    # --- stage node k = 0..N-1 over v = (xi_k, u_k) -----------------------------------------------
    def stage(self):
        """(stage_val, stage, idx_cs, idx_hs, rows_obs)."""
        xi, u, v, W, lay = self.xi, self.u, self.v, self.W, self.model.layout
        u_prev = xi[lay.prev_input()]
        rate_change = []
        if lay.n_f >= 2 and not self.tracking:  # u_{k-2} is the second-newest lifted frame; navigation
            #                                      only (the Table-I tracking objective stays the paper's)
            u_prev2 = xi[lay.prev_input(2)]
            rate_change = [ca.sqrt(W["Q_ddu"]) * (u - 2.0 * u_prev + u_prev2)]
        r_stage = ca.vertcat(
            self.position_residual(xi, self.ref),
            *self.tracking_regularisers(xi, self.ref, u),
            *self.reverse_residuals(xi, self.ref),
            ca.sqrt(W["Q_u"]) * u,
            ca.sqrt(W["Q_du"]) * (u - u_prev),
            *rate_change,
            *self.obstacle_residuals(xi),
        )
        idx_cs = _cols(ca.jacobian(r_stage, v).sparsity())
        H_s, g_s, c_s = _reduced_gn(r_stage, v, idx_cs)
        sc = self.state_constraints(xi)
        h_stage = ca.densify(ca.vertcat(sc[0], self.model.yaw_rate(u), *sc[1:]))
        rows_obs = slice(2, h_stage.numel())  # after the hitch (0) and yaw-rate (1) rows
        idx_hs = _cols(ca.jacobian(h_stage, v).sparsity())
        Jh_s = ca.densify(ca.jacobian(h_stage, v)[:, idx_hs.tolist()])
        args = [xi, u, self.ref, self.wts, self.obs, self.kin]
        stage_val = ca.Function("mpc_stage_val", args, [ca.sumsqr(r_stage), h_stage])
        stage = ca.Function("mpc_stage", args, [ca.densify(H_s), ca.densify(g_s), c_s, h_stage, Jh_s])
        return stage_val, stage, idx_cs, idx_hs, rows_obs

    # --- terminal node k = N over xi_N ------------------------------------------------------------
    def terminal(self):
        """(term_val, term, idx_ct, idx_ht)."""
        xi = self.xi
        if self.tracking:
            r_term = ca.vertcat(self.position_residual(xi, self.ref), *self.tracking_regularisers(xi, self.ref))
        else:
            r_term = ca.sqrt(self.W["Q_t"]) * (xi[0:STATE_DIM] - self.x_ter)  # l_t
        idx_ct = _cols(ca.jacobian(r_term, xi).sparsity())
        H_t, g_t, c_t = _reduced_gn(r_term, xi, idx_ct)
        sct = self.state_constraints(xi)
        # same row layout as the stage (the yaw-rate row is a zero placeholder: no input at k = N)
        h_term = ca.densify(ca.vertcat(sct[0], ca.SX(1, 1), *sct[1:]))
        idx_ht = _cols(ca.jacobian(h_term, xi).sparsity())
        Jh_t = ca.densify(ca.jacobian(h_term, xi)[:, idx_ht.tolist()])
        args = [xi, self.ref, self.wts, self.obs, self.x_ter]
        term_val = ca.Function("mpc_term_val", args, [ca.sumsqr(r_term), h_term])
        term = ca.Function("mpc_term", args, [ca.densify(H_t), ca.densify(g_t), c_t, h_term, Jh_t])
        return term_val, term, idx_ct, idx_ht


_IN = ["xi0", "U", "LAM", "REF", "WTS", "OBS", "W", "XTER", "KIN"]


def build_ocp(model: TrailerModel, cfg: MPCConfig, circles: BodyCircles) -> OCPFunctions:
    tracking = cfg.mode is MPCMode.TRACKING
    b = _Builder(model, cfg, circles, tracking)
    nx, nu, N, M = b.nx, b.nu, b.N, b.M
    step, step_jac = b.dynamics()
    stage_val, stage, idx_cs, idx_hs, rows_obs = b.stage()
    term_val, term, idx_ct, idx_ht = b.terminal()

    # --- horizon: maps of the stage functions (one compiled call) -----------------------------------
    xi0 = ca.MX.sym("xi0", nx)
    U = ca.MX.sym("U", nu, N)
    LAM = ca.MX.sym("LAM", 1, N)
    REF = ca.MX.sym("REF", REF_ROWS, N + 1)
    WTS = ca.MX.sym("WTS", n_weights())
    OBS = ca.MX.sym("OBS", 3, M * (N + 1))  # per-stage predicted obstacle circles (module docstring)
    Wm = ca.MX.sym("W", model.n_w)
    XT = ca.MX.sym("XTER", STATE_DIM)
    KIN = ca.MX.sym("KIN", 1, N)

    roll_acc = step.mapaccum("mpc_roll_acc", N)
    Xn = roll_acc(xi0, U, LAM, ca.repmat(Wm, 1, N), KIN)
    X = ca.horzcat(xi0, Xn)
    roll = ca.Function("mpc_roll", [xi0, U, LAM, Wm, KIN], [X])

    Xk = X[:, 0:N]
    A, B = step_jac.map(N, "serial")(Xk, U, LAM, Wm, KIN)
    OBS_s, OBS_t = OBS[:, 0 : M * N], OBS[:, M * N :]
    Hs, gs, cs, hs, Jhs = stage.map(N, "serial")(Xk, U, REF[:, 0:N], WTS, OBS_s, KIN)
    Ht, gt, ct, ht, Jht = term(X[:, N], REF[:, N], WTS, OBS_t, XT)
    cost = ca.sum2(cs) + ct
    ins = [xi0, U, LAM, REF, WTS, OBS, Wm, XT, KIN]
    lin_out = ["X", "A", "B", "Hs", "gs", "hs", "Jhs", "Ht", "gt", "ht", "Jht", "cost"]
    lin = ca.Function("mpc_lin", ins, [X, A, B, Hs, gs, hs, Jhs, Ht, gt, ht, Jht, cost], _IN, lin_out)
    cs_v, hs_v = stage_val.map(N, "serial")(Xk, U, REF[:, 0:N], WTS, OBS_s, KIN)
    ct_v, ht_v = term_val(X[:, N], REF[:, N], WTS, OBS_t, XT)
    evaluate = ca.Function("mpc_eval", ins, [X, ca.sum2(cs_v) + ct_v, hs_v, ht_v], _IN, ["X", "cost", "hs", "ht"])
    return OCPFunctions(
        roll=roll,
        lin=lin,
        evaluate=evaluate,
        idx_cost_stage=idx_cs,
        idx_con_stage=idx_hs,
        idx_cost_term=idx_ct,
        idx_con_term=idx_ht,
        n_pairs=circles.n * M if not tracking else 0,
        row_hitch=0,
        row_yaw=1,
        rows_obs=rows_obs,
    )
