"""The experiments as independent tasks, so ``make evaluate`` can spread them over processes.

Every task is a top-level function of picklable arguments (paths, names, the frozen EvalConfig);
it loads what it needs itself (the nominal model once per process) and returns picklable results.
:func:`call` wraps a task so that a failure comes back as data (one line + traceback) instead of
killing the pool.
"""

from __future__ import annotations

import functools
import os
import traceback
from pathlib import Path
from typing import Any

from .config import CONDITIONS, EvalConfig


def init_worker() -> None:
    """Pool initializer: one thread per process (the processes are the parallelism). The parent
    owns interruption (it terminates us); a worker stops when its parent dies, even by SIGKILL."""
    import signal

    from ttutil.shutdown import exit_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exit_with_parent()
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except Exception:  # noqa: BLE001 - torch is always there, but a worker must not die here
        pass


@functools.lru_cache(maxsize=4)
def _model(model_dir: str):
    from training.checkpoint import load_nominal

    return load_nominal(model_dir)


def call(fn_name: str, *args) -> tuple[str, Any, str]:
    """Run task ``fn_name`` -> ``("ok", value, "")`` or ``("error", "<Type>: <line>", traceback)``."""
    import sys
    import time

    t0, c0 = time.perf_counter(), time.process_time()
    what = " ".join(str(a)[:60] for a in args[:2] if isinstance(a, str))
    try:
        return "ok", globals()[fn_name](*args), ""
    except Exception as exc:  # noqa: BLE001 - reported by the runner
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        return "error", f"{type(exc).__name__}{': ' + msg if msg else ''}", traceback.format_exc()
    finally:
        print(
            f"  [task] {fn_name} {what}: cpu {time.process_time() - c0:.1f} s, wall {time.perf_counter() - t0:.1f} s",
            file=sys.stderr,
            flush=True,
        )


def generalization(cond_name: str, model_dir: str, cfg: EvalConfig):
    from .generalization import run_condition

    cond = {c.name: c for c in CONDITIONS}[cond_name]
    return run_condition(cond, _model(model_dir), cfg)


def tracking(trailer: str, kind: str, model_dir: str, cfg: EvalConfig):
    from .tracking import run_tracking

    return run_tracking(trailer, kind, _model(model_dir), cfg)


def transport(leg_path: str, model_dir: str, out: str, cfg: EvalConfig, residual: bool = True, tag: str = "") -> dict:
    from .transport import run_leg

    return run_leg(Path(leg_path), Path(model_dir), Path(out), cfg, residual=residual, tag=tag)


def ablation_variant(name: str, overrides: dict, model_dir: str, cfg: EvalConfig, out: str) -> dict:
    from .ablations import variant_entry

    return variant_entry(name, overrides, Path(out), cfg, log=lambda s: None)


def ablation_shipped(model_dir: str, cfg: EvalConfig) -> dict:
    from .ablations import shipped_entry

    return shipped_entry(_model(model_dir), Path(model_dir), cfg)


def sensitivity(cfg: EvalConfig) -> dict:
    """Payload sensitivity of the twin (twin.sensitivity) on its fixed turning course."""
    from twin import TRAILERS
    from twin.sensitivity import payload_sensitivity

    trailers = cfg.sensitivity_trailers or TRAILERS
    return payload_sensitivity(cfg.sensitivity_heavy_kg, cfg.sensitivity_light_kg, tuple(trailers))
