"""``python -m twin check-trailer NAME``: is a trailer's MJCF fit for the stack? Runs, in order,

1. **geometry**: the layout rules of :mod:`twin.layout` (footprint, axle, castors, shimmy);
2. **hitch stop**: :func:`twin.layout.hitch_stop_problems` (symmetric stop, trailer clear of the vehicle there);
3. **static loads**: settled at rest, empty and with the check's payload at the deck centre, against the
   lever rule (:func:`twin.statics.static_load_problems`);
4. **short drive**: 20 s of scripted commands (straight, both turns, a reverse, a stop) on the flat floor,
   empty and with the payload: no stall, no slip, no divergence (finite state, upright trailer), no contact
   of trailer and vehicle, no jackknife;
5. **closed loop**: the CI smoke course ``scenarios/ci_short.toml`` with this trailer, as
   ``python -m nav run ci_short --trailer NAME --out OUT`` in a child process (twin does not import nav:
   docs/architecture.md), its result.json read back;

then prints one verdict line on stdout (``PASS`` or ``FAIL: <check>: <first problem>``); progress on stderr.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from ttutil.progress import Waiting
from twin import layout
from twin import names as tn
from twin.castors import settle_at_rest
from twin.compose import compile_model
from twin.config import NoiseConfig, TwinConfig
from twin.sim import Twin
from twin.state import IPSI, IZETA
from twin.statics import static_load_problems
from twin.trailers import rated_payload_kg

COURSE = "ci_short"
# (seconds, speed m/s, central steering rad): straight, left, right, straight, reverse, stop
DRIVE_SCRIPT = ((3.0, 0.6, 0.0), (5.0, 0.6, 0.25), (5.0, 0.6, -0.25), (2.0, 0.6, 0.0), (3.0, -0.3, 0.0), (2.0, 0, 0))
MIN_SPEED_FRACTION = 0.6  # mean body speed while driving, of the commanded speed
MAX_SLIP_FRACTION = 0.05  # mean drive-tyre slip speed, of the mean body speed
MAX_TILT_RAD = 0.3  # trailer roll or pitch


@dataclass
class Check:
    name: str
    problems: list[str] = field(default_factory=list)
    skipped: str = ""
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.problems and not self.skipped


def _compile(trailer: str, payload_kg: float = 0.0):
    return compile_model(TwinConfig(trailer=trailer, payload_kg=payload_kg, lidar=False))


def geometry(trailer: str, payload_kg: float) -> list[str]:
    m, ids = _compile(trailer)
    return [f"{rule}: {p}" for rule in ("footprint", "axle", "castors", "shimmy") for p in layout.RULES[rule](m, ids)]


def hitch_stop(trailer: str, payload_kg: float) -> list[str]:
    m, ids = _compile(trailer)
    return layout.hitch_stop_problems(m, ids)


def static_loads(trailer: str, payload_kg: float) -> list[str]:
    out = []
    for kg in sorted({0.0, payload_kg}):
        m, ids = _compile(trailer, kg)
        d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
        out += [f"{kg:g} kg: {p}" for p in static_load_problems(m, d, ids)]
    return out


def short_drive(trailer: str, payload_kg: float) -> list[str]:
    out = []
    for kg in sorted({0.0, payload_kg}):
        out += [f"{kg:g} kg: {p}" for p in _drive(trailer, kg)]
    return out


def _drive(trailer: str, payload_kg: float) -> list[str]:
    tw = Twin(TwinConfig(trailer=trailer, payload_kg=payload_kg, noise=NoiseConfig.zero(), lidar=False))
    tw.reset()
    speed, slip, cmd = [], [], []
    tilt = 0.0
    for seconds, v, delta in DRIVE_SCRIPT:
        for _ in range(round(seconds / tw.cfg.control_dt_s)):
            obs = tw.step(v, delta)
            if not (np.all(np.isfinite(tw.data.qpos)) and np.all(np.isfinite(tw.data.qvel))):
                return [f"diverged at t = {obs.t_s:.1f} s (non-finite state)"]
            c = tw.collision_report()
            if c.self_collision:
                theta = math.degrees(float(obs.state_true[IPSI] - obs.state_true[IZETA]))
                return [f"jackknife or trailer-vehicle contact at t = {obs.t_s:.1f} s (hitch {theta:.0f} deg)"]
            h = tw.health_report()
            if h.stall:
                return [f"stalled at t = {h.first_stall_t_s:.1f} s (the drive cannot tow it)"]
            xmat = tw.data.xmat[tw.ids.trailer_body].reshape(3, 3)
            tilt = max(tilt, math.acos(min(1.0, float(xmat[2, 2]))))
            if v != 0.0:
                speed.append(abs(h.body_speed_m_s))
                slip.append(h.slip_speed_m_s)
                cmd.append(abs(v))
    out = []
    if tilt > MAX_TILT_RAD:
        out.append(f"the trailer tilted {math.degrees(tilt):.0f} deg (roll or pitch)")
    mean_v, mean_cmd, mean_slip = float(np.mean(speed)), float(np.mean(cmd)), float(np.mean(slip))
    if mean_v < MIN_SPEED_FRACTION * mean_cmd:
        out.append(f"mean speed {mean_v:.2f} m/s of {mean_cmd:.2f} m/s commanded")
    if mean_slip > MAX_SLIP_FRACTION * mean_v:
        out.append(f"drive slip {mean_slip:.3f} m/s, more than {MAX_SLIP_FRACTION:.0%} of the speed {mean_v:.2f} m/s")
    return out


def closed_loop(trailer: str, out_dir: Path, quiet: bool = False) -> list[str]:
    """``nav run ci_short --trailer NAME --out OUT_DIR`` in a child process (its progress on our stderr)."""
    cmd = [sys.executable, "-m", "nav", "run", COURSE, "--trailer", trailer, "--out", str(out_dir)]
    if quiet:
        cmd.append("--quiet")
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=None, text=True, env=dict(os.environ))
    result = out_dir / "result.json"
    try:
        res = json.loads(result.read_text())
    except (OSError, ValueError):
        tail = (proc.stdout or "").strip().splitlines()[-1:] or [f"exit {proc.returncode}"]
        return [f"nav run wrote no result ({tail[0]})"]
    if res.get("success"):
        return []
    return [
        f"{COURSE}: {res.get('failure_reason')} after {res.get('time_s', float('nan')):.1f} s, "
        f"goal error {res.get('goal_error_m', float('nan')):.2f} m ({result})"
    ]


CHECKS: dict[str, Callable[[str, float], list[str]]] = {
    "geometry": geometry,
    "hitch stop": hitch_stop,
    "static loads": static_loads,
    "short drive": short_drive,
}


def check_trailer(
    trailer: str,
    *,
    payload_kg: float | None = None,
    out_dir: Path | None = None,
    course: bool = True,
    quiet: bool = False,
    stream: TextIO | None = None,
) -> list[Check]:
    """Every check's result, in order. ``payload_kg`` None: the trailer's rated payload. ``out_dir``: where the
    closed-loop run writes (default ``runs/check-trailer/NAME``). Progress lines on ``stream`` (stderr)."""
    err = sys.stderr if stream is None else stream
    kg = rated_payload_kg(trailer) if payload_kg is None else float(payload_kg)
    n = len(CHECKS) + 1
    results = []

    def say(text: str) -> None:
        if not quiet:
            print(f"check-trailer {trailer}: {text}", file=err, flush=True)

    try:
        _compile(trailer)
    except Exception as exc:  # an MJCF that does not compile: nothing else can run
        c = Check("compile", [_one_line(exc)])
        say(f"compile: FAIL: {c.problems[0]}")
        return [c, *(Check(name, skipped="the MJCF does not compile") for name in [*CHECKS, f"closed loop {COURSE}"])]
    for k, (name, fn) in enumerate(CHECKS.items(), 1):
        say(f"[{k}/{n}] {name} ...")
        t0 = time.perf_counter()
        try:
            with _spinner(f"check-trailer {trailer}: [{k}/{n}] {name}", err, quiet):
                problems = fn(trailer, kg)
        except Exception as exc:  # a check that cannot run on this MJCF fails with the reason
            problems = [_one_line(exc)]
        c = Check(name, problems, seconds=time.perf_counter() - t0)
        results.append(c)
        say(f"[{k}/{n}] {name}: {'ok' if c.ok else 'FAIL: ' + '; '.join(problems)} ({c.seconds:.1f} s)")
    name = f"closed loop {COURSE}"
    if not course:
        results.append(Check(name, skipped="--no-course"))
        say(f"[{n}/{n}] {name}: skipped (--no-course)")
    elif not all(c.ok for c in results):
        results.append(Check(name, skipped="an earlier check failed"))
        say(f"[{n}/{n}] {name}: skipped (an earlier check failed)")
    else:
        out = Path("runs") / "check-trailer" / trailer if out_dir is None else Path(out_dir)
        say(f"[{n}/{n}] {name}: python -m nav run {COURSE} --trailer {trailer} --out {out} ...")
        t0 = time.perf_counter()
        c = Check(name, closed_loop(trailer, out, quiet=quiet), seconds=time.perf_counter() - t0)
        results.append(c)
        say(f"[{n}/{n}] {name}: {'ok' if c.ok else 'FAIL: ' + '; '.join(c.problems)} ({c.seconds:.1f} s, in {out})")
    return results


def _spinner(what: str, stream: TextIO, quiet: bool):
    """On a terminal, a spinner with the seconds while a check runs; elsewhere nothing (the check's
    start and end lines are in the log)."""
    import contextlib

    tty = not quiet and hasattr(stream, "isatty") and stream.isatty()
    return Waiting(what, after_s=1.0, force=True, stream=stream) if tty else contextlib.nullcontext()


def _one_line(exc: BaseException) -> str:
    text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def verdict(trailer: str, results: list[Check]) -> tuple[bool, str]:
    """(passed, the one verdict line). Skipping the closed loop by request passes the rest only."""
    failed = [c for c in results if c.problems]
    if failed:
        first = failed[0]
        more = f" (and {', '.join(c.name for c in failed[1:])})" if len(failed) > 1 else ""
        return False, f"check-trailer {trailer}: FAIL: {first.name}: {first.problems[0]}{more}"
    skipped = [c for c in results if c.skipped]
    ran = ", ".join(c.name for c in results if not c.skipped)
    if skipped:
        return True, f"check-trailer {trailer}: PASS ({ran}; not run: {', '.join(c.name for c in skipped)})"
    return True, f"check-trailer {trailer}: PASS ({ran})"
