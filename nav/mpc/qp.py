"""Condensing of the Gauss-Newton SQP subproblem and its dense QP (the structure-exploiting part).

With x_0 fixed by the lifted history (eq. 7b-c), the state deviations are linear in the input
deviations, dxi_k = S_k dU, S_{k+1} = A_k S_k + B_k E_k (single shooting: the linearisation point is
the rollout of the current inputs, so the prediction always equals the model rollout). The QP in
dU (2N = 60 variables) is dense and small; it is solved by DAQP (dual active set; the ``daqp``
package directly, or CasADi's ``conic`` plugin named in ``MPCConfig.qp_solver``).

Rows (all linear in dU after condensing):
  rate      u_k - u_{k-1} within +-[accel_max, steer_rate_max] dt     (hard, exact; k = 0 uses u_{-1})
  hitch     theta_min <= psi_k - zeta_k <= theta_max, k = 1..N        (7f, soft)
  yaw rate  |v_k tan(delta_k) / l| <= omega_max, k = 0..N-1            (7g, soft)
  obstacle  d_pair(xi_k) >= 0 for the ``obstacle_rows`` nearest pairs (7e, eq. 9-10, soft)
Input bounds are the QP's box. Soft rows of node k share one slack s_k >= 0 with cost
slack_l1 s_k + 0.5 slack_l2 s_k^2 (exact penalty).

All horizon-wide work is batched numpy (no Python loop over stages except the 30-step sensitivity
recursion, which is one small matmul each). This is the numpy path, the oracle of the compiled glue
(nav.mpc.native: the same condensing in C), which hands ``solve_hard`` / ``solve_soft`` the same
dict with the hard QP already in DAQP's layout (``qp_hard``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

try:  # DAQP's own Python binding (PyPI "daqp"); CasADi's daqp/qpoases conic is the fallback
    import daqp as _daqp
except ImportError:  # pragma: no cover - exercised only without the package
    _daqp = None

INF = np.inf
_DAQP_INF = 1e30  # DAQP treats |bound| >= 1e30 as infinite
_DAQP_FLAGS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "infeasible initial active set",
}


@dataclass
class QPResult:
    dU: np.ndarray
    slack: np.ndarray  # (N,) per-node slacks (zeros for the hard QP)
    ok: bool
    status: str
    soft: bool  # the slack QP was solved


class Condenser:
    """Builds and solves the condensed QP from the outputs of the compiled ``lin`` function."""

    def __init__(
        self,
        nx: int,
        nu: int,
        N: int,
        idx_cost_stage,
        idx_cost_term,
        idx_con_stage,
        idx_con_term,
        row_hitch: int,
        row_yaw: int,
        rows_obs: slice,
        n_obs_rows: int,
        qp_solver: str,
        slack_l1: float,
        slack_l2: float,
        levenberg: float,
    ) -> None:
        self.nx, self.nu, self.N = nx, nu, N
        self.nU = nu * N
        self.idx_cs = np.asarray(idx_cost_stage)
        self.idx_ct = np.asarray(idx_cost_term)
        self.idx_ht = np.asarray(idx_con_term)
        idx_hs = np.asarray(idx_con_stage)
        # stage-constraint Jacobian columns that are state coordinates (same as the terminal ones)
        self.hs_state_cols = np.array([int(np.where(idx_hs == i)[0][0]) for i in self.idx_ht])
        self.hs_input_cols = np.array([j for j, i in enumerate(idx_hs) if i >= nx])
        if [int(idx_hs[j]) - nx for j in self.hs_input_cols] != list(range(nu)):
            raise ValueError("stage constraints must see every input coordinate")
        self.row_hitch, self.row_yaw, self.rows_obs = row_hitch, row_yaw, rows_obs
        self.n_obs_total = rows_obs.stop - rows_obs.start
        self.n_keep = min(n_obs_rows, self.n_obs_total)
        self.slack_l1, self.slack_l2, self.levenberg = slack_l1, slack_l2, levenberg
        # T[k] = [S_k; E_k] for k = 0..N; E part constant
        self.T = np.zeros((N + 1, nx + nu, self.nU))
        for k in range(N):
            self.T[k, nx:, nu * k : nu * (k + 1)] = np.eye(nu)
        # rate rows: R dU, R = block difference operator (k = 0 row is u_0 itself)
        R = np.zeros((self.nU, self.nU))
        for k in range(N):
            for i in range(nu):
                R[nu * k + i, nu * k + i] = 1.0
                if k > 0:
                    R[nu * k + i, nu * (k - 1) + i] = -1.0
        self.R = R
        # row counts
        self.m_hard = self.nU + 2 * N + N * self.n_keep  # rate, hitch, yaw, obstacles
        self.m_soft = self.nU + 4 * N + N * self.n_keep  # two-sided soft rows are split
        opts = {"error_on_fail": False, "print_time": False}
        self._hard = self._make_solver("mpc_qp_hard", self.nU, self.m_hard, qp_solver, opts)
        self._soft = self._make_solver("mpc_qp_soft", self.nU + N, self.m_soft, qp_solver, opts)

    @staticmethod
    def _make_solver(name, n, m, plugin, opts):
        if plugin == "daqp" and _daqp is not None:
            return None  # the daqp package is called directly (CasADi's conic wrapper: docs/navigation.md)
        quiet = {"qpoases": {"printLevel": "none"}, "osqp": {"osqp": {"verbose": False}}}
        return ca.conic(
            name,
            plugin,
            {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
            {**opts, **quiet.get(plugin, {})},
        )

    # -- condensing ------------------------------------------------------------------------------------
    def sensitivities(self, A: np.ndarray, B: np.ndarray) -> None:
        """S_{k+1} = A_k S_k + B_k E_k into self.T[:, :nx] (A: (N, nx, nx), B: (N, nx, nu))."""
        nx, nu = self.nx, self.nu
        T = self.T
        for k in range(self.N):
            c = nu * k
            if k > 0:
                np.matmul(A[k], T[k, :nx, :c], out=T[k + 1, :nx, :c])
            T[k + 1, :nx, c : c + nu] = B[k]
            # columns beyond c + nu stay zero (causality)

    def build(
        self,
        out: dict,
        U: np.ndarray,
        u_lb: np.ndarray,
        u_ub: np.ndarray,
        rate: np.ndarray,
        u_prev: np.ndarray,
        hitch_max: float,
        yaw_max: float,
        fix_u0: np.ndarray | None,
        yaw_max0: float | None = None,
    ) -> dict:
        """Condensed cost and rows around the linearisation point. ``out``: reshaped lin outputs."""
        nu, N, nU = self.nu, self.N, self.nU
        self.sensitivities(out["A"], out["B"])
        T = self.T
        # cost: H = sum_k T_k^T H_k T_k (reduced coordinates), g = sum_k T_k^T g_k
        Tc = T[:N][:, self.idx_cs, :]  # (N, ncs, nU)
        HT = np.matmul(out["Hs"], Tc)
        ncs = Tc.shape[1]
        Tc2 = Tc.reshape(N * ncs, nU)
        H = Tc2.T @ HT.reshape(N * ncs, nU)  # sum over stages in one GEMM
        g = Tc2.T @ out["gs"].reshape(N * ncs)
        Tt = T[N][self.idx_ct, :]
        H += Tt.T @ out["Ht"] @ Tt
        g += Tt.T @ out["gt"]
        H[np.diag_indices(nU)] += self.levenberg
        # state-constraint rows for nodes k = 1..N (stage outputs 1..N-1, terminal N)
        hx = np.concatenate([out["hs"][1:, :], out["ht"][None, :]], axis=0)  # (N, nh)
        Jx = np.concatenate([out["Jhs"][1:][:, :, self.hs_state_cols], out["Jht"][None]], axis=0)
        Tx = T[1:][:, self.idx_ht, :]  # (N, nhx_cols, nU)
        hitch_rows = np.matmul(Jx[:, self.row_hitch, None, :], Tx)[:, 0, :]
        hitch_val = hx[:, self.row_hitch]
        obs_rows = np.zeros((N, 0, nU))
        obs_val = np.zeros((N, 0))
        if self.n_keep > 0 and self.n_obs_total > 0:
            ho = hx[:, self.rows_obs]
            sel = np.argpartition(ho, self.n_keep - 1, axis=1)[:, : self.n_keep]
            obs_val = np.take_along_axis(ho, sel, axis=1)
            Jo = np.take_along_axis(Jx[:, self.rows_obs, :], sel[:, :, None], axis=1)
            obs_rows = np.matmul(Jo, Tx)
        # yaw-rate rows on u_k, k = 0..N-1 (depend on u_k only)
        yaw_grad = out["Jhs"][:, self.row_yaw, :][:, self.hs_input_cols]  # (N, nu)
        yaw_rows = np.zeros((N, nU))
        for i in range(nu):
            yaw_rows[np.arange(N), nu * np.arange(N) + i] = yaw_grad[:, i]
        yaw_val = out["hs"][:, self.row_yaw]
        yaw_bound = np.full(N, yaw_max)
        if yaw_max0 is not None:  # k = 0 relative to the input being applied (never infeasible)
            yaw_bound[0] = max(yaw_max, yaw_max0)
        # rate rows
        Uf = U.reshape(-1, order="F")  # [u_0; u_1; ...]
        dU_prev = self.R @ Uf
        dU_prev[:nu] -= u_prev
        rate_full = np.tile(rate, N)
        # keep k = 0 consistent with the box even if the measured u_{-1} lies outside it
        lo_r = -rate_full - dU_prev
        hi_r = rate_full - dU_prev
        # u_lb, u_ub may vary over the stages ((nu, N): tracking mode's minimum speed, a reverse
        # segment's speed bound relaxed from the applied speed)
        lb_stage = np.broadcast_to(np.asarray(u_lb, dtype=float).reshape(nu, -1), (nu, N))
        ub_stage = np.broadcast_to(np.asarray(u_ub, dtype=float).reshape(nu, -1), (nu, N))
        lo0 = np.minimum(u_prev - rate, ub_stage[:, 0]) - u_prev
        hi0 = np.maximum(u_prev + rate, lb_stage[:, 0]) - u_prev
        lo_r[:nu] = lo0 - dU_prev[:nu]
        hi_r[:nu] = hi0 - dU_prev[:nu]
        lbx = lb_stage.reshape(-1, order="F") - Uf
        ubx = ub_stage.reshape(-1, order="F") - Uf
        if fix_u0 is not None:  # eq. 7c literal: u_0 is the input already being applied
            lo_r[:nu], hi_r[:nu] = -INF, INF
            lbx[:nu] = fix_u0 - Uf[:nu]
            ubx[:nu] = fix_u0 - Uf[:nu]
        return dict(
            H=H,
            g=g,
            rate_rows=self.R,
            rate_lo=lo_r,
            rate_hi=hi_r,
            hitch_rows=hitch_rows,
            hitch_lo=-hitch_max - hitch_val,
            hitch_hi=hitch_max - hitch_val,
            yaw_rows=yaw_rows,
            yaw_lo=-yaw_bound - yaw_val,
            yaw_hi=yaw_bound - yaw_val,
            obs_rows=obs_rows.reshape(N * self.n_keep, nU),
            obs_lo=-obs_val.reshape(-1),
            lbx=lbx,
            ubx=ubx,
            obs_val=obs_val,
            hitch_val=hitch_val,
            yaw_val=yaw_val,
        )

    # -- QP solves ---------------------------------------------------------------------------------------
    def _call(self, solver, H, g, A, lba, uba, lbx, ubx) -> tuple[np.ndarray, bool, str]:
        if solver is None:  # daqp package: simple bounds first, then the rows
            bu = np.minimum(np.concatenate([ubx, uba]), _DAQP_INF)
            bl = np.maximum(np.concatenate([lbx, lba]), -_DAQP_INF)
            return self._daqp(H, g, A, bu, bl)
        # the compiled glue writes DAQP's +-1e30 for infinity; CasADi's conic plugins want inf
        lba, uba, lbx, ubx = (np.where(np.abs(b) >= _DAQP_INF, np.sign(b) * INF, b) for b in (lba, uba, lbx, ubx))
        sol = solver(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        st = solver.stats()
        x = np.asarray(sol["x"]).reshape(-1)
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(x)))
        return x, ok, str(st.get("return_status", "unknown"))

    @staticmethod
    def _daqp(H, g, A, bu, bl) -> tuple[np.ndarray, bool, str]:
        sense = np.zeros(bu.size, dtype=np.int32)
        x, _, flag, _info = _daqp.solve(
            np.ascontiguousarray(H), np.ascontiguousarray(g), np.ascontiguousarray(A), bu, bl, sense
        )
        x = np.asarray(x)
        ok = flag >= 1 and bool(np.all(np.isfinite(x)))
        return x, ok, _DAQP_FLAGS.get(int(flag), f"daqp exitflag {flag}")

    def solve_hard(self, d: dict) -> QPResult:
        if "qp_hard" in d:  # the compiled glue (nav.mpc.native) built it in DAQP's layout
            A, bu, bl = d["qp_hard"]
            if self._hard is None:  # daqp package: the buffers are its arguments as they are
                x, ok, status = self._daqp(d["H"], d["g"], A, bu, bl)
            else:
                nU = self.nU
                x, ok, status = self._call(self._hard, d["H"], d["g"], A, bl[nU:], bu[nU:], bl[:nU], bu[:nU])
            return QPResult(dU=x, slack=np.zeros(self.N), ok=ok, status=status, soft=False)
        A = np.vstack([d["rate_rows"], d["hitch_rows"], d["yaw_rows"], d["obs_rows"]])
        lba = np.concatenate([d["rate_lo"], d["hitch_lo"], d["yaw_lo"], d["obs_lo"]])
        uba = np.concatenate([d["rate_hi"], d["hitch_hi"], d["yaw_hi"], np.full(d["obs_lo"].size, INF)])
        x, ok, status = self._call(self._hard, d["H"], d["g"], A, lba, uba, d["lbx"], d["ubx"])
        return QPResult(dU=x, slack=np.zeros(self.N), ok=ok, status=status, soft=False)

    def solve_soft(self, d: dict) -> QPResult:
        N, nU, nk = self.N, self.nU, self.n_keep
        n = nU + N
        H = np.zeros((n, n))
        H[:nU, :nU] = d["H"]
        H[np.arange(nU, n), np.arange(nU, n)] = self.slack_l2
        g = np.concatenate([d["g"], np.full(N, self.slack_l1)])
        eye = np.eye(N)
        # hitch / yaw: two one-sided rows each; yaw row of u_k shares the slack of node k+1
        A = np.zeros((self.m_soft, n))
        lba = np.full(self.m_soft, -INF)
        uba = np.full(self.m_soft, INF)
        r = 0
        A[r : r + nU, :nU] = d["rate_rows"]
        lba[r : r + nU], uba[r : r + nU] = d["rate_lo"], d["rate_hi"]
        r += nU
        for rows, lo, hi in (
            (d["hitch_rows"], d["hitch_lo"], d["hitch_hi"]),
            (d["yaw_rows"], d["yaw_lo"], d["yaw_hi"]),
        ):
            A[r : r + N, :nU], A[r : r + N, nU:] = rows, eye
            lba[r : r + N] = lo
            r += N
            A[r : r + N, :nU], A[r : r + N, nU:] = rows, -eye
            uba[r : r + N] = hi
            r += N
        A[r : r + N * nk, :nU] = d["obs_rows"]
        A[r : r + N * nk, nU:] = np.repeat(eye, nk, axis=0)
        lba[r : r + N * nk] = d["obs_lo"]
        lbx = np.concatenate([d["lbx"], np.zeros(N)])
        ubx = np.concatenate([d["ubx"], np.full(N, INF)])
        x, ok, status = self._call(self._soft, H, g, A, lba, uba, lbx, ubx)
        return QPResult(dU=x[:nU], slack=x[nU:], ok=ok, status=status, soft=True)
