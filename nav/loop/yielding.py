"""Yielding to walkers that cross the path (path-velocity decomposition, Kant and Zucker 1986).

The MPC sees each moving obstacle's predicted position per stage, but its reference still advances
at cruise speed, so on its own it prefers swerving (a lateral error) to waiting (a growing lag),
and a swerve towards where the walker is going puts the trailer in its way. This module decides,
each tick, whether the train should *wait* for a crossing walker: it finds the stretch of the path
the walker will come within reach of (its constant-velocity prediction over ``horizon_s``), and
compares when the walker occupies that stretch with when the train (front of the vehicle to the
rear of the trailer, along the path) would occupy it at cruise speed. If the two overlap (with a
time margin), the reference is capped short of the stretch: the MPC brakes and waits, then goes
once the walker has passed. Walkers moving along the path (head-on, overtaking) are left to the
MPC's avoidance and to replanning; waiting for them would not help.

The same holds on a reverse segment (a rigid-axle trailer backing up): the path's arc length then
runs the way the train moves, the trailer leads (``train_extent_m(params, -1)``) and the speed is
the reverse segment's.
"""

from __future__ import annotations

import math

import numpy as np


def train_extent_m(params, direction: int = 1) -> tuple[float, float, float]:
    """(ahead, behind, half_width) along the direction of travel: forward (``direction`` 1) the front
    bumper ahead of the rear axle and the trailer rear behind it (trailer straight); backing up (-1)
    the trailer leads, so the two swap. Half width of the wider body (m). From SystemParams."""
    front = float(params.vehicle_length_m - params.vehicle_rear_overhang_m)
    rear = float(params.l_fh_m + params.l_hr_m + 0.5 * params.trailer_length_m)
    half = 0.5 * max(float(params.vehicle_width_m), float(params.trailer_width_m))
    return (front, rear, half) if direction >= 0 else (rear, front, half)


def yield_stop_m(
    tracker, s0_m: float, movers: np.ndarray, extent: tuple[float, float, float], cruise_m_s: float, cfg
) -> float | None:
    """Arc length the reference must not pass (None: no need to wait).

    ``movers`` (K, 5) ``[x, y, r, vx, vy]`` of the moving obstacles; ``cfg`` a LoopConfig (yield_*)."""
    mv = np.asarray(movers, dtype=float).reshape(-1, 5)
    if len(mv) == 0 or tracker is None or cruise_m_s <= 0.0:
        return None
    ahead, behind, half = extent
    dt = 0.1
    t = np.arange(0.0, cfg.yield_horizon_s + 1e-9, dt)
    s_lo = s0_m + ahead
    s_hi = min(tracker.length_m, s0_m + ahead + cruise_m_s * cfg.yield_horizon_s)
    if s_hi <= s_lo:
        return None
    s = np.arange(s0_m - behind, s_hi + 1e-9, 0.2)
    path = tracker.pose_at(s)
    heading = np.stack([np.cos(path[:, 2]), np.sin(path[:, 2])], axis=1)
    stop = None
    for x, y, r, vx, vy in mv:
        speed = math.hypot(vx, vy)
        if speed <= 0.0:
            continue
        w = np.array([x, y])[None, :] + np.array([vx, vy])[None, :] * t[:, None]  # (T, 2)
        d = np.linalg.norm(path[:, None, :2] - w[None, :, :], axis=-1)  # (S, T)
        reach = d <= r + half + cfg.yield_margin_m
        hit = reach.any(axis=1)
        if not hit.any():
            continue
        j = np.flatnonzero(hit)
        # a walker moving along the path (head-on, overtaking): not a crossing, do not wait
        cos = abs(float(heading[j[0]] @ np.array([vx, vy]) / speed))
        if cos > cfg.yield_crossing_cos:
            continue
        sz0, sz1 = float(s[j[0]]), float(s[j[-1]])
        if sz0 <= s_lo:  # already beside the train (or under its front): keep going, clear the way
            continue
        tt = np.where(reach[j], t[None, :], np.nan)
        t_w_in, t_w_out = float(np.nanmin(tt)), float(np.nanmax(tt))
        v = max(cruise_m_s, 1e-3)
        t_enter = (sz0 - s_lo) / v
        t_leave = (sz1 + behind - s0_m) / v
        m = cfg.yield_time_margin_s
        if t_enter - m <= t_w_out and t_w_in <= t_leave + m:
            cap = max(s0_m, sz0 - ahead - cfg.yield_stop_margin_m)
            stop = cap if stop is None else min(stop, cap)
    return stop
