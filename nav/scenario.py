"""Scenario files for the navigation stack: :mod:`twin.scenario`'s parser plus the stack's checks.

The scenario schema and its reader (:mod:`twin.scenario`, one place, also used by
``python -m twin serve``) build the frozen :class:`Scenario`; here :func:`parse_scenario` and
:func:`load_scenario` add what only the navigation stack knows: the ``[nav]`` override sections
(:mod:`nav.config`) and, on load, that the start and goal footprints clear the static obstacles.
Every problem is one :class:`ScenarioError` line naming the file and the field.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from nav.config import NAV_SECTIONS, check_overrides
from ros2wire.robot import robot_topics
from twin.config import CircleObstacle
from twin.geometry import (
    rectangle_corners,
    state_from_vehicle_pose,
    trailer_footprint,
    vehicle_footprint,
    vehicle_pose_from_trailer_pose,
)
from twin.params import system_params
from twin.scenario import Goal, Pose2D, Scenario, ScenarioError
from twin.scenario import load_scenario as _load_world
from twin.scenario import parse_scenario as _parse_world

__all__ = [
    "Goal",
    "Pose2D",
    "Scenario",
    "ScenarioError",
    "check_nav",
    "check_scenario_geometry",
    "footprint_hits",
    "load_scenario",
    "parse_scenario",
]


def parse_scenario(data: dict[str, Any], where: str = "<scenario>") -> Scenario:
    """Validate a decoded TOML document and build the :class:`Scenario` (twin parser + [nav] checks)."""
    sc = _parse_world(data, where)
    check_nav(sc.nav, where)
    _check_ros2_table(where, sc.ros2)
    return sc


def check_nav(nav: dict[str, Any], where: str) -> None:
    """The [nav] table: known sections only (one table each, the twin's reader checked that), each
    value by type and range (:func:`nav.config.check_overrides`). ScenarioError, one line."""
    unknown = sorted(set(nav) - set(NAV_SECTIONS))
    if unknown:
        raise ScenarioError(f"{where}: nav.{unknown[0]}: unknown field (allowed: {', '.join(sorted(NAV_SECTIONS))})")
    check_overrides(nav, where)


def _check_ros2_table(where: str, ros2: dict) -> None:
    """The ``[ros2]`` topic map, whichever robot runs the scenario (the twin keeps it opaque)."""
    try:
        robot_topics(ros2, f"{where}: ros2")
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def load_scenario(path: str | os.PathLike, check_geometry: bool = True) -> Scenario:
    """Read, parse and validate a scenario file. Raises :class:`ScenarioError` (one line)."""
    sc = _load_world(path)
    check_nav(sc.nav, sc.source)
    _check_ros2_table(sc.source, sc.ros2)
    if check_geometry:
        check_scenario_geometry(sc)
    return sc


# ---------------------------------------------------------------------------------------------
# geometry checks (start / goal footprint against the static obstacles)


def _polygon_circle_overlap(poly: np.ndarray, cx: float, cy: float, r: float) -> bool:
    """True if the convex polygon (4, 2) and the disc intersect."""
    c = np.array([cx, cy])
    # centre inside the polygon (all cross products the same sign)?
    edges = np.roll(poly, -1, axis=0) - poly
    rel = c - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    if np.all(cross >= 0) or np.all(cross <= 0):
        return True
    # distance to each edge segment
    t = np.clip(np.einsum("ij,ij->i", rel, edges) / np.einsum("ij,ij->i", edges, edges), 0.0, 1.0)
    nearest = poly + t[:, None] * edges
    return bool(np.min(np.linalg.norm(nearest - c, axis=1)) < r)


def _polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def footprint_hits(sc: Scenario, polygons: list[np.ndarray]) -> int | None:
    """Index of the first static obstacle any of the polygons overlaps, or None."""
    for i, ob in enumerate(sc.obstacles):
        for poly in polygons:
            if isinstance(ob, CircleObstacle):
                hit = _polygon_circle_overlap(poly, ob.x, ob.y, ob.r)
            else:
                box = rectangle_corners(np.array([ob.x, ob.y]), ob.yaw, ob.length, ob.width)
                hit = _polygons_overlap(poly, box)
            if hit:
                return i
    return None


def check_scenario_geometry(sc: Scenario, params=None) -> None:
    """Refuse a start whose vehicle/trailer footprint overlaps a static obstacle, and a goal whose
    trailer footprint does (the trailer straight behind the vehicle, as the twin starts it)."""
    if params is None:
        params = system_params(sc.trailer, sc.payload_kg)
    where = sc.source or sc.name
    s0 = state_from_vehicle_pose(
        np.array([sc.start.x, sc.start.y, sc.start.yaw]), zeta_rad=sc.start.yaw - sc.start.hitch_rad
    )
    start_polys = [vehicle_footprint(s0, params), trailer_footprint(s0, params)]
    hit = footprint_hits(sc, start_polys)
    if hit is not None:
        raise ScenarioError(f"{where}: start: the vehicle/trailer footprint overlaps obstacles[{hit}]")
    for i, dy in enumerate(sc.dynamic):  # a walker spawned on the robot is a "collision" at t = 0
        x0, y0 = dy.waypoints[0]
        if any(_polygon_circle_overlap(poly, float(x0), float(y0), float(dy.r)) for poly in start_polys):
            raise ScenarioError(
                f"{where}: dynamic[{i}]: its first waypoint ({x0:g}, {y0:g}) puts it on the "
                "vehicle/trailer at the start"
            )
    g_f = vehicle_pose_from_trailer_pose(np.array([sc.goal.x, sc.goal.y, sc.goal.yaw]), params)
    sg = state_from_vehicle_pose(g_f)
    hit = footprint_hits(sc, [trailer_footprint(sg, params)])
    if hit is not None:
        raise ScenarioError(f"{where}: goal: the trailer footprint at the goal overlaps obstacles[{hit}]")
