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


def test_nav_run_refuses_to_replace_a_file_no_run_wrote(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    out.mkdir()
    (out / "run.rrd").write_bytes(b"made by nav replay")
    r = subprocess.run(
        [sys.executable, "-m", "nav", "run", "demo", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert r.returncode == 2 and r.stdout == ""
    err = r.stderr.strip()
    assert err.count("\n") == 0 and err.startswith(f"nav: --out {out}: run.rrd there was not written by a nav run")
    assert [p.name for p in out.iterdir()] == ["run.rrd"] and (out / "run.rrd").read_bytes() == b"made by nav replay"


def test_foreign_run_files_reads_the_earlier_runs_record(tmp_path):
    import json

    from nav.loop.runner import foreign_run_files

    assert foreign_run_files(tmp_path) == []
    (tmp_path / "run.mcap").write_bytes(b"x")
    (tmp_path / "run.rrd").write_bytes(b"x")
    assert foreign_run_files(tmp_path) == ["run.mcap", "run.rrd"]  # no record: neither is a run's
    outputs = {"mcap": str(tmp_path / "run.mcap"), "result": str(tmp_path / "result.json")}
    (tmp_path / "result.json").write_text(json.dumps({"outputs": outputs}))
    assert foreign_run_files(tmp_path) == ["run.rrd"]
    (tmp_path / "result.json").write_text("[]")  # not a run's record
    assert foreign_run_files(tmp_path) == ["run.mcap", "run.rrd", "result.json"]


@pytest.mark.slow
def test_ctrl_c_keeps_the_bag_so_far_as_run_partial_mcap(tmp_path):
    """The command line, a real run: SIGINT at tick 100 of the demo's ~310 (its progress line; the
    run is a third through, whatever the machine's speed) -> exit 130, run.partial.mcap readable."""
    import json
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "nav", "run", "demo", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    assert p.stderr is not None
    t0 = time.time()
    for line in p.stderr:
        if line.startswith("nav: demo: tick 100"):
            break
        assert time.time() - t0 < 300, "no tick 100"
    p.send_signal(signal.SIGINT)
    rest = p.stderr.read()
    assert p.wait(timeout=120) == 130, rest
    assert rest.strip().splitlines()[-1] == (
        f"nav: interrupted by SIGINT; the bag so far kept as {out / 'run.partial.mcap'}, "
        f"{out / 'result.json'} records it"
    )
    from ros2wire.mcap_read import iter_bag

    assert not (out / "run.mcap").exists()
    assert sum(1 for m in iter_bag(out / "run.partial.mcap") if m.topic == "/cmd_ackermann") >= 1
    res = json.loads((out / "result.json").read_text())
    assert res["failure_reason"] == "interrupted" and res["outputs"]["partial_mcap"] == str(out / "run.partial.mcap")
