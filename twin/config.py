"""Typed, frozen configuration of one twin (defaults reproduce the paper's setup, Sec. VI-A)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from twin import TERRAINS, TRAILERS, paper
from twin.errors import TwinConfigError
from twin.gap import GapConfig
from twin.latency import ErrorSources
from twin.names import rated_payload_kg

# Physical plausibility bounds (refused at validation, one line naming the value):
# - payload: each trailer's own rating (<numeric rated_payload_kg> in its MJCF, twin.names.rated_payload_kg)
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


@dataclass(frozen=True)
class CircleObstacle:
    x: float
    y: float
    r: float
    height_m: float = 1.0


@dataclass(frozen=True)
class BoxObstacle:
    x: float
    y: float
    yaw: float
    length: float
    width: float
    height_m: float = 1.0


@dataclass(frozen=True)
class DynamicObstacle:
    """A cylinder (e.g. a pedestrian) moving at constant speed along waypoints (mocap body)."""

    r: float
    speed: float
    waypoints: tuple[tuple[float, float], ...]
    loop: bool = True
    height_m: float = 1.7


@dataclass(frozen=True)
class FrictionPatch:
    """Axis-aligned floor region [x_min, x_max] x [y_min, y_max] with its own friction coefficient."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    friction: float


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise (1-sigma). Defaults: SLAM-grade pose (DLIO), hitch IMU, encoder, LiDAR."""

    pose_xy_m: float = 0.01
    pose_yaw_rad: float = 0.005
    pose_drift_m_per_sqrt_s: float = 0.002  # random-walk drift of the SLAM pose
    imu_yaw_rad: float = 0.005
    imu_yaw_bias_rad_per_sqrt_s: float = 0.001  # random-walk yaw bias of the hitch IMU
    imu_yaw_rate_rad_s: float = 0.01
    hitch_angle_rad: float = 0.005
    wheel_speed_m_s: float = 0.01
    steer_rad: float = 0.005
    lidar_range_m: float = 0.01

    @staticmethod
    def zero() -> NoiseConfig:
        return NoiseConfig(**{f.name: 0.0 for f in dataclasses.fields(NoiseConfig)})


@dataclass(frozen=True)
class PushConfig:
    """Random horizontal pushes on the trailer body (Poisson arrivals), applied via xfrc_applied."""

    rate_hz: float = 0.0  # mean pushes per second; 0 disables
    force_n: float = 30.0  # peak force magnitude
    duration_s: float = 0.3


@dataclass(frozen=True)
class TwinConfig:
    trailer: str = "platform_trolley"
    payload_kg: float = 0.0
    friction: float = 0.8  # tyre/floor friction coefficient
    terrain: str = "flat"
    obstacles: tuple = ()
    dynamic: tuple = ()
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rear-axle x, y, yaw; trailer straight behind
    start_hitch_rad: float = 0.0  # ... unless swung out by this hitch angle theta = psi - zeta (rad)
    seed: int = 0
    physics_dt_s: float = PHYSICS_DT_S
    limit_substeps: int = LIMIT_SUBSTEPS  # physics steps per step near the limits (1: none)
    control_dt_s: float = paper.CONTROL_DT_S
    lidar: bool = True
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    push: PushConfig = field(default_factory=PushConfig)
    friction_patches: tuple = ()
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


def validate(cfg: TwinConfig) -> None:
    """Raise TwinConfigError (one line, listing what is valid) on bad input."""
    if cfg.trailer not in TRAILERS:
        raise TwinConfigError(f"unknown trailer {cfg.trailer!r}; valid: {', '.join(TRAILERS)}")
    if cfg.terrain not in TERRAINS:
        raise TwinConfigError(f"unknown terrain {cfg.terrain!r}; valid: {', '.join(TERRAINS)}")
    _finite("payload_kg", cfg.payload_kg)
    if cfg.payload_kg < 0:
        raise TwinConfigError(f"payload_kg must be >= 0 kg, got {cfg.payload_kg}")
    if cfg.payload_kg > PAYLOAD_MAX_KG:
        raise TwinConfigError(
            f"payload_kg must be <= {PAYLOAD_MAX_KG:g} kg (the twin's plausibility bound, "
            f"twin.config.PAYLOAD_MAX_KG), got {cfg.payload_kg:g}"
        )
    rated = rated_payload_kg(cfg.trailer)
    if cfg.payload_kg > rated:
        raise TwinConfigError(
            f"payload_kg {cfg.payload_kg:g} kg is above the {cfg.trailer}'s rated payload {rated:g} kg "
            f"(rated_payload_kg in its MJCF)"
        )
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
    for o in cfg.obstacles:
        if not isinstance(o, (CircleObstacle, BoxObstacle)):
            raise TwinConfigError(f"obstacles must be CircleObstacle or BoxObstacle, got {type(o).__name__}")
        if isinstance(o, CircleObstacle) and not o.r > 0:
            raise TwinConfigError(f"circle obstacle radius must be > 0 m, got {o.r}")
        if isinstance(o, BoxObstacle) and not (o.length > 0 and o.width > 0):
            raise TwinConfigError(f"box obstacle length and width must be > 0 m, got {o.length} x {o.width}")
    for o in cfg.dynamic:
        if not isinstance(o, DynamicObstacle):
            raise TwinConfigError(f"dynamic must hold DynamicObstacle, got {type(o).__name__}")
        if not o.r > 0 or o.speed < 0 or len(o.waypoints) < 1:
            raise TwinConfigError("dynamic obstacle needs r > 0 m, speed >= 0 m/s and at least one waypoint")
    for p in cfg.friction_patches:
        if not isinstance(p, FrictionPatch) or not (p.x_max > p.x_min and p.y_max > p.y_min and 0 < p.friction <= 2):
            raise TwinConfigError(f"friction patch needs x_max > x_min, y_max > y_min, friction in (0, 2]: {p!r}")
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
