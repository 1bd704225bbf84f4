"""The local pool's worker side: what a spawned datagen process imports, and nothing more.

A spawned worker imports the module of the functions it is handed (here, not :mod:`datagen.generate`,
whose progress bar, coverage statistics and HDF5 writing belong to the driver), so its start-up is the
interpreter, MuJoCo, numpy and the rollout code (``benchmarks.datagen_bench`` measures it:
``startup_s``).
"""

from __future__ import annotations

import os
import signal
import time
from typing import Any

from ttutil.shutdown import exit_with_parent

from .config import DatagenConfig
from .rollout import TrajectoryResult, generate_trajectory

_WORKER_CFG: DatagenConfig | None = None


def worker_init(cfg: DatagenConfig, ready: Any = None) -> None:
    """The pool's initializer. ``ready``: a queue that gets ``(pid, time.perf_counter())`` once this
    worker can take a trajectory (the start-up measurement; None in a dataset run)."""
    global _WORKER_CFG
    _WORKER_CFG = cfg
    # the parent owns interruption: it terminates us and cleans up; if it dies (even by SIGKILL)
    # we stop too instead of computing for nobody
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    exit_with_parent()
    if ready is not None:  # the simulator came with .rollout: its import is part of the start-up
        ready.put((os.getpid(), time.perf_counter()))


def worker_run(index: int) -> TrajectoryResult:
    """Trajectory ``index`` of the pool's configuration."""
    assert _WORKER_CFG is not None
    return generate_trajectory(_WORKER_CFG, index)


__all__ = ["worker_init", "worker_run"]
