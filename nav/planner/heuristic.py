"""Hybrid A* heuristics (Dolgov et al. 2010): the 2D "holonomic with obstacles" cost-to-go, a
Dijkstra over the coarse search lattice on the occupancy grid (scipy.sparse.csgraph), and the
non-holonomic-without-obstacles Dubins length (the vehicle drives forward only)."""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


def coarse_free(clearance_m: np.ndarray, factor: int, min_clearance_m: float) -> np.ndarray:
    """A coarse cell is free if some fine cell in it leaves ``min_clearance_m`` to every obstacle
    (so the smallest covering circle fits somewhere in it): never blocks a passage the search can use."""
    ny, nx = clearance_m.shape
    cy, cx = -(-ny // factor), -(-nx // factor)
    pad = np.zeros((cy * factor, cx * factor), dtype=bool)
    pad[:ny, :nx] = clearance_m >= min_clearance_m
    return np.asarray(pad.reshape(cy, factor, cx, factor).any(axis=(1, 3)))  # (cy, cx)


def holonomic_cost_to_go(
    free: np.ndarray,
    goal_cell: tuple[int, int],
    cell_m: float,
    narrow: np.ndarray | None = None,
    narrow_cost: float = 0.0,
) -> np.ndarray:
    """8-connected shortest distance (m) from every free coarse cell to ``goal_cell`` (iy, ix);
    ``inf`` where blocked or unreachable. ``narrow`` (same shape, bool): cells where the train can
    pass but not turn; a step into or out of one costs ``1 + narrow_cost / 2`` per end that is
    narrow, so the search prefers passages wide enough to turn in (never blocked by it)."""
    ny, nx = free.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, w = [], [], []
    for dy, dx, cost in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0))):
        a = free[: ny - dy, max(-dx, 0) : nx - max(dx, 0)]
        b = free[dy:, max(dx, 0) : nx - max(-dx, 0) if dx < 0 else nx]
        ia = idx[: ny - dy, max(-dx, 0) : nx - max(dx, 0)]
        ib = idx[dy:, max(dx, 0) : nx - max(-dx, 0) if dx < 0 else nx]
        m = a & b
        if dy == 1 and dx != 0:  # no corner cutting between two blocked cells
            side1 = free[: ny - 1, max(dx, 0) : nx - max(-dx, 0) if dx < 0 else nx]
            side2 = free[1:, max(-dx, 0) : nx - max(dx, 0)]
            m &= side1 | side2
        rows.append(ia[m])
        cols.append(ib[m])
        if narrow is not None and narrow_cost > 0.0:
            na = narrow[: ny - dy, max(-dx, 0) : nx - max(dx, 0)][m]
            nb = narrow[dy:, max(dx, 0) : nx - max(-dx, 0) if dx < 0 else nx][m]
            w.append(cost * cell_m * (1.0 + 0.5 * narrow_cost * (na.astype(float) + nb.astype(float))))
        else:
            w.append(np.full(int(m.sum()), cost * cell_m))
    graph = coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(ny * nx, ny * nx)
    ).tocsr()
    gy, gx = goal_cell
    if not (0 <= gy < ny and 0 <= gx < nx) or not free[gy, gx]:
        return np.full((ny, nx), np.inf)
    dist = dijkstra(graph, directed=False, indices=int(idx[gy, gx]))
    out = dist.reshape(ny, nx)
    out[~free] = np.inf
    return out
