"""Say that a long wait is under way, on stderr: a spinner with the elapsed seconds on a terminal, a
start line and a done line otherwise (a log, a pipe, a test).

Off unless a command line turns it on (:func:`enable`; ``nav run`` does, ``--quiet`` keeps it off),
so library callers and tests stay silent. ``Waiting(what, after_s=2.0)`` says nothing for a wait
shorter than ``after_s``::

    with Waiting("compiling the MPC for platform_trolley / nominal (once, cached in ~/.cache/...)"):
        build()
"""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

__all__ = ["Waiting", "enable", "enabled"]

_STATE = {"on": False}
SPINNER = "|/-\\"


def enable(on: bool = True) -> None:
    _STATE["on"] = bool(on)


def enabled() -> bool:
    return _STATE["on"]


class Waiting:
    """Context manager; ``prefix`` starts every line (``"nav: "``). ``stream`` default ``sys.stderr``,
    ``tty`` default ``stream.isatty()``; ``force``: speak even when :func:`enabled` is False."""

    def __init__(
        self,
        what: str,
        *,
        after_s: float = 0.0,
        prefix: str = "",
        stream: TextIO | None = None,
        tty: bool | None = None,
        force: bool = False,
        interval_s: float = 0.1,
        done: str | None = None,
    ) -> None:
        self.done = what if done is None else done  # the done line's subject (default: what)
        self.what, self.after_s, self.prefix, self.interval_s = what, float(after_s), prefix, float(interval_s)
        self._stream = stream
        self._tty = tty
        self.active = force or enabled()
        self.spoke = False  # the start line (or the spinner) was shown
        self.elapsed_s = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def stream(self) -> TextIO:
        return self._stream if self._stream is not None else sys.stderr

    def _is_tty(self) -> bool:
        if self._tty is not None:
            return self._tty
        try:
            return bool(self.stream.isatty())
        except (AttributeError, ValueError):
            return False

    def __enter__(self) -> Waiting:
        self._t0 = time.perf_counter()
        if self.active:
            self._thread = threading.Thread(target=self._run, name="progress", daemon=True)
            self._thread.start()
        return self

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed or broken stream must not break the wait it reports
            pass

    def _run(self) -> None:
        if self._stop.wait(self.after_s):
            return
        tty = self._is_tty()
        with self._lock:
            if self._stop.is_set():
                return
            self.spoke = True
            if not tty:
                self._write(f"{self.prefix}{self.what} ...\n")
                return
        i = 0
        while not self._stop.is_set():
            with self._lock:
                if self._stop.is_set():
                    break
                t = time.perf_counter() - self._t0
                self._write(f"\r{self.prefix}{SPINNER[i % len(SPINNER)]} {self.what} {t:4.0f} s")
            i += 1
            self._stop.wait(self.interval_s)

    def __exit__(self, exc_type, exc, tb) -> None:
        self.elapsed_s = time.perf_counter() - self._t0
        with self._lock:
            self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if not self.spoke:
            return
        how = "done" if exc_type is None else "stopped"
        if self._is_tty():
            self._write("\r\x1b[K")  # clear the spinner's line
        self._write(f"{self.prefix}{self.done}: {how} in {self.elapsed_s:.1f} s\n")
