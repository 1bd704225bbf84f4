"""Experiment 1, model generalization (paper Sec. VI-C, Fig. 'generalization' (a)-(f)).

The vehicle drives a scripted course of straights and 90 deg turns open loop in the twin (no MPC,
so every model sees the same trajectory), through :class:`nav.io.TwinIO` like the navigation stack
(nav reaches the twin only through nav.io). Because the drive is open loop it does not depend on the
models, so it is recorded first (:func:`drive_course`) and the models are scored on the log
(:func:`score_drive`), tick by tick exactly as the navigation loop (nav.loop.runner) runs them:

    tick k:  res.update()        (learns on frames 0..k-1; s_e, sigma from those only)
             predict from k      (measured history k-n_f..k, inputs applied at k..k+N-1)
             res.observe(x_k, u_k)

so the residual that predicts from tick k is the very one navigation would hand the MPC at tick k,
and nothing after tick k (no omega_{k+1}) has reached it. Ticks before ``cfg.score_from_tick`` (the
residual's warm-up, see :class:`EvalConfig`) are driven and learned from but not scored. From each
tick the hybrid model is unrolled 1..N steps three ways: nominal f, unweighted f + e, weighted
f + lambda_e(k) e (eq. 7d, eq. 8 with the residual's own s_e at that tick). The RMSE of omega_zeta
per prediction step over all ticks is the paper's curve. The weighted model for other cut-off steps
n_c comes from the same unroll (ablation).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from nav.io import Command, TwinIO
from training.features import frame_features
from training.residual import OnlineResidual, ResidualConfig
from twin import TRAILERS
from twin.config import PushConfig, TwinConfig
from twin.params import SystemParams, system_params
from twin.state import IDELTA, IOMEGA, IV

from .config import Condition, EvalConfig
from .metrics import block_bootstrap_rmse, future_windows, rmse_per_step
from .records import Curves, GeneralizationDetails
from .rolling import predict_variants, variant_lambdas
from .trajectories import turn_course_inputs, turn_patches

_CURVES = ("nominal", "unweighted", "weighted", "adaptive")  # the curves of metrics.json


@dataclass
class ConditionRun:
    """Everything one condition produced (arrays for plots, lists for JSON)."""

    name: str
    rmse: dict[str, list[float]]  # variant name -> (N,) RMSE of omega_zeta per prediction step
    details: GeneralizationDetails

    def curves(self) -> Curves:
        """The curves of metrics.json: nominal, unweighted, weighted (eq. 8), adaptive."""
        return Curves(*(self.rmse[n] for n in _CURVES))

    def n_c_curves(self, n_c_ablation: tuple[int, ...]) -> dict[str, list[float]]:
        """The n_c ablation's curves: eq. 8 with each cut-off, and f + e unweighted."""
        return {str(n): self.rmse[f"weighted_nc{n}"] for n in n_c_ablation} | {"unweighted": self.rmse["unweighted"]}


def residual_fn(res):
    """The residual's ``z (B, n_in) -> e (B,)`` in numpy, as the rollout expects it."""
    fn = getattr(res, "e_omega_numpy", None)
    if fn is None:
        raise AttributeError("training.residual.OnlineResidual has no e_omega_numpy(z); the rollout needs it")
    return fn


@dataclass
class Drive:
    """One open-loop drive: measured and true states ``(T+1, 5)`` and the inputs ``(T, 2)`` applied."""

    states: np.ndarray
    truth: np.ndarray
    inputs: np.ndarray
    dt_s: float


def drive_course(io, inputs: np.ndarray) -> Drive:
    """Apply ``inputs`` one per control tick through a :class:`nav.io.types.RobotIO`.

    The measured state comes from the observations, the true state from ``io.ground_truth()``
    (judging only; NaN when the robot has none).
    """
    n_steps = inputs.shape[0]
    states = np.empty((n_steps + 1, 5))
    truth = np.full((n_steps + 1, 5), np.nan)

    def record(k: int, obs) -> None:
        states[k] = obs.state
        gt = io.ground_truth() if hasattr(io, "ground_truth") else None
        if gt is not None:
            truth[k] = gt.state_true

    obs = io.reset()
    record(0, obs)
    for k in range(n_steps):
        obs = io.send(Command(t_s=float(obs.t_s), v_m_s=float(inputs[k, IV]), delta_rad=float(inputs[k, IDELTA])))
        record(k + 1, obs)
    return Drive(
        states=states, truth=truth, inputs=np.asarray(inputs, dtype=np.float64), dt_s=float(io.params.control_dt_s)
    )


def adaptive_of(res, horizon_n: int) -> np.ndarray:
    """The residual's adaptive lambda_e(k) (training.residual; zeros for a residual without one)."""
    fn = getattr(res, "adaptive_lambdas", None)
    return np.zeros(horizon_n) if fn is None else np.asarray(fn(horizon_n), dtype=float)


class ConditionUnavailable(RuntimeError):
    """A condition this twin cannot build yet (e.g. a trailer asset or a payload field it lacks)."""


def condition_twin_config(cond: Condition, cfg: EvalConfig, params=None, inputs=None):
    """The :class:`twin.config.TwinConfig` of one condition (payload placement, turn patches, pushes,
    the robot's error sources, the evaluation's reality gap); ConditionUnavailable when the twin lacks what it
    needs."""
    if cond.trailer not in TRAILERS:
        raise ConditionUnavailable(f"trailer {cond.trailer!r} is not in this twin (valid: {', '.join(TRAILERS)})")
    # TwinConfig.payload_position_m = (along, across, height of the stack's base above the mount)
    height = 0.0 if cond.payload_height_m is None else float(cond.payload_height_m)
    kw: dict = dict(
        trailer=cond.trailer,
        payload_kg=cond.payload_kg,
        friction=cfg.friction,
        lidar=False,
        seed=cfg.seed,
        payload_position_m=(*(float(v) for v in cond.payload_offset_m), height),
        errors=cfg.errors,
        gap=cfg.gap,
    )
    if cond.push_rate_hz > 0.0:
        kw["push"] = PushConfig(rate_hz=cond.push_rate_hz, force_n=cond.push_force_n)
    if cond.turn_friction is not None and params is not None and inputs is not None:
        kw["friction_patches"] = turn_patches(
            inputs, params, params.control_dt_s, TwinConfig().start, cond.turn_friction
        )
    return TwinConfig(**kw)


def score_drive(
    model, drive: Drive, res, cfg: EvalConfig
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """Rolling predictions of every variant from every tick, with the residual learning online.

    Returns ``(preds {variant: (T, N)} (NaN where no full window), starts (M,), s_e (T,),
    update_ms (T,))``. Tick order as in navigation (module docstring).
    """
    states, inputs = drive.states, drive.inputs
    n_steps = inputs.shape[0]
    horizon_n, n_f = cfg.horizon_n, model.n_f
    e_fn = residual_fn(res)
    s_e = np.zeros(n_steps)
    update_ms = np.zeros(n_steps)
    names, _ = variant_lambdas(0.0, horizon_n, cfg.n_c_ablation)
    names = names + ["weighted", "adaptive"]
    preds = {n: np.full((n_steps, horizon_n), np.nan) for n in names}
    starts = []
    for k in range(n_steps):
        t0 = time.perf_counter()
        res.update()  # learns on frames 0..k-1 only
        update_ms[k] = 1e3 * (time.perf_counter() - t0)
        s_e[k] = float(res.s_e)
        if k >= n_f and k + horizon_n <= n_steps:
            hist = frame_features(states[k - n_f : k + 1], inputs[k - n_f : k + 1])
            fut = inputs[k + 1 : k + horizon_n]
            vnames, lam = variant_lambdas(s_e[k], horizon_n, cfg.n_c_ablation)
            lam = np.vstack([lam, variant_lambdas(s_e[k], horizon_n, (cfg.n_c,))[1][-1], adaptive_of(res, horizon_n)])
            omega = predict_variants(model, hist, fut, e_fn, lam)
            for name, row in zip(vnames + ["weighted", "adaptive"], omega, strict=False):
                preds[name][k] = row
            starts.append(k)
        res.observe(states[k], inputs[k])  # frame (x_k, u_k): u_k is applied from t_k on
    return preds, np.asarray(starts, dtype=int), s_e, update_ms


def _default_residual(cfg: EvalConfig):
    def make(model) -> OnlineResidual:
        # eq. 8 drives s_e; the adaptive weights are tracked beside it from the same residual
        return OnlineResidual(model, ResidualConfig(horizon=cfg.horizon, track_adaptive=True))

    return make


def _course_twin_config(cond: Condition, cfg: EvalConfig) -> TwinConfig:
    """The condition's twin config; friction patches sit on the course's turns, so a condition with
    them needs the course (and so the params) first."""
    if cond.turn_friction is None:
        return condition_twin_config(cond, cfg)
    condition_twin_config(cond, cfg)  # ConditionUnavailable before the params are read
    p0 = system_params(cond.trailer, cond.payload_kg)
    return condition_twin_config(cond, cfg, p0, turn_course_inputs(p0, cfg.course, p0.control_dt_s))


def _drive(io, model, cfg: EvalConfig) -> Drive:
    """The turn course through ``io`` (closed afterwards), checked against the model's dt."""
    try:
        params: SystemParams = io.params
        dt_s = params.control_dt_s
        if abs(dt_s - model.dt_s) > 1e-9:
            raise ValueError(f"twin control_dt_s={dt_s} differs from the model's dt_s={model.dt_s}")
        return drive_course(io, turn_course_inputs(params, cfg.course, dt_s))
    finally:
        close = getattr(io, "close", None)
        if close is not None:
            close()


def run_condition(cond: Condition, model, cfg: EvalConfig, residual_factory=None, io_factory=None) -> ConditionRun:
    """Drive the turn course with one trailer/payload and score the rolling predictions.

    ``residual_factory(model) -> OnlineResidual`` and ``io_factory(TwinConfig) -> RobotIO`` (with
    ``params`` and, for the ground-truth cross-check, ``ground_truth()``) default to the real ones
    (:class:`nav.io.TwinIO`); tests pass their own.
    """
    io = (io_factory or TwinIO)(_course_twin_config(cond, cfg))
    drive = _drive(io, model, cfg)
    residual = (residual_factory or _default_residual(cfg))(model)
    preds, starts, s_e, update_ms = score_drive(model, drive, residual, cfg)
    return _score(cond.name, drive, preds, starts, s_e, update_ms, cfg)


def _score(name, drive: Drive, preds, starts, s_e, update_ms, cfg: EvalConfig) -> ConditionRun:
    """RMSE per step from tick ``score_from_tick`` on, the full-course and other-truth cross-checks,
    and the bootstrap noise of the curve differences."""
    states, truth, inputs = drive.states, drive.truth, drive.inputs
    n_steps, horizon_n = inputs.shape[0], cfg.horizon_n
    ref, other = (states, truth) if cfg.truth == "measured" else (truth, states)
    scored = starts[starts >= cfg.score_from_tick]  # after the residual's warm-up (EvalConfig.score_from_tick)
    if scored.size == 0:
        raise ValueError(
            f"the course has {n_steps} ticks; nothing is left to score after score_from_tick={cfg.score_from_tick}"
        )
    target_all = future_windows(ref[:, IOMEGA], starts, horizon_n)
    full = {n: rmse_per_step(preds[n][starts], target_all)[[0, -1]].tolist() for n in _CURVES}
    target = future_windows(ref[:, IOMEGA], scored, horizon_n)
    rmse = {n: rmse_per_step(preds[n][scored], target).tolist() for n in preds}
    err2 = {n: (preds[n][scored] - target) ** 2 for n in _CURVES}
    # the other convention as a cross-check (measured <-> ground truth): k = 1 and k = N only
    target_o = future_windows(other[:, IOMEGA], scored, horizon_n)
    cross = {n: rmse_per_step(preds[n][scored], target_o)[[0, -1]].tolist() for n in _CURVES[:3]}
    details = GeneralizationDetails(
        ticks=int(n_steps),
        windows=int(scored.size),
        score_from_tick=int(cfg.score_from_tick),
        rmse_full_course_k1_kN=full,
        duration_s=float(n_steps * drive.dt_s),
        s_e_fraction=float(s_e.mean()) if s_e.size else 0.0,
        omega_std=float(np.std(ref[:, IOMEGA])),
        max_abs_hitch_rad=float(np.max(np.abs(frame_features(states[:-1], inputs)[:, 0]))),
        residual_update_ms_median=float(np.median(update_ms)) if update_ms.size else float("nan"),
        noise=curve_noise(err2, cfg.noise_block_ticks, cfg.noise_reps, cfg.seed),
        errors_on=bool(cfg.errors.enabled),
        gap=cfg.gap.name,
        cross_check_key="rmse_vs_" + ("true" if cfg.truth == "measured" else "measured") + "_k1_kN",
        cross_check=cross,
    )
    return ConditionRun(name=name, rmse=rmse, details=details)


def curve_noise(err2: dict[str, np.ndarray], block_ticks: int, reps: int, seed: int) -> dict:
    """Noise of the curve differences that the Must-show checks, by a paired moving-block bootstrap.

    ``err2[v]`` are the squared errors ``(M, N)`` of variant v per scored window (consecutive ticks).
    Blocks of ``block_ticks`` consecutive windows are drawn with replacement (the same blocks for
    every variant: paired) until M windows are in; per draw and step k, RMSE_a - RMSE_b. Returns,
    per pair, the observed difference and the bootstrap standard deviation, each ``(N,)``:
    ``weighted_minus_nominal``, ``unweighted_minus_nominal``, and ``adaptive_minus_best`` (best =
    the lower of nominal and unweighted at each k, chosen on the observed curves).
    """
    boot = block_bootstrap_rmse(err2, block_ticks, reps, seed)  # {v: (reps, N)}
    obs = {v: np.sqrt(np.nanmean(e, axis=0)) for v, e in err2.items()}
    best_is_f = obs["nominal"] <= obs["unweighted"]
    best_obs = np.where(best_is_f, obs["nominal"], obs["unweighted"])
    best_boot = np.where(best_is_f[None], boot["nominal"], boot["unweighted"])
    pairs = (
        ("weighted_minus_nominal", obs["weighted"], obs["nominal"], boot["weighted"], boot["nominal"]),
        ("unweighted_minus_nominal", obs["unweighted"], obs["nominal"], boot["unweighted"], boot["nominal"]),
        ("adaptive_minus_best", obs["adaptive"], best_obs, boot["adaptive"], best_boot),
    )
    out: dict = {}
    for name, a, b, ba, bb in pairs:
        out[name] = {"diff": (a - b).tolist(), "sd": np.std(ba - bb, axis=0, ddof=1).tolist()}
    out["block_ticks"], out["reps"] = int(block_ticks), int(reps)
    return out
