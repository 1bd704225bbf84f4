"""A small part of the long-trailer course matrix (``python -m benchmarks.courses``, docs/navigation.md "Long
trailers"): the luggage cart's head-on hall course, and a generated 2.5 m long cart on ci_short through the
script itself. The dolly's crossing course is in the regression set (``scenarios/nav_cross_dolly.toml``,
tests/test_nav_courses.py); the full matrix (every course, seeds 0-3, error sources off and on) is the script's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nav.loop import run_scenario
from nav.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "nominal"

pytestmark = pytest.mark.slow


def test_cart_passes_the_head_on_hall_with_a_walker_crossing(tmp_path):
    """5 m hall, one walker head-on along the line, one crossing the hall once: the goal, no collision, no
    jackknife (seed 0, error sources off; seeds 1-3 and the error sources on are the matrix's)."""
    sc = load_scenario(REPO / "scenarios" / "course_cart_head_on_hall.toml")
    res = run_scenario(sc, tmp_path / sc.name, MODEL, residual=True)
    why = f"reason={res['failure_reason']!r} t={res['time_s']:.1f} s hitch={res['max_abs_hitch_rad']:.2f}"
    assert res["success"] and not res["collision"] and not res["jackknife"], why


def test_a_generated_long_cart_passes_ci_short_through_the_matrix_script(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    env.pop("TRAILER_TWIN_TRAILERS", None)
    cmd = [sys.executable, "-m", "benchmarks.courses", "--only", "ci_short", "--seeds", "0", "--errors", "off"]
    p = subprocess.run([*cmd, "--out", str(tmp_path)], capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    rows = json.loads((tmp_path / "courses.json").read_text())
    assert [(r["course"], r["trailer"], r["success"]) for r in rows] == [("ci_short", "long_cart", True)]


def test_the_matrix_script_refuses_an_unknown_course(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-m", "benchmarks.courses", "--only", "nope", "--out", str(tmp_path)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    assert p.returncode == 2 and p.stdout.count("\n") == 1 and "unknown course 'nope'" in p.stdout
