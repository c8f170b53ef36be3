"""Stage 4, mapping: log-odds occupancy grids from LiDAR scans, merging between teammates, coverage against truth,
and the `frontiers` between known free and unknown space."""

from mjexplore.mapping.occupancy import (
    FREE,
    OCCUPANCY_MODES,
    OCCUPIED,
    UNKNOWN,
    OccupancyConfig,
    OccupancyMap,
    coverage,
    exchange_maps,
    fine_factor,
    free_truth,
    merge,
    occupancy_frame,
    reachable_free_truth,
    union_team_free,
    world_to_fractional_cell,
)

__all__ = [
    "FREE",
    "OCCUPANCY_MODES",
    "OCCUPIED",
    "UNKNOWN",
    "OccupancyConfig",
    "OccupancyMap",
    "coverage",
    "exchange_maps",
    "fine_factor",
    "free_truth",
    "merge",
    "occupancy_frame",
    "reachable_free_truth",
    "union_team_free",
    "world_to_fractional_cell",
]
