"""Payload sensitivity of the twin on one fixed turning course (a measurement, not a tuning target).

``python -m twin.sensitivity [--heavy 60 --light 10] [--json PATH] [--md PATH]`` drives every trailer over the same
open-loop course twice (flat floor, friction 0.8, zero sensor noise, castors parked straight, seed 0) and
reports the RMS difference between the heavy and the light run of the hitch angle (deg) and of the
trailer yaw rate omega_zeta (rad/s). The course: 3 s straight at 0.6 m/s, then 27 s of slaloms and
turns (steering 0.45 sin(2 pi t / 9 s) + 0.2 sin(2 pi t / 3.1 s), speed 0.6 + 0.3 sin(2 pi t / 7 s) m/s),
then 5 s of a hard left at 0.8 m/s. ``make evaluate`` writes the table (:func:`markdown_table`, with the
"before" column of ``docs/payload-sensitivity-before.md``) to ``reports/payload_sensitivity.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from ttutil.atomic import temp_path_beside, write_json_atomic
from twin import TRAILERS
from twin.config import NoiseConfig, TwinConfig
from twin.sim import Twin

COURSE_S = 35.0

BEFORE_DOC = Path(__file__).resolve().parents[1] / "docs" / "payload-sensitivity-before.md"


def read_before(path: Path = BEFORE_DOC) -> dict[str, dict[str, float]]:
    """The "before" column: the same measurement (60 vs 10 kg) recorded on earlier physics, from the
    table of ``docs/payload-sensitivity-before.md``; ``{}`` where that file is absent (an installed wheel)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {}
    rows = [
        [c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines() if line.startswith("|")
    ]
    if len(rows) < 2:
        return {}
    head = rows[0]
    return {r[0]: {k: float(v) for k, v in zip(head[1:], r[1:], strict=True)} for r in rows[2:]}


BEFORE: dict[str, dict[str, float]] = read_before()


def course_command(t_s: float) -> tuple[float, float]:
    """(v_m_s, delta_rad) of the fixed course at time t_s."""
    if t_s < 3.0:
        return 0.6, 0.0
    if t_s < 30.0:
        tc = t_s - 3.0
        v = 0.6 + 0.3 * math.sin(2 * math.pi * tc / 7.0)
        d = 0.45 * math.sin(2 * math.pi * tc / 9.0) + 0.2 * math.sin(2 * math.pi * tc / 3.1)
        return v, d
    return 0.8, 0.55


def run_course(trailer: str, payload_kg: float) -> tuple[np.ndarray, np.ndarray]:
    """Hitch angle (rad) and trailer yaw rate (rad/s) at every control step of the course."""
    tw = Twin(
        TwinConfig(
            trailer=trailer,
            payload_kg=float(payload_kg),
            noise=NoiseConfig.zero(),
            lidar=False,
            random_castors=False,
            seed=0,
        )
    )
    obs = tw.reset()
    n = int(round(COURSE_S / tw.cfg.control_dt_s))
    theta, omega = np.empty(n), np.empty(n)
    for k in range(n):
        v, d = course_command(obs.t_s)
        obs = tw.step(v, d)
        theta[k] = tw.hitch_angle_true()
        omega[k] = obs.state_true[4]
    return theta, omega


def payload_sensitivity(
    heavy_kg: float = 60.0, light_kg: float = 10.0, trailers: tuple[str, ...] = TRAILERS
) -> dict[str, dict[str, float]]:
    """{trailer: {"rms_hitch_deg", "rms_yaw_rate_rad_s", "max_abs_hitch_heavy_deg"}} heavy vs light."""
    out = {}
    for tr in trailers:
        th_h, om_h = run_course(tr, heavy_kg)
        th_l, om_l = run_course(tr, light_kg)
        out[tr] = {
            "rms_hitch_deg": float(np.degrees(np.sqrt(np.mean((th_h - th_l) ** 2)))),
            "rms_yaw_rate_rad_s": float(np.sqrt(np.mean((om_h - om_l) ** 2))),
            "max_abs_hitch_heavy_deg": float(np.degrees(np.max(np.abs(th_h)))),
        }
    return out


def markdown_table(
    now: dict[str, dict[str, float]], heavy_kg: float = 60.0, light_kg: float = 10.0, before: dict | None = None
) -> str:
    """The payload-sensitivity table (markdown): per trailer, RMS hitch-angle and trailer-yaw-rate
    differences heavy vs light, before (``BEFORE``, only for 60 vs 10 kg) and now."""
    if before is None:
        before = BEFORE if (heavy_kg, light_kg) == (60.0, 10.0) else {}

    def _b(tr: str, key: str, fmt: str, unit: str) -> str:
        v = before.get(tr, {}).get(key)
        return "n/a" if v is None else f"{format(v, fmt)} {unit}"

    lines = [
        f"| trailer | RMS hitch-angle difference, before | now | RMS trailer-yaw-rate difference, before | now |"
        f" max hitch angle {heavy_kg:g} kg |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for tr, r in now.items():
        lines.append(
            f"| {tr} | {_b(tr, 'rms_hitch_deg', '.2f', 'deg')} | {r['rms_hitch_deg']:.2f} deg | "
            f"{_b(tr, 'rms_yaw_rate_rad_s', '.3f', 'rad/s')} | {r['rms_yaw_rate_rad_s']:.3f} rad/s | "
            f"{r['max_abs_hitch_heavy_deg']:.1f} deg |"
        )
    return "\n".join(lines) + "\n"


def write_text_atomic(path: str, text: str) -> None:
    """``text`` to ``path`` through a temporary file beside it (nothing half-written)."""
    tmp = temp_path_beside(path)
    tmp.write_text(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m twin.sensitivity", description=__doc__.splitlines()[0])
    p.add_argument("--heavy", type=float, default=60.0, help="heavy payload, kg")
    p.add_argument("--light", type=float, default=10.0, help="light payload, kg")
    p.add_argument("--trailers", default=",".join(TRAILERS))
    p.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    p.add_argument("--md", default=None, help="also write the markdown table to this file")
    args = p.parse_args(argv)
    trailers = tuple(t.strip() for t in args.trailers.split(",") if t.strip())
    bad = [t for t in trailers if t not in TRAILERS]
    if bad:
        print(f"error: --trailers: unknown trailer(s) {','.join(bad)} (valid: {','.join(TRAILERS)})", file=sys.stderr)
        return 2
    res = payload_sensitivity(args.heavy, args.light, trailers)
    if args.json:
        write_json_atomic(args.json, res)
    if args.md:
        write_text_atomic(args.md, markdown_table(res, args.heavy, args.light))
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
