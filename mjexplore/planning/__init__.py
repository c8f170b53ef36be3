"""Stage 5, planning: inflated costmaps (kept per map, rebuilt around changed walls: `costmap_of`), A* paths and
the ranking searches on them."""

from mjexplore.planning.astar import (
    Path,
    astar,
    distance_field,
    first_unbeaten,
    nearest_traversable,
    path_costs_to,
    segment_is_traversable,
)
from mjexplore.planning.costmap import (Costmap, CostmapBuilder, CostmapConfig, build_costmap, coarsen, costmap_of,
                                        with_discs)

__all__ = [
    "Costmap",
    "CostmapBuilder",
    "CostmapConfig",
    "Path",
    "astar",
    "distance_field",
    "build_costmap",
    "coarsen",
    "costmap_of",
    "first_unbeaten",
    "nearest_traversable",
    "path_costs_to",
    "segment_is_traversable",
    "with_discs",
]
