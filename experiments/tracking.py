"""Experiment 2, trailer trajectory tracking (paper Sec. VI-C, Table I, Fig. 'tracking').

The trailer point x_r tracks a figure-8 with the MPC in tracking mode (``MPCConfig(mode="tracking")``:
stage cost ||x_r - x_r*_k||^2_Qref, no obstacle cost or constraint), closed loop in the twin through
:class:`nav.io.TwinIO`. Each tick the reference x_r*_0..N is sampled along the figure-8 from the
projection of the measured trailer point, at the reference speed (as ``nav.loop`` samples its
path): a trailer that falls behind is not asked to catch up with a clock-driven target (which a
forward-only vehicle can only do by cutting across, or not at all), so the error measures how
well the model predicts where the trailer goes. Progress is checked separately: a run that does
not finish the lap within twice its nominal time is reported as incomplete. Two models as the MPC's model constraint
(eq. 7d): ``nominal`` (lambda_e = 0; the residual only measures sigma_f for the sigma_w scaling, as
``nav run --residual off`` does), ``weighted`` (online residual, lambda_e(k) from eq. 8) and
``adaptive`` (online residual, lambda_e(k) per step from its measured k-step error,
training.residual "Adaptive weighting"). The twin runs with the robot's error sources
(``EvalConfig.errors``, twin.latency) and the stack compensates their mean latencies in the
MPC's initial state and the residual's frames (nav.compensation) when
``EvalConfig.latency_compensation`` is on.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from twin.state import IDELTA, INPUT_DIM, IV

from .config import EvalConfig
from .metrics import tracking_errors
from .trajectories import figure_eight, min_turn_radius_m

MODELS: tuple[str, ...] = ("nominal", "weighted", "adaptive")
_FINISH_M = 0.3  # the lap is done when the trailer's projection is this close to the path's end
_SLOWDOWN_M = 1.5  # reference speed ramps down over the last metres (stop at the end of the lap)
_CREEP_M_S = 0.1
_STALL_S = 15.0  # give up (incomplete) when the trailer advanced less than _STALL_PROGRESS_M in this time
_STALL_PROGRESS_M = 0.5


@dataclass
class TrackingRun:
    trailer: str
    model: str
    errors: dict  # {"mean_m","std_m","max_m"}: distance of the true trailer point to the figure-8
    trailer_xy: np.ndarray  # (T, 2) true trailer point
    ref_xy: np.ndarray  # (K, 2)
    extras: dict = field(default_factory=dict)


def build_tracking_mpc(params, model, res, cfg: EvalConfig):
    """The paper's MPC in tracking mode with this model's CasADi twin (f) and the residual (e, w)."""
    from nav.mpc import MPC, MPCConfig, MPCMode
    from training.casadi_model import nominal_casadi, residual_casadi

    e_fn = residual_casadi(res)
    mcfg = MPCConfig(mode=MPCMode.TRACKING, horizon=cfg.horizon.replace(n_f=model.n_f, dt_s=model.dt_s))
    return MPC(params, nominal_casadi(model), e_fn, int(e_fn.size1_in(1)), mcfg)


def run_tracking(
    trailer: str, model_kind: str, model, cfg: EvalConfig, io_factory=None, mpc_factory=None
) -> TrackingRun:
    """One closed-loop figure-8 run; returns the Table-I statistics and the tracked path."""
    if model_kind not in MODELS:
        raise ValueError(f"model_kind must be one of {MODELS}, got {model_kind!r}")
    from nav.compensation import compensate_history
    from nav.io.types import Command
    from nav.loop.reference import PathTracker, sample_reference
    from training.residual import OnlineResidual, ResidualConfig, Weighting
    from twin.config import TwinConfig
    from twin.geometry import trailer_xy, vehicle_pose_from_trailer_pose
    from twin.params import system_params

    params = system_params(trailer, cfg.tracking_payload_kg)
    dt_s = params.control_dt_s
    ref = figure_eight(cfg.eight, dt_s)
    start = vehicle_pose_from_trailer_pose(np.asarray(ref[0]), params)
    twin_cfg = TwinConfig(
        trailer=trailer,
        payload_kg=cfg.tracking_payload_kg,
        friction=cfg.friction,
        lidar=False,
        start=(float(start[0]), float(start[1]), float(start[2])),
        seed=cfg.seed,
        errors=cfg.errors,
    )
    if io_factory is None:
        from nav.io.twin_io import TwinIO as io_factory  # noqa: N813
    io = io_factory(twin_cfg)
    params = getattr(io, "params", params)
    # nominal: the learner never trains (e = 0, s_e = 0) but still reports sigma_f, which the MPC
    # uses as sigma_w to scale Q_u / Q_du (exactly what `nav run --residual off` feeds it).
    res_cfg = ResidualConfig(
        horizon=cfg.horizon,
        steps_per_update=(0 if model_kind == "nominal" else ResidualConfig().steps_per_update),
        weighting=Weighting.ADAPTIVE if model_kind == "adaptive" else Weighting.EQ8,
    )
    res = OnlineResidual(model, res_cfg)
    mpc = (mpc_factory or build_tracking_mpc)(params, model, res, cfg)
    n_f, n = model.n_f, cfg.horizon_n
    src = cfg.errors
    lat = (
        (
            src.pose_latency_s,
            src.imu_latency_s,
            src.command_latency_s,
            src.steer_servo_tau_s if cfg.servo_compensation else 0.0,
        )
        if cfg.latency_compensation
        else (0.0, 0.0, 0.0, 0.0)
    )

    def comp(xh: np.ndarray, uh: np.ndarray) -> np.ndarray:  # nav.compensation (a copy when all are 0)
        return compensate_history(xh, uh, dt_s, float(params.wheelbase_m), *lat)

    tracker = PathTracker.from_poses(ref)
    speed = cfg.eight.speed_m_s
    max_ticks = int(2.0 * ref.shape[0]) + 50
    obs = io.reset()
    x_hist: deque[np.ndarray] = deque([obs.state.copy()] * (n_f + 1), maxlen=n_f + 1)
    u_hist: deque[np.ndarray] = deque([np.zeros(INPUT_DIM)] * max(n_f, 1), maxlen=max(n_f, 1))
    xy, solve_ms, s_e_log, cmds, progress, hitch = [], [], [], [], [], []
    fails = 0
    jackknifed = finished = stalled = False
    u = np.zeros(INPUT_DIM)
    try:
        for _ in range(max_ticks):
            gt = io.ground_truth()
            xy.append(np.asarray(trailer_xy(gt.state_true, params), dtype=float))
            if gt.jackknife:
                jackknifed = True
                break
            # reference from the projection of the *measured* trailer point (the stack never sees truth)
            s0, _ = tracker.project(np.asarray(trailer_xy(obs.state, params), dtype=float))
            progress.append(s0)
            hitch.append(abs(float(obs.hitch_angle_rad)))
            if s0 >= tracker.length_m - _FINISH_M:
                finished = True
                break
            back = int(round(_STALL_S / dt_s))
            if len(progress) > back and s0 - progress[-1 - back] < _STALL_PROGRESS_M:
                stalled = True
                break
            # [x_r*, y_r*, path heading]: the heading feeds MPCConfig.Q_yaw_ref (tracking mode)
            ref_win, _ = sample_reference(
                tracker, s0, n, dt_s, speed, _SLOWDOWN_M, _CREEP_M_S, v_now_m_s=float(obs.input_meas[IV])
            )
            res.update()
            s_e = int(res.s_e) if model_kind == "weighted" else (int(res.active) if model_kind == "adaptive" else 0)
            sigma_w = float(res.sigma_w) if np.isfinite(res.sigma_w) else 0.0
            t0 = time.perf_counter()
            # u_hist = u_{t-n_f}..u_{t-1}: u_0 is free and is applied over the next tick (lock-step twin)
            uh = np.asarray(u_hist)[-n_f:] if n_f else np.zeros((0, INPUT_DIM))
            xh = comp(np.asarray(x_hist), uh)
            sol = mpc.solve(
                xh,
                uh,
                ref_win[:, :3],
                np.zeros(5),
                None,
                s_e=s_e,
                sigma_w=sigma_w,
                w_res=res.weights_flat(),
                lambdas=res.lambdas(n) if model_kind == "adaptive" else None,
            )
            solve_ms.append((time.perf_counter() - t0) * 1e3)
            ok = bool(getattr(sol, "ok", False))
            if ok:
                u = np.asarray(sol.u0, dtype=float).copy()
            else:
                fails += 1
                u = np.array([0.0, u[IDELTA]])
            s_e_log.append(s_e)
            cmds.append(u.copy())
            res.observe(xh[-1], u)  # the compensated frame: where u starts to act
            obs = io.send(Command(t_s=obs.t_s, v_m_s=float(u[IV]), delta_rad=float(u[IDELTA])))
            x_hist.append(obs.state.copy())
            u_hist.append(u.copy())
    finally:
        close = getattr(io, "close", None)
        if close:
            close()
    path = np.asarray(xy)
    errs = tracking_errors(path, ref[:, :2])
    lap_nominal_s = float(ref.shape[0] * dt_s)
    return TrackingRun(
        trailer=trailer,
        model=model_kind,
        errors=errs,
        trailer_xy=path,
        ref_xy=ref[:, :2],
        extras={
            "ticks": int(path.shape[0]),
            "completed": bool(finished),
            "progress_fraction": float(max(progress, default=0.0) / tracker.length_m),
            "lap_time_s": float(path.shape[0] * dt_s),
            "lap_time_nominal_s": lap_nominal_s,
            "solver_failures": int(fails),
            "max_abs_hitch_rad": float(max(hitch, default=0.0)),
            "steer_rate_rms_rad_s": float(np.sqrt(np.mean(np.diff(np.asarray(cmds)[:, IDELTA]) ** 2)) / dt_s)
            if len(cmds) > 2
            else 0.0,
            "jackknife": bool(jackknifed),
            "stalled": bool(stalled),
            "mpc_ms_median": float(np.median(solve_ms)) if solve_ms else float("nan"),
            "mpc_ms_p99": float(np.percentile(solve_ms, 99)) if solve_ms else float("nan"),
            "s_e_fraction": float(np.mean(s_e_log)) if s_e_log else 0.0,
            "ref_min_radius_m": min_turn_radius_m(ref),
            "ref_length_m": float(np.sum(np.hypot(*np.diff(ref[:, :2], axis=0).T))),
            "speed_m_s": cfg.eight.speed_m_s,
            "payload_kg": cfg.tracking_payload_kg,
            "errors_on": bool(cfg.errors.enabled),
            "latency_compensation": bool(cfg.latency_compensation and any(v > 0 for v in lat)),
        },
    )
