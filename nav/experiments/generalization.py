"""Experiment 1, model generalization (paper Sec. VI-C, Fig. 'generalization' (a)-(f)).

The vehicle drives a scripted course of straights and 90 deg turns open loop in the twin (no MPC,
so every model sees the same trajectory). At every 10 Hz tick the online residual learns exactly as
it does in navigation (``OnlineResidual.observe`` then ``update``), and from that tick the hybrid
model is unrolled 1..N steps with the inputs that were really applied afterwards, three ways:
nominal f, unweighted f + e, and weighted f + lambda_e(k) e (eq. 7d, eq. 8 with the residual's own
s_e at that tick). The RMSE of omega_zeta per prediction step over all ticks is the paper's curve.
The weighted model for other cut-off steps n_c comes from the same unroll (ablation).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from training.features import frame_features
from twin.params import SystemParams
from twin.state import IDELTA, IOMEGA, IV

from .config import Condition, EvalConfig
from .metrics import future_windows, rmse_per_step
from .rolling import predict_variants, variant_lambdas
from .trajectories import turn_course_inputs


@dataclass
class ConditionRun:
    """Everything one condition produced (arrays for plots, lists for JSON)."""

    name: str
    rmse: dict[str, list[float]]  # variant name -> (N,) RMSE of omega_zeta per prediction step
    t_s: np.ndarray
    omega_meas: np.ndarray
    s_e: np.ndarray  # residual switch per tick
    update_ms: np.ndarray  # wall time of OnlineResidual.update per tick
    extras: dict = field(default_factory=dict)


def residual_fn(res):
    """The residual's ``z (B, n_in) -> e (B,)`` in numpy, as the rollout expects it."""
    fn = getattr(res, "e_omega_numpy", None)
    if fn is None:
        raise AttributeError("training.residual.OnlineResidual has no e_omega_numpy(z); the rollout needs it")
    return fn


def run_condition(cond: Condition, model, cfg: EvalConfig, residual_factory=None, twin_factory=None) -> ConditionRun:
    """Drive the turn course with one trailer/payload and score the rolling predictions.

    ``residual_factory(model) -> OnlineResidual`` and ``twin_factory(TwinConfig) -> Twin`` default
    to the real ones; tests pass their own.
    """
    from twin.config import TwinConfig

    if twin_factory is None:
        from twin.sim import Twin as twin_factory  # noqa: N813
    if residual_factory is None:
        from training.residual import OnlineResidual, ResidualConfig

        def residual_factory(m):
            return OnlineResidual(m, ResidualConfig(n_c=cfg.n_c))

    tw = twin_factory(
        TwinConfig(trailer=cond.trailer, payload_kg=cond.payload_kg, friction=cfg.friction, lidar=False, seed=cfg.seed)
    )
    params: SystemParams = tw.params
    dt_s = params.control_dt_s
    if abs(dt_s - model.dt_s) > 1e-9:
        raise ValueError(f"twin control_dt_s={dt_s} differs from the model's dt_s={model.dt_s}")
    inputs = turn_course_inputs(params, cfg.course, dt_s)
    n_steps = inputs.shape[0]
    horizon_n, n_f = cfg.horizon_n, model.n_f
    res = residual_factory(model)
    e_fn = residual_fn(res)

    obs = tw.reset()
    states = np.empty((n_steps + 1, 5))
    truth = np.empty((n_steps + 1, 5))
    states[0], truth[0] = obs.state, obs.state_true
    s_e = np.zeros(n_steps)
    update_ms = np.zeros(n_steps)
    names, _ = variant_lambdas(0.0, horizon_n, cfg.n_c_ablation)
    names = names + ["weighted"]
    preds = {n: np.full((n_steps, horizon_n), np.nan) for n in names}
    starts = []
    for k in range(n_steps):
        u = inputs[k]
        res.observe(states[k], u)
        t0 = time.perf_counter()
        res.update()
        update_ms[k] = 1e3 * (time.perf_counter() - t0)
        s_e[k] = float(res.s_e)
        if k >= n_f and k + horizon_n <= n_steps:
            hist = frame_features(states[k - n_f : k + 1], inputs[k - n_f : k + 1])
            fut = inputs[k + 1 : k + horizon_n]
            vnames, lam = variant_lambdas(s_e[k], horizon_n, cfg.n_c_ablation)
            lam = np.vstack([lam, variant_lambdas(s_e[k], horizon_n, (cfg.n_c,))[1][-1]])
            omega = predict_variants(model, hist, fut, e_fn, lam)
            for name, row in zip(vnames + ["weighted"], omega):
                preds[name][k] = row
            starts.append(k)
        obs = tw.step(float(u[IV]), float(u[IDELTA]))
        states[k + 1], truth[k + 1] = obs.state, obs.state_true

    ref = states if cfg.truth == "measured" else truth
    st = np.asarray(starts, dtype=int)
    target = future_windows(ref[:, IOMEGA], st, horizon_n)
    rmse = {n: rmse_per_step(preds[n][st], target).tolist() for n in names}
    # the other convention as a cross-check (measured <-> ground truth): k = 1 and k = N only
    other = truth if cfg.truth == "measured" else states
    target_o = future_windows(other[:, IOMEGA], st, horizon_n)
    cross = {n: rmse_per_step(preds[n][st], target_o)[[0, -1]].tolist() for n in ("nominal", "unweighted", "weighted")}
    t_s = np.arange(n_steps + 1) * dt_s
    return ConditionRun(
        name=cond.name,
        rmse=rmse,
        t_s=t_s,
        omega_meas=states[:, IOMEGA],
        s_e=s_e,
        update_ms=update_ms,
        extras={
            "ticks": int(n_steps),
            "windows": int(st.size),
            "duration_s": float(n_steps * dt_s),
            "s_e_fraction": float(s_e.mean()) if s_e.size else 0.0,
            "omega_std": float(np.std(ref[:, IOMEGA])),
            "max_abs_hitch_rad": float(np.max(np.abs(frame_features(states[:-1], inputs)[:, 0]))),
            "residual_update_ms_median": float(np.median(update_ms)) if update_ms.size else float("nan"),
            "rmse_vs_" + ("true" if cfg.truth == "measured" else "measured") + "_k1_kN": cross,
        },
    )


def summarize(run: ConditionRun, n_c: int) -> dict:
    """The three curves of metrics.json for one condition (DESIGN.md 'Experiments')."""
    return {"nominal": run.rmse["nominal"], "unweighted": run.rmse["unweighted"], "weighted": run.rmse["weighted"]}
