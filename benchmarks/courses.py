"""Long-trailer course matrix: ``python -m benchmarks.courses [--out DIR] [--seeds 0,1,2,3] [--only NAMES]``.

Runs the baggage dolly's four courses and the luggage cart's head-on hall course (``COURSES``), and a
generated long variant of the luggage cart on ``ci_short``, each with the robot's error sources off
(the ``make test`` setting) and on (``twin.latency.ErrorSources.robot()`` with the stack's latency
compensation, as ``make evaluate`` runs its legs), for every seed given; one run at a time (the
machine is shared). Prints one line per run and a table, and writes ``DIR/courses.json``. Exit 0 when
every run reached its goal with no collision and no jackknife, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
MODEL = REPO / "models" / "nominal"

# (scenario file stem, trailer override or None)
COURSES: tuple[tuple[str, str | None], ...] = (
    ("course_dolly_corner", None),
    ("course_dolly_uturn_hall", None),
    ("course_dolly_slalom", None),
    ("nav_cross_dolly", None),
    ("course_cart_head_on_hall", None),
    ("ci_short", "long_cart"),
)

# the generated long variant: the luggage cart with its tow bar, deck and axle moved back so that
# hitch -> rear axle is 2.5 m (the cart's is 1.82 m); every other number is the cart's
LONG_CART_SHIFT_M = 2.5 - 1.82


def make_long_cart(root: Path) -> str:
    """Write ``root/long_cart/`` (``python -m twin new-trailer long_cart --like luggage_cart --dir root`` in a
    child process, then the lengths moved back by ``LONG_CART_SHIFT_M``) and put ``root`` on
    ``$TRAILER_TWIN_TRAILERS``; its name. Must run before this process imports ``twin`` (the trailer
    registry is read at import)."""
    import subprocess

    if "twin" in sys.modules:
        raise RuntimeError("make_long_cart: call it before twin is imported (twin.TRAILERS is read at import)")
    if not (root / "long_cart").is_dir():
        cmd = [sys.executable, "-m", "twin", "new-trailer", "long_cart", "--like", "luggage_cart", "--dir", str(root)]
        subprocess.run(cmd, check=True, capture_output=True, cwd=REPO)
        xml = root / "long_cart" / "long_cart.xml"
        text = xml.read_text()
        d = LONG_CART_SHIFT_M
        bar = 0.70 + d
        i_bar = f"{1.2 * bar**2 / 12:.4f}"
        # the tow bar grows by d (its clevis, its CoM, its inertia m L^2 / 12), and every position of the cart
        # behind the clevis (deck, sites, castor pivots, axle, rigid wheels) moves back by d
        for a, b in (
            ('fromto="0 0 0 -0.70 0 0"', f'fromto="0 0 0 {-bar:.3f} 0 0"'),
            ('pos="-0.70 0 0"', f'pos="{-bar:.3f} 0 0"'),
            (
                'pos="-0.35 0 0" mass="1.2" diaginertia="0.0002 0.049 0.049"',
                f'pos="{-bar / 2:.3f} 0 0" mass="1.2" diaginertia="0.0002 {i_bar} {i_bar}"',
            ),
            ('pos="-1.30 ', f'pos="{-1.30 - d:.2f} '),
            ('pos="-0.78 ', f'pos="{-0.78 - d:.2f} '),
            ('pos="-1.82 ', f'pos="{-1.82 - d:.2f} '),
        ):
            if a not in text:
                raise RuntimeError(f"long_cart: {a!r} not in the luggage cart's MJCF any more")
            text = text.replace(a, b)
        xml.write_text(text)
    old = os.environ.get("TRAILER_TWIN_TRAILERS")
    os.environ["TRAILER_TWIN_TRAILERS"] = os.pathsep.join([*([old] if old else []), str(root)])
    return "long_cart"


ROW_KEYS = (
    "success",
    "failure_reason",
    "time_s",
    "goal_error_m",
    "min_clearance_m",
    "max_abs_hitch_rad",
    "collision",
    "jackknife",
    "plans",
    "yield_ticks",
    "straightening_manoeuvres",
    "back_off_manoeuvres",
    "cusps",
    "reverse_m",
)


def passed(r: dict) -> bool:
    return bool(r["success"]) and not r["collision"] and not r["jackknife"]


def format_row(r: dict) -> str:
    cl = r["min_clearance_m"]
    return (
        f"| {r['course']} | {r['trailer']} | {'on' if r['errors'] else 'off'} | {r['seed']} | "
        f"{'ok' if passed(r) else 'FAIL ' + (r['failure_reason'] or '?')} | {r['time_s']:.1f} | "
        f"{r['goal_error_m']:.2f} | {'-' if cl is None else f'{cl:.2f}'} | {r['max_abs_hitch_rad']:.2f} | "
        f"{r['plans']} | {r['yield_ticks']} | {r['straightening_manoeuvres']} | {r['back_off_manoeuvres']} | "
        f"{r['cusps']} |"
    )


HEADER = (
    "| course | trailer | errors | seed | result | time (s) | goal error (m) | clearance (m) | max hitch (rad) "
    "| plans | yield ticks | straighten | back off | cusps |\n| --- | --- | --- | --- | --- | --- | --- | --- "
    "| --- | --- | --- | --- | --- | --- |"
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.courses", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/courses", help="folder for the runs and courses.json")
    ap.add_argument("--seeds", default="0,1,2,3", help="comma list of seeds (replace each course's own)")
    ap.add_argument("--errors", default="off,on", help="comma list of off,on")
    ap.add_argument("--only", default="", help="comma list of course stems (default: all of COURSES)")
    a = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
        errs = [{"off": False, "on": True}[e.strip()] for e in a.errors.split(",") if e.strip()]
    except (ValueError, KeyError):
        print(f"benchmarks.courses: --seeds must be integers and --errors off/on, got {a.seeds!r} {a.errors!r}")
        return 2
    known = {c for c, _ in COURSES}
    only = [c.strip() for c in a.only.split(",") if c.strip()]
    bad = [c for c in only if c not in known]
    if bad:
        print(f"benchmarks.courses: unknown course {bad[0]!r} (known: {', '.join(sorted(known))})")
        return 2
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="long_trailers_"))
    if any(tr == "long_cart" for c, tr in COURSES if not only or c in only):
        make_long_cart(tmp)  # before the first twin import
    # lazy: the twin reads $TRAILER_TWIN_TRAILERS once, at its import (the long variant's folder, above)
    from benchmarks.course_run import run_one

    rows: list[dict] = []
    try:
        for stem, trailer in COURSES:
            if only and stem not in only:
                continue
            tr = trailer
            for err in errs:
                for seed in seeds:
                    tag = f"{stem}{'_' + tr if tr else ''}_{'on' if err else 'off'}_s{seed}"
                    res = run_one(stem, tr, seed, err, out / tag)
                    row = {"course": stem, "errors": err, "seed": seed, "trailer": res["trailer"]}
                    row.update({k: res[k] for k in ROW_KEYS})
                    rows.append(row)
                    print(format_row(row), flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    (out / "courses.json").write_text(json.dumps(rows, indent=1))
    print(HEADER)
    for r in rows:
        print(format_row(r))
    n_ok = sum(passed(r) for r in rows)
    print(f"benchmarks.courses: {n_ok} / {len(rows)} runs reached the goal with no collision and no jackknife")
    return 0 if n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
