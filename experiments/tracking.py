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
training.residual "Adaptive weighting"). The twin is a specimen of ``EvalConfig.gap`` (twin.gap: the reality gap
the nominal model never saw) and runs with the robot's error sources
(``EvalConfig.errors``, twin.latency) and the stack compensates their mean latencies in the
MPC's initial state and the residual's frames (nav.compensation) when
``EvalConfig.latency_compensation`` is on.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nav.compensation import compensate_history
from nav.io.twin_io import TwinIO
from nav.io.types import Command
from nav.loop.reference import PathTracker, sample_reference
from nav.mpc import MPC, MPCConfig, MPCMode
from training.casadi_model import nominal_casadi, residual_casadi
from training.residual import OnlineResidual, ResidualConfig
from twin.config import TwinConfig
from twin.geometry import trailer_xy, vehicle_pose_from_trailer_pose
from twin.params import system_params
from twin.state import IDELTA, INPUT_DIM, IV

from .config import EvalConfig
from .metrics import tracking_errors
from .records import TrackingDetails, TrackingErrors
from .registry import ModelKind
from .trajectories import figure_eight, min_turn_radius_m

_FINISH_M = 0.3  # the lap is done when the trailer's projection is this close to the path's end
_SLOWDOWN_M = 1.5  # reference speed ramps down over the last metres (stop at the end of the lap)
_CREEP_M_S = 0.1
_STALL_S = 15.0  # give up (incomplete) when the trailer advanced less than _STALL_PROGRESS_M in this time
_STALL_PROGRESS_M = 0.5


@dataclass
class TrackingRun:
    trailer: str
    model: ModelKind
    errors: TrackingErrors  # distance of the true trailer point to the figure-8
    trailer_xy: np.ndarray  # (T, 2) true trailer point
    ref_xy: np.ndarray  # (K, 2)
    details: TrackingDetails


def build_tracking_mpc(params, model, res, cfg: EvalConfig):
    """The paper's MPC in tracking mode with this model's CasADi twin (f) and the residual (e, w)."""
    e_fn = residual_casadi(res)
    mcfg = MPCConfig(mode=MPCMode.TRACKING, horizon=cfg.horizon.replace(n_f=model.n_f, dt_s=model.dt_s))
    return MPC(params, nominal_casadi(model), e_fn, int(e_fn.size1_in(1)), mcfg)


def _twin_config(trailer: str, ref: np.ndarray, params, cfg: EvalConfig) -> TwinConfig:
    """The twin with the vehicle placed so that its trailer point starts on the reference."""
    start = vehicle_pose_from_trailer_pose(np.asarray(ref[0]), params)
    return TwinConfig(
        trailer=trailer,
        payload_kg=cfg.tracking_payload_kg,
        friction=cfg.friction,
        lidar=False,
        start=(float(start[0]), float(start[1]), float(start[2])),
        seed=cfg.seed,
        errors=cfg.errors,
        gap=cfg.gap,
    )


def _residual(model, kind: ModelKind, cfg: EvalConfig) -> OnlineResidual:
    # nominal: the learner never trains (e = 0, s_e = 0) but still reports sigma_f, which the MPC
    # uses as sigma_w to scale Q_u / Q_du (exactly what `nav run --residual off` feeds it).
    res_cfg = ResidualConfig(
        horizon=cfg.horizon,
        steps_per_update=(ResidualConfig().steps_per_update if kind.learns else 0),
        weighting=kind.weighting,
    )
    return OnlineResidual(model, res_cfg)


def _latencies(cfg: EvalConfig) -> tuple[float, float, float, float]:
    """(pose, IMU, command latency, servo lag) that nav.compensation shifts the frames over."""
    if not cfg.latency_compensation:
        return (0.0, 0.0, 0.0, 0.0)
    src = cfg.errors
    servo = src.steer_servo_tau_s if cfg.servo_compensation else 0.0
    return (src.pose_latency_s, src.imu_latency_s, src.command_latency_s, servo)


@dataclass
class _Lap:
    """The closed loop of one lap and what it logs."""

    io: Any  # nav.io.types.RobotIO with ground_truth()
    mpc: Any  # nav.mpc.MPC or a test's stand-in
    res: OnlineResidual
    kind: ModelKind
    params: Any  # twin.params.SystemParams
    tracker: PathTracker
    cfg: EvalConfig
    n_f: int
    lat: tuple[float, float, float, float]
    xy: list = field(default_factory=list)
    solve_ms: list = field(default_factory=list)
    s_e_log: list = field(default_factory=list)
    cmds: list = field(default_factory=list)
    progress: list = field(default_factory=list)
    hitch: list = field(default_factory=list)
    fails: int = 0
    jackknifed: bool = False
    finished: bool = False
    stalled: bool = False

    def run(self, max_ticks: int) -> None:
        n_f = self.n_f
        obs = self.io.reset()
        x_hist: deque[np.ndarray] = deque([obs.state.copy()] * (n_f + 1), maxlen=n_f + 1)
        u_hist: deque[np.ndarray] = deque([np.zeros(INPUT_DIM)] * max(n_f, 1), maxlen=max(n_f, 1))
        u = np.zeros(INPUT_DIM)
        for _ in range(max_ticks):
            if self._done(obs):
                break
            xh, u = self._control(obs, x_hist, u_hist, u)
            self.res.observe(xh[-1], u)  # the compensated frame: where u starts to act
            obs = self.io.send(Command(t_s=obs.t_s, v_m_s=float(u[IV]), delta_rad=float(u[IDELTA])))
            x_hist.append(obs.state.copy())
            u_hist.append(u.copy())

    def _done(self, obs) -> bool:
        """Log this tick's true trailer point and progress; True when the lap ends here."""
        gt = self.io.ground_truth()
        self.xy.append(np.asarray(trailer_xy(gt.state_true, self.params), dtype=float))
        if gt.jackknife:
            self.jackknifed = True
            return True
        # progress from the projection of the *measured* trailer point (the stack never sees truth)
        s0, _ = self.tracker.project(np.asarray(trailer_xy(obs.state, self.params), dtype=float))
        self.progress.append(s0)
        self.hitch.append(abs(float(obs.hitch_angle_rad)))
        if s0 >= self.tracker.length_m - _FINISH_M:
            self.finished = True
            return True
        back = int(round(_STALL_S / self.params.control_dt_s))
        if len(self.progress) > back and s0 - self.progress[-1 - back] < _STALL_PROGRESS_M:
            self.stalled = True
            return True
        return False

    def _control(self, obs, x_hist: deque, u_hist: deque, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One MPC solve on the reference sampled from the trailer's projection; the command."""
        n, dt_s = self.cfg.horizon_n, self.params.control_dt_s
        # [x_r*, y_r*, path heading]: the heading feeds MPCConfig.Q_yaw_ref (tracking mode)
        ref_win, _ = sample_reference(
            self.tracker,
            self.progress[-1],
            n,
            dt_s,
            self.cfg.eight.speed_m_s,
            _SLOWDOWN_M,
            _CREEP_M_S,
            v_now_m_s=float(obs.input_meas[IV]),
        )
        self.res.update()
        s_e = self.kind.s_e(self.res)
        sigma_w = float(self.res.sigma_w) if np.isfinite(self.res.sigma_w) else 0.0
        t0 = time.perf_counter()
        # u_hist = u_{t-n_f}..u_{t-1}: u_0 is free and is applied over the next tick (lock-step twin)
        n_f = self.n_f
        uh = np.asarray(u_hist)[-n_f:] if n_f else np.zeros((0, INPUT_DIM))
        xh = compensate_history(np.asarray(x_hist), uh, dt_s, float(self.params.wheelbase_m), *self.lat)
        sol = self.mpc.solve(
            xh,
            uh,
            ref_win[:, :3],
            np.zeros(5),
            None,
            s_e=s_e,
            sigma_w=sigma_w,
            w_res=self.res.weights_flat(),
            lambdas=self.kind.lambdas(self.res, n),
        )
        self.solve_ms.append((time.perf_counter() - t0) * 1e3)
        if bool(getattr(sol, "ok", False)):
            u = np.asarray(sol.u0, dtype=float).copy()
        else:
            self.fails += 1
            u = np.array([0.0, u_prev[IDELTA]])
        self.s_e_log.append(s_e)
        self.cmds.append(u.copy())
        return xh, u

    def details(self, ref: np.ndarray, path: np.ndarray) -> TrackingDetails:
        dt_s = self.params.control_dt_s
        cmds = np.asarray(self.cmds)
        return TrackingDetails(
            ticks=int(path.shape[0]),
            completed=bool(self.finished),
            progress_fraction=float(max(self.progress, default=0.0) / self.tracker.length_m),
            lap_time_s=float(path.shape[0] * dt_s),
            lap_time_nominal_s=float(ref.shape[0] * dt_s),
            solver_failures=int(self.fails),
            max_abs_hitch_rad=float(max(self.hitch, default=0.0)),
            steer_rate_rms_rad_s=float(np.sqrt(np.mean(np.diff(cmds[:, IDELTA]) ** 2)) / dt_s)
            if len(self.cmds) > 2
            else 0.0,
            jackknife=bool(self.jackknifed),
            stalled=bool(self.stalled),
            mpc_ms_median=float(np.median(self.solve_ms)) if self.solve_ms else float("nan"),
            mpc_ms_p99=float(np.percentile(self.solve_ms, 99)) if self.solve_ms else float("nan"),
            s_e_fraction=float(np.mean(self.s_e_log)) if self.s_e_log else 0.0,
            ref_min_radius_m=min_turn_radius_m(ref),
            ref_length_m=float(np.sum(np.hypot(*np.diff(ref[:, :2], axis=0).T))),
            speed_m_s=self.cfg.eight.speed_m_s,
            payload_kg=self.cfg.tracking_payload_kg,
            errors_on=bool(self.cfg.errors.enabled),
            latency_compensation=bool(self.cfg.latency_compensation and any(v > 0 for v in self.lat)),
            gap=self.cfg.gap.name,
        )


def run_tracking(
    trailer: str, model_kind: str, model, cfg: EvalConfig, io_factory=None, mpc_factory=None
) -> TrackingRun:
    """One closed-loop figure-8 run; returns the Table-I statistics and the tracked path."""
    kind = ModelKind.parse(model_kind)
    params = system_params(trailer, cfg.tracking_payload_kg)
    ref = figure_eight(cfg.eight, params.control_dt_s)
    io = (io_factory or TwinIO)(_twin_config(trailer, ref, params, cfg))
    params = getattr(io, "params", params)
    res = _residual(model, kind, cfg)
    mpc = (mpc_factory or build_tracking_mpc)(params, model, res, cfg)
    lap = _Lap(io, mpc, res, kind, params, PathTracker.from_poses(ref), cfg, model.n_f, _latencies(cfg))
    try:
        lap.run(max_ticks=int(2.0 * ref.shape[0]) + 50)
    finally:
        close = getattr(io, "close", None)
        if close:
            close()
    path = np.asarray(lap.xy)
    errors = TrackingErrors(**tracking_errors(path, ref[:, :2]))
    return TrackingRun(trailer, kind, errors, path, ref[:, :2], lap.details(ref, path))
