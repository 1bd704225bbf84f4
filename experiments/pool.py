"""Where the experiment tasks run (a process pool, or inline), and the log of the ones that failed."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

from ttutil.shutdown import spawning_workers

from . import tasks
from .records import Failure
from .tasks import TaskCall, TaskResult


class ErrorLog:
    """The failed tasks: one line each in ``metrics.json``, the tracebacks in ``errors.log``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.items: list[str] = []

    def add(self, where: str, line: str, tb: str = "") -> Failure:
        self.items.append(f"[{where}] {line}\n{tb}")
        return Failure(line)

    def failed(self, where: str, result: TaskResult) -> Failure:
        return self.add(where, result.error, result.traceback)

    def lines(self) -> list[str]:
        return [e.split("\n", 1)[0] for e in self.items]

    def flush(self) -> None:
        if self.items:
            self.path.write_text("\n".join(self.items))
        elif self.path.exists():
            self.path.unlink()


Pending = Future | TaskResult


class TaskPool:
    """Submit bound tasks; ``workers == 1`` runs them inline (same code path, no processes)."""

    def __init__(self, workers: int) -> None:
        self.workers = max(1, int(workers))
        self.ex: ProcessPoolExecutor | None = None
        if self.workers > 1:
            self.ex = ProcessPoolExecutor(
                self.workers, mp_context=mp.get_context("spawn"), initializer=tasks.init_worker
            )

    def submit(self, job: TaskCall) -> Pending:
        if self.ex is None:
            return tasks.call(job)
        with spawning_workers():  # submit may spawn a worker: a signal is raised once it is started
            return self.ex.submit(tasks.call, job)

    @staticmethod
    def result(pending: Pending) -> TaskResult:
        return pending.result() if isinstance(pending, Future) else pending

    @contextlib.contextmanager
    def running(self) -> Iterator[TaskPool]:
        """Close the pool after the block; interrupted or crashed, stop the workers at once."""
        try:
            yield self
        except BaseException:
            self.terminate()
            raise
        if self.ex is not None:
            self.ex.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """Interrupted (SIGINT/SIGTERM): stop the workers now instead of waiting for their tasks.
        SIGTERM takes each worker's own clean path (a nav run in it aborts its bag)."""
        if self.ex is None:
            return
        procs = list(getattr(self.ex, "_processes", {}).values())
        for p in procs:
            if p.is_alive():
                p.terminate()
        self.ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=30)
