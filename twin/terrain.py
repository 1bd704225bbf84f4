"""Bumpy terrain: brick-paver heightfield with a manhole-sized dip, generated from a seed.

The heightfield's extent and resolution are structural (assets/mjcf/scenes/bumpy.xml); the
elevations are parametric and written into the compiled model here.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin import names as tn

PAVER_LENGTH_M = 0.40  # along x; running bond (every other row shifted by half a paver)
PAVER_WIDTH_M = 0.20
PAVER_RAISE_MAX_M = 0.008  # uneven pavers: each raised by U(0, 8 mm)
JOINT_DEPTH_M = 0.003  # joints between pavers sit 3 mm below nominal
EDGE_SMOOTH_CELLS = 1  # worn, chamfered paver edges: box filter of (2k+1)^2 cells before the dips
MANHOLE_RADIUS_M = 0.30
MANHOLE_DEPTH_M = 0.025
MANHOLE_CENTRES_M = ((4.0, 0.0), (12.0, -1.0), (20.0, 1.5))


def terrain_height_grid(m: mujoco.MjModel, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World x (ncol,), y (nrow,) and surface height z (nrow, ncol) in metres."""
    h = m.hfield(tn.HFIELD)
    nrow, ncol = int(h.nrow[0]), int(h.ncol[0])
    rx, ry = h.size[0], h.size[1]
    g = m.geom(tn.GROUND_GEOM)
    cx, cy = g.pos[0], g.pos[1]
    x = cx + np.linspace(-rx, rx, ncol)
    y = cy + np.linspace(-ry, ry, nrow)
    X, Y = np.meshgrid(x, y)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7E77A1]))
    row = np.floor((Y - y[0]) / PAVER_WIDTH_M).astype(int)
    shift = (row % 2) * 0.5 * PAVER_LENGTH_M
    col = np.floor((X - x[0] + shift) / PAVER_LENGTH_M).astype(int)
    raises = rng.uniform(0.0, PAVER_RAISE_MAX_M, size=(row.max() + 1, col.max() + 1))
    z = raises[row, col]
    # joints: the cells at each paver's edge
    cell_x = x[1] - x[0]
    fx = np.mod(X - x[0] + shift, PAVER_LENGTH_M)
    fy = np.mod(Y - y[0], PAVER_WIDTH_M)
    joint = (fx < 0.5 * cell_x) | (fy < 0.5 * cell_x)
    z = np.where(joint, -JOINT_DEPTH_M, z)
    z = _box_filter(z, EDGE_SMOOTH_CELLS)
    for mx, my in MANHOLE_CENTRES_M:
        inside = (X - mx) ** 2 + (Y - my) ** 2 <= MANHOLE_RADIUS_M**2
        z = np.where(inside, -MANHOLE_DEPTH_M, z)
    return x, y, z


def _box_filter(z: np.ndarray, k: int) -> np.ndarray:
    if k <= 0:
        return z
    p = np.pad(z, k, mode="edge")
    c = np.cumsum(np.cumsum(p, axis=0), axis=1)
    c = np.pad(c, ((1, 0), (1, 0)))
    w = 2 * k + 1
    s = c[w:, w:] - c[:-w, w:] - c[w:, :-w] + c[:-w, :-w]
    return s / (w * w)


def write_bumpy_terrain(m: mujoco.MjModel, seed: int) -> None:
    h = m.hfield(tn.HFIELD)
    _, _, z = terrain_height_grid(m, seed)
    z0 = m.geom(tn.GROUND_GEOM).pos[2]
    top = h.size[2]
    data = np.clip((z - z0) / top, 0.0, 1.0)  # row 0 is y = -size_y (MuJoCo convention)
    adr = int(m.hfield_adr[h.id])
    m.hfield_data[adr : adr + data.size] = data.ravel().astype(np.float32)
