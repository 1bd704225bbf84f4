"""Long waits say so (issue: "no silent waits"): ``ttutil.progress.Waiting`` and where ``nav run`` uses
it, the MPC's first-time compile and long planner searches."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ttutil import progress
from ttutil.progress import Waiting

REPO = Path(__file__).resolve().parents[1]


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


@pytest.fixture
def enabled():
    progress.enable(True)
    yield
    progress.enable(False)


def test_not_a_terminal_gets_a_start_and_a_done_line(enabled):
    s = _Stream(tty=False)
    with Waiting("compiling X", prefix="nav: ", stream=s, done="X compiled"):
        time.sleep(0.15)
    lines = s.getvalue().splitlines()
    assert lines[0] == "nav: compiling X ..." and lines[1].startswith("nav: X compiled: done in 0.")
    assert len(lines) == 2 and "\r" not in s.getvalue()


def test_a_terminal_gets_a_spinner_with_seconds_then_a_clean_done_line(enabled):
    s = _Stream(tty=True)
    with Waiting("compiling X", stream=s, interval_s=0.02):
        time.sleep(0.2)
    text = s.getvalue()
    frames = [f for f in text.split("\r") if f.startswith(tuple(progress.SPINNER))]
    assert len(frames) >= 3 and all(f.endswith(" s") and "compiling X" in f for f in frames)
    assert text.split("\x1b[K")[-1].startswith("compiling X: done in 0.") and text.endswith(" s\n")


def test_short_waits_disabled_progress_and_errors(enabled):
    s = _Stream(tty=False)
    with Waiting("searching", after_s=1.0, stream=s):
        time.sleep(0.05)
    assert s.getvalue() == ""  # shorter than after_s: nothing
    with pytest.raises(KeyError), Waiting("failing", stream=s):
        time.sleep(0.05)
        raise KeyError("x")
    assert s.getvalue().splitlines()[-1].startswith("failing: stopped in ")
    progress.enable(False)
    quiet = _Stream(tty=False)
    with Waiting("compiling", stream=quiet):
        time.sleep(0.05)
    assert quiet.getvalue() == ""  # off unless a command line turns it on


def test_first_compile_says_what_and_where_then_a_cached_load_is_silent(enabled, tmp_path, monkeypatch, capsys):
    import casadi as ca

    from nav.mpc import codegen

    monkeypatch.setenv("TRAILER_TWIN_CACHE", str(tmp_path))
    x = ca.SX.sym("x")
    fn = ca.Function("progress_probe", [x], [x * x + 1.0])
    codegen.compile_functions([fn], ("-O0", "-fPIC", "-shared"), name="probe", label="suitcase / nominal")
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"nav: compiling the MPC for suitcase / nominal (once, cached in {tmp_path / 'mpc'}) ..."
    assert err[1].startswith("nav: MPC compiled: done in ")
    monkeypatch.setattr(codegen, "_LOADED", {})  # a new process: the library is on disk
    codegen.compile_functions([fn], ("-O0", "-fPIC", "-shared"), name="probe", label="suitcase / nominal")
    assert capsys.readouterr().err == ""


def test_a_long_planner_search_says_so(enabled, monkeypatch, capsys):

    import nav.loop.async_plan as ap

    class SlowStack:  # the planning members of nav.loop.stack.Stack
        plan_expansion_cap, last_plan_expansions, plan_failure = 30000, 7, "budget"

        def plan(self, *a, **k):
            time.sleep(self.sleep_s)
            return None

    monkeypatch.setattr(ap, "LONG_SEARCH_S", 0.1)
    st = SlowStack()
    st.sleep_s = 0.02
    ap._run_search(st, None, None, None, 0.0, None)
    assert capsys.readouterr().err == ""  # a quick one is silent
    st.sleep_s = 0.3
    ap._run_search(st, None, None, None, 0.0, None)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "nav: planning: a long hybrid-A* search, up to 30000 expansions ..."
    assert err[1].startswith("nav: search: done in 0.")


@pytest.mark.slow
def test_nav_run_first_compile_is_announced_on_stderr(tmp_path):
    """The command line: a fresh cache compiles and says so before the first tick; --quiet says nothing."""
    sc = tmp_path / "short.toml"
    text = (REPO / "scenarios" / "ci_short.toml").read_text()
    sc.write_text("\n".join("time_limit_s = 1.0" if ln.startswith("time_limit_s") else ln for ln in text.splitlines()))
    env = {**os.environ, "TRAILER_TWIN_CACHE": str(tmp_path / "cache")}
    r = subprocess.run(
        [sys.executable, "-m", "nav", "run", str(sc), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=600,
    )
    err = r.stderr.splitlines()
    assert err[0].startswith("nav: ci_short: platform_trolley (5 kg), model nominal; loading the model, setting up")
    assert (
        err[1]
        == f"nav: compiling the MPC for platform_trolley / nominal (once, cached in {tmp_path / 'cache' / 'mpc'}) ..."
    )
    assert err[2].startswith("nav: MPC compiled: done in ") and err[3] == "nav: ci_short: tick 1"
    q = subprocess.run(
        [sys.executable, "-m", "nav", "run", str(sc), "--out", str(tmp_path / "q"), "--quiet"],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=600,
    )
    assert q.stderr == "" and "ci_short: FAILED (time_limit)" in q.stdout
