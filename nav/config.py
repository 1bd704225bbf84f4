"""The resolved configuration of one ``nav run``: scenario, model, loop, and every component's config.

Defaults reproduce the paper where it gives a number (10 Hz, N = 30, n_f = 3, n_c = 15, ...) and
are chosen and explained here where it does not. A scenario may override any field of any section
with a ``[nav.<section>]`` table, e.g.::

    [nav.loop]
    cruise_speed_m_s = 0.5
    [nav.mpc]
    d_safe_m = 0.15

The resolved record is written as ``config.json`` next to ``result.json`` so every run can be
regenerated; it is exactly what the stack runs with (``NavStack`` refuses a config that disagrees
with its model instead of replacing fields). Resolution derives the paper parameters that two
components share (values typed once, in ``twin.paper``):

- ``N`` and ``n_c`` (eq. 8) are one value each for the MPC and the online residual: an override in
  ``[nav.mpc]`` (``N``, ``n_c``) or ``[nav.residual]`` (``horizon``, ``n_c``) reaches both; two
  overrides that disagree are refused;
- ``n_f`` and ``dt_s`` are the model checkpoint's (``model.json`` spec); an explicit
  ``[nav.mpc]`` value that differs is refused, and so is a model whose dt differs from the robot's
  control period;
- with the residual off, ``residual_cfg.steps_per_update`` is 0 (the learner never trains but still
  reports sigma_f, which scales the MPC weights).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from twin.scenario import Scenario, ScenarioError

if TYPE_CHECKING:
    from nav.mpc import MPCConfig
    from nav.perception import PerceptionConfig
    from nav.planner import PlannerConfig
    from training.residual import ResidualConfig
    from twin.params import SystemParams

# Sections a scenario's [nav] table may override, and the component each configures.
NAV_SECTIONS: tuple[str, ...] = ("loop", "mpc", "planner", "perception", "residual")


@dataclass(frozen=True)
class LoopConfig:
    """The receding-horizon loop around the components (paper Sec. III, V)."""

    # Reference speed along the hybrid-A* path. The paper's robot tows at walking pace; 0.8 m/s
    # keeps a 50 m leg near a minute and stays well inside the vehicle's max speed.
    cruise_speed_m_s: float = 0.8
    # Ramp the reference speed down linearly over the last metres so the MPC brakes onto the goal
    # instead of overshooting it; never below creep speed until the path ends.
    goal_slowdown_m: float = 3.0
    creep_speed_m_s: float = 0.15
    # The reference path continues this far straight past the vehicle goal: a reference that ends
    # exactly on the goal pose makes the terminal cost (l_t) hold a vehicle that arrives slightly
    # off line and askew still (turning onto the goal yaw within centimetres is infeasible), while
    # driving on along the goal line lets it converge and the trailer centre pass the goal. The
    # run ends when the trailer is within the goal tolerance.
    goal_overrun_m: float = 1.0
    # Stopped short: standing still (|v| below stop_speed_m_s) for stop_replan_s away from the goal
    # triggers a replan from where the vehicle is.
    stop_speed_m_s: float = 0.05
    stop_replan_s: float = 3.0
    # A segment of a plan with reverse driving ends at a cusp: the next segment (the other direction)
    # is taken once the rear axle is this close to the segment's end and |v| < stop_speed_m_s
    # (nav.loop.planning). 0.3 m: the MPC stops on its reference end within a few cm; the rest is
    # room for the stop that sensor noise and the drive's speed ramp make less exact.
    cusp_tolerance_m: float = 0.3
    # Recordings get the planner's map at each replan, cropped to the path's bounding box plus this.
    record_map_margin_m: float = 4.0
    # Replan when the rear axle strays this far from the reference path (the MPC bends around
    # moving obstacles; beyond ~2 vehicle widths the old path is no longer a good reference).
    replan_deviation_m: float = 1.0
    # Check the remaining path against the latest static map this far ahead (m of path).
    blocked_lookahead_m: float = 10.0
    # Do not replan more often than this (hybrid A* costs tens of ms; a pedestrian crossing the
    # path must not trigger a replan every tick).
    replan_min_interval_s: float = 1.0
    # Unreachable goal: give up after this many planning failures without the trailer getting
    # closer to the goal in between (stall_progress_m), reporting failure_reason "no_path"
    # instead of waiting for the time limit.
    max_plan_failures: int = 4
    # Stalled: no progress of the trailer towards the goal by stall_progress_m within stall_s.
    stall_s: float = 30.0
    stall_progress_m: float = 0.5
    # Latency compensation of the MPC's initial state and the residual's frames (nav.compensation):
    # the robot's mean delays of the measured pose, of the hitch IMU and of the command path
    # (twin.latency.ErrorSources.robot() has them); 0 = off (the lock-step twin has no delays).
    comp_pose_latency_s: float = 0.0
    comp_imu_latency_s: float = 0.0
    comp_cmd_latency_s: float = 0.0
    # ... and the steering servo's time constant (twin.latency steer_servo_tau_s), compensated as a
    # dead time on the steering (nav.compensation); 0 = off
    comp_steer_lag_s: float = 0.0
    # Yielding to crossing walkers (nav.loop.yielding): look this far ahead in time along the
    # walkers' constant-velocity predictions (the MPC horizon is 3 s; a little more lets it brake
    # from cruise speed with room to spare) ...
    yield_horizon_s: float = 4.0
    # ... count the path as reached when a walker comes this close to the train's side (m, on top
    # of its circle radius and the train's half width), ...
    yield_margin_m: float = 0.3
    # ... wait when the train would occupy that stretch within this many seconds of the walker ...
    yield_time_margin_s: float = 0.7
    # ... and stop the vehicle's front this far short of it.
    yield_stop_margin_m: float = 0.4
    # Walkers whose heading is within acos(0.7) = 45 deg of the path's walk along it: no waiting.
    yield_crossing_cos: float = 0.7

    def __post_init__(self) -> None:
        if not self.cruise_speed_m_s > 0.0:
            raise ValueError(f"cruise_speed_m_s must be > 0 m/s, got {self.cruise_speed_m_s}")
        if not 0.0 <= self.creep_speed_m_s <= self.cruise_speed_m_s:
            raise ValueError(f"creep_speed_m_s must be in [0, cruise_speed_m_s], got {self.creep_speed_m_s}")
        if self.max_plan_failures < 1:
            raise ValueError(f"max_plan_failures must be >= 1, got {self.max_plan_failures}")
        if not self.cusp_tolerance_m > 0.0:
            raise ValueError(f"cusp_tolerance_m must be > 0 m, got {self.cusp_tolerance_m}")
        if not (self.stall_s > 0.0 and self.stop_replan_s > 0.0):
            raise ValueError("stall_s and stop_replan_s must be > 0 s")


@dataclass(frozen=True)
class RunConfig:
    """Everything one ``nav run`` runs with; ``to_dict()`` is ``config.json``. Build it with
    :func:`resolve_config` (which derives and checks the shared paper parameters)."""

    scenario: dict[str, Any]
    model_dir: str
    residual: bool
    rerun: bool
    loop: LoopConfig
    mpc: MPCConfig
    planner: PlannerConfig
    perception: PerceptionConfig
    residual_cfg: ResidualConfig
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        def conv(v: Any) -> Any:
            if dataclasses.is_dataclass(v) and not isinstance(v, type):
                return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
            if isinstance(v, dict):
                return {str(k): conv(x) for k, x in v.items()}
            if isinstance(v, (list, tuple)):
                return [conv(x) for x in v]
            if hasattr(v, "tolist"):
                return v.tolist()
            return v

        return conv(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False, default=str)


def _override(default: Any, overrides: dict[str, Any], section: str, where: str) -> Any:
    """dataclasses.replace with every value checked by type and range first
    (:func:`ttutil.overrides.apply_overrides`); a :class:`ScenarioError` line names the bad field."""
    from ttutil.overrides import OverrideError, apply_overrides

    try:
        return apply_overrides(default, overrides, f"nav.{section}", where)
    except OverrideError as exc:
        raise ScenarioError(str(exc)) from None


def section_defaults() -> dict[str, Any]:
    """Each [nav.<section>]'s default config record."""
    from nav.mpc import MPCConfig
    from nav.perception import PerceptionConfig
    from nav.planner import PlannerConfig
    from training.residual import ResidualConfig

    return {
        "loop": LoopConfig(),
        "mpc": MPCConfig(),
        "planner": PlannerConfig(),
        "perception": PerceptionConfig(),
        "residual": ResidualConfig(),
    }


def check_overrides(nav: dict[str, Any], where: str) -> None:
    """Validate a scenario's [nav.*] tables by type and range at load time (ScenarioError, one line)."""
    if not nav:
        return
    defaults = section_defaults()
    for sec, table in nav.items():
        if sec in defaults and isinstance(table, dict):
            _override(defaults[sec], table, sec, where)


def model_binding(model_dir: str | os.PathLike) -> tuple[int, float]:
    """``(n_f, dt_s)`` of a nominal-model checkpoint, from its ``model.json`` (no weights loaded)."""
    from training.checkpoint import CheckpointError, read_checkpoint_info

    spec = read_checkpoint_info(model_dir)["spec"]
    try:
        return int(spec["n_f"]), float(spec["dt_s"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError(f"{model_dir}: model.json spec needs n_f and dt_s") from None


def _shared(ov_a: dict[str, Any], key_a: str, ov_b: dict[str, Any], key_b: str, where: str) -> dict[str, Any]:
    """One value for a parameter two sections share: ``{}`` (default), or the override (both
    sections' keys), refusing two overrides that disagree."""
    a, b = ov_a.get(key_a), ov_b.get(key_b)
    if a is not None and b is not None and a != b:
        raise ScenarioError(
            f"{where}: nav.mpc.{key_a} = {a!r} and nav.residual.{key_b} = {b!r} disagree "
            f"(one value serves the MPC and the residual; set one)"
        )
    v = a if a is not None else b
    return {} if v is None else {"mpc": {key_a: v}, "residual": {key_b: v}}


def resolve_config(
    scenario: Scenario,
    model_dir: str | os.PathLike,
    residual: bool = True,
    rerun: bool = False,
    params: SystemParams | None = None,
    *,
    model_n_f: int | None = None,
    model_dt_s: float | None = None,
) -> RunConfig:
    """Every component's config for this scenario: defaults, then the scenario's [nav] overrides,
    then the shared paper parameters derived (see the module docstring). ``model_n_f`` /
    ``model_dt_s``: the model the stack predicts with; None = read from ``model_dir``'s checkpoint."""
    from nav.mpc import MPCConfig
    from nav.perception import PerceptionConfig
    from nav.planner import PlannerConfig
    from training.residual import ResidualConfig

    where = scenario.source or scenario.name
    ov = {k: dict(v) for k, v in scenario.nav.items()}
    ov_mpc, ov_res = ov.setdefault("mpc", {}), ov.setdefault("residual", {})
    for key_mpc, key_res in (("N", "horizon"), ("n_c", "n_c")):
        for sec, vals in _shared(ov_mpc, key_mpc, ov_res, key_res, where).items():
            ov[sec].update(vals)
    if model_n_f is None or model_dt_s is None:
        n_f, dt_s = model_binding(model_dir)
        model_n_f = n_f if model_n_f is None else model_n_f
        model_dt_s = dt_s if model_dt_s is None else model_dt_s
    for key, want in (("n_f", int(model_n_f)), ("dt_s", float(model_dt_s))):
        if key in ov_mpc and ov_mpc[key] != want:
            raise ScenarioError(
                f"{where}: nav.mpc.{key} = {ov_mpc[key]!r} does not match the model's "
                f"{key} = {want!r} ({model_dir}); drop it or use a model trained with it"
            )
        ov_mpc[key] = want
    if params is not None and abs(float(params.control_dt_s) - float(model_dt_s)) > 1e-9:
        raise ScenarioError(
            f"{where}: the model's dt_s = {model_dt_s!r} ({model_dir}) differs from the robot's "
            f"control period {params.control_dt_s!r} s"
        )
    if not residual:
        ov_res = {**ov_res, "steps_per_update": 0}  # residual off: never trains, still reports sigma_f
    return RunConfig(
        scenario=scenario.to_dict(),
        model_dir=str(model_dir),
        residual=bool(residual),
        rerun=bool(rerun),
        loop=_override(LoopConfig(), ov.get("loop", {}), "loop", where),
        mpc=_override(MPCConfig(), ov_mpc, "mpc", where),
        planner=_override(PlannerConfig(), ov.get("planner", {}), "planner", where),
        perception=_override(PerceptionConfig(), ov.get("perception", {}), "perception", where),
        residual_cfg=_override(ResidualConfig(), ov_res, "residual", where),
        params=params.to_dict() if params is not None else {},
    )


def check_stack_config(cfg: RunConfig, model_n_f: int, control_dt_s: float) -> None:
    """Refuse (ValueError, one line) a run config whose shared parameters disagree with each other
    or with the model / robot: what the stack runs is what ``config.json`` records."""
    m, r = cfg.mpc, cfg.residual_cfg
    bad = [
        f"{name} {a!r} != {b!r}"
        for name, a, b in (
            ("mpc.n_f vs model n_f", m.n_f, int(model_n_f)),
            ("mpc.dt_s vs robot control_dt_s", m.dt_s, float(control_dt_s)),
            ("mpc.n_c vs residual n_c", m.n_c, r.n_c),
            ("mpc.N vs residual horizon", m.N, r.horizon),
        )
        if (abs(a - b) > 1e-9 if isinstance(a, float) else a != b)
    ]
    if not cfg.residual and r.steps_per_update != 0:
        bad.append(f"residual off but residual steps_per_update {r.steps_per_update}")
    if bad:
        raise ValueError(f"run config does not match the stack: {'; '.join(bad)} (build it with resolve_config)")
