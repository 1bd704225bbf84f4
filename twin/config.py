"""Typed, frozen configuration of one twin (defaults reproduce the paper's setup, Sec. VI-A)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from ttutil.fields import Spec, param, specs
from twin import TERRAINS, TRAILERS, paper
from twin.errors import TwinConfigError
from twin.gap import GapConfig
from twin.latency import ErrorSources
from twin.trailers import rated_payload_kg

# Physical plausibility bounds (refused at validation, one line naming the value):
# - payload: each trailer's own rating (<numeric rated_payload_kg> in its MJCF, twin.trailers.rated_payload_kg)
#   is enforced; PAYLOAD_MAX_KG bounds every trailer, also where none is named (datasets, bags). Far
#   beyond it, the 43.6 kg HUNTER SE could not tow the load at floor friction, and the mass ratio to
#   the 0.4 kg steering knuckles makes MuJoCo's solve singular: at 1e12 kg it warns thousands of
#   times, resets the simulation and the twin's clock runs backwards.
PAYLOAD_MAX_KG = 300.0  # above the heaviest rating (the luggage cart, 250 kg)
# - friction: rubber on dry concrete is ~0.8-1.0; 2.0 is above any real floor (racing slicks ~1.7).
FRICTION_MAX = 2.0
# - physics step: 4 ms by default (25 steps per 0.1 s control step; docs/twin.md "Physics step"). Its limits: the
#   castors' dry friction uses MuJoCo's shortest time constant (solreffriction 0.008 s = 2 steps), which a longer
#   step would clamp, and the tread's explicit carcass spring has omega dt = 0.6 here. Any shorter step that divides
#   the control step gives the same friction law.
PHYSICS_DT_S = 0.004
PHYSICS_DT_MAX_S = 0.004
# near the limits the physics step is divided by this (twin.sim, docs/twin.md "Physics step: limits"): the hitch
# within LIMIT_HITCH_MARGIN_RAD of its stop, or the vehicle above LIMIT_SPEED_FACTOR x its commanded speed limit
LIMIT_SUBSTEPS = 4
LIMIT_HITCH_MARGIN_RAD = 0.1
LIMIT_SPEED_FACTOR = 1.1


# Every scenario coordinate, size, speed and time lies within +-NUMBER_ABS_MAX (100 km, 28 h): beyond,
# it is a typo, and squares of 1e300 overflow the geometry checks.
NUMBER_ABS_MAX = 1.0e5
_BIG = {"lo": -NUMBER_ABS_MAX, "hi": NUMBER_ABS_MAX}
_SIZE = {"lo": 0.0, "hi": NUMBER_ABS_MAX}


def _positive(**values: float) -> None:
    """TwinConfigError ``"name: must be > 0 m, got v"`` for the first value that is not > 0."""
    for name, v in values.items():
        if not v > 0:
            raise TwinConfigError(f"{name}: must be > 0 m, got {v:g}")


def _file_default(default: float, help: str, unit: str) -> Any:
    """A positional (required) field that a scenario file may leave out (``ttutil.schema``)."""
    return field(metadata={"spec": Spec(help, unit, **_BIG), "file_default": default})


@dataclass(frozen=True)
class CircleObstacle:
    x: float = param(help="centre x", unit="m", **_BIG)
    y: float = param(help="centre y", unit="m", **_BIG)
    r: float = param(help="radius (> 0)", unit="m", **_SIZE)
    height_m: float = field(default=1.0, metadata={"toml": False})
    type: Literal["circle"] = "circle"  # the scenario file's tag ([[obstacles]] type = "circle", the default)

    def __post_init__(self) -> None:
        _positive(r=self.r)


@dataclass(frozen=True)
class BoxObstacle:
    x: float = param(help="centre x", unit="m", **_BIG)
    y: float = param(help="centre y", unit="m", **_BIG)
    yaw: float = _file_default(0.0, "heading of the length axis", "rad")
    length: float = param(help="extent along yaw (> 0)", unit="m", **_SIZE)
    width: float = param(help="extent across yaw (> 0)", unit="m", **_SIZE)
    height_m: float = field(default=1.0, metadata={"toml": False})
    type: Literal["box"] = "box"  # the scenario file's tag ([[obstacles]] type = "box")

    def __post_init__(self) -> None:
        _positive(length=self.length, width=self.width)


@dataclass(frozen=True)
class DynamicObstacle:
    """A cylinder (e.g. a pedestrian) moving at constant speed along waypoints (mocap body)."""

    r: float = param(help="radius (> 0)", unit="m", **_SIZE)
    speed: float = param(help="walking speed", unit="m/s", **_SIZE)
    waypoints: tuple[tuple[float, float], ...] = param(help="[[x, y], ...] walked in order", unit="m", **_BIG)
    loop: bool = param(True, "walk back to the first waypoint and repeat")
    height_m: float = field(default=1.7, metadata={"toml": False})

    def __post_init__(self) -> None:
        _positive(r=self.r)
        if not self.speed >= 0:
            raise TwinConfigError(f"speed: must be >= 0 m/s, got {self.speed:g}")
        if len(self.waypoints) < 1:
            raise TwinConfigError("waypoints: a dynamic obstacle needs at least one waypoint")


@dataclass(frozen=True)
class FrictionPatch:
    """Axis-aligned floor region [x_min, x_max] x [y_min, y_max] with its own friction coefficient."""

    x_min: float = param(help="region x from", unit="m", **_BIG)
    x_max: float = param(help="region x to", unit="m", **_BIG)
    y_min: float = param(help="region y from", unit="m", **_BIG)
    y_max: float = param(help="region y to", unit="m", **_BIG)
    friction: float = param(help="friction coefficient in the region", lo=0.0, hi=FRICTION_MAX)

    def __post_init__(self) -> None:
        if not self.x_max > self.x_min:
            raise TwinConfigError(f"x_max: must be > x_min = {self.x_min:g}, got {self.x_max:g}")
        if not self.y_max > self.y_min:
            raise TwinConfigError(f"y_max: must be > y_min = {self.y_min:g}, got {self.y_max:g}")
        if not 0 < self.friction <= FRICTION_MAX:
            raise TwinConfigError(f"friction: must be in (0, {FRICTION_MAX:g}], got {self.friction:g}")


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise (1-sigma). Defaults: SLAM-grade pose (DLIO), hitch IMU, encoder, LiDAR."""

    pose_xy_m: float = 0.01  # measured position noise
    pose_yaw_rad: float = 0.005  # measured vehicle yaw noise
    pose_drift_m_per_sqrt_s: float = 0.002  # random-walk drift of the SLAM pose
    imu_yaw_rad: float = 0.005  # hitch IMU (trailer yaw) noise
    imu_yaw_bias_rad_per_sqrt_s: float = 0.001  # random-walk yaw bias of the hitch IMU
    imu_yaw_rate_rad_s: float = 0.01  # hitch IMU yaw-rate noise
    hitch_angle_rad: float = 0.005  # hitch angle encoder noise
    wheel_speed_m_s: float = 0.01  # wheel speed noise
    steer_rad: float = 0.005  # steering angle noise
    lidar_range_m: float = 0.01  # LiDAR range noise

    @staticmethod
    def zero() -> NoiseConfig:
        return NoiseConfig(**{f.name: 0.0 for f in dataclasses.fields(NoiseConfig)})


@dataclass(frozen=True)
class PushConfig:
    """Random horizontal pushes on the trailer body (Poisson arrivals), applied via xfrc_applied."""

    rate_hz: float = 0.0  # mean pushes per second; 0 disables
    force_n: float = 30.0  # peak force magnitude
    duration_s: float = 0.3  # length of one push


@dataclass(frozen=True)
class TwinConfig:
    trailer: str = "platform_trolley"  # trailer asset name (assets/mjcf/trailers/)
    payload_kg: float = param(0.0, "plate stack on the deck", unit="kg", lo=0.0, hi=PAYLOAD_MAX_KG)
    friction: float = param(0.8, "tyre/floor friction coefficient (> 0)", lo=0.0, hi=FRICTION_MAX)
    terrain: str = "flat"  # floor of the scene (assets/mjcf/scenes/)
    obstacles: tuple = ()  # static obstacles (CircleObstacle, BoxObstacle, ...)
    dynamic: tuple = ()  # moving obstacles (walkers)
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rear-axle x, y, yaw; trailer straight behind
    start_hitch_rad: float = 0.0  # ... unless swung out by this hitch angle theta = psi - zeta (rad)
    seed: int = 0  # noise, castor and push seed
    physics_dt_s: float = PHYSICS_DT_S  # MuJoCo time step
    limit_substeps: int = LIMIT_SUBSTEPS  # physics steps per step near the limits (1: none)
    control_dt_s: float = paper.CONTROL_DT_S  # command / sensor period (the paper horizon's dt)
    lidar: bool = True  # simulate the 2-D LiDAR scan
    noise: NoiseConfig = field(default_factory=NoiseConfig)  # sensor noise (NoiseConfig)
    push: PushConfig = field(default_factory=PushConfig)  # random pushes on the trailer (PushConfig)
    friction_patches: tuple = ()  # floor patches with their own friction (FrictionPatch)
    # plate stack on the deck: (x, y) of its centre from the trailer's payload_mount site (x towards the hitch,
    # y left) and z, the height of its base above the mount (0: lying on the deck). twin.compose checks the deck.
    payload_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lidar_beams: int = 360
    lidar_rate_hz: float = 10.0
    lidar_range_min_m: float = 0.3
    lidar_range_max_m: float = 20.0
    random_castors: bool = True  # parked castors point anywhere: swivel angles drawn from the seed at reset
    low_level_rate_hz: float = 50.0  # steering rate limit + wheel-speed PID integral update rate
    # the real robot's latencies / servo lag (twin.latency); default off (the ideal lock-step twin),
    # ErrorSources.robot() for the paper's robot
    errors: ErrorSources = field(default_factory=ErrorSources)
    # reality gap: the trailer specimen's departures from its drawing (twin.gap; default none: the nominal MJCF)
    gap: GapConfig = field(default_factory=GapConfig)

    def __post_init__(self) -> None:
        validate(self)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _finite(name: str, v: float) -> None:
    if not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TwinConfigError(f"{name} must be a finite number, got {v!r}")


def check_payload_kg(value: float, name: str = "payload_kg", trailer: str | None = None) -> float:
    """The one range check of a payload (a config, a dataset's attribute, a bag, a flag): finite, within
    [0, PAYLOAD_MAX_KG] (the twin's plausibility bound) and, for a named trailer, at most its rating.
    Returns it as a float; TwinConfigError (one line, naming ``name``) otherwise."""
    _finite(name, value)
    try:
        specs(TwinConfig)["payload_kg"].check(name, float(value))
    except ValueError as exc:
        raise TwinConfigError(f"{exc} (the twin's plausibility bound, twin.config.PAYLOAD_MAX_KG)") from None
    if trailer is not None:
        rated = rated_payload_kg(trailer)
        if value > rated:
            raise TwinConfigError(
                f"{name} {value:g} kg is above the {trailer}'s rated payload {rated:g} kg "
                "(rated_payload_kg in its MJCF)"
            )
    return float(value)


def validate(cfg: TwinConfig) -> None:
    """Raise TwinConfigError (one line, listing what is valid) on bad input."""
    if cfg.trailer not in TRAILERS:
        raise TwinConfigError(f"unknown trailer {cfg.trailer!r}; valid: {', '.join(TRAILERS)}")
    if cfg.terrain not in TERRAINS:
        raise TwinConfigError(f"unknown terrain {cfg.terrain!r}; valid: {', '.join(TERRAINS)}")
    check_payload_kg(cfg.payload_kg, trailer=cfg.trailer)
    if len(cfg.payload_position_m) != 3:
        raise TwinConfigError(f"payload_position_m must be (x_m, y_m, z_m), got {cfg.payload_position_m!r}")
    for v in cfg.payload_position_m:
        _finite("payload_position_m", v)
    _finite("friction", cfg.friction)
    if not 0.0 < cfg.friction <= FRICTION_MAX:
        raise TwinConfigError(f"friction must be in (0, {FRICTION_MAX:g}], got {cfg.friction}")
    _finite("physics_dt_s", cfg.physics_dt_s)
    if not isinstance(cfg.limit_substeps, int) or not 1 <= cfg.limit_substeps <= 16:
        raise TwinConfigError(f"limit_substeps must be an integer in [1, 16], got {cfg.limit_substeps!r}")
    _finite("control_dt_s", cfg.control_dt_s)
    if not 0.0 < cfg.physics_dt_s <= PHYSICS_DT_MAX_S:
        raise TwinConfigError(f"physics_dt_s must be in (0, {PHYSICS_DT_MAX_S:g}] s, got {cfg.physics_dt_s}")
    n = cfg.control_dt_s / cfg.physics_dt_s
    if cfg.control_dt_s <= 0 or abs(n - round(n)) > 1e-6:
        raise TwinConfigError(
            f"control_dt_s must be a positive multiple of physics_dt_s={cfg.physics_dt_s}, got {cfg.control_dt_s}"
        )
    if len(cfg.start) != 3:
        raise TwinConfigError(f"start must be (x_m, y_m, yaw_rad), got {cfg.start!r}")
    for v in cfg.start:
        _finite("start", v)
    _finite("start_hitch_rad", cfg.start_hitch_rad)
    if abs(cfg.start_hitch_rad) >= 1.5:  # every trailer's hitch stop is below this (its MJCF)
        raise TwinConfigError(f"start_hitch_rad must be within +-1.5 rad, got {cfg.start_hitch_rad}")
    for o in cfg.obstacles:  # each record checks its own sizes (__post_init__)
        if not isinstance(o, (CircleObstacle, BoxObstacle)):
            raise TwinConfigError(f"obstacles must be CircleObstacle or BoxObstacle, got {type(o).__name__}")
    for o in cfg.dynamic:
        if not isinstance(o, DynamicObstacle):
            raise TwinConfigError(f"dynamic must hold DynamicObstacle, got {type(o).__name__}")
    for p in cfg.friction_patches:
        if not isinstance(p, FrictionPatch):
            raise TwinConfigError(f"friction_patches must hold FrictionPatch, got {type(p).__name__}")
    if cfg.lidar_beams < 360:
        raise TwinConfigError(f"lidar_beams must be >= 360, got {cfg.lidar_beams}")
    if not 0 < cfg.lidar_range_min_m < cfg.lidar_range_max_m:
        raise TwinConfigError("lidar range must satisfy 0 < lidar_range_min_m < lidar_range_max_m")
    k = 1.0 / (cfg.lidar_rate_hz * cfg.control_dt_s)
    if cfg.lidar_rate_hz <= 0 or abs(k - round(k)) > 1e-6 or round(k) < 1:
        raise TwinConfigError(
            f"lidar_rate_hz must divide the control rate {1.0 / cfg.control_dt_s:g} Hz, got {cfg.lidar_rate_hz}"
        )
    sub = cfg.control_dt_s * cfg.low_level_rate_hz
    steps = round(cfg.control_dt_s / cfg.physics_dt_s)
    if cfg.low_level_rate_hz <= 0 or abs(sub - round(sub)) > 1e-6 or steps % max(round(sub), 1) != 0:
        raise TwinConfigError(
            f"low_level_rate_hz must split the control step into whole physics steps, got {cfg.low_level_rate_hz}"
        )
    if not isinstance(cfg.errors, ErrorSources):
        raise TwinConfigError(f"errors must be a twin.latency.ErrorSources, got {type(cfg.errors).__name__}")
    cfg.errors.validate(cfg.control_dt_s)
    if cfg.push.rate_hz < 0 or cfg.push.force_n < 0 or cfg.push.duration_s < 0:
        raise TwinConfigError("push rate_hz, force_n and duration_s must be >= 0")
