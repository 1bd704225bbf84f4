"""``python -m benchmarks.silence``: how long each documented command stays silent.

Runs each command on a pseudo-terminal (so it sees a TTY, as a user's shell gives it: line-buffered
output, spinners on) and records when each byte of output arrives. Reports per command the longest
silence: from the start to the first output, between two outputs, and from the last output to the
exit. The target (docs/benchmarks.md) is no silence over 2 s. A measurement, not a test: wall time
depends on the machine and its load.

    python -m benchmarks.silence [--out reports/silence.json] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import tempfile
import termios
import time
from pathlib import Path

from ttutil.atomic import write_json_atomic

PY = sys.executable


def commands(tmp: Path) -> dict[str, list[str]]:
    """The README's and the guides' commands, on small inputs (name -> argv), in an order where each
    one's inputs exist (datagen before training eval, nav run before replay)."""
    return {
        "twin info": [PY, "-m", "twin", "info", "--trailer", "platform_trolley"],
        "twin list": [PY, "-m", "twin", "list", "trailers"],
        "datagen": [PY, "-m", "datagen", "--out", str(tmp / "d.h5"), "--trajectories", "4", "--steps", "200"],
        "training eval": [
            PY,
            "-m",
            "training",
            "eval",
            "--model",
            "models/nominal",
            "--data",
            str(tmp / "d.h5"),
            "--out",
            str(tmp / "eval.json"),
        ],  # fmt: skip
        "nav run": [PY, "-m", "nav", "run", "scenarios/ci_short.toml", "--out", str(tmp / "run")],
        "nav replay": [PY, "-m", "nav", "replay", str(tmp / "run" / "run.mcap"), "--out", str(tmp / "r.rrd")],
        "twin new-trailer": [PY, "-m", "twin", "new-trailer", "my_cart", "--like", "luggage_cart", "--dir", str(tmp)],
        "twin render": [PY, "-m", "twin", "render", "luggage_cart", "--out", str(tmp / "cart.png")],
        "twin check-trailer": [PY, "-m", "twin", "check-trailer", "luggage_cart"],
        "training": [
            PY,
            "-m",
            "training",
            "--data",
            str(tmp / "d.h5"),
            "--out",
            str(tmp / "model"),
            "--epochs",
            "2",
            "--no-ablations",
        ],  # fmt: skip
        "benchmarks --only astar": [PY, "-m", "benchmarks", "--only", "astar", "--out", str(tmp / "bench.json")],
    }


def silences(argv: list[str], cwd: Path, timeout_s: float = 600.0) -> dict[str, float]:
    """Run ``argv`` on a pty; the longest gaps without output [s] and the exit status."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # a terminal's size: 120 x 40
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, close_fds=True)
    os.close(slave)
    stamps = [t0]
    while True:
        ready, _, _ = select.select([master], [], [], 0.05)
        if ready:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: every writer has closed the terminal (the command has exited)
                break
            if data:
                stamps.append(time.monotonic())
                continue
        if proc.poll() is not None and not ready:
            break
        if time.monotonic() - t0 > timeout_s:
            proc.kill()
            break
    rc = proc.wait()
    os.close(master)
    end = time.monotonic()
    gaps = [b - a for a, b in zip(stamps[:-1], stamps[1:], strict=True)]
    return {
        "first_output_s": round(stamps[1] - t0, 3) if len(stamps) > 1 else round(end - t0, 3),
        "max_silence_s": round(max([*gaps, end - stamps[-1]]), 3),
        "wall_s": round(end - t0, 3),
        "rc": rc,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.silence", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="reports/silence.json", help="the measurements as JSON")
    ap.add_argument("--only", nargs="*", help="command names to run (default: all)")
    args = ap.parse_args(argv)
    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="tt_silence_") as d:
        cmds = commands(Path(d))
        unknown = sorted(set(args.only or []) - set(cmds))
        if unknown:
            print(f"silence: unknown command {', '.join(unknown)} (known: {', '.join(cmds)})", file=sys.stderr)
            return 2
        out = {}
        for name, cmd in cmds.items():
            if args.only and name not in args.only:
                continue
            print(f"silence: {name} ...", file=sys.stderr, flush=True)
            out[name] = res = silences(cmd, repo)
            print(
                f"silence: {name}: first output {res['first_output_s']:.2f} s, longest silence "
                f"{res['max_silence_s']:.2f} s, wall {res['wall_s']:.1f} s, exit {res['rc']}",
                file=sys.stderr,
                flush=True,
            )
    write_json_atomic(Path(args.out), out)
    print(f"silence: wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
