"""Typed records of what the experiments produce, and their ``metrics.json`` form.

Each record is a frozen dataclass whose :meth:`to_json` gives exactly the entry ``metrics.json``
has always had (same keys, same order, same values): the runner builds records, the file is
``Metrics.to_json()``. The layout of the file is in docs/architecture.md ("Experiments").
A task that failed is a :class:`Failure` (``{"error": line}``), a condition this twin cannot
build an :class:`Unavailable` (``{"unavailable": reason}``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


def _plain(obj: Any) -> Any:
    """A record (or a container of records) as JSON-ready Python, fields in declaration order."""
    if hasattr(obj, "to_json"):
        return obj.to_json()
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    return obj


class Record:
    """``to_json``: the fields by name, in declaration order, nested records expanded."""

    def to_json(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True)
class Failure(Record):
    error: str


@dataclass(frozen=True)
class Unavailable(Record):
    unavailable: str


@dataclass(frozen=True)
class Curves(Record):
    """RMSE of omega_zeta per prediction step k = 1..N [rad/s] of one generalization condition."""

    nominal: list[float]
    unweighted: list[float]
    weighted: list[float]  # eq. 8 with the residual's s_e
    adaptive: list[float] | None = None  # None: a metrics.json from before the adaptive weighting

    def to_json(self) -> dict:
        out = super().to_json()
        if self.adaptive is None:
            del out["adaptive"]
        return out


@dataclass(frozen=True)
class GeneralizationDetails(Record):
    """``meta.details.generalization.<condition>``."""

    ticks: int
    windows: int
    score_from_tick: int
    rmse_full_course_k1_kN: dict[str, list[float]]  # noqa: N815 - the metrics.json key
    duration_s: float
    s_e_fraction: float
    omega_std: float
    max_abs_hitch_rad: float
    residual_update_ms_median: float
    noise: dict
    errors_on: bool
    gap: str  # the evaluation twin's gap profile (twin.gap; "none": the training twin)
    cross_check_key: str  # "rmse_vs_true_k1_kN" (scored against the measurement) or "rmse_vs_measured_k1_kN"
    cross_check: dict[str, list[float]]

    def to_json(self) -> dict:
        out = super().to_json()
        out.pop("cross_check_key")
        out[self.cross_check_key] = out.pop("cross_check")
        return out


@dataclass(frozen=True)
class TrackingErrors(Record):
    """Distance of the true trailer point to the figure-8 [m] (paper Table I)."""

    mean_m: float
    std_m: float
    max_m: float


@dataclass(frozen=True)
class TrackingDetails(Record):
    """``meta.details.tracking.<trailer>/<model>``."""

    ticks: int
    completed: bool
    progress_fraction: float
    lap_time_s: float
    lap_time_nominal_s: float
    solver_failures: int
    max_abs_hitch_rad: float
    steer_rate_rms_rad_s: float
    jackknife: bool
    stalled: bool
    mpc_ms_median: float
    mpc_ms_p99: float
    s_e_fraction: float
    ref_min_radius_m: float
    ref_length_m: float
    speed_m_s: float
    payload_kg: float
    errors_on: bool
    latency_compensation: bool
    gap: str  # the evaluation twin's gap profile (twin.gap; "none": the training twin)


@dataclass(frozen=True)
class ErrorSourceRun(Record):
    """One run of the error-source ablation: the Table-I numbers and whether the lap finished."""

    mean_m: float
    std_m: float
    max_m: float
    completed: bool | None

    @classmethod
    def of(cls, errors: TrackingErrors, completed: bool | None) -> ErrorSourceRun:
        return cls(errors.mean_m, errors.std_m, errors.max_m, completed)


@dataclass(frozen=True)
class ResidualOff(Record):
    """The residual-off ablation: one transport leg with ``--residual off`` beside it with it on."""

    leg: str
    on: dict
    off: dict


@dataclass(frozen=True)
class Sensitivity(Record):
    heavy_kg: float
    light_kg: float
    trailers: dict[str, dict[str, float]]


@dataclass
class GapFree(Record):
    """``metrics.json`` ``gap_free``: the tracking and generalization runs again on the gap-free twin (the training
    twin), beside the main sections' runs on the evaluation twin's gap profile; the same entries as those sections."""

    generalization: dict[str, Curves | Failure | Unavailable] = field(default_factory=dict)
    tracking: dict[str, dict[str, TrackingErrors | Failure]] = field(default_factory=dict)


@dataclass(frozen=True)
class Meta(Record):
    model: str
    reduced: bool
    reduced_cuts: list[str]
    legs_time_limit_s: float | None
    machine: str
    workers: int
    wall_s: float
    date: str
    truth: str
    details: dict
    errors: list[str]
    gap: str = "none"  # the evaluation twin's gap profile in tracking and generalization (EvalConfig.gap)


@dataclass
class Metrics:
    """The whole of ``metrics.json`` while it is being filled in (sections in file order)."""

    generalization: dict[str, Curves | Failure | Unavailable] = field(default_factory=dict)
    tracking: dict[str, dict[str, TrackingErrors | Failure]] = field(default_factory=dict)
    transport: list[dict] | Failure = field(default_factory=list)  # nav run's result.json dicts
    ablations: dict[str, Any] = field(default_factory=dict)
    regression: list[dict] = field(default_factory=list)
    sensitivity: Sensitivity | Failure | None = None  # absent unless that section ran
    gap_free: GapFree | None = None  # absent unless the gap-free companion ran (EvalConfig.gap_free_companion)
    meta: Meta | None = None
    details: dict[str, dict[str, Any]] = field(
        default_factory=lambda: {"generalization": {}, "tracking": {}}
    )  # meta.details, filled as the runs come in

    def to_json(self) -> dict:
        out = {
            "generalization": _plain(self.generalization),
            "tracking": _plain(self.tracking),
            "transport": _plain(self.transport),
            "ablations": _plain(self.ablations),
            "regression": _plain(self.regression),
        }
        if self.gap_free is not None:
            out["gap_free"] = _plain(self.gap_free)
        if self.sensitivity is not None:
            out["sensitivity"] = _plain(self.sensitivity)
        if self.meta is not None:
            out["meta"] = _plain(self.meta)
        return out
