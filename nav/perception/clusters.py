"""Points -> DBSCAN clusters -> enclosing circles (paper Sec. III(a) and the obstacle circles
``x^{obs,k}, r^{obs}`` of eq. 9-10)."""

from __future__ import annotations

import math

import numpy as np
from sklearn.cluster import DBSCAN


def cluster_points(points_xy: np.ndarray, eps_m: float, min_samples: int) -> np.ndarray:
    """DBSCAN labels ``(P,)`` (-1 = noise)."""
    if len(points_xy) == 0:
        return np.zeros(0, dtype=int)
    # brute force is the fastest neighbour search for the few hundred points of one 2D scan
    algorithm = "brute" if len(points_xy) <= 1500 else "ball_tree"
    return DBSCAN(eps=eps_m, min_samples=min_samples, algorithm=algorithm).fit_predict(points_xy)


def _enclosing_circle(points_xy: np.ndarray) -> tuple[float, float, float]:
    """A small circle enclosing the points: centre at the middle of their bounding box in the
    principal-axis frame, radius the largest distance to it (within ~4% of the minimum one for the
    arcs and segments a LiDAR sees)."""
    if len(points_xy) == 1:
        return float(points_xy[0, 0]), float(points_xy[0, 1]), 0.0
    mean = points_xy.mean(axis=0)
    axes = _principal_axes(points_xy - mean)
    local = (points_xy - mean) @ axes
    mid = 0.5 * (local.min(axis=0) + local.max(axis=0))
    centre = mean + axes @ mid
    r = float(np.sqrt(np.max(np.sum((points_xy - centre) ** 2, axis=1))))
    return float(centre[0]), float(centre[1]), r


def _principal_axes(centred: np.ndarray) -> np.ndarray:
    """Columns: major and minor axis of a 2D point set."""
    cov = centred.T @ centred
    w, v = np.linalg.eigh(cov)
    return v[:, ::-1]


def cluster_circles(points_xy: np.ndarray, max_radius_m: float, margin_m: float) -> np.ndarray:
    """Circles ``(C, 3) [x, y, r]`` enclosing one cluster's points (``r`` includes ``margin_m``).

    A cluster longer than ``2 max_radius_m`` along its major axis (a wall, a row of boxes) is cut
    into equal slices along that axis, one circle per slice, so a wall becomes a chain of circles
    instead of one huge disc over free space."""
    p = np.asarray(points_xy, dtype=float)
    if len(p) < 2:
        x, y, r = _enclosing_circle(p)
        return np.array([[x, y, r + margin_m]])
    mean = p.mean(axis=0)
    major = _principal_axes(p - mean)[:, 0]
    t = (p - mean) @ major
    span = float(t.max() - t.min())
    n = max(1, int(math.ceil(span / (2.0 * max_radius_m) - 1e-9)))
    if n == 1:
        x, y, r = _enclosing_circle(p)
        return np.array([[x, y, r + margin_m]])
    edges = np.linspace(t.min(), t.max(), n + 1)
    slot = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n - 1)
    out = []
    for k in range(n):
        sel = p[slot == k]
        if len(sel):
            x, y, r = _enclosing_circle(sel)
            out.append((x, y, r + margin_m))
    return np.array(out)
