"""Vectorised footprint collision checks on a distance transform of the occupancy grid.

A pose is free when every covering circle (twin.geometry) keeps ``radius + margin`` to the nearest
occupied cell, using ``OccupancyGrid.clearance_m`` (an EDT lower bound). Outside the grid is blocked.
"""

from __future__ import annotations

import numpy as np

from nav.perception.grid import OccupancyGrid
from twin.geometry import CircleCover
from twin.params import SystemParams


class FootprintChecker:
    def __init__(
        self, grid: OccupancyGrid, params: SystemParams, vehicle: CircleCover, trailer: CircleCover, margin_m: float
    ) -> None:
        self.grid = grid
        self.params = params
        self.vehicle = vehicle
        self.trailer = trailer
        self.margin_m = margin_m
        # Outside the grid is blocked, so the distance transform must see it too: a circle centred
        # near the edge of a crop would otherwise overlap obstacles just beyond it unseen. The
        # distance to the blocked ring of cells outside is (index + 1) * res from each side.
        ny, nx = grid.occupied.shape
        iy, ix = np.ogrid[:ny, :nx]
        edge = np.minimum(np.minimum(ix + 1, nx - ix), np.minimum(iy + 1, ny - iy)) * grid.resolution_m
        self.clearance = np.minimum(grid.distance_m, edge) - grid.lookup_slack_m  # (ny, nx), lower bound (m)
        padded = np.full((ny + 2, nx + 2), -np.inf)  # a blocked ring: clipped indices land on it
        padded[1:-1, 1:-1] = self.clearance
        self._padded = padded
        self._x0, self._y0 = grid.origin_xy
        self._inv_res = 1.0 / grid.resolution_m
        self._nx, self._ny = nx, ny

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Clearance lower bound (m) at points; ``-inf`` outside the grid."""
        ix = np.floor((x - self._x0) * self._inv_res).astype(np.int64) + 1
        iy = np.floor((y - self._y0) * self._inv_res).astype(np.int64) + 1
        ix = np.minimum(np.maximum(ix, 0), self._nx + 1)  # np.clip's wrapper costs more than this
        iy = np.minimum(np.maximum(iy, 0), self._ny + 1)
        return self._padded[iy, ix]

    def vehicle_clearance(self, x, y, yaw) -> np.ndarray:
        """Smallest (clearance - r_f) over the vehicle circles at poses (...)."""
        off = self.vehicle.offsets_m
        c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
        d = self.lookup(np.asarray(x)[..., None] + off * c, np.asarray(y)[..., None] + off * s)
        return d.min(axis=-1) - self.vehicle.radius_m

    def trailer_clearance(self, x, y, yaw, zeta) -> np.ndarray:
        """Smallest (clearance - r_r) over the trailer circles; x_r = x_f - l_fh e_psi - l_hr e_zeta."""
        p = self.params
        cz, sz = np.cos(zeta), np.sin(zeta)
        xr = np.asarray(x) - p.l_fh_m * np.cos(yaw) - p.l_hr_m * cz
        yr = np.asarray(y) - p.l_fh_m * np.sin(yaw) - p.l_hr_m * sz
        off = self.trailer.offsets_m
        d = self.lookup(xr[..., None] + off * cz[..., None], yr[..., None] + off * sz[..., None])
        return d.min(axis=-1) - self.trailer.radius_m

    # ---- fast path for the search: one pose, all primitives at once ------------------------------
    def _lookup_cells(self, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
        """Clearance at points given in padded-cell units (truncation toward zero is fine: every
        value below 1 lands on the blocked ring at index 0)."""
        ix = np.minimum(np.maximum(fx.astype(np.int64), 0), self._nx + 1)
        iy = np.minimum(np.maximum(fy.astype(np.int64), 0), self._ny + 1)
        return self._padded[iy, ix]

    def primitive_clearance(
        self, x: float, y: float, yaw: float, local_x: np.ndarray, local_y: np.ndarray
    ) -> np.ndarray:
        """Clearance at points given in the frame of pose (x, y, yaw), in metres (any shape)."""
        c, s = np.cos(yaw), np.sin(yaw)
        inv = self._inv_res
        bx = (x - self._x0) * inv + 1.0
        by = (y - self._y0) * inv + 1.0
        fx = bx + (c * inv) * local_x - (s * inv) * local_y
        fy = by + (s * inv) * local_x + (c * inv) * local_y
        return self._lookup_cells(fx, fy)

    def vehicle_free(self, x, y, yaw, margin_m: float | None = None) -> np.ndarray:
        m = self.margin_m if margin_m is None else margin_m
        return self.vehicle_clearance(x, y, yaw) >= m

    def trailer_free(self, x, y, yaw, zeta, margin_m: float | None = None) -> np.ndarray:
        m = self.margin_m if margin_m is None else margin_m
        return self.trailer_clearance(x, y, yaw, zeta) >= m
