"""Parallel dataset generation: trajectories in worker processes, streamed into one atomic HDF5 file.

Results are written in index order (workers may finish them in another), so the file is the same
whatever the worker count; the destination appears only when every trajectory is written (temp file
+ rename). SIGINT and
SIGTERM abort cleanly: the workers are terminated and the temp file removed. The same loop writes
the results of the Ray backend (:mod:`datagen.ray_backend`), so both write the same file.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import multiprocessing as mp
import os
import queue
import sys
import time
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ttutil.shutdown import Interrupted, graceful_shutdown, spawning_workers
from ttutil.words import counted

from .config import TRAINING_PAYLOAD_MAX_KG, DatagenConfig
from .coverage import CoverageAccumulator, format_coverage
from .io import DatasetWriter, check_writable
from .ray_backend import iter_results_ray, ray_session
from .rollout import TrajectoryResult, check_twin_configs, generate_trajectory, json_safe
from .schedule import dispatch_block, dispatch_order
from .worker import worker_init, worker_run

log = logging.getLogger("datagen")

GENERATOR = "trailer-twin datagen"


# -------------------------------------------------------------------------------- workers


def _new_pool(cfg: DatagenConfig, workers: int, ready: Any = None) -> Any:
    """The local pool: ``workers`` spawned processes (no inherited MuJoCo/h5py/tqdm state) that import
    only :mod:`datagen.worker`; started with signals deferred (a signal while spawning is raised once
    every worker is started). ``ready``: see :func:`datagen.worker.worker_init`."""
    ctx = mp.get_context("spawn")
    with spawning_workers():
        return ctx.Pool(workers, initializer=worker_init, initargs=(cfg, ready))


def pool_startup_s(cfg: DatagenConfig, workers: int) -> float:
    """Wall seconds from starting the local pool until all its ``workers`` processes are ready to take a
    trajectory (interpreter, imports, initializer): what a parallel run pays before its first result,
    and a 1-worker run (computed in this process) does not."""
    ctx = mp.get_context("spawn")
    ready = ctx.SimpleQueue()
    t0 = time.perf_counter()
    pool = _new_pool(cfg, workers, ready)
    try:
        stamps = [ready.get()[1] for _ in range(workers)]
    finally:
        pool.terminate()
        pool.join()
    return max(stamps) - t0


_Done = queue.SimpleQueue[tuple[int, TrajectoryResult | None, BaseException | None]]


def _finished(done: _Done, index: int, res: TrajectoryResult) -> None:  # the pool's result thread
    done.put((index, res, None))


def _failed(done: _Done, index: int, err: BaseException) -> None:
    done.put((index, None, err))


def iter_results(cfg: DatagenConfig, workers: int = 1) -> Generator[TrajectoryResult, None, None]:
    """Every trajectory of ``cfg`` in index order, computed by ``workers`` processes.

    Parallel runs hand trajectories out in :func:`dispatch_order` and keep at most
    :func:`dispatch_block` submitted and not yet yielded (finished ones wait for their turn), so a slow
    trajectory does not stall the others and the driver's memory stays bounded."""
    workers = max(1, min(int(workers), cfg.trajectories))
    if workers == 1:
        for i in range(cfg.trajectories):
            yield generate_trajectory(cfg, i)
        return
    n = cfg.trajectories
    block = dispatch_block(workers)
    order = dispatch_order(cfg, block)
    done: _Done = queue.SimpleQueue()
    pool = None
    try:
        pool = _new_pool(cfg, workers)
        ready: dict[int, TrajectoryResult] = {}
        submitted = nxt = 0
        while nxt < n:
            while submitted < n and submitted - nxt < block:
                i = order[submitted]
                pool.apply_async(
                    worker_run,
                    (i,),
                    callback=functools.partial(_finished, done, i),
                    error_callback=functools.partial(_failed, done, i),
                )
                submitted += 1
            if nxt in ready:
                yield ready.pop(nxt)
                nxt += 1
                continue
            try:  # a short timeout keeps the main thread responsive to signals
                i, res, err = done.get(timeout=0.2)
            except queue.Empty:
                continue
            if err is not None:
                raise err
            assert res is not None
            ready[i] = res
        pool.close()
    except BaseException:
        if pool is not None:
            pool.terminate()
        raise
    finally:
        if pool is not None:
            pool.join()


# -------------------------------------------------------------------------------- signals


def _signals_raise():
    """SIGINT/SIGTERM -> :class:`Interrupted` while generating: :func:`ttutil.shutdown.graceful_shutdown`.

    The caller also checks the state after every trajectory: an exception raised inside a finaliser
    or weakref callback is only printed by Python, so the record makes sure an interrupted run stops.
    """
    return graceful_shutdown()


# -------------------------------------------------------------------------------- main entry


BACKENDS: tuple[str, ...] = ("local", "ray")


def generate_dataset(
    cfg: DatagenConfig,
    out: str | os.PathLike,
    workers: int = 1,
    overwrite: bool = False,
    progress: bool = True,
    backend: str = "local",
    ray_address: str | None = None,
) -> Path:
    """Generate the dataset described by ``cfg`` into ``out`` (HDF5 schema v1). Returns the path.

    ``backend="local"`` runs ``workers`` processes on this machine; ``backend="ray"`` runs one Ray
    task per trajectory, ``workers`` at a time (the Ray instance already initialised in this process,
    else a private local one on 127.0.0.1 with ``workers`` CPUs, else the cluster at
    ``ray_address``). Both write the same bits for the same ``cfg``.

    Raises ``FileExistsError`` / ``OSError`` before any work when ``out`` cannot be written,
    :class:`Interrupted` on SIGINT/SIGTERM (outstanding work is stopped, the temp file is removed,
    ``out`` is untouched). The coverage statistics are logged at the end and stored in the root
    attribute ``coverage``. Only the trajectories in flight are held in memory.
    """
    cfg.validate()
    out = check_writable(out, overwrite)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got '{backend}'")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address is only for backend 'ray'")
    check_twin_configs(cfg)  # a bad combination fails now (TwinConfigError), not in a worker
    heavy = [p for p in cfg.payloads_kg if p > TRAINING_PAYLOAD_MAX_KG]
    if heavy:
        log.info(
            "payloads %s kg exceed the training maximum %g kg: a beyond-training set",
            ", ".join(f"{p:g}" for p in heavy),
            TRAINING_PAYLOAD_MAX_KG,
        )
    with contextlib.ExitStack() as stack:
        if backend == "ray":
            # before our signal handlers: ray.init installs its own, which ours then shadow
            ray = stack.enter_context(ray_session(workers, ray_address))

            def results_of(c: DatagenConfig) -> Generator[TrajectoryResult, None, None]:
                return iter_results_ray(ray, c, workers)
        else:

            def results_of(c: DatagenConfig) -> Generator[TrajectoryResult, None, None]:
                return iter_results(c, workers)

        return _write(cfg, out, overwrite, progress, results_of)
    raise AssertionError("unreachable")  # pragma: no cover


def _write(
    cfg: DatagenConfig,
    out: Path,
    overwrite: bool,
    progress: bool,
    results_of: Callable[[DatagenConfig], Generator[TrajectoryResult, None, None]],
) -> Path:
    cov = CoverageAccumulator(cfg.control_dt_s)
    events: list[dict[str, Any]] = []
    dropped: list[str] = []
    with _signals_raise() as sig, DatasetWriter(out, cfg.control_dt_s, cfg.to_dict(), overwrite, GENERATOR) as w:
        bar = tqdm(
            total=cfg.trajectories,
            unit="traj",
            desc="datagen",
            disable=not progress,
            file=sys.stderr,
            dynamic_ncols=True,
        )
        try:
            with contextlib.closing(results_of(cfg)) as results:
                for res in results:
                    sig.check()
                    _report(res, events, dropped, bar)
                    if res.trajectory is not None:
                        w.add(res.trajectory)
                        cov.add(res.trajectory)
                    del res  # written: nothing of it stays on the driver
                    bar.update(1)
                    bar.set_postfix(cut=cov.cut, dropped=len(dropped))
        except KeyboardInterrupt as exc:
            # code that runs our handler from C (Ray's wait) may re-raise it as a bare KeyboardInterrupt
            if sig.signum and not isinstance(exc, Interrupted):
                raise Interrupted(sig.signum) from None
            raise
        finally:
            bar.close()
        sig.check()
        stats = cov.stats()
        w.set_root_attr("events", events)
        w.set_root_attr("event_counts", event_counts(events))
        w.set_root_attr("dropped", dropped)
        w.set_root_attr("coverage", json_safe(stats))
        w.set_root_attr("mujoco_version", _mujoco_version())
        sig.check()
        path = w.commit()
    log.info("%s", format_coverage(stats))
    log.info("%s", format_events(events, dropped))
    log.info("wrote %s (%s, %s)", path, counted(cov.trajectories, "trajectory"), counted(stats.get("steps", 0), "step"))
    return path


def event_counts(events: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """{reason: {action: count}} over all events (jackknife, collision, stall, unstable)."""
    by: dict[str, dict[str, int]] = {r: {} for r in ("jackknife", "collision", "stall", "unstable")}
    for e in events:
        acts = by.setdefault(str(e["reason"]), {})
        acts[str(e["action"])] = acts.get(str(e["action"]), 0) + 1
    return by


def format_events(events: list[dict[str, Any]], dropped: list[str]) -> str:
    """One line: events per reason (jackknife, collision, stall, unstable) and what was done with them."""
    by = event_counts(events)
    parts = []
    for reason in (
        "jackknife",
        "collision",
        "stall",
        "unstable",
        *sorted(set(by) - {"jackknife", "collision", "stall", "unstable"}),
    ):
        acts = by.get(reason, {})
        n = sum(acts.values())
        detail = ", ".join(f"{a} {k}" for a, k in sorted(acts.items()))
        parts.append(f"{reason} {n}" + (f" ({detail})" if detail else ""))
    return "events: " + "; ".join(parts) + f"; dropped trajectories {len(dropped)}"


def _report(res: TrajectoryResult, events: list[dict[str, Any]], dropped: list[str], bar: tqdm) -> None:
    tid = f"{res.index:05d}"
    for e in res.events:
        events.append({"id": tid, **e.to_dict()})
        msg = (
            f"trajectory {tid} attempt {e.attempt}: {e.reason} at step {e.step}"
            f"{' (' + e.detail + ')' if e.detail else ''} -> {e.action}"
        )
        if bar.disable:
            log.warning("%s", msg)
        else:
            bar.write(f"datagen: {msg}", file=sys.stderr)
            log.debug("%s", msg)
    if res.trajectory is None:
        dropped.append(tid)


def _mujoco_version() -> str:
    try:
        import mujoco

        return str(mujoco.__version__)
    except Exception:  # pragma: no cover
        return "unknown"


__all__ = ["BACKENDS", "GENERATOR", "Interrupted", "generate_dataset", "iter_results", "pool_startup_s"]
