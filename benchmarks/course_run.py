"""One run of the course matrix (:mod:`benchmarks.courses`), in a module of its own: importing it
imports the twin, which reads the trailer folders (``$TRAILER_TWIN_TRAILERS``) once, so the matrix
imports it only after it has written the long variant's folder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from nav.io.twin_io import TwinIO
from nav.loop import run_scenario
from nav.scenario import load_scenario
from twin.latency import ErrorSources

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
MODEL = REPO / "models" / "nominal"


def run_one(stem: str, trailer: str | None, seed: int, errors: bool, out: Path) -> dict:
    """One course run: the scenario at this seed (and trailer), the robot's error sources on or off."""
    sc = load_scenario(SCEN / f"{stem}.toml")
    sc = dataclasses.replace(sc, seed=int(seed))
    if trailer:
        sc = dataclasses.replace(sc, trailer=trailer)
    io = None
    if errors:  # as experiments.transport.run_leg: the robot's error sources, compensated by the stack
        e = ErrorSources.robot()
        io = TwinIO(sc.twin_config(errors=e))
        loop = dict(
            sc.nav.get("loop", {}),
            comp_pose_latency_s=e.pose_latency_s,
            comp_imu_latency_s=e.imu_latency_s,
            comp_cmd_latency_s=e.command_latency_s,
            comp_steer_lag_s=e.steer_servo_tau_s,
        )
        sc = dataclasses.replace(sc, nav=dict(sc.nav, loop=loop))
    return dict(run_scenario(sc, out, MODEL, residual=True, io=io, summary=True))
