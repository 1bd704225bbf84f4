"""Hybrid A* benchmark: a 50 m course on a 50 m x 20 m grid at 0.1 m with obstacles
(``make bench`` key ``hybrid_astar_ms``)."""

from __future__ import annotations

import time

import numpy as np
from scipy import ndimage

from nav.perception.grid import OccupancyGrid
from nav.planner.config import PlannerConfig
from nav.planner.hybrid_astar import HybridAStar
from nav.planner.lattice import lattice_for
from nav.planner.path import trailer_goal_to_vehicle_goal
from twin.geometry import trailer_circles, vehicle_circles
from twin.params import SystemParams


def bench_course(seed: int, resolution_m: float = 0.1) -> tuple[OccupancyGrid, np.ndarray, np.ndarray]:
    """A walled 50 m x 20 m arena with a slalom of posts, a few boxes and random clutter; start at the
    left, trailer goal at the right. Obstacles keep a 3 m wide lane open somewhere at every x."""
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid.empty((0.0, 0.0), (50.0, 20.0), resolution_m).with_border()
    circles, boxes = [], []
    for k, x in enumerate(np.arange(8.0, 44.0, 6.0)):  # slalom: alternate blocked halves
        y_gap = 14.0 if k % 2 == 0 else 6.0
        for y in np.arange(1.0, 19.5, 1.0):
            if abs(y - y_gap) > 2.5:
                circles.append((x + rng.uniform(-0.3, 0.3), y, rng.uniform(0.25, 0.45)))
    for _ in range(6):
        boxes.append(
            (
                rng.uniform(10, 42),
                rng.uniform(3, 17),
                rng.uniform(-np.pi, np.pi),
                rng.uniform(0.5, 1.5),
                rng.uniform(0.4, 1.0),
            )
        )
    grid = grid.with_circles(np.array(circles))
    # clutter must not close the slalom gaps: keep boxes away from them
    ok = []
    for b in boxes:
        k = int(round((b[0] - 8.0) / 6.0))
        y_gap = 14.0 if k % 2 == 0 else 6.0
        if abs(b[0] - (8.0 + 6.0 * k)) > 1.5 or abs(b[1] - y_gap) > 3.5:
            ok.append(b)
    if ok:
        grid = grid.with_boxes(np.array(ok))
    start = np.array([2.5, 10.0, 0.0])
    goal = np.array([47.0, 10.0, 0.0])  # trailer centre
    return grid, start, goal


def run_planner_bench() -> dict:
    """``make bench``'s planner section: the slalom courses (``run_astar_bench``) and the random-box
    maps (``run_map_bench``) in one record."""
    return {**run_astar_bench(), **run_map_bench()}


def run_astar_bench(
    params: SystemParams | None = None,
    cfg: PlannerConfig = PlannerConfig(),
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4),
    repeats: int = 3,
) -> dict:
    """Median (and p90, max) plan time in ms over the courses; one warm-up plan first. Each timed
    plan makes its map's set-up afresh (``HybridAStar.forget_maps``)."""
    if params is None:
        from twin.params import system_params  # type: ignore[attr-defined]

        params = system_params("platform_trolley")
    planner = HybridAStar(params, cfg)
    times, ok, lengths, expansions = [], 0, [], []
    courses = [bench_course(s) for s in seeds]
    g0, s0, t0 = courses[0]
    planner.plan(g0, s0, trailer_goal_to_vehicle_goal(t0, params))  # warm-up (tables, imports)
    for grid, start, tgoal in courses:
        goal = trailer_goal_to_vehicle_goal(tgoal, params)
        for _ in range(repeats):
            planner.forget_maps()  # a first plan on its map, not a replan that reuses its set-up
            t = time.perf_counter()
            path = planner.plan(grid, start, goal)
            times.append((time.perf_counter() - t) * 1e3)
        if path is not None:
            ok += 1
            lengths.append(path.length_m)
            expansions.append(path.expansions)
    return {
        "median": float(np.median(times)),
        "p90": float(np.percentile(times, 90)),
        "max": float(np.max(times)),
        "courses": len(courses),
        "solved": ok,
        "path_length_m": float(np.median(lengths)) if lengths else float("nan"),
        "expansions": int(np.median(expansions)) if expansions else 0,
    }


# ---- random-box maps: map size in cells at 0.1 m, box cover, 30 m start-goal ---------------------
MAPS: tuple[tuple[int, float], ...] = ((384, 0.07), (384, 0.17), (587, 0.07), (587, 0.17))
MAP_RESOLUTION_M = 0.1
START_GOAL_M = 30.0
KEEP_CLEAR_M = 3.0  # no box centre this close to the start's or the goal's train (they must be free)


def box_map(
    cells: int, cover: float, seed: int, params: SystemParams, resolution_m: float = MAP_RESOLUTION_M
) -> tuple[OccupancyGrid, np.ndarray, np.ndarray]:
    """A walled square of ``cells`` x ``cells`` at ``resolution_m`` covered to ``cover`` (fraction of
    cells) by random boxes (0.4-2.0 m sides, any yaw); start (rear axle) and trailer goal 30 m apart
    through the centre in a random direction, both facing along it, their trains kept clear.

    Only solvable maps are returned (``passable``, a check that runs no planner): a layout that
    fails it is drawn again from ``(seed, attempt)``; the first attempt is ``default_rng(seed)``."""
    return box_map_drawn(cells, cover, seed, params, resolution_m)[:3]


def box_map_drawn(
    cells: int, cover: float, seed: int, params: SystemParams, resolution_m: float = MAP_RESOLUTION_M
) -> tuple[OccupancyGrid, np.ndarray, np.ndarray, int]:
    """``box_map`` and the attempt that passed (0: the first draw)."""
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(seed if attempt == 0 else (seed, attempt))
        grid, start, tgoal = _draw_box_map(cells, cover, rng, params, resolution_m)
        if passable(grid, start, trailer_goal_to_vehicle_goal(tgoal, params), params):
            return grid, start, tgoal, attempt
    raise ValueError(
        f"box_map: no passable layout in {MAX_ATTEMPTS} draws for {cells} cells at {cover:.0%} cover (seed {seed})"
    )


MAX_ATTEMPTS = 50


def passable(grid: OccupancyGrid, start, goal, params: SystemParams, cfg: PlannerConfig = PlannerConfig()) -> bool:
    """Whether the train can pass from the rear-axle pose ``start`` to ``goal``, by a flood fill that
    runs no planner: an 8-connected path of cells whose distance to the nearest obstacle (the grid's
    Euclidean distance transform) leaves the widest covering circle, the safety margin and half the
    off-tracking of the tightest steady turn within the hitch limit (nav.planner.lattice
    ``turn_margin_m``: the band a turning train sweeps beyond the vehicle). A map that fails it has
    no passage wide enough to turn the train through, for any planner."""
    lat = lattice_for(params, cfg)
    r_body = max(
        vehicle_circles(params, cfg.n_vehicle_circles).radius_m, trailer_circles(params, cfg.n_trailer_circles).radius_m
    )
    free = grid.distance_m >= r_body + cfg.safety_margin_m + lat.turn_margin_m
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    ny, nx = free.shape

    def label_at(p) -> int:
        ix = int((p[0] - grid.origin_xy[0]) // grid.resolution_m)
        iy = int((p[1] - grid.origin_xy[1]) // grid.resolution_m)
        return int(labels[iy, ix]) if 0 <= ix < nx and 0 <= iy < ny else 0

    a = label_at(start)
    return a != 0 and a == label_at(goal)


def _draw_box_map(
    cells: int, cover: float, rng: np.random.Generator, params: SystemParams, resolution_m: float
) -> tuple[OccupancyGrid, np.ndarray, np.ndarray]:
    side = cells * resolution_m
    grid = OccupancyGrid.empty((0.0, 0.0), (side, side), resolution_m).with_border()
    u = rng.uniform(-np.pi, np.pi)
    e = np.array([np.cos(u), np.sin(u)])
    centre = np.full(2, 0.5 * side)
    start = np.array([*(centre - 0.5 * START_GOAL_M * e), u])
    tgoal = np.array([*(centre + 0.5 * START_GOAL_M * e), u])
    back = params.l_fh_m + params.l_hr_m  # the rear axle to the trailer centre
    keep = [start[:2], start[:2] - back * e, tgoal[:2], tgoal[:2] + back * e]
    occ = grid.occupied
    boxes: list[tuple[float, ...]] = []
    while occ.mean() < cover:
        b = (rng.uniform(0, side), rng.uniform(0, side), rng.uniform(-np.pi, np.pi), *rng.uniform(0.4, 2.0, 2))
        if min(float(np.hypot(b[0] - k[0], b[1] - k[1])) for k in keep) < KEEP_CLEAR_M:
            continue
        boxes.append(b)
        if len(boxes) % 16 == 0:
            occ = grid.with_boxes(np.array(boxes)).occupied
    return grid.with_boxes(np.array(boxes)), start, tgoal


def run_map_bench(
    params: SystemParams | None = None,
    cfg: PlannerConfig = PlannerConfig(),
    maps: tuple[tuple[int, float], ...] = MAPS,
    seeds: int = 20,
    baseline_seeds: int = 5,
) -> dict:
    """Per map: median / p90 plan time (ms) and solved count over ``seeds`` random-box maps with the
    planner's search core (nav.planner.native, as TRAILER_TWIN_PLANNER says); the pure-Python search
    on the first ``baseline_seeds`` of each for the cost per expansion before and after (search-loop
    time / expansions, same problems, same process) and whether the paths are the same."""
    if params is None:
        from twin.params import system_params  # type: ignore[attr-defined]

        params = system_params("platform_trolley")
    fast, slow = HybridAStar(params, cfg), HybridAStar(params, cfg)
    slow.core = "python"
    out: dict = {"maps": {}}
    loop = {"core": [0.0, 0], "python": [0.0, 0]}  # [search-loop seconds, expansions] on the baseline problems
    same = compared = 0
    warm = box_map(maps[0][0], maps[0][1], 0, params)
    fast.plan(warm[0], warm[1], trailer_goal_to_vehicle_goal(warm[2], params))  # build / load the core, tables
    for cells, cover in maps:
        times, solved, expansions, redrawn = [], 0, [], 0
        for seed in range(seeds):
            grid, start, tgoal, attempt = box_map_drawn(cells, cover, seed, params)
            redrawn += attempt > 0
            goal = trailer_goal_to_vehicle_goal(tgoal, params)
            t = time.perf_counter()
            path = fast.plan(grid, start, goal)
            times.append((time.perf_counter() - t) * 1e3)
            solved += path is not None
            expansions.append(fast.last_expansions)
            if seed < baseline_seeds:
                loop["core"][0] += fast.last_search_s
                loop["core"][1] += fast.last_expansions
                ref = slow.plan(grid, start, goal, wall_budget_s=np.inf)
                loop["python"][0] += slow.last_search_s
                loop["python"][1] += slow.last_expansions
                compared += 1
                same += (ref is None and path is None) or (
                    ref is not None and path is not None and np.array_equal(ref.poses, path.poses)
                )
        out["maps"][f"{cells}_{round(100 * cover)}pct"] = {
            "median": float(np.median(times)),
            "p90": float(np.percentile(times, 90)),
            "solved": solved,
            "seeds": seeds,
            "expansions_median": float(np.median(expansions)),
            "redrawn": redrawn,  # layouts drawn again: no passage wide enough (passable)
        }
    us = {k: 1e6 * s / max(n, 1) for k, (s, n) in loop.items()}
    out["expansion_us"] = us
    out["expansion_speedup"] = us["python"] / us["core"] if us["core"] > 0 else float("nan")
    out["same_path_as_python"] = f"{same}/{compared}"
    out["core"] = "c" if fast.last_core == "c" else "python"
    return out
