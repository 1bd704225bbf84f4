"""Hybrid A* (Dolgov, Thrun, Montemerlo, Diebel 2010) for the Ackermann vehicle towing a trailer
(paper Sec. III(c): "An initial collision-free path for the Ackermann steering vehicle is generated
using hybrid A*").

- Lattice: coarse (x, y, yaw) cells; each node keeps its continuous pose (and trailer yaw).
- Motion primitives: arcs of length ``step_m`` at ``n_steer`` curvatures in [-k_max, k_max],
  k_max = tan(max_steer_rad) / wheelbase_m, reduced by ``trailer_curvature_factor`` when towing.
- Trailer swept space: the kinematic trailer (nav.planner.trailer, pivoting about the rigid axle
  where the trailer has one, ``SystemParams.l_pivot_m``) is propagated along every primitive; its
  covering circles (about the footprint centre, l_hr) must be free and
  |theta| <= hitch_limit_fraction * hitch_limit_rad.
- Recovery: from a start whose hitch angle is beyond that limit (a heavy trailer swung out), a
  segment may keep |theta| up to the angle it starts with, never more, so the search finds the
  way back under the limit (straight driving and steering towards the trailer shrink it); when no
  path exists at all, ``straighten`` gives a short straight run to try again from, and ``back_off``
  (a rigid-axle trailer) a short reverse arc that brings the hitch angle back and the trailer
  away from what it is closing on, to plan forward again from.
- Heuristic: max(2D holonomic-with-obstacles Dijkstra, Dubins length near the goal), weighted; the
  Dijkstra charges more for passages too narrow to turn the train in (nav.planner.lattice).
- Geometry: curvature, hitch limit, pivot, lead-in, passage width and the closed set's hitch bins
  come from the trailer's parameters (``HybridAStar.lattice``, nav.planner.lattice).
- Analytic expansion: a Dubins shot to the pre-goal, then a straight lead-in to the goal so the
  trailer arrives aligned.
- Collisions: covering circles against a distance transform (scipy.ndimage), vectorised.
- Reversing: for a trailer with a rigid axle (``can_reverse``), when the forward search fails, a
  second search adds the arcs driven backwards, with their own cost factor and a cusp penalty; the
  hitch limit is checked at every sample (the hitch angle grows in reverse). Castor trailers stay
  forward-only.
- Moving obstacles: with ``movers``, every sample is also checked against each walker's
  constant-velocity prediction at the time the train reaches it (path length / planned speed),
  with an uncertainty radius growing with time; taken when the detour is short, else the static
  plan (the loop yields).
- Budgets: expansions and wall time are bounded; an unreachable goal returns None quickly
  (usually at once, from the 2D Dijkstra).
"""

from __future__ import annotations

import hashlib
import heapq
import math
import time
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from nav.perception.grid import OccupancyGrid
from nav.planner import native
from nav.planner.collision import FootprintChecker
from nav.planner.config import PlannerConfig
from nav.planner.dubins import dubins_length_scalar, dubins_path_scalar, sample_dubins
from nav.planner.heuristic import coarse_free, holonomic_cost_to_go
from nav.planner.lattice import lattice_for, train_reach_m
from nav.planner.path import Path
from nav.planner.trailer import PrimitiveThetaTable, dtheta_ds, theta_along_arc
from twin.geometry import trailer_circles, vehicle_circles
from twin.params import SystemParams

TWO_PI = 2.0 * math.pi
_MAPS_KEPT = 4  # cropped maps whose distance transform and heuristics a planner keeps (_map)
_PYTHON = object()  # _search_native's answer where the compiled core hands the search back


def _wrap(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


# failures that another try (without movers, with reverse) cannot change
# (the 2D heuristic is the same map search for forward and reverse driving)
_LEAD_BLOCKED = "lead-in to the goal blocked"  # _finish: the lead-in failed its exact check
_NO_RETRY = (
    "start and goal lie outside",
    "start (",
    "goal (",
    "goal pose in collision",
    "time budget",
    "goal unreachable (2D heuristic",
)


class _MoverCheck:
    """Clearance of the covering circles to tracked moving obstacles at the time they are reached.

    Time along a plan: forward at ``speed_m_s``, reverse at ``PlannerConfig.reverse_speed_m_s``, a
    cusp costs ``cusp_s`` (braking to a stop and starting again at the acceleration limit), and the
    start lags a constant-speed run by the ramp from ``start_speed_m_s`` to ``speed_m_s``. Each
    mover's constant-velocity prediction ``p + v t`` is blocked with the radius
    ``r + mover_radius0_m + mover_radius_rate_m_s * t`` up to ``mover_horizon_s``."""

    def __init__(self, movers: np.ndarray, planner: HybridAStar, speed_m_s: float, start_speed_m_s: float) -> None:
        cfg, p = planner.cfg, planner.params
        self.m = movers
        self.v_f = float(speed_m_s)
        self.v_r = float(min(cfg.reverse_speed_m_s, speed_m_s))
        a = float(p.max_accel_m_s2) if p.max_accel_m_s2 else math.inf
        v0 = min(max(float(start_speed_m_s), 0.0), self.v_f)
        # a ramp v0 -> v (at a) lags a run at constant v by (v - v0)^2 / (2 a v); a stop and a start,
        # v -> 0 -> v', by (v + v') / (2 a)
        self.t_start_s = (self.v_f - v0) ** 2 / (2.0 * a * self.v_f)
        self.cusp_s = (self.v_f + self.v_r) / (2.0 * a)
        self.horizon_s = float(cfg.mover_horizon_s)
        self.r0, self.rate = float(cfg.mover_radius0_m), float(cfg.mover_radius_rate_m_s)
        self._dt: dict[int, np.ndarray] = {}

    def sample_dt_s(self, prim: _Primitives) -> np.ndarray:
        """(n_prim, n_samp) time from the parent node to each sample of each primitive."""
        key = id(prim)
        if key not in self._dt:
            speed = np.where(prim.signs > 0, self.v_f, self.v_r)
            self._dt[key] = prim.s[None, :] / speed[:, None]
        return self._dt[key]

    def clearance(self, wx: np.ndarray, wy: np.ndarray, t_s: np.ndarray, radius_m: float) -> np.ndarray:
        """Smallest (distance - radii) over the last two axes of circle centres ``wx, wy`` (..., S, C)
        at times ``t_s`` (..., S) and over the movers: (...) in metres (+inf where all are beyond the
        horizon)."""
        t = np.asarray(t_s, dtype=float)
        far = t > self.horizon_s
        out = np.full(t.shape, np.inf)
        for x, y, r, vx, vy in self.m:
            px, py = x + vx * t, y + vy * t
            d = np.hypot(wx - px[..., None], wy - py[..., None]).min(axis=-1)
            d = d - (radius_m + r + self.r0 + self.rate * t)
            out = np.minimum(out, np.where(far, np.inf, d))
        return out.min(axis=-1)

    def segment_clear(self, chk: FootprintChecker, poses, zeta, t_s: np.ndarray, margin_m: float) -> bool:
        """Whether a sampled segment (poses (n, 3), trailer yaw (n,) or None) reached at times
        ``t_s`` (n,) keeps ``margin_m`` to every mover."""
        if not np.any(t_s <= self.horizon_s):
            return True
        pl = chk.params
        off = chk.vehicle.offsets_m
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        wx, wy = poses[:, :1] + off * c, poses[:, 1:2] + off * s
        ok = self.clearance(wx[None], wy[None], t_s[None], chk.vehicle.radius_m)[0] >= margin_m
        if zeta is not None:
            cz, sz = np.cos(zeta)[:, None], np.sin(zeta)[:, None]
            hx, hy = poses[:, :1] - pl.l_fh_m * c, poses[:, 1:2] - pl.l_fh_m * s
            toff = chk.trailer.offsets_m - pl.l_hr_m
            ok &= (
                self.clearance((hx + toff * cz)[None], (hy + toff * sz)[None], t_s[None], chk.trailer.radius_m)[0]
                >= margin_m
            )
        return bool(ok)


class _Nodes:
    """The search tree's node store (parallel lists; node 0 the start): pose, trailer yaw, cost so
    far, parent, primitive index (``_Primitives.start_row`` for the start), depth, arrival time
    (moving obstacles) and the parent's segment arrays with the primitive's row (``seg``)."""

    x: list[float]
    y: list[float]
    yaw: list[float]
    zeta: list[float]
    g: list[float]
    parent: list[int]
    pk: list[int]
    depth: list[int]
    t: list[float]
    seg: list[tuple | None]

    def __init__(self, x: float, y: float, yaw: float, zeta: float, start_row: int, t_start_s: float) -> None:
        self.x, self.y, self.yaw, self.zeta, self.g = [x], [y], [yaw], [zeta], [0.0]
        self.parent, self.pk, self.depth, self.t, self.seg = [-1], [start_row], [0], [t_start_s], [None]

    def add(self, x: float, y: float, yaw: float, zeta: float, g: float, parent: int, pk: int, t: float, seg) -> int:
        self.x.append(x)
        self.y.append(y)
        self.yaw.append(yaw)
        self.zeta.append(zeta)
        self.g.append(g)
        self.parent.append(parent)
        self.pk.append(pk)
        self.depth.append(self.depth[parent] + 1)
        self.t.append(t)
        self.seg.append(seg)
        return len(self.x) - 1


@dataclass(frozen=True)
class _Problem:
    """The inputs of one search, made once by ``HybridAStar._problem``, read by the Python loop, the
    compiled core's argument list and the path assembly."""

    chk: FootprintChecker  # the cropped map's distance transform
    h2d: np.ndarray  # (ncy, ncx) obstacle heuristic on the lattice cells
    prim: _Primitives
    start: np.ndarray  # (3,) rear-axle pose
    zeta0: float  # trailer yaw at the start
    pre_goal: np.ndarray  # (3,) the search's target: the goal less its straight lead-in
    lead: tuple  # (poses (n, 3), distances (n,)) of the lead-in
    lead_straight_m: float | None  # a shorter lead-in to search with where this one's exact check fails
    trailer_aware: bool
    start_margin: float  # clearance the first start_relax_depth levels need
    r_shot: float  # Dubins radius of the analytic expansion
    r_heur: float  # Dubins radius of the heuristic
    theta_max: float  # forward hitch limit
    theta_rev: float  # reverse hitch limit
    origin: tuple[float, float]  # the crop's origin (lattice cell 0)
    cell_m: float  # lattice cell side
    yaw_res: float
    yaw_bins: int
    hitch_bins: int  # lattice bins of the hitch angle over [-theta_max, theta_max]
    hitch_res: float
    mv: _MoverCheck | None
    t0: float  # perf_counter at the search's start
    wall_s: float  # wall-clock safety net

    @property
    def prim_rev(self) -> bool:
        return bool(np.any(self.prim.signs < 0))

    @property
    def n_keys(self) -> int:
        return self.hitch_bins * self.yaw_bins * self.h2d.shape[0] * self.h2d.shape[1]

    def key_of(self, x: float, y: float, yaw: float, zeta: float) -> int:
        """Lattice cell of a pose: (hitch bin, yaw bin, y cell, x cell), flattened."""
        ncy, ncx = self.h2d.shape
        ix = int((x - self.origin[0]) // self.cell_m)
        iy = int((y - self.origin[1]) // self.cell_m)
        iyaw = int((yaw % TWO_PI) // self.yaw_res) % self.yaw_bins
        ith = 0
        if self.hitch_bins > 1:
            ith = min(max(int((_wrap(yaw - zeta) + self.theta_max) // self.hitch_res), 0), self.hitch_bins - 1)
        return ((ith * self.yaw_bins + iyaw) * ncy + iy) * ncx + ix


class _Primitives:
    """Arcs in the parent's frame: local (dx, dy, dyaw) at ``n_samp`` points, and their costs.

    ``signs`` (n_prim,): +1 forward, -1 reverse (the rear axle moves along ``-e_psi``: samples at
    signed arc length ``-s``; the yaw still changes by ``kappa * s_signed``)."""

    def __init__(
        self,
        kappas: np.ndarray,
        step_m: float,
        spacing_m: float,
        cfg: PlannerConfig,
        params: SystemParams,
        trailer_aware: bool,
        signs: np.ndarray | None = None,
    ) -> None:
        n_samp = max(1, int(math.ceil(step_m / spacing_m - 1e-9)))
        s = step_m * np.arange(1, n_samp + 1) / n_samp
        sg = np.ones(len(kappas)) if signs is None else np.asarray(signs, dtype=float)
        k = kappas[:, None]
        ss = sg[:, None] * s[None, :]  # signed arc length of each sample
        dyaw = k * ss
        safe_k = np.where(np.abs(k) < 1e-12, 1.0, k)
        dx = np.where(np.abs(k) < 1e-12, ss, np.sin(dyaw) / safe_k)
        dy = np.where(np.abs(k) < 1e-12, 0.0, (1.0 - np.cos(dyaw)) / safe_k)
        self.kappas = kappas
        self.signs = sg
        self.dx, self.dy, self.dyaw = dx, dy, dyaw
        self.s = s
        k_max = float(np.max(np.abs(kappas)))
        rev = np.where(sg < 0, cfg.reverse_cost_factor, 1.0)
        self.base_cost = step_m * rev * (1.0 + cfg.steer_cost * np.abs(kappas) / k_max)
        # steering change between parent and child primitive, plus a cusp where the direction flips;
        # the last row is the start node's (straight, no direction yet: no cusp cost)
        n = len(kappas)
        change = np.zeros((n + 1, n))
        change[:n] = cfg.steer_change_cost * np.abs(kappas[:, None] - kappas[None, :]) / k_max
        change[:n] += cfg.direction_change_cost_m * (sg[:, None] != sg[None, :])
        change[n] = cfg.steer_change_cost * np.abs(kappas) / k_max
        self.change_cost = change
        self.start_row = n
        self.node_sign = np.append(sg, 0.0)  # direction a node was reached in, by its pk index
        self.theta = (
            PrimitiveThetaTable(kappas, s, params.l_fh_m, params.l_pivot_m, signs=sg) if trailer_aware else None
        )
        # vehicle circle centres and the hitch in the parent's frame (constant per primitive)
        off = vehicle_circles(params, cfg.n_vehicle_circles).offsets_m
        cy, sy = np.cos(dyaw), np.sin(dyaw)
        self.vx = dx[..., None] + off * cy[..., None]  # (n_prim, n_samp, n_circles)
        self.vy = dy[..., None] + off * sy[..., None]
        self.hx = dx - params.l_fh_m * cy  # hitch x_h = x_f - l_fh e_psi
        self.hy = dy - params.l_fh_m * sy
        # trailer circle centres sit at x_h + (offset - l_hr) e_zeta
        self.t_off = trailer_circles(params, cfg.n_trailer_circles).offsets_m - params.l_hr_m


class HybridAStar:
    """Forward hybrid A* on an ``OccupancyGrid``; see the module docstring."""

    def __init__(self, params: SystemParams, cfg: PlannerConfig | None = None) -> None:
        """``cfg``: None = ``PlannerConfig()``."""
        cfg = PlannerConfig() if cfg is None else cfg
        self.params = params
        self.cfg = cfg
        self.vehicle = vehicle_circles(params, cfg.n_vehicle_circles)
        self.trailer = trailer_circles(params, cfg.n_trailer_circles)
        self.lattice = lattice_for(params, cfg)  # lattice sizes from the trailer's geometry
        # how far the covering circles reach from the rear axle: every cut of the map round the train
        self.reach_m = train_reach_m(params, self.vehicle, self.trailer)
        self.kappa_max_vehicle = self.lattice.kappa_vehicle
        self._prims: dict[tuple[bool, bool], _Primitives] = {}
        self._maps: OrderedDict[tuple, tuple[FootprintChecker, dict]] = OrderedDict()  # see _map
        self.last_failure = ""  # why the last plan() returned None
        # the search core: "auto", "c", "python", or None for TRAILER_TWIN_PLANNER (nav.planner.native)
        self.core: str | None = None
        self.last_expansions = 0
        # wall time of the last plan()'s search loops: without the map's set-up and the path's assembly
        self.last_search_s = 0.0
        self.last_core = ""  # the core that ran the last search: "c" or "python"
        self._t_loop: float | None = None

    # ---- limits -------------------------------------------------------------------------------
    def kappa_max(self, trailer_aware: bool = True) -> float:
        """Largest curvature the planner uses (1/m)."""
        f = self.cfg.trailer_curvature_factor if trailer_aware else 1.0
        return f * self.kappa_max_vehicle

    def theta_max(self) -> float:
        return self.cfg.hitch_limit_fraction * self.params.hitch_limit_rad

    def theta_max_reverse(self) -> float:
        """The hitch limit of reverse primitives (``PlannerConfig.reverse_hitch_limit_fraction``)."""
        return min(self.cfg.reverse_hitch_limit_fraction * self.params.hitch_limit_rad, self.theta_max())

    def lead_in_m(self) -> float:
        c = self.cfg.goal_lead_in_m
        return self.params.l_fh_m + self.params.l_pivot_m if c is None else float(c)

    @property
    def can_reverse(self) -> bool:
        """Whether this trailer may be planned in reverse: it has a rigid axle in its MJCF
        (``SystemParams.l_axle_m``, the ``axle`` site) and ``PlannerConfig.reverse`` is "auto".
        Castor trailers have no kinematic constraint that makes reversing them predictable."""
        return self.cfg.reverse == "auto" and self.params.l_axle_m is not None

    def _primitives(self, trailer_aware: bool, reverse: bool = False) -> _Primitives:
        key = (trailer_aware, reverse)
        if key not in self._prims:
            one = np.linspace(-1.0, 1.0, self.cfg.n_steer) * self.kappa_max(trailer_aware)
            kappas = np.concatenate([one, one]) if reverse else one
            signs = np.concatenate([np.ones(len(one)), -np.ones(len(one))]) if reverse else np.ones(len(one))
            self._prims[key] = _Primitives(
                kappas, self.cfg.step_m, self.cfg.path_spacing_m, self.cfg, self.params, trailer_aware, signs
            )
        return self._prims[key]

    def forget_maps(self) -> None:
        """Drop the kept map set-ups (``_map``): the next plan makes its own, as on a new map."""
        self._maps.clear()

    def _loop_done(self) -> None:
        """The search loop ended: count its time into ``last_search_s`` (once)."""
        if self._t_loop is not None:
            self.last_search_s += time.perf_counter() - self._t_loop
            self._t_loop = None

    def checker(self, grid: OccupancyGrid) -> FootprintChecker:
        return FootprintChecker(grid, self.params, self.vehicle, self.trailer, self.cfg.safety_margin_m)

    def crop_pad_m(self, grid: OccupancyGrid, margin_m: float) -> float:
        """How far beyond the rear axles a cut of ``grid`` must reach so that a check with clearance
        ``margin_m`` reads the same on the cut as on the whole map: outside a cut counts as blocked
        (nav.planner.collision), so the cut holds every covering circle (``reach_m``), the margin,
        the lookup slack and one cell for the cut's rounding to cells."""
        return self.reach_m + max(float(margin_m), 0.0) + grid.lookup_slack_m + grid.resolution_m

    def crop_for(self, grid: OccupancyGrid, xy: np.ndarray, margin_m: float) -> OccupancyGrid:
        """``grid`` cut to the rear axles ``xy`` (n, 2) and the train round them (``crop_pad_m``)."""
        pad = self.crop_pad_m(grid, margin_m)
        lo, hi = xy.min(axis=0) - pad, xy.max(axis=0) + pad
        return grid.crop(lo[0], lo[1], hi[0], hi[1])

    def _map(self, sub: OccupancyGrid) -> tuple[FootprintChecker, dict]:
        """The search's view of a cropped map, made once per map content: its checker (the distance
        transform) and its obstacle heuristics by (lattice factor, clearance, goal cell). The searches
        of one plan (static, walker-aware, reverse) and replans on an unchanged map share them, as
        Nav2's Smac planner reuses its obstacle heuristic; the values are the same as made afresh.
        Keyed by the crop's origin, resolution, shape and a hash of its cells; the last few kept."""
        digest = hashlib.blake2b(np.ascontiguousarray(sub.occupied).tobytes(), digest_size=16).digest()
        key = (sub.origin_xy, sub.resolution_m, sub.occupied.shape, digest)
        hit = self._maps.get(key)
        if hit is None:
            hit = (self.checker(sub), {})
            self._maps[key] = hit
            while len(self._maps) > _MAPS_KEPT:
                self._maps.popitem(last=False)
        else:
            self._maps.move_to_end(key)
        return hit

    # ---- public API -----------------------------------------------------------------------------
    def plan(
        self,
        grid: OccupancyGrid,
        start_pose,
        goal_pose,
        trailer_aware: bool = True,
        start_zeta_rad: float | None = None,
        wall_budget_s: float | None = None,
        movers: np.ndarray | None = None,
        speed_m_s: float | None = None,
        start_speed_m_s: float = 0.0,
        allow_reverse: bool = True,
    ) -> Path | None:
        """Plan the rear axle from ``start_pose`` to ``goal_pose`` (both ``(x, y, yaw)``).

        ``start_zeta_rad``: the trailer's yaw at the start (default: straight behind). The search is
        bounded by ``max_expansions``; ``wall_budget_s`` is a wall-clock safety net on top (None:
        ``time_budget_s``; ``math.inf``: none, for reproducible runs). Returns None (and sets
        ``last_failure``) when the goal is blocked, unreachable, or a budget runs out.

        ``movers`` (K, 5) ``[x, y, r, vx, vy]``: tracked moving obstacles, checked at the time each
        node is reached (``speed_m_s``: the planned forward speed, required with movers;
        ``start_speed_m_s``: the speed now). When no path keeps clear of their predictions, the
        plan is made on the static map alone (the loop then yields: nav.loop.yielding); the same when
        the walker-aware path is more than ``mover_max_detour_m`` longer. When the
        forward-only search finds nothing and the trailer has a rigid axle (``can_reverse``), it runs
        again with reverse primitives (``allow_reverse=False``: never, e.g. for a controller that cannot
        track them). Each search has its own ``max_expansions``; ``expansions`` / ``last_expansions``
        count every search run; the wall-clock budget is shared by all of them."""
        mv = None
        if movers is not None and len(np.asarray(movers).reshape(-1, 5)):
            if speed_m_s is None or not speed_m_s > 0.0:
                raise ValueError(f"HybridAStar.plan: movers need a planned speed_m_s > 0, got {speed_m_s}")
            mv = _MoverCheck(np.asarray(movers, dtype=float).reshape(-1, 5), self, float(speed_m_s), start_speed_m_s)
        tries = [False] + ([True] if self.can_reverse and allow_reverse else [])
        total, failures = 0, []
        t_end = time.perf_counter() + (self.cfg.time_budget_s if wall_budget_s is None else float(wall_budget_s))

        def left_s() -> float:  # the wall-clock safety net covers all the searches of this call
            return max(0.0, t_end - time.perf_counter())

        self.last_search_s = 0.0
        loop_done = self._loop_done
        for rev in tries:
            path = self._search(grid, start_pose, goal_pose, trailer_aware, start_zeta_rad, left_s(), None, rev)
            loop_done()
            total += self.last_expansions
            if path is None:
                failures.append(self.last_failure)
                if self.last_failure.startswith(_NO_RETRY):
                    break  # the same for every try: the goal or start itself is the problem
                continue
            if mv is not None:
                # the same search against the walkers' predictions; taken only when its detour is
                # short (a longer one would be a loop to kill time: waiting, the yielding, is better)
                aware = self._search(grid, start_pose, goal_pose, trailer_aware, start_zeta_rad, left_s(), mv, rev)
                loop_done()
                total += self.last_expansions
                if aware is not None and aware.length_m <= path.length_m + self.cfg.mover_max_detour_m:
                    path = replace(aware, n_movers=len(mv.m))
            self.last_failure = ""
            self.last_expansions = total
            return replace(path, expansions=total)
        self.last_expansions = total
        self.last_failure = failures[0] if len(failures) == 1 else failures[-1] + f" (after {len(failures)} tries)"
        return None

    def _search(
        self, grid, start_pose, goal_pose, trailer_aware, start_zeta_rad, wall_budget_s, mv, reverse
    ) -> Path | None:
        """One hybrid-A* search (see ``plan``); ``mv``: the moving-obstacle check or None;
        ``reverse``: with reverse primitives. The compiled core runs it where available; the Python
        loop (``_search_python``) is its oracle and its fallback."""
        t0 = time.perf_counter()
        self.last_failure, self.last_expansions = "", 0
        args = (grid, start_pose, goal_pose, trailer_aware, start_zeta_rad, wall_budget_s, mv, reverse, t0)
        pb = self._problem(*args)
        if pb is None:
            return None
        path = self._run_search(pb)
        if path is not None or not self.last_failure.startswith(_LEAD_BLOCKED) or pb.lead_straight_m is None:
            return path
        # the trailer as the search brought it blocked the lead-in: again with the part of the lead-in
        # a straight trailer keeps free (lead_straight_m); the expansions of both count
        spent = self.last_expansions
        pb2 = self._problem(*args, lead_m=pb.lead_straight_m)  # the same t0: one wall-clock budget
        if pb2 is None:
            return None
        path = self._run_search(pb2)
        self.last_expansions += spent
        return None if path is None else replace(path, expansions=path.expansions + spent)

    def _run_search(self, pb: _Problem) -> Path | None:
        """The search loop on the problem ``pb``: the compiled core where available, else Python."""
        self._t_loop = time.perf_counter()
        self.last_core = "python"
        if native.available(self.core):
            self.last_core = "c"
            res = self._search_native(pb)
            if res is not _PYTHON:
                return res  # type: ignore[return-value]
            self.last_core = "python"
            self._t_loop = time.perf_counter()
        return self._search_python(pb)

    def _problem(
        self, grid, start_pose, goal_pose, trailer_aware, start_zeta_rad, wall_budget_s, mv, reverse, t0, lead_m=None
    ) -> _Problem | None:
        """The search's inputs: the cropped map, the goal's lead-in, the 2D heuristic, the primitives
        and the limits; None (``last_failure`` set) where the search need not run."""
        cfg = self.cfg
        start = _pose(start_pose, "start_pose")
        goal = _pose(goal_pose, "goal_pose")
        zeta0 = start[2] if start_zeta_rad is None else float(start_zeta_rad)
        # the search's box; never less than holds the train at the start and the goal with the
        # largest clearance any check or cost asks for
        need = max(cfg.safety_margin_m, cfg.reverse_margin_m, cfg.preferred_clearance_m)
        margin = max(cfg.crop_margin_m, self.crop_pad_m(grid, need))
        lo, hi = np.minimum(start[:2], goal[:2]) - margin, np.maximum(start[:2], goal[:2]) + margin
        sub = grid.crop(lo[0], lo[1], hi[0], hi[1])
        if sub.occupied.size == 0:
            return self._no_search("start and goal lie outside the grid")
        x0, y0, x1, y1 = grid.extent_xy
        for name, pose in (("start", start), ("goal", goal)):
            if not (x0 <= pose[0] < x1 and y0 <= pose[1] < y1):
                return self._no_search(
                    f"{name} ({pose[0]:.2f}, {pose[1]:.2f}) outside the grid [{x0:.1f}, {x1:.1f}] x [{y0:.1f}, "
                    f"{y1:.1f}]"
                )
        chk, heuristics = self._map(sub)
        if not self._poses_free(chk, goal[None], np.array([goal[2]]), trailer_aware):
            return self._no_search("goal pose in collision")
        if lead_m is None:
            lead, pre_goal, straight_m = self._free_lead_in(chk, goal, trailer_aware)
        else:
            (lead, pre_goal), straight_m = self._lead_in(goal, float(lead_m)), None
        factor = max(1, int(round(cfg.xy_resolution_m / sub.resolution_m)))
        cell_m = factor * sub.resolution_m
        h2d = self._obstacle_heuristic(chk, heuristics, factor, pre_goal, trailer_aware)
        ox, oy = sub.origin_xy
        ncy, ncx = h2d.shape
        scell = (int((start[1] - oy) // cell_m), int((start[0] - ox) // cell_m))
        near = h2d[max(scell[0] - 1, 0) : scell[0] + 2, max(scell[1] - 1, 0) : scell[1] + 2]
        if not (0 <= scell[0] < ncy and 0 <= scell[1] < ncx) or not np.isfinite(near).any():
            return self._no_search("goal unreachable (2D heuristic: no passage wide enough)")
        # A start closer than the margin (after a fallback stop near a wall) may still leave: the
        # first levels of the tree only need to stay no closer than the start already is.
        c0 = float(chk.vehicle_clearance(start[0], start[1], start[2]))
        if trailer_aware:
            c0 = min(c0, float(chk.trailer_clearance(start[0], start[1], start[2], zeta0)))
        wall_s = cfg.time_budget_s if wall_budget_s is None else float(wall_budget_s)
        hitch_bins = self.lattice.hitch_bins if trailer_aware else 1
        return _Problem(
            chk=chk,
            h2d=h2d,
            prim=self._primitives(trailer_aware, reverse),
            start=start,
            zeta0=zeta0,
            pre_goal=pre_goal,
            lead=lead,
            lead_straight_m=straight_m,
            trailer_aware=trailer_aware,
            start_margin=min(cfg.safety_margin_m, c0 - 0.5 * sub.resolution_m),  # half a cell: lookup quantisation
            r_shot=self.lattice.shot_radius_m if trailer_aware else cfg.shot_radius_factor / self.kappa_max(False),
            r_heur=1.0 / self.kappa_max(trailer_aware),
            theta_max=self.theta_max(),
            theta_rev=self.theta_max_reverse(),
            origin=(ox, oy),
            cell_m=cell_m,
            yaw_res=TWO_PI / cfg.yaw_bins,
            yaw_bins=cfg.yaw_bins,
            hitch_bins=hitch_bins,
            hitch_res=2.0 * self.theta_max() / hitch_bins,
            mv=mv,
            t0=t0,
            wall_s=wall_s,
        )

    def _obstacle_heuristic(self, chk, heuristics: dict, factor: int, pre_goal, trailer_aware: bool) -> np.ndarray:
        """Dolgov's holonomic-with-obstacles cost-to-go on the search lattice, once per map, goal cell
        and body: every body circle must pass through the same passages, so the widest one decides
        (one fine cell of slack: a node's rear axle sits a few cm from its nearest circle centre)."""
        cfg, res = self.cfg, chk.grid.resolution_m
        cell_m = factor * res
        body_r = max(self.vehicle.radius_m, self.trailer.radius_m if trailer_aware else 0.0)
        ox, oy = chk.grid.origin_xy
        gcell = (int((pre_goal[1] - oy) // cell_m), int((pre_goal[0] - ox) // cell_m))
        min_clear = body_r + cfg.safety_margin_m - res
        turn = self.lattice.turn_margin_m if trailer_aware else 0.0
        narrow_cost = cfg.narrow_passage_cost if turn > 0.0 else 0.0
        hkey = (factor, min_clear, gcell, turn, narrow_cost)
        if hkey not in heuristics:
            free_c = coarse_free(chk.clearance, factor, min_clear)
            free_c[gcell] = True  # the pre-goal pose itself was checked exactly above
            narrow = ~coarse_free(chk.clearance, factor, min_clear + turn) if narrow_cost > 0.0 else None
            heuristics[hkey] = holonomic_cost_to_go(free_c, gcell, cell_m, narrow, narrow_cost)
        return heuristics[hkey]

    def _search_python(self, pb: _Problem) -> Path | None:
        """The search loop in Python: the compiled core's oracle (the same nodes in the same order)."""
        cfg, prim, mv = self.cfg, pb.prim, pb.mv
        closed = np.zeros(pb.n_keys, dtype=bool)
        best_g = np.full(pb.n_keys, np.inf)
        start = pb.start
        nodes = _Nodes(start[0], start[1], start[2], pb.zeta0, prim.start_row, mv.t_start_s if mv is not None else 0.0)
        heap = [(0.0, 0)]
        expansions = 0
        gx, gy = pb.pre_goal[0], pb.pre_goal[1]
        ox, oy = pb.origin
        ncy, ncx = pb.h2d.shape
        while heap:
            if expansions >= cfg.max_expansions:
                return self._fail(f"expansion budget ({cfg.max_expansions}) spent", expansions)
            if expansions % 64 == 0 and time.perf_counter() - pb.t0 > pb.wall_s:
                return self._fail(f"time budget ({pb.wall_s} s) spent", expansions)
            _, i = heapq.heappop(heap)
            x, y, yaw, zeta = nodes.x[i], nodes.y[i], nodes.yaw[i], nodes.zeta[i]
            k = pb.key_of(x, y, yaw, zeta) if i else -1
            if k >= 0:
                if closed[k]:
                    continue
                closed[k] = True
            expansions += 1
            d_goal = math.hypot(gx - x, gy - y)
            cell_h = pb.h2d[
                min(max(int((y - oy) // pb.cell_m), 0), ncy - 1), min(max(int((x - ox) // pb.cell_m), 0), ncx - 1)
            ]
            tail = self._goal_tail(pb, nodes, i, d_goal, cell_h, expansions)
            if tail is not None:
                return self._finish(pb, i, tail, nodes.parent, nodes.seg, expansions, tail[4])
            kids = self._expand(pb, nodes, i)
            if kids is None:
                continue
            cand, ex, ey, eyaw, cz, clear, t_child, seg = kids
            hx = np.minimum(np.maximum(((ex - ox) // pb.cell_m).astype(np.int64), 0), ncx - 1)
            hy = np.minimum(np.maximum(((ey - oy) // pb.cell_m).astype(np.int64), 0), ncy - 1)
            h = pb.h2d[hy, hx]
            if d_goal <= cfg.dubins_heuristic_within_m + cfg.step_m:
                h = h.copy()
                for j in range(len(cand)):
                    if math.hypot(gx - ex[j], gy - ey[j]) <= cfg.dubins_heuristic_within_m:
                        h[j] = max(h[j], dubins_length_scalar((ex[j], ey[j], eyaw[j]), pb.pre_goal, pb.r_heur))
            parent_kappa = nodes.pk[i]
            near_cost = (
                cfg.clearance_cost
                * cfg.step_m
                * np.maximum(0.0, 1.0 - clear[cand] / max(cfg.preferred_clearance_m, 1e-6))
            )
            for j, p in enumerate(cand):
                if not math.isfinite(h[j]):
                    continue
                zj = float(cz[p, -1]) if cz is not None else float(eyaw[j])
                kk = pb.key_of(ex[j], ey[j], eyaw[j], zj)
                if closed[kk]:
                    continue
                gn = nodes.g[i] + prim.base_cost[p] + prim.change_cost[parent_kappa, p] + near_cost[j]
                if gn >= best_g[kk]:
                    continue
                best_g[kk] = gn
                t_j = float(t_child[p, -1]) if t_child is not None else 0.0
                n = nodes.add(float(ex[j]), float(ey[j]), float(eyaw[j]), zj, gn, i, int(p), t_j, (*seg, p))
                heapq.heappush(heap, (gn + cfg.heuristic_weight * h[j], n))
        return self._fail("search space exhausted (goal unreachable)", expansions)

    def _goal_tail(self, pb: _Problem, nodes: _Nodes, i: int, d_goal: float, cell_h: float, expansions: int):
        """The goal checks of an expanded node, in order: at the pre-goal already (a straight piece
        closes it), else the analytic expansion (a Dubins shot) when near or the straight line looks
        open. ``(poses, zeta, zeta_end, length, t_go)`` of the tail that passes, or None."""
        cfg, mv = self.cfg, pb.mv
        x, y, yaw, zeta = nodes.x[i], nodes.y[i], nodes.yaw[i], nodes.zeta[i]
        t_go = nodes.t[i] + (mv.cusp_s if mv is not None and pb.prim.node_sign[nodes.pk[i]] < 0 else 0.0)
        for shot in (False, True):
            if not shot:
                due = d_goal <= cfg.goal_tolerance_m and abs(_wrap(yaw - pb.pre_goal[2])) <= cfg.goal_yaw_tolerance_rad
            else:
                due = d_goal <= cfg.shot_always_within_m or (
                    expansions % cfg.shot_every == 0 and cell_h <= 1.05 * d_goal + 2.0 * pb.cell_m
                )
            if due:
                tail = self._tail(pb, (x, y, yaw), zeta, shot, t_go)
                if tail is not None:
                    return (*tail, t_go)
        return None

    def _tail(self, pb: _Problem, pose, zeta: float, shot: bool, t_go: float):
        """The tail from ``pose`` to the pre-goal: the Dubins shot (``shot``) or the straight piece."""
        if shot:
            return self._shot(pb.chk, pose, zeta, pb.pre_goal, pb.r_shot, pb.trailer_aware, pb.theta_max, pb.mv, t_go)
        return self._straight_to(pb.chk, pose, zeta, pb.pre_goal, pb.trailer_aware, pb.theta_max, pb.mv, t_go)

    def _expand(self, pb: _Problem, nodes: _Nodes, i: int):
        """All primitives from node ``i`` at once: ``(cand, ex, ey, eyaw, cz, clear, t_child, seg)`` for
        the admissible ones (indices ``cand`` into the primitives; end poses; the trailer yaw and the
        arrival time at every sample or None; the clearance; the segment arrays), or None."""
        cfg, prim, mv, chk = self.cfg, pb.prim, pb.mv, pb.chk
        x, y, yaw, zeta, depth = nodes.x[i], nodes.y[i], nodes.yaw[i], nodes.zeta[i], nodes.depth[i]
        c, s = math.cos(yaw), math.sin(yaw)
        cx = x + c * prim.dx - s * prim.dy
        cy = y + s * prim.dx + c * prim.dy
        cyaw = yaw + prim.dyaw
        need: float | np.ndarray = pb.start_margin if depth < cfg.start_relax_depth else cfg.safety_margin_m
        if pb.prim_rev and depth >= cfg.start_relax_depth:  # reverse primitives: reverse_margin_m
            need = np.where(prim.signs < 0, max(need, cfg.reverse_margin_m), need)
        clear = chk.primitive_clearance(x, y, yaw, prim.vx, prim.vy).min(axis=(1, 2)) - self.vehicle.radius_m
        ok = clear >= need
        cz: np.ndarray | None = None
        ex_ = ey_ = np.zeros(0)  # trailer circle centres in the parent's frame, where cz is set
        if pb.trailer_aware and ok.any():
            assert prim.theta is not None  # built whenever the primitives are trailer-aware
            th = prim.theta.lookup(_wrap(yaw - zeta))
            cz = cyaw - th
            # trailer circles: hitch (frame of the parent) + (offset - l_hr) e_zeta (world)
            dz = cz - yaw  # zeta relative to the parent's yaw
            ex_ = prim.hx[..., None] + prim.t_off * np.cos(dz)[..., None]
            ey_ = prim.hy[..., None] + prim.t_off * np.sin(dz)[..., None]
            ct = chk.primitive_clearance(x, y, yaw, ex_, ey_).min(axis=(1, 2)) - self.trailer.radius_m
            clear = np.minimum(clear, ct)
            # recovery: never beyond the angle the node already has (module docstring); a reverse
            # primitive never beyond the reverse limit (the hitch grows when backing up)
            bound = np.where(prim.signs < 0, pb.theta_rev, max(pb.theta_max, abs(_wrap(yaw - zeta))))
            ok &= (np.abs(th) <= bound[:, None]).all(axis=1) & (clear >= need)
        t_child = None
        if mv is not None and ok.any():
            # arrival time at each sample; a cusp (direction change) costs a stop and a start
            cusp = (prim.signs * prim.node_sign[nodes.pk[i]]) < 0  # the start node has no direction yet
            t_child = nodes.t[i] + mv.sample_dt_s(prim) + mv.cusp_s * cusp[:, None]
            wx = x + c * prim.vx - s * prim.vy
            wy = y + s * prim.vx + c * prim.vy
            mclear = mv.clearance(wx, wy, t_child, self.vehicle.radius_m)
            if cz is not None:
                mclear = np.minimum(
                    mclear, mv.clearance(x + c * ex_ - s * ey_, y + s * ex_ + c * ey_, t_child, self.trailer.radius_m)
                )
            ok &= mclear >= cfg.safety_margin_m
        cand = np.flatnonzero(ok)
        if len(cand) == 0:
            return None
        # the segment arrays are kept by reference; sliced only for the final path
        return cand, cx[cand, -1], cy[cand, -1], cyaw[cand, -1], cz, clear, t_child, (cx, cy, cyaw, cz)

    def _search_native(self, pb: _Problem):
        """The search loop of ``_search_python`` in the compiled core: the same nodes in the same
        order. The winning node's tail is made again here by ``_straight_to`` / ``_shot``; where the
        core hands the search back (an index Python would wrap, a full node store, a tail Python
        would refuse), returns ``_PYTHON`` and the Python loop runs."""
        cfg, prim, mv = self.cfg, pb.prim, pb.mv
        doubles, ints, arrays = self._native_inputs(pb)
        status, expansions, i, _ = native.run(doubles, ints, arrays)
        self._loop_done()
        if status == native.BUDGET:
            return self._fail(f"expansion budget ({cfg.max_expansions}) spent", expansions)
        if status == native.TIME:
            return self._fail(f"time budget ({pb.wall_s} s) spent", expansions)
        if status == native.EXHAUSTED:
            return self._fail("search space exhausted (goal unreachable)", expansions)
        if status not in (native.FOUND_STRAIGHT, native.FOUND_SHOT):
            return _PYTHON
        px, py, pyaw, pz, pt, pk, parent = (arrays[n] for n in ("px", "py", "pyaw", "pz", "pt", "pk", "parent"))
        pose, zeta = (float(px[i]), float(py[i]), float(pyaw[i])), float(pz[i])
        t_go = float(pt[i]) + (mv.cusp_s if mv is not None and prim.node_sign[pk[i]] < 0 else 0.0)
        tail = self._tail(pb, pose, zeta, status == native.FOUND_SHOT, t_go)
        if tail is None:
            return _PYTHON
        # the segments of the chain, made as the Python loop makes them when it expands each parent
        seg: dict[int, tuple] = {}
        j = i
        while j > 0:
            q = int(parent[j])
            x, y, yaw, zq = float(px[q]), float(py[q]), float(pyaw[q]), float(pz[q])
            c, s = math.cos(yaw), math.sin(yaw)
            cx = x + c * prim.dx - s * prim.dy
            cy = y + s * prim.dx + c * prim.dy
            cyaw = yaw + prim.dyaw
            cz = cyaw - prim.theta.lookup(_wrap(yaw - zq)) if pb.trailer_aware and prim.theta is not None else None
            seg[j] = (cx, cy, cyaw, cz, int(pk[j]))
            j = q
        return self._finish(pb, i, tail, parent, seg, expansions, t_go)

    def _native_inputs(self, pb: _Problem) -> tuple[dict, dict, dict]:
        """The compiled core's parameter slots (nav.planner.native: DOUBLES, INTS, ARRAYS) for ``pb``;
        the node store (start as node 0) and the work arrays the core fills."""
        cfg, prim, mv, chk = self.cfg, pb.prim, pb.mv, pb.chk
        n_prim, n_samp = prim.dx.shape
        max_nodes = 1 + cfg.max_expansions * n_prim
        ext = chk.grid.occupied.shape
        diag = math.hypot(ext[0], ext[1]) * chk.grid.resolution_m
        scratch = int(math.ceil((diag + 8.0 * math.pi * pb.r_shot) / cfg.path_spacing_m)) + 16
        table = prim.theta.table if prim.theta is not None else np.zeros((2, n_prim, n_samp))
        ncy, ncx = pb.h2d.shape
        nodes = {n: np.empty(max_nodes) for n in ("px", "py", "pyaw", "pz", "pg", "pt")}
        nodes.update({n: np.empty(max_nodes, dtype=np.int64) for n in ("parent", "pk", "depth")})
        for n, v in zip(("px", "py", "pyaw", "pz", "pg", "parent"), (*pb.start, pb.zeta0, 0.0, -1), strict=True):
            nodes[n][0] = v
        nodes["pk"][0], nodes["depth"][0] = prim.start_row, 0
        nodes["pt"][0] = mv.t_start_s if mv is not None else 0.0  # arrival time at each node (moving obstacles)
        doubles = {
            **dict(x0=chk._x0, y0=chk._y0, inv_res=chk._inv_res, ox=pb.origin[0], oy=pb.origin[1], cell_m=pb.cell_m),
            **dict(gx=pb.pre_goal[0], gy=pb.pre_goal[1], gyaw=pb.pre_goal[2]),
            **dict(goal_tol=cfg.goal_tolerance_m, goal_yaw_tol=cfg.goal_yaw_tolerance_rad),
            **dict(shot_always=cfg.shot_always_within_m, dubins_within=cfg.dubins_heuristic_within_m),
            **dict(step_m=cfg.step_m, heuristic_weight=cfg.heuristic_weight, safety_margin=cfg.safety_margin_m),
            **dict(reverse_margin=cfg.reverse_margin_m, start_margin=pb.start_margin),
            **dict(r_vehicle=self.vehicle.radius_m, r_trailer=self.trailer.radius_m),
            **dict(clear_w=cfg.clearance_cost * cfg.step_m, clear_pref=max(cfg.preferred_clearance_m, 1e-6)),
            **dict(yaw_res=pb.yaw_res, r_shot=pb.r_shot, r_heur=pb.r_heur, theta_max=pb.theta_max),
            **dict(theta_rev=pb.theta_rev, path_spacing=cfg.path_spacing_m, l_fh=self.params.l_fh_m),
            **dict(l_hr=self.params.l_hr_m, l_pivot=self.params.l_pivot_m, deadline=pb.t0 + pb.wall_s),
            **dict(dtheta=float(prim.theta.dtheta) if prim.theta is not None else 1.0, hitch_res=pb.hitch_res),
        }
        if mv is not None:
            doubles.update(
                mv_vf=mv.v_f, mv_vr=mv.v_r, mv_cusp=mv.cusp_s, mv_horizon=mv.horizon_s, mv_r0=mv.r0, mv_rate=mv.rate
            )
        ints = {
            **dict(nx=chk._nx, ny=chk._ny, ncx=ncx, ncy=ncy, n_keys=pb.n_keys, yaw_bins=cfg.yaw_bins),
            **dict(hitch_bins=pb.hitch_bins, n_prim=n_prim, n_samp=n_samp, n_vc=len(self.vehicle.offsets_m)),
            **dict(n_tc=len(prim.t_off), n_theta=table.shape[0], max_expansions=cfg.max_expansions),
            **dict(shot_every=cfg.shot_every, start_relax_depth=cfg.start_relax_depth, max_nodes=max_nodes),
            **dict(trailer_aware=int(bool(pb.trailer_aware)), prim_rev=int(pb.prim_rev), scratch=scratch),
            **dict(n_movers=0 if mv is None else len(mv.m)),
        }
        f64 = np.float64
        arrays = {
            name: np.ascontiguousarray(a, dtype=f64)
            for name, a in (
                ("padded", chk._padded),
                ("h2d", pb.h2d),
                *((n, getattr(prim, n)) for n in ("dx", "dy", "dyaw", "vx", "vy", "hx", "hy", "t_off", "signs")),
                *((n, getattr(prim, n)) for n in ("base_cost", "change_cost", "node_sign")),
                ("t_off_raw", self.trailer.offsets_m),
                ("v_off", self.vehicle.offsets_m),
                ("theta_table", table),
                ("s_samp", prim.s),
                ("movers", np.zeros((1, 5)) if mv is None else mv.m),
            )
        }
        arrays.update(nodes)
        arrays.update(
            closed=np.zeros(pb.n_keys, dtype=np.uint8),
            best_g=np.empty(pb.n_keys),  # read only where the core has written it (closed == 1)
            heap_f=np.empty(max_nodes),
            heap_i=np.empty(max_nodes, dtype=np.int64),
            scratch=np.empty(7 * scratch),
        )
        return doubles, ints, arrays

    def straighten(
        self,
        grid: OccupancyGrid,
        start_pose,
        start_zeta_rad: float,
        length_m: float | None = None,
        spacing_m: float | None = None,
    ) -> Path | None:
        """A straightening manoeuvre: the longest straight forward run of up to ``length_m``
        (default: one pivot length, l_fh + l_pivot; the hitch angle decays ~e^-1 over l_pivot) that
        keeps the vehicle and the trailer free on ``grid`` (no margin), or None if not even 0.3 m
        is free. Used when no path exists from a state with the hitch swung out."""
        start = _pose(start_pose, "start_pose")
        p = self.params
        L = p.l_fh_m + p.l_pivot_m if length_m is None else float(length_m)
        h = self.cfg.path_spacing_m if spacing_m is None else float(spacing_m)
        n = max(1, int(math.ceil(L / h)))
        d = L * np.arange(0, n + 1) / n
        c, s_ = math.cos(start[2]), math.sin(start[2])
        poses = np.stack([start[0] + d * c, start[1] + d * s_, np.full(n + 1, start[2])], axis=1)
        theta = theta_along_arc(_wrap(start[2] - float(start_zeta_rad)), 0.0, d, p.l_fh_m, p.l_pivot_m)
        zeta = start[2] - theta
        chk = self.checker(self.crop_for(grid, poses[:, :2], 0.0))
        free = chk.vehicle_free(poses[:, 0], poses[:, 1], poses[:, 2], 0.0)
        free &= chk.trailer_free(poses[:, 0], poses[:, 1], poses[:, 2], zeta, 0.0)
        k = int(np.argmin(free)) if not free.all() else len(free)
        if k == 0 or d[k - 1] < 0.3:
            return None
        P, Z = poses[:k], zeta[:k]
        return Path(
            poses=P,
            length_m=float(d[k - 1]),
            spacing_m=h,
            trailer_yaw_rad=Z,
            curvature_1_m=np.zeros(k),
            expansions=0,
            plan_ms=0.0,
            trailer_aware=True,
        )

    def back_off(self, grid: OccupancyGrid, start_pose, start_zeta_rad: float) -> Path | None:
        """A recovery for a rigid-axle trailer with no forward plan (its body inside the margin of what it
        turns round, the hitch near its limit): a reverse arc of up to half a pivot length (``l_p / 2``)
        at one of ``n_steer * 2 - 1`` curvatures in ``[-k, k]`` that keeps the vehicle and the trailer
        free (no margin, as ``straighten``) and |theta| within the start's angle or the reverse limit;
        it ends where theta crosses zero. Of these, the run that ends with the smallest |theta| (then
        the longest), at least 0.3 m; None without one (castor trailers: always None). Backing up
        while steering towards the trailer's side by more than ``sin theta / (l_p + l_fh cos theta)``
        shrinks the hitch angle and moves the trailer back along its own axis, off the corner it swung
        into. Measured (the dolly stopped at a corridor's inner corner, hitch 0.91 rad): 0.5 m of such
        an arc, and the forward search finds its path in 4 expansions (none before)."""
        if not self.can_reverse:
            return None
        start = _pose(start_pose, "start_pose")
        p, h = self.params, self.cfg.path_spacing_m
        theta0 = _wrap(start[2] - float(start_zeta_rad))
        bound = max(abs(theta0), self.theta_max_reverse())
        n = max(1, int(math.ceil(0.5 * p.l_pivot_m / h)))
        chk = self.checker(self.crop_for(grid, start[None, :2], 0.5 * p.l_pivot_m))
        k = self.kappa_max(True)
        best: tuple[float, int, np.ndarray, np.ndarray, float] | None = None
        for kappa in np.linspace(-k, k, 2 * self.cfg.n_steer - 1):
            s = -h * np.arange(n + 1)  # signed arc length: backing up
            yaw = start[2] + kappa * s
            if abs(kappa) > 1e-9:
                x = start[0] + (np.sin(yaw) - math.sin(start[2])) / kappa
                y = start[1] - (np.cos(yaw) - math.cos(start[2])) / kappa
            else:
                x, y = start[0] + s * math.cos(start[2]), start[1] + s * math.sin(start[2])
            th = np.empty(n + 1)
            th[0] = theta0
            for i in range(n):  # RK2 in the signed arc length (the same dtheta/ds as every primitive)
                k1 = dtheta_ds(th[i], kappa, p.l_fh_m, p.l_pivot_m)
                k2 = dtheta_ds(th[i] - h * k1, kappa, p.l_fh_m, p.l_pivot_m)
                th[i + 1] = th[i] - 0.5 * h * (k1 + k2)
            zeta = yaw - th
            ok = chk.vehicle_free(x, y, yaw, 0.0) & chk.trailer_free(x, y, yaw, zeta, 0.0) & (np.abs(th) <= bound)
            m = len(ok) if ok.all() else int(np.argmin(ok))
            cross = np.flatnonzero(np.sign(th[1:m]) != np.sign(theta0))
            m = min(m, int(cross[0]) + 2) if len(cross) else m
            if m < 2 or -s[m - 1] < 0.3:
                continue
            cand = (abs(float(th[m - 1])), -m, np.stack([x[:m], y[:m], yaw[:m]], axis=1), zeta[:m], float(kappa))
            if best is None or cand[:2] < best[:2]:
                best = cand
        if best is None:
            return None
        _, _, poses, zeta, kappa = best
        K = len(poses)
        return Path(
            poses=poses,
            length_m=float(h * (K - 1)),
            spacing_m=h,
            trailer_yaw_rad=zeta,
            curvature_1_m=np.full(K, kappa),
            expansions=0,
            plan_ms=0.0,
            trailer_aware=True,
            direction=-np.ones(K),
        )

    def replan_needed(self, path: Path, grid: OccupancyGrid, from_index: int = 0) -> bool:
        """True when any pose of ``path`` from ``from_index`` on now collides with ``grid`` (vehicle
        circles, and the trailer's along the path when it was planned trailer-aware), using
        ``replan_margin_m``. Checked on a cut of ``grid`` round the path that holds the train
        (``crop_for``): the answer is the whole map's."""
        poses = path.poses[from_index:]
        if len(poses) == 0:
            return False
        m = self.cfg.replan_margin_m
        chk = self.checker(self.crop_for(grid, poses[:, :2], m))  # the same answer as on the whole map
        bad = ~chk.vehicle_free(poses[:, 0], poses[:, 1], poses[:, 2], m)
        if path.trailer_yaw_rad is not None:
            z = path.trailer_yaw_rad[from_index:]
            bad |= ~chk.trailer_free(poses[:, 0], poses[:, 1], poses[:, 2], z, m)
        return bool(bad.any())

    def path_clearance_m(self, path: Path, grid: OccupancyGrid) -> np.ndarray:
        """Per-pose clearance lower bound (m) of the covering circles (vehicle, and trailer if planned
        with it) to ``grid`` beyond their radii."""
        chk = self.checker(grid)
        p = path.poses
        c = chk.vehicle_clearance(p[:, 0], p[:, 1], p[:, 2])
        if path.trailer_yaw_rad is not None:
            c = np.minimum(c, chk.trailer_clearance(p[:, 0], p[:, 1], p[:, 2], path.trailer_yaw_rad))
        return c

    # ---- pieces ---------------------------------------------------------------------------------
    def _no_search(self, why: str) -> _Problem | None:
        """The search need not run: record why; always None (as ``_fail``)."""
        self.last_failure, self.last_expansions = why, 0
        return None

    def _fail(self, why: str, expansions: int = 0) -> Path | None:
        """Record why the search failed; always returns None (so ``return self._fail(...)`` reads naturally)."""
        self.last_failure, self.last_expansions = why, expansions
        return None

    def _poses_free(self, chk: FootprintChecker, poses: np.ndarray, zeta: np.ndarray, trailer: bool) -> bool:
        ok = chk.vehicle_free(poses[:, 0], poses[:, 1], poses[:, 2])
        if trailer:
            ok &= chk.trailer_free(poses[:, 0], poses[:, 1], poses[:, 2], zeta)
        return bool(ok.all())

    def _free_lead_in(self, chk: FootprintChecker, goal: np.ndarray, trailer_aware: bool):
        """The goal's lead-in for the search: ``(lead, pre_goal, straight_m)``.

        The whole ``lead_in_m`` where the vehicle and a straight trailer keep it free (straight_m
        None). Where a straight trailer would not (an obstacle beside the goal line a pivot length
        back), the part the vehicle keeps free: the trailer, arriving swung out to the side the train
        comes from, may well pass, and the path's trailer is checked exactly at the end; straight_m is
        then the part next to the goal a straight trailer keeps free, the lead-in to search with
        again where the exact check fails. (Cut to nothing, as it once was, the lead-in left a long
        trailer no straight run to align on: the dolly arrived 15 deg swung out, 0.6 m off its goal.)
        """
        full = self.lead_in_m()
        lead, pre_goal = self._lead_in(goal, full)
        if not len(lead[0]):
            return lead, pre_goal, None
        poses = lead[0]
        vfree = chk.vehicle_free(poses[:, 0], poses[:, 1], poses[:, 2])
        free = vfree & chk.trailer_free(poses[:, 0], poses[:, 1], poses[:, 2], poses[:, 2]) if trailer_aware else vfree
        if free.all():
            return lead, pre_goal, None
        straight_m = self._free_part_m(free, lead[1])
        lead, pre_goal = self._lead_in(goal, self._free_part_m(vfree, lead[1]))
        return lead, pre_goal, straight_m

    @staticmethod
    def _free_part_m(free: np.ndarray, d: np.ndarray) -> float:
        """Length of the lead-in next to the goal whose poses (distances ``d`` from the pre-goal) are
        all ``free``: from the first free pose after the last blocked one."""
        if free.all():
            return float(d[-1])
        k = int(np.flatnonzero(~free)[-1])  # the blocked pose nearest the goal; the next one is free
        return 0.0 if k + 1 >= len(free) else float(d[-1] - d[k + 1])

    def _lead_in(self, goal: np.ndarray, length_m: float):
        """Straight poses from the pre-goal (excluded) to the goal (included) with their distances
        from the pre-goal, and the pre-goal."""
        c, s = math.cos(goal[2]), math.sin(goal[2])
        pre = np.array([goal[0] - length_m * c, goal[1] - length_m * s, goal[2]])
        n = int(math.ceil(length_m / self.cfg.path_spacing_m - 1e-9))
        if n == 0:
            return (np.zeros((0, 3)), np.zeros(0)), pre
        d = length_m * np.arange(1, n + 1) / n
        return (np.stack([pre[0] + d * c, pre[1] + d * s, np.full(n, goal[2])], axis=1), d), pre

    def _trailer_along(self, poses: np.ndarray, kappas: np.ndarray, arcs: np.ndarray, theta0: float) -> np.ndarray:
        """Hitch angle at each sample of a piecewise-constant-curvature path starting at theta0."""
        th = np.empty(len(poses))
        start, theta, s_base = 0, theta0, 0.0
        while start < len(poses):
            end = start
            while end + 1 < len(poses) and kappas[end + 1] == kappas[start]:
                end += 1
            seg = theta_along_arc(
                theta, float(kappas[start]), arcs[start : end + 1] - s_base, self.params.l_fh_m, self.params.l_pivot_m
            )
            th[start : end + 1] = seg
            theta, s_base, start = float(seg[-1]), float(arcs[end]), end + 1
        return th

    def _check_segment(self, chk, poses, kappas, arcs, theta0, trailer_aware, theta_max, mv=None, t0_s=0.0):
        """(poses, zeta or None) if the forward segment (starting with hitch angle ``theta0``) is free
        and the hitch stays within limits, else None; with ``mv`` also clear of the movers, the
        segment starting at time ``t0_s``."""
        if not chk.vehicle_free(poses[:, 0], poses[:, 1], poses[:, 2]).all():
            return None
        zeta = None
        if trailer_aware:
            th = self._trailer_along(poses, kappas, arcs, theta0)
            if np.any(np.abs(th) > max(theta_max, abs(theta0))):  # recovery: no growth beyond the start
                return None
            zeta = poses[:, 2] - th
            if not chk.trailer_free(poses[:, 0], poses[:, 1], poses[:, 2], zeta).all():
                return None
        if mv is not None and not mv.segment_clear(chk, poses, zeta, t0_s + arcs / mv.v_f, self.cfg.safety_margin_m):
            return None
        return poses, zeta

    def _shot(self, chk, pose, zeta, target, r_shot, trailer_aware, theta_max, mv=None, t0_s=0.0):
        """Analytic expansion: a collision-free Dubins path from ``pose`` to ``target``, or None."""
        res = dubins_path_scalar(pose, target, r_shot)
        if res is None:
            return None
        word, lengths = res
        poses, kappas, arcs = sample_dubins(pose, word, lengths, r_shot, self.cfg.path_spacing_m)
        if len(poses) == 0:
            return np.zeros((0, 3)), (np.zeros(0) if trailer_aware else None), zeta, 0.0
        out = self._check_segment(chk, poses, kappas, arcs, _wrap(pose[2] - zeta), trailer_aware, theta_max, mv, t0_s)
        if out is None:
            return None
        p, z = out
        return p, z, (float(z[-1]) if z is not None else float(p[-1, 2])), float(arcs[-1])

    def _straight_to(self, chk, pose, zeta, target, trailer_aware, theta_max, mv=None, t0_s=0.0):
        """A node already at the pre-goal: close the last few cm with a straight piece (or nothing)."""
        d = math.hypot(target[0] - pose[0], target[1] - pose[1])
        n = int(math.ceil(d / self.cfg.path_spacing_m))
        if n == 0:
            return np.zeros((0, 3)), (np.zeros(0) if trailer_aware else None), zeta, 0.0
        t = np.arange(1, n + 1) / n
        poses = np.stack(
            [
                pose[0] + t * (target[0] - pose[0]),
                pose[1] + t * (target[1] - pose[1]),
                pose[2] + t * _wrap(target[2] - pose[2]),
            ],
            axis=1,
        )
        out = self._check_segment(
            chk, poses, np.zeros(n), t * d, _wrap(pose[2] - zeta), trailer_aware, theta_max, mv, t0_s
        )
        if out is None:
            return None
        p, z = out
        return p, z, (float(z[-1]) if z is not None else float(p[-1, 2])), float(d)

    def _finish(self, pb: _Problem, i: int, tail, parent_, seg, expansions: int, t_tail_s: float) -> Path | None:
        """The path of the winning node ``i``: its chain of segments, the tail, the goal's lead-in."""
        self._loop_done()  # the search found its node; the rest is the path's assembly
        start, zeta0, trailer_aware, chk, prim, mv = pb.start, pb.zeta0, pb.trailer_aware, pb.chk, pb.prim, pb.mv
        chain = []
        while i > 0:
            chain.append(i)
            i = parent_[i]
        chain.reverse()
        poses = [start[None]] + [
            np.stack([seg[j][0][seg[j][4]], seg[j][1][seg[j][4]], seg[j][2][seg[j][4]]], 1) for j in chain
        ]
        zetas: list[np.ndarray] = [np.array([zeta0])] + [seg[j][3][seg[j][4]] for j in chain] if trailer_aware else []
        # direction of the motion that reaches each pose (+1 forward, -1 reverse; the start: that of
        # the first segment)
        dirs = [np.full(len(seg[j][0][seg[j][4]]), prim.signs[seg[j][4]]) for j in chain]
        tail_poses, tail_zeta, zeta_end, tail_len = tail[:4]
        poses.append(tail_poses)
        dirs.append(np.ones(len(tail_poses)))
        if trailer_aware:
            zetas.append(tail_zeta)
        lead_poses, lead_arcs = pb.lead
        if len(lead_poses):
            # the straight lead-in; its trailer is propagated from where the shot left it
            out = self._check_segment(
                chk,
                lead_poses,
                np.zeros(len(lead_poses)),
                lead_arcs,
                _wrap(lead_poses[0, 2] - zeta_end),
                trailer_aware,
                self.theta_max(),
                mv,
                t_tail_s + (tail_len / mv.v_f if mv is not None else 0.0),
            )
            if out is None:
                return self._fail(_LEAD_BLOCKED + " for the trailer (or by a walker)", expansions)
            poses.append(out[0])
            dirs.append(np.ones(len(out[0])))
            if trailer_aware:
                zetas.append(out[1])
        P = np.vstack([p for p in poses if len(p)])
        Z = np.concatenate([z for z in zetas if z is not None and len(z)]) if trailer_aware else None
        D_moves = np.concatenate([d for d in dirs if len(d)]) if any(len(d) for d in dirs) else np.ones(0)
        D = np.concatenate([[D_moves[0] if len(D_moves) else 1.0], D_moves])
        path = _resample(P, Z, self.cfg.path_spacing_m, D)
        plan_ms = (time.perf_counter() - pb.t0) * 1e3
        self.last_expansions = expansions
        return Path(
            poses=path[0],
            length_m=path[1],
            spacing_m=path[2],
            trailer_yaw_rad=path[3],
            curvature_1_m=path[4],
            expansions=expansions,
            plan_ms=plan_ms,
            trailer_aware=trailer_aware,
            direction=path[5],
        )


def _pose(p, name: str) -> np.ndarray:
    a = np.asarray(p, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be three finite numbers (x, y, yaw), got {p!r}")
    return a


def _resample(P: np.ndarray, Z: np.ndarray | None, spacing_m: float, D: np.ndarray | None = None):
    """Uniform arc-length resampling: (poses, length, spacing, zeta, curvature, direction).

    ``D`` (K,): the direction (+1 / -1) of the motion reaching each raw pose (None: all forward);
    arc length counts distance travelled, so a cusp is a pose where the direction flips. Each
    resampled pose takes the direction of the raw segment it lies on; a cusp pose is kept exactly
    (the turning point must be driven to). Curvature is signed per unit of signed arc length
    (``dpsi/ds``, ``ds = v dt``), the steering curvature in either direction."""
    yaw = np.unwrap(P[:, 2])
    D = np.ones(len(P)) if D is None else np.asarray(D, dtype=float)
    ds = np.hypot(np.diff(P[:, 0]), np.diff(P[:, 1]))
    keep = np.concatenate([[True], ds > 1e-9])
    P, yaw, D = P[keep], yaw[keep], D[keep]
    Z = None if Z is None else np.unwrap(Z[keep])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(P[:, 0]), np.diff(P[:, 1])))])
    length = float(s[-1])
    n = max(1, int(math.ceil(length / spacing_m - 1e-9)))
    su = np.linspace(0.0, length, n + 1)
    cusps = np.flatnonzero(D[1:-1] != D[2:]) + 1  # raw poses where the motion reverses
    if len(cusps):  # snap the nearest resampled pose onto each cusp
        j = np.clip(np.rint(s[cusps] / (length / n)).astype(np.int64), 1, n - 1)
        su[j] = s[cusps]
    out = np.stack([np.interp(su, s, P[:, 0]), np.interp(su, s, P[:, 1]), np.interp(su, s, yaw)], axis=1)
    z = None if Z is None else np.interp(su, s, Z)
    h = length / n if n else 0.0
    if len(s) > 1:
        d = D[np.clip(np.searchsorted(s, su, side="left"), 1, len(s) - 1)]
        d[0] = d[1]
    else:
        d = np.ones(len(su))
    length = float(np.sum(np.hypot(np.diff(out[:, 0]), np.diff(out[:, 1]))))  # of the poses returned
    kappa = np.concatenate([[0.0], np.diff(out[:, 2]) / h * d[1:]]) if h > 0 else np.zeros(len(out))
    return out, length, h, z, kappa, d
