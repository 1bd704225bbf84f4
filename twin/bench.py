"""Twin benchmark: real-time factor per trailer and overhead over bare mujoco.mj_step.

rtf = simulated seconds per second of one core (LiDAR at 10 Hz, default sensor noise, four
obstacles, random in-range commands). overhead_vs_mj_step = the twin's time / the time of bare
``mujoco.mj_step`` for the same number of physics steps on the same model, measured in the same
process, interleaved with the twin runs. Medians over ``repeats``.

Time is the thread's CPU time (``time.thread_time``): on a dedicated core it equals wall time, and
on a shared machine (CI, several engineers on two cores) it is not inflated by other processes'
time slices. ``rtf_wall`` is reported beside it.
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

from twin import TRAILERS
from twin.config import CircleObstacle, TwinConfig
from twin.sim import Twin


def _bench_one(trailer: str, sim_s: float, seed: int) -> tuple[float, float]:
    obstacles = tuple(CircleObstacle(x=4.0 + 3.0 * i, y=(-1.0) ** i * 2.0, r=0.4) for i in range(4))
    tw = Twin(TwinConfig(trailer=trailer, payload_kg=10.0, obstacles=obstacles, seed=seed, lidar=True))
    tw.reset()
    p = tw.params
    n = int(round(sim_s / p.control_dt_s))
    rng = np.random.default_rng(seed)
    cmds = np.c_[rng.uniform(-0.3, 1.0, n), rng.uniform(-p.max_steer_rad, p.max_steer_rad, n)]
    cmds = np.repeat(cmds[::10], 10, axis=0)[:n]  # hold each command 1 s
    # Interleaved per control step: bare mj_step runs the very same physics from a copy of the
    # twin's state (the copy is not timed), then the twin steps; drift in machine load hits both.
    m = tw.model
    bare = mujoco.MjData(m)
    steps = round(p.control_dt_s / p.timestep_s)
    twin_cpu = bare_cpu = twin_wall = 0.0
    for v, dl in cmds:
        mujoco.mj_copyData(bare, m, tw.data)
        t0 = time.thread_time()
        mujoco.mj_step(m, bare, nstep=steps)
        t1 = time.thread_time()
        w0 = time.perf_counter()
        tw.step(v, dl)
        twin_wall += time.perf_counter() - w0
        twin_cpu += time.thread_time() - t1
        bare_cpu += t1 - t0
    sim_s = n * p.control_dt_s
    return sim_s / twin_cpu, twin_cpu / bare_cpu, sim_s / twin_wall


def run_twin_bench(sim_s: float = 20.0, repeats: int = 3, trailers: tuple[str, ...] = TRAILERS) -> dict:
    """{TRAILER: {"rtf": median, "overhead_vs_mj_step": median, "rtf_wall": median}}."""
    out = {}
    for trailer in trailers:
        rtf, ovh, wall = [], [], []
        for r in range(repeats):
            a, b, c = _bench_one(trailer, sim_s, seed=r)
            rtf.append(a)
            ovh.append(b)
            wall.append(c)
        out[trailer] = {"rtf": float(statistics.median(rtf)), "overhead_vs_mj_step": float(statistics.median(ovh)),
                        "rtf_wall": float(statistics.median(wall))}
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run_twin_bench(), indent=2))
