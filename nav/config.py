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
with its model instead of replacing fields). The parameters the MPC and the online residual share
are one :class:`twin.paper.Horizon` record that resolution builds and hands to both:

- ``N`` and ``n_c`` (eq. 8): an override in ``[nav.mpc]`` (``N``, ``n_c``) or ``[nav.residual]``
  (``horizon``, ``n_c``) sets the record's value; two overrides that disagree are refused;
- ``n_f`` and ``dt_s`` are the model checkpoint's (``model.json`` spec); an explicit
  ``[nav.mpc]`` value that differs is refused, and so is a model whose dt differs from the robot's
  control period;
- with the residual off, ``residual_cfg.steps_per_update`` is 0 (the learner never trains but still
  reports sigma_f, which scales the MPC weights).

``config.json`` shows the record under the keys a scenario sets (:data:`HORIZON_KEYS`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

from ttutil.fields import param
from ttutil.overrides import OverrideError, apply_overrides, check_override
from twin.paper import PAPER_HORIZON, Horizon
from twin.scenario import Scenario, ScenarioError

if TYPE_CHECKING:
    from nav.mpc import MPCConfig
    from nav.perception import PerceptionConfig
    from nav.planner import PlannerConfig
    from training.residual import ResidualConfig
    from twin.params import SystemParams

# The keys of the shared horizon record each section takes in a scenario's [nav.<section>] table and
# shows in config.json (key -> Horizon field); n_f and dt_s are the model's (checked, never set).
HORIZON_KEYS: dict[str, dict[str, str]] = {
    "mpc": {"N": "N", "dt_s": "dt_s", "n_f": "n_f", "n_c": "n_c"},
    "residual": {"n_c": "n_c", "horizon": "N"},
}
# RunConfig field -> its [nav.<section>] name
_SECTION_OF_FIELD = {"mpc": "mpc", "residual_cfg": "residual"}

# Sections a scenario's [nav] table may override, and the component each configures.
NAV_SECTIONS: tuple[str, ...] = ("loop", "mpc", "planner", "perception", "residual")


@dataclass(frozen=True)
class LoopConfig:
    """The receding-horizon loop around the components (paper Sec. III, V)."""

    # the paper's robot tows at walking pace; 0.8 m/s keeps a 50 m leg near a minute
    cruise_speed_m_s: float = param(0.8, "reference speed along the hybrid-A* path", unit="m/s", lo=0.0)
    goal_slowdown_m: float = param(
        3.0, "the reference speed ramps down over the last metres (the MPC brakes onto the goal)", unit="m", lo=0.0
    )
    creep_speed_m_s: float = param(0.15, "the least reference speed until the path ends", unit="m/s", lo=0.0)
    # a reference that ends on the goal pose makes l_t hold a vehicle that arrives slightly askew
    # still; driving on along the goal line lets it converge and the trailer centre pass the goal
    goal_overrun_m: float = param(
        1.0, "the reference continues this far straight past the vehicle goal", unit="m", lo=0.0
    )
    stop_speed_m_s: float = param(0.05, "|v| below this counts as standing still", unit="m/s", lo=0.0)
    stop_replan_s: float = param(3.0, "standing still this long away from the goal triggers a replan", unit="s", lo=0.0)
    # the MPC stops on its reference end within a few cm; the rest is room for noise and the speed ramp
    cusp_tolerance_m: float = param(
        0.3, "a reverse plan's next segment is taken this close to the segment's end (and |v| < stop_speed)", unit="m"
    )
    record_map_margin_m: float = param(
        4.0, "recordings crop the planner's map to the path's box plus this", unit="m", lo=0.0
    )
    # the MPC bends around moving obstacles; beyond ~2 vehicle widths the old path is a poor reference
    replan_deviation_m: float = param(1.0, "replan when the rear axle strays this far from the path", unit="m", lo=0.0)
    blocked_lookahead_m: float = param(
        10.0, "check the remaining path against the latest static map this far ahead", unit="m", lo=0.0
    )
    # hybrid A* costs tens of ms; a pedestrian crossing the path must not trigger a replan every tick
    replan_min_interval_s: float = param(1.0, "replans at most this often", unit="s", lo=0.0)
    max_plan_failures: int = param(
        4, "planning failures without progress (stall_progress_m) before giving up with no_path", lo=1
    )
    stall_s: float = param(30.0, "stalled: no progress by stall_progress_m within this time", unit="s", lo=0.0)
    stall_progress_m: float = param(
        0.5, "progress of the trailer towards the goal that resets the stall timer", unit="m"
    )
    # nav.compensation: the robot's mean delays (twin.latency.ErrorSources.robot() has them); the
    # lock-step twin has none
    comp_pose_latency_s: float = param(
        0.0, "latency compensation: the measured pose's delay (0 = off)", unit="s", lo=0.0
    )
    comp_imu_latency_s: float = param(0.0, "latency compensation: the hitch IMU's delay (0 = off)", unit="s", lo=0.0)
    comp_cmd_latency_s: float = param(0.0, "latency compensation: the command path's delay (0 = off)", unit="s", lo=0.0)
    comp_steer_lag_s: float = param(
        0.0, "the steering servo's time constant, compensated as a dead time (0 = off)", unit="s", lo=0.0
    )
    # yielding to crossing walkers (nav.loop.yielding); the MPC horizon is 3 s, a little more lets
    # it brake from cruise speed with room to spare
    yield_horizon_s: float = param(4.0, "look this far ahead along the walkers' predictions", unit="s", lo=0.0)
    yield_margin_m: float = param(
        0.3, "a walker this close to the train's side (beyond radius and half width) reaches the path", unit="m"
    )
    yield_time_margin_s: float = param(
        0.7, "wait when the train would occupy that stretch within this time of the walker", unit="s", lo=0.0
    )
    yield_stop_margin_m: float = param(0.4, "stop the vehicle's front this far short of it", unit="m", lo=0.0)
    yield_crossing_cos: float = param(
        0.7, "walkers heading within acos(this) of the path walk along it: no waiting", lo=-1.0, hi=1.0
    )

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
        out = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        for name, section in _SECTION_OF_FIELD.items():
            out[name] = section_dict(section, getattr(self, name))
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False, default=str)


def _plain(v: Any) -> Any:
    """A config value as JSON-ready data (dataclasses as dicts, arrays as lists)."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "tolist"):
        return v.tolist()
    return v


def section_dict(section: str, cfg: Any) -> dict[str, Any]:
    """``config.json``'s record of one section's config: its fields, the horizon record spliced in
    first under the section's :data:`HORIZON_KEYS` (``mpc``: ``N, dt_s, n_f, n_c``)."""
    d = _plain(cfg)
    hz = getattr(cfg, "horizon", None)
    if section in HORIZON_KEYS and isinstance(hz, Horizon):
        d.pop("horizon")
        d = {key: getattr(hz, fld) for key, fld in HORIZON_KEYS[section].items()} | d
    return d


def _horizon_overrides(section: str, table: dict[str, Any], where: str) -> dict[str, Any]:
    """Pop the horizon keys out of a section's override table: ``{Horizon field: checked value}``."""
    out: dict[str, Any] = {}
    for key, fld in HORIZON_KEYS.get(section, {}).items():
        if key in table:
            hint = type(getattr(PAPER_HORIZON, fld))
            try:
                out[fld] = check_override(
                    getattr(PAPER_HORIZON, fld), fld, table.pop(key), hint, f"{where}: nav.{section}.{key}"
                )
            except OverrideError as exc:
                raise ScenarioError(str(exc)) from None
    return out


def _override(default: Any, overrides: dict[str, Any], section: str, where: str) -> Any:
    """dataclasses.replace with every value checked by type and range first
    (:func:`ttutil.overrides.apply_overrides`); a :class:`ScenarioError` line names the bad field."""
    try:
        return apply_overrides(default, overrides, f"nav.{section}", where)
    except OverrideError as exc:
        raise ScenarioError(str(exc)) from None


def _components() -> ModuleType:
    """:mod:`nav.components`: the section records and the checkpoint reader, imported on first use."""
    # lazy: nav.mpc imports CasADi and training torch (seconds); nav run checks a scenario first
    from nav import components

    return components


def section_defaults() -> dict[str, Any]:
    """Each [nav.<section>]'s default config record."""
    c = _components()
    return {
        "loop": LoopConfig(),
        "mpc": c.MPCConfig(),
        "planner": c.PlannerConfig(),
        "perception": c.PerceptionConfig(),
        "residual": c.ResidualConfig(),
    }


def check_overrides(nav: dict[str, Any], where: str) -> None:
    """Validate a scenario's [nav.*] tables by type and range at load time (ScenarioError, one line)."""
    if not nav:
        return
    defaults = section_defaults()
    for sec, table in nav.items():
        if sec in defaults and isinstance(table, dict):
            table = dict(table)
            hz = _horizon_overrides(sec, table, where)
            if hz:
                table["horizon"] = _horizon(PAPER_HORIZON, hz, sec, where)
            _override(defaults[sec], table, sec, where)


def _horizon(base: Horizon, changes: dict[str, Any], section: str, where: str) -> Horizon:
    """``base`` with ``changes``; a bad combination is a :class:`ScenarioError` line."""
    try:
        return base.replace(**changes)
    except ValueError as exc:
        raise ScenarioError(f"{where}: nav.{section}: {exc}") from None


def model_binding(model_dir: str | os.PathLike) -> tuple[int, float]:
    """``(n_f, dt_s)`` of a nominal-model checkpoint, from its ``model.json`` (no weights loaded)."""
    c = _components()
    spec = c.read_checkpoint_info(model_dir)["spec"]
    try:
        return int(spec["n_f"]), float(spec["dt_s"])
    except (KeyError, TypeError, ValueError):
        raise c.CheckpointError(f"{model_dir}: model.json spec needs n_f and dt_s") from None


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
    where = scenario.source or scenario.name
    ov = {k: dict(v) for k, v in scenario.nav.items()}
    ov_mpc, ov_res = ov.setdefault("mpc", {}), ov.setdefault("residual", {})
    hz_mpc, hz_res = _horizon_overrides("mpc", ov_mpc, where), _horizon_overrides("residual", ov_res, where)
    keys = {sec: {fld: key for key, fld in HORIZON_KEYS[sec].items()} for sec in ("mpc", "residual")}
    for fld in ("N", "n_c"):  # one value serves the MPC and the residual
        a, b = hz_mpc.get(fld), hz_res.get(fld)
        if a is not None and b is not None and a != b:
            raise ScenarioError(
                f"{where}: nav.mpc.{keys['mpc'][fld]} = {a!r} and nav.residual.{keys['residual'][fld]} = {b!r} "
                f"disagree (one value serves the MPC and the residual; set one)"
            )
    if model_n_f is None or model_dt_s is None:
        n_f, dt_s = model_binding(model_dir)
        model_n_f = n_f if model_n_f is None else model_n_f
        model_dt_s = dt_s if model_dt_s is None else model_dt_s
    for key, want in (("n_f", int(model_n_f)), ("dt_s", float(model_dt_s))):
        if key in hz_mpc and hz_mpc[key] != want:
            raise ScenarioError(
                f"{where}: nav.mpc.{key} = {hz_mpc[key]!r} does not match the model's "
                f"{key} = {want!r} ({model_dir}); drop it or use a model trained with it"
            )
    if params is not None and abs(float(params.control_dt_s) - float(model_dt_s)) > 1e-9:
        raise ScenarioError(
            f"{where}: the model's dt_s = {model_dt_s!r} ({model_dir}) differs from the robot's "
            f"control period {params.control_dt_s!r} s"
        )
    horizon = _horizon(
        PAPER_HORIZON, {**hz_res, **hz_mpc, "n_f": int(model_n_f), "dt_s": float(model_dt_s)}, "mpc", where
    )
    ov_mpc["horizon"] = ov_res["horizon"] = horizon
    if not residual:
        ov_res = {**ov_res, "steps_per_update": 0}  # residual off: never trains, still reports sigma_f
    defaults = section_defaults()
    return RunConfig(
        scenario=scenario.to_dict(),
        model_dir=str(model_dir),
        residual=bool(residual),
        rerun=bool(rerun),
        loop=_override(defaults["loop"], ov.get("loop", {}), "loop", where),
        mpc=_override(defaults["mpc"], ov_mpc, "mpc", where),
        planner=_override(defaults["planner"], ov.get("planner", {}), "planner", where),
        perception=_override(defaults["perception"], ov.get("perception", {}), "perception", where),
        residual_cfg=_override(defaults["residual"], ov_res, "residual", where),
        params=params.to_dict() if params is not None else {},
    )


def check_stack_config(cfg: RunConfig, model_n_f: int, control_dt_s: float) -> None:
    """Refuse (ValueError, one line) a run config whose shared parameters disagree with each other
    or with the model / robot: what the stack runs is what ``config.json`` records."""
    m, r = cfg.mpc, cfg.residual_cfg
    checks = [
        ("mpc.n_f vs model n_f", m.n_f, int(model_n_f)),
        ("mpc.dt_s vs robot control_dt_s", m.dt_s, float(control_dt_s)),
    ]
    checks += [
        (f"mpc.{f} vs residual {f}", getattr(m.horizon, f), getattr(r.horizon, f)) for f in ("N", "n_c", "n_f", "dt_s")
    ]
    bad = [f"{name} {a!r} != {b!r}" for name, a, b in checks if (abs(a - b) > 1e-9 if isinstance(a, float) else a != b)]
    if not cfg.residual and r.steps_per_update != 0:
        bad.append(f"residual off but residual steps_per_update {r.steps_per_update}")
    if bad:
        raise ValueError(f"run config does not match the stack: {'; '.join(bad)} (build it with resolve_config)")
