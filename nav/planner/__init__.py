"""Global planner: hybrid A* for the Ackermann vehicle towing a trailer (paper Sec. III(c)); forward, with
reverse primitives for rigid-axle trailers, time-aware around tracked walkers."""

from nav.planner.config import PlannerConfig
from nav.planner.hybrid_astar import HybridAStar
from nav.planner.path import Path, trailer_goal_to_vehicle_goal


def replan_needed(planner: HybridAStar, path: Path, grid, from_index: int = 0) -> bool:
    """Module-level spelling of ``HybridAStar.replan_needed``."""
    return planner.replan_needed(path, grid, from_index)


__all__ = ["HybridAStar", "PlannerConfig", "Path", "trailer_goal_to_vehicle_goal", "replan_needed"]
