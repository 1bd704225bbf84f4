"""The resolved configuration of a dataset: everything needed to regenerate it bit for bit.

Defaults reproduce the paper's data collection (Sec. VI-B): 40 remote-controlled trajectories of
about 1500 steps at 10 Hz, towing the platform trolley or the flight case under varying payloads,
floor friction, speeds and turning radii. Payloads heavier than ``TRAINING_PAYLOAD_MAX_KG`` are kept
out of the default training set for the "beyond training" evaluation (``EVAL_HEAVY_PAYLOADS_KG``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from twin import TERRAINS, TRAILERS, paper
from twin.config import FRICTION_MAX, check_payload_kg
from twin.errors import TwinConfigError
from twin.trailers import rated_payload_kg

from .excitation import ExcitationConfig

TRAINING_TRAILERS: tuple[str, ...] = ("platform_trolley", "flight_case")  # paper Sec. VI-B
TRAINING_PAYLOADS_KG: tuple[float, ...] = (0.0, 5.0, 10.0, 15.0, 20.0)
TRAINING_PAYLOAD_MAX_KG: float = max(TRAINING_PAYLOADS_KG)
EVAL_HEAVY_PAYLOADS_KG: tuple[float, ...] = (30.0, 40.0)  # beyond the training maximum
# Plausibility bounds (refused by validate(), one line):
# - steps: one hour of driving at 10 Hz. A trajectory is held in memory until it is written
#   (~0.5 kB per step with its attributes); 1e11 steps ran the machine out of memory.
STEPS_MAX: int = 36_000
# - trajectories: 100 000 x 1500 steps is ~75 GB of HDF5; more is a typo, not a dataset.
TRAJECTORIES_MAX: int = 100_000


class DatagenConfigError(ValueError):
    """A bad dataset configuration. The message is one line naming the field and what is valid."""


@dataclass(frozen=True)
class RandomisationConfig:
    """Per-trajectory randomisation of the twin (each draw is recorded in the trajectory attrs)."""

    friction_range: tuple[float, float] = (0.5, 1.0)  # floor sliding friction coefficient
    terrains: tuple[str, ...] = ("flat", "bumpy")  # floors drawn from (weights below)
    # bumpy is a robustness condition and costs ~3x the physics time of flat floor per second
    terrain_weights: tuple[float, ...] = (0.9, 0.1)
    push_probability: float = 0.3  # share of trajectories with random pushes on the trailer
    push_rate_hz_range: tuple[float, float] = (0.05, 0.2)  # Poisson rate of pushes when enabled
    push_force_n_range: tuple[float, float] = (10.0, 40.0)  # peak force of each push
    push_duration_s: float = 0.3
    friction_patch_probability: float = 0.3  # share of trajectories with floor patches
    friction_patches_max: int = 4
    friction_patch_size_m_range: tuple[float, float] = (3.0, 8.0)  # square side
    friction_patch_range: tuple[float, float] = (0.3, 1.0)  # patch friction coefficient
    noise_scale_range: tuple[float, float] = (0.5, 1.5)  # multiplies the twin's default sensor noise
    start_yaw_random: bool = True  # initial heading uniform in (-pi, pi]
    # payload placement (TwinConfig.payload_position_m): x, y uniform within this fraction of the deck's half
    # length / half width around the mount, the stack's base height uniform in the range. Narrower than the
    # evaluation's beyond-training placement (experiments: 0.44 / 0.5 of the trolley deck, 0.3 m high).
    payload_position_fraction: float = 0.3
    payload_height_m_range: tuple[float, float] = (0.0, 0.1)


@dataclass(frozen=True)
class DatagenConfig:
    trajectories: int = 40  # rollouts in the dataset
    steps: int = 1500  # control ticks per trajectory
    trailers: tuple[str, ...] = TRAINING_TRAILERS  # trailers, cycled over the trajectories
    payloads_kg: tuple[float, ...] = TRAINING_PAYLOADS_KG  # payloads, cycled over the trajectories
    seed: int = 0  # seed of every draw (excitation, randomisation, twin)
    control_dt_s: float = paper.CONTROL_DT_S  # paper: 10 Hz
    physics_dt_s: float | None = None  # None: the twin's default
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)  # teleoperator excitation (ExcitationConfig)
    randomisation: RandomisationConfig = field(default_factory=RandomisationConfig)  # per-trajectory randomisation
    # jackknife / collision handling: cut the trajectory `cut_margin_s` before the event if at
    # least `min_keep_fraction` of it remains, otherwise regenerate (new excitation seed, same
    # conditions), at most `max_attempts` times in all; then keep the longest cut.
    max_attempts: int = 4
    cut_margin_s: float = 2.0
    min_keep_fraction: float = 0.5
    min_keep_steps: int = 40  # shorter remains are dropped (no full training window fits)

    def __post_init__(self) -> None:
        # normalise sequences (a list from JSON or argparse) to tuples so the config stays hashable
        for name in ("trailers", "payloads_kg"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        self.validate()

    def validate(self) -> None:
        if isinstance(self.trajectories, bool) or not isinstance(self.trajectories, int) or self.trajectories <= 0:
            raise DatagenConfigError(f"trajectories must be a positive integer, got {self.trajectories!r}")
        if self.trajectories > TRAJECTORIES_MAX:
            raise DatagenConfigError(
                f"trajectories must be <= {TRAJECTORIES_MAX} (datagen.config.TRAJECTORIES_MAX), got {self.trajectories}"
            )
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps <= 0:
            raise DatagenConfigError(f"steps must be a positive integer, got {self.steps!r}")
        if self.steps > STEPS_MAX:
            raise DatagenConfigError(
                f"steps must be <= {STEPS_MAX} (one hour at 10 Hz, datagen.config.STEPS_MAX), got {self.steps}"
            )
        if not self.trailers:
            raise DatagenConfigError(f"trailers is empty; valid: {', '.join(TRAILERS)}")
        for t in self.trailers:
            if t not in TRAILERS:
                raise DatagenConfigError(f"unknown trailer '{t}'; valid: {', '.join(TRAILERS)}")
        if not self.payloads_kg:
            raise DatagenConfigError("payloads_kg is empty; give at least one payload in kg")
        for p in self.payloads_kg:
            if isinstance(p, bool) or not isinstance(p, (int, float)):
                raise DatagenConfigError(f"payload {p!r} kg is invalid; payloads are numbers in kg")
            try:
                check_payload_kg(p, "payload")  # the twin's one range check
            except TwinConfigError as exc:
                raise DatagenConfigError(str(exc)) from None
        for t in self.trailers:
            rated = rated_payload_kg(t)
            if max(self.payloads_kg) > rated:
                raise DatagenConfigError(
                    f"payload {max(self.payloads_kg):g} kg is above the {t}'s rated payload {rated:g} kg "
                    "(rated_payload_kg in its MJCF); drop the payload or the trailer"
                )
        if not isinstance(self.seed, int) or self.seed < 0:
            raise DatagenConfigError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not self.control_dt_s > 0.0:
            raise DatagenConfigError(f"control_dt_s must be positive, got {self.control_dt_s!r}")
        if self.physics_dt_s is not None and not 0.0 < self.physics_dt_s <= self.control_dt_s:
            raise DatagenConfigError(f"physics_dt_s must be in (0, control_dt_s], got {self.physics_dt_s!r}")
        r = self.randomisation
        lo, hi = r.friction_range
        if not 0.0 < lo <= hi <= FRICTION_MAX:
            raise DatagenConfigError(f"friction_range {r.friction_range} must satisfy 0 < lo <= hi <= {FRICTION_MAX:g}")
        for t in r.terrains:
            if t not in TERRAINS:
                raise DatagenConfigError(f"unknown terrain '{t}'; valid: {', '.join(TERRAINS)}")
        if (
            len(r.terrain_weights) != len(r.terrains)
            or min(r.terrain_weights, default=0) < 0
            or sum(r.terrain_weights) <= 0
        ):
            raise DatagenConfigError("terrain_weights must be one non-negative weight per terrain")
        if not 0.0 <= r.push_probability <= 1.0:
            raise DatagenConfigError(f"push_probability must be in [0, 1], got {r.push_probability}")
        for name in ("push_rate_hz_range", "push_force_n_range", "friction_patch_size_m_range", "friction_patch_range"):
            lo, hi = getattr(r, name)
            if not 0.0 <= lo <= hi:
                raise DatagenConfigError(f"{name} {getattr(r, name)} must satisfy 0 <= lo <= hi")
        if not 0.0 <= r.friction_patch_probability <= 1.0 or r.friction_patches_max < 0:
            raise DatagenConfigError("friction_patch_probability must be in [0, 1], friction_patches_max >= 0")
        if not 0.0 <= r.payload_position_fraction <= 1.0:
            raise DatagenConfigError(f"payload_position_fraction must be in [0, 1], got {r.payload_position_fraction}")
        if not 0.0 <= r.payload_height_m_range[0] <= r.payload_height_m_range[1] <= 0.5:
            raise DatagenConfigError(
                f"payload_height_m_range {r.payload_height_m_range} must satisfy 0 <= lo <= hi <= 0.5"
            )
        if not 0.0 <= r.noise_scale_range[0] <= r.noise_scale_range[1]:
            raise DatagenConfigError(f"noise_scale_range {r.noise_scale_range} must satisfy 0 <= lo <= hi")
        if self.max_attempts < 1:
            raise DatagenConfigError("max_attempts must be >= 1")
        if not 0.0 <= self.min_keep_fraction <= 1.0:
            raise DatagenConfigError("min_keep_fraction must be in [0, 1]")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DatagenConfig:
        """Inverse of :meth:`to_dict` (e.g. the ``config`` JSON at a dataset's root)."""
        d = dict(d)
        exc_kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.pop("excitation", {}).items()}
        exc = ExcitationConfig(**exc_kw)
        rnd_kw: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in d.pop("randomisation", {}).items()
        }
        rnd = RandomisationConfig(**rnd_kw)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise DatagenConfigError(f"unknown config field(s): {', '.join(unknown)}")
        return cls(excitation=exc, randomisation=rnd, **d)


__all__ = [
    "DatagenConfig",
    "DatagenConfigError",
    "EVAL_HEAVY_PAYLOADS_KG",
    "RandomisationConfig",
    "TRAINING_PAYLOADS_KG",
    "TRAINING_PAYLOAD_MAX_KG",
    "TRAINING_TRAILERS",
]
