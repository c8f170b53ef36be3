import numpy as np
import pytest

from mjexplore.maps.covering import cover_walls, rasterize
from mjexplore.maps.catalog import resolve_map


@pytest.mark.parametrize("seed", range(300))
def test_covering_rebuilds_random_grids_exactly(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 30)), int(rng.integers(1, 30)))
    grid = rng.random(shape) < rng.uniform(0.05, 0.95)
    rects = cover_walls(grid)
    assert rects.dtype == np.int64 and rects.shape[1] == 4
    assert np.array_equal(rasterize(rects, shape), grid)
    # Every rectangle lies on wall cells only and inside the grid.
    for r, c, h, w in rects:
        assert h >= 1 and w >= 1 and r + h <= shape[0] and c + w <= shape[1]
        assert grid[r : r + h, c : c + w].all()


def test_covering_empty_and_full():
    assert cover_walls(np.zeros((5, 7), bool)).shape == (0, 4)
    full = cover_walls(np.ones((5, 7), bool))
    assert full.tolist() == [[0, 0, 5, 7]]


@pytest.mark.parametrize("name", ["room-64-64-8", "maze-128-128-10", "den312d", "warehouse-10-20-10-2-1"])
def test_covering_merges_structured_maps(name):
    grid = resolve_map(name)
    rects = cover_walls(grid.occupied)
    assert np.array_equal(rasterize(rects, grid.shape), grid.occupied)
    # Far fewer boxes than wall cells: at least 8 wall cells per box on these maps.
    assert len(rects) * 8 < grid.occupied.sum()
