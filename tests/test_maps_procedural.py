"""Procedural maps: deterministic, closed, one connected free region, corridors a robot fits through."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from mjexplore.errors import MapError
from mjexplore.maps import maze_map, rooms_map
from mjexplore.maps.procedural import _largest_component

GENERATORS = [maze_map, rooms_map]
EIGHT = np.ones((3, 3), dtype=bool)


def largest_free_square(free: np.ndarray) -> int:
    """Side of the largest all-free square (dynamic programming over rows; small maps only)."""
    side = np.zeros(free.shape, dtype=int)
    for r in range(free.shape[0]):
        for c in range(free.shape[1]):
            if free[r, c]:
                side[r, c] = 1 if r == 0 or c == 0 else 1 + min(side[r - 1, c], side[r, c - 1], side[r - 1, c - 1])
    return int(side.max())


@pytest.mark.parametrize("generate", GENERATORS)
def test_same_seed_same_map_and_seeds_differ(generate):
    maps = [generate(seed) for seed in range(6)]
    np.testing.assert_array_equal(generate(3).occupied, maps[3].occupied)
    for i in range(len(maps)):
        for j in range(i + 1, len(maps)):
            assert not np.array_equal(maps[i].occupied, maps[j].occupied), (i, j)


@pytest.mark.parametrize("generate", GENERATORS)
@pytest.mark.parametrize("seed", range(12))
def test_closed_connected_and_mixed(generate, seed):
    grid = generate(seed)
    assert grid.boundary_is_closed()
    labels, count = ndimage.label(grid.free)
    assert count == 1
    assert 0.25 < grid.free_count / grid.occupied.size < 0.75  # corridors and walls, not all one or the other


@pytest.mark.parametrize("generate", GENERATORS)
@pytest.mark.parametrize("shape", [(32, 32), (25, 40), (61, 17)])
def test_requested_shape(generate, shape):
    if generate is rooms_map and min(shape) < 30:
        kwargs = dict(room_min_size=1, room_max_size=3)
    else:
        kwargs = {}
    grid = generate(0, rows_cells=shape[0], cols_cells=shape[1], **kwargs)
    assert grid.shape == shape
    assert grid.boundary_is_closed()


@pytest.mark.parametrize("generate", GENERATORS)
@pytest.mark.parametrize("corridor, wall", [(2, 1), (3, 1), (3, 2), (1, 1)])
def test_every_free_cell_lies_in_a_corridor_wide_square(generate, corridor, wall):
    grid = generate(5, rows_cells=60, cols_cells=60, corridor_width_cells=corridor, wall_thickness_cells=wall)
    opened = ndimage.binary_opening(grid.free, structure=np.ones((corridor, corridor), dtype=bool))
    np.testing.assert_array_equal(opened, grid.free)
    assert ndimage.label(grid.free)[1] == 1


def test_maze_is_a_tree_of_narrow_corridors():
    grid = maze_map(7)
    assert largest_free_square(grid.free) == 2  # default corridor width, never wider: no rooms
    # A perfect maze has no loops, so every wall touches the outer wall (one 8-connected wall region).
    assert ndimage.label(grid.occupied, structure=EIGHT)[1] == 1


def test_maze_with_extra_connections_has_loops():
    tree = maze_map(7)
    grid = maze_map(7, loop_probability=0.3)
    assert ndimage.label(grid.occupied, structure=EIGHT)[1] > 5  # free wall islands ring the loops
    assert grid.free_count > tree.free_count
    assert np.all(grid.free[tree.free])  # loops only open walls
    assert largest_free_square(grid.free) == 2
    np.testing.assert_array_equal(ndimage.binary_opening(grid.free, structure=np.ones((2, 2))), grid.free)
    assert ndimage.label(grid.free)[1] == 1
    np.testing.assert_array_equal(maze_map(7, loop_probability=0.3).occupied, grid.occupied)


def test_rooms_map_has_rooms():
    grid = rooms_map(7, rows_cells=64, cols_cells=64, max_rooms=4, room_min_size=5, room_max_size=7)
    assert largest_free_square(grid.free) >= 8  # a 5-line room spans 3 corridors + 2 walls = 8 cells


def test_names_and_cell_size():
    assert maze_map(4).name == "maze-s4"
    assert rooms_map(9, cell_size_m=0.5).name == "rooms-s9"
    assert rooms_map(9, cell_size_m=0.5).cell_size_m == 0.5
    assert rooms_map(9, cell_size_m=0.5).origin_xy_m == (0.0, 0.0)


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        (dict(seed=-1), "seed must be an integer"),
        (dict(seed=2**31), "seed must be an integer"),
        (dict(seed=True), "seed must be an integer"),
        (dict(seed=1.0), "seed must be an integer"),
        (dict(seed=0, corridor_width_cells=0), "corridor_width_cells must be a positive integer"),
        (dict(seed=0, wall_thickness_cells=1.5), "wall_thickness_cells must be a positive integer"),
        (dict(seed=0, rows_cells=6), "rows_cells must be an integer of at least 7"),
        (dict(seed=0, cols_cells=8, corridor_width_cells=3), "cols_cells must be an integer of at least 9"),
    ],
)
@pytest.mark.parametrize("generate", GENERATORS)
def test_bad_arguments(generate, kwargs, problem):
    with pytest.raises(MapError, match=problem):
        generate(**kwargs)


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        (dict(max_rooms=0), "max_rooms must be a positive integer"),
        (dict(room_min_size=5, room_max_size=3), "room sizes"),
        (dict(room_min_size=0), "room sizes"),
        (dict(extra_connection_probability=1.5), "extra_connection_probability must be a number in"),
        (dict(extra_connection_probability="0.1"), "extra_connection_probability must be a number in"),
    ],
)
def test_bad_room_arguments(kwargs, problem):
    with pytest.raises(MapError, match=problem):
        rooms_map(0, **kwargs)


@pytest.mark.parametrize("probability", [-0.1, 1.1, None])
def test_bad_loop_probability(probability):
    with pytest.raises(MapError, match="loop_probability must be a number in"):
        maze_map(0, loop_probability=probability)


def test_largest_component_walls_islands():
    free = np.zeros((5, 7), dtype=bool)
    free[1:4, 1:3] = True  # 6 cells
    free[1, 5] = True  # island of 1
    free[3:5, 4] = True  # island of 2, separated from the big one by wall column 3
    kept = _largest_component(free)
    expected = np.zeros_like(free)
    expected[1:4, 1:3] = True
    np.testing.assert_array_equal(kept, expected)


def test_halls_are_open_closed_connected_and_seeded():
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.maps.procedural import hall_map

    halls = [hall_map(seed) for seed in range(8)]
    np.testing.assert_array_equal(hall_map(5).occupied, halls[5].occupied)
    assert len({h.occupied.tobytes() for h in halls}) == 8
    for h in halls:
        assert 32 <= min(h.shape) and max(h.shape) <= 56
        assert h.boundary_is_closed()
        assert ndimage.label(h.free)[1] == 1
        assert h.free_count / h.occupied.size > 0.7  # open: mostly floor
        assert largest_free_square(h.free) >= 8  # with open areas, unlike the corridor maps
    assert resolve_map("hall:3").name == "hall-s3"
    assert hall_map(1, partial_walls=0, obstacle_fraction=0.0).free_count == (halls[1].shape[0] - 2) * (halls[1].shape[1] - 2)
    for kwargs, problem in [({"obstacle_fraction": 0.9}, "obstacle_fraction"), ({"min_side_cells": 5}, "sides"),
                            ({"partial_walls": -1}, "partial_walls")]:
        with pytest.raises(MapError, match=problem):
            hall_map(0, **kwargs)
