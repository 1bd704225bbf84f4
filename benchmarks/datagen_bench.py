"""``make bench`` sections of datagen: the paper-scale dataset's wall time, and how datagen scales.

- :func:`run_datagen_bench`: ``datagen_paper_scale_s``, the default (paper-scale) dataset, 40 x 1500
  steps, with 2 local workers.
- :func:`run_scaling_bench`: ``datagen_scaling``, one seeded workload (``SCALING_CFG``: the 40
  trajectories of the paper-scale set, 500 steps each) with the local pool and with Ray at 1 and 2
  workers: ``{BACKEND: {WORKERS: {"wall_s", "efficiency"}}}``, efficiency = wall(1) / (workers x
  wall(workers)), plus ``ray_overhead_vs_local`` ``{WORKERS: wall_ray / wall_local}``; each run twice,
  interleaved, the fastest counts. The local pool's parallel entries also carry ``startup_s`` (its
  worker processes' start-up, measured apart, :func:`datagen.generate.pool_startup_s`) and the raw
  output a per-phase breakdown of every local run (``breakdown``: driver and worker CPU seconds, the
  cores the run got (CPU seconds per wall second), the machine's load average).

What a wall time includes: for the local pool everything a run does (spawning its worker processes
included, as every local run does: ``startup_s`` says how much of it that is); for Ray a run on an
instance that is already up, its workers warmed by one small run before (a Ray cluster is long-lived:
its start-up, reported as ``ray_startup_s`` in the raw output, is paid once, not per dataset). The Ray
instance is the same private one the CLI starts: 127.0.0.1 only, 2 CPUs, no dashboard, usage statistics
off.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path

from datagen.config import DatagenConfig
from datagen.generate import generate_dataset, pool_startup_s
from datagen.ray_backend import import_ray, init_local_ray
from ttutil.words import counted

# the paper-scale set's 40 trajectories (trailers, payloads, terrains, seed: what `make datagen` writes),
# 500 steps each instead of 1500: 20000 control ticks, so a worker's start-up (~0.3-0.5 s) and the last
# trajectory's tail are small against the work, as in a user's run, and every run twice fits in a few
# minutes on two cores (the 12 x 500 set used before had one heightfield trajectory holding a quarter of
# all the work, so one worker always waited for it)
SCALING_CFG = dataclasses.replace(DatagenConfig(), steps=500)
STARTUP_REPEATS = 3  # pool start-up measured this often per worker count, the median counts
SCALING_WORKERS: tuple[int, ...] = (1, 2)
SCALING_REPEATS = 2  # each (backend, workers) run this often, interleaved; the fastest counts


def run_datagen_bench(workers: int = 2, cfg: DatagenConfig | None = None, out: Path | None = None) -> float:
    """Generate the default (paper-scale) dataset; returns wall seconds. ``out``: keep it there (the
    harness hands it to the training section), else it goes to a temp dir that is removed."""
    cfg = cfg or DatagenConfig()
    if out is not None:
        t0 = time.perf_counter()
        generate_dataset(cfg, out, workers=workers, progress=False, overwrite=True)
        return time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="datagen_bench_") as tmp:
        t0 = time.perf_counter()
        generate_dataset(cfg, Path(tmp) / "rollouts.h5", workers=workers, progress=False)
        return time.perf_counter() - t0


def _timed(cfg: DatagenConfig, out: Path, workers: int, backend: str, phases: list[dict] | None = None) -> float:
    """Wall seconds of one run; ``phases`` (local runs) gets its breakdown: driver CPU, worker CPU (the
    pool's processes, reaped by the run), load average before and after."""
    load0, c0, ch0 = os.getloadavg()[0], time.process_time(), os.times()
    t0 = time.perf_counter()
    generate_dataset(cfg, out, workers=workers, progress=False, backend=backend, overwrite=True)
    wall = time.perf_counter() - t0
    if phases is not None:
        ch1 = os.times()
        children_s = ch1.children_user + ch1.children_system - ch0.children_user - ch0.children_system
        phases.append(
            {
                "workers": workers,
                "wall_s": wall,
                "driver_cpu_s": time.process_time() - c0,
                "worker_cpu_s": max(0.0, children_s),
                # CPU the run got per second of its wall time (<= workers + driver): below the worker count
                # on a loaded machine, where other processes take the cores the pool asked for
                "cores_used": (time.process_time() - c0 + max(0.0, children_s)) / wall,
                "load_avg_1min": [load0, os.getloadavg()[0]],
            }
        )
    return wall


def _efficiency(walls: dict[int, float], startup: dict[int, float] | None = None) -> dict[str, dict[str, float]]:
    w1 = walls[1]
    out = {str(n): {"wall_s": w, "efficiency": w1 / (n * w)} for n, w in walls.items()}
    for n, s in (startup or {}).items():
        out[str(n)]["startup_s"] = s
    return out


def run_scaling_bench(
    cfg: DatagenConfig = SCALING_CFG,
    workers: tuple[int, ...] = SCALING_WORKERS,
    backends: tuple[str, ...] = ("local", "ray"),
    repeats: int = SCALING_REPEATS,
) -> dict:
    """``{"local": {"1": {"wall_s", "efficiency"}, "2": ...}, "ray": {...}, "ray_overhead_vs_local":
    {"1": f, "2": f}, "workload": str, "ray_startup_s": f, "runs_s": {BACKEND: {WORKERS: [s, ...]}}}``.

    Every (backend, workers) run is made ``repeats`` times, the rounds interleaved (local and Ray
    alike see the machine's load drift) and the fastest counts: on a shared machine other processes
    only ever add time. A backend that fails is an ``{"error": ...}`` entry of its own (the other is
    still measured)."""
    if 1 not in workers:
        raise ValueError("the scaling bench needs the 1-worker run (efficiency is relative to it)")
    out: dict = {
        "workload": f"{counted(cfg.trajectories, 'trajectory')} x {counted(cfg.steps, 'step')}, seed {cfg.seed}; "
        f"fastest of {repeats}"
    }
    runs: dict[str, dict[int, list[float]]] = {b: {n: [] for n in workers} for b in backends}
    errors: dict[str, str] = {}
    phases: list[dict] = []
    startup: dict[int, float] = {}
    if "local" in backends:
        try:
            for n in workers:
                if n > 1:
                    startup[n] = statistics.median(pool_startup_s(cfg, n) for _ in range(STARTUP_REPEATS))
        except Exception as exc:  # noqa: BLE001
            errors["local"] = _one_line("local", exc)
    with tempfile.TemporaryDirectory(prefix="datagen_scaling_") as tmp, contextlib.ExitStack() as stack:
        if "ray" in backends:
            try:
                out["ray_startup_s"] = _start_ray(stack, cfg, Path(tmp), max(workers))
            except Exception as exc:  # noqa: BLE001 - a section of its own
                errors["ray"] = _one_line("ray", exc)
        for _ in range(repeats):
            for backend in backends:
                if backend in errors:
                    continue
                for n in workers:
                    try:
                        ph = phases if backend == "local" else None
                        runs[backend][n].append(_timed(cfg, Path(tmp) / f"{backend}.h5", n, backend, ph))
                    except Exception as exc:  # noqa: BLE001
                        errors[backend] = _one_line(backend, exc)
                        break
    walls = {b: {n: min(v) for n, v in r.items()} for b, r in runs.items() if b not in errors}
    for b in backends:
        out[b] = {"error": errors[b]} if b in errors else _efficiency(walls[b], startup if b == "local" else None)
    if "local" in walls and "ray" in walls:
        out["ray_overhead_vs_local"] = {str(n): walls["ray"][n] / walls["local"][n] for n in workers}
    out["runs_s"] = {b: {str(n): v for n, v in r.items()} for b, r in runs.items()}
    if phases:
        out["breakdown"] = phases
    return out


def _one_line(backend: str, exc: BaseException) -> str:
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{backend}: {type(exc).__name__}{': ' + first if first else ''}"


def _start_ray(stack: contextlib.ExitStack, cfg: DatagenConfig, tmp: Path, cpus: int) -> float:
    """A local Ray instance for the runs (unless one is up), its workers warmed; returns start-up s."""
    ray = import_ray(local=True)
    t0 = time.perf_counter()
    if not ray.is_initialized():
        init_local_ray(num_cpus=cpus)
        stack.callback(ray.shutdown)
    warm = dataclasses.replace(cfg, trajectories=cpus, steps=20)
    generate_dataset(warm, tmp / "warm.h5", workers=cpus, progress=False, backend="ray", overwrite=True)
    return time.perf_counter() - t0


if __name__ == "__main__":
    import json

    print(json.dumps(run_scaling_bench(), indent=2))
