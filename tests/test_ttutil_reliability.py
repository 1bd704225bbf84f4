"""ttutil.shutdown (one signal path) and ttutil.outpath (one output-path check)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ttutil.atomic import temp_path_beside, write_json_atomic
from ttutil.outpath import (
    OutputExistsError,
    OutputPathError,
    check_output_dir,
    check_output_file,
    file_kind,
    replace_into_place,
)
from ttutil.shutdown import Interrupted, exit_code_for, graceful_shutdown

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _default_signals() -> None:
    """In the child before exec: SIGINT at its default, so Python installs its Ctrl-C handler even
    when the test run itself was started as a background job (which ignores SIGINT)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# ------------------------------------------------------------------------------------ shutdown

_CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from ttutil.shutdown import Interrupted, graceful_shutdown
    out = Path(sys.argv[1])
    try:
        with graceful_shutdown():
            try:
                print("ready", flush=True)
                while True:
                    time.sleep(0.01)
            finally:
                out.write_text("closed")       # a robot's close(): must run for SIGTERM too
    except Interrupted as exc:
        print(f"child: {exc.message()}", file=sys.stderr)
        sys.exit(exc.exit_code)
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_take_the_same_clean_path(tmp_path: Path, sig: signal.Signals) -> None:
    marker = tmp_path / "closed.txt"
    p = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(marker)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        preexec_fn=_default_signals,
    )
    assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 128 + int(sig)
    assert marker.read_text() == "closed"
    assert err.strip() == f"child: interrupted by {sig.name}"


def test_handlers_are_restored_and_state_checks() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with graceful_shutdown() as st:
        assert signal.getsignal(signal.SIGTERM) is not before
        st.request(int(signal.SIGTERM))
        with pytest.raises(Interrupted) as ei:
            st.check()
    assert signal.getsignal(signal.SIGTERM) is before
    assert ei.value.exit_code == 143 and exit_code_for(ei.value) == 143
    assert exit_code_for(KeyboardInterrupt()) == 130
    assert isinstance(ei.value, KeyboardInterrupt)  # `except Exception` does not swallow it


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")  # a zombie has exited (nobody reaped it yet)


def test_worker_exits_when_its_parent_is_killed() -> None:
    # parent spawns a worker that calls exit_with_parent(); both report, then the parent gets SIGKILL
    code = textwrap.dedent("""
        import subprocess, sys, time
        child = subprocess.Popen([sys.executable, "-c",
            "from ttutil.shutdown import exit_with_parent; import time; exit_with_parent(0.05); "
            "print('ready', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
        child.stdout.readline()
        print(child.pid, flush=True)
        time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=_env())
    assert p.stdout is not None
    child = int(p.stdout.readline())
    p.kill()
    p.wait(timeout=10)
    for _ in range(400):  # up to ~20 s on a loaded machine; normally immediate (PR_SET_PDEATHSIG)
        if not _alive(child):
            return
        time.sleep(0.05)
    os.kill(child, signal.SIGKILL)
    pytest.fail("worker kept running after its parent was killed")


# ------------------------------------------------------------------------------------- outpath


def test_output_file_rules(tmp_path: Path) -> None:
    f = tmp_path / "a.h5"
    assert check_output_file(f) == f  # absent: fine
    f.write_text("x")
    with pytest.raises(OutputExistsError, match="pass --overwrite"):
        check_output_file(f)
    assert check_output_file(f, overwrite=True) == f
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_file(tmp_path, overwrite=True)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputPathError, match="FIFO"):
        check_output_file(fifo, overwrite=True)
    with pytest.raises(OutputPathError, match="character device"):
        check_output_file("/dev/null", overwrite=True)
    assert file_kind("/dev/null") == "character device"
    with pytest.raises(OutputPathError, match=str(f)):
        check_output_file(f / "below-a-file.h5")


def test_unwritable_folder_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access = os.access
    # root may write any folder, so the permission answer is simulated for this one folder
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == ro else real_access(p, m))
    with pytest.raises(OutputPathError, match=f"cannot write {ro / 'x.h5'}: folder {ro} is not writable"):
        check_output_file(ro / "x.h5")
    with pytest.raises(OutputPathError, match="not writable"):
        check_output_dir(ro / "run")


def test_writers_never_replace_a_special_file(tmp_path: Path) -> None:
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(OutputPathError, match=f"cannot write {fifo}: it is a FIFO"):
        write_json_atomic(fifo, {"a": 1})
    assert file_kind(fifo) == "FIFO (named pipe)"
    with pytest.raises(OutputPathError):
        temp_path_beside(fifo)
    tmp = tmp_path / ".x.tmp"
    tmp.write_text("y")
    with pytest.raises(OutputPathError):
        replace_into_place(tmp, fifo)
    assert not tmp.exists() and file_kind(fifo) == "FIFO (named pipe)"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_output_dir_members(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.mcap").mkdir()
    with pytest.raises(OutputPathError, match="run.mcap: it is a folder"):
        check_output_dir(tmp_path / "run", ("run.mcap",))
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_dir(tmp_path / "file")


def test_an_ignored_signal_stays_ignored() -> None:
    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with graceful_shutdown():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_IGN, signal.SIG_DFL)
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, old)


def test_deferred_block_raises_the_signal_when_it_ends() -> None:
    from ttutil.shutdown import deferred_signals

    reached = []
    with pytest.raises(Interrupted) as ei, graceful_shutdown(), deferred_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)  # the handler has run: recorded, not raised
        reached.append("end of the deferred block")
    assert reached and ei.value.signum == int(signal.SIGTERM)


def _mujoco_import_report() -> tuple[str | None, bool]:
    """In a pool worker: import MuJoCo; (MUJOCO_GL as the worker sees it, whether GLFW was loaded)."""
    import mujoco  # noqa: F401

    return os.environ.get("MUJOCO_GL"), "glfw" in sys.modules


def test_workers_import_mujoco_without_gl_probes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Workers started inside spawning_workers() inherit WORKER_ENV: their `import mujoco` loads no GLFW,
    whose library search starts `python -c` probes that a worker stopped mid-import leaves behind,
    printing EOFError/BrokenPipeError tracebacks after the command's one line (the datagen flake)."""
    import multiprocessing as mp

    from ttutil.shutdown import WORKER_ENV, spawning_workers

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:  # positive control: a worker started outside the block loads GLFW
        assert pool.apply(_mujoco_import_report) == (None, True)
    with spawning_workers():
        assert os.environ["MUJOCO_GL"] == WORKER_ENV["MUJOCO_GL"] == "disable"
        pool = ctx.Pool(1)
    assert "MUJOCO_GL" not in os.environ  # the parent's own environment is restored
    with pool:
        assert pool.apply(_mujoco_import_report) == ("disable", False)
    monkeypatch.setenv("MUJOCO_GL", "egl")  # a user's own choice is kept
    with spawning_workers():
        assert os.environ["MUJOCO_GL"] == "egl"
    assert os.environ["MUJOCO_GL"] == "egl"


def test_spawning_workers_defers_a_signal_and_restores_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    from ttutil.shutdown import spawning_workers

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    reached = []
    with pytest.raises(Interrupted), graceful_shutdown(), spawning_workers():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)  # the handler has run: recorded, not raised
        reached.append("end of the block")
    assert reached and "MUJOCO_GL" not in os.environ


def test_importing_the_twin_keeps_mujoco_headless() -> None:
    """`import twin` (before any project module imports mujoco) sets MUJOCO_GL=disable unless set:
    no GLFW, so no `python -c` library probes to orphan; a user's own value is respected."""
    code = "import sys, twin.sim, mujoco; print('glfw' in sys.modules, __import__('os').environ['MUJOCO_GL'])"
    env = {k: v for k, v in _env().items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["False", "disable"], out.stderr
    out = subprocess.run(
        [sys.executable, "-c", code], env={**env, "MUJOCO_GL": "glfw"}, capture_output=True, text=True, timeout=120
    )
    assert out.stdout.split() == ["True", "glfw"], out.stderr
