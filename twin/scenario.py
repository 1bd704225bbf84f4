"""Scenario files (TOML, docs/architecture.md "Scenario (TOML)") -> a frozen, validated :class:`Scenario`.

The one scenario parser. It lives in the twin because ``python -m twin serve SCENARIO.toml`` needs
the world (trailer, payload, floor, obstacles, walkers, start) and the twin never imports the
navigation stack; :mod:`nav.scenario` reuses it and adds the stack's own checks (the ``[nav]``
override names, start/goal footprints against the static obstacles).

Every problem is reported as one :class:`ScenarioError` line naming the file and the field, e.g.
``scenarios/x.toml: obstacles[2].r: must be > 0, got -0.4``. Unknown keys are refused too (a typo
such as ``tolerence_m`` must not silently fall back to a default).

Beyond the base schema (docs/architecture.md) a scenario may set ``seed`` (twin noise/disturbance seed),
``description``, ``[noise]``, ``[push]``, ``[[friction_patches]]`` (passed to the twin's config
records as keyword arguments), a ``[twin]`` table (``gap``: a :mod:`twin.gap` profile name or table),
a ``[ros2]`` table (the robot's ROS 2 topic, frame and joint names,
:class:`ros2wire.robot.RobotTopics`) and a ``[nav]`` table of overrides for the navigation stack
(see :mod:`nav.config`; each entry must be a table, the rest is checked by ``nav.scenario``).
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin import TERRAINS, TRAILERS
from twin.config import BoxObstacle, CircleObstacle, DynamicObstacle

# Every scenario number (a coordinate, a size, a speed, a time) lies within +-1e5: 100 km, 28 h.
# Beyond, it is a typo, and squares of 1e300 overflow the geometry checks.
NUMBER_ABS_MAX = 1.0e5


class ScenarioError(ValueError):
    """A scenario file is unreadable or has a bad field (message: one line, file and field)."""


@dataclass(frozen=True)
class Pose2D:
    x: float
    y: float
    yaw: float = 0.0
    hitch_rad: float = 0.0  # start only: initial hitch angle theta = psi - zeta (recovery courses)


@dataclass(frozen=True)
class Goal:
    """Goal for the trailer's centre (docs/architecture.md): position, final yaw, position tolerance."""

    x: float
    y: float
    yaw: float = 0.0
    tolerance_m: float = 0.5


@dataclass(frozen=True)
class Scenario:
    name: str
    trailer: str
    start: Pose2D
    goal: Goal
    payload_kg: float = 0.0
    # plate stack on the deck (TwinConfig.payload_position_m): x, y from the payload mount, z above it
    payload_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    friction: float = 0.8
    terrain: str = "flat"
    time_limit_s: float = 120.0
    seed: int = 0
    description: str = ""
    obstacles: tuple[CircleObstacle | BoxObstacle, ...] = ()  # the twin's own obstacle records
    dynamic: tuple[DynamicObstacle, ...] = ()
    noise: dict[str, Any] | None = None
    push: dict[str, Any] | None = None
    friction_patches: tuple[dict[str, Any], ...] = ()
    gap: str | dict[str, Any] | None = None  # [twin] gap: a twin.gap profile name or a table (twin.gap.from_value)
    nav: dict[str, Any] = field(default_factory=dict)  # overrides for nav.config (see there)
    ros2: dict[str, str] = field(default_factory=dict)  # ROS 2 topic/frame map (ros2wire.robot.RobotTopics)
    source: str = ""  # the file it was read from ("" when built in code)
    # fields the command line set over the file's (nav run --trailer/--payload/--payload-position)
    overrides: dict[str, Any] = field(default_factory=dict)

    def twin_config(self, **overrides: Any):
        """The twin's :class:`twin.config.TwinConfig` for this scenario (overrides: extra fields)."""
        from twin import config as tc

        kw: dict[str, Any] = dict(
            trailer=self.trailer,
            payload_kg=self.payload_kg,
            payload_position_m=self.payload_position_m,
            friction=self.friction,
            terrain=self.terrain,
            obstacles=self.obstacles,
            dynamic=self.dynamic,
            start=(self.start.x, self.start.y, self.start.yaw),
            seed=self.seed,
            start_hitch_rad=self.start.hitch_rad,
        )
        where = self.source or self.name
        try:
            if self.noise is not None:
                kw["noise"] = tc.NoiseConfig(**self.noise)
            if self.push is not None:
                kw["push"] = tc.PushConfig(**self.push)
            if self.friction_patches:
                kw["friction_patches"] = tuple(tc.FrictionPatch(**p) for p in self.friction_patches)
            if self.gap is not None:
                from twin.gap import from_value

                kw["gap"] = from_value(self.gap)
            kw.update(overrides)
            return tc.TwinConfig(**kw)
        except TypeError as exc:  # unknown keyword in [noise]/[push]/[[friction_patches]]
            raise ScenarioError(f"{where}: {_one_line(exc)}") from None
        except ValueError as exc:  # TwinConfigError and friends
            raise ScenarioError(f"{where}: {_one_line(exc)}") from None

    def check_payload(self) -> None:
        """ScenarioError (one line) unless the plate stack lies on this trailer's deck at a sane height
        (:func:`twin.compose.check_payload_position`; compiles the model when it is off the mount)."""
        if tuple(self.payload_position_m) == (0.0, 0.0, 0.0):
            return
        from twin.compose import compile_model
        from twin.errors import TwinConfigError

        try:
            compile_model(self.twin_config(lidar=False))
        except TwinConfigError as exc:
            raise ScenarioError(f"{self.source or self.name}: {_one_line(exc)}") from None

    def to_dict(self) -> dict[str, Any]:
        import dataclasses

        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------------
# parsing

_TOP_KEYS = {
    "name",
    "trailer",
    "payload_kg",
    "payload_position_m",
    "friction",
    "terrain",
    "time_limit_s",
    "start",
    "goal",
    "obstacles",
    "dynamic",
    "seed",
    "description",
    "noise",
    "push",
    "friction_patches",
    "nav",
    "ros2",
    "twin",
}


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


class _Reader:
    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, fld: str, what: str) -> ScenarioError:
        return ScenarioError(f"{self.where}: {fld}: {what}")

    def table(self, d: Any, fld: str) -> dict:
        if not isinstance(d, dict):
            raise self.fail(fld, f"must be a table, got {type(d).__name__}")
        return d

    def number(
        self,
        d: dict,
        key: str,
        fld: str,
        default: float | None = None,
        *,
        lo: float | None = None,
        lo_open: bool = False,
    ) -> float:
        name = f"{fld}.{key}" if fld else key
        if key not in d:
            if default is None:
                raise self.fail(name, "missing")
            return float(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(name, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(name, f"must be finite, got {v}")
        if abs(v) > NUMBER_ABS_MAX:
            raise self.fail(name, f"must be within +-{NUMBER_ABS_MAX:g} (m, s, rad, m/s), got {v:g}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.fail(name, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        return v

    def triple(self, d: dict, key: str) -> tuple[float, float, float]:
        """``key = [x, y, z]``: three numbers (m); (0, 0, 0) when absent."""
        if key not in d:
            return (0.0, 0.0, 0.0)
        v = d[key]
        if not isinstance(v, list) or len(v) != 3:
            raise self.fail(key, f"must be [x, y, z] in metres, got {v!r}")
        for i, c in enumerate(v):
            if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c):
                raise self.fail(f"{key}[{i}]", f"must be a finite number, got {c!r}")
            if abs(c) > NUMBER_ABS_MAX:
                raise self.fail(f"{key}[{i}]", f"must be within +-{NUMBER_ABS_MAX:g} m, got {c:g}")
        return (float(v[0]), float(v[1]), float(v[2]))

    def keys(self, d: dict, allowed: set[str], fld: str) -> None:
        extra = sorted(set(d) - allowed)
        if extra:
            name = f"{fld}.{extra[0]}" if fld else extra[0]
            raise self.fail(name, f"unknown field (allowed: {', '.join(sorted(allowed))})")


def parse_scenario(data: dict[str, Any], where: str = "<scenario>") -> Scenario:
    """Validate a decoded TOML document and build the :class:`Scenario`."""
    rd = _Reader(where)
    rd.keys(data, _TOP_KEYS, "")

    if "trailer" not in data:
        raise rd.fail("trailer", f"missing (one of {', '.join(TRAILERS)})")
    trailer = data["trailer"]
    if trailer not in TRAILERS:
        raise rd.fail("trailer", f"unknown trailer {trailer!r} (one of {', '.join(TRAILERS)})")
    terrain = data.get("terrain", "flat")
    if terrain not in TERRAINS:
        raise rd.fail("terrain", f"unknown terrain {terrain!r} (one of {', '.join(TERRAINS)})")
    name = data.get("name", Path(where).stem if where.endswith(".toml") else "scenario")
    if not isinstance(name, str) or not name:
        raise rd.fail("name", f"must be a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise rd.fail("description", "must be a string")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise rd.fail("seed", f"must be a non-negative integer, got {seed!r}")

    if "start" not in data:
        raise rd.fail("start", "missing (start = { x = ..., y = ..., yaw = ... })")
    st = rd.table(data["start"], "start")
    rd.keys(st, {"x", "y", "yaw", "hitch_rad"}, "start")
    start = Pose2D(
        rd.number(st, "x", "start"),
        rd.number(st, "y", "start"),
        rd.number(st, "yaw", "start", 0.0),
        rd.number(st, "hitch_rad", "start", 0.0),
    )
    if "goal" not in data:
        raise rd.fail("goal", "missing (goal = { x = ..., y = ..., yaw = ..., tolerance_m = ... })")
    gl = rd.table(data["goal"], "goal")
    rd.keys(gl, {"x", "y", "yaw", "tolerance_m"}, "goal")
    goal = Goal(
        rd.number(gl, "x", "goal"),
        rd.number(gl, "y", "goal"),
        rd.number(gl, "yaw", "goal", 0.0),
        rd.number(gl, "tolerance_m", "goal", 0.5, lo=0.0, lo_open=True),
    )

    obstacles: list[CircleObstacle | BoxObstacle] = []
    raw_obs = data.get("obstacles", [])
    if not isinstance(raw_obs, list):
        raise rd.fail("obstacles", "must be an array of tables ([[obstacles]])")
    for i, ob in enumerate(raw_obs):
        fld = f"obstacles[{i}]"
        ob = rd.table(ob, fld)
        kind = ob.get("type", "circle")
        if kind == "circle":
            rd.keys(ob, {"type", "x", "y", "r"}, fld)
            obstacles.append(
                CircleObstacle(
                    x=rd.number(ob, "x", fld),
                    y=rd.number(ob, "y", fld),
                    r=rd.number(ob, "r", fld, lo=0.0, lo_open=True),
                )
            )
        elif kind == "box":
            rd.keys(ob, {"type", "x", "y", "yaw", "length", "width"}, fld)
            obstacles.append(
                BoxObstacle(
                    x=rd.number(ob, "x", fld),
                    y=rd.number(ob, "y", fld),
                    yaw=rd.number(ob, "yaw", fld, 0.0),
                    length=rd.number(ob, "length", fld, lo=0.0, lo_open=True),
                    width=rd.number(ob, "width", fld, lo=0.0, lo_open=True),
                )
            )
        else:
            raise rd.fail(f"{fld}.type", f"unknown obstacle type {kind!r} (circle or box)")

    dynamic: list[DynamicObstacle] = []
    raw_dyn = data.get("dynamic", [])
    if not isinstance(raw_dyn, list):
        raise rd.fail("dynamic", "must be an array of tables ([[dynamic]])")
    for i, dy in enumerate(raw_dyn):
        fld = f"dynamic[{i}]"
        dy = rd.table(dy, fld)
        rd.keys(dy, {"r", "speed", "waypoints", "loop"}, fld)
        wps = dy.get("waypoints")
        if wps is None:
            raise rd.fail(f"{fld}.waypoints", "missing")
        if (
            not isinstance(wps, list)
            or len(wps) < 2
            or any(
                not isinstance(w, list)
                or len(w) != 2
                or any(
                    isinstance(c, bool)
                    or not isinstance(c, (int, float))
                    or not math.isfinite(c)
                    or abs(c) > NUMBER_ABS_MAX
                    for c in w
                )
                for w in wps
            )
        ):
            raise rd.fail(f"{fld}.waypoints", "must be a list of at least two [x, y] number pairs")
        loop = dy.get("loop", True)
        if not isinstance(loop, bool):
            raise rd.fail(f"{fld}.loop", f"must be true or false, got {loop!r}")
        dynamic.append(
            DynamicObstacle(
                r=rd.number(dy, "r", fld, lo=0.0, lo_open=True),
                speed=rd.number(dy, "speed", fld, lo=0.0),
                waypoints=tuple((float(w[0]), float(w[1])) for w in wps),
                loop=loop,
            )
        )

    def opt_table(key: str) -> dict | None:
        if key not in data:
            return None
        return dict(rd.table(data[key], key))

    patches = data.get("friction_patches", [])
    if not isinstance(patches, list) or any(not isinstance(p, dict) for p in patches):
        raise rd.fail("friction_patches", "must be an array of tables ([[friction_patches]])")
    nav = opt_table("nav") or {}  # the navigation stack's overrides: opaque here (nav.scenario checks them)
    for sec, value in nav.items():
        rd.table(value, f"nav.{sec}")
    ros2 = opt_table("ros2") or {}
    twin_table = opt_table("twin") or {}  # the twin's own extras: [twin] gap = "typical" (twin.gap)
    for key in twin_table:
        if key != "gap":
            raise rd.fail(f"twin.{key}", "unknown key (valid: gap)")
    gap = twin_table.get("gap")
    if gap is not None and not isinstance(gap, (str, dict)):
        raise rd.fail("twin.gap", "must be a gap profile name or a table")
    try:
        from ros2wire.robot import robot_topics

        robot_topics(ros2, f"{where}: ros2")
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None

    return Scenario(
        name=name,
        trailer=trailer,
        start=start,
        goal=goal,
        payload_kg=rd.number(data, "payload_kg", "", 0.0, lo=0.0),
        payload_position_m=rd.triple(data, "payload_position_m"),
        friction=rd.number(data, "friction", "", 0.8, lo=0.0, lo_open=True),
        terrain=terrain,
        time_limit_s=rd.number(data, "time_limit_s", "", 120.0, lo=0.0, lo_open=True),
        seed=seed,
        description=description,
        obstacles=tuple(obstacles),
        dynamic=tuple(dynamic),
        noise=opt_table("noise"),
        push=opt_table("push"),
        friction_patches=tuple(dict(p) for p in patches),
        gap=dict(gap) if isinstance(gap, dict) else gap,
        nav=nav,
        ros2=ros2,
        source=where,
    )


def shipped_scenarios_dir() -> Path:
    """The scenarios that ship with the project (``scenarios/`` in a checkout, package data
    ``twin/scenarios`` in an installed wheel)."""
    from ttutil.resources import data_dir

    return data_dir("twin", "scenarios", "scenarios", "demo.toml")


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read, parse and validate a scenario file, or a shipped scenario by bare name (``demo``).
    Raises :class:`ScenarioError` (one line)."""
    p = Path(path)
    where = str(path)
    if not p.is_file() and p.suffix == "" and len(p.parts) == 1:  # a bare name: a shipped scenario
        shipped = shipped_scenarios_dir() / f"{p.name}.toml"
        if not shipped.is_file():
            names = ", ".join(sorted(q.stem for q in shipped_scenarios_dir().glob("*.toml")))
            raise ScenarioError(f"{where}: no such file, nor a shipped scenario (shipped: {names})")
        p, where = shipped, str(shipped)
    if not p.is_file():
        raise ScenarioError(f"{where}: no such file")
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML ({_one_line(exc)})") from None
    except UnicodeDecodeError as exc:  # a binary file, or text in another encoding
        raise ScenarioError(
            f"{where}: not UTF-8 text (byte {exc.start}: {exc.reason}); a scenario is a TOML file"
        ) from None
    except RecursionError:
        raise ScenarioError(f"{where}: not valid TOML (nested too deeply)") from None
    except OSError as exc:
        raise ScenarioError(f"{where}: unreadable ({exc.strerror})") from None
    sc = parse_scenario(data, where)
    sc.twin_config()  # the twin's own validation ([noise], [push], patches), as a ScenarioError
    sc.check_payload()
    return sc
