"""Path planning: inflated costmaps and A* on them."""

from mjexplore.planning.astar import Path, astar, distance_field, nearest_traversable, segment_is_traversable
from mjexplore.planning.costmap import Costmap, CostmapConfig, build_costmap

__all__ = [
    "Costmap",
    "CostmapConfig",
    "Path",
    "astar",
    "distance_field",
    "build_costmap",
    "nearest_traversable",
    "segment_is_traversable",
]
