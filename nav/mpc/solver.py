"""The MPC of paper eq. 7 solved by real-time iteration (Gauss-Newton SQP, one step per sample).

Per sample: lift the measured history into xi_0 (eq. 7b-c), shift the previous solution as the
warm start, evaluate all stage functions and Jacobians with ONE call of the compiled ``lin``
function, condense, solve one dense QP (DAQP), take the full step, and evaluate the rollout, cost
and constraint values of the new inputs with one call of the compiled ``evaluate`` function (so
``x_pred`` is exactly the model rollout of ``u_pred`` with lambda_e(k)).

u_0: with ``u_hist`` of shape (n_f, 2) (= u_{t-n_f} .. u_{t-1}) the first input u_0 is free and is
the command to apply now (the lock-step twin applies a command over the next dt). With shape
(n_f + 1, 2) the last row is u_t, fixed as in eq. 7c (a robot that is already executing u_t while
the solver runs); the command returned is then u_1.

Direction (``solve(direction=-1)``, a reverse segment of a rigid-axle trailer's plan): the speed
bound becomes [-v_max_reverse, 0] (each stage's bound relaxed to what the acceleration bound can
reach from the applied speed, so the switch at a cusp never makes the QP infeasible), and the omega
row of the prediction is the kinematic rigid-axle trailer (``KIN`` = 1, nav.mpc.model) instead of
the learned model, which never saw v < 0. Forward solves are unchanged (``KIN`` = 0).
``solve(hitch_max_rad=...)`` tightens the hitch bound (7f) for one solve (never below the current
|theta|): the navigation stack passes the planner's reverse hitch limit on a reverse segment.

Failure never raises: a failed or non-finite QP gives the safe fallback (brake to
``fallback_v_m_s``, hold the last steering angle), ``ok = False`` and the warm start is dropped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from nav.mpc import native
from nav.mpc.codegen import BUILD_COUNT, compile_functions
from nav.mpc.config import MPCConfig, MPCMode
from nav.mpc.model import BodyCircles, TrailerModel
from nav.mpc.native import NativeCondenser
from nav.mpc.ocp import REF_HEADING, REF_ROWS, REF_SPEED, REF_XY, build_ocp, weight_vector
from nav.mpc.qp import Condenser
from twin.params import SystemParams
from twin.state import IDELTA, INPUT_DIM, IPSI, IV, IX, IY, IZETA, STATE_DIM


@dataclass
class MPCSolution:
    u0: np.ndarray  # (2,) command to apply now [v, delta]
    x_pred: np.ndarray  # (N+1, 5) predicted states x_0..x_N (model rollout of u_pred)
    u_pred: np.ndarray  # (N, 2) inputs u_0..u_{N-1}
    status: str
    solve_ms: float
    cost: float  # eq. 7a at (x_pred, u_pred)
    ok: bool
    iterations: int = 0  # SQP iterations taken
    soft: bool = False  # the slack QP was used
    max_slack: float = 0.0  # largest slack of the soft rows (m or rad; 0 if hard)
    fallback: bool = False
    min_obstacle_distance_m: float = float("inf")  # smallest eq. 10 pair distance over k = 1..N
    max_abs_hitch_rad: float = 0.0  # over k = 1..N
    info: dict = field(default_factory=dict)


class _Compiled:
    """A compiled external Function called through preallocated numpy buffers (no DM copies).
    ``ins``: share another function's input buffers (same inputs: written once for both)."""

    def __init__(self, f: ca.Function, ins: list[np.ndarray] | None = None) -> None:
        self.f = f
        self.buf, self.trigger = f.buffer()
        self.ins = ins if ins is not None else [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        # casadi's stubs list a separate ``size`` (the SWIG typemap takes it from the buffer) and numpy's
        # stubs give ndarray no ``__buffer__`` before Python 3.12, hence the two targeted ignores
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))  # type: ignore[call-arg,arg-type]
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))  # type: ignore[call-arg,arg-type]
        self.calls = 0

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, a in zip(self.ins, args, strict=True):
            dst[:] = np.asarray(a, dtype=float).reshape(-1, order="F")
        self.trigger()
        self.calls += 1
        return self.outs

    def call_with_U(self, U: np.ndarray) -> list[np.ndarray]:
        """Evaluate with only the U input (slot 1) rewritten; the others are already in place."""
        self.ins[1][:] = U.reshape(-1, order="F")
        self.trigger()
        self.calls += 1
        return self.outs


@dataclass
class _Problem:
    """One solve's data after the set-up: lifted state, parameters, bounds, the initial inputs."""

    xi0: np.ndarray
    u_prev: np.ndarray
    fix_u0: np.ndarray | None
    tail: tuple  # (LAM, REF, WTS, OBS, W, XTER, KIN): the compiled functions' inputs after U
    hitch_max: float
    yaw_max0: float
    U_lb: np.ndarray
    U_ub: np.ndarray
    U: np.ndarray
    cold: bool


class MPC:
    """``MPC(params, f_omega, e_omega, n_w, cfg)``; ``solve(...) -> MPCSolution``."""

    def __init__(
        self,
        params: SystemParams,
        f_omega: ca.Function,
        e_omega: ca.Function,
        n_w: int,
        cfg: MPCConfig | None = None,
        label: str = "",
        glue: str | None = None,
    ) -> None:
        """``label``: what a first-time compile names ("platform_trolley / nominal"; default the trailer).
        ``glue``: "auto", "c" or "python" (None: ``TRAILER_TWIN_MPC``; nav.mpc.native)."""
        self.params = params
        self.cfg = cfg = cfg or MPCConfig()
        self.model = TrailerModel(params, f_omega, e_omega, n_w, cfg.n_f, cfg.dt_s)
        self.layout = self.model.layout
        self.circles = BodyCircles.from_params(params, cfg.vehicle_circles, cfg.trailer_circles)
        self.ocp = build_ocp(self.model, cfg, self.circles)
        # one-time code generation + C compile (a cache miss) or library load: timed so a run can
        # report it apart from its loop (nav.loop.runner: setup_s, mpc_codegen_s)
        t_build = time.perf_counter()
        n_compiled = BUILD_COUNT["compiled"]
        fns, self.code_key, self.library = compile_functions(
            [self.ocp.lin, self.ocp.evaluate], cfg.compile_flags, label=label or str(params.trailer)
        )
        self._lin = _Compiled(fns["mpc_lin"])
        self._eval = _Compiled(fns["mpc_eval"], ins=self._lin.ins)  # the same inputs as lin
        nx, nu, N = self.layout.nx, self.layout.nu, cfg.N
        self.condenser = Condenser(
            nx,
            nu,
            N,
            self.ocp.idx_cost_stage,
            self.ocp.idx_cost_term,
            self.ocp.idx_con_stage,
            self.ocp.idx_con_term,
            self.ocp.row_hitch,
            self.ocp.row_yaw,
            self.ocp.rows_obs,
            cfg.obstacle_rows if cfg.mode is MPCMode.NAVIGATION else 0,
            cfg.qp_solver,
            cfg.slack_l1,
            cfg.slack_l2,
            cfg.levenberg,
        )
        self._bounds_from(params, cfg)
        self.n_w = int(n_w)
        self._U_warm: np.ndarray | None = None  # (nu, N)
        self._direction = 1  # of the warm start
        self._native: NativeCondenser | None = None  # the compiled glue in use (None: numpy)
        self._native_built: NativeCondenser | None = None
        self._memos: dict[str, tuple] = {}
        self.glue = "c" if native.available(glue) else "python"
        self.codegen_s = time.perf_counter() - t_build
        self.codegen_compiled = BUILD_COUNT["compiled"] > n_compiled

    def _bounds_from(self, params: SystemParams, cfg: MPCConfig) -> None:
        """Bounds (7f-g and U): geometry and limits from SystemParams, tightened by the config."""
        self.u_lb = np.zeros(INPUT_DIM)
        self.u_ub = np.zeros(INPUT_DIM)
        self.u_lb[IV], self.u_ub[IV] = cfg.v_min_m_s, min(cfg.v_max_m_s, params.max_speed_m_s)
        steer = params.max_steer_rad if cfg.steer_max_rad is None else min(cfg.steer_max_rad, params.max_steer_rad)
        steer_rate = (
            params.max_steer_rate_rad_s
            if cfg.steer_rate_max_rad_s is None
            else min(cfg.steer_rate_max_rad_s, params.max_steer_rate_rad_s)
        )
        self.u_lb[IDELTA], self.u_ub[IDELTA] = -steer, steer
        self.rate = np.zeros(INPUT_DIM)
        ramp = getattr(params, "max_accel_m_s2", None)  # the actuator's bound (the MJCF), if known
        accel = [a for a in (cfg.accel_max_m_s2, ramp) if a is not None]
        if not accel:
            raise ValueError(
                "MPC: no acceleration bound (MPCConfig.accel_max_m_s2 and SystemParams.max_accel_m_s2 are both None)"
            )
        self.rate[IV] = min(accel) * cfg.dt_s
        self.rate[IDELTA] = steer_rate * cfg.dt_s
        self.hitch_max_rad = params.hitch_limit_rad * cfg.hitch_margin
        self.yaw_max_rad_s = cfg.yaw_rate_max_rad_s
        # reverse segments: |v| <= v_max_reverse (MPCConfig; 0 = this MPC never reverses)
        self.v_rev_max_m_s = min(float(cfg.v_max_reverse_m_s), float(params.max_speed_m_s))

    # -- helpers -----------------------------------------------------------------------------------------
    @property
    def glue(self) -> str:
        """Which glue runs around the compiled linearisation: "c" (nav.mpc.native) or "python" (numpy)."""
        return "c" if self._native is not None else "python"

    @glue.setter
    def glue(self, value: str) -> None:
        if value not in ("c", "python"):
            raise ValueError(f"MPC.glue must be 'c' or 'python', got {value!r}")
        if value == "python":
            self._native = None
            return
        if self._native_built is None:
            lin_outs = dict(zip(self._lin.f.name_out(), self._lin.outs, strict=True))
            self._native_built = NativeCondenser(self.condenser, lin_outs, self._lin.ins[1], self.yaw_max_rad_s)
        self._native = self._native_built

    def reset_warm_start(self) -> None:
        self._U_warm = None

    @property
    def compiled_calls(self) -> int:
        """How many times the compiled linearisation was evaluated (for reuse checks)."""
        return self._lin.calls

    def _obstacles(self, obstacles, x0: np.ndarray, velocities=None) -> np.ndarray:
        """OBS (3, M (N + 1)): every circle's predicted position at stages k = 0..N (ocp docstring),
        ``c_k = c + v k dt`` from its velocity estimate (constant-velocity prediction; zero: static)."""
        M, N, dt = self.cfg.M, self.cfg.N, self.cfg.dt_s
        out = np.zeros((3, M))
        vel = np.zeros((2, M))
        # far-away dummies (r = 0), spread so no two coincide
        out[0, :] = x0[IX] + self.cfg.dummy_offset_m + np.arange(M)
        out[1, :] = x0[IY] + self.cfg.dummy_offset_m
        if obstacles is not None:
            ob = np.asarray(obstacles, dtype=float)
            if ob.ndim != 2 or ob.shape[1] != 3:
                raise ValueError(f"MPC.solve: obstacles must have shape (m, 3) [x, y, r], got {ob.shape}")
            if velocities is None:
                vv = np.zeros((ob.shape[0], 2))
            else:
                vv = np.asarray(velocities, dtype=float)
                if vv.shape != (ob.shape[0], 2):
                    raise ValueError(
                        f"MPC.solve: obstacle_velocities must have shape ({ob.shape[0]}, 2), got {vv.shape}"
                    )
            good = np.all(np.isfinite(ob), axis=1)  # drop rows a perception glitch left non-finite
            vv = np.where(np.isfinite(vv), vv, 0.0)
            ob, vv = ob[good], vv[good]
            if ob.shape[0] > M:  # keep the M nearest to the rear axle
                d = np.hypot(ob[:, 0] - x0[IX], ob[:, 1] - x0[IY]) - ob[:, 2]
                keep = np.argsort(d, kind="stable")[:M]
                ob, vv = ob[keep], vv[keep]
            out[:, : ob.shape[0]] = ob.T
            vel[:, : ob.shape[0]] = vv.T
        k = np.arange(N + 1)
        stages = np.repeat(out[:, None, :], N + 1, axis=1)  # (3, N + 1, M)
        stages[0:2] += vel[:, None, :] * (k * dt)[None, :, None]
        return stages.reshape(3, (N + 1) * M)

    def _check(self, name: str, a, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(a, dtype=float)
        if arr.shape != shape:
            raise ValueError(f"MPC.solve: {name} must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"MPC.solve: {name} contains non-finite values")
        return arr

    # -- the solve ---------------------------------------------------------------------------------------
    def solve(
        self,
        x_hist,
        u_hist,
        ref_xy,
        x_ter,
        obstacles=None,
        s_e: float = 0.0,
        sigma_w: float = 0.0,
        w_res=None,
        lambdas=None,
        obstacle_velocities=None,
        direction: int = 1,
        hitch_max_rad: float | None = None,
    ) -> MPCSolution:
        t0 = time.perf_counter()
        c0 = time.thread_time()  # CPU time of this thread: separates preemption from work
        pb = self._problem(
            x_hist, u_hist, ref_xy, x_ter, obstacles, s_e, sigma_w, w_res, lambdas, obstacle_velocities, direction
        )
        if hitch_max_rad is not None:  # never tighter than the current |theta| (see _problem)
            theta0 = abs(float(pb.xi0[IPSI] - pb.xi0[IZETA]))
            pb.hitch_max = max(min(self.hitch_max_rad, float(hitch_max_rad)), theta0)
        timing = {"setup_ms": (time.perf_counter() - t0) * 1e3, "lin_ms": 0.0, "condense_ms": 0.0, "qp_ms": 0.0}
        n_iters = max(self.cfg.sqp_iters, self.cfg.cold_start_sqp_iters) if pb.cold else self.cfg.sqp_iters
        U, ok, status, soft, slack_max, iters, qp_status = self._sqp(pb, timing, n_iters)
        if ok and not np.all(np.isfinite(U)):
            ok, status = False, "non-finite step"
        if not ok:
            U = self._fallback_inputs(pb.u_prev, pb.fix_u0, pb.U_lb, pb.U_ub)
            self._U_warm = None
        else:
            # the speed's sign is the direction of travel: a QP solution a solver tolerance outside its
            # speed bound (seen: -1.7e-28 m/s forward) is projected onto it (u_0 fixed by eq. 7c stays)
            k0 = 0 if pb.fix_u0 is None else 1
            U[IV, k0:] = np.clip(U[IV, k0:], pb.U_lb[IV, k0:], pb.U_ub[IV, k0:])
            self._U_warm = U.copy()
            if soft:
                status = "ok (soft constraints active)" if slack_max > 1e-6 else "ok"
        tr = time.perf_counter()
        if self._native is not None:  # lin's inputs are the eval's: only U changed
            X, cost, hs, ht = self._unpack_eval(self._eval.call_with_U(U))
        else:
            X, cost, hs, ht = self._unpack_eval(self._eval(pb.xi0, U, *pb.tail))
        timing["rollout_ms"] = (time.perf_counter() - tr) * 1e3
        hx = np.concatenate([hs[1:], ht[None]], axis=0)
        rows_obs = self.ocp.rows_obs
        u_pred = U.T.copy()
        return MPCSolution(
            u0=(u_pred[1] if pb.fix_u0 is not None else u_pred[0]).copy(),
            x_pred=X[:, :STATE_DIM].copy(),
            u_pred=u_pred,
            status=status if ok else "fallback: " + status,
            solve_ms=(time.perf_counter() - t0) * 1e3,
            cost=float(cost),
            ok=ok,
            iterations=iters,
            soft=soft,
            max_slack=slack_max,
            fallback=not ok,
            min_obstacle_distance_m=float(np.min(hx[:, rows_obs])) if hx[:, rows_obs].size else float("inf"),
            max_abs_hitch_rad=float(np.max(np.abs(hx[:, self.ocp.row_hitch]))),
            info={**timing, "qp_status": qp_status, "glue": self.glue, "cpu_ms": (time.thread_time() - c0) * 1e3},
        )

    def _problem(
        self, x_hist, u_hist, ref_xy, x_ter, obstacles, s_e, sigma_w, w_res, lambdas, obstacle_velocities, direction
    ) -> _Problem:
        """Check the inputs (one clear ValueError each) and set up one solve's data."""
        cfg, lay, N, n_f = self.cfg, self.layout, self.cfg.N, self.cfg.n_f
        x_hist = self._check("x_hist", x_hist, (n_f + 1, STATE_DIM))
        u_hist = np.asarray(u_hist, dtype=float)
        if u_hist.shape not in ((n_f, INPUT_DIM), (n_f + 1, INPUT_DIM)):
            raise ValueError(f"MPC.solve: u_hist must have shape ({n_f}, 2) or ({n_f + 1}, 2), got {u_hist.shape}")
        fix_u0 = None
        if u_hist.shape[0] == n_f + 1:
            fix_u0 = self._check("u_hist", u_hist, (n_f + 1, INPUT_DIM))[-1].copy()
            u_hist = u_hist[:n_f]
        u_hist = self._check("u_hist", u_hist, (n_f, INPUT_DIM))
        if not (np.isfinite(s_e) and np.isfinite(sigma_w)):
            raise ValueError(f"MPC.solve: s_e and sigma_w must be finite, got {s_e}, {sigma_w}")
        ref_in = np.asarray(ref_xy, dtype=float)
        ref_cols = ref_in.shape[1] if ref_in.ndim == 2 and ref_in.shape[1] in (2, 3) else 2
        ref_in = self._check("ref_xy", ref_xy, (N + 1, ref_cols))
        x_ter = self._check("x_ter", x_ter, (STATE_DIM,)).copy()
        w = np.zeros(self.n_w) if w_res is None else self._check("w_res", w_res, (self.n_w,))
        if direction not in (1, -1):
            raise ValueError(f"MPC.solve: direction must be 1 (forward) or -1 (reverse), got {direction!r}")
        if direction < 0 and self.v_rev_max_m_s <= 0.0:
            raise ValueError("MPC.solve: direction=-1 but MPCConfig.v_max_reverse_m_s is 0 (no reverse driving)")
        if direction != self._direction:  # the shifted solution of the other direction is no warm start
            self._U_warm = None
            self._direction = direction
        xi0 = lay.lift(x_hist, u_hist)
        u_prev = xi0[lay.prev_input()]
        # x_ter angles to the branch nearest the current (unwrapped) angles
        for i in (IPSI, IZETA):
            x_ter[i] = xi0[i] + np.mod(x_ter[i] - xi0[i] + np.pi, 2.0 * np.pi) - np.pi
        obs = self._obstacles(obstacles, xi0, obstacle_velocities)
        if lambdas is None:
            lam = self._memo("lam", float(s_e), lambda: np.asarray(cfg.lambda_e(float(s_e)))[None, :])  # eq. 8
        else:  # any per-step weights, e.g. the adaptive weighting (training.residual): same parameter
            lam = np.clip(self._check("lambdas", lambdas, (N,)), 0.0, 1.0)[None, :]
        scale = cfg.obstacle_cost_reverse_scale if direction < 0 else 1.0
        wts = self._memo("wts", (float(sigma_w), scale), lambda: weight_vector(cfg, float(sigma_w), scale))
        ref = self._reference(ref_in, xi0, direction)
        kin = np.full((1, N), 1.0 if direction < 0 else 0.0)  # the omega row's model (module docstring)
        # bounds relative to a measured state that is already outside them (7f-g stay feasible:
        # the hitch bound is never tighter than the current |theta|, the k = 0 yaw-rate bound
        # never tighter than the yaw rate of the input being applied)
        hitch_max = max(self.hitch_max_rad, abs(float(xi0[IPSI] - xi0[IZETA])))
        yaw_prev = abs(float(u_prev[IV] * np.tan(u_prev[IDELTA]) / self.params.wheelbase_m))
        U_lb, U_ub = self._stage_bounds(u_prev, ref[REF_SPEED, :N], direction)
        U, cold = self._initial_inputs(u_prev, ref[REF_SPEED, :N], U_lb, U_ub, fix_u0)
        return _Problem(
            xi0=xi0,
            u_prev=u_prev,
            fix_u0=fix_u0,
            tail=(lam, ref, wts, obs, w, x_ter, kin),
            hitch_max=hitch_max,
            yaw_max0=max(self.yaw_max_rad_s, yaw_prev),
            U_lb=U_lb,
            U_ub=U_ub,
            U=U,
            cold=cold,
        )

    def _memo(self, name: str, key, make):
        """The compiled glue's set-up keeps the last value per parameter (the loop's s_e and sigma_w
        change rarely); the numpy path recomputes every solve, as it always has (the baseline)."""
        if self._native is None:
            return make()
        hit = self._memos.get(name)
        if hit is None or hit[0] != key:
            hit = (key, make())
            self._memos[name] = hit
        return hit[1]

    def _initial_inputs(self, u_prev, v_ref, U_lb, U_ub, fix_u0) -> tuple[np.ndarray, bool]:
        """(U (nu, N), cold): the previous solution shifted by one sample, or a cold-start guess."""
        cfg, U_warm = self.cfg, self._U_warm
        if U_warm is not None:
            U = np.concatenate([U_warm[:, 1:], U_warm[:, -1:]], axis=1)
        elif cfg.mode is MPCMode.TRACKING and u_prev[IV] < cfg.restart_v_m_s:
            # tracking: cold start from standstill (first call, after a fallback) from a forward
            # guess. Navigation keeps v = 0: its loop replans after a fallback, and a robot that
            # starts up slowly lets perception confirm the walls before it moves.
            U = self._forward_guess(u_prev, v_ref)
        else:  # cold start while moving: hold the input being applied
            U = np.tile(np.clip(u_prev, self.u_lb, self.u_ub)[:, None], (1, self.cfg.N))
        U = np.clip(U, U_lb, U_ub)
        if fix_u0 is not None:
            U[:, 0] = fix_u0  # eq. 7c (may lie outside the box: it is a measurement)
        return U, U_warm is None

    def _linearise(self, pb: _Problem, U: np.ndarray, timing: dict) -> dict:
        """The compiled linearisation at U, then the condensing (compiled glue or numpy)."""
        ta = time.perf_counter()
        if self._native is not None:
            out = None
            self._lin.call_with_U(U)  # the other inputs were written once per solve (_sqp)
        else:
            out = self._unpack_lin(self._lin(pb.xi0, U, *pb.tail))
        tb = time.perf_counter()
        if out is None:
            assert self._native is not None
            d = self._native.condense()
        else:
            d = self.condenser.build(
                out, U, pb.U_lb, pb.U_ub, self.rate, pb.u_prev, pb.hitch_max, self.yaw_max_rad_s, pb.fix_u0, pb.yaw_max0
            )
        timing["lin_ms"] += (tb - ta) * 1e3
        timing["condense_ms"] += (time.perf_counter() - tb) * 1e3
        return d

    def _sqp(self, pb: _Problem, timing: dict, n_iter: int):
        """Gauss-Newton SQP steps from ``pb.U``: -> (U, ok, status, soft, max_slack, iterations, qp_status)."""
        cfg, N, nu = self.cfg, self.cfg.N, self.layout.nu
        status, ok, soft, slack_max, iters, qp_status = "ok", True, False, 0.0, 0, ""
        U = pb.U
        if self._native is not None:  # write the solve's inputs and bounds once
            ta = time.perf_counter()
            for dst, a in zip(self._lin.ins, (pb.xi0, U, *pb.tail), strict=True):
                dst[:] = np.asarray(a, dtype=float).reshape(-1, order="F")
            self._native.set_bounds(pb.u_prev, self.rate, pb.U_lb, pb.U_ub, pb.hitch_max, pb.yaw_max0, pb.fix_u0)
            timing["setup_ms"] += (time.perf_counter() - ta) * 1e3
        try:
            for it in range(n_iter):
                d = self._linearise(pb, U, timing)
                tc = time.perf_counter()
                res = None
                if cfg.soft_strategy == "hard_first":
                    res = self.condenser.solve_hard(d)
                if res is None or not res.ok:
                    res = self.condenser.solve_soft(d)
                timing["qp_ms"] += (time.perf_counter() - tc) * 1e3
                qp_status = res.status
                iters = it + 1
                if not res.ok:
                    ok, status = False, f"qp failed: {res.status}"
                    break
                soft = soft or res.soft
                slack_max = max(slack_max, float(np.max(res.slack, initial=0.0)))
                step = res.dU.reshape(N, nu).T
                U = U + step
                if np.max(np.abs(step)) < cfg.sqp_tol:
                    break
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:  # solver-side failure
            ok, status = False, f"solver error: {str(exc).splitlines()[0][:120]}"
        return U, ok, status, soft, slack_max, iters, qp_status

    def _reference(self, ref_in: np.ndarray, xi0: np.ndarray, direction: int = 1) -> np.ndarray:
        """REF (4, N+1): points, path heading (on zeta_0's branch) and the speed into the next point.
        In reverse (``direction`` -1) the polyline's tangent points along the travel, opposite to
        the heading of the train: the heading is the tangent turned by pi."""
        N, dt = self.cfg.N, self.cfg.dt_s
        out = np.zeros((REF_ROWS, N + 1))
        xy = ref_in[:, :2]
        out[REF_XY, :] = xy.T
        seg = np.diff(xy, axis=0)
        dist = np.hypot(seg[:, 0], seg[:, 1])
        out[REF_SPEED, :N] = dist / dt
        if ref_in.shape[1] == 3:
            head = np.unwrap(ref_in[:, 2])
        else:  # tangent of the polyline; where it does not move, the last known tangent (or zeta_0)
            head = np.full(N + 1, np.nan)
            moving = dist > 1e-6
            head[:N][moving] = np.arctan2(seg[moving, 1], seg[moving, 0]) + (np.pi if direction < 0 else 0.0)
            # forward fill: index of the last known value at or before k (0 = zeta_0 in front)
            known = np.concatenate(([float(xi0[IZETA])], head))
            idx = np.maximum.accumulate(np.where(np.isnan(known), 0, np.arange(N + 2)))
            head = np.unwrap(known[idx[1:]])
        # branch nearest the current trailer yaw (zeta is unwrapped)
        z0 = float(xi0[IZETA])
        head = head + (z0 + np.mod(head[0] - z0 + np.pi, 2.0 * np.pi) - np.pi - head[0])
        out[REF_HEADING, :] = head
        return out

    def _stage_bounds(self, u_prev: np.ndarray, v_ref: np.ndarray, direction: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Input bounds per stage ``(lb (nu, N), ub (nu, N))``. Tracking mode: v_k >=
        tracking_min_speed_fraction v*_k, reachable from the last input at the acceleration bound
        (so never infeasible). Reverse (``direction`` -1): v_k in [-v_max_reverse, 0]. Either
        direction: a speed bound the applied speed lies beyond (the first ticks after a cusp) is
        relaxed to what the acceleration bound reaches from it by stage k."""
        N = self.cfg.N
        lb = np.tile(self.u_lb[:, None], (1, N))
        ub = np.tile(self.u_ub[:, None], (1, N))
        if direction < 0:
            lb[IV], ub[IV] = -self.v_rev_max_m_s, 0.0
        frac = self.cfg.tracking_min_speed_fraction
        reach = self.rate[IV] * np.arange(1, N + 1)
        v0 = float(u_prev[IV])
        if self.cfg.mode is MPCMode.TRACKING and frac > 0.0 and direction > 0:
            v_min = np.minimum(np.minimum(frac * np.asarray(v_ref, dtype=float), v0 + reach), self.u_ub[IV])
            lb[IV] = np.maximum(lb[IV], v_min)
        lb[IV] = np.minimum(lb[IV], v0 + reach)  # v0 above ub: ramps down at the acceleration bound
        ub[IV] = np.maximum(ub[IV], v0 - reach)
        return lb, ub

    def _forward_guess(self, u_prev: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
        """A feasible forward input guess (nu, N): v ramped at the acceleration bound from the last
        input towards the reference speed, steering held."""
        N = self.cfg.N
        U = np.tile(np.clip(u_prev, self.u_lb, self.u_ub)[:, None], (1, N)).astype(float)
        v = float(U[IV, 0])
        dv = float(self.rate[IV])
        for k in range(N):
            target = float(np.clip(v_ref[k], self.u_lb[IV], self.u_ub[IV]))
            v = v + float(np.clip(target - v, -dv, dv))
            U[IV, k] = v
        return U

    def _fallback_inputs(self, u_prev: np.ndarray, fix_u0, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
        """Brake, hold steering (held over the horizon so x_pred shows the stop)."""
        u = np.clip(u_prev, lb[:, 0], ub[:, 0]).copy()
        u[IV] = self.cfg.fallback_v_m_s
        U = np.tile(u[:, None], (1, self.cfg.N))
        if fix_u0 is not None:
            U[:, 0] = fix_u0
        return U

    # -- output unpacking (column-major CasADi blocks -> numpy stacks) ---------------------------------
    def _unpack_lin(self, o: list[np.ndarray]) -> dict:
        nx, nu, N = self.layout.nx, self.layout.nu, self.cfg.N
        ncs = len(self.ocp.idx_cost_stage)
        nct = len(self.ocp.idx_cost_term)
        nhc = len(self.ocp.idx_con_stage)
        nhtc = len(self.ocp.idx_con_term)
        nh = o[5].size // N
        nht = o[9].size
        return {
            "X": o[0].reshape(N + 1, nx),
            "A": o[1].reshape(N, nx, nx).transpose(0, 2, 1),
            "B": o[2].reshape(N, nu, nx).transpose(0, 2, 1),
            "Hs": o[3].reshape(N, ncs, ncs).transpose(0, 2, 1),
            "gs": o[4].reshape(N, ncs),
            "hs": o[5].reshape(N, nh),
            "Jhs": o[6].reshape(N, nhc, nh).transpose(0, 2, 1),
            "Ht": o[7].reshape(nct, nct).T,
            "gt": o[8].reshape(nct),
            "ht": o[9].reshape(nht),
            "Jht": o[10].reshape(nhtc, nht).T,
            "cost": float(o[11][0]),
        }

    def _unpack_eval(self, o: list[np.ndarray]):
        nx, N = self.layout.nx, self.cfg.N
        nh = o[2].size // N
        return (o[0].reshape(N + 1, nx).copy(), float(o[1][0]), o[2].reshape(N, nh).copy(), o[3].copy())
