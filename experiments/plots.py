"""Figures of ``make evaluate`` (matplotlib, Agg backend, PNG), laid out like the paper's."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from twin.paper import PAPER_HORIZON  # noqa: E402

_MODEL_STYLE = {
    "nominal": dict(color="tab:blue", marker="o", label="nominal f"),
    "unweighted": dict(color="tab:orange", marker="s", label="unweighted f + e"),
    "weighted": dict(color="tab:green", marker="^", label=r"weighted f + $\lambda_e$ e (eq. 8)"),
    "adaptive": dict(color="tab:red", marker="v", label=r"adaptive f + $\lambda_e(k)$ e"),
}


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def _rmse_axes(ax, curves: dict[str, list[float]], title: str, n_c: int | None) -> None:
    for name in ("nominal", "unweighted", "weighted", "adaptive"):
        if name in curves:
            y = np.asarray(curves[name], dtype=float)
            st = _MODEL_STYLE[name]
            ax.plot(
                np.arange(1, y.size + 1), y, color=st["color"], marker=st["marker"], ms=3, lw=1.2, label=st["label"]
            )
    if n_c:
        ax.axvline(n_c, color="0.6", ls="--", lw=0.8)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("prediction step")
    ax.set_ylabel(r"RMSE $\omega_\zeta$ [rad/s]")
    ax.grid(alpha=0.3)


def plot_generalization(
    curves: dict[str, list[float]], title: str, path: Path, n_c: int | None = PAPER_HORIZON.n_c
) -> Path:
    """One condition: RMSE of omega_zeta vs prediction step for the three models."""
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    _rmse_axes(ax, curves, title, n_c)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_generalization_grid(
    per_cond: dict[str, dict[str, list[float]]], titles: dict[str, str], path: Path, n_c: int | None = PAPER_HORIZON.n_c
) -> Path:
    """All conditions in one figure, panels (a)-(f) as in the paper."""
    names = list(per_cond)
    cols = 3 if len(names) > 2 else len(names)
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.0 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        _rmse_axes(ax, per_cond[name], titles.get(name, name), n_c)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    return _save(fig, path)


def plot_tracking(ref_xy: np.ndarray, paths: dict[str, np.ndarray], title: str, path: Path) -> Path:
    """Tracked trailer paths (one line per model) over the figure-8 reference."""
    ref = np.asarray(ref_xy)
    span = np.ptp(ref[:, :2], axis=0) + 1e-9
    fig, ax = plt.subplots(figsize=(7.0, max(2.5, min(7.0, 7.0 * span[1] / span[0]) + 1.0)))
    ax.plot(ref[:, 0], ref[:, 1], color="k", ls="--", lw=1.0, label="reference")
    colors = {"nominal": "tab:blue", "weighted": "tab:green", "adaptive": "tab:red"}
    for name, xy in paths.items():
        xy = np.asarray(xy)
        ax.plot(xy[:, 0], xy[:, 1], color=colors.get(name), lw=1.2, label=name)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def _shade(ax, t_s: np.ndarray, mask: np.ndarray) -> None:
    """Grey bands where mask is true (s_e = 1)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts = np.where(edges == 1)[0]
    ends = np.where(edges == -1)[0]
    dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else 0.1
    for a, b in zip(starts, ends, strict=False):
        ax.axvspan(t_s[a], t_s[b - 1] + dt, color="0.85", lw=0)


def plot_omega_prediction(
    t_s: np.ndarray, omega_meas: np.ndarray, omega_pred: np.ndarray, s_e: np.ndarray, title: str, path: Path
) -> Path:
    """Measured vs one-step predicted omega_zeta along a run, s_e = 1 shaded (paper's 'nn_rw' figure)."""
    t_s = np.asarray(t_s, dtype=float)
    fig, ax = plt.subplots(figsize=(6.0, 2.8))
    _shade(ax, t_s, np.asarray(s_e) > 0.5)
    ax.plot(t_s, omega_meas, color="k", lw=1.0, label="measured")
    ax.plot(t_s, omega_pred, color="tab:red", lw=1.0, label="predicted (1 step, MPC model)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\omega_\zeta$ [rad/s]")
    ax.set_title(title + r"  (grey: $s_e$ = 1)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def plot_controls(t_s: np.ndarray, v_m_s: np.ndarray, delta_rad: np.ndarray, title: str, path: Path) -> Path:
    """Commanded speed and steering along a run (paper's 'ctrl_rw' figure)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.0, 3.6), sharex=True)
    a1.plot(t_s, v_m_s, color="tab:blue", lw=1.0)
    a1.set_ylabel("v [m/s]")
    a1.grid(alpha=0.3)
    a1.set_title(title, fontsize=9)
    a2.plot(t_s, delta_rad, color="tab:purple", lw=1.0)
    a2.set_ylabel(r"$\delta$ [rad]")
    a2.set_xlabel("t [s]")
    a2.grid(alpha=0.3)
    return _save(fig, path)
