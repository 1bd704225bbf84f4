"""The resolved configuration of one ``nav run``: scenario, model, loop, and every component's config.

Defaults reproduce the paper where it gives a number (10 Hz, N = 30, n_f = 3, n_c = 15, ...) and
are chosen and explained here where it does not. A scenario may override any field of any section
with a ``[nav.<section>]`` table, e.g.::

    [nav.loop]
    cruise_speed_m_s = 0.5
    [nav.mpc]
    d_safe_m = 0.15

The resolved record is written as ``config.json`` next to ``result.json`` so every run can be
regenerated.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class RunConfig:
    scenario: dict[str, Any]
    model_dir: str
    residual: bool
    rerun: bool
    loop: LoopConfig = field(default_factory=LoopConfig)
    mpc: Any = None
    planner: Any = None
    perception: Any = None
    residual_cfg: Any = None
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
    """dataclasses.replace with a one-line error naming the bad field."""
    from nav.scenario import ScenarioError

    if not overrides:
        return default
    names = {f.name for f in dataclasses.fields(default)}
    for k in overrides:
        if k not in names:
            raise ScenarioError(f"{where}: nav.{section}.{k}: unknown field "
                                f"(allowed: {', '.join(sorted(names))})")
    try:
        return dataclasses.replace(default, **overrides)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}: nav.{section}: {str(exc).splitlines()[0]}") from None


def resolve_config(scenario, model_dir: str | Path, residual: bool = True, rerun: bool = False,
                   params=None) -> RunConfig:
    """Every component's config for this scenario: defaults, then the scenario's [nav] overrides."""
    from nav.mpc import MPCConfig
    from nav.perception import PerceptionConfig
    from nav.planner import PlannerConfig
    from training.residual import ResidualConfig

    where = scenario.source or scenario.name
    ov = scenario.nav
    return RunConfig(
        scenario=scenario.to_dict(),
        model_dir=str(model_dir),
        residual=bool(residual),
        rerun=bool(rerun),
        loop=_override(LoopConfig(), ov.get("loop", {}), "loop", where),
        mpc=_override(MPCConfig(), ov.get("mpc", {}), "mpc", where),
        planner=_override(PlannerConfig(), ov.get("planner", {}), "planner", where),
        perception=_override(PerceptionConfig(), ov.get("perception", {}), "perception", where),
        residual_cfg=_override(ResidualConfig(), ov.get("residual", {}), "residual", where),
        params=params.to_dict() if params is not None else {},
    )
