"""Path planning: inflated costmaps and A* on them."""

from mjexplore.planning.astar import (
    Path,
    astar,
    distance_field,
    nearest_traversable,
    first_unbeaten,
    path_costs_to,
    segment_is_traversable,
)
from mjexplore.planning.costmap import Costmap, CostmapConfig, build_costmap, coarsen, with_discs

__all__ = [
    "Costmap",
    "CostmapConfig",
    "Path",
    "astar",
    "distance_field",
    "build_costmap",
    "coarsen",
    "nearest_traversable",
    "first_unbeaten",
    "path_costs_to",
    "segment_is_traversable",
    "with_discs",
]
