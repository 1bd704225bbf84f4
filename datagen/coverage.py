"""Coverage statistics of a dataset: what range of hitch angle, yaw rate, speed and steering it holds.

Training can only learn the trailer's response where the data went, and the MPC will ask for
manoeuvres inside its bounds; these numbers say whether the data covers them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from typing import Any

import numpy as np

from ttutil.words import counted
from twin.state import IDELTA, IOMEGA, IPSI, IV, hitch_angle

from .io import Trajectory

_PCTS = (0, 1, 5, 50, 95, 99, 100)
SPEED_BINS_M_S = (0.0, 0.05, 0.2, 0.5, 1.0, 1.6)  # first bin: standstill
HITCH_BINS_DEG = (0.0, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0, 180.0)


# quantity -> (fixed histogram range for its percentiles, bins). Values outside the range count in
# the end bins (min / max stay exact), so a percentile is exact to one bin width inside the range.
_QUANTILE_GRID: dict[str, tuple[float, float, int]] = {
    "hitch_angle_deg": (-180.0, 180.0, 36_000),  # 0.01 deg
    "trailer_yaw_rate_rad_s": (-10.0, 10.0, 20_000),  # 0.001 rad/s
    "vehicle_yaw_rate_rad_s": (-10.0, 10.0, 20_000),
    "speed_meas_m_s": (-2.0, 2.0, 40_000),  # 0.1 mm/s
    "steer_cmd_rad": (-1.0, 1.0, 20_000),  # 0.1 mrad
}


class _Quantity:
    """Streaming summary of one quantity: exact count, mean, std, min, max; percentiles from a fine
    fixed-edge histogram (linear inside a bin). Memory is constant, whatever the number of steps."""

    def __init__(self, lo: float, hi: float, bins: int) -> None:
        self.lo, self.hi, self.bins = lo, hi, bins
        self.counts = np.zeros(bins, dtype=np.int64)
        self.n = 0
        self.mean = 0.0
        self.m2 = 0.0  # sum of squared deviations (Chan et al.'s pairwise update)
        self.min = math.inf
        self.max = -math.inf

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).ravel()
        if x.size == 0:
            return
        idx = np.floor((x - self.lo) / (self.hi - self.lo) * self.bins).astype(np.int64)
        self.counts += np.bincount(np.clip(idx, 0, self.bins - 1), minlength=self.bins)
        nb, mb = x.size, float(np.mean(x))
        m2b = float(np.sum((x - mb) ** 2))
        n = self.n + nb
        d = mb - self.mean
        self.mean += d * nb / n
        self.m2 += m2b + d * d * self.n * nb / n
        self.n = n
        self.min = min(self.min, float(np.min(x)))
        self.max = max(self.max, float(np.max(x)))

    def percentile(self, q: float) -> float:
        if q <= 0.0:
            return self.min
        if q >= 100.0:
            return self.max
        target = q / 100.0 * self.n
        cum = np.cumsum(self.counts)
        k = int(np.searchsorted(cum, target, side="left"))
        before = float(cum[k - 1]) if k > 0 else 0.0
        frac = (target - before) / max(float(self.counts[k]), 1.0)
        width = (self.hi - self.lo) / self.bins
        lo_edge = max(self.lo + k * width, self.min)
        hi_edge = min(self.lo + (k + 1) * width, self.max)
        return float(min(max(lo_edge + frac * (hi_edge - lo_edge), self.min), self.max))

    def summary(self) -> dict[str, float]:
        if self.n == 0:
            return {}
        out = {f"p{q}": self.percentile(q) for q in _PCTS}
        out["mean"] = float(self.mean)
        out["std"] = float(math.sqrt(self.m2 / self.n))
        return out


class _Hist:
    def __init__(self, edges: tuple[float, ...]) -> None:
        self.edges = edges
        self.counts = np.zeros(len(edges) - 1, dtype=np.int64)
        self.n = 0

    def add(self, x: np.ndarray) -> None:
        c, _ = np.histogram(np.clip(x, self.edges[0], self.edges[-1]), bins=np.asarray(self.edges))
        self.counts += c
        self.n += int(np.size(x))

    def fractions(self) -> dict[str, float]:
        frac = self.counts / max(self.n, 1)
        return {f"[{a:g},{b:g})": float(f) for a, b, f in zip(self.edges[:-1], self.edges[1:], frac, strict=True)}


class CoverageAccumulator:
    """:func:`coverage_stats` one trajectory at a time, in constant memory (for large datasets: the
    generator streams trajectories to disk and keeps only this)."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = float(dt_s)
        self.trajectories = 0
        self.steps = 0
        self.cut = 0
        self.per_trailer: Counter[str] = Counter()
        self.per_payload: Counter[float] = Counter()
        self.q = {k: _Quantity(*v) for k, v in _QUANTILE_GRID.items()}
        self.abs_hitch = _Hist(HITCH_BINS_DEG)
        self.speed_cmd = _Hist(SPEED_BINS_M_S)

    def add(self, tr: Trajectory) -> None:
        theta_deg = np.degrees(hitch_angle(tr.state_true))
        self.trajectories += 1
        self.steps += int(theta_deg.size)
        self.cut += bool(tr.attrs.get("cut", False))
        self.per_trailer[str(tr.attrs.get("trailer"))] += 1
        self.per_payload[float(tr.attrs.get("payload_kg", -1))] += 1
        self.q["hitch_angle_deg"].add(theta_deg)
        self.q["trailer_yaw_rate_rad_s"].add(tr.state_true[:, IOMEGA])
        if len(tr) > 1:
            self.q["vehicle_yaw_rate_rad_s"].add(np.diff(tr.state_true[:, IPSI]) / self.dt_s)
        self.q["speed_meas_m_s"].add(tr.input_meas[:, IV])
        self.q["steer_cmd_rad"].add(tr.input[:, IDELTA])
        self.abs_hitch.add(np.abs(theta_deg))
        self.speed_cmd.add(tr.input[:, IV])

    def stats(self) -> dict[str, Any]:
        if not self.trajectories:
            return {"trajectories": 0, "steps": 0}
        return {
            "trajectories": self.trajectories,
            "steps": self.steps,
            "simulated_s": float(self.steps * self.dt_s),
            "per_trailer": dict(sorted(self.per_trailer.items())),
            "per_payload_kg": {f"{k:g}": c for k, c in sorted(self.per_payload.items())},
            "cut": self.cut,
            "hitch_angle_deg": self.q["hitch_angle_deg"].summary(),
            "abs_hitch_angle_deg_hist": self.abs_hitch.fractions(),
            "trailer_yaw_rate_rad_s": self.q["trailer_yaw_rate_rad_s"].summary(),
            "vehicle_yaw_rate_rad_s": self.q["vehicle_yaw_rate_rad_s"].summary(),
            "speed_meas_m_s": self.q["speed_meas_m_s"].summary(),
            "speed_cmd_m_s_hist": self.speed_cmd.fractions(),
            "steer_cmd_rad": self.q["steer_cmd_rad"].summary(),
        }


def coverage_stats(trajectories: Iterable[Trajectory], dt_s: float) -> dict[str, Any]:
    """Ranges and histograms over every recorded step (ground-truth state, measured input).

    min / max / mean / std and the histograms are exact; the other percentiles are exact to the bin
    width of ``_QUANTILE_GRID`` (0.01 deg hitch angle, 1 mrad/s yaw rate, 0.1 mm/s, 0.1 mrad).
    """
    acc = CoverageAccumulator(dt_s)
    for tr in trajectories:
        acc.add(tr)
    return acc.stats()


def format_coverage(stats: dict[str, Any]) -> str:
    """A short human-readable table of :func:`coverage_stats`."""
    if not stats.get("steps"):
        return "coverage: no data"
    lines = [
        f"coverage: {counted(stats['trajectories'], 'trajectory')}, {counted(stats['steps'], 'step')} "
        f"({stats['simulated_s']:.0f} s simulated), {stats['cut']} cut",
        "  trailers: "
        + ", ".join(f"{k} x{v}" for k, v in stats["per_trailer"].items())
        + " | payloads kg: "
        + ", ".join(f"{k} x{v}" for k, v in stats["per_payload_kg"].items()),
        f"  {'quantity':<28}{'min':>9}{'p1':>9}{'p5':>9}{'p50':>9}{'p95':>9}{'p99':>9}{'max':>9}",
    ]
    for key, label in (
        ("hitch_angle_deg", "hitch angle theta [deg]"),
        ("trailer_yaw_rate_rad_s", "trailer yaw rate [rad/s]"),
        ("vehicle_yaw_rate_rad_s", "vehicle yaw rate [rad/s]"),
        ("speed_meas_m_s", "speed measured [m/s]"),
        ("steer_cmd_rad", "steering command [rad]"),
    ):
        s = stats[key]
        lines.append(
            f"  {label:<28}" + "".join(f"{s[k]:>9.3f}" for k in ("p0", "p1", "p5", "p50", "p95", "p99", "p100"))
        )
    lines.append(
        "  |theta| deg share:  " + "  ".join(f"{k} {v:.1%}" for k, v in stats["abs_hitch_angle_deg_hist"].items())
    )
    lines.append("  speed cmd share:    " + "  ".join(f"{k} {v:.1%}" for k, v in stats["speed_cmd_m_s_hist"].items()))
    return "\n".join(lines)


__all__ = ["CoverageAccumulator", "coverage_stats", "format_coverage"]
