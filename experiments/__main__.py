"""``python -m experiments --model DIR --out reports [--reduced]`` (``make evaluate``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import NoReturn

from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.outpath import OutputPathError
from ttutil.shutdown import Interrupted, graceful_shutdown
from twin import gap as twin_gap

from .config import CONDITION_NAMES, SECTIONS, EvalConfig, reduced_config
from .report import write_report


def _report_only(out_dir: str) -> int:
    path = Path(out_dir) / "metrics.json"
    try:
        metrics = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        print(f"error: {path}: cannot read metrics ({type(exc).__name__}: {str(exc).splitlines()[0]})", file=sys.stderr)
        return 2
    n_c = EvalConfig().n_c
    print(f"wrote {write_report(metrics, Path(out_dir), n_c, metrics.get('meta', {}))}")
    return 0


class _OneLineParser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, not argparse's usage block
        print(f"experiments: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    ap = _OneLineParser(prog="python -m experiments", description="The paper's experiments in the twin -> reports/")
    ap.add_argument("--model", required=True, help="nominal model folder (models/nominal)")
    ap.add_argument("--out", required=True, help="output folder (reports)")
    ap.add_argument(
        "--reduced", action="store_true", help="short drives, two conditions, one short leg (the make-test check)"
    )
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma list of {','.join(SECTIONS)}")
    ap.add_argument(
        "--conditions",
        default=None,
        help=f"comma list of {','.join(CONDITION_NAMES)} (default: all; trailer-twin list conditions)",
    )
    ap.add_argument("--data", default=None, help="dataset for the ablation models (default data/rollouts.h5)")
    ap.add_argument("--no-rerun", action="store_true", help="skip the Rerun recordings of the transport legs")
    ap.add_argument("--seed", type=int, default=0, help="seed of the twin's noise and disturbances")
    ap.add_argument(
        "--gap",
        default=EvalConfig().gap.name,
        choices=tuple(twin_gap.REGISTRY),
        help="the evaluation twin's reality-gap profile in tracking and generalization (twin.gap; none: the "
        "training twin, no gap-free companion)",
    )
    ap.add_argument(
        "--report-only", action="store_true", help="rewrite OUT/REPORT.md from an existing OUT/metrics.json"
    )
    ap.add_argument("--workers", type=int, default=2, help="processes for the independent experiment tasks (default 2)")
    return ap


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    a = build_parser().parse_args(argv)

    if a.report_only:
        return _report_only(a.out)
    sections = tuple(s.strip() for s in a.only.split(",") if s.strip())
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        print(f"error: --only: unknown section(s) {','.join(bad)} (valid: {','.join(SECTIONS)})", file=sys.stderr)
        return 2
    overrides: dict = {"seed": a.seed, "gap": twin_gap.load(a.gap)}
    if a.conditions:
        conds = tuple(c.strip() for c in a.conditions.split(",") if c.strip())
        badc = [c for c in conds if c not in CONDITION_NAMES]
        if badc:
            print(
                f"error: --conditions: unknown condition(s) {','.join(badc)} (valid: {','.join(CONDITION_NAMES)})",
                file=sys.stderr,
            )
            return 2
        overrides["conditions"] = conds
    if a.data:
        overrides["ablation_data"] = a.data
    if a.workers < 1:
        print(f"error: --workers must be >= 1, got {a.workers}", file=sys.stderr)
        return 2
    if a.no_rerun:
        overrides["rerun"] = False
    cfg = reduced_config(**overrides) if a.reduced else EvalConfig(**overrides)

    # lazy: the runner and the checkpoint reader load torch, MuJoCo and CasADi (seconds); --help,
    # --report-only and a bad argument answer without them
    from training.checkpoint import CheckpointError

    from .runner import run_evaluation  # lazy: as above

    try:
        with graceful_shutdown():
            _, code = run_evaluation(a.model, a.out, cfg, sections, workers=a.workers)
    except Interrupted as exc:
        print(
            f"experiments: {exc.message()}; no metrics.json or REPORT.md written (earlier ones in {a.out} kept)",
            file=sys.stderr,
        )
        return exc.exit_code
    except (CheckpointError, OutputPathError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":
    sys.exit(main())
