"""`GridMap`: the one cell <-> world convention, read-only storage and boundary closing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mjexplore.errors import MapError
from mjexplore.maps import GridMap, parse_ascii


def random_grid(rng: np.random.Generator) -> GridMap:
    shape = tuple(rng.integers(1, 40, size=2))
    cell = float(rng.uniform(0.05, 2.0))
    origin = tuple(rng.uniform(-50.0, 50.0, size=2))
    return GridMap(rng.random(shape) < 0.3, cell, origin, "random")


def test_cell_centre_formula_on_random_cells():
    rng = np.random.default_rng(1)
    for _ in range(20):
        grid = random_grid(rng)
        rows = rng.integers(0, grid.height, size=50)
        cols = rng.integers(0, grid.width, size=50)
        x, y = grid.cell_to_world(rows, cols)
        ox, oy = grid.origin_xy_m
        np.testing.assert_allclose(x, ox + (cols + 0.5) * grid.cell_size_m)
        np.testing.assert_allclose(y, oy + (grid.height - rows - 0.5) * grid.cell_size_m)


def test_known_cells_of_a_small_map():
    grid = GridMap(np.zeros((4, 6), dtype=bool), cell_size_m=0.5)
    assert grid.cell_to_world(0, 0) == (0.25, 1.75)  # top-left cell is at high y
    assert grid.cell_to_world(3, 5) == (2.75, 0.25)  # bottom-right cell sits on the x axis
    assert grid.world_to_cell(0.0, 0.0) == (3, 0)  # the lower-left corner belongs to the bottom-left cell
    assert grid.world_to_cell(2.99, 1.99) == (0, 5)
    assert grid.size_m == (3.0, 2.0)


def test_round_trip_on_random_cells_and_points_inside_them():
    rng = np.random.default_rng(2)
    for _ in range(20):
        grid = random_grid(rng)
        rows = rng.integers(0, grid.height, size=100)
        cols = rng.integers(0, grid.width, size=100)
        back_rows, back_cols = grid.world_to_cell(*grid.cell_to_world(rows, cols))
        np.testing.assert_array_equal(back_rows, rows)
        np.testing.assert_array_equal(back_cols, cols)
        # Any point strictly inside a cell maps to that cell.
        x, y = grid.cell_to_world(rows, cols)
        offset = rng.uniform(-0.49, 0.49, size=(2, 100)) * grid.cell_size_m
        inside_rows, inside_cols = grid.world_to_cell(x + offset[0], y + offset[1])
        np.testing.assert_array_equal(inside_rows, rows)
        np.testing.assert_array_equal(inside_cols, cols)


def test_scalar_and_array_forms():
    grid = GridMap(np.zeros((3, 3), dtype=bool))
    row, col = grid.world_to_cell(1.5, 1.5)
    assert (type(row), type(col)) == (int, int) and (row, col) == (1, 1)
    x, y = grid.cell_to_world(np.array([[0, 1]]), np.array([[2, 2]]))
    assert x.shape == (1, 2) and x.tolist() == [[2.5, 2.5]] and y.tolist() == [[2.5, 1.5]]


def test_is_free_world_and_in_bounds():
    grid = parse_ascii(
        """
        ###
        #.#
        ###
        """
    )
    assert grid.is_free_world(1.5, 1.5) is True
    assert grid.is_free_world(0.5, 1.5) is False
    assert grid.is_free_world(-0.5, 1.5) is False  # outside the map is never free
    assert grid.is_free_world(np.array([1.5, 9.0]), np.array([1.5, 1.5])).tolist() == [True, False]
    assert grid.in_bounds(np.array([-1, 0, 2, 3]), np.array([0, 0, 2, 0])).tolist() == [False, True, True, False]


def test_storage_is_copied_and_read_only():
    source = np.zeros((2, 2), dtype=bool)
    grid = GridMap(source)
    source[0, 0] = True
    assert not grid.occupied[0, 0]
    with pytest.raises(ValueError):
        grid.occupied[0, 0] = True
    with pytest.raises(dataclasses.FrozenInstanceError):
        grid.cell_size_m = 2.0  # type: ignore[misc]


def test_counts_and_areas():
    grid = parse_ascii("####\n#..#\n#.##\n####", cell_size_m=0.5)
    assert grid.free_count == 3
    assert grid.free_area_m2 == pytest.approx(0.75)
    assert grid.shape == (4, 4) and grid.height == 4 and grid.width == 4
    np.testing.assert_array_equal(grid.free, ~grid.occupied)


def test_equality_ignores_name_but_not_geometry():
    occupied = np.eye(3, dtype=bool)
    assert GridMap(occupied, name="a") == GridMap(occupied, name="b")
    assert GridMap(occupied) != GridMap(occupied, cell_size_m=2.0)
    assert GridMap(occupied) != GridMap(occupied, origin_xy_m=(1.0, 0.0))
    assert GridMap(occupied) != GridMap(~occupied)


@pytest.mark.parametrize("shape", [(0, 3), (3, 0), (3,), (2, 2, 2)])
def test_bad_shapes_refused(shape):
    with pytest.raises(MapError, match="non-empty 2D"):
        GridMap(np.zeros(shape, dtype=bool))


@pytest.mark.parametrize("cell", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_cell_size_refused(cell):
    with pytest.raises(MapError, match="cell size"):
        GridMap(np.zeros((2, 2), dtype=bool), cell_size_m=cell)


def test_closed_pads_open_map_and_keeps_world_positions():
    grid = GridMap(np.array([[False, True], [False, False]]), 0.5, (1.0, 2.0), "open")
    closed = grid.closed()
    assert closed.boundary_is_closed() and not grid.boundary_is_closed()
    assert closed.shape == (4, 4) and closed.name == "open"
    assert closed.origin_xy_m == (0.5, 1.5)
    rows, cols = np.indices(grid.shape)
    np.testing.assert_allclose(closed.cell_to_world(rows + 1, cols + 1), grid.cell_to_world(rows, cols))
    np.testing.assert_array_equal(closed.occupied[1:-1, 1:-1], grid.occupied)


def test_closed_keeps_closed_map():
    grid = parse_ascii("###\n#.#\n###")
    assert grid.closed() is grid


def test_with_cell_size():
    grid = parse_ascii("###\n#.#\n###", name="r")
    scaled = grid.with_cell_size(0.25)
    assert scaled.cell_size_m == 0.25 and scaled.name == "r"
    assert scaled.cell_to_world(1, 1) == (0.375, 0.375)


def test_world_to_cell_affine_agrees_with_world_to_cell():
    from mjexplore.maps.grid import world_to_cell_affine

    rng = np.random.default_rng(0)
    frame = GridMap(np.zeros((13, 7), dtype=bool), 0.25, (1.5, -2.0))
    p00, inverse = world_to_cell_affine(frame)
    xy = rng.uniform([1.0, -2.5], [3.5, 1.5], size=(500, 2))
    frac = (xy - p00) @ inverse.T + 0.5
    rows, cols = frame.world_to_cell(xy[:, 0], xy[:, 1])
    np.testing.assert_array_equal(np.floor(frac).astype(int), np.column_stack([rows, cols]))
