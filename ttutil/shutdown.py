"""One shutdown path for every long-running command: SIGINT and SIGTERM stop it the same way.

```python
from ttutil.shutdown import Interrupted, graceful_shutdown

def main() -> int:
    with graceful_shutdown() as stop:           # SIGINT/SIGTERM -> Interrupted, raised in the main thread
        try:
            with open_robot() as io:             # io.close() runs: the exception unwinds normally
                for tick in loop:
                    stop.check()                 # optional: also stops a loop whose exception was swallowed
                    ...
        except Interrupted as exc:
            print(f"nav: {exc.message()}; ...", file=sys.stderr)   # one line
            return exc.exit_code                 # 130 (SIGINT) or 143 (SIGTERM)
```

Why one path: Python turns SIGINT into ``KeyboardInterrupt`` but leaves SIGTERM at the system default
(the process dies at once, no ``finally`` runs: temp files stay, a robot keeps its last command).
Inside :func:`graceful_shutdown` both raise :class:`Interrupted` (a ``KeyboardInterrupt``), so the
interruption travels up the normal code path: ``with`` blocks of atomic writers *abort* (temp file
removed, nothing renamed into place), ``finally`` clauses close robots and recorders, and the command
prints one line and exits with ``128 + signal number``.

The first signal raises; further signals while the program is cleaning up are recorded and ignored
(cleanup is short and must not itself be cut off). SIGKILL cannot be caught: a process killed that
way leaves its hidden ``.NAME.*.tmp`` files behind (never a file that looks complete).

Worker processes are started inside :func:`spawning_workers` (signals deferred, :data:`WORKER_ENV`
inherited) and call :func:`exit_with_parent` so that they stop when their parent dies, even by SIGKILL.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from typing import Any

#: The signals that stop a long-running command (SIGHUP too: a closed terminal is an interruption).
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """The command was stopped by a signal (SIGINT, SIGTERM or SIGHUP).

    A ``KeyboardInterrupt`` subclass, so ``except Exception`` blocks do not swallow it and existing
    ``except KeyboardInterrupt`` handlers keep working. ``exit_code`` is ``128 + signum``.
    """

    def __init__(self, signum: int = int(signal.SIGINT)) -> None:
        self.signum = int(signum)
        super().__init__(f"interrupted by {self.signal_name}")

    @property
    def signal_name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def message(self) -> str:
        return f"interrupted by {self.signal_name}"


def exit_code_for(exc: BaseException) -> int:
    """``128 + signum`` for :class:`Interrupted`, 130 for a plain ``KeyboardInterrupt``."""
    return exc.exit_code if isinstance(exc, Interrupted) else 128 + int(signal.SIGINT)


def as_interrupted(exc: BaseException) -> Interrupted:
    """A plain ``KeyboardInterrupt`` (e.g. raised by a library) as :class:`Interrupted` (SIGINT)."""
    return exc if isinstance(exc, Interrupted) else Interrupted(int(signal.SIGINT))


class ShutdownState:
    """What :func:`graceful_shutdown` yields: whether (and by which signal) a stop was asked for."""

    def __init__(self) -> None:
        self.signum: int = 0
        self.count: int = 0
        self.defer_depth: int = 0

    @property
    def requested(self) -> bool:
        return self.signum != 0

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal arrived (its first exception may have been
        swallowed, e.g. raised inside a finaliser or a C callback that only prints it)."""
        if self.signum:
            raise Interrupted(self.signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Inside: a signal is only recorded; it is raised (:meth:`check`) when the block ends.
        For short steps that must not be cut in half, e.g. starting worker processes (a pool cut
        off while spawning leaves children that die with tracebacks on a half-written pipe)."""
        self.defer_depth += 1
        try:
            yield
        finally:
            self.defer_depth -= 1
        if not self.defer_depth:
            self.check()

    def request(self, signum: int) -> None:
        """Record a stop without raising (e.g. from a watchdog thread); :meth:`check` raises it."""
        if not self.signum:
            self.signum = int(signum)
        self.count += 1


_ACTIVE: list[ShutdownState] = []


def current() -> ShutdownState | None:
    """The innermost active :func:`graceful_shutdown` state of this process, if any."""
    return _ACTIVE[-1] if _ACTIVE else None


def deferred_signals() -> contextlib.AbstractContextManager[None]:
    """:meth:`ShutdownState.deferred` of the active state (a plain block outside one)."""
    st = current()
    return st.deferred() if st is not None else contextlib.nullcontext()


def check_interrupted() -> None:
    """:meth:`ShutdownState.check` of the active state (no-op outside :func:`graceful_shutdown`)."""
    st = current()
    if st is not None:
        st.check()


@contextlib.contextmanager
def graceful_shutdown(signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> Iterator[ShutdownState]:
    """Inside the block, each of ``signals`` raises :class:`Interrupted` in the main thread (once).

    A signal that is ignored when the block starts (``SIG_IGN``: ``nohup`` ignores SIGHUP, a shell
    background job SIGINT, a pool worker whose parent owns Ctrl-C) stays ignored, as Python itself
    leaves an ignored SIGINT alone.

    Outside the main thread (where Python cannot install handlers) the block runs unchanged and the
    yielded state never fires. Handlers are restored on exit; nesting is allowed (the inner one wins).
    """
    state = ShutdownState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum: int, frame: Any) -> None:
        first = not state.signum
        state.request(signum)
        if first and not state.defer_depth:
            raise Interrupted(signum)
        # a second signal during cleanup: recorded, not raised (cleanup must finish)

    old: dict[signal.Signals, Any] = {}
    for s in signals:
        try:
            if signal.getsignal(s) == signal.SIG_IGN:
                continue  # ignored on purpose (nohup, a background job, a pool worker): stays ignored
            old[s] = signal.signal(s, handler)
        except (ValueError, OSError):  # pragma: no cover - signal not available here
            pass
    _ACTIVE.append(state)
    try:
        yield state
    finally:
        _ACTIVE.remove(state)
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def run_interruptible(prog: str, fn: Callable[[], int], kept: str | Callable[[], str] = "") -> int:
    """Run ``fn`` inside :func:`graceful_shutdown`; on interruption print ONE line
    ``PROG: interrupted by SIGTERM[; KEPT]`` to stderr and return ``128 + signum``.

    ``kept`` says what was (not) written, e.g. ``"no dataset written (out.h5 untouched)"``.
    """
    try:
        with graceful_shutdown():
            return int(fn() or 0)
    except KeyboardInterrupt as exc:
        intr = as_interrupted(exc)
        what = kept() if callable(kept) else kept
        print(f"{prog}: {intr.message()}{'; ' + what if what else ''}", file=sys.stderr)
        return intr.exit_code


# ---------------------------------------------------------------------------------------- workers

#: Environment every worker process inherits (unless the user set the variable). ``MUJOCO_GL``:
#: ``import mujoco`` otherwise looks for an OpenGL (GLFW) library by starting one ``python -c`` probe
#: per candidate library file, each talking to the importer over pipes. A worker stopped while it is
#: still importing (the pool is terminated on SIGINT/SIGTERM) orphans its probes, which then die with an
#: ``EOFError`` or ``BrokenPipeError`` traceback on the terminal, after the command's one line. No worker
#: renders; this also saves those interpreter starts at every worker's start.
WORKER_ENV: dict[str, str] = {"MUJOCO_GL": "disable"}


@contextlib.contextmanager
def spawning_workers(env: Mapping[str, str] = WORKER_ENV) -> Iterator[None]:
    """Wrap the step that starts worker processes (a pool's constructor, a lazy executor's submit).

    Inside, signals are deferred (:func:`deferred_signals`: a pool cut off while spawning leaves
    children that die with tracebacks on a half-written pipe), and ``os.environ`` holds those entries
    of ``env`` that the user has not set, so the workers inherit them (:data:`WORKER_ENV`). The
    environment is restored on exit; a deferred signal is raised after that.
    """
    added = {k: v for k, v in env.items() if k not in os.environ}
    os.environ.update(added)
    try:
        with deferred_signals():
            yield
    finally:
        for k in added:
            os.environ.pop(k, None)


_PR_SET_PDEATHSIG = 1


def exit_with_parent(poll_s: float = 0.5, parent_pid: int | None = None) -> None:
    """Make this (worker) process stop when its parent dies, even when the parent got SIGKILL.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGTERM)``; everywhere: a daemon thread that polls the parent
    id every ``poll_s`` seconds and exits the process (``os._exit(1)``) once the parent is gone.
    ``parent_pid`` defaults to the multiprocessing parent (so a worker whose parent died while it
    was still importing exits at once) or else the current parent. Call it first thing in a
    worker's initializer.
    """
    if parent_pid is None:
        import multiprocessing

        mp_parent = multiprocessing.parent_process()
        parent_pid = mp_parent.pid if mp_parent is not None and mp_parent.pid else os.getppid()
    parent = int(parent_pid)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:  # died before we got here
        os._exit(1)

    def watch() -> None:
        import time

        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


__all__ = [
    "STOP_SIGNALS",
    "WORKER_ENV",
    "deferred_signals",
    "Interrupted",
    "ShutdownState",
    "as_interrupted",
    "check_interrupted",
    "current",
    "exit_code_for",
    "exit_with_parent",
    "graceful_shutdown",
    "run_interruptible",
    "spawning_workers",
]
