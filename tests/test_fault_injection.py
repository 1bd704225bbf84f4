"""Fault injection: every long-running command, as a subprocess, stopped by SIGINT and by SIGTERM.

Each command is started for real, the test waits until it is demonstrably mid-run (a progress line
on stdout/stderr, never a blind sleep), sends the signal and then checks what docs/reliability.md
promises: exit status 128 + signal, exactly one line on stderr after the signal (no traceback),
no temporary file left anywhere in the output folder, any earlier output byte-identical, and for
``nav run`` a result.json that says "interrupted" and a robot adapter that was closed.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
SIGNALS = [signal.SIGINT, signal.SIGTERM]


def _env() -> dict[str, str]:
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")]),
        "OMP_NUM_THREADS": "1",
        "PYTHONUNBUFFERED": "1",
    }


def _default_signals() -> None:
    """In the child before exec: SIGINT at its default, so Python installs its Ctrl-C handler even
    when the test run itself was started as a background job (which ignores SIGINT)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Proc:
    """A subprocess whose stdout/stderr lines are collected as they come."""

    def __init__(self, args: list, cwd: Path | None = None) -> None:
        self.p = subprocess.Popen(
            [PY, *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=_env(),
            cwd=cwd,
            preexec_fn=_default_signals,
        )
        self.out: list[str] = []
        self.err: list[str] = []
        self._threads = [
            threading.Thread(target=self._pump, args=(s, buf), daemon=True)
            for s, buf in ((self.p.stdout, self.out), (self.p.stderr, self.err))
        ]
        for t in self._threads:
            t.start()

    @staticmethod
    def _pump(stream, buf: list[str]) -> None:
        for line in stream:
            buf.append(line.rstrip("\n"))

    def wait_for(self, ready: Callable[[], bool], what: str, timeout_s: float = 240.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not ready():
            if self.p.poll() is not None:
                pytest.fail(f"finished before {what} (rc {self.p.returncode}):\n" + "\n".join(self.out + self.err))
            if time.monotonic() > deadline:
                self.p.kill()
                pytest.fail(f"no {what} within {timeout_s} s:\n" + "\n".join(self.out + self.err))
            time.sleep(0.05)

    def line(self, needle: str) -> Callable[[], bool]:
        return lambda: any(needle in ln for ln in self.out + self.err)

    def interrupt(self, sig: signal.Signals, timeout_s: float = 120.0) -> tuple[int, list[str]]:
        """Send ``sig``; returns (exit status, the stderr lines that came after it)."""
        n_err = len(self.err)
        self.p.send_signal(sig)
        try:
            rc = self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.p.kill()
            pytest.fail(f"still running {timeout_s} s after {sig.name} (a hang):\n" + "\n".join(self.err))
        for t in self._threads:
            t.join(timeout=10)
        assert not any("Traceback" in ln for ln in self.out + self.err), "\n".join(self.err)
        return rc, [ln for ln in self.err[n_err:] if ln.strip() and "\r" not in ln]


def _check(rc: int, after: list[str], sig: signal.Signals, prefix: str, progress: str | None = None) -> str:
    """Exit status 128 + signal and exactly one line from the interruption, the last on stderr.

    ``after`` counts the lines from the moment the signal was sent, but the signal is handled a little
    later and the pump threads lag: a command that keeps printing progress lines on stderr (``progress``)
    may print one or two more before it handles the signal. Those leading progress lines are its
    normal output, not part of what the interruption prints."""
    assert rc == 128 + int(sig), after
    lines = list(after)
    while progress is not None and len(lines) > 1 and progress in lines[0]:
        lines.pop(0)
    assert len(lines) == 1, after
    assert lines[0].startswith(f"{prefix}: interrupted by {sig.name}"), after
    return lines[0]


def _tmp_files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.endswith(".tmp"))


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# ------------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory) -> Path:
    """A synthetic twin bag of 60 s (plans, no scans): a few seconds to replay or import."""
    from test_recording_synth import PARAMS, RUN_INFO, play, synthetic_run

    from nav.recording import McapRecorder

    d = tmp_path_factory.mktemp("bag")
    _, events = synthetic_run(600, scans=False, plans=True)
    play(events, McapRecorder(d / "run.mcap", PARAMS, run_info=RUN_INFO))
    return d / "run.mcap"


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    from synthetic_plant import synthetic_dataset

    from datagen.io import write_dataset

    p = tmp_path_factory.mktemp("data") / "syn.h5"
    write_dataset(p, synthetic_dataset(n_traj=8, steps=300, seed=0))
    return p


# ------------------------------------------------------------------------------------ datagen


@pytest.mark.parametrize("sig", SIGNALS)
def test_datagen(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "d.h5"
    out.write_bytes(b"an earlier dataset")
    p = Proc(
        [
            "-m",
            "datagen",
            "--out",
            out,
            "--overwrite",
            "--trajectories",
            "6",
            "--steps",
            "1500",
            "--workers",
            "2",
            "--no-progress",
        ],
        cwd=tmp_path,
    )
    p.wait_for(lambda: bool(_tmp_files(tmp_path)), "temp dataset file (writing has started)")
    rc, after = p.interrupt(sig)
    line = _check(rc, after, sig, "datagen")
    assert str(out) in line and "untouched" in line
    assert out.read_bytes() == b"an earlier dataset"
    assert _tmp_files(tmp_path) == []


# ------------------------------------------------------------------------------------ import-mcap


@pytest.mark.parametrize("sig", SIGNALS)
def test_import_mcap(tmp_path: Path, long_bag: Path, sig: signal.Signals) -> None:
    out = tmp_path / "d.h5"
    out.write_bytes(b"an earlier dataset")
    p = Proc(["-m", "datagen", "import-mcap", *([long_bag] * 40), "--out", out, "--overwrite"], cwd=tmp_path)
    p.wait_for(p.line("import-mcap: read"), "first bag read")
    rc, after = p.interrupt(sig)
    _check(rc, after, sig, "import-mcap", progress="import-mcap: read")
    assert out.read_bytes() == b"an earlier dataset"
    assert _tmp_files(tmp_path) == []


# ------------------------------------------------------------------------------------ nav replay


@pytest.mark.parametrize("sig", SIGNALS)
def test_nav_replay(tmp_path: Path, long_bag: Path, sig: signal.Signals) -> None:
    out = tmp_path / "view.rrd"
    out.write_bytes(b"an earlier view")
    p = Proc(["-m", "nav", "replay", long_bag, "--out", out], cwd=tmp_path)
    p.wait_for(p.line("messages"), "replay progress line")
    rc, after = p.interrupt(sig)
    _check(rc, after, sig, "replay")
    assert out.read_bytes() == b"an earlier view"
    assert _tmp_files(tmp_path) == [] and sorted(x.name for x in tmp_path.iterdir()) == ["view.rrd"]


# ------------------------------------------------------------------------------------ training


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS)
def test_training(tmp_path: Path, small_dataset: Path, sig: signal.Signals) -> None:
    import shutil

    model = tmp_path / "model"
    shutil.copytree(ROOT / "models" / "nominal", model)
    before = _digest(model)
    p = Proc(
        [
            "-m",
            "training",
            "--data",
            small_dataset,
            "--out",
            model,
            "--overwrite",
            "--quiet",
            "--no-ablations",
            "--epochs",
            "200",
            "--horizon",
            "10",
        ],
        cwd=tmp_path,
    )
    p.wait_for(p.line("epoch"), "first epoch line")
    rc, after = p.interrupt(sig)
    line = _check(rc, after, sig, "training")
    assert "no checkpoint written" in line
    assert _digest(model) == before
    assert _tmp_files(tmp_path) == [] and sorted(x.name for x in tmp_path.iterdir()) == ["model"]


# ------------------------------------------------------------------------------------ nav run

# The real CLI (nav.__main__.main) with one probe: TwinIO.close() leaves a marker file, so the test
# can see the robot adapter was closed.
_NAV_PROBE = """
import sys
from pathlib import Path
import nav.io.twin_io as twin_io
_close = twin_io.TwinIO.close
def close(self):
    Path(sys.argv[1]).write_text("closed")
    _close(self)
twin_io.TwinIO.close = close
from nav.__main__ import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS)
def test_nav_run(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "run"
    out.mkdir()
    earlier = {"run.mcap": b"an earlier complete bag", "config.json": b"{}\n", "result.json": b'{"success": true}\n'}
    for name, data in earlier.items():
        (out / name).write_bytes(data)
    marker = tmp_path / "robot_closed"
    p = Proc(
        [
            "-c",
            _NAV_PROBE,
            marker,
            "run",
            ROOT / "scenarios" / "ci_short.toml",
            "--out",
            out,
            "--model",
            ROOT / "models" / "nominal",
        ],
        cwd=tmp_path,
    )
    p.wait_for(p.line("ci_short: tick 1"), "first tick")
    rc, after = p.interrupt(sig)
    line = _check(rc, after, sig, "nav", progress="nav: ci_short: tick")
    assert "the bag so far kept as" in line and "previous" in line
    assert marker.read_text() == "closed"
    res = json.loads((out / "result.json").read_text())
    assert res["failure_reason"] == "interrupted" and res["error"].startswith(f"interrupted by {sig.name}")
    # the bag so far, as run.partial.mcap (never as run.mcap: that is a finished run's)
    assert "mcap" not in res["outputs"] and not (out / "run.mcap").exists()
    assert res["outputs"]["partial_mcap"].endswith("run.partial.mcap") and (out / "run.partial.mcap").stat().st_size > 0
    assert {n: (out / "previous" / n).read_bytes() for n in earlier} == earlier
    assert _tmp_files(tmp_path) == []


# ------------------------------------------------------------------------------------ experiments


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS)
def test_experiments_reduced(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "reports"
    out.mkdir()
    (out / "metrics.json").write_text('{"earlier": true}\n')
    (out / "REPORT.md").write_text("an earlier report\n")
    before = _digest(out)
    p = Proc(
        [
            "-m",
            "experiments",
            "--model",
            ROOT / "models" / "nominal",
            "--out",
            out,
            "--reduced",
            "--workers",
            "2",
            "--no-rerun",
        ],
        cwd=tmp_path,
    )
    p.wait_for(p.line("[1/"), "first section line")  # "[1/N] ...": whatever the number of sections
    time.sleep(0.5)  # let the workers pick up their tasks (the point is to stop them mid-task)
    workers = [int(c) for c in Path(f"/proc/{p.p.pid}/task/{p.p.pid}/children").read_text().split()]
    rc, after = p.interrupt(sig)
    line = _check(rc, after, sig, "experiments")
    assert "no metrics.json" in line
    assert {k: v for k, v in _digest(out).items() if k in before} == before
    assert _tmp_files(tmp_path) == []
    from test_ttutil_reliability import _alive

    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)], "experiment workers kept running"
