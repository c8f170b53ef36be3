"""Stage 1, maps: the ground-truth `grid`, its `covering` by wall rectangles, file `loaders` (Moving AI, ROS
map_server, images, ASCII), building `mesh` slices, `procedural` layouts (labmaze), and the `catalog` that resolves
what a user types as MAP (bundled maps in ``bundled/``)."""

from mjexplore.maps.grid import GridMap
from mjexplore.maps.loaders import load_map, parse_ascii
from mjexplore.maps.procedural import maze_map, rooms_map

__all__ = ["GridMap", "load_map", "parse_ascii", "maze_map", "rooms_map"]
