"""Path planning: inflated costmaps and A* on them."""

from mjexplore.planning.astar import (
    Path,
    astar,
    distance_field,
    first_unbeaten,
    nearest_traversable,
    path_costs_to,
    segment_is_traversable,
)
from mjexplore.planning.costmap import Costmap, CostmapBuilder, CostmapConfig, build_costmap, coarsen, with_discs

__all__ = [
    "Costmap",
    "CostmapBuilder",
    "CostmapConfig",
    "Path",
    "astar",
    "distance_field",
    "build_costmap",
    "coarsen",
    "first_unbeaten",
    "nearest_traversable",
    "path_costs_to",
    "segment_is_traversable",
    "with_discs",
]
