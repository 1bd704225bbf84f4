"""Scripted drives for the experiments: the open-loop 90 deg turn course (generalization) and the
figure-8 trailer reference (tracking). Geometry (wheelbase, steering limits) comes from
``twin.params.SystemParams``; nothing is re-typed here."""

from __future__ import annotations

import numpy as np

from twin.config import FrictionPatch
from twin.params import SystemParams
from twin.state import IDELTA, INPUT_DIM, IV

from .config import FigureEight, TurnCourse

# Steering is ramped no faster than this (or the vehicle's own limit, if lower): a human driver's
# hand-wheel rate, and slow enough that the servo tracks the command.
_STEER_RAMP_RAD_S = 0.6
_ACCEL_M_S2 = 0.5  # speed ramp at the start and in the slowed turns


def turn_course_inputs(params: SystemParams, course: TurnCourse, dt_s: float) -> np.ndarray:
    """Command sequence ``(T, 2)`` [v, delta] for a drive of straights and 90 deg vehicle turns.

    Each turn steers to ``delta = atan(l / R)`` (Ackermann, eq. 4's ``psi`` row) and holds it until
    the integrated vehicle yaw, including the ramp back to straight, reaches 90 deg.
    """
    if dt_s <= 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    wheelbase_m = params.wheelbase_m
    delta_turn = float(np.arctan(wheelbase_m / course.turn_radius_m))
    if delta_turn > params.max_steer_rad:
        raise ValueError(
            f"turn_radius_m={course.turn_radius_m} needs delta={delta_turn:.3f} rad > "
            f"max_steer_rad={params.max_steer_rad:.3f}"
        )
    ramp_rate = min(_STEER_RAMP_RAD_S, params.max_steer_rate_rad_s if params.max_steer_rate_rad_s > 0 else np.inf)
    d_delta = ramp_rate * dt_s
    v_max = min(course.speed_m_s, params.max_speed_m_s)

    v_cmd: list[float] = []
    d_cmd: list[float] = []
    state = {"v": 0.0, "delta": 0.0}

    def tick(v_target: float, delta_target: float) -> float:
        dv = _ACCEL_M_S2 * dt_s
        state["v"] += float(np.clip(v_target - state["v"], -dv, dv))
        state["delta"] += float(np.clip(delta_target - state["delta"], -d_delta, d_delta))
        v_cmd.append(state["v"])
        d_cmd.append(state["delta"])
        return state["v"] * np.tan(state["delta"]) / wheelbase_m * dt_s  # yaw increment, eq. 4

    for _ in range(int(round(course.lead_in_s / dt_s))):
        tick(v_max, 0.0)
    for i, direction in enumerate(course.turns):
        v_turn = v_max * (0.6 if (course.speed_changes and i % 2 == 1) else 1.0)
        target = float(np.sign(direction)) * delta_turn
        yaw = 0.0
        while True:
            yaw += abs(tick(v_turn, target))
            # yaw still to come while ramping the steering back to zero (triangle under the yaw rate)
            ramp_ticks = abs(state["delta"]) / d_delta
            yaw_ramp = 0.5 * abs(state["v"] * np.tan(state["delta"]) / wheelbase_m) * ramp_ticks * dt_s
            if yaw + yaw_ramp >= np.pi / 2.0:
                break
            if len(v_cmd) > 100_000:
                raise RuntimeError("turn course did not converge")
        while abs(state["delta"]) > 1e-9:
            tick(v_turn, 0.0)
        for _ in range(int(round(course.straight_s / dt_s))):
            tick(v_max, 0.0)
    out = np.zeros((len(v_cmd), INPUT_DIM), dtype=np.float64)
    out[:, IV] = v_cmd
    out[:, IDELTA] = d_cmd
    return out


def figure_eight(eight: FigureEight, dt_s: float, ramp_s: float = 2.0) -> np.ndarray:
    """Time-indexed trailer reference ``(K, 3)`` [x_r, y_r, heading] at ``dt_s`` spacing.

    Gerono lemniscate ``x = a sin s, y = b sin s cos s``, re-parameterised by arc length and driven
    at ``speed_m_s`` after a linear speed ramp of ``ramp_s`` from rest, starting at the crossing.
    """
    s = np.linspace(0.0, 2.0 * np.pi * eight.laps, int(4000 * max(eight.laps, 0.05)) + 2)
    x = eight.a_m * np.sin(s)
    y = eight.b_m * np.sin(s) * np.cos(s)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    total_m = float(arc[-1])
    # distance travelled at each tick: ramp then constant speed
    dist: list[float] = [0.0]
    t = 0.0
    while dist[-1] < total_m:
        t += dt_s
        v = eight.speed_m_s * min(t / ramp_s, 1.0) if ramp_s > 0 else eight.speed_m_s
        dist.append(min(dist[-1] + v * dt_s, total_m))
        if dist[-1] >= total_m:
            break
    d = np.asarray(dist)
    xs = np.interp(d, arc, x)
    ys = np.interp(d, arc, y)
    dx = np.gradient(x, s)
    dy = np.gradient(y, s)
    heading = np.unwrap(np.arctan2(dy, dx))
    hs = np.interp(d, arc, heading)
    return np.stack([xs, ys, hs], axis=1)


def min_turn_radius_m(ref: np.ndarray) -> float:
    """Smallest radius of curvature of a reference path ``(K, >=2)`` (for sanity checks)."""
    xy = np.asarray(ref, dtype=float)[:, :2]
    d = np.diff(xy, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    keep = seg > 1e-9
    h = np.unwrap(np.arctan2(d[keep, 1], d[keep, 0]))
    if h.size < 2:
        return float("inf")
    curv = np.abs(np.diff(h)) / (0.5 * (seg[keep][1:] + seg[keep][:-1]))
    return float(1.0 / max(curv.max(), 1e-12))


def turn_patches(
    inputs: np.ndarray,
    params: SystemParams,
    dt_s: float,
    start: tuple[float, float, float],
    friction: float,
    margin_m: float = 1.5,
) -> tuple:
    """Axis-aligned :class:`twin.config.FrictionPatch` squares over every turn of an open-loop drive.

    The rear-axle path is integrated kinematically (eq. 4's x, y, psi rows) from ``start``; each run
    of ticks with ``|delta| > 0.02 rad`` is a turn, its patch the bounding box of that stretch grown
    by ``margin_m`` (the trailer follows inside the turn, 1-1.5 m behind the rear axle).
    """
    x, y, psi = (float(v) for v in start)
    pts = []
    for v, delta in np.asarray(inputs, dtype=float)[:, [IV, IDELTA]]:
        pts.append((x, y, abs(delta) > 0.02))
        x += v * np.cos(psi) * dt_s
        y += v * np.sin(psi) * dt_s
        psi += v * np.tan(delta) / params.wheelbase_m * dt_s
    patches, run = [], []
    for px, py, turning in pts + [(0.0, 0.0, False)]:
        if turning:
            run.append((px, py))
        elif run:
            a = np.asarray(run)
            patches.append(
                FrictionPatch(
                    float(a[:, 0].min() - margin_m),
                    float(a[:, 0].max() + margin_m),
                    float(a[:, 1].min() - margin_m),
                    float(a[:, 1].max() + margin_m),
                    float(friction),
                )
            )
            run = []
    return tuple(patches)
