"""Coverage statistics of a dataset: what range of hitch angle, yaw rate, speed and steering it holds.

Training can only learn the trailer's response where the data went, and the MPC will ask for
manoeuvres inside its bounds; these numbers say whether the data covers them.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

import numpy as np

from twin.state import IDELTA, IOMEGA, IPSI, IV, hitch_angle

from .io import Trajectory

_PCTS = (0, 1, 5, 50, 95, 99, 100)
SPEED_BINS_M_S = (0.0, 0.05, 0.2, 0.5, 1.0, 1.6)  # first bin: standstill
HITCH_BINS_DEG = (0.0, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0, 180.0)


def _summary(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {}
    p = np.percentile(x, _PCTS)
    out = {f"p{q}": float(v) for q, v in zip(_PCTS, p)}
    out["mean"] = float(np.mean(x))
    out["std"] = float(np.std(x))
    return out


def _hist(x: np.ndarray, edges: tuple[float, ...]) -> dict[str, float]:
    counts, _ = np.histogram(np.clip(x, edges[0], edges[-1]), bins=np.asarray(edges))
    frac = counts / max(x.size, 1)
    return {f"[{a:g},{b:g})": float(f) for a, b, f in zip(edges[:-1], edges[1:], frac)}


def coverage_stats(trajectories: Iterable[Trajectory], dt_s: float) -> dict[str, Any]:
    """Ranges and histograms over every recorded step (ground-truth state, measured input)."""
    trajs = list(trajectories)
    if not trajs:
        return {"trajectories": 0, "steps": 0}
    theta = np.concatenate([hitch_angle(tr.state_true) for tr in trajs])
    omega = np.concatenate([tr.state_true[:, IOMEGA] for tr in trajs])
    psi_rate = np.concatenate([np.diff(tr.state_true[:, IPSI]) / dt_s for tr in trajs if len(tr) > 1])
    v = np.concatenate([tr.input_meas[:, IV] for tr in trajs])
    v_cmd = np.concatenate([tr.input[:, IV] for tr in trajs])
    delta = np.concatenate([tr.input[:, IDELTA] for tr in trajs])
    theta_deg = np.degrees(theta)
    return {
        "trajectories": len(trajs),
        "steps": int(theta.size),
        "simulated_s": float(theta.size * dt_s),
        "per_trailer": dict(sorted(Counter(str(tr.attrs.get("trailer")) for tr in trajs).items())),
        "per_payload_kg": {f"{k:g}": c for k, c in sorted(Counter(float(tr.attrs.get("payload_kg", -1))
                                                                  for tr in trajs).items())},
        "cut": sum(bool(tr.attrs.get("cut", False)) for tr in trajs),
        "hitch_angle_deg": _summary(theta_deg),
        "abs_hitch_angle_deg_hist": _hist(np.abs(theta_deg), HITCH_BINS_DEG),
        "trailer_yaw_rate_rad_s": _summary(omega),
        "vehicle_yaw_rate_rad_s": _summary(psi_rate),
        "speed_meas_m_s": _summary(v),
        "speed_cmd_m_s_hist": _hist(v_cmd, SPEED_BINS_M_S),
        "steer_cmd_rad": _summary(delta),
    }


def format_coverage(stats: dict[str, Any]) -> str:
    """A short human-readable table of :func:`coverage_stats`."""
    if not stats.get("steps"):
        return "coverage: no data"
    lines = [
        f"coverage: {stats['trajectories']} trajectories, {stats['steps']} steps "
        f"({stats['simulated_s']:.0f} s simulated), {stats['cut']} cut",
        "  trailers: " + ", ".join(f"{k} x{v}" for k, v in stats["per_trailer"].items())
        + " | payloads kg: " + ", ".join(f"{k} x{v}" for k, v in stats["per_payload_kg"].items()),
        f"  {'quantity':<28}{'min':>9}{'p1':>9}{'p5':>9}{'p50':>9}{'p95':>9}{'p99':>9}{'max':>9}",
    ]
    for key, label in (("hitch_angle_deg", "hitch angle theta [deg]"),
                       ("trailer_yaw_rate_rad_s", "trailer yaw rate [rad/s]"),
                       ("vehicle_yaw_rate_rad_s", "vehicle yaw rate [rad/s]"),
                       ("speed_meas_m_s", "speed measured [m/s]"),
                       ("steer_cmd_rad", "steering command [rad]")):
        s = stats[key]
        lines.append(f"  {label:<28}" + "".join(f"{s[k]:>9.3f}" for k in
                                               ("p0", "p1", "p5", "p50", "p95", "p99", "p100")))
    lines.append("  |theta| deg share:  " + "  ".join(f"{k} {v:.1%}" for k, v in
                                                    stats["abs_hitch_angle_deg_hist"].items()))
    lines.append("  speed cmd share:    " + "  ".join(f"{k} {v:.1%}" for k, v in
                                                    stats["speed_cmd_m_s_hist"].items()))
    return "\n".join(lines)


__all__ = ["coverage_stats", "format_coverage"]
