"""Closed-loop regression: the whole stack against the twin, headless.

Each trailer reaches its goal on a short course with static obstacles and a moving pedestrian, with
no collision and no jackknife (ground truth from the twin); the platform trolley passes a narrow
corridor; an unreachable goal ends as a clean ``no_path`` failure, not a hang. The per-tick timing
breakdown is checked to be recorded (the speed targets are `make bench`'s job).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from nav.loop import run_scenario
from nav.loop.result import RESULT_KEYS
from nav.scenario import load_scenario
from twin import TRAILERS

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "nominal"
SCEN = REPO / "scenarios"

pytestmark = pytest.mark.slow


def _run(name: str, tmp_path: Path, **replace) -> dict:
    sc = load_scenario(SCEN / name)
    if replace:
        sc = dataclasses.replace(sc, **replace)
    out = tmp_path / sc.name
    res = run_scenario(sc, out, MODEL, residual=True)
    on_disk = json.loads((out / "result.json").read_text())
    assert list(on_disk)[: len(RESULT_KEYS)] == list(RESULT_KEYS)
    assert on_disk["success"] == res["success"]
    assert (out / "config.json").is_file() and (out / "run.mcap").is_file()
    return res


def _ok(res: dict) -> None:
    why = (
        f"{res['scenario']} / {res['trailer']}: reason={res['failure_reason']!r} "
        f"goal_error={res['goal_error_m']:.2f} m t={res['time_s']:.1f} s "
        f"clearance={res['min_clearance_m']} fallbacks={res['fallbacks']}"
    )
    assert res["success"], why
    assert not res["collision"] and not res["jackknife"], why
    assert res["min_clearance_m"] is not None and res["min_clearance_m"] > 0.0, why
    assert res["goal_error_m"] <= 0.5, why
    t = res["timing_ms"]
    for k in ("perception", "residual", "stack", "tick"):
        assert t[k]["n"] == res["ticks"] and t[k]["median"] > 0.0, k
    # the MPC solves on every tick with a path; until the first plan is delivered (the planner runs
    # beside the loop, nav.loop.async_plan) the tick brakes without one
    assert t["mpc"]["n"] == res["ticks"] - res["ticks_without_path"] and t["mpc"]["median"] > 0.0
    assert 1 <= res["ticks_without_path"] <= 10


@pytest.mark.parametrize("trailer", TRAILERS)
def test_each_trailer_reaches_goal_around_static_and_moving_obstacles(tmp_path, trailer):
    res = _run("ci_short.toml", tmp_path, trailer=trailer)
    _ok(res)
    assert res["planned_path_length_m"] > 10.0


def test_narrow_corridor(tmp_path):
    res = _run("ci_corridor.toml", tmp_path)
    _ok(res)


def test_unreachable_goal_is_a_clean_failure(tmp_path):
    """Start inside a closed yard, goal outside: the planner fails, the run ends as no_path."""
    res = _run("ci_unreachable.toml", tmp_path)
    assert not res["success"]
    assert res["failure_reason"] == "no_path", res["failure_reason"]
    assert not res["collision"] and not res["jackknife"]
    assert res["time_s"] < 15.0  # max_plan_failures replans, not the 60 s time limit
    # it drives its first plan (made before the LiDAR had confirmed the yard's walls) until the
    # walls block it, and stops short of them: 3.9 m of the yard's 5 m
    assert res["path_length_m"] < 5.0


def test_unreachable_goal_behind_unseen_walls_ends_before_time_limit(tmp_path):
    """Goal in a closed pen seen from outside: exploring around it ends as a decided failure."""
    res = _run("ci_unreachable_pen.toml", tmp_path)
    assert not res["success"]
    # the planner gives up (no_path) once the pen is mapped; circling it to look for a way in
    # without getting closer ends as "stalled": either way a decided failure, not the time limit
    assert res["failure_reason"] in ("no_path", "stalled"), res["failure_reason"]
    assert not res["collision"] and not res["jackknife"]
    assert res["time_s"] < 90.0  # time limit 120 s
