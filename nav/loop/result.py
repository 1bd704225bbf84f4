"""Run results: timing statistics and the result record (docs/architecture.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# docs/architecture.md "Run result": these keys, always, in this order (extras follow them).
RESULT_KEYS: tuple[str, ...] = (
    "scenario",
    "trailer",
    "payload_kg",
    "success",
    "collision",
    "jackknife",
    "min_clearance_m",
    "time_s",
    "goal_error_m",
    "path_length_m",
    "mpc_ms",
    "residual_active_fraction",
)

# failure_reason values (extra key): "" on success.
FAILURES = (
    "collision",
    "jackknife",
    "stall",
    "time_limit",
    "no_path",
    "stalled",
    "end_of_log",
    "robot_lost",
    # an input stale or refused at the wire beyond its bound (ros2edge.wallclock, nav.io.validate)
    "stale_pose",
    "stale_scan",
    "stale_hitch",
    "stale_joint_states",
    "bad_pose",
    "bad_scan",
    "bad_hitch",
    "bad_joint_states",
    "error",
    "interrupted",
)


def stats_ms(values: list[float] | np.ndarray) -> dict[str, float]:
    """{median, p99, max, mean, n} of a list of milliseconds (NaN when empty)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        nan = float("nan")
        return {"median": nan, "p99": nan, "max": nan, "mean": nan, "n": 0}
    return {
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "mean": float(a.mean()),
        "n": int(a.size),
    }


@dataclass
class TickTimes:
    """Per-tick wall-clock breakdown (ms) of the stack: perception, residual, planner, MPC, tick."""

    perception: list[float] = field(default_factory=list)
    residual: list[float] = field(default_factory=list)
    planner: list[float] = field(default_factory=list)  # only ticks that planned
    mpc: list[float] = field(default_factory=list)
    tick: list[float] = field(default_factory=list)  # perception + residual + planner + MPC + glue
    stack: list[float] = field(default_factory=list)  # perception + residual + MPC (the bench's tick_ms target)
    io: list[float] = field(default_factory=list)  # the robot/twin step (not part of the stack)

    def summary(self) -> dict[str, dict[str, float]]:
        return {
            k: stats_ms(getattr(self, k)) for k in ("perception", "residual", "planner", "mpc", "stack", "tick", "io")
        }


def order_result(result: dict[str, Any]) -> dict[str, Any]:
    """The documented keys first (all must be present), extras after."""
    missing = [k for k in RESULT_KEYS if k not in result]
    if missing:
        raise KeyError(f"result misses {missing}")
    out = {k: result[k] for k in RESULT_KEYS}
    out.update({k: v for k, v in result.items() if k not in out})
    return out
