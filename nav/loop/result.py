"""Run results: timing statistics, the DESIGN.md result record, atomic JSON writes."""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# DESIGN.md "Run result": these keys, always, in this order (extras follow them).
RESULT_KEYS: tuple[str, ...] = (
    "scenario", "trailer", "payload_kg", "success", "collision", "jackknife", "min_clearance_m",
    "time_s", "goal_error_m", "path_length_m", "mpc_ms", "residual_active_fraction",
)

# failure_reason values (extra key): "" on success.
FAILURES = ("collision", "jackknife", "time_limit", "no_path", "stalled", "end_of_log", "error")


def stats_ms(values: list[float] | np.ndarray) -> dict[str, float]:
    """{median, p99, max, mean, n} of a list of milliseconds (NaN when empty)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        nan = float("nan")
        return {"median": nan, "p99": nan, "max": nan, "mean": nan, "n": 0}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max()), "mean": float(a.mean()), "n": int(a.size)}


@dataclass
class TickTimes:
    """Per-tick wall-clock breakdown (ms) of the stack: perception, residual, planner, MPC, tick."""

    perception: list[float] = field(default_factory=list)
    residual: list[float] = field(default_factory=list)
    planner: list[float] = field(default_factory=list)  # only ticks that planned
    mpc: list[float] = field(default_factory=list)
    tick: list[float] = field(default_factory=list)  # perception + residual + planner + MPC + glue
    stack: list[float] = field(default_factory=list)  # perception + residual + MPC (issue 5 target)
    io: list[float] = field(default_factory=list)  # the robot/twin step (not part of the stack)

    def summary(self) -> dict[str, dict[str, float]]:
        return {k: stats_ms(getattr(self, k)) for k in
                ("perception", "residual", "planner", "mpc", "stack", "tick", "io")}


def _json_safe(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.ndarray):
        return _json_safe(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None  # JSON has no NaN/inf
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


def write_json_atomic(path: str | os.PathLike, obj: Any) -> Path:
    """Write JSON to a temporary file in the same folder, then rename it onto ``path``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes 0600; results get normal permissions
        with os.fdopen(fd, "w") as fh:
            json.dump(_json_safe(obj), fh, indent=2, allow_nan=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p


def order_result(result: dict[str, Any]) -> dict[str, Any]:
    """DESIGN.md keys first (all must be present), extras after."""
    missing = [k for k in RESULT_KEYS if k not in result]
    if missing:
        raise KeyError(f"result misses {missing}")
    out = {k: result[k] for k in RESULT_KEYS}
    out.update({k: v for k, v in result.items() if k not in out})
    return out
