"""``make bench`` section: wall time of the paper-scale dataset (40 x 1500 steps) with 2 workers."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from .config import DatagenConfig
from .generate import generate_dataset


def run_datagen_bench(workers: int = 2, cfg: DatagenConfig | None = None) -> float:
    """Generate the default (paper-scale) dataset into a temp dir; returns wall seconds."""
    cfg = cfg or DatagenConfig()
    with tempfile.TemporaryDirectory(prefix="datagen_bench_") as tmp:
        t0 = time.perf_counter()
        generate_dataset(cfg, Path(tmp) / "rollouts.h5", workers=workers, progress=False)
        return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"datagen_paper_scale_s: {run_datagen_bench():.2f}")
