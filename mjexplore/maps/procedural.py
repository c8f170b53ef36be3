"""Seeded procedural maps for training variety: mazes and rooms-with-corridors from dm_control's ``labmaze``, and
open halls with clutter (``hall_map``), the open, game-level kind of map where information gain does best.

labmaze draws on a lattice whose odd rows and columns are corridor lines and whose even ones are wall lines
(rooms span both). Scaling the two kinds separately (odd lines -> ``corridor_width_cells``, even lines ->
``wall_thickness_cells``) gives corridors wide enough for a robot without doubling the walls, and keeps the
lattice's topology exactly, since repeating rows and columns never joins or splits free regions.
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy import ndimage

from mjexplore.errors import MapError
from mjexplore.maps.grid import GridMap
from mjexplore.maps.loaders import real_or_none

MAX_SEED = 2**31 - 1
"""labmaze takes a signed 32-bit seed; larger seeds are refused rather than silently folded onto others."""


def maze_map(
    seed: int,
    rows_cells: int = 32,
    cols_cells: int = 32,
    corridor_width_cells: int = 2,
    wall_thickness_cells: int = 1,
    loop_probability: float = 0.0,
    cell_size_m: float = 1.0,
) -> GridMap:
    """A maze of corridors, no rooms: a tree unless ``loop_probability`` opens loops.

    Args:
        seed: same seed, same map; in [0, 2**31 - 1].
        rows_cells: map height in cells (the maze is centred; leftover cells are wall).
        cols_cells: map width in cells.
        corridor_width_cells: corridor width; 2 at 1 m cells leaves room for a robot of radius ~0.2 m.
        wall_thickness_cells: thickness of the walls between corridors.
        loop_probability: chance that each wall between two neighbouring corridor cells is knocked through,
            making loops (labmaze's own ``extra_connection_probability`` only joins rooms, so it cannot).
        cell_size_m: metres per cell.

    Returns:
        A closed map, named ``maze-s{seed}``, whose free cells form one 4-connected region.
    """
    return _labmaze_map(
        f"maze-s{seed}",
        seed,
        rows_cells,
        cols_cells,
        corridor_width_cells,
        wall_thickness_cells,
        cell_size_m,
        max_rooms=1,  # labmaze reads 0 as "as many as fit"; one 1x1 room is just a maze cell.
        room_min_size=1,
        room_max_size=1,
        extra_connection_probability=0.0,
        loop_probability=loop_probability,
    )


def rooms_map(
    seed: int,
    rows_cells: int = 48,
    cols_cells: int = 48,
    max_rooms: int = 6,
    room_min_size: int = 3,
    room_max_size: int = 7,
    corridor_width_cells: int = 2,
    wall_thickness_cells: int = 1,
    extra_connection_probability: float = 0.1,
    cell_size_m: float = 1.0,
) -> GridMap:
    """Rooms joined by corridors, like a building floor.

    Args:
        seed: same seed, same map; in [0, 2**31 - 1].
        rows_cells: map height in cells (the layout is centred; leftover cells are wall).
        cols_cells: map width in cells.
        max_rooms: most rooms labmaze places (fewer if they do not fit); at least 1.
        room_min_size: smallest room side in lattice lines (odd; a room of ``s`` lines spans
            ``(s + 1) / 2`` corridor widths and ``(s - 1) / 2`` wall thicknesses).
        room_max_size: largest room side in lattice lines.
        corridor_width_cells: corridor width; 2 at 1 m cells leaves room for a robot of radius ~0.2 m.
        wall_thickness_cells: thickness of the walls.
        extra_connection_probability: labmaze's chance of extra doorways into rooms, so that there are loops.
        cell_size_m: metres per cell.

    Returns:
        A closed map, named ``rooms-s{seed}``, whose free cells form one 4-connected region.
    """
    return _labmaze_map(
        f"rooms-s{seed}",
        seed,
        rows_cells,
        cols_cells,
        corridor_width_cells,
        wall_thickness_cells,
        cell_size_m,
        max_rooms=max_rooms,
        room_min_size=room_min_size,
        room_max_size=room_max_size,
        extra_connection_probability=extra_connection_probability,
        loop_probability=0.0,
    )


def hall_map(
    seed: int,
    min_side_cells: int = 32,
    max_side_cells: int = 56,
    partial_walls: int = 3,
    obstacle_fraction: float = 0.1,
    cell_size_m: float = 1.0,
) -> GridMap:
    """An open hall: a few partial walls with doorways, then scattered blocks (pillars, shelves, crates).

    Args:
        seed: same seed, same map; in [0, 2**31 - 1].
        min_side_cells / max_side_cells: each side is drawn in this range.
        partial_walls: straight interior walls, each across 40-90 % of the hall with a 3-6 cell doorway.
        obstacle_fraction: the blocks' share of the hall's floor (before the largest free region is kept).
        cell_size_m: metres per cell.

    Returns:
        A closed map, named ``hall-s{seed}``, whose free cells form one 4-connected region.
    """
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise MapError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    if not (_is_int(min_side_cells) and _is_int(max_side_cells) and 12 <= min_side_cells <= max_side_cells):
        raise MapError(f"hall sides must be integers with 12 <= min <= max, got {min_side_cells!r}, {max_side_cells!r}")
    if not _is_int(partial_walls) or partial_walls < 0:
        raise MapError(f"partial_walls must be a non-negative integer, got {partial_walls!r}")
    if real_or_none(obstacle_fraction) is None or not 0.0 <= obstacle_fraction <= 0.4:
        raise MapError(f"obstacle_fraction must be a number in [0, 0.4], got {obstacle_fraction!r}")
    rng = np.random.default_rng(seed)
    rows, cols = (int(rng.integers(min_side_cells, max_side_cells + 1)) for _ in range(2))
    occupied = np.zeros((rows, cols), dtype=bool)
    occupied[[0, -1], :] = occupied[:, [0, -1]] = True
    for _ in range(partial_walls):
        vertical = bool(rng.integers(2))
        span, across = (rows, cols) if vertical else (cols, rows)
        at = int(rng.integers(across // 4, 3 * across // 4))
        length = int(span * rng.uniform(0.4, 0.9))
        start = 0 if rng.integers(2) else span - length
        line = np.zeros(span, dtype=bool)
        line[start:start + length] = True
        door = int(rng.integers(start + 1, max(start + 2, start + length - 6)))
        line[door:door + int(rng.integers(3, 7))] = False
        if vertical:
            occupied[:, at] |= line
        else:
            occupied[at, :] |= line
    target = obstacle_fraction * (rows - 2) * (cols - 2)
    placed = 0
    while placed < target:
        h, w = (int(v) for v in rng.integers(1, [4, 7]))
        if rng.integers(2):
            h, w = w, h
        r, c = int(rng.integers(2, rows - 2 - h + 1)), int(rng.integers(2, cols - 2 - w + 1))
        placed += int((~occupied[r:r + h, c:c + w]).sum())
        occupied[r:r + h, c:c + w] = True
    free = _largest_component(~occupied)
    return GridMap(~free, cell_size_m, (0.0, 0.0), f"hall-s{seed}")


def _labmaze_map(
    name: str,
    seed: int,
    rows_cells: int,
    cols_cells: int,
    corridor_width_cells: int,
    wall_thickness_cells: int,
    cell_size_m: float,
    *,
    max_rooms: int,
    room_min_size: int,
    room_max_size: int,
    extra_connection_probability: float,
    loop_probability: float,
) -> GridMap:
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise MapError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    widths = {"corridor_width_cells": corridor_width_cells, "wall_thickness_cells": wall_thickness_cells}
    for label, value in widths.items():
        if not _is_int(value) or value < 1:
            raise MapError(f"{label} must be a positive integer, got {value!r}")
    if not _is_int(max_rooms) or max_rooms < 1:  # labmaze would read 0 as "unlimited"
        raise MapError(f"max_rooms must be a positive integer, got {max_rooms!r}")
    if not (_is_int(room_min_size) and _is_int(room_max_size) and 1 <= room_min_size <= room_max_size):
        raise MapError(f"room sizes must be integers with 1 <= min <= max, got {room_min_size!r}, {room_max_size!r}")
    chances = {"extra_connection_probability": extra_connection_probability, "loop_probability": loop_probability}
    for label, value in chances.items():
        if real_or_none(value) is None or not 0.0 <= value <= 1.0:
            raise MapError(f"{label} must be a number in [0, 1], got {value!r}")
    lattice_rows = _lattice_lines(rows_cells, "rows_cells", corridor_width_cells, wall_thickness_cells)
    lattice_cols = _lattice_lines(cols_cells, "cols_cells", corridor_width_cells, wall_thickness_cells)

    import labmaze  # Lazy: only map generation needs it.

    maze = labmaze.RandomMaze(
        height=lattice_rows,
        width=lattice_cols,
        max_rooms=max_rooms,
        room_min_size=room_min_size,
        room_max_size=room_max_size,
        extra_connection_probability=float(extra_connection_probability),
        spawns_per_room=0,
        objects_per_room=0,
        simplify=False,
        random_seed=int(seed),
    )
    # entity_layer: '*' wall; ' ' free (also 'P', 'G', 'H', 'I' tokens, which are free floor).
    free = np.asarray(maze.entity_layer) != "*"
    # Tiny lattices can come back with an open right or bottom edge: wall it.
    free[[0, -1], :] = False
    free[:, [0, -1]] = False
    if loop_probability > 0:
        free = _open_walls(free, loop_probability, np.random.default_rng(seed))
    free = _largest_component(free)
    free = np.repeat(free, _line_repeats(lattice_rows, corridor_width_cells, wall_thickness_cells), axis=0)
    free = np.repeat(free, _line_repeats(lattice_cols, corridor_width_cells, wall_thickness_cells), axis=1)
    pad_rows, pad_cols = rows_cells - free.shape[0], cols_cells - free.shape[1]
    free = np.pad(free, ((pad_rows // 2, pad_rows - pad_rows // 2), (pad_cols // 2, pad_cols - pad_cols // 2)))
    return GridMap(~free, cell_size_m, (0.0, 0.0), name)


def _lattice_lines(size_cells: int, label: str, corridor: int, wall: int) -> int:
    """Largest odd lattice size, at least 5, whose scaled size fits in ``size_cells``."""
    smallest = 3 * wall + 2 * corridor
    if not _is_int(size_cells) or size_cells < smallest:
        raise MapError(f"{label} must be an integer of at least {smallest} for these widths, got {size_cells!r}")
    corridors = (size_cells - wall) // (wall + corridor)
    return 2 * corridors + 1


def _line_repeats(lines: int, corridor: int, wall: int) -> np.ndarray:
    """(lines,) int: how many map cells each lattice line becomes (even lines are walls, odd ones corridors)."""
    return np.where(np.arange(lines) % 2 == 0, wall, corridor)


def _open_walls(free: np.ndarray, probability: float, rng: np.random.Generator) -> np.ndarray:
    """Open each lattice wall cell that separates two free cells in a line with the given probability.

    Only connector cells (odd row, even column or the reverse) qualify, so corridors keep their width and the
    walls' junction posts stay.
    """
    rows, cols = np.indices(free.shape)
    padded = np.pad(free, 1)
    left, right = padded[1:-1, :-2], padded[1:-1, 2:]
    up, down = padded[:-2, 1:-1], padded[2:, 1:-1]
    between = ((rows % 2 == 1) & (cols % 2 == 0) & left & right) | ((rows % 2 == 0) & (cols % 2 == 1) & up & down)
    return free | (~free & between & (rng.random(free.shape) < probability))


def _largest_component(free: np.ndarray) -> np.ndarray:
    """Keep the largest 4-connected free region, so that every free cell can be reached from every other."""
    labels, count = ndimage.label(free)
    if count <= 1:
        return free
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
