"""Solver-independent settings of the paper's MPC (Sec. V, eq. 7-10).

The paper fixes N, dt, n_f and n_c: they are the shared :class:`twin.paper.Horizon` record
(``MPCConfig.horizon``; in a ``nav run`` ``nav.config.resolve_config`` builds it with the model
checkpoint's n_f and dt_s and the residual's N and n_c). Every weight, bound and margin the paper
leaves open is named below with the reason for its value; the measurements behind the values are in
[docs/navigation.md](../../docs/navigation.md#mpc-settings-the-measurements-behind-the-defaults).
Geometry (wheelbase, hitch offsets, footprints, mechanical limits) is *not* here: it is read from
``twin.params.SystemParams``.

What changes at run time (references, obstacles, residual weights, s_e, sigma_w, the cost weights,
d_safe) is a parameter of the generated code and never triggers a rebuild. Structural fields
(horizon, M, circle counts, mode) change the generated code, whose hash keys the on-disk cache
(nav.mpc.codegen).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from ttutil.fields import param
from ttutil.registry import load_config
from twin.paper import PAPER_HORIZON, Horizon, HorizonView


class MPCMode(enum.StrEnum):
    """The objective (config files and the command line use the value)."""

    # eq. 7a (l_t + l_s + l_i + l_o) with the obstacle constraints (7e)
    NAVIGATION = "navigation"
    # the Table-I experiment: ||x_r - x_r*||^2_{Q_ref} on the trailer point, no obstacle cost or
    # constraint (Sec. VI-C); l_i stays (small) so the Gauss-Newton Hessian stays positive definite
    TRACKING = "tracking"


@dataclass(frozen=True)
class MPCConfig(HorizonView):
    # --- horizon and model (paper Sec. VI-A/B) -------------------------------------------------
    horizon: Horizon = param(PAPER_HORIZON, "N, n_c, n_f, dt_s: the horizon shared with the residual")

    # --- objective ------------------------------------------------------------------------------
    mode: MPCMode = param(MPCMode.NAVIGATION, "objective: navigation (eq. 7a) or tracking (Table I)")

    # --- weights (diagonals; units make each term ~1 at a typical error) ------------------------
    # 1 / (0.1 m)^2 on position pulls the horizon end to the goal within ~0.1 m; 1 / (0.3 rad)^2 on
    # the yaws (a heavy yaw weight makes RTI steps large); small on omega (x_ter has 0)
    Q_t: tuple[float, float, float, float, float] = param(
        (20.0, 20.0, 5.0, 5.0, 0.1), "terminal weights l_t on [x_f, y_f, psi, zeta, omega]", lo=0.0
    )
    # 1 / (0.3 m)^2 per stage; summed over the stages it dominates l_t until the goal is inside
    Q_ref: tuple[float, float] = param(
        (10.0, 10.0), "reference error weights on the rear axle (navigation) / trailer point (tracking) [x, y]", lo=0.0
    )
    # small on v so the robot does not stall (0.1 at 1 m/s against ~10 per stage for 0.1 m lag)
    Q_u: tuple[float, float] = param((0.1, 0.5), "input weights l_i on [v, delta]", lo=0.0)
    # 1 / (0.45 m/s)^2 and 1 / (0.18 rad)^2: smooth commands, the castor trailers need them (Sec. V-C)
    Q_du: tuple[float, float] = param((5.0, 30.0), "input-rate weights on [dv, ddelta] per step (navigation)", lo=0.0)
    # the Table-I figures were measured with it: the steering entry before the navigation one was raised
    Q_du_tracking: tuple[float, float] = param((5.0, 20.0), "input-rate weights in tracking mode", lo=0.0)
    # not in the paper: RTI with the exponential obstacle cost made the commands chatter tick to tick;
    # 1 / (0.2 m/s)^2 and 1 / (0.105 rad)^2 per step; k = 0 uses the applied history u_{-1}, u_{-2}
    Q_ddu: tuple[float, float] = param(
        (25.0, 90.0), "weights on the change of the input rate [v, delta] (navigation)", lo=0.0
    )
    # --- tracking-mode terms (mode = tracking only) -------------------------------------------
    # Steering moves the trailer point the wrong way first (non-minimum phase) and the reference is
    # re-sampled each tick, so with the position error alone standing still can be the horizon's
    # optimum once a swinging castor trailer lies off the path. These terms tell the horizon which
    # way the trailer must point and how fast to go; 1 / (2 rad)^2 = 0.25 is the lightest yaw weight
    # that finishes every lap (a castor trailer's yaw is not the path tangent: heavier ones fight
    # the position term).
    Q_yaw_ref: float = param(0.25, "tracking: weight on the trailer yaw to the path heading", lo=0.0)
    # 1 / (0.32 m/s)^2: standing through the horizon at 0.6 m/s costs ~110
    Q_v_ref: float = param(10.0, "tracking: weight on v to the reference speed", lo=0.0)
    # off: it did not help the under-damped flight case and cost steering authority
    Q_sway: float = param(0.0, "tracking: weight on the hitch rate v tan(delta) / l - omega_zeta", lo=0.0)
    # the trailer leads when backing up and its hitch angle is unstable; the reverse stages' position
    # term is the trailer's axle
    Q_zeta_reverse: float = param(5.0, "weight on the trailer yaw to the planned one on reverse stages", lo=0.0)
    # reachable from the applied speed at accel_max, so never infeasible; standstill becomes
    # infeasible rather than only costly, while a swinging trailer may still slow down to settle
    tracking_min_speed_fraction: float = param(
        1.0 / 3.0, "tracking: speed floor v_k >= fraction * v*_k", lo=0.0, hi=1.0
    )
    # every sigma_w-scaled weight is multiplied by s = 1 + sigma_w / sigma_w_ref: 1e-3 (rad/s)^2 is
    # the error of a well-trained nominal model (RMSE ~0.03 rad/s), so it keeps the base weights
    # and a 10x worse one gets ~11x smoother inputs; the floor 1 keeps l_o for a perfect model
    sigma_w_ref: float = param(
        1e-3, "sigma_w scaling law reference (paper: weights scale with sigma_w)", unit="(rad/s)^2", lo=1e-12
    )

    # --- obstacle cost l_o (eq. 7a, Sec. V-C), per circle pair, scaled by s(sigma_w) ---------------
    lambda_f: float = param(2.0, "obstacle cost of a vehicle circle at contact with the d_safe margin", lo=0.0)
    lambda_r: float = param(2.0, "obstacle cost of a trailer circle at contact", lo=0.0)
    gamma_f_m: float = param(0.25, "decay length of the vehicle's obstacle cost (< 2 % beyond ~1 m)", unit="m", lo=1e-6)
    gamma_r_m: float = param(0.25, "decay length of the trailer's obstacle cost", unit="m", lo=1e-6)
    # the planner keeps reverse paths 0.45 m off the map, where l_o's full weight makes the MPC creep
    obstacle_cost_reverse_scale: float = param(0.1, "l_o multiplier on reverse solves (7e, d_safe unchanged)", lo=0.0)

    # --- constraints ------------------------------------------------------------------------------
    d_safe_m: float = param(0.10, "eq. 10 safety distance: pose noise + one tick of tracking error", unit="m", lo=0.0)
    # stay 15 % inside the mechanical limit so a model error does not reach the jackknife stop
    hitch_margin: float = param(0.85, "hitch bound (7f) as a fraction of SystemParams' limit", lo=0.0, hi=1.0)
    # a comfortable turn rate of a small Ackermann robot at ~1 m/s that keeps castor trailers calm
    yaw_rate_max_rad_s: float = param(1.0, "yaw-rate bound |v tan(delta) / l| (7g)", unit="rad/s", lo=0.0)
    v_min_m_s: float = param(0.0, "speed floor on forward segments (the learned model is forward only)", unit="m/s")
    # the planner times reverse segments at 0.3 m/s; a third more catches up a lag. The hitch angle's
    # unstable mode grows as exp(|v| t / l_pivot): 3 s time constant at 0.4 m/s for the trolley
    v_max_reverse_m_s: float = param(
        0.4, "reverse speed bound (kinematic trailer model); 0 = never reverse", unit="m/s", lo=0.0
    )
    v_max_m_s: float = param(
        1.0, "speed bound: min(this, SystemParams.max_speed_m_s), paper's low speed", unit="m/s", lo=0.0
    )
    accel_max_m_s2: float | None = param(
        None, "|dv| <= accel_max dt per step; None = the MJCF's speed ramp (the smaller is used)", unit="m/s^2", lo=0.0
    )
    steer_max_rad: float | None = param(None, "steering bound; None = SystemParams.max_steer_rad", unit="rad", lo=0.0)
    steer_rate_max_rad_s: float | None = param(
        None, "steering-rate bound; None = SystemParams.max_steer_rate_rad_s", unit="rad/s", lo=0.0
    )

    # --- obstacles --------------------------------------------------------------------------------
    # the one owner of the obstacle slots: NavStack hands M and dummy_offset_m to nav.perception
    M: int = param(10, "obstacle circles per solve (parameter slots), padded with far dummies", lo=1)
    vehicle_circles: int = param(3, "circles covering the vehicle (3 slices keep r near half-width)", lo=1)
    trailer_circles: int = param(2, "circles covering the trailer", lo=1)
    # eq. 9 is one min over all pairs; the dropped pairs are farther than every kept one and all
    # pairs stay in l_o (8: the per-stage count measured on the benchmark problem, docs/benchmarks.md)
    obstacle_rows: int = param(8, "nearest (body circle, obstacle) pairs kept as linear rows per stage", lo=1)
    dummy_offset_m: float = param(1.0e3, "distance of the padding obstacles (r = 0)", unit="m", lo=0.0)

    # --- soft constraints (exact penalty) ---------------------------------------------------------
    # one slack per stage shared by its obstacle, hitch and yaw-rate rows; 1e4 exceeds any multiplier
    # of the hard problem, so the soft solution equals the hard one whenever that is feasible
    slack_l1: float = param(1.0e4, "L1 slack penalty per metre / radian", lo=0.0)
    slack_l2: float = param(1.0e2, "quadratic slack penalty (keeps the QP strictly convex)", lo=0.0)

    # --- solver (RTI) -----------------------------------------------------------------------------
    sqp_iters: int = param(1, "Gauss-Newton SQP steps per sample (1 = real-time iteration)", lo=1)
    sqp_tol: float = param(1e-6, "stop early when the step's inf-norm is below this (sqp_iters > 1)", lo=0.0)
    # a cold start has no solution to shift, and one step from a guess can land far off (seen in a
    # 2 m corridor); as ACADOS users do, converge it with a few full SQP steps, then RTI
    cold_start_sqp_iters: int = param(5, "SQP steps of a cold start (first solve, after a fallback)", lo=1)
    levenberg: float = param(1e-6, "added to the Hessian diagonal (keeps the dense Cholesky well posed)", lo=0.0)
    qp_solver: str = param("daqp", "CasADi conic plugin for the condensed dense QP")
    # hard_first: same solution by exactness, faster when the hard QP is feasible
    soft_strategy: Literal["hard_first", "soft_only"] = param(
        "hard_first", "hard_first: the hard QP, the slack QP when infeasible; soft_only: always the slack QP"
    )
    fallback_v_m_s: float = param(0.0, "fallback command's speed when the QP fails (steering held)", unit="m/s")
    # from standstill v tan(delta) makes the GN steering sensitivity vanish: a forward guess keeps a
    # fallback from becoming a permanent stop
    restart_v_m_s: float = param(
        0.05, "tracking: below this speed a cold start's warm start is a forward guess", unit="m/s", lo=0.0
    )
    compile_flags: tuple[str, ...] = param(("-O2", "-fPIC", "-shared"), "C compiler flags of the generated code")

    def __post_init__(self) -> None:
        if isinstance(self.mode, str) and not isinstance(self.mode, MPCMode):
            if self.mode not in set(MPCMode):
                raise ValueError(f"MPCConfig: invalid mode {self.mode!r} (one of {', '.join(MPCMode)})")
            object.__setattr__(self, "mode", MPCMode(self.mode))
        checks = {
            "horizon (a Horizon with N >= 2)": isinstance(self.horizon, Horizon) and self.horizon.N >= 2,
            "M": self.M >= 1,
            "obstacle_rows": self.obstacle_rows >= 1,
            "sqp_iters": self.sqp_iters >= 1,
            "cold_start_sqp_iters": self.cold_start_sqp_iters >= 1,
            "hitch_margin": 0.0 < self.hitch_margin <= 1.0,
            "sigma_w_ref": self.sigma_w_ref > 0.0,
            "mode": isinstance(self.mode, MPCMode),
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
        from training.residual import lambda_schedule  # lazy: torch; nav.mpc does not need it otherwise

        return [float(v) for v in lambda_schedule(s_e, self.n_c, self.N)]


# The registry of MPC modes: each mode's default config (``load("tracking", d_safe_m=0.2)``).
MODES: dict[MPCMode, Callable[[], MPCConfig]] = {
    MPCMode.NAVIGATION: MPCConfig,
    MPCMode.TRACKING: lambda: MPCConfig(mode=MPCMode.TRACKING),
}


def load(name: str | MPCMode, **overrides: Any) -> MPCConfig:
    """The default config of mode ``name`` (the enum or its value) with ``overrides`` replaced."""
    return load_config(MODES, name, "MPC mode", **overrides)
