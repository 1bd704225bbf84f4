"""The ``tick`` section: the stack's time per 10 Hz tick over a closed-loop run.

Its own module, imported by the harness only when the section runs (like every section's module):
the loop imports the simulator, the recorders and the stack, which a run with ``--only`` and another
component must not wait for.
"""

from __future__ import annotations

import dataclasses
import tempfile

from benchmarks.harness import TICK_SCENARIO, TICK_TIME_LIMIT_S, _num
from nav.loop import run_scenario
from nav.scenario import load_scenario


def measure_tick(
    scenario_path: str = TICK_SCENARIO, model_dir: str = "models/nominal", time_limit_s: float = TICK_TIME_LIMIT_S
) -> dict:
    """Perception + residual update + MPC per 10 Hz tick over a closed-loop run (``timing_ms.stack``)."""
    sc = load_scenario(scenario_path)
    sc = dataclasses.replace(sc, time_limit_s=min(sc.time_limit_s, time_limit_s))
    with tempfile.TemporaryDirectory(prefix="bench_tick_") as d:
        res = run_scenario(sc, d, model_dir, residual=True, rerun=False)
    timing = res.get("timing_ms", {})
    stack = timing.get("stack") or timing.get("tick")
    if not stack:
        raise KeyError("result.json has no timing_ms.stack")
    tick = timing.get("tick") or stack
    return {
        "median": _num(stack["median"]),
        "p99": _num(stack["p99"]),
        "loop_tick_p99": _num(tick["p99"]),
        "scenario": sc.name,
        "ticks": res.get("ticks"),
        "mpc_ms": res.get("mpc_ms"),
        "timing_ms": timing,
    }
