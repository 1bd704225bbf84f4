"""The navigation stack's components behind one small facade, so the loop reads as the paper's
Fig. 1 (perception -> learning-based model -> planning -> control) and tests can swap any part.

``NavStack`` owns: perception (scan -> grid -> DBSCAN -> circles), the hybrid-A* planner, the
online residual (training.residual) and the MPC (eq. 7). The loop never touches their internals:
it uses what :class:`Stack` lists, which ``NavStack`` and a test's stand-in both provide.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from nav.compensation import compensate_history
from nav.config import RunConfig, check_stack_config
from twin.paper import HorizonView
from twin.params import SystemParams
from twin.state import IOMEGA, IV


@dataclass
class SolveResult:
    """What the loop needs from one MPC solve."""

    ok: bool
    u0: np.ndarray  # (2,) [v, delta] to apply now
    horizon: np.ndarray  # (N+1, 5) predicted states (empty on failure)
    omega_pred: np.ndarray  # (N,) predicted trailer yaw rate
    status: str
    solve_ms: float
    extra: dict[str, Any] = field(default_factory=dict)


class Stack(Protocol):
    """What the closed loop (nav.loop.runner) and the planner executors (nav.loop.async_plan) use
    of a navigation stack: :class:`NavStack`, or a test's stand-in with the same members."""

    params: SystemParams
    codegen_s: float  # the MPC's one-time code generation / compile, reported in setup_s
    codegen_compiled: bool

    @property
    def n_f(self) -> int: ...  # measured history frames of the MPC's model (eq. 7b-c)

    @property
    def N(self) -> int: ...  # MPC horizon

    @property
    def dt_s(self) -> float: ...  # control period

    @property
    def s_e(self) -> int: ...

    @property
    def sigma_w(self) -> float: ...

    @property
    def n_obstacles(self) -> int: ...

    @property
    def obstacle_velocities(self) -> np.ndarray: ...

    @property
    def plan_failure(self) -> str: ...

    @property
    def plan_expansion_cap(self) -> int | None: ...

    @property
    def last_plan_expansions(self) -> int: ...

    def perceive(self, scan, state: np.ndarray) -> np.ndarray: ...

    def grid(self): ...

    def plan(
        self,
        grid,
        start_pose: np.ndarray,
        goal_pose: np.ndarray,
        zeta_rad: float,
        wall_budget_s: float | None = None,
        movers: np.ndarray | None = None,
        start_speed_m_s: float = 0.0,
    ): ...

    def path_blocked(self, path, grid, from_index: int) -> bool: ...

    def residual_update(self) -> None: ...

    def residual_observe(self, state: np.ndarray, u: np.ndarray) -> None: ...

    def solve(
        self,
        x_hist: np.ndarray,
        u_hist: np.ndarray,
        ref_poses: np.ndarray,
        ref_speeds: np.ndarray,
        x_ter: np.ndarray,
        obstacles: np.ndarray,
        direction: int = 1,
    ) -> SolveResult: ...


class NavStack(HorizonView):
    """Perception, planner, residual and MPC built from a :class:`nav.config.RunConfig`."""

    def __init__(self, params: SystemParams, cfg: RunConfig, model_dir: str, residual_on: bool = True) -> None:
        """Build every component from ``cfg`` exactly as given (``config.json`` is ``cfg``): a config
        whose n_f, dt_s, n_c or N disagree with the model, the robot or each other is refused
        (:func:`nav.config.check_stack_config`), never patched. ``residual_on`` must equal
        ``cfg.residual``."""
        # lazy: torch and CasADi take seconds to import; nav run checks its inputs before
        import torch

        from nav.components import (  # lazy: CasADi and torch, as above
            MPC,
            HybridAStar,
            OnlineResidual,
            Perception,
            Weighting,
            load_nominal,
            nominal_casadi,
            residual_casadi,
        )

        torch.set_num_threads(1)  # the residual's small MLP is fastest single-threaded
        self.params = params
        self.cfg = cfg
        self.residual_on = bool(residual_on)
        if self.residual_on != bool(cfg.residual):
            raise ValueError(
                f"NavStack: residual_on={self.residual_on} but the run config says residual={cfg.residual}"
            )
        self.model = load_nominal(model_dir)
        # the MPC's history length and step are the model's and the robot's, n_c and N the residual's:
        # resolve_config derived them; here they are only checked
        check_stack_config(cfg, int(self.model.n_f), float(params.control_dt_s))
        if abs(float(self.model.dt_s) - float(params.control_dt_s)) > 1e-9:
            raise ValueError(f"NavStack: model dt_s {self.model.dt_s} != robot control_dt_s {params.control_dt_s}")
        self.perception = Perception(params, cfg.perception, n_slots=cfg.mpc.M, pad_offset_m=cfg.mpc.dummy_offset_m)
        self.planner = HybridAStar(params, cfg.planner)
        # residual off: the learner never trains (resolve_config sets steps_per_update = 0; e = 0,
        # s_e = 0) but still reports sigma_f, the nominal model's rolling MSE, which the MPC uses as
        # sigma_w to scale Q_u, Q_du and l_o
        self.residual = OnlineResidual(self.model, cfg.residual_cfg)
        self._adaptive = self.residual_on and cfg.residual_cfg.weighting is Weighting.ADAPTIVE
        self.mpc = MPC(
            params,
            nominal_casadi(self.model),
            residual_casadi(self.residual),
            self.residual.n_w,
            cfg.mpc,
            label=f"{params.trailer} / {Path(model_dir).name}",
        )
        self.codegen_s = float(self.mpc.codegen_s)  # one-time code generation/compile (not in wall_s)
        self.codegen_compiled = bool(self.mpc.codegen_compiled)
        self.horizon = cfg.mpc.horizon  # the run's one record (N, n_c, n_f, dt_s), as resolve_config built it
        lp = cfg.loop  # latency compensation (nav.compensation; all 0 = off)
        self.latency_s = (
            float(lp.comp_pose_latency_s),
            float(lp.comp_imu_latency_s),
            float(lp.comp_cmd_latency_s),
            float(lp.comp_steer_lag_s),
        )
        self._u_prev = np.zeros(2)  # the last command, for the residual frame's compensation
        # the online residual learns from forward driving only: its rolling windows span the latest
        # n_t ticks (+ the n_f history frames), so it pauses while a reverse tick is among them
        self._residual_window = int(cfg.residual_cfg.n_t) + self.n_f + 1
        self._since_reverse = self._residual_window  # ticks since the last reverse command

    # -- perception ---------------------------------------------------------------------------
    def perceive(self, scan, state: np.ndarray) -> np.ndarray:
        """(M, 3) obstacle circles [x, y, r] (padded with far dummies of r = 0)."""
        return np.asarray(self.perception.update(scan, state), dtype=float)

    @property
    def obstacle_velocities(self) -> np.ndarray:
        """(M, 2) velocity estimates (m/s) of the circles ``perceive`` returned (zero: static)."""
        return np.asarray(self.perception.velocities, dtype=float)

    @property
    def n_obstacles(self) -> int:
        return int(self.perception.n_valid)

    def grid(self):
        return self.perception.grid()

    # -- planning -----------------------------------------------------------------------------
    def plan(
        self,
        grid,
        start_pose: np.ndarray,
        goal_pose: np.ndarray,
        zeta_rad: float,
        wall_budget_s: float | None = None,
        movers: np.ndarray | None = None,
        start_speed_m_s: float = 0.0,
    ):
        """A :class:`nav.planner.Path` (rear-axle ``poses`` (K, 3)), or None when the planner finds
        none (it never hangs: a node budget bounds it); ``plan_failure`` then says why.
        ``wall_budget_s``: a wall-clock safety net (None: none, the search is bounded by its node
        expansions only, so the outcome does not depend on machine load). ``movers`` (K, 5)
        ``[x, y, r, vx, vy]``: tracked walkers, avoided at the time each node is reached at the
        loop's cruise speed (from ``start_speed_m_s``). Reverse segments only when this MPC can
        command a negative speed and its trailer may be reversed (``tracks_reverse``)."""
        return self.planner.plan(
            grid,
            tuple(float(v) for v in start_pose),
            tuple(float(v) for v in goal_pose),
            trailer_aware=True,
            start_zeta_rad=float(zeta_rad),
            wall_budget_s=math.inf if wall_budget_s is None else wall_budget_s,
            movers=movers,
            speed_m_s=float(self.cfg.loop.cruise_speed_m_s),
            start_speed_m_s=float(start_speed_m_s),
            allow_reverse=self.tracks_reverse,
        )

    @property
    def tracks_reverse(self) -> bool:
        """Whether this stack drives reverse segments: the trailer has a rigid axle and the planner
        may reverse it (``HybridAStar.can_reverse``), and the MPC may command v < 0
        (``MPCConfig.v_max_reverse_m_s`` > 0; its reverse model is the kinematic rigid-axle trailer)."""
        return bool(self.planner.can_reverse) and float(self.cfg.mpc.v_max_reverse_m_s) > 0.0

    @property
    def reverse_hitch_max_rad(self) -> float:
        """The MPC's hitch bound (7f) on a reverse segment: the planner's reverse limit
        (``HybridAStar.theta_max_reverse``, 0.65 rad for the trolley), which the plan kept to."""
        return float(self.planner.theta_max_reverse())

    @property
    def hitch_plan_limit_rad(self) -> float:
        """The planner's hitch-angle limit (beyond it, a plan must bring the hitch back)."""
        return float(self.planner.theta_max())

    def straighten(self, grid, pose: np.ndarray, zeta_rad: float):
        """A short straight run that brings a swung-out hitch back (nav.planner), or None."""
        return self.planner.straighten(grid, tuple(float(v) for v in pose), float(zeta_rad))

    def back_off(self, grid, pose: np.ndarray, zeta_rad: float):
        """A short reverse arc that brings the hitch back (nav.planner), or None (no rigid axle, no
        reverse speed, no room)."""
        if not self.tracks_reverse:
            return None
        return self.planner.back_off(grid, tuple(float(v) for v in pose), float(zeta_rad))

    @property
    def plan_failure(self) -> str:
        """Why the last ``plan`` found no path ("" after a success)."""
        return str(self.planner.last_failure)

    @property
    def plan_expansion_cap(self) -> int | None:
        """The node budget of one search (``PlannerConfig.max_expansions``)."""
        return int(self.planner.cfg.max_expansions)

    @property
    def last_plan_expansions(self) -> int:
        """Node expansions of the last ``plan`` (also when it found no path)."""
        return int(self.planner.last_expansions)

    def path_blocked(self, path, grid, from_index: int) -> bool:
        """Any remaining pose of the path now in collision with the latest static map."""
        return bool(self.planner.replan_needed(path, grid, from_index=from_index))

    # -- online residual (eq. 5, 8) -----------------------------------------------------------
    def residual_update(self) -> None:
        """A few Adam steps on the latest n_t ticks (none when off), then sigmas and s_e; paused while
        a reverse tick lies in that window: the learned model (f + e) is a forward model, and the
        error of f in reverse (the MLP never saw v < 0) is not one e should learn. The MPC predicts
        reverse segments with the kinematic trailer, so nothing there needs the residual."""
        if self._since_reverse < self._residual_window:
            return
        self.residual.update()

    @property
    def residual_paused(self) -> bool:
        """The residual's update is paused (a reverse tick within its training window)."""
        return self._since_reverse < self._residual_window

    def compensate(self, x_hist: np.ndarray, u_hist: np.ndarray) -> np.ndarray:
        """The history shifted over the known latencies (nav.compensation); unchanged when all are 0."""
        if not any(v > 0.0 for v in self.latency_s):
            return x_hist
        return compensate_history(x_hist, u_hist, self.dt_s, float(self.params.wheelbase_m), *self.latency_s)

    def residual_observe(self, state: np.ndarray, u: np.ndarray) -> None:
        state = self.compensate(np.asarray(state, dtype=float)[None], self._u_prev[None])[0]
        self._u_prev = np.asarray(u, dtype=float).copy()
        self._since_reverse = 0 if float(self._u_prev[IV]) < 0.0 else self._since_reverse + 1
        self.residual.observe(state, u)

    @property
    def s_e(self) -> int:
        """1 while the residual enters the MPC's model (eq. 8's s_e; adaptive: any lambda_e > 0)."""
        return int(self.residual.active) if self.residual_on else 0

    @property
    def sigma_w(self) -> float:
        """MSE of omega of the model the MPC predicts with, over the last n_e ticks (eq. 7a
        scaling). Until n_e ticks exist there is no evidence of a model error: 0 (base weights)."""
        r = self.residual
        v = float(r.sigma_w if self.residual_on else r.sigma_f)
        return v if np.isfinite(v) else 0.0

    # -- MPC (eq. 7) --------------------------------------------------------------------------
    def solve(
        self,
        x_hist: np.ndarray,
        u_hist: np.ndarray,
        ref_poses: np.ndarray,
        ref_speeds: np.ndarray,
        x_ter: np.ndarray,
        obstacles: np.ndarray,
        direction: int = 1,
    ) -> SolveResult:
        """One solve from the measured history (7b-c: x_hist (n_f+1, 5), u_hist (n_f, 2)), the
        rear-axle reference (N+1 poses; the MPC tracks their positions, l_s), x_ter (l_t) and the
        obstacle circles (7e) with perception's velocity estimates (predicted per stage), with this tick's
        s_e, sigma_w and residual weights as parameters.
        ``ref_speeds`` is implied by the spacing of the reference and unused by this MPC.
        ``direction`` -1: a reverse segment; ``ref_poses`` then holds the trailer's axle and the
        planned trailer yaw (nav.loop.planning), and the MPC predicts with the kinematic trailer."""
        t0 = time.perf_counter()
        x_hist = self.compensate(np.asarray(x_hist, dtype=float), np.asarray(u_hist, dtype=float))
        adaptive = self._adaptive
        ob = np.asarray(obstacles, dtype=float)
        vel = self.obstacle_velocities
        sol = self.mpc.solve(
            x_hist,
            u_hist,
            np.asarray(ref_poses)[:, :3] if direction < 0 else np.asarray(ref_poses)[:, :2],
            x_ter,
            obstacles,
            s_e=float(self.s_e),
            sigma_w=float(self.sigma_w),
            w_res=self.residual.weights_flat(),
            lambdas=self.residual.lambdas(self.N) if adaptive else None,
            obstacle_velocities=vel if vel.shape == (len(ob), 2) else None,
            direction=int(direction),
            # backing up, the hitch is held within the planner's reverse limit (7f tightened)
            hitch_max_rad=self.reverse_hitch_max_rad if direction < 0 else None,
        )
        ms = (time.perf_counter() - t0) * 1e3
        x_pred = np.asarray(sol.x_pred, dtype=float)
        return SolveResult(
            ok=bool(sol.ok),
            u0=np.asarray(sol.u0, dtype=float),
            horizon=x_pred,
            omega_pred=x_pred[1:, IOMEGA].copy(),
            status=str(sol.status),
            solve_ms=ms,
            extra={
                "solver_ms": float(sol.solve_ms),
                "soft": bool(sol.soft),
                "max_slack": float(sol.max_slack),
                "cost": float(sol.cost),
                "min_obstacle_distance_m": float(sol.min_obstacle_distance_m),
            },
        )
