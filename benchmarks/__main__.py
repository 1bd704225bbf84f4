"""``python -m benchmarks --out reports/bench.json`` (``make bench``)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ttutil.atomic import write_json_atomic
from ttutil.cli import add_options, option, options_from
from ttutil.helpfmt import DefaultsHelpFormatter

from .harness import COMPONENTS, check, collect, format_table


@dataclass(frozen=True)
class BenchOptions:
    """``python -m benchmarks``: one field per flag (``ttutil.cli`` makes the parser)."""

    out: str = option(help="bench.json path (reports/bench.json)")
    data: str | None = option(None, "dataset for the training benchmark (default: it generates the paper-scale one)")
    model: str = option("models/nominal", "model for the closed-loop tick benchmark")
    only: str = option(",".join(COMPONENTS), f"comma list of {','.join(COMPONENTS)}")
    strict: bool = option(False, "exit 1 when a target is missed or a component failed (left-out ones do not count)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="trailer-twin performance benchmarks",
        formatter_class=DefaultsHelpFormatter,
    )
    return add_options(ap, BenchOptions)


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    a = options_from(BenchOptions, build_parser().parse_args(argv))
    comps = tuple(c.strip() for c in a.only.split(",") if c.strip())
    bad = [c for c in comps if c not in COMPONENTS]
    if bad:
        print(f"error: --only: unknown component(s) {','.join(bad)} (valid: {','.join(COMPONENTS)})", file=sys.stderr)
        return 2
    out = Path(a.out)
    if out.suffix != ".json":
        print(f"error: --out must be a .json file, got {out}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    bench, raw = collect(a.data, a.model, comps)
    write_json_atomic(out, bench)
    write_json_atomic(out.with_name(out.stem + "_raw.json"), raw)
    print(format_table(bench))
    print(f"wrote {out} (raw outputs: {out.with_name(out.stem + '_raw.json')}); {time.perf_counter() - t0:.1f} s")
    rows = check(bench)
    if a.strict and any(r["ok"] is not True and not r.get("skipped") for r in rows):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
