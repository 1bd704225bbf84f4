"""Twin benchmark: real-time factor per trailer and overhead over bare mujoco.mj_step.

As docs/benchmarks.md defines them (wall-clock time, one core, LiDAR at 10 Hz, default sensor noise, four
obstacles, random in-range commands held 1 s each, medians over ``repeats``):

- ``rtf`` = simulated seconds per wall-clock second of ``Twin.step``;
- ``overhead_vs_mj_step`` = the twin's wall time / the wall time of bare ``mujoco.mj_step`` for
  the same physics steps on the same model, measured in the same process and interleaved with the
  twin per control step (bare runs from a copy of the twin's state; the copy is not timed), so
  drift in machine load hits both alike.

Extra keys, for shared machines where other processes' time slices inflate wall time: ``rtf_cpu``
and ``overhead_vs_mj_step_cpu`` are the same ratios on this thread's CPU time
(``time.thread_time``); ``mj_step_us`` / ``mj_step_us_cpu`` are the bare cost of one physics step
(wall / CPU); ``rtf_bare_mj_step`` / ``rtf_bare_mj_step_cpu`` are the ceiling bare ``mj_step``
alone allows (simulated seconds per second of bare physics: no twin can be faster on this model);
``rtf_wall`` repeats ``rtf`` (older key). Call with ``OMP_NUM_THREADS=1``.

:func:`mj_step_profile` splits bare ``mj_step`` into the stages of MuJoCo's pipeline (position with
collision, velocity, actuation, acceleration, constraint solver; CPU time) for the same model and
state, to show where physics time goes when ``mj_step`` is the limit
(``python -m benchmarks.twin_bench --profile``).

:func:`twin_step_profile` splits the twin's own per-tick cost (``Twin.step`` less its ``mj_step`` calls: what
``overhead_vs_mj_step`` measures) into its parts, timed inside the running loop (the parts' cost there, after
the physics steps have evicted Python's working set, is 2-3x a warm micro-benchmark's), medians per control
tick in microseconds (``python -m benchmarks.twin_bench --step-profile``).
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

from twin import TRAILERS
from twin.config import CircleObstacle, TwinConfig
from twin.sim import Twin


def _bench_twin(trailer: str, sim_s: float, seed: int) -> tuple[Twin, np.ndarray]:
    """The bench's conditions: the twin (10 kg, four obstacles, LiDAR on), reset, and ``sim_s`` seconds of
    random commands ``(n, 2)`` (v, delta), each held 1 s."""
    obstacles = tuple(CircleObstacle(x=4.0 + 3.0 * i, y=(-1.0) ** i * 2.0, r=0.4) for i in range(4))
    tw = Twin(TwinConfig(trailer=trailer, payload_kg=10.0, obstacles=obstacles, seed=seed, lidar=True))
    tw.reset()
    p = tw.params
    n = int(round(sim_s / p.control_dt_s))
    rng = np.random.default_rng(seed)
    cmds = np.c_[rng.uniform(-0.3, 1.0, n), rng.uniform(-p.max_steer_rad, p.max_steer_rad, n)]
    return tw, np.repeat(cmds[::10], 10, axis=0)[:n]  # hold each command 1 s


def _bench_one(trailer: str, sim_s: float, seed: int) -> dict[str, float]:
    tw, cmds = _bench_twin(trailer, sim_s, seed)
    p, n = tw.params, len(cmds)
    m = tw.model
    bare = mujoco.MjData(m)
    steps = round(p.control_dt_s / p.timestep_s)
    twin_wall = bare_wall = twin_cpu = bare_cpu = 0.0
    wall, cpu = time.perf_counter, time.thread_time
    for v, dl in cmds:
        mujoco.mj_copyData(bare, m, tw.data)
        c0, w0 = cpu(), wall()
        mujoco.mj_step(m, bare, nstep=steps)
        w1, c1 = wall(), cpu()
        tw.step(v, dl)
        w2, c2 = wall(), cpu()
        bare_wall += w1 - w0
        bare_cpu += c1 - c0
        twin_wall += w2 - w1
        twin_cpu += c2 - c1
    sim_s = n * p.control_dt_s
    nphys = n * steps
    return {
        "rtf": sim_s / twin_wall,
        "overhead_vs_mj_step": twin_wall / bare_wall,
        "rtf_cpu": sim_s / twin_cpu,
        "overhead_vs_mj_step_cpu": twin_cpu / bare_cpu,
        "mj_step_us": 1e6 * bare_wall / nphys,
        "mj_step_us_cpu": 1e6 * bare_cpu / nphys,
        "rtf_bare_mj_step": sim_s / bare_wall,
        "rtf_bare_mj_step_cpu": sim_s / bare_cpu,
    }


def run_twin_bench(
    sim_s: float = 20.0, repeats: int = 3, trailers: tuple[str, ...] = TRAILERS, profile: bool = True
) -> dict:
    """{TRAILER: {"rtf", "overhead_vs_mj_step", "rtf_cpu", "overhead_vs_mj_step_cpu", "mj_step_us",
    "mj_step_us_cpu", "rtf_bare_mj_step", "rtf_bare_mj_step_cpu", "rtf_wall", "profile"}}: medians over
    ``repeats`` runs of ``sim_s`` simulated seconds; ``profile`` (unless ``profile=False``) is
    :func:`mj_step_profile` of the trailer, where bare ``mj_step``'s time goes, and ``step_profile``
    :func:`twin_step_profile`, where the twin's own time per tick goes."""
    out = {}
    for trailer in trailers:
        runs = [_bench_one(trailer, sim_s, seed=r) for r in range(repeats)]
        med: dict = {k: float(statistics.median(r[k] for r in runs)) for k in runs[0]}
        med["rtf_wall"] = med["rtf"]
        if profile:
            med["profile"] = mj_step_profile(trailer)
            med["step_profile"] = twin_step_profile(trailer)
        out[trailer] = med
    return out


# Twin.step's parts (attribute path on the twin -> name); nested ones ("of which") are inside the one above them
STEP_PARTS: tuple[tuple[str, str], ...] = (
    ("_collisions.begin_step", "collision_gate"),
    ("_wheel_loads.refresh_tyres", "castor_tyres"),
    ("_low.update", "low_level"),
    ("slider.refresh", "slider"),
    ("_collisions.latch", "contact_latch"),
    ("_refresh_kinematics", "kinematics"),
    ("_update_health_and_loads", "health_and_tyre_loads"),
    ("_drive_slip_m_s", "of_which_drive_slip"),
    ("_wheel_loads.refresh", "of_which_wheel_loads"),
    ("_apply_tyre_load_friction", "of_which_tyre_friction"),
    ("_observe", "observe"),
    ("_lidar.scan", "of_which_lidar_scan"),
    ("_noise.measure", "of_which_noise"),
)


def twin_step_profile(trailer: str, sim_s: float = 10.0, seed: int = 0) -> dict:
    """``{"python_us": f, "mj_step_us": f, "parts_us": {part: f}, "rest_us": f}``: the twin's per-tick cost in
    the bench's conditions (``_bench_one``), medians over the control ticks of ``sim_s`` seconds. Each part of
    ``Twin.step`` (:data:`STEP_PARTS`) is wrapped on this twin's own objects and timed with ``perf_counter``
    (a few tens of ns per call, so the wrapping itself costs ~1-2 us per tick); ``python_us`` is the whole
    step less its ``mj_step`` calls, ``rest_us`` what no part covers (the step's own lines, the push, the
    divergence check). Only this twin is instrumented: nothing changes in its physics."""
    tw, cmds = _bench_twin(trailer, sim_s, seed)
    clock = time.perf_counter_ns
    tick: dict[str, int] = {}

    def wrap(obj: object, attr: str, key: str) -> None:
        fn = getattr(obj, attr)

        def timed(*a, **k):
            t0 = clock()
            try:
                return fn(*a, **k)
            finally:
                tick[key] = tick.get(key, 0) + clock() - t0

        setattr(obj, attr, timed)

    for path, key in STEP_PARTS:
        *owner, attr = path.split(".")
        obj: object | None = tw
        for o in owner:
            obj = getattr(obj, o, None)
        if obj is not None and hasattr(obj, attr):
            wrap(obj, attr, key)
    per_tick: dict[str, list[float]] = {}
    mj_step = mujoco.mj_step

    def timed_mj_step(m, d, nstep=1):
        t0 = clock()
        mj_step(m, d, nstep=nstep)
        tick["mj_step"] = tick.get("mj_step", 0) + clock() - t0

    mujoco.mj_step = timed_mj_step  # the twin calls mujoco.mj_step: restored below
    try:
        for v, dl in cmds:
            tick.clear()
            t0 = clock()
            tw.step(v, dl)
            total = clock() - t0
            mj = tick.pop("mj_step", 0)
            per_tick.setdefault("python", []).append((total - mj) / 1e3)
            per_tick.setdefault("mj_step", []).append(mj / 1e3)
            top = sum(v for k, v in tick.items() if not k.startswith("of_which"))
            per_tick.setdefault("rest", []).append((total - mj - top) / 1e3)
            for _, key in STEP_PARTS:
                if key in tick or key in per_tick:
                    per_tick.setdefault(key, []).append(tick.get(key, 0) / 1e3)
    finally:
        mujoco.mj_step = mj_step
    med = {k: float(statistics.median(v)) for k, v in per_tick.items()}
    return {
        "python_us": med.pop("python"),
        "mj_step_us": med.pop("mj_step"),
        "rest_us": med.pop("rest"),
        "parts_us": med,
    }


MJ_STAGES: tuple[str, ...] = ("fwdPosition", "fwdVelocity", "fwdActuation", "fwdAcceleration", "fwdConstraint")


def mj_step_profile(trailer: str, steps: int = 400, warm_s: float = 2.0, seed: int = 0) -> dict:
    """Where bare ``mj_step`` spends its time, in the twin bench's conditions (the twin driven
    ``warm_s`` seconds first): each stage of MuJoCo's forward pipeline (``mj_fwdPosition``, which
    holds the collision detection, ``mj_fwdVelocity``, ``mj_fwdActuation``, ``mj_fwdAcceleration``,
    ``mj_fwdConstraint``: the constraint solver) timed on this thread's CPU time over ``steps`` states
    of a bare run, plus the collision detection alone (``mj_collision``, part of the position
    stage), as shares of a whole ``mj_step``. CPU time, so other processes' time slices do not land in a stage. Also the
    sizes that drive the cost (contacts, constraint rows, dofs)."""
    obstacles = tuple(CircleObstacle(x=4.0 + 3.0 * i, y=(-1.0) ** i * 2.0, r=0.4) for i in range(4))
    tw = Twin(TwinConfig(trailer=trailer, payload_kg=10.0, obstacles=obstacles, seed=seed, lidar=True))
    tw.reset()
    p = tw.params
    for _ in range(round(warm_s / p.control_dt_s)):
        tw.step(0.8, 0.3)
    m = tw.model
    run, probe = mujoco.MjData(m), mujoco.MjData(m)
    mujoco.mj_copyData(run, m, tw.data)
    fns = [getattr(mujoco, f"mj_{name}") for name in MJ_STAGES]
    cost = dict.fromkeys((*MJ_STAGES, "collision", "step"), 0.0)
    clock = time.thread_time
    ncon = nefc = 0
    for _ in range(steps):
        mujoco.mj_copyData(probe, m, run)
        for name, fn in zip(MJ_STAGES, fns, strict=True):
            t0 = clock()
            fn(m, probe)
            cost[name] += clock() - t0
        ncon, nefc = max(ncon, int(probe.ncon)), max(nefc, int(probe.nefc))
        t0 = clock()
        mujoco.mj_collision(m, probe)
        cost["collision"] += clock() - t0
        t0 = clock()
        mujoco.mj_step(m, run)
        cost["step"] += clock() - t0
    step = cost["step"]
    # each stage timed on its own: the shares sum to about 1 (integration is a few %, timing overhead too)
    share = {k: v / step for k, v in cost.items() if k != "step"}
    return {
        "mj_step_us_cpu": 1e6 * step / steps,
        "share_of_mj_step": share,
        "max_ncon": ncon,
        "max_nefc": nefc,
        "nv": int(m.nv),
        "ngeom": int(m.ngeom),
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
        "solver": mujoco.mjtSolver(m.opt.solver).name,
        "timestep_s": float(p.timestep_s),
    }


if __name__ == "__main__":
    import json
    import sys

    if "--profile" in sys.argv:
        print(json.dumps({t: mj_step_profile(t) for t in TRAILERS}, indent=2))
    elif "--step-profile" in sys.argv:
        print(json.dumps({t: twin_step_profile(t) for t in TRAILERS}, indent=2))
    else:
        print(json.dumps(run_twin_bench(), indent=2))
