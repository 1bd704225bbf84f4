"""Shared 2D geometry of the vehicle-trailer system for nav (paper Sec. III, Fig. 2).

One source for every footprint number that perception, the planner and the MPC use: poses of the
hitch and the trailer from the state, the covering circles of the vehicle and trailer footprints
(paper eq. 9-10: ``x^{fc,i}``, ``x^{rc,j}``, radii ``r^f``, ``r^r``), rectangle corners and
point-in-footprint tests. Everything is read from ``twin.params.SystemParams``; nothing is re-typed.

Conventions (docs/architecture.md, paper Sec. III): ``e(a) = [cos a, sin a]``; hitch
``x_h = x_f - l_fh e_psi``; trailer point ``x_r = x_h - l_hr e_zeta``. The vehicle footprint spans
``[-vehicle_rear_overhang_m, vehicle_length_m - vehicle_rear_overhang_m]`` along ``e_psi`` from the
rear axle; the trailer footprint is centred at ``x_r`` and aligned with ``zeta``.

All functions take a single state ``(5,)`` or a batch ``(..., 5)`` and broadcast. numpy only: the MPC
writes the same formulas in CasADi from the offsets returned here (keep these offsets the single
source).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from twin.params import SystemParams
from twin.state import IOMEGA, IPSI, IX, IY, IZETA, STATE_DIM

# Default circle counts: enough that each circle's radius stays close to the half-width
# (a 2:1 rectangle covered by 2 circles has r = 0.71 * width instead of 1.12 * width with one).
DEFAULT_VEHICLE_CIRCLES = 3
DEFAULT_TRAILER_CIRCLES = 2


class CircleCover(NamedTuple):
    """Equal circles covering a rectangle: centres at ``offsets_m`` along the body axis, one radius.

    Unpacks as ``offsets_m, radius_m = vehicle_circles(params)``.
    """

    offsets_m: np.ndarray  # (n,) along the body's heading from its reference point
    radius_m: float


def heading(angle_rad) -> np.ndarray:
    """``e(a) = [cos a, sin a]``, shape ``(..., 2)``."""
    a = np.asarray(angle_rad, dtype=float)
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _xy(state) -> np.ndarray:
    s = np.asarray(state, dtype=float)
    return np.stack([s[..., IX], s[..., IY]], axis=-1)


def hitch_xy(state, params: SystemParams) -> np.ndarray:
    """Hitch point ``x_h = x_f - l_fh e_psi`` (paper Sec. III), shape ``(..., 2)``."""
    s = np.asarray(state, dtype=float)
    return _xy(s) - params.l_fh_m * heading(s[..., IPSI])


def trailer_xy(state, params: SystemParams) -> np.ndarray:
    """Trailer point (footprint centre) ``x_r = x_h - l_hr e_zeta`` (paper Sec. III), ``(..., 2)``."""
    s = np.asarray(state, dtype=float)
    return hitch_xy(s, params) - params.l_hr_m * heading(s[..., IZETA])


def trailer_pose(state, params: SystemParams) -> np.ndarray:
    """Trailer pose ``[x_r, y_r, zeta]``, shape ``(..., 3)``."""
    s = np.asarray(state, dtype=float)
    xr = trailer_xy(s, params)
    return np.concatenate([xr, s[..., IZETA][..., None]], axis=-1)


def hitch_to_rear_axle_m(params: SystemParams) -> float:
    """Distance trailer point -> rear axle when the hitch is straight: ``l_hr + l_fh``."""
    return params.l_hr_m + params.l_fh_m


def vehicle_pose_from_trailer_pose(trailer_pose_xyyaw, params: SystemParams) -> np.ndarray:
    """Rear-axle pose with the vehicle straight ahead of a trailer pose ``(x_r, y_r, yaw)``.

    ``x_f = x_r + (l_hr + l_fh) e_yaw`` with ``psi = zeta = yaw`` (theta = 0). Used to turn a
    scenario goal (given for the trailer centre) into a vehicle goal for the planner.
    """
    p = np.asarray(trailer_pose_xyyaw, dtype=float)
    xy = p[..., :2] + hitch_to_rear_axle_m(params) * heading(p[..., 2])
    return np.concatenate([xy, p[..., 2:3]], axis=-1)


def trailer_pose_from_vehicle_pose(vehicle_pose_xyyaw, params: SystemParams) -> np.ndarray:
    """Inverse of ``vehicle_pose_from_trailer_pose`` (trailer straight behind)."""
    p = np.asarray(vehicle_pose_xyyaw, dtype=float)
    xy = p[..., :2] - hitch_to_rear_axle_m(params) * heading(p[..., 2])
    return np.concatenate([xy, p[..., 2:3]], axis=-1)


def state_from_vehicle_pose(vehicle_pose_xyyaw, zeta_rad: float | None = None) -> np.ndarray:
    """A full state ``(5,)`` from a rear-axle pose (trailer straight behind unless ``zeta_rad``)."""
    p = np.asarray(vehicle_pose_xyyaw, dtype=float)
    s = np.zeros(p.shape[:-1] + (STATE_DIM,))
    s[..., IX], s[..., IY], s[..., IPSI] = p[..., 0], p[..., 1], p[..., 2]
    s[..., IZETA] = p[..., 2] if zeta_rad is None else zeta_rad
    s[..., IOMEGA] = 0.0
    return s


def cover_rectangle(length_m: float, width_m: float, n: int, centre_offset_m: float = 0.0) -> CircleCover:
    """``n`` equal circles covering a ``length_m x width_m`` rectangle centred at ``centre_offset_m``.

    The rectangle is cut into ``n`` equal slices along its length; each circle circumscribes one
    slice, so the union covers the rectangle exactly at the corners:
    ``r = sqrt((L / 2n)^2 + (W / 2)^2)``.
    """
    if n < 1:
        raise ValueError(f"circle count must be >= 1, got {n}")
    if length_m <= 0.0 or width_m <= 0.0:
        raise ValueError(f"footprint must have positive size, got {length_m} x {width_m} m")
    half_slice_m = 0.5 * length_m / n
    offsets = centre_offset_m - 0.5 * length_m + half_slice_m * (2.0 * np.arange(n) + 1.0)
    radius = math.hypot(half_slice_m, 0.5 * width_m)
    return CircleCover(offsets_m=offsets, radius_m=radius)


def vehicle_centre_offset_m(params: SystemParams) -> float:
    """Footprint centre along ``e_psi`` from the rear axle."""
    return 0.5 * params.vehicle_length_m - params.vehicle_rear_overhang_m


def vehicle_box_centre(state, params: SystemParams) -> np.ndarray:
    """Centre of the vehicle's footprint box, shape ``(..., 2)``."""
    s = np.asarray(state, dtype=float)
    return _xy(s) + vehicle_centre_offset_m(params) * heading(s[..., IPSI])


def vehicle_circles(params: SystemParams, n: int = DEFAULT_VEHICLE_CIRCLES) -> CircleCover:
    """Circles ``x^{fc,i} = x_f + offsets_m[i] e_psi`` with radius ``r^f`` covering the vehicle."""
    return cover_rectangle(params.vehicle_length_m, params.vehicle_width_m, n, vehicle_centre_offset_m(params))


def trailer_circles(params: SystemParams, n: int = DEFAULT_TRAILER_CIRCLES) -> CircleCover:
    """Circles ``x^{rc,j} = x_r + offsets_m[j] e_zeta`` with radius ``r^r`` covering the trailer."""
    return cover_rectangle(params.trailer_length_m, params.trailer_width_m, n, 0.0)


def circle_centres(
    state,
    params: SystemParams,
    n_vehicle: int = DEFAULT_VEHICLE_CIRCLES,
    n_trailer: int = DEFAULT_TRAILER_CIRCLES,
) -> tuple[np.ndarray, float, np.ndarray, float]:
    """Centres and radii of the covering circles at a state (paper eq. 9-10).

    Returns ``(vehicle_centres (..., n_vehicle, 2), r_f, trailer_centres (..., n_trailer, 2), r_r)``.
    """
    s = np.asarray(state, dtype=float)
    vc = vehicle_circles(params, n_vehicle)
    tc = trailer_circles(params, n_trailer)
    e_psi = heading(s[..., IPSI])[..., None, :]
    e_zeta = heading(s[..., IZETA])[..., None, :]
    v_centres = _xy(s)[..., None, :] + vc.offsets_m[:, None] * e_psi
    t_centres = trailer_xy(s, params)[..., None, :] + tc.offsets_m[:, None] * e_zeta
    return v_centres, vc.radius_m, t_centres, tc.radius_m


def rectangle_corners(centre_xy, yaw_rad, length_m: float, width_m: float) -> np.ndarray:
    """Corners ``(..., 4, 2)`` of a rectangle (counter-clockwise from rear-right)."""
    c = np.asarray(centre_xy, dtype=float)
    e = heading(yaw_rad)
    n = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    hl, hw = 0.5 * length_m, 0.5 * width_m
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return c[..., None, :] + signs[:, 0:1] * hl * e[..., None, :] + signs[:, 1:2] * hw * n[..., None, :]


def vehicle_footprint(state, params: SystemParams) -> np.ndarray:
    """Vehicle footprint corners ``(..., 4, 2)``."""
    s = np.asarray(state, dtype=float)
    return rectangle_corners(
        vehicle_box_centre(s, params), s[..., IPSI], params.vehicle_length_m, params.vehicle_width_m
    )


def trailer_footprint(state, params: SystemParams) -> np.ndarray:
    """Trailer footprint corners ``(..., 4, 2)``."""
    s = np.asarray(state, dtype=float)
    return rectangle_corners(trailer_xy(s, params), s[..., IZETA], params.trailer_length_m, params.trailer_width_m)


def points_in_rectangle(
    points_xy, centre_xy, yaw_rad: float, length_m: float, width_m: float, margin_m: float = 0.0
) -> np.ndarray:
    """Boolean mask ``(P,)``: which points lie inside the rectangle grown by ``margin_m`` per side."""
    p = np.asarray(points_xy, dtype=float).reshape(-1, 2) - np.asarray(centre_xy, dtype=float)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    along = p[:, 0] * c + p[:, 1] * s
    across = -p[:, 0] * s + p[:, 1] * c
    return (np.abs(along) <= 0.5 * length_m + margin_m) & (np.abs(across) <= 0.5 * width_m + margin_m)


def points_in_system(points_xy, state, params: SystemParams, margin_m: float = 0.0) -> np.ndarray:
    """Mask ``(P,)`` of points inside the vehicle or trailer footprint (grown by ``margin_m``),
    or within ``margin_m`` of the tow bar (hitch -> trailer front)."""
    s = np.asarray(state, dtype=float)
    psi, zeta = float(s[IPSI]), float(s[IZETA])
    v_centre = _xy(s) + vehicle_centre_offset_m(params) * heading(psi)
    inside = points_in_rectangle(points_xy, v_centre, psi, params.vehicle_length_m, params.vehicle_width_m, margin_m)
    inside |= points_in_rectangle(
        points_xy, trailer_xy(s, params), zeta, params.trailer_length_m, params.trailer_width_m, margin_m
    )
    # Tow bar: a thin rectangle from the hitch to the trailer point.
    h = hitch_xy(s, params)
    bar_centre = h - 0.5 * params.l_hr_m * heading(zeta)
    inside |= points_in_rectangle(points_xy, bar_centre, zeta, params.l_hr_m, 0.0, margin_m)
    return inside


def kinematic_yaw_rate(v_m_s: float, delta_rad: float, params: SystemParams) -> float:
    """Vehicle yaw rate of the Ackermann (bicycle) model, psi_dot = v tan(delta) / L (eq. 1)."""
    return float(v_m_s) * math.tan(float(delta_rad)) / params.wheelbase_m
