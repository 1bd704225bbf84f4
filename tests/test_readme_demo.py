"""The README's sample output of ``make demo`` is what the demo prints: every deterministic field
(outcome, trailer, time, path, goal error, collision, clearance, residual share, replans, solver
fallbacks, the files written) equals a fresh run's; only the timings may differ."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow

TIMINGS = re.compile(r"per tick \[ms\]|^\s+stack\s|wall [\d.]+ s \(")


def _deterministic(text: str) -> list[str]:
    """The summary's lines with the timing lines dropped and the timing tail of the replans line cut."""
    keep = []
    for line in text.strip().splitlines():
        if line.lstrip().startswith("replans"):
            line = line.split(", wall")[0]
        elif TIMINGS.search(line):
            continue
        keep.append(line.replace("runs/demo/", "OUT/"))
    return keep


def _readme_sample() -> str:
    readme = (REPO / "README.md").read_text()
    m = re.search(r"```\n(demo: .*?)\n```", readme, flags=re.S)
    assert m, "README.md has no demo sample block"
    return m.group(1)


def test_readme_demo_output_is_what_the_demo_prints(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "nav", "run", "scenarios/demo.toml", "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = _deterministic(proc.stdout.replace(f"{out}/", "OUT/"))
    want = _deterministic(_readme_sample())
    assert got == want
    assert len(want) >= 6  # outcome, trailer, time/path/goal, collision line, replans, files
