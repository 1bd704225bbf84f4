"""Solver-independent settings of the paper's MPC (Sec. V, eq. 7-10).

The paper fixes N, dt, n_f and n_c (their values are typed once, in ``twin.paper``) and leaves every
weight, bound and margin open; each value below is named and its reason is given next to it. In a
``nav run`` n_f and dt_s are the model checkpoint's and n_c, N are shared with the online residual
(``nav.config.resolve_config`` derives and checks them; the stack never replaces a field). Geometry (wheelbase, hitch
offsets, footprints, mechanical limits) is *not* here: it is read from ``twin.params.SystemParams``.

What changes at run time (references, obstacles, residual weights, s_e, sigma_w) is a parameter
of the generated code and never triggers a rebuild; so are the cost weights and d_safe (an MPCConfig
that differs only in those reuses the cached library). Structural fields (N, n_f, M, circle
counts, mode, dt) change the generated code, whose hash keys the on-disk cache (nav.mpc.codegen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from twin import paper


@dataclass(frozen=True)
class MPCConfig:
    # --- horizon and model (paper Sec. VI-A/B) -------------------------------------------------
    N: int = paper.HORIZON_N  # prediction steps
    dt_s: float = paper.CONTROL_DT_S  # step = LiDAR / replanning period (10 Hz)
    n_f: int = paper.N_F  # history frames in the MLP feature (n_f + 1 frames)
    n_c: int = paper.N_C  # cutoff step of lambda_e(k) (eq. 8)

    # --- objective mode -------------------------------------------------------------------------
    # "navigation": eq. 7a (l_t + l_s + l_i + l_o) with obstacle constraints (7e).
    # "tracking": the Table-I experiment: ||x_r - x_r*||^2_{Q_ref} on the trailer point, no obstacle
    #   cost or constraint (Sec. VI-C). l_i is kept (small) so the Gauss-Newton Hessian stays
    #   positive definite in the inputs; hitch and yaw-rate bounds stay.
    mode: Literal["navigation", "tracking"] = "navigation"

    # --- weights (diagonals; units make each term ~1 at a typical error) ------------------------
    # Q_t on [x_f, y_f, psi, zeta, omega]: 1 / (0.1 m)^2 on position so the horizon end is pulled
    # to the goal within ~0.1 m, 1 / (0.3 rad)^2 on the yaws (the goal heading matters less than
    # position far away, and a heavy yaw weight makes RTI steps large), small on omega (x_ter has 0).
    Q_t: tuple[float, float, float, float, float] = (20.0, 20.0, 5.0, 5.0, 0.1)
    # Q_ref on the rear-axle (navigation) or trailer point (tracking) error [x, y]: 1 / (0.3 m)^2 ~
    # 10 per stage; summed over 29 stages it dominates l_t unless the goal is inside the horizon.
    Q_ref: tuple[float, float] = (10.0, 10.0)
    # Q_u on [v, delta]: a small pull of the inputs to zero (eq. 7a l_i). Small on v so the robot does
    # not stall (0.1 at v = 1 m/s costs 0.1 per stage against ~10 per stage for 0.1 m lag).
    Q_u: tuple[float, float] = (0.1, 0.5)
    # Q_du on [dv, ddelta] per step (navigation mode): 1 / (0.45 m/s)^2 and 1 / (0.18 rad)^2 -> smooth
    # commands, the castor trailers need it (paper Sec. V-C). The steering entry: the weight that
    # smoothed the slalom's steering without a sluggish hitch (docs/navigation.md, "MPC weights").
    Q_du: tuple[float, float] = (5.0, 30.0)
    # Q_du in mode="tracking" (the Table-I experiment, whose figures were measured with it): kept at
    # 1 / (0.45 m/s)^2 and 1 / (0.22 rad)^2, the value before the navigation one was raised.
    Q_du_tracking: tuple[float, float] = (5.0, 20.0)
    # Q_ddu on the change of the input rate [v_k - 2 v_{k-1} + v_{k-2}, same for delta] (k = 0 uses
    # the applied history: the lifted frames hold u_{-1}, u_{-2}); navigation mode only (the
    # tracking experiment keeps the paper's objective). Not in the paper: real-time iteration with
    # the exponential obstacle cost made the commands chatter tick to tick. 1 / (0.2 m/s)^2 = 25 and
    # 1 / (0.105 rad)^2 ~ 90 per step (measurements: docs/navigation.md, "MPC weights").
    Q_ddu: tuple[float, float] = (25.0, 90.0)
    # --- tracking-mode terms (mode="tracking" only; ignored in navigation) -------------------------
    # The paper's tracking objective is ||x_r - x_r*||^2_Qref alone. Steering moves the trailer point
    # the wrong way first (the hitch sits l_fh behind the rear axle: non-minimum phase), and with the
    # reference re-sampled each tick from the trailer's projection the objective has no memory of
    # lost time. So once a swinging castor trailer lies off the path with the rig pointing away
    # from it, v = 0 can be the true optimum of the horizon problem (docs/navigation.md, "Tracking
    # mode"). Q_yaw_ref |zeta_k - heading*_k|^2: the trailer's yaw to the path heading at x_r*_k
    # tells the horizon which way the trailer must point, which the position error alone cannot see
    # in 3 s. 1 / (2 rad)^2 = 0.25, the lightest weight that finished every lap; heavier ones fight
    # the position term (a castor trailer's yaw is not the path tangent: side slip).
    Q_yaw_ref: float = 0.25
    # Q_v_ref |v_k - v*_k|^2, v*_k = reference speed (spacing of x_r*_k / dt): 1 / (0.32 m/s)^2 = 10.
    # Standing through the horizon at v* = 0.6 m/s costs 30 * 10 * 0.36 ~ 110; a 0.03 m/s mismatch
    # (vehicle vs trailer-point speed on the eight's 3 m radius) costs 0.01 per stage.
    Q_v_ref: float = 10.0
    # Q_sway |v_k tan(delta_k) / l - omega_zeta,k|^2 (the hitch rate: zero in a steady turn, the
    # trailer's swing relative to the vehicle otherwise). Off: it did not help the under-damped
    # flight case and cost steering authority (docs/navigation.md, "MPC weights").
    Q_sway: float = 0.0
    # Q_zeta_reverse |zeta_k - zeta*_k|^2 on reverse stages (navigation mode; zeta*: the planned
    # trailer yaw, REF_HEADING): the trailer leads when backing up and its hitch angle is unstable;
    # with the rear-axle position error alone the vehicle held the line while the trailer
    # jackknifed to the hitch bound. The position term of a reverse stage is the trailer's axle (it
    # leads). 5 = 1 / (0.45 rad)^2: lighter lets the hitch peak higher, heavier holds zeta straight
    # with the axle off the line (measured: docs/navigation.md, "Reverse segments").
    Q_zeta_reverse: float = 5.0
    # A speed floor v_k >= fraction * v*_k (reachable from the applied speed at accel_max, so never
    # infeasible; 0 where the reference stops at the end of the lap) makes standstill infeasible
    # rather than only costly. 1/3: the MPC may slow to 0.2 m/s at v* = 0.6 m/s to let a swinging
    # trailer settle.
    tracking_min_speed_fraction: float = 1.0 / 3.0
    # sigma_w scaling law (paper: "diagonal entries scale with sigma_w"): every sigma_w-scaled
    # weight is multiplied by  s(sigma_w) = 1 + sigma_w / sigma_w_ref.  sigma_w is the MSE of omega
    # (rad/s)^2 of the weighted model over the last n_e steps; sigma_w_ref = 1e-3 (rad/s)^2 is
    # an RMSE of ~0.03 rad/s, the error of a well-trained nominal model on seen trailers, so a good
    # model keeps the base weights and a 10x worse one (RMSE 0.1 rad/s) gets ~11x smoother inputs
    # and a wider obstacle berth. The floor 1 keeps l_o active for a perfect model (paper's
    # lambda sigma_w would vanish at sigma_w = 0).
    sigma_w_ref: float = 1e-3

    # --- obstacle cost l_o (eq. 7a, Sec. V-C), per circle pair, scaled by s(sigma_w) ---------------
    lambda_f: float = 2.0  # vehicle circles: cost 2 at contact with the d_safe margin
    lambda_r: float = 2.0  # trailer circles
    gamma_f_m: float = 0.25  # decay length: negligible (< 2 %) beyond ~1 m clearance
    gamma_r_m: float = 0.25
    # On reverse solves l_o is scaled by this (the hard constraint 7e and d_safe unchanged). The planner
    # keeps reverse paths PlannerConfig.reverse_margin_m = 0.45 m off the map, so a reverse path runs
    # along a wall at a clearance where l_o's full weight still pulls, and the MPC crept back far
    # below the planned speed (docs/navigation.md, "MPC weights").
    obstacle_cost_reverse_scale: float = 0.1

    # --- constraints ------------------------------------------------------------------------------
    d_safe_m: float = 0.10  # eq. 10 safety distance: pose noise (~cm) + one tick of tracking error
    # hitch bound |theta| <= hitch_limit_rad * hitch_margin (7f): stay 15 % inside the mechanical
    # limit read from SystemParams so a model error does not reach the jackknife stop.
    hitch_margin: float = 0.85
    # yaw-rate bound |v tan(delta) / l| <= (7g): 1.0 rad/s, a comfortable turn rate of a small
    # Ackermann robot at ~1 m/s that keeps castor trailers from whipping around.
    yaw_rate_max_rad_s: float = 1.0
    v_min_m_s: float = 0.0  # forward segments: v >= 0 (the learned model is valid forward only)
    # Reverse segments (solve(direction=-1), a rigid-axle trailer's plan): v in [-v_max_reverse, 0],
    # predicted with the kinematic trailer (nav.mpc.model). 0.4 m/s: the planner times reverse
    # segments at PlannerConfig.reverse_speed_m_s = 0.3 m/s and the loop's reference runs at it; the
    # bound leaves the MPC a third more to catch up a lag. Backing up, the hitch angle's unstable mode
    # grows as exp(|v| t / l_pivot): 1.22 m for the trolley gives a time constant of 3 s at 0.4 m/s,
    # 30 control periods, well inside what a 10 Hz loop with a 3 s horizon can hold. 0 = never reverse.
    v_max_reverse_m_s: float = 0.4
    # v_max: min(this, SystemParams.max_speed_m_s); 1.0 m/s is the paper's low-speed transport.
    v_max_m_s: float = 1.0
    # |dv| <= accel_max dt per step (rate bound in U): None = the drive's speed ramp read from the
    # MJCF (SystemParams.max_accel_m_s2); a number tightens it (the smaller of the two is used).
    accel_max_m_s2: float | None = None
    # steering angle / rate bounds: None = the mechanical limits in SystemParams (max_steer_rad,
    # max_steer_rate_rad_s); a number tightens them (the smaller of the two is used).
    steer_max_rad: float | None = None
    steer_rate_max_rad_s: float | None = None

    # --- obstacles --------------------------------------------------------------------------------
    # The one owner of the obstacle slots: perception hands over its M nearest circles, padded with
    # dummies dummy_offset_m away (NavStack passes both to nav.perception.Perception).
    M: int = 10  # obstacle circles per solve (parameter slots, >= 10); padded with far dummies
    vehicle_circles: int = 3  # twin.geometry covers: 3 x (L/3) slices keep r close to half-width
    trailer_circles: int = 2
    # Constraint screening: eq. 9 is one min over all (body circle, obstacle) pairs; per stage the
    # QP keeps the ``obstacle_rows`` pairs with the smallest current distance as linear rows
    # (the dropped pairs are farther than every kept one; all pairs stay in l_o). 8 = the
    # per-stage count measured on the benchmark problem (docs/benchmarks.md).
    obstacle_rows: int = 8
    dummy_offset_m: float = 1.0e3  # padding obstacles sit this far from the robot, r = 0

    # --- soft constraints (exact penalty) ---------------------------------------------------------
    # One slack per stage shared by that stage's obstacle, hitch and yaw-rate rows, penalised
    # linearly (exact L1 penalty over stages) plus a tiny quadratic so the QP stays strictly convex.
    # 1e4 per metre / radian exceeds any multiplier of the hard problem at these weights, so the
    # soft solution equals the hard one whenever the hard one is feasible.
    slack_l1: float = 1.0e4
    slack_l2: float = 1.0e2

    # --- solver (RTI) -----------------------------------------------------------------------------
    sqp_iters: int = 1  # real-time iteration: one Gauss-Newton SQP step per sample (as ACADOS RTI)
    sqp_tol: float = 1e-6  # stop early when the step's inf-norm is below this (only if sqp_iters > 1)
    # A cold start (first solve, after a fallback or reset_warm_start) has no previous solution to
    # shift, and one Gauss-Newton step from a guess can land far from the optimum (seen in a 2 m
    # corridor: the first step swung the horizon towards a wall and RTI followed it). As ACADOS
    # users do, converge the first solve with a few full SQP steps, then continue with RTI.
    cold_start_sqp_iters: int = 5
    levenberg: float = 1e-6  # added to the Hessian diagonal (keeps the dense Cholesky well posed)
    qp_solver: str = "daqp"  # CasADi conic plugin for the condensed dense QP
    # "soft_only": always solve the slack QP; "hard_first": try the (smaller) hard QP first and fall
    # back to the slack QP when it is infeasible (same solution by exactness, faster when feasible).
    soft_strategy: Literal["hard_first", "soft_only"] = "hard_first"
    # fallback command when the QP fails: brake to v = 0, hold the last steering angle
    fallback_v_m_s: float = 0.0
    # Tracking mode, cold start from standstill (first call, after a fallback brake or a reset, last
    # v below this): the warm start is a forward guess (v ramped at accel_max to the reference speed, steering held)
    # instead of v = 0, where v tan(delta) makes the GN steering sensitivity vanish; so a fallback
    # never becomes a permanent stop.
    restart_v_m_s: float = 0.05
    compile_flags: tuple[str, ...] = field(default=("-O2", "-fPIC", "-shared"))

    def __post_init__(self) -> None:
        checks = {
            "N": self.N >= 2,
            "dt_s": self.dt_s > 0.0,
            "n_f": self.n_f >= 0,
            "n_c": self.n_c >= 1,
            "M": self.M >= 1,
            "obstacle_rows": self.obstacle_rows >= 1,
            "sqp_iters": self.sqp_iters >= 1,
            "cold_start_sqp_iters": self.cold_start_sqp_iters >= 1,
            "hitch_margin": 0.0 < self.hitch_margin <= 1.0,
            "sigma_w_ref": self.sigma_w_ref > 0.0,
            "mode": self.mode in ("navigation", "tracking"),
            "v_max_reverse_m_s": self.v_max_reverse_m_s >= 0.0,
            "obstacle_cost_reverse_scale": self.obstacle_cost_reverse_scale >= 0.0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"MPCConfig: invalid {', '.join(bad)}")

    def sigma_scale(self, sigma_w: float) -> float:
        """The sigma_w scaling law s(sigma_w) = 1 + sigma_w / sigma_w_ref (see ``sigma_w_ref``)."""
        s = float(sigma_w)
        if not math.isfinite(s) or s < 0.0:
            s = 0.0
        return 1.0 + s / self.sigma_w_ref

    def lambda_e(self, s_e: float) -> list[float]:
        """eq. 8 for k = 0..N-1 at this config's n_c (training.residual.lambda_schedule, the one copy)."""
        from training.residual import lambda_schedule

        return [float(v) for v in lambda_schedule(s_e, self.n_c, self.N)]
