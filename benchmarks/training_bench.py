"""Benchmarks for ``make bench``: paper-scale training wall time and the online residual update.

Both run on the twin's own data, made here (seeded): the training bench on a freshly generated
paper-scale dataset (``make datagen``'s arguments) unless it is given one, the residual bench on
one datagen trajectory, so ``make bench`` needs nothing but a clone.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from datagen.config import TRAINING_PAYLOAD_MAX_KG, DatagenConfig
from datagen.generate import generate_dataset
from datagen.rollout import generate_trajectory
from training.checkpoint import load_nominal
from training.data import load_dataset
from training.paths import shipped_model_dir
from training.residual import OnlineResidual, ResidualConfig
from training.train import TrainConfig, train_nominal

RESIDUAL_TRAILER = "platform_trolley"


def run_train_bench(data_path: str | os.PathLike | None = None) -> dict:
    """Wall seconds to train the paper-configured nominal model (TrainConfig defaults).

    ``data_path``: a dataset to train on (``make bench`` passes the paper-scale one its datagen
    section made, or ``--data``); None: the paper-scale dataset (40 trajectories x 1500 steps,
    ``datagen.config.DatagenConfig()``, 2 workers) generated first into a temp folder (its
    generation is not part of the figure). Includes loading, windowing, training with early
    stopping and test evaluation. Target <= 180 s on the 2-core machine.
    """
    with tempfile.TemporaryDirectory(prefix="train_bench_") as tmp:
        made = None
        if data_path is None:
            t0 = time.perf_counter()
            data_path = generate_dataset(DatagenConfig(), Path(tmp) / "rollouts.h5", workers=2, progress=False)
            made = time.perf_counter() - t0
        t0 = time.perf_counter()
        cfg = TrainConfig()
        ds = load_dataset(data_path, cfg.n_f, cfg.N)
        train_nominal(ds, cfg)
        wall = time.perf_counter() - t0
    return {
        "train_paper_scale_s": wall,
        "data": "generated (DatagenConfig())" if made is not None else str(data_path),
        "datagen_s": made,
    }


def residual_trajectory(steps: int, seed: int = 0):
    """One twin trajectory of ``steps`` ticks from datagen (the teleoperator's excitation)."""
    # the heaviest training payload: the residual has work to do
    cfg = DatagenConfig(
        trajectories=1, steps=steps, trailers=(RESIDUAL_TRAILER,), payloads_kg=(TRAINING_PAYLOAD_MAX_KG,), seed=seed
    )
    res = generate_trajectory(cfg, 0)
    if res.trajectory is None:
        raise RuntimeError(f"datagen dropped the residual bench's trajectory (seed {seed})")
    return res.trajectory


def run_residual_bench(
    model_dir: str | os.PathLike | None = None,
    ticks: int = 400,
    warmup: int = 220,
    cfg: ResidualConfig | None = None,
    seed: int = 0,
) -> dict[str, float]:
    """Milliseconds per ``OnlineResidual.update()`` (gradient steps + sigma/s_e) at a full n_t window.

    Drives the shipped nominal model's residual with a twin trajectory made by datagen (the
    platform trolley at the heaviest training payload; one cut short by a jackknife gives fewer
    timed ticks), so the numbers are those of a residual fed real data. One torch thread (as in
    the nav loop).
    """
    model = load_nominal(Path(model_dir) if model_dir is not None else shipped_model_dir())
    tr = residual_trajectory(warmup + ticks, seed)
    n = min(len(tr), warmup + ticks)
    if n <= warmup:
        raise RuntimeError(f"the residual bench's trajectory has {len(tr)} ticks, fewer than the warm-up {warmup}")
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        res = OnlineResidual(model, cfg or ResidualConfig())
        times = []
        for k in range(n):
            res.observe(tr.state[k].copy(), tr.input[k].copy())
            t = time.perf_counter()
            res.update()
            if k >= warmup:
                times.append((time.perf_counter() - t) * 1e3)
    finally:
        torch.set_num_threads(old)
    return {"median": float(np.median(times)), "p99": float(np.percentile(times, 99))}


if __name__ == "__main__":
    import json
    import sys

    out: dict = {"residual_update_ms": run_residual_bench()}
    if len(sys.argv) > 1:
        out["train"] = run_train_bench(sys.argv[1])
    print(json.dumps(out, indent=2))
