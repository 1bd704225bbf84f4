"""Solve-time benchmark of the MPC over a simulated closed loop (``make bench`` key ``mpc_ms``).

The MPC is the one navigation builds: the shipped nominal model (``models/nominal`` through
``training.checkpoint`` and its CasADi twin ``training.casadi_model``) and the residual MLP of
``training.residual`` with random weights made here (seeded). The plant is the MPC's own lifted
hybrid model (nominal MLP + lambda * residual, eq. 7d) stepped at dt, so the loop is realistic (the
warm start, the active set and the obstacles move every sample) without the cost of the MuJoCo
twin. Problem size as in the benchmark target (docs/benchmarks.md): N = 30, n_f = the model's,
M = 10 obstacle circles (all real, beside and on the path), residual on (s_e = 1), 10 Hz.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from nav.mpc.config import MPCConfig
from nav.mpc.reference import path_window, terminal_state
from nav.mpc.solver import MPC, MPCSolution
from training.casadi_model import nominal_casadi, residual_casadi
from training.checkpoint import load_nominal
from training.paths import shipped_model_dir
from training.residual import OnlineResidual
from twin.params import SystemParams, system_params
from twin.state import INPUT_DIM, IX, IY, STATE_DIM

BENCH_TRAILER = "platform_trolley"
RESIDUAL_WEIGHT_STD = 0.05  # random residual weights: a residual that changes the prediction


def shipped_mpc(
    model_dir: str | None = None,
    params: SystemParams | None = None,
    cfg: MPCConfig | None = None,
    seed: int = 1,
    glue: str | None = None,
    M: int | None = None,
) -> tuple[MPC, np.ndarray]:
    """(MPC on the shipped nominal model + the residual MLP, random residual weights (seeded)).
    ``glue``: the MPC's (None: ``TRAILER_TWIN_MPC``); ``M``: obstacle slots (None: MPCConfig's)."""
    model = load_nominal(model_dir or shipped_model_dir())
    params = params or system_params(BENCH_TRAILER)
    cfg = cfg or MPCConfig(horizon=MPCConfig().horizon.replace(n_f=int(model.n_f), dt_s=float(model.dt_s)))
    if M is not None:
        cfg = dataclasses.replace(cfg, M=int(M))
    res = OnlineResidual(model)
    e_fn = residual_casadi(res)
    n_w = int(e_fn.size1_in(1))
    w = np.random.default_rng(seed).normal(0.0, RESIDUAL_WEIGHT_STD, n_w)
    return MPC(params, nominal_casadi(model), e_fn, n_w, cfg, glue=glue), w


class KinematicPlant:
    """The lifted model stepped numerically: x_{k+1} = f + lambda e (eq. 7d) with fixed lambda."""

    def __init__(self, mpc: MPC, lam_e: float, w_res: np.ndarray) -> None:
        m = mpc.model
        xi = ca.SX.sym("xi", m.layout.nx)
        u = ca.SX.sym("u", m.layout.nu)
        w = ca.SX.sym("w", m.n_w)
        self._f = ca.Function("plant", [xi, u, w], [m.step(xi, u, lam_e, w)])
        self.mpc, self.w = mpc, np.asarray(w_res, dtype=float)

    def step(self, x_hist: np.ndarray, u_hist: np.ndarray, u: np.ndarray) -> np.ndarray:
        xi = self.mpc.layout.lift(x_hist, u_hist)
        return np.asarray(self._f(xi, u, self.w)).reshape(-1)[:STATE_DIM]


@dataclass
class LoopResult:
    states: np.ndarray  # (T+1, 5)
    inputs: np.ndarray  # (T, 2)
    solutions: list[MPCSolution] = field(default_factory=list)

    @property
    def solve_ms(self) -> np.ndarray:
        return np.array([s.solve_ms for s in self.solutions])


def closed_loop(
    mpc: MPC,
    path_xy: np.ndarray,
    goal: np.ndarray,
    obstacles: np.ndarray | None,
    steps: int,
    w_res: np.ndarray,
    s_e: float = 1.0,
    sigma_w: float = 1e-3,
    v_ref_m_s: float = 0.8,
    plant_lambda: float = 0.5,
    start: np.ndarray | None = None,
    goal_tol_m: float = 0.15,
) -> LoopResult:
    """Receding-horizon loop at dt against :class:`KinematicPlant`; stops at the goal."""
    cfg = mpc.cfg
    n_f, N = cfg.n_f, cfg.N
    plant = KinematicPlant(mpc, plant_lambda, w_res)
    x0 = np.zeros(STATE_DIM) if start is None else np.asarray(start, dtype=float)
    xs = [x0.copy() for _ in range(n_f + 1)]
    us = [np.zeros(INPUT_DIM) for _ in range(n_f)]
    sols: list[MPCSolution] = []
    reach = v_ref_m_s * cfg.dt_s * N
    for _ in range(steps):
        x_hist, u_hist = np.array(xs[-(n_f + 1) :]), np.array(us[-n_f:])
        ref = path_window(path_xy, xs[-1][[IX, IY]], N + 1, v_ref_m_s * cfg.dt_s)
        x_ter = terminal_state(ref, goal, reach_m=0.5 * reach)
        sol = mpc.solve(x_hist, u_hist, ref, x_ter, obstacles, s_e, sigma_w, w_res)
        sols.append(sol)
        xs.append(plant.step(x_hist, u_hist, sol.u0))
        us.append(sol.u0.copy())
        if np.hypot(*(xs[-1][[IX, IY]] - goal[[IX, IY]])) < goal_tol_m:
            break
    return LoopResult(states=np.array(xs[n_f:]), inputs=np.array(us[n_f:]), solutions=sols)


def bench_course(M: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(path (K, 2), goal (5,), obstacles (M, 3)): a 16 m straight path with M circles beside it
    (0.9-1.6 m off the line, alternating sides) and one half-blocking the path."""
    path = np.stack([np.linspace(0.0, 16.0, 161), np.zeros(161)], axis=1)
    goal = np.zeros(STATE_DIM)
    goal[IX] = 16.0
    rng = np.random.default_rng(3)
    xs = np.linspace(3.0, 15.0, M)
    ys = np.where(np.arange(M) % 2 == 0, 1.0, -1.0) * rng.uniform(0.9, 1.6, M)
    obs = np.stack([xs, ys, rng.uniform(0.2, 0.4, M)], axis=1)
    obs[M // 3] = [xs[M // 3], 0.35, 0.3]  # one obstacle half on the path: the MPC must swerve
    return path, goal, obs


PARTS = ("setup_ms", "lin_ms", "condense_ms", "qp_ms", "rollout_ms")  # MPCSolution.info, per solve
BENCH_OBSTACLES = (10, 20)  # the solve-time target is at 10; 20 shows how the glue scales


def paired_loop(
    mpc: MPC, baseline: MPC, steps: int, w_res: np.ndarray, s_e: float = 1.0, sigma_w: float = 2e-3
) -> tuple[list[MPCSolution], list[MPCSolution], float]:
    """The bench course driven by ``mpc``, every sample also solved by ``baseline`` (its own warm
    start) on the same problem, in alternating order so that both see the same machine load.
    -> (mpc's solutions, baseline's, largest |u0| difference)."""
    cfg = mpc.cfg
    n_f, N = cfg.n_f, cfg.N
    path, goal, obs = bench_course(cfg.M)
    plant = KinematicPlant(mpc, 0.5, w_res)
    xs = [np.zeros(STATE_DIM) for _ in range(n_f + 1)]
    us = [np.zeros(INPUT_DIM) for _ in range(n_f)]
    mine: list[MPCSolution] = []
    base: list[MPCSolution] = []
    max_du = 0.0
    v_ref = 0.8
    for k in range(steps):
        x_hist, u_hist = np.array(xs[-(n_f + 1) :]), np.array(us[-n_f:])
        ref = path_window(path, xs[-1][[IX, IY]], N + 1, v_ref * cfg.dt_s)
        x_ter = terminal_state(ref, goal, reach_m=0.5 * v_ref * cfg.dt_s * N)
        args = (x_hist, u_hist, ref, x_ter, obs, s_e, sigma_w, w_res)
        if k % 2 == 0:
            sol, ref_sol = mpc.solve(*args), baseline.solve(*args)
        else:
            ref_sol, sol = baseline.solve(*args), mpc.solve(*args)
        mine.append(sol)
        base.append(ref_sol)
        max_du = max(max_du, float(np.max(np.abs(sol.u0 - ref_sol.u0))))
        xs.append(plant.step(x_hist, u_hist, sol.u0))
        us.append(sol.u0.copy())
        if np.hypot(*(xs[-1][[IX, IY]] - goal[[IX, IY]])) < 0.15:
            break
    return mine, base, max_du


def _medians(sols: list[MPCSolution]) -> dict:
    t = np.array([s.solve_ms for s in sols])
    out = {
        "median": float(np.median(t)),
        "p99": float(np.percentile(t, 99)),
        "cpu_median": float(np.median([s.info["cpu_ms"] for s in sols])),
        "cpu_p99": float(np.percentile([s.info["cpu_ms"] for s in sols], 99)),
    }
    out.update({k: float(np.median([s.info[k] for s in sols])) for k in PARTS})
    return out


def glue_comparison(M: int, steps: int = 200, model_dir: str | None = None) -> dict:
    """Compiled glue against the numpy-glue baseline on the bench course with M obstacles, one process:
    medians (wall and thread CPU), the split per part, the in-run ratios and the largest command difference."""
    mpc, w = shipped_mpc(model_dir, glue="auto", M=M)
    baseline, _ = shipped_mpc(model_dir, glue="python", M=M)
    mine, base, max_du = paired_loop(mpc, baseline, steps, w)
    mine, base = mine[1:], base[1:]  # the first solve includes one-time allocation
    a, b = _medians(mine), _medians(base)
    return {
        "glue": mpc.glue,
        "obstacles": M,
        "solves": len(mine),
        "compiled": a,
        "numpy": b,
        "ratio": b["median"] / a["median"],
        "cpu_ratio": b["cpu_median"] / a["cpu_median"],
        "max_du0": max_du,
    }


def format_comparison(rows: list[dict]) -> str:
    """The split table ``make bench`` prints (stderr) for the MPC section."""
    head = "MPC solve, medians (ms)  " + "  ".join(f"{p[:-3]:>8}" for p in PARTS) + "     wall      cpu"
    lines = [head]
    for r in rows:
        for name in ("compiled", "numpy"):
            m = r[name]
            label = f"  M={r['obstacles']:<3d}{name + (' (' + r['glue'] + ')' if name == 'compiled' else ''):<15}"
            lines.append(
                label + "  ".join(f"{m[p]:8.3f}" for p in PARTS) + f"  {m['median']:7.3f}  {m['cpu_median']:7.3f}"
            )
        lines.append(
            f"  M={r['obstacles']:<3d}numpy / compiled: {r['ratio']:.2f}x wall, {r['cpu_ratio']:.2f}x cpu "
            f"({r['solves']} solves, largest |u0| difference {r['max_du0']:.1e})"
        )
    return "\n".join(lines)


def run_mpc_bench(
    steps: int = 200,
    repeats: int = 1,
    detail: bool = False,
    model_dir: str | None = None,
    obstacles: tuple[int, ...] = BENCH_OBSTACLES,
    quiet: bool = False,
) -> dict:
    """Median / p99 wall-clock solve time (ms) over a closed loop; keys as bench.json's ``mpc_ms``
    (docs/architecture.md), of the MPC with its default glue at 10 obstacles.

    ``glue``: per obstacle count in ``obstacles``, the compiled glue against the numpy-glue baseline
    solved side by side (:func:`glue_comparison`); the table is printed on stderr unless ``quiet``.
    ``detail=True`` adds ``cpu_median`` / ``cpu_p99`` (thread CPU time per solve: what the solve
    costs without preemption by other processes), ``solves`` and the per-part medians.
    """
    mpc, w = shipped_mpc(model_dir)
    cfg = mpc.cfg
    path, goal, obs = bench_course(cfg.M)
    sols: list[MPCSolution] = []
    for _ in range(repeats):
        mpc.reset_warm_start()
        res = closed_loop(mpc, path, goal, obs, steps, w, s_e=1.0, sigma_w=2e-3)
        sols.extend(res.solutions[1:])  # the first solve includes one-time allocation
    t = np.array([s.solve_ms for s in sols])
    out = {
        "median": float(np.median(t)),
        "p99": float(np.percentile(t, 99)),
        "obstacles": int(cfg.M),
        "solves": len(sols),
        "model": "shipped nominal + residual (random weights)",
        "glue_used": mpc.glue,
    }
    if detail:
        m = _medians(sols)
        out.update(
            cpu_median=m["cpu_median"], cpu_p99=m["cpu_p99"], **{f"{k}_median": m[k] for k in PARTS}, solves=len(sols)
        )
    rows = [glue_comparison(M, steps, model_dir) for M in obstacles]
    out["glue"] = {str(r["obstacles"]): r for r in rows}
    if not quiet and rows:
        print(format_comparison(rows), file=sys.stderr)
    return out


if __name__ == "__main__":  # python -m benchmarks.mpc_bench
    import json

    print(json.dumps(run_mpc_bench(detail=True), indent=1))
