"""The experiments as independent tasks, so ``make evaluate`` can spread them over processes.

Every task is registered in :data:`TASKS` by name with its function and its default keyword
arguments. ``TASKS.load(name, **kwargs)`` binds one call (a picklable :class:`TaskCall`: the
name and the arguments; the worker finds the function in its own copy of the registry), and
:func:`call` runs it, a failure coming back as data (:class:`TaskResult` with
:class:`TaskStatus`) instead of killing the pool. Each task loads what it needs itself (the
nominal model once per process) and returns picklable results.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch

from training.checkpoint import load_nominal
from ttutil.shutdown import exit_with_parent
from twin import TRAILERS
from twin.sensitivity import payload_sensitivity

from . import ablations, generalization, tracking, transport
from .config import EvalConfig
from .registry import CONDITIONS, Registry


class TaskStatus(enum.Enum):
    OK = "ok"
    FAILED = "failed"  # raised: the runner reports it, the others still run
    UNAVAILABLE = "unavailable"  # a condition this twin cannot build: reported, not a failure


@dataclasses.dataclass(frozen=True)
class TaskResult:
    status: TaskStatus
    value: Any = None
    error: str = ""  # "<Type>: <first line>" (FAILED) or the reason (UNAVAILABLE)
    traceback: str = ""

    @property
    def ok(self) -> bool:
        return self.status is TaskStatus.OK


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    name: str
    fn: Callable[..., Any]
    defaults: Mapping[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class TaskCall:
    """One bound task: picklable (a name and arguments), run by :func:`call`."""

    name: str
    kwargs: Mapping[str, Any]

    def label(self) -> str:
        """The call's first two arguments where they are strings (a leg, a trailer and model, ...)."""
        return " ".join(v[:60] for v in list(self.kwargs.values())[:2] if isinstance(v, str))


class TaskRegistry(Registry[TaskSpec]):
    def load(self, name: str, /, **overrides: Any) -> TaskCall:  # type: ignore[override]
        spec = self[name]  # the call's own arguments first, in the order given, then the defaults left
        return TaskCall(name, overrides | {k: v for k, v in spec.defaults.items() if k not in overrides})


TASKS = TaskRegistry("task")


def task(name: str, **defaults: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        TASKS.register(name, TaskSpec(name, fn, defaults))
        return fn

    return wrap


def init_worker() -> None:
    """Pool initializer: one thread per process (the processes are the parallelism). The parent
    owns interruption (it terminates us); a worker stops when its parent dies, even by SIGKILL."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exit_with_parent()
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)


@functools.lru_cache(maxsize=4)
def _model(model_dir: str):
    return load_nominal(model_dir)


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}{': ' + msg if msg else ''}"


def call(job: TaskCall) -> TaskResult:
    """Run one bound task; its cpu and wall time go to stderr."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        return TaskResult(TaskStatus.OK, TASKS[job.name].fn(**job.kwargs))
    except generalization.ConditionUnavailable as exc:
        return TaskResult(TaskStatus.UNAVAILABLE, error=_one_line(exc).split(": ", 1)[-1])
    except Exception as exc:  # noqa: BLE001 - reported by the runner
        return TaskResult(TaskStatus.FAILED, error=_one_line(exc), traceback=traceback.format_exc())
    finally:
        print(
            f"  [task] {job.name} {job.label()}: cpu {time.process_time() - c0:.1f} s, "
            f"wall {time.perf_counter() - t0:.1f} s",
            file=sys.stderr,
            flush=True,
        )


@task("generalization")
def _generalization(cond_name: str, model_dir: str, cfg: EvalConfig):
    return generalization.run_condition(CONDITIONS[cond_name], _model(model_dir), cfg)


@task("tracking")
def _tracking(trailer: str, kind: str, model_dir: str, cfg: EvalConfig):
    return tracking.run_tracking(trailer, kind, _model(model_dir), cfg)


@task("transport", residual=True, tag="")
def _transport(leg_path: str, model_dir: str, out: str, cfg: EvalConfig, residual: bool, tag: str) -> dict:
    return transport.run_leg(Path(leg_path), Path(model_dir), Path(out), cfg, residual=residual, tag=tag)


@task("ablation_variant")
def _ablation_variant(name: str, overrides: dict, out: str, cfg: EvalConfig) -> dict:
    return ablations.variant_entry(name, overrides, Path(out), cfg, log=lambda s: None)


@task("ablation_shipped")
def _ablation_shipped(model_dir: str, cfg: EvalConfig) -> dict:
    return ablations.shipped_entry(_model(model_dir), Path(model_dir), cfg)


@task("sensitivity")
def _sensitivity(cfg: EvalConfig) -> dict:
    """Payload sensitivity of the twin (twin.sensitivity) on its fixed turning course."""
    trailers = cfg.sensitivity_trailers or TRAILERS
    return payload_sensitivity(cfg.sensitivity_heavy_kg, cfg.sensitivity_light_kg, tuple(trailers))
