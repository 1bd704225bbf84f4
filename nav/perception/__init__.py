"""Perception: scan -> occupancy grid -> DBSCAN -> enclosing obstacle circles (paper Sec. III(a))."""

from nav.perception.config import PerceptionConfig
from nav.perception.grid import OccupancyGrid
from nav.perception.perception import Perception, scan_to_world

__all__ = ["Perception", "PerceptionConfig", "OccupancyGrid", "scan_to_world"]
