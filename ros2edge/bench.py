"""``make bench``'s DDS section (``python -m ros2edge bench [N]``): round-trip latency and the closed
loop's tick timing over DDS.

Both against ``python -m twin serve`` in a subprocess, on loopback DDS (the shipped loopback-only
configuration unless ``CYCLONEDDS_URI`` is set) and a private DDS domain:

- **Round trip** (``dds_roundtrip_ms``): the server in ``--lockstep`` (each command steps the twin
  once and publishes at once); from ``/cmd_ackermann`` published here to the resulting ``/odom``
  received here. It includes the twin's own step (physics + LiDAR, reported beside it as
  ``server_step_ms``); ``transport_ms`` = round trip - step, per median. Against a real-time robot
  a command additionally waits up to one control period (100 ms) for the robot's next step.
- **Closed loop**: ``nav run --robot ros2`` (in this process) against the real-time server on a
  short course: the tick's timing (``timing_ms.tick``), late ticks and stale-data ticks.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from nav.scenario import load_scenario
from ros2edge.wallclock import run_ros2
from ros2wire import dds, msgs

SCENARIO = "scenarios/ci_short.toml"


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": int(a.size)}


def _serve(scenario: str, report: Path, env: dict[str, str], *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "twin", "serve", scenario, "--report", str(report), "--quiet", *extra],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop(proc: subprocess.Popen, report: Path) -> dict[str, Any]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return json.loads(report.read_text()) if report.is_file() else {}


def measure_roundtrip(scenario: str, n: int, env: dict[str, str], tmp: Path, timeout_s: float = 60.0) -> dict[str, Any]:
    report = tmp / "lockstep.json"
    server = _serve(scenario, report, env, "--lockstep", "--duration", "100000")
    node = dds.Node("dds_bench", domain=int(env["ROS_DOMAIN_ID"]))
    got: list[float] = []
    try:
        node.subscription(
            "/odom", "nav_msgs/msg/Odometry", lambda m: got.append(time.perf_counter()), qos=dds.SENSOR_READER
        )
        pub = node.publisher("/cmd_ackermann", "ackermann_msgs/msg/AckermannDriveStamped", qos=dds.COMMAND_WRITER)
        frames = msgs.FrameIds()
        t_end = time.monotonic() + timeout_s
        while not got:  # the server is up and matched: it answers a command with a step
            if time.monotonic() > t_end or server.poll() is not None:
                raise RuntimeError("twin serve --lockstep never answered a command")
            if pub.matched():
                pub.publish(msgs.ackermann_msg(time.time_ns(), frames, 0.0, 0.0))
            node.spin_once(0.2)
        node.spin_until(time.monotonic() + 0.5)  # drain answers to the probing commands
        rtt: list[float] = []
        for _ in range(n):
            k = len(got)
            t0 = time.perf_counter()
            pub.publish(msgs.ackermann_msg(time.time_ns(), frames, 0.0, 0.0))
            t_give_up = time.monotonic() + 2.0
            while len(got) == k:
                if time.monotonic() > t_give_up:
                    raise RuntimeError(f"no /odom within 2 s of command {len(rtt) + 1}")
                node.spin_once(0.5)
            rtt.append(1e3 * (got[k] - t0))
    finally:
        node.close()
        rep = _stop(server, report)
    out = _stats(rtt)
    step = rep.get("step_ms", {})
    out["server_step_ms"] = step
    if step.get("median") is not None:
        out["transport_ms"] = max(0.0, out["median"] - float(step["median"]))
    return out


def measure_closed_loop(
    scenario: str, model_dir: str, time_limit_s: float, env: dict[str, str], tmp: Path
) -> dict[str, Any]:
    sc = load_scenario(scenario)
    sc = dataclasses.replace(sc, time_limit_s=min(sc.time_limit_s, time_limit_s))
    report = tmp / "closed_loop_report.json"
    server = _serve(str(scenario), report, env)
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "CYCLONEDDS_URI")}
    os.environ.update({k: env[k] for k in saved})
    try:
        res = run_ros2(sc, tmp / "run", model_dir, residual=True)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        rep = _stop(server, report)
    t = res.get("timing_ms", {})
    wc = res.get("wallclock", {})
    return {
        "tick_ms": t.get("tick"),
        "stack_ms": t.get("stack"),
        "io_ms": t.get("io"),
        "ticks": res.get("ticks"),
        "late_ticks": wc.get("late_ticks"),
        "stale_ticks": wc.get("stale_ticks"),
        "success": res.get("success"),
        "failure_reason": res.get("failure_reason"),
        "server_late_steps": rep.get("late_steps"),
        "server_rtf": rep.get("rtf_achieved"),
        "collision": rep.get("collision"),
        "time_s": res.get("time_s"),
    }


def run_dds_bench(
    scenario: str = SCENARIO,
    model_dir: str = "models/nominal",
    n_roundtrips: int = 300,
    loop_time_limit_s: float = 20.0,
) -> dict[str, Any]:
    """``{"median", "p99", ... round trip ms, "closed_loop": {...}}`` (module docstring)."""
    env = dict(os.environ)
    dds.ensure_dds_config(env)
    env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 230))
    env.setdefault("OMP_NUM_THREADS", "1")
    repo = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = repo + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryDirectory(prefix="bench_dds_") as d:
        tmp = Path(d)
        out = measure_roundtrip(scenario, n_roundtrips, env, tmp)
        try:
            out["closed_loop"] = measure_closed_loop(scenario, model_dir, loop_time_limit_s, env, tmp)
        except Exception as exc:  # the round trip stands on its own
            out["closed_loop"] = {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}
    out["config"] = env["CYCLONEDDS_URI"]
    if not all(math.isfinite(out[k]) for k in ("median", "p99")):
        raise ValueError("non-finite round trip")
    return out
