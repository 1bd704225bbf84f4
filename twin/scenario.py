"""Scenario files (TOML, docs/architecture.md "Scenario (TOML)") -> a frozen, validated :class:`Scenario`.

The one scenario parser. It lives in the twin because ``python -m twin serve SCENARIO.toml`` needs
the world (trailer, payload, floor, obstacles, walkers, start) and the twin never imports the
navigation stack; :mod:`nav.scenario` reuses it and adds the stack's own checks (the ``[nav]``
override names, start/goal footprints against the static obstacles).

The file's schema is the :class:`Scenario` dataclass tree itself, read by :func:`ttutil.schema.read`:
every problem is one :class:`ScenarioError` line naming the file and the key, e.g.
``scenarios/x.toml: obstacles[2].r: must be > 0 m, got -0.4`` or ``scenarios/x.toml: payload_kg =
-3.0 is outside [0, 300] kg``. Unknown keys are refused too (a typo such as ``tolerence_m`` must not
silently fall back to a default).

Beyond the base schema (docs/architecture.md) a scenario may set ``seed`` (twin noise/disturbance seed),
``description``, ``[noise]``, ``[push]``, ``[[friction_patches]]`` (read into the twin's config
records), a ``[twin]`` table (``gap``: a :mod:`twin.gap` profile name or table),
a ``[ros2]`` table (the robot's ROS 2 topic, frame and joint names,
``ros2wire.robot.RobotTopics``: opaque here, the twin does not import the wire; ``nav.scenario`` and
``twin serve`` check it) and a ``[nav]`` table of overrides for the navigation stack
(see :mod:`nav.config`; each entry must be a table, the rest is checked by ``nav.scenario``).
Numbers lie within +-``NUMBER_ABS_MAX`` (twin.config).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ttutil import schema
from ttutil.fields import param, spec_of
from ttutil.resources import data_dir
from twin import TERRAINS, TRAILERS
from twin.compose import compile_model
from twin.config import (
    NUMBER_ABS_MAX,
    BoxObstacle,
    CircleObstacle,
    DynamicObstacle,
    FrictionPatch,
    NoiseConfig,
    PushConfig,
    TwinConfig,
)
from twin.errors import TwinConfigError
from twin.gap import from_value as gap_from_value

__all__ = [
    "NUMBER_ABS_MAX",
    "Goal",
    "Pose2D",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "shipped_scenarios_dir",
]

_BIG = {"lo": -NUMBER_ABS_MAX, "hi": NUMBER_ABS_MAX}


class ScenarioError(ValueError):
    """A scenario file is unreadable or has a bad field (message: one line, file and field)."""


def _twin_field(name: str, default: Any) -> Any:
    """A scenario field declared by the twin's own :class:`TwinConfig` field (one range, one meaning)."""
    spec = spec_of(next(f for f in dataclasses.fields(TwinConfig) if f.name == name))
    return field(default=default, metadata={"spec": spec})


def _in_code(default: Any = dataclasses.MISSING, default_factory: Any = dataclasses.MISSING) -> Any:
    """A field set by code, never read from the file."""
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata={"toml": False})
    return field(default=default, metadata={"toml": False})


@dataclass(frozen=True)
class Pose2D:
    x: float = param(help="rear-axle x", unit="m", **_BIG)
    y: float = param(help="rear-axle y", unit="m", **_BIG)
    yaw: float = param(0.0, "heading", unit="rad", **_BIG)
    # start only: initial hitch angle theta = psi - zeta (recovery courses)
    hitch_rad: float = param(0.0, "initial hitch angle theta = psi - zeta", unit="rad", **_BIG)


@dataclass(frozen=True)
class Goal:
    """Goal for the trailer's centre (docs/architecture.md): position, final yaw, position tolerance."""

    x: float = param(help="trailer-centre x", unit="m", **_BIG)
    y: float = param(help="trailer-centre y", unit="m", **_BIG)
    yaw: float = param(0.0, "final trailer heading", unit="rad", **_BIG)
    tolerance_m: float = param(0.5, "position tolerance (> 0)", unit="m", **_BIG)

    def __post_init__(self) -> None:
        if not self.tolerance_m > 0:
            raise ValueError(f"tolerance_m: must be > 0, got {self.tolerance_m:g}")


@dataclass(frozen=True)
class Scenario:
    """One scenario file: the world the twin builds and the task the navigation stack solves. This
    record is the file's schema (:func:`ttutil.schema.read`): every field but the last two is a key."""

    name: str = param(help="scenario name (default: the file's stem)")
    trailer: str = param(help="the trailer towed (python -m twin list trailers)")
    start: Pose2D = param(help="start = { x = ..., y = ..., yaw = ... }")
    goal: Goal = param(help="goal = { x = ..., y = ..., yaw = ..., tolerance_m = ... }")
    payload_kg: float = _twin_field("payload_kg", 0.0)
    # plate stack on the deck (TwinConfig.payload_position_m): x, y from the payload mount, z above it
    payload_position_m: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), "plate stack position from the payload mount [x, y, z]", unit="m", **_BIG
    )
    friction: float = _twin_field("friction", 0.8)
    terrain: str = param("flat", "floor (python -m twin list terrains)")
    time_limit_s: float = param(120.0, "time limit (> 0)", unit="s", **_BIG)
    seed: int = param(0, "twin noise/disturbance seed", lo=0)
    description: str = param("", "one line for `trailer-twin list scenarios`")
    obstacles: tuple[CircleObstacle | BoxObstacle, ...] = ()  # the twin's own obstacle records
    dynamic: tuple[DynamicObstacle, ...] = ()
    noise: NoiseConfig | None = None
    push: PushConfig | None = None
    friction_patches: tuple[FrictionPatch, ...] = ()
    # the twin's own extras: [twin] gap = "typical" or a [twin.gap] table (a twin.gap profile)
    twin: dict[str, Any] = field(default_factory=dict)
    nav: dict[str, dict[str, Any]] = field(default_factory=dict)  # overrides for nav.config (nav.scenario)
    ros2: dict[str, str] = field(default_factory=dict)  # ROS 2 topic/frame map (ros2wire.robot.RobotTopics)
    source: str = _in_code("")  # the file it was read from ("" when built in code)
    # fields the command line set over the file's (nav run --trailer/--payload/--payload-position)
    overrides: dict[str, Any] = _in_code(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError(f"name: must be a non-empty string, got {self.name!r}")
        if self.trailer not in TRAILERS:
            raise ValueError(f"trailer: unknown trailer {self.trailer!r} (one of {', '.join(TRAILERS)})")
        if self.terrain not in TERRAINS:
            raise ValueError(f"terrain: unknown terrain {self.terrain!r} (one of {', '.join(TERRAINS)})")
        if not self.friction > 0:
            raise ValueError(f"friction: must be > 0, got {self.friction:g}")
        if not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s: must be > 0, got {self.time_limit_s:g}")
        for i, dy in enumerate(self.dynamic):
            if len(dy.waypoints) < 2:
                raise ValueError(f"dynamic[{i}].waypoints: must be a list of at least two [x, y] number pairs")
        for key in self.twin:
            if key != "gap":
                raise ValueError(f"twin.{key}: unknown key (valid: gap)")
        if "gap" in self.twin:
            try:
                gap_from_value(self.twin["gap"])
            except TwinConfigError as exc:
                raise ValueError(f"twin.gap: {exc}") from None

    def twin_config(self, **overrides: Any) -> TwinConfig:
        """The twin's :class:`twin.config.TwinConfig` for this scenario (overrides: extra fields)."""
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
        if self.noise is not None:
            kw["noise"] = self.noise
        if self.push is not None:
            kw["push"] = self.push
        if self.friction_patches:
            kw["friction_patches"] = self.friction_patches
        if "gap" in self.twin:
            kw["gap"] = gap_from_value(self.twin["gap"])
        kw.update(overrides)
        try:
            return TwinConfig(**kw)
        except (TypeError, ValueError) as exc:  # TwinConfigError and friends
            raise ScenarioError(f"{self.source or self.name}: {_one_line(exc)}") from None

    def check_payload(self) -> None:
        """ScenarioError (one line) unless the plate stack lies on this trailer's deck at a sane height
        (:func:`twin.compose.check_payload_position`; compiles the model when it is off the mount)."""
        if tuple(self.payload_position_m) == (0.0, 0.0, 0.0):
            return
        try:
            compile_model(self.twin_config(lidar=False))
        except TwinConfigError as exc:
            raise ScenarioError(f"{self.source or self.name}: {_one_line(exc)}") from None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def parse_scenario(data: dict[str, Any], where: str = "<scenario>") -> Scenario:
    """Validate a decoded TOML document and build the :class:`Scenario` (:mod:`ttutil.schema`)."""
    if "name" not in data:
        data = {"name": Path(where).stem if where.endswith(".toml") else "scenario", **data}
    sc = schema.read(Scenario, data, where, error=ScenarioError)
    return dataclasses.replace(sc, source=where)


def shipped_scenarios_dir() -> Path:
    """The scenarios that ship with the project (``scenarios/`` in a checkout, package data
    ``twin/scenarios`` in an installed wheel)."""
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
    data = schema.load_toml(where, error=ScenarioError)
    sc = parse_scenario(data, where)
    sc.twin_config()  # the twin's own validation ([noise], [push], patches), as a ScenarioError
    sc.check_payload()
    return sc
