"""Experiment 3, the four transport legs (paper Sec. VI-D, Fig. 'real_world_snapshot').

Each leg is a scenario file (``scenarios/leg*.toml``) run by :func:`nav.loop.run_scenario`, exactly
as ``nav run --rerun`` would, with one more recorder beside MCAP/Rerun that keeps the time series
for the paper's last two figures: measured vs predicted omega_zeta with s_e = 1 shaded, and the
control inputs.
"""

from __future__ import annotations

import dataclasses
import glob
from pathlib import Path

import numpy as np

from nav.io.recorders import FanoutRecorder
from nav.io.twin_io import TwinIO
from nav.loop.runner import make_recorder, run_scenario
from nav.scenario import load_scenario
from ttutil.atomic import write_json_atomic
from twin import paper
from twin.state import IDELTA, IOMEGA, IV

from .config import EvalConfig
from .plots import plot_controls, plot_omega_prediction


class SeriesRecorder:
    """A :class:`nav.io.types.Recorder` that keeps what the plots need, in memory."""

    def __init__(self) -> None:
        self.obs_t: list[float] = []
        self.obs_omega: list[float] = []
        self.cmd_t: list[float] = []
        self.cmd_u: list[tuple[float, float]] = []
        self.plan_t: list[float] = []
        self.plan_omega1: list[float] = []
        self.plan_s_e: list[float] = []

    def observation(self, obs) -> None:
        self.obs_t.append(float(obs.t_s))
        self.obs_omega.append(float(obs.state[IOMEGA]))

    def command(self, cmd) -> None:
        self.cmd_t.append(float(cmd.t_s))
        self.cmd_u.append((float(cmd.v_m_s), float(cmd.delta_rad)))

    def plan(self, info) -> None:
        self.plan_t.append(float(info.t_s))
        om = np.asarray(info.omega_pred, dtype=float).reshape(-1)
        self.plan_omega1.append(float(om[0]) if om.size else float("nan"))
        self.plan_s_e.append(float(info.s_e))

    def close(self) -> None:
        pass

    def arrays(self, dt_s: float) -> dict[str, np.ndarray]:
        """Aligned series: the prediction made at t for t + dt is placed at t + dt beside the
        omega measured there."""
        t_obs = np.asarray(self.obs_t)
        om = np.asarray(self.obs_omega)
        t_pred = np.asarray(self.plan_t) + dt_s
        pred = np.full(t_obs.shape, np.nan)
        s_e = np.zeros(t_obs.shape)
        if t_pred.size and t_obs.size:
            j = np.searchsorted(t_obs, t_pred - 1e-6)
            ok = (j < t_obs.size) & (np.abs(t_obs[np.minimum(j, t_obs.size - 1)] - t_pred) < 0.5 * dt_s)
            pred[j[ok]] = np.asarray(self.plan_omega1)[ok]
            s_e[j[ok]] = np.asarray(self.plan_s_e)[ok]
        u = np.asarray(self.cmd_u).reshape(-1, 2)
        return {
            "t_s": t_obs,
            "omega_meas": om,
            "omega_pred": pred,
            "s_e": s_e,
            "cmd_t_s": np.asarray(self.cmd_t),
            "v_m_s": u[:, IV],
            "delta_rad": u[:, IDELTA],
        }


def leg_paths(cfg: EvalConfig) -> list[Path]:
    paths = sorted(Path(p) for p in glob.glob(cfg.legs_glob))
    return paths[:1] if cfg.reduced else paths


def regression_paths(cfg: EvalConfig) -> list[Path]:
    """The navigation regression courses (``EvalConfig.regression_glob``; none when it is "")."""
    return sorted(Path(p) for p in glob.glob(cfg.regression_glob)) if cfg.regression_glob else []


def run_leg(path: Path, model_dir: Path, out: Path, cfg: EvalConfig, residual: bool = True, tag: str = "") -> dict:
    """Run one leg into ``out/transport/<leg><tag>/``; plots into ``out``; returns result.json's dict."""
    sc = load_scenario(path)
    if cfg.legs_time_limit_s is not None and cfg.legs_time_limit_s < sc.time_limit_s:
        sc = dataclasses.replace(sc, time_limit_s=float(cfg.legs_time_limit_s))
    io = None
    if cfg.errors.enabled:  # the robot's error sources (twin.latency), compensated by the stack
        io = TwinIO(sc.twin_config(errors=cfg.errors))
        if cfg.latency_compensation:
            e = cfg.errors
            loop = dict(
                sc.nav.get("loop", {}),
                comp_pose_latency_s=e.pose_latency_s,
                comp_imu_latency_s=e.imu_latency_s,
                comp_cmd_latency_s=e.command_latency_s,
                comp_steer_lag_s=e.steer_servo_tau_s if cfg.servo_compensation else 0.0,
            )
            sc = dataclasses.replace(sc, nav=dict(sc.nav, loop=loop))
    run_dir = out / "transport" / f"{sc.name}{tag}"
    run_dir.mkdir(parents=True, exist_ok=True)
    series = SeriesRecorder()
    base, files = make_recorder(
        run_dir, cfg.rerun, {"scenario": sc.name, "trailer": sc.trailer, "experiment": "transport"}
    )
    result = run_scenario(
        sc, run_dir, model_dir, residual=residual, rerun=cfg.rerun, io=io, recorder=FanoutRecorder([base, series])
    )
    result = dict(result)
    result["errors_on"] = bool(cfg.errors.enabled)
    result.setdefault("outputs", {}).update(files)
    write_json_atomic(run_dir / "result.json", result)
    a = series.arrays(
        dt_s=paper.CONTROL_DT_S
        if not series.obs_t or len(series.obs_t) < 2
        else float(np.median(np.diff(series.obs_t)))
    )
    np.savez(run_dir / "series.npz", **a)  # type: ignore[arg-type]  # numpy's stub: **kwds could bind allow_pickle
    name = f"{sc.name}{tag}"
    plot_omega_prediction(
        a["t_s"],
        a["omega_meas"],
        a["omega_pred"],
        a["s_e"],
        f"{name}: {sc.trailer}",
        out / f"transport_{name}_omega.png",
    )
    plot_controls(
        a["cmd_t_s"], a["v_m_s"], a["delta_rad"], f"{name}: control inputs", out / f"transport_{name}_controls.png"
    )
    ok = np.isfinite(a["omega_pred"])
    if ok.any():
        result["omega_pred_rmse"] = float(np.sqrt(np.mean((a["omega_pred"][ok] - a["omega_meas"][ok]) ** 2)))
    return result
