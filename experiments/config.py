"""Configuration of ``make evaluate`` (paper Sec. VI-C, VI-D).

Every number the experiments depend on lives here, with the reason it was chosen, and the resolved
config is written to ``reports/eval_config.json`` next to the metrics so a run can be regenerated.
Defaults reproduce the paper's protocol; :func:`reduced_config` is the short variant run by
``make test``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from datagen.config import TRAINING_PAYLOAD_MAX_KG
from twin.gap import GapConfig
from twin.gap import load as load_gap
from twin.latency import ErrorSources
from twin.paper import PAPER_HORIZON, Horizon, HorizonView

# The sections of ``python -m experiments --only`` (and of REPORT.md), in the order they run.
SECTIONS: tuple[str, ...] = ("generalization", "tracking", "transport", "ablations", "sensitivity")

# Paper's numbers, for REPORT.md (Table I in metres; Sec. VI-A MPC time; Sec. VI-D legs).
PAPER_TRACKING: dict[str, dict[str, dict[str, float]]] = {
    "platform_trolley": {
        "nominal": {"mean_m": 0.16, "std_m": 0.08, "max_m": 0.36},
        "weighted": {"mean_m": 0.06, "std_m": 0.07, "max_m": 0.16},
    },
    "flight_case": {
        "nominal": {"mean_m": 0.22, "std_m": 0.07, "max_m": 0.35},
        "weighted": {"mean_m": 0.16, "std_m": 0.06, "max_m": 0.25},
    },
}
PAPER_MPC_MS: float = 20.0  # "approximately 20 ms" with ACADOS on an i7-1165G7
PAPER_TRANSPORT_SUCCESS: tuple[int, int] = (4, 4)


@dataclass(frozen=True)
class Condition:
    """One generalization condition (paper Fig. 'generalization' (a)-(f), then ours (g)-(j))."""

    name: str
    trailer: str
    payload_kg: float
    label: str  # panel title
    trained: bool  # trailer type and payload inside the training distribution
    paper: bool = True  # one of the paper's six
    payload_offset_m: tuple[float, float] = (0.0, 0.0)  # (x towards the hitch, y left) from the mount
    payload_height_m: float | None = None  # height of the plate stack's base above the mount
    turn_friction: float | None = None  # floor friction on the turns (FrictionPatch), None: uniform
    push_rate_hz: float = 0.0  # random pushes on the trailer (PushConfig)
    push_force_n: float = 0.0


# light: inside the 0..20 kg training range; heavy: twice its maximum; suitcase and storage box were
# never in the training set (paper Sec. VI-C). 10 kg for the untrained trailers: a packed case.
CONDITIONS: tuple[Condition, ...] = (
    Condition("trolley_light", "platform_trolley", 10.0, "(a) platform trolley, 10 kg", True),
    Condition("trolley_heavy", "platform_trolley", 40.0, "(b) platform trolley, 40 kg", False),
    Condition("flight_case_light", "flight_case", 10.0, "(c) flight case, 10 kg", True),
    Condition("flight_case_heavy", "flight_case", 40.0, "(d) flight case, 40 kg", False),
    Condition("suitcase", "suitcase", 10.0, "(e) suitcase, 10 kg", False),
    Condition("storage_box", "storage_box", 10.0, "(f) storage box, 10 kg", False),
    # ours, beyond training (never in `make datagen`):
    # (g) 1.5x the training maximum on the platform trolley, placed off-centre (0.2 m back, 0.15 m
    #     to the side: inside the 0.9 x 0.6 m deck) and high (0.3 m: a stacked load); `make datagen`
    #     places plates within 0.3 of the deck's half extents (0.135 m, 0.09 m here), 0-0.1 m high
    Condition(
        "payload_offcentre_high",
        "platform_trolley",
        1.5 * TRAINING_PAYLOAD_MAX_KG,
        f"(g) trolley, {1.5 * TRAINING_PAYLOAD_MAX_KG:.0f} kg off-centre, high",
        False,
        paper=False,
        payload_offset_m=(-0.2, 0.15),
        payload_height_m=0.3,
    ),
    # (h) a polished / wet floor on every turn: friction 0.25 (vs 0.8 elsewhere), a square patch
    #     around each turn of the course (the training floors are 0.5-1.0, uniform)
    Condition(
        "low_friction_turns",
        "flight_case",
        10.0,
        "(h) flight case, mu 0.25 on the turns",
        False,
        paper=False,
        turn_friction=0.25,
    ),
    # (i) the luggage cart, a trailer never trained on (its own asset)
    Condition("luggage_cart", "luggage_cart", 10.0, "(i) luggage cart, 10 kg", False, paper=False),
    # (j) pushes on the trailer: 40 N for 0.3 s, on average every 5 s (a person bumping the load)
    Condition(
        "pushes",
        "platform_trolley",
        10.0,
        "(j) trolley, 10 kg, pushed",
        False,
        paper=False,
        push_rate_hz=0.2,
        push_force_n=40.0,
    ),
)
CONDITION_NAMES: tuple[str, ...] = tuple(c.name for c in CONDITIONS)


@dataclass(frozen=True)
class TurnCourse:
    """The open-loop 'several 90 deg turns' drive of the generalization experiment.

    Straights alternate with 90 deg turns of the vehicle at a fixed radius; the turn directions
    below trace S-bends and a U so the trailer sees both hitch directions, recoveries from each,
    and a sustained turn (where castor trailers slip most, paper Sec. VI-C).
    Speed 0.6 m/s is a walking-pace transport speed, inside the training excitation.
    """

    speed_m_s: float = 0.6  # drive speed (walking pace, inside the training excitation)
    turn_radius_m: float = 1.6  # > 2x the HUNTER's minimum (~0.75 m): a turn the trailer can follow
    straight_s: float = 4.0  # long enough for the trailer to straighten out behind the vehicle
    lead_in_s: float = 4.0  # straight drive before the first turn (the residual starts from e = 0)
    turns: tuple[int, ...] = (1, -1, -1, 1, 1, 1)  # +1 left, -1 right: an S, a reversed S, a U; 6 x 90 deg
    speed_changes: bool = True  # slow down to 60 % in every second turn (speed variety)


@dataclass(frozen=True)
class FigureEight:
    """Trailer reference for the tracking experiment (paper Table I): Gerono lemniscate
    ``x = a sin(s), y = b sin(s) cos(s)``, re-parameterised to constant speed."""

    # 24 m x 8 m, 62 m per lap; tightest radius of curvature 3.0 m (near the lobe ends), 4x the
    # vehicle's minimum turning radius, so that the lap tests tracking, not the hitch limit
    # (docs/experiments.md "Why the figure-8 is 24 m x 8 m").
    a_m: float = 12.0  # half width
    b_m: float = 8.0  # lobe height scale (lobe half-height b / 2)
    speed_m_s: float = 0.6  # walking-pace transport speed: one lap in ~105 s
    laps: float = 1.0


@dataclass(frozen=True)
class EvalConfig(HorizonView):
    horizon: Horizon = PAPER_HORIZON  # N (Sec. VI-A) and n_c (eq. 8 cut-off, Sec. VI-B): the shared record
    n_c_ablation: tuple[int, ...] = (
        5,
        PAPER_HORIZON.n_c,
        PAPER_HORIZON.N,
    )  # eq. 8 cut-offs compared in the n_c ablation
    # Generalization scoring starts at this tick: the first n_t = 200 ticks (20 s: the lead-in and
    # the first two turns) are the online residual's warm-up, driven and learned from but not scored,
    # as in navigation, where the residual has been learning since the robot set off (why:
    # docs/experiments.md "Why scoring starts at tick 200"). The full-course RMSE (from tick n_f) is kept in
    # metrics.json's meta.details.<condition>.rmse_full_course_k1_kN. 0 scores every tick.
    score_from_tick: int = 200
    conditions: tuple[str, ...] = CONDITION_NAMES
    course: TurnCourse = field(default_factory=TurnCourse)
    eight: FigureEight = field(default_factory=FigureEight)
    tracking_trailers: tuple[str, ...] = ("platform_trolley", "flight_case")
    tracking_models: tuple[str, ...] = ("nominal", "weighted", "adaptive")
    tracking_payload_kg: float = 10.0
    # The robot's error sources (twin.latency) in tracking, transport and generalization: the
    # paper's robot has them, the ideal lock-step twin does not. ErrorSources() switches all off.
    errors: ErrorSources = field(default_factory=ErrorSources.robot)
    # the stack's latency compensation (nav.compensation) with the sources' mean delays
    latency_compensation: bool = True
    # ... including the steering servo's lag, as a dead time of steer_servo_tau_s on the steering
    # (nav.compensation); False compensates the delays only (the servo-lag ablation)
    servo_compensation: bool = True
    # The evaluation twin's reality gap (twin.gap) in tracking and generalization: the nominal model was trained on
    # gap-free twins (make datagen), the trailer that evaluates it is a specimen drawn from this profile with the
    # twin's seed, as the paper's real trolley was not the one its data came from. GapConfig() (none): the
    # training twin itself.
    gap: GapConfig = field(default_factory=lambda: load_gap("typical"))
    # the same tracking and generalization runs on the gap-free twin beside them (metrics.json "gap_free"; only
    # when the gap is not none)
    gap_free_companion: bool = True
    # Ablation of the gap in tracking (trailer, model): the lap with each of the profile's mechanisms off in turn
    # (twin.gap.EFFECTS), beside all on (the tracking run) and the gap-free run; () skips it. The nominal model: the
    # one the gap makes wrong; the flight case beside the trolley: its four castors carry most of the mechanisms
    # (docs/twin.md "Reality gap": the typical specimen turns it 6-10 deg off the nominal twin, the trolley < 1 deg)
    gap_ablation: tuple[tuple[str, str], ...] = (("platform_trolley", "nominal"), ("flight_case", "nominal"))
    # Ablation of the error sources in tracking (trailer, model): all on, each group off
    # (ErrorSources.GROUPS), all off, and compensation off; () skips it.
    error_ablation: tuple[tuple[str, str], ...] = (("platform_trolley", "weighted"),)
    # "Within noise": paired moving-block bootstrap over the scored windows (blocks of this many
    # ticks, ~ one turn and a straight of the course), resampled this many times (seeded): the
    # noise of a difference of two curves at step k is the bootstrap standard deviation of the
    # difference of their RMSEs; "within noise" is <= 2 of them.
    noise_block_ticks: int = 50
    noise_reps: int = 400
    legs_glob: str = "scenarios/leg*.toml"
    # the navigation regression courses, run like the legs (with the error sources on); no Rerun
    # recordings; "" skips them (the reduced run)
    regression_glob: str = "scenarios/nav_*.toml"
    legs_time_limit_s: float | None = None  # None: the scenario's own limit
    rerun: bool = True
    friction: float = 0.8
    seed: int = 0
    truth: str = "measured"  # compare predictions to the measured omega_zeta (as the paper's robot can)
    ablations: bool = True
    ablation_data: str = "data/rollouts.h5"
    ablation_epochs: int | None = None  # None: the training package's quick-ablation default
    # payload sensitivity of the twin (twin.sensitivity): RMS differences heavy vs light on its fixed
    # course, per trailer (() = every trailer) -> reports/payload_sensitivity.{md,json}
    sensitivity_heavy_kg: float = 60.0
    sensitivity_light_kg: float = 10.0
    sensitivity_trailers: tuple[str, ...] = ()
    reduced: bool = False

    @property
    def horizon_n(self) -> int:
        """The horizon's N."""
        return self.horizon.N

    def to_dict(self) -> dict:
        """``eval_config.json``: the horizon as its ``horizon_n`` and ``n_c`` keys, first, as always."""
        d = dataclasses.asdict(self)
        d.pop("horizon")
        return {"horizon_n": self.horizon_n, "n_c": self.n_c, **d}


def _short(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "on" if v else "off"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (tuple, list)):
        return ",".join(_short(x) for x in v) if v else "none"
    return str(v) if v != "" else "none"


# what an empty / None default of the full run means
_FULL_MEANS = {"legs_time_limit_s": "each scenario's own", "sensitivity_trailers": "every trailer"}


def reduced_cuts(cfg: EvalConfig) -> list[str]:
    """What a reduced run cut, field by field against the full run's defaults (``EvalConfig()``):
    ``"legs_time_limit_s 25 (full: none)"``; nested records by their changed fields."""
    full = EvalConfig(seed=cfg.seed)
    out: list[str] = []

    def diff(a: Any, b: Any, name: str) -> None:
        if a == b:
            return
        if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b) and type(a) is type(b):
            for f in dataclasses.fields(a):
                diff(getattr(a, f.name), getattr(b, f.name), f"{name}.{f.name}")
            return
        if name == "conditions":
            out.append(f"conditions {_short(a)} ({len(a)} of {len(b)})")
            return
        full_text = _FULL_MEANS.get(name, _short(b)) if b in (None, (), "") else _short(b)
        out.append(f"{name} {_short(a)} (full: {full_text})")

    for f in dataclasses.fields(cfg):
        if f.name not in ("reduced", "rerun"):
            diff(getattr(cfg, f.name), getattr(full, f.name), f.name)
    return out


def reduced_config(**overrides) -> EvalConfig:
    """The pipeline check run inside ``make test``: short drives, two conditions, one short leg."""
    base: dict[str, Any] = dict(
        conditions=("trolley_light", "flight_case_heavy"),
        course=TurnCourse(lead_in_s=3.0, straight_s=3.0, turns=(1, -1)),
        score_from_tick=60,
        eight=FigureEight(laps=0.3),
        tracking_trailers=("platform_trolley",),
        error_ablation=(),
        gap_ablation=(),
        noise_reps=50,
        legs_glob="scenarios/leg*.toml",
        regression_glob="",
        legs_time_limit_s=25.0,
        rerun=False,
        ablations=False,
        sensitivity_trailers=("platform_trolley",),
        reduced=True,
    )
    base.update(overrides)
    return EvalConfig(**base)
