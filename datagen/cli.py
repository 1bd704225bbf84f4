"""Command line: ``python -m datagen --out PATH --trajectories N --steps T --trailers A,B
--payloads P1,P2 --seed S --workers W [--backend local|ray] [--ray-address ADDR]
[--overwrite]`` (and ``python -m datagen import-mcap ...``).

Thin: parse, build a :class:`DatagenConfig`, call :func:`datagen.generate.generate_dataset`.
Bad input exits with status 2 and one line ``datagen: error: ...``; nothing is written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NoReturn

from ttutil.cli import add_options, option, options_from
from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.shutdown import Interrupted, graceful_shutdown
from twin import TERRAINS, TRAILERS

from .config import DatagenConfig, DatagenConfigError, RandomisationConfig

SUBCOMMANDS = ("import-mcap",)


class _OneLineParser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # argparse prints usage + message; we print one line
        raise _UsageError(message)


class _UsageError(Exception):
    pass


def _fail(msg: str, code: int = 2) -> int:
    print(f"datagen: error: {msg}", file=sys.stderr)
    return code


def _os_message(out: str, exc: OSError) -> str:
    """Our own OSErrors carry a full sentence; the system's carry strerror."""
    return f"cannot write {out}: {exc.strerror}" if exc.strerror else str(exc)


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


_D = DatagenConfig()
_R = _D.randomisation


@dataclass(frozen=True)
class DatagenOptions:
    """``python -m datagen``: one field per flag (``ttutil.cli`` makes the parser). The dataset's
    own settings become a :class:`DatagenConfig` (:func:`_build_config`); the rest say how to run."""

    out: str = option(help="output .h5 path (written atomically)")
    trajectories: int = option(_D.trajectories, "number of trajectories")
    steps: int = option(_D.steps, "control ticks per trajectory")
    trailers: str = option(
        ",".join(_D.trailers),
        f"comma-separated trailer names, from: {', '.join(TRAILERS)} (python -m twin list trailers)",
    )
    payloads: str = option(",".join(f"{x:g}" for x in _D.payloads_kg), "comma-separated payload levels in kg")
    seed: int = option(_D.seed, "master seed of the randomisation")
    workers: int = option(
        min(2, os.cpu_count() or 1),
        "worker processes (local) or trajectories computed at once (ray); default min(2, CPUs)",
    )
    backend: Literal["local", "ray"] = option(
        "local",
        "local: a process pool on this machine (default); ray: one Ray task per trajectory, "
        "same bits (needs the 'ray' extra)",
    )
    ray_address: str | None = option(
        None,
        "with --backend ray: a running Ray cluster to use (e.g. HEAD_IP:6379, or 'auto'); "
        "without it a private local instance on 127.0.0.1 runs this job",
    )
    overwrite: bool = option(False, "replace an existing output file")
    config: Path | None = option(
        None,
        "JSON file with a full DatagenConfig (e.g. a dataset's root 'config'); "
        "the flags above override its fields when given",
    )
    friction: str | None = option(
        None, f"floor friction range LO,HI (default: {','.join(f'{x:g}' for x in _R.friction_range)})"
    )
    terrains: str | None = option(
        None,
        f"comma-separated terrains to draw from, from: {', '.join(TERRAINS)} (default: {','.join(_R.terrains)})",
    )
    push_probability: float | None = option(
        None, f"share of trajectories with pushes (default: {_R.push_probability:g})"
    )
    no_progress: bool = option(False, "no progress bar")


def build_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="python -m datagen",
        description="Generate a vehicle-trailer dataset (HDF5 schema v1) from the twin with a simulated "
        "teleoperator. Subcommand: 'import-mcap BAG --out X.h5' converts a recorded bag.",
    )
    return add_options(p, DatagenOptions)


def _build_config(args: DatagenOptions, given: set[str]) -> DatagenConfig:
    base = DatagenConfig()
    if args.config is not None:
        try:
            base = DatagenConfig.from_dict(json.loads(args.config.read_text()))
        except OSError as exc:
            raise ValueError(f"cannot read --config {args.config}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"--config {args.config} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
        except TypeError as exc:
            raise ValueError(f"--config {args.config}: {exc}") from None
    changes: dict = {}
    if args.config is None or "trajectories" in given:
        changes["trajectories"] = args.trajectories
    if args.config is None or "steps" in given:
        changes["steps"] = args.steps
    if args.config is None or "seed" in given:
        changes["seed"] = args.seed
    if args.config is None or "trailers" in given:
        changes["trailers"] = tuple(_csv(args.trailers))
    if args.config is None or "payloads" in given:
        try:
            changes["payloads_kg"] = tuple(float(x) for x in _csv(args.payloads))
        except ValueError:
            raise ValueError(f"--payloads '{args.payloads}' must be comma-separated numbers in kg") from None
    rnd: dict = {}
    if args.friction is not None:
        try:
            lo, hi = (float(x) for x in _csv(args.friction))
        except ValueError:
            raise ValueError(f"--friction '{args.friction}' must be LO,HI") from None
        rnd["friction_range"] = (lo, hi)
    if args.terrains is not None:
        rnd["terrains"] = tuple(_csv(args.terrains))
        rnd["terrain_weights"] = tuple(1.0 for _ in rnd["terrains"])
    if args.push_probability is not None:
        rnd["push_probability"] = args.push_probability
    if rnd:
        changes["randomisation"] = (
            dataclasses.replace(base.randomisation, **rnd)
            if isinstance(base.randomisation, RandomisationConfig)
            else RandomisationConfig(**rnd)
        )
    return dataclasses.replace(base, **changes)


def _given_flags(argv: Sequence[str]) -> set[str]:
    return {a[2:].split("=", 1)[0].replace("-", "_") for a in argv if a.startswith("--")}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        with graceful_shutdown():  # from the start: a signal during the config checks is one line too
            return _main(argv)
    except Interrupted as exc:
        print(f"datagen: {exc.message()}; nothing written", file=sys.stderr)
        return exc.exit_code


def _main(argv: list[str]) -> int:
    if argv and argv[0] in SUBCOMMANDS:
        from . import mcap_import  # lazy: the bag reader, only when asked for

        return int(mcap_import.main(argv[1:]) or 0)
    if argv and not argv[0].startswith("-") and argv[0] not in SUBCOMMANDS:
        return _fail(f"unknown subcommand '{argv[0]}'; valid: {', '.join(SUBCOMMANDS)} (or options only)")
    try:
        args = options_from(DatagenOptions, build_parser().parse_args(argv))
    except _UsageError as exc:
        return _fail(str(exc))
    # lazy: h5py and the rollouts' simulator, not needed for --help or a usage error (Ray itself
    # loads only on --backend ray)
    from . import generate, ray_backend

    try:
        cfg = _build_config(args, _given_flags(argv))
        generate.check_twin_configs(cfg)  # TwinConfigError (a ValueError) names a value the twin refuses
    except (ValueError, DatagenConfigError) as exc:
        return _fail(str(exc))
    if args.workers < 1:
        return _fail(f"--workers must be >= 1, got {args.workers}")
    if args.ray_address is not None and args.backend != "ray":
        return _fail("--ray-address needs --backend ray")
    if args.ray_address is not None and not args.ray_address.strip():
        return _fail("--ray-address is empty")
    try:
        generate.check_writable(args.out, args.overwrite)
    except FileExistsError:
        return _fail(f"{args.out} already exists; pass --overwrite to replace it")
    except OSError as exc:
        return _fail(_os_message(args.out, exc))

    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    try:
        path = generate.generate_dataset(
            cfg,
            args.out,
            workers=args.workers,
            overwrite=args.overwrite,
            progress=not args.no_progress,
            backend=args.backend,
            ray_address=args.ray_address,
        )
    except Interrupted as exc:
        print(f"datagen: {exc}; no dataset written ({args.out} untouched)", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print(f"datagen: interrupted; no dataset written ({args.out} untouched)", file=sys.stderr)
        return 130
    except ray_backend.RayBackendError as exc:
        return _fail(str(exc), 1)
    except OSError as exc:
        return _fail(_os_message(args.out, exc), 1)
    del path  # generate_dataset logged where it wrote
    return 0


__all__ = ["build_parser", "main"]
