"""``python -m nav``: run a scenario closed loop against the twin, or replay a recorded run.

    python -m nav run SCENARIO.toml --out DIR [--trailer NAME] [--payload KG] [--payload-position X,Y,Z]
                      [--model DIR] [--residual on|off] [--rerun] [--robot twin|ros2]
    python -m nav replay run.mcap [...]          (nav.recording.replay)
    python -m experiments ...                (the paper's experiments)

Thin: parse into :class:`RunOptions` (the flags are its fields, ``ttutil.cli``), load, call
:func:`nav.loop.run_scenario`, print a summary. Bad input is one line on stderr and exit status 2;
a run that ends without reaching the goal exits 1.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, NoReturn

from nav.robots import TWIN, RobotBackend, RobotInputError, robot_backend
from training.paths import shipped_model_dir
from ttutil import progress
from ttutil.cli import add_options, option, options_from
from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.outpath import OutputPathError, check_output_dir
from ttutil.resources import DataDirError
from ttutil.shutdown import Interrupted, as_interrupted, graceful_shutdown
from twin import TRAILERS

if TYPE_CHECKING:
    from nav.scenario import Scenario

EXIT_OK, EXIT_FAILED_RUN, EXIT_BAD_INPUT = 0, 1, 2
# Imported where used: the scenario reader and the loop bring in the simulator (MuJoCo) and the
# recorders, a second or more that --help and a usage error must not wait for. They also load
# numpy's BLAS, which must come after main() sets OMP_NUM_THREADS=1: loaded before it, the demo's
# result moves in the 11th digit (multi-threaded reductions).


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, not argparse's usage block
        print(f"nav: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


class _BadInput(Exception):
    """One line for stderr; ``nav run`` exits with EXIT_BAD_INPUT."""


def _triple(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three finite numbers, m), got {text!r}")
    return vals  # type: ignore[return-value]


@dataclass(frozen=True)
class RunOptions:
    """``nav run``: one field per flag (``ttutil.cli`` makes the parser)."""

    scenario: str = option(
        help="scenario TOML, or the bare name of a shipped one (demo, leg1_suitcase, ...)", positional=True
    )
    out: str = option(help="output folder (result.json, config.json, run.mcap)")
    model: str | None = option(None, "nominal model checkpoint folder (default: the shipped models/nominal)")
    residual: Literal["on", "off"] = option("on", "online residual learning (eq. 5, 8); off = nominal model only")
    trailer: str | None = option(
        None,
        f"tow this trailer instead of the scenario's (one of: {', '.join(TRAILERS)})",
        choices=tuple(TRAILERS),
        metavar="NAME",
    )
    payload: float | None = option(None, "payload in kg instead of the scenario's payload_kg", metavar="KG")
    payload_position: tuple[float, float, float] | None = option(
        None,
        "plate stack on the deck instead of the scenario's payload_position_m: x, y (m) from the "
        "trailer's payload mount (x towards the hitch, y left), z (m) of its base above the mount",
        parse=_triple,
        metavar="X,Y,Z",
    )
    rerun: bool = option(False, "also write a Rerun recording run.rrd")
    quiet: bool = option(False, "no progress bar, no progress lines on stderr")
    robot: str = option(
        TWIN,
        "twin: lock-step in process (default); ros2: wall-clock time against a ROS 2 robot "
        "over DDS (e.g. python -m twin serve), see docs/ros2.md",
        metavar="{twin,ros2}",  # twin built in, the rest plugins (nav.robots), checked when asked for
    )
    lost_after: float | None = option(
        None,
        "--robot ros2: no /odom for S wall seconds ends the run as robot_lost (default 0.4)",
        metavar="S",
    )

    @property
    def overriding(self) -> bool:
        """The command line replaces one of the scenario's trailer, payload or payload position."""
        return any(v is not None for v in (self.trailer, self.payload, self.payload_position))


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m nav", description="Vehicle-trailer navigation stack (paper Sec. III-V).")
    sub = p.add_subparsers(dest="cmd", metavar="{run,replay}", parser_class=_Parser)
    add_options(sub.add_parser("run", help="run one scenario closed loop in the twin"), RunOptions)
    sub.add_parser("replay", help="replay a recorded run (nav.recording.replay)", add_help=False)
    return p


def _with_overrides(sc: Scenario, args: RunOptions) -> Scenario:
    """The scenario with the command line's --trailer / --payload / --payload-position over the
    file's values, re-validated (rating, deck, start and goal footprints); the overrides are kept in
    ``Scenario.overrides`` (config.json records them). ScenarioError (one line) naming the flags."""
    from nav.scenario import ScenarioError, check_scenario_geometry  # lazy: the simulator (module note)

    ov: dict = {}
    if args.trailer is not None:
        ov["trailer"] = args.trailer
    if args.payload is not None:
        if not (math.isfinite(args.payload) and args.payload >= 0.0):
            raise ScenarioError(f"--payload: must be a finite number >= 0 (kg), got {args.payload:g}")
        ov["payload_kg"] = float(args.payload)
    if args.payload_position is not None:
        ov["payload_position_m"] = tuple(args.payload_position)
    if not ov:
        return sc
    flags = " ".join(
        f"--{flag} {text}"
        for flag, text in (
            ("trailer", args.trailer),
            ("payload", None if args.payload is None else f"{args.payload:g}"),
            (
                "payload-position",
                None if args.payload_position is None else ",".join(f"{v:g}" for v in args.payload_position),
            ),
        )
        if text is not None
    )
    new = dataclasses.replace(sc, **ov, overrides=dict(ov))
    try:
        new.twin_config()
        new.check_payload()
        check_scenario_geometry(new)
    except ScenarioError as exc:
        raise ScenarioError(f"{flags}: {exc}") from None
    return new


def _summary(res: dict) -> str:
    ok = "SUCCESS" if res["success"] else f"FAILED ({res.get('failure_reason') or 'unknown'})"
    t = res.get("timing_ms", {})

    def ms(k: str) -> str:
        d = t.get(k) or {}
        med, p99 = d.get("median"), d.get("p99")
        return "n/a" if med is None else f"{med:6.1f} median / {p99:6.1f} p99"

    clear = res["min_clearance_m"]
    lines = [
        f"{res['scenario']}: {ok}",
        f"  trailer {res['trailer']} ({res['payload_kg']:g} kg), residual {'on' if res.get('residual') else 'off'}",
        f"  time {res['time_s']:.1f} s, path {res['path_length_m']:.1f} m, goal error {res['goal_error_m']:.2f} m",
        f"  collision {res['collision']}, jackknife {res['jackknife']}, min clearance "
        + ("n/a" if clear is None else f"{clear:.2f} m")
        + f", residual active {100 * res['residual_active_fraction']:.0f} % of ticks",
        f"  per tick [ms]: MPC {ms('mpc')} | perception {ms('perception')} | residual {ms('residual')}",
        f"                 stack {ms('stack')} | tick {ms('tick')} | planner {ms('planner')}",
        f"  replans {res.get('plans', 0)}, solver fallbacks {res.get('fallbacks', 0)}, "
        f"wall {res.get('wall_s', 0):.1f} s (x{res.get('realtime_factor') or 0:.1f} real time; "
        f"setup {res.get('setup_s', 0):.1f} s, MPC codegen {res.get('mpc_codegen_s', 0):.1f} s)",
    ]
    return "\n".join(lines)


def cmd_run(args: RunOptions) -> int:
    """``nav run``; SIGINT/SIGTERM stop it cleanly (ttutil.shutdown): robot closed, the bag so far
    kept as run.partial.mcap, result.json says "interrupted", exit 130/143 (docs/reliability.md)."""
    out = Path(args.out)
    try:
        with graceful_shutdown():
            return _cmd_run(args, out)
    except Interrupted as exc:
        print(f"nav: {exc.message()}; {_interrupted_record(out)}", file=sys.stderr)
        return exc.exit_code


def _interrupted_record(out: Path) -> str:
    try:
        res = json.loads((out / "result.json").read_text())
    except (OSError, ValueError):
        return "nothing written"
    if res.get("failure_reason") != "interrupted":
        return "nothing written"
    prev = f"; the earlier run was moved intact to {res['previous_run']}" if res.get("previous_run") else ""
    partial = (res.get("outputs") or {}).get("partial_mcap")
    bag = f"the bag so far kept as {partial}" if partial else "no bag kept"
    return f"{bag}, {out / 'result.json'} records it{prev}"


def _cmd_run(args: RunOptions, out: Path) -> int:
    """Check every input (scenario, --out, the robot's domain, the model) before anything runs."""
    try:
        sc = _scenario(args)
        _check_out(out)
        backend = _robot(args)
        model = _model_dir(args)
        if not args.quiet:  # loading torch and the model takes a few seconds: say so before
            print(
                f"nav: {sc.name}: {sc.trailer} ({sc.payload_kg:g} kg), model {model.name}; "
                "loading the model, setting up the twin and the MPC",
                file=sys.stderr,
                flush=True,
            )
        progress.enable(not args.quiet)  # the model's load, the MPC's first compile, long planner searches say so
        _load_model(model)
    except _BadInput as exc:
        print(f"nav: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if backend is not None:
        return _run_robot(backend, sc, out, model, args)
    return _run_twin(sc, out, model, args)


def _scenario(args: RunOptions) -> Scenario:
    from nav.scenario import ScenarioError, load_scenario  # lazy: the simulator (module note)

    try:
        return _with_overrides(load_scenario(args.scenario, check_geometry=not args.overriding), args)
    except ScenarioError as exc:
        raise _BadInput(str(exc)) from None


def _check_out(out: Path) -> None:
    from nav.loop.runner import RUN_FILES, foreign_run_files  # lazy: the loop's modules (module note)

    try:
        check_output_dir(out, RUN_FILES)
    except OutputPathError as exc:
        raise _BadInput(f"--out: {exc}") from None
    foreign = foreign_run_files(out) if out.is_dir() else []
    if foreign:  # a run replaces or removes its own earlier files only (docs/reliability.md)
        raise _BadInput(
            f"--out {out}: {', '.join(foreign)} there {'was' if len(foreign) == 1 else 'were'} not written "
            "by a nav run (nav replay writes run.rrd beside the bag) and would be replaced or removed; "
            "move it away or choose another --out"
        )


def _robot(args: RunOptions) -> RobotBackend | None:
    """The plugin behind ``--robot`` (None: the built-in twin); not installed, a bad ROS_DOMAIN_ID or
    a bad flag of the backend is bad input, one line, before the model loads."""
    if args.robot == TWIN:
        return None
    try:
        backend = robot_backend(args.robot)
        backend.check(args)
    except RobotInputError as exc:
        raise _BadInput(str(exc)) from None
    return backend


def _model_dir(args: RunOptions) -> Path:
    """The model's folder, checked without importing torch (training.checkpoint does)."""
    try:
        model = Path(args.model) if args.model is not None else shipped_model_dir()
    except DataDirError as exc:
        raise _BadInput(str(exc)) from None
    if not (model / "model.json").is_file():
        raise _BadInput(f"--model {model}: not a model folder (no model.json there)")
    return model


def _load_model(model: Path) -> None:
    """Load the checkpoint once to fail fast, before the twin is built; on a terminal a spinner
    covers the seconds torch takes to load (a log has the line printed before)."""
    loading = (
        progress.Waiting(f"loading the model {model.name} (and torch)", prefix="nav: ", after_s=1.0)
        if sys.stderr.isatty()
        else contextlib.nullcontext()
    )
    with loading:
        from training.checkpoint import CheckpointError, load_nominal  # lazy: torch, seconds to import

        try:
            load_nominal(model)
        except CheckpointError as exc:
            raise _BadInput(str(exc)) from None


def _run_twin(sc: Scenario, out: Path, model: Path, args: RunOptions) -> int:
    """``--robot twin``: the loop in lock-step with the twin in this process."""
    from nav import loop, scenario  # lazy: the loop and the simulator (module note)
    from training.checkpoint import CheckpointError  # lazy: torch (already loaded by _load_model)

    started = time.time()
    try:
        res = loop.run_scenario(
            sc,
            out,
            model_dir=model,
            residual=args.residual == "on",
            rerun=args.rerun,
            progress=not args.quiet,
            summary=True,
        )
    # a bad [nav.*] override, another robot's model
    except (scenario.ScenarioError, CheckpointError, OutputPathError) as exc:
        print(f"nav: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        recorded = _written_since(out / "result.json", started)
        print(
            f"nav: run failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            + (f" (result.json records it: {out / 'result.json'})" if recorded else " (no result.json written)"),
            file=sys.stderr,
        )
        return EXIT_FAILED_RUN
    for path in res.get("removed", []):
        print(f"nav: removed {path} (the earlier run's in {out}; this run wrote none)", file=sys.stderr)
    print(_summary(res))
    print(f"wrote {', '.join(res['outputs'].values())}")
    return EXIT_OK if res["success"] else EXIT_FAILED_RUN


def _run_robot(backend: RobotBackend, sc: Scenario, out: Path, model: Path, args: RunOptions) -> int:
    """``--robot ros2`` (a plugin, nav.robots): e.g. ros2edge.wallclock against the robot on DDS;
    SIGINT/SIGTERM stop it cleanly (zero command published, result.json says "interrupted", exit 128 + signal)."""
    if backend.fast_exit:
        _FAST_EXIT.append(True)
    try:
        with graceful_shutdown():
            res = backend.run(sc, out, model, args)
    except KeyboardInterrupt as exc:
        intr = as_interrupted(exc)
        where = out / "result.json"
        rec = _interrupted_record(out)
        print(
            f"nav: {intr.message()}; zero command published"
            + (f", {rec}" if rec != "nothing written" else f", {where} records it" if where.is_file() else ""),
            file=sys.stderr,
        )
        return intr.exit_code
    except RobotInputError as exc:  # ROS_DOMAIN_ID, DDS refused
        print(f"nav: {str(exc).splitlines()[0]}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        print(
            f"nav: run failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            f" (result.json records it: {out / 'result.json'})",
            file=sys.stderr,
        )
        return EXIT_FAILED_RUN
    print(_summary(res))
    wc = res.get("wallclock", {})
    print(
        f"  wall clock ({wc.get('clock')}): {wc.get('late_ticks')} late ticks of {wc.get('ticks')}, "
        f"{wc.get('stale_ticks')} stale-data ticks braked" + (f"; {res.get('error')}" if res.get("error") else "")
    )
    print(f"wrote {', '.join(res['outputs'].values())}")
    return EXIT_OK if res["success"] else EXIT_FAILED_RUN


def _written_since(path: Path, t0: float) -> bool:
    try:
        return path.stat().st_mtime >= t0 - 1.0
    except OSError:
        return False


def cmd_replay(argv: list[str]) -> int:
    try:
        from nav.recording.replay import main as replay_main  # lazy, optional: Rerun may not be installed
    except ImportError as exc:
        print(f"nav: replay is not available ({exc})", file=sys.stderr)
        return EXIT_BAD_INPUT
    rc = replay_main(argv)
    return int(rc or 0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if argv and argv[0] == "replay":
        return cmd_replay(argv[1:])
    if argv and argv[0] == "experiments":
        print("nav: the experiments run as `python -m experiments`", file=sys.stderr)
        return EXIT_BAD_INPUT
    args = _parser().parse_args(argv)
    if args.cmd == "run":
        return cmd_run(options_from(RunOptions, args))
    _parser().print_help()
    return EXIT_BAD_INPUT


_FAST_EXIT: list[bool] = []  # set by --robot ros2: leave at once once everything is written


if __name__ == "__main__":
    _rc = main()
    if _FAST_EXIT:
        # the zero command is out, result.json and run.mcap are closed: skip the interpreter's
        # teardown (torch alone takes seconds on a loaded machine), so the process ends promptly
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_rc)
    raise SystemExit(_rc)
