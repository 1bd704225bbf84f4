"""Command line: ``python -m training --data PATH --out DIR`` and ``python -m training eval ...``."""

from __future__ import annotations

import argparse
import sys

from datagen.io import DatasetError
from ttutil.helpfmt import DefaultsHelpFormatter
from twin.paper import PAPER_HORIZON


class _OneLineParser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    """argparse that reports bad usage as one line (``training: error: ...``), exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"training: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _train_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="python -m training",
        description="Train the nominal trailer model (paper Alg. 1). Evaluate a model: python -m training eval --help",
    )
    p.add_argument("--data", required=True, help="schema-v1 HDF5 dataset (python -m datagen)")
    p.add_argument("--out", required=True, help="checkpoint folder to write (e.g. models/nominal)")
    p.add_argument(
        "--loss",
        choices=("rolling", "single"),
        default="rolling",
        help="rolling (Alg. 1) or single-step teacher-forced",
    )
    p.add_argument(
        "--n-f", type=int, default=PAPER_HORIZON.n_f, help=f"history frames n_f (paper: {PAPER_HORIZON.n_f})"
    )
    p.add_argument("--horizon", type=int, default=PAPER_HORIZON.N, help=f"rolling steps N (paper: {PAPER_HORIZON.N})")
    p.add_argument("--epochs", type=int, default=None, help="max epochs (default from TrainConfig)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (1 is fastest for these tiny layers)")
    p.add_argument("--no-ablations", action="store_true", help="skip the loss / history ablation runs")
    p.add_argument("--quiet", action="store_true", help="no progress bars, one log line per epoch")
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint in --out")
    return p


def _eval_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="python -m training eval",
        description="Rolling RMSE of omega_zeta per step 1..N over every window of a dataset",
    )
    p.add_argument("--model", required=True, help="checkpoint folder")
    p.add_argument("--data", required=True, help="schema-v1 HDF5 dataset")
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--horizon", type=_horizon, default=None, help="N in [1, 1000] (default: the model's)")
    return p


def _horizon(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= n <= 1000:
        raise argparse.ArgumentTypeError(f"must be in [1, 1000] steps, got {n}")
    return n


def _loading(what: str):
    """A spinner on a terminal while a slow import runs (nothing in a log: its lines follow soon)."""
    import contextlib

    from ttutil.progress import Waiting

    if not sys.stderr.isatty():
        return contextlib.nullcontext()
    return Waiting(what, prefix="training: ", after_s=1.0, force=True)


def main(argv: list[str] | None = None) -> int:
    from ttutil.shutdown import Interrupted, graceful_shutdown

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
        from training.checkpoint import CheckpointError
    try:
        if argv[:1] == ["eval"]:
            a = _eval_parser().parse_args(argv[1:])
            from training.evaluate import evaluate_checkpoint
            from ttutil.atomic import write_json_atomic
            from ttutil.outpath import check_output_file

            check_output_file(a.out, overwrite=True)  # a folder, device or unwritable folder: before work
            doc = evaluate_checkpoint(a.model, a.data, a.horizon)
            write_json_atomic(a.out, doc)
            r = doc["rmse_omega"]
            print(
                f"{doc['windows']} windows; rolling RMSE omega step 1 {r[0]:.4f}, step {len(r)} {r[-1]:.4f} "
                f"rad/s (std {doc['omega_std']:.4f}); wrote {a.out}"
            )
            return 0
        a = _train_parser().parse_args(argv)
        from training.pipeline import run_training
        from training.train import TrainConfig

        kw = {"loss": a.loss, "n_f": a.n_f, "horizon": a.horizon, "seed": a.seed, "threads": a.threads}
        if a.epochs is not None:
            kw["max_epochs"] = a.epochs
        cfg = TrainConfig.from_dict(kw)
        run_training(a.data, a.out, cfg, ablations=not a.no_ablations, progress=not a.quiet, overwrite=a.overwrite)
        return 0
    except (DatasetError, CheckpointError, OSError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"training: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
