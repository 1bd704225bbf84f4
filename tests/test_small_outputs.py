"""Small outputs say what they are: a reduced evaluation says it is reduced and what it cut; counts
agree in number; a run keeps what it recorded when stopped and deletes nothing it did not write."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "nominal"


@pytest.mark.parametrize("reduced", [True, False])
def test_an_evaluation_says_whether_it_is_reduced_and_what_it_cut(tmp_path, reduced):
    import json

    from experiments.config import EvalConfig, reduced_config, reduced_cuts
    from experiments.runner import run_evaluation

    cfg = reduced_config() if reduced else EvalConfig()
    lines: list[str] = []
    _, code = run_evaluation(MODEL, tmp_path, cfg, sections=(), log=lines.append, workers=1)
    assert code == 0
    report = (tmp_path / "REPORT.md").read_text()
    meta = json.loads((tmp_path / "metrics.json").read_text())["meta"]
    if reduced:
        cuts = reduced_cuts(cfg)
        assert "legs_time_limit_s 25 (full: each scenario's own)" in cuts
        assert any(c.startswith("conditions trolley_light,flight_case_heavy (2 of ") for c in cuts)
        assert lines[0].startswith("REDUCED evaluation") and all(c in lines[0] for c in cuts)
        assert not any("make evaluate wall time" in s for s in lines)
        assert lines[-1].startswith("reduced evaluation wall time: ")
        assert "**Reduced run**" in report and "legs_time_limit_s 25" in report
        assert meta["reduced_cuts"] == cuts
    else:
        assert reduced_cuts(cfg) == [] and meta["reduced_cuts"] == []
        assert not any("REDUCED" in s or "reduced evaluation" in s for s in lines)
        assert lines[-1].startswith("make evaluate wall time: ") and "Reduced run" not in report


def test_a_reduced_report_says_the_legs_were_cut():
    from experiments.report import _transport_section

    lines: list[str] = []
    _transport_section({"transport": [], "meta": {"reduced": True, "legs_time_limit_s": 25.0}}, lines)
    assert any("every leg was cut to 25 s, so `time_limit` here is the cut" in s for s in lines)
    lines = []
    _transport_section({"transport": [], "meta": {"reduced": False, "legs_time_limit_s": None}}, lines)
    assert not any("cut to" in s for s in lines)


def test_counts_agree_in_number():
    from ttutil.words import counted

    assert [counted(n, "trajectory") for n in (0, 1, 2)] == ["0 trajectories", "1 trajectory", "2 trajectories"]
    assert counted(1, "step") == "1 step" and counted(3, "step") == "3 steps" and counted(1, "task") == "1 task"


def test_datagen_of_one_trajectory_says_one_trajectory(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "one.h5"
    cmd = [sys.executable, "-m", "datagen", "--out", str(out), "--trajectories", "1", "--steps", "20"]
    r = subprocess.run([*cmd, "--workers", "1", "--no-progress"], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    text = r.stdout + r.stderr
    assert f"wrote {out} (1 trajectory, 20 steps)" in text and "coverage: 1 trajectory, 20 steps" in text
    assert "1 trajectories" not in text
