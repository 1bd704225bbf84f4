"""Command line: ``python -m training --data PATH --out DIR`` and ``python -m training eval ...``."""

from __future__ import annotations

import argparse
import contextlib
import sys
from dataclasses import dataclass
from typing import Any, Literal

from datagen.io import DatasetError
from ttutil.atomic import write_json_atomic
from ttutil.cli import add_options, option, options_from
from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.outpath import check_output_file
from ttutil.progress import Waiting
from ttutil.shutdown import Interrupted, graceful_shutdown
from twin.paper import PAPER_HORIZON


class _OneLineParser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    """argparse that reports bad usage as one line (``training: error: ...``), exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"training: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


@dataclass(frozen=True)
class TrainOptions:
    """``python -m training``: one field per flag (``ttutil.cli`` makes the parser)."""

    data: str = option(help="schema-v1 HDF5 dataset (python -m datagen)")
    out: str = option(help="checkpoint folder to write (e.g. models/nominal)")
    loss: Literal["rolling", "single"] = option("rolling", "rolling (Alg. 1) or single-step teacher-forced")
    n_f: int = option(PAPER_HORIZON.n_f, f"history frames n_f (paper: {PAPER_HORIZON.n_f})")
    horizon: int = option(PAPER_HORIZON.N, f"rolling steps N (paper: {PAPER_HORIZON.N})")
    epochs: int | None = option(None, "max epochs (default from TrainConfig)")
    seed: int = option(0, "seed of the weights' initialisation and the batches")
    threads: int = option(1, "torch CPU threads (1 is fastest for these tiny layers)")
    no_ablations: bool = option(False, "skip the loss / history ablation runs")
    quiet: bool = option(False, "no progress bars, one log line per epoch")
    overwrite: bool = option(False, "replace an existing checkpoint in --out")


def _horizon(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= n <= 1000:
        raise argparse.ArgumentTypeError(f"must be in [1, 1000] steps, got {n}")
    return n


@dataclass(frozen=True)
class EvalOptions:
    """``python -m training eval``: one field per flag."""

    model: str = option(help="checkpoint folder")
    data: str = option(help="schema-v1 HDF5 dataset")
    out: str = option(help="JSON file to write")
    horizon: int | None = option(None, "N in [1, 1000] (default: the model's)", parse=_horizon)


def _train_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="python -m training",
        description="Train the nominal trailer model (paper Alg. 1). Evaluate a model: python -m training eval --help",
    )
    return add_options(p, TrainOptions)


def _eval_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="python -m training eval",
        description="Rolling RMSE of omega_zeta per step 1..N over every window of a dataset",
    )
    return add_options(p, EvalOptions)


def _loading(what: str):
    """A spinner on a terminal while a slow import runs (nothing in a log: its lines follow soon)."""
    if not sys.stderr.isatty():
        return contextlib.nullcontext()
    return Waiting(what, prefix="training: ", after_s=1.0, force=True)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        with graceful_shutdown():
            return _main(argv)
    except Interrupted as exc:
        what = "no checkpoint written" if argv[:1] != ["eval"] else "no evaluation written"
        print(f"training: {exc.message()}; {what} (--out untouched)", file=sys.stderr)
        return exc.exit_code


def _main(argv: list[str]) -> int:
    with _loading("loading torch"):  # a few seconds of silence otherwise, on a terminal
        from training.checkpoint import CheckpointError  # lazy: torch, not needed for --help
    try:
        if argv[:1] == ["eval"]:
            return _evaluate(options_from(EvalOptions, _eval_parser().parse_args(argv[1:])))
        return _train(options_from(TrainOptions, _train_parser().parse_args(argv)))
    except (DatasetError, CheckpointError, OSError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"training: error: {msg}", file=sys.stderr)
        return 2


def _evaluate(a: EvalOptions) -> int:
    from training.evaluate import evaluate_checkpoint  # lazy: torch

    check_output_file(a.out, overwrite=True)  # a folder, device or unwritable folder: before work
    doc = evaluate_checkpoint(a.model, a.data, a.horizon)
    write_json_atomic(a.out, doc)
    r = doc["rmse_omega"]
    print(
        f"{doc['windows']} windows; rolling RMSE omega step 1 {r[0]:.4f}, step {len(r)} {r[-1]:.4f} "
        f"rad/s (std {doc['omega_std']:.4f}); wrote {a.out}"
    )
    return 0


def _train(a: TrainOptions) -> int:
    # lazy: torch
    from training.pipeline import TrainConfig, run_training

    kw: dict[str, Any] = {"loss": a.loss, "n_f": a.n_f, "horizon": a.horizon, "seed": a.seed, "threads": a.threads}
    if a.epochs is not None:
        kw["max_epochs"] = a.epochs
    cfg = TrainConfig.from_dict(kw)
    run_training(a.data, a.out, cfg, ablations=not a.no_ablations, progress=not a.quiet, overwrite=a.overwrite)
    return 0


if __name__ == "__main__":
    sys.exit(main())
