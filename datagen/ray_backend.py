"""Datagen on Ray: one task per trajectory, results streamed back to the driver in index order.

Each trajectory is a pure function of ``(config, index)`` (see :mod:`datagen.rollout`), so a task
computes exactly what a local worker process computes and the driver writes the same file. The
driver keeps ``workers`` tasks running and at most ``window`` submitted and not yet written, so its
memory stays flat however many trajectories a run has; results that arrive out of order wait there.

Two ways to run:

- no address: a private local Ray instance for this run, bound to 127.0.0.1 only (every Ray server
  listens on loopback; nothing contacts another address), no dashboard, usage statistics off, its
  workers at normal priority (Ray's default is nice 15);
- ``address``: connect to a running cluster (``ray start --head ...``; see docs/datagen.md). Every
  node must run the same trailer-twin code, assets and MuJoCo: each task returns a fingerprint of
  its worker's environment and the driver refuses results computed by a different one, because the
  promise "same bits as a local run" depends on it.

``ray`` is an optional dependency (``pip install 'trailer-twin[ray]'``): it is imported only here,
after :func:`prepare_environment` has set the environment variables Ray reads at import time.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import sys
from collections.abc import Callable, Generator, Iterator
from functools import lru_cache
from pathlib import Path
from typing import Any

from twin.names import ASSETS_DIR

from .config import DatagenConfig
from .rollout import TrajectoryResult, generate_trajectory
from .schedule import dispatch_block, dispatch_order

LOOPBACK = "127.0.0.1"
WORKER_NICENESS_ENV = "RAY_worker_niceness"  # Ray's own (case-sensitive) name of its config variable
# the code a trajectory depends on (the fingerprint covers these and the MJCF assets)
_FINGERPRINT_PACKAGES = ("ttutil", "twin", "datagen")


class RayBackendError(RuntimeError):
    """Ray is missing, cannot start / connect, or a worker's environment differs. One line."""


def prepare_environment(local: bool) -> None:
    """Environment for Ray, set before ``import ray`` (Ray reads it at import): usage statistics off
    unless the user set them; for a local instance, loopback as the node address (Ray otherwise
    resolves 127.0.0.1 to the machine's routable address and its servers listen on every interface)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if local:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def import_ray(local: bool = True) -> Any:
    if "ray" not in sys.modules:
        prepare_environment(local)
    try:
        import ray
    except ImportError:
        raise RayBackendError("--backend ray needs Ray: pip install 'trailer-twin[ray]' (or 'ray==2.60.0')") from None
    return ray


def init_local_ray(num_cpus: int) -> Any:
    """Start a local Ray instance on 127.0.0.1 with ``num_cpus`` CPUs (no dashboard, quiet).
    Returns the ``ray`` module. Used by :func:`ray_session` and by tests that share one instance."""
    ray = import_ray(local=True)
    import logging

    # Ray starts its workers at nice 15 (its default worker_niceness), so on a machine with anything
    # else running they get the CPU last: a private instance runs this job's tasks at normal priority,
    # as the local pool's processes run (a user-set RAY_worker_niceness is kept)
    os.environ.setdefault(WORKER_NICENESS_ENV, "0")
    ray.init(
        address="local",
        num_cpus=int(num_cpus),
        _node_ip_address=LOOPBACK,
        include_dashboard=False,
        log_to_driver=False,
        logging_level=logging.WARNING,
        configure_logging=True,
    )
    return ray


@contextlib.contextmanager
def ray_session(num_cpus: int, address: str | None = None) -> Iterator[Any]:
    """``ray`` ready to use: an instance already initialised in this process (reused, left running),
    else a private local one (``address`` None) or a connection to ``address``; what this call
    started or connected is shut down on exit, and the signal handlers Ray installs are restored."""
    ray = import_ray(local=address is None)
    if ray.is_initialized():
        yield ray
        return
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if address is None:
            init_local_ray(num_cpus)
        else:
            import logging

            _check_reachable(address)
            try:
                ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                hint = (
                    ""
                    if os.environ.get("RAY_AUTH_MODE")
                    else " (a cluster with token authentication needs RAY_AUTH_MODE=token and its token here)"
                )
                raise RayBackendError(f"cannot connect to the Ray cluster at {address}: {first}{hint}") from None
        yield ray
    finally:
        with contextlib.suppress(Exception):
            ray.shutdown()
        for s, h in saved.items():
            if h is not None:
                signal.signal(s, h)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail in seconds with one line when ``HOST:PORT`` (or ``ray://HOST:PORT``) does not answer:
    Ray itself retries a dead address for minutes. ``auto`` and other forms are left to Ray."""
    import socket

    hostport = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RayBackendError(
            f"cannot connect to the Ray cluster at {address}: {exc.strerror or type(exc).__name__}"
        ) from None


@lru_cache(maxsize=1)
def environment_fingerprint() -> str:
    """sha256 over the MuJoCo and numpy versions and the bytes of the code and MJCF a trajectory
    depends on: equal fingerprints, equal trajectories."""
    import mujoco
    import numpy as np

    h = hashlib.sha256(f"mujoco {mujoco.__version__} numpy {np.__version__}".encode())
    roots = [Path(__file__).resolve().parents[1] / pkg for pkg in _FINGERPRINT_PACKAGES]
    files = [(str(f.relative_to(r.parent)), f) for r in roots for f in r.rglob("*.py")]
    files += [(f"mjcf/{f.relative_to(ASSETS_DIR)}", f) for f in ASSETS_DIR.rglob("*") if f.is_file()]
    for name, f in sorted(files):
        h.update(name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _run_trajectory(cfg: DatagenConfig, index: int) -> tuple[str, TrajectoryResult]:
    """The task body: (this worker's fingerprint, the trajectory)."""
    return environment_fingerprint(), generate_trajectory(cfg, index)


def iter_results_ray(
    ray: Any,
    cfg: DatagenConfig,
    workers: int,
    window: int | None = None,
    on_submit: Callable[[int], None] | None = None,
) -> Generator[TrajectoryResult, None, None]:
    """Every trajectory of ``cfg`` in index order, one Ray task each (1 CPU).

    Tasks are submitted in :func:`datagen.schedule.dispatch_order` (costly ones first in each window).
    At most ``workers`` tasks are submitted and unfinished at any time (the run's parallelism,
    whatever the cluster's size), and at most ``window`` (default ``8 x workers``) are submitted and
    not yet yielded: finished results wait there for their turn, so a slow trajectory does not stall
    the others and the driver's memory is bounded. Stopping early (exception, signal, ``close()``)
    cancels every outstanding task and waits until Ray has stopped them."""
    n = cfg.trajectories
    workers = max(1, int(workers))
    window = max(workers, int(window or dispatch_block(workers)))
    order = dispatch_order(cfg, window)  # costly trajectories first in each window
    want = environment_fingerprint()
    task = ray.remote(num_cpus=1, max_retries=3)(_run_trajectory).options(name="datagen_trajectory")
    cfg_ref = ray.put(cfg)
    pending: dict[int, Any] = {}  # index -> ObjectRef of an unfinished task
    ready: dict[int, TrajectoryResult] = {}  # finished, waiting for their turn
    submitted = nxt_yield = 0
    try:
        while nxt_yield < n:
            while submitted < n and len(pending) < workers and submitted - nxt_yield < window:
                i = order[submitted]
                pending[i] = task.remote(cfg_ref, i)
                if on_submit is not None:
                    on_submit(i)
                submitted += 1
            if nxt_yield in ready:
                yield ready.pop(nxt_yield)
                nxt_yield += 1
                continue
            # a short timeout keeps the main thread responsive to signals
            done, _ = ray.wait(list(pending.values()), num_returns=1, timeout=0.2)
            for ref in done:
                i = next(k for k, v in pending.items() if v == ref)
                del pending[i]
                try:
                    got, res = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                    raise RuntimeError(
                        f"trajectory {i:05d} failed on a Ray worker: {type(cause).__name__}: {cause}"
                    ) from None
                if got != want:
                    raise RayBackendError(
                        f"trajectory {i:05d} came from a Ray worker whose trailer-twin code, assets or MuJoCo "
                        f"differ from the driver's (fingerprint {got} != {want}); install the same version "
                        "on every node"
                    )
                ready[i] = res
    finally:
        if pending:
            refs = list(pending.values())
            for ref in refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            with contextlib.suppress(Exception):  # cancelled tasks resolve (to an error) once stopped
                ray.wait(refs, num_returns=len(refs), timeout=10.0)
            pending.clear()
        ready.clear()


__all__ = [
    "LOOPBACK",
    "WORKER_NICENESS_ENV",
    "RayBackendError",
    "environment_fingerprint",
    "import_ray",
    "init_local_ray",
    "iter_results_ray",
    "prepare_environment",
    "ray_session",
]
