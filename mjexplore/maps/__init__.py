"""Grid maps: ground truth, file loaders and procedural generators."""

from mjexplore.maps.grid import GridMap
from mjexplore.maps.loaders import load_map, parse_ascii
from mjexplore.maps.procedural import maze_map, rooms_map

__all__ = ["GridMap", "load_map", "parse_ascii", "maze_map", "rooms_map"]
