"""The classes of an occupancy map's cells (`OccupancyMap.classes`): a leaf that stages reading maps import
without the map-building code. The order matters: occupied > free > unknown, so that an element-wise maximum
merges teammates' classes."""

UNKNOWN = 0
"""Class of a cell with too little evidence either way (``classes()`` value)."""
FREE = 1
"""Class of a cell the LiDAR saw through."""
OCCUPIED = 2
"""Class of a cell the LiDAR hit."""
