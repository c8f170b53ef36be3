"""Frontier detection: cells, clusters, centres and information gain."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from mjexplore.mapping.frontiers import find_frontiers, frontier_mask
from mjexplore.mapping import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps import GridMap

EIGHT = np.ones((3, 3), dtype=bool)


def frame_for(classes: np.ndarray, resolution_m: float = 0.25) -> GridMap:
    return GridMap(np.zeros(classes.shape, dtype=bool), resolution_m, (-2.0, 5.0))


def random_classes(rng: np.random.Generator) -> np.ndarray:
    """Blobby known regions: smoothed noise thresholded into the three classes."""
    shape = tuple(rng.integers(8, 60, size=2))
    field = ndimage.uniform_filter(rng.random(shape), size=3)
    classes = np.full(shape, UNKNOWN, dtype=np.int8)
    classes[field < 0.48] = FREE
    classes[field > 0.56] = OCCUPIED
    return classes


def test_frontier_cells_are_free_and_touch_unknown_on_random_maps():
    rng = np.random.default_rng(0)
    for _ in range(30):
        classes = random_classes(rng)
        unknown_near = ndimage.binary_dilation(classes == UNKNOWN, EIGHT)
        expected = (classes == FREE) & unknown_near
        np.testing.assert_array_equal(frontier_mask(classes), expected)
        frontiers = find_frontiers(classes, frame_for(classes), min_size_cells=1)
        covered = np.zeros(classes.shape, dtype=int)
        for f in frontiers:
            covered[f.cells[:, 0], f.cells[:, 1]] += 1
        np.testing.assert_array_equal(covered, expected.astype(int))  # each frontier cell in exactly one cluster


def test_clusters_are_8_connected_components_above_the_minimum_size():
    rng = np.random.default_rng(1)
    for _ in range(30):
        classes = random_classes(rng)
        labels, _ = ndimage.label(frontier_mask(classes), EIGHT)
        min_size = int(rng.integers(1, 8))
        frontiers = find_frontiers(classes, frame_for(classes), min_size_cells=min_size)
        sizes = np.bincount(labels.ravel())[1:]
        assert len(frontiers) == np.count_nonzero(sizes >= min_size)
        for f in frontiers:
            assert f.size == len(f.cells) >= min_size
            cluster = np.unique(labels[f.cells[:, 0], f.cells[:, 1]])
            assert cluster.size == 1 and sizes[cluster[0] - 1] == f.size  # one whole component
            assert tuple(f.centre_cell) in set(map(tuple, f.cells.tolist()))
        assert [f.size for f in frontiers] == sorted((f.size for f in frontiers), reverse=True)


def test_world_coordinates_follow_the_frame():
    rng = np.random.default_rng(2)
    classes = random_classes(rng)
    frame = frame_for(classes, 0.5)
    for f in find_frontiers(classes, frame, min_size_cells=1):
        x, y = frame.cell_to_world(f.cells[:, 0], f.cells[:, 1])
        assert f.centroid_xy == pytest.approx((x.mean(), y.mean()))
        assert f.centre_xy == frame.cell_to_world(*f.centre_cell)


def test_centres_respect_the_reachable_mask():
    rng = np.random.default_rng(3)
    for _ in range(30):
        classes = random_classes(rng)
        reachable = rng.random(classes.shape) < 0.5
        frame = frame_for(classes)
        everything = find_frontiers(classes, frame, min_size_cells=1)
        limited = find_frontiers(classes, frame, min_size_cells=1, reachable=reachable)
        assert len(limited) == sum(bool(reachable[f.cells[:, 0], f.cells[:, 1]].any()) for f in everything)
        for f in limited:
            assert reachable[f.centre_cell]
            assert classes[f.centre_cell] == FREE


def test_no_frontier_in_a_fully_known_map():
    classes = np.full((20, 20), FREE, dtype=np.int8)
    classes[[0, -1], :] = OCCUPIED
    classes[:, [0, -1]] = OCCUPIED
    assert find_frontiers(classes, frame_for(classes)) == []


def test_info_gain_is_larger_facing_a_big_unknown_area():
    # A known corridor along row 20 between a big unknown hall on the left and a walled 3x3 closet on the right.
    classes = np.full((41, 80), UNKNOWN, dtype=np.int8)
    classes[15:26, 40:70] = OCCUPIED
    classes[19:22, 40:66] = FREE  # corridor, open to the hall at column 40's left
    classes[19:22, 66:69] = UNKNOWN  # the closet, walled by the occupied block
    frame = frame_for(classes)
    frontiers = find_frontiers(classes, frame, min_size_cells=3, max_range_m=5.0)  # shorter than the corridor
    assert len(frontiers) == 2
    hall, closet = sorted(frontiers, key=lambda f: f.centre_cell[1])
    assert hall.centre_cell[1] == 40 and closet.centre_cell[1] == 65
    assert closet.info_gain_m2 == pytest.approx(9 * 0.25**2)  # rays stop at the closet's walls
    assert hall.info_gain_m2 > 20 * closet.info_gain_m2
    assert hall.info_gain_m2 <= np.pi * 5.0**2


def test_shape_mismatch_is_refused():
    classes = np.full((5, 5), FREE, dtype=np.int8)
    with pytest.raises(ValueError, match="shape"):
        find_frontiers(classes, frame_for(np.zeros((5, 6))))


def test_gain_rays_are_cast_only_when_asked():
    classes = np.full((20, 20), UNKNOWN, dtype=np.int8)
    classes[5:15, 5:15] = FREE
    frame = GridMap(np.zeros(classes.shape, dtype=bool), 0.25, (0.0, 0.0))
    with_gain = find_frontiers(classes, frame)
    without = find_frontiers(classes, frame, n_rays=0)
    assert [f.centre_cell for f in with_gain] == [f.centre_cell for f in without]
    assert all(f.info_gain_m2 > 0 for f in with_gain) and all(np.isnan(f.info_gain_m2) for f in without)


def test_equal_clusters_come_in_raster_order_of_their_first_cell():
    rng = np.random.default_rng(3)
    for _ in range(50):
        classes = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8), size=(60, 70), p=[0.3, 0.6, 0.1])
        found = find_frontiers(classes, GridMap(np.zeros(classes.shape, dtype=bool), 0.25, (0.0, 0.0)), 2, n_rays=0)
        keys = [(-f.size, tuple(f.cells[0])) for f in found]
        assert keys == sorted(keys)
        for f in found:  # and each cluster's cells in raster order
            flat = f.cells[:, 0] * 70 + f.cells[:, 1]
            assert (np.diff(flat) > 0).all()


def test_frontier_near_a_cell_is_a_frontier_cell_in_its_square():
    from mjexplore.mapping.frontiers import frontier_near

    rng = np.random.default_rng(9)
    free_below, occupied_above = -0.2, 0.5
    for _ in range(300):
        shape = tuple(int(s) for s in rng.integers(3, 20, size=2))
        logodds = rng.choice([-1.0, 0.0, 1.0], size=shape, p=[0.6, 0.25, 0.15]).astype(np.float32)
        classes = np.where(logodds < free_below, FREE, np.where(logodds > occupied_above, OCCUPIED, UNKNOWN))
        row, col = int(rng.integers(0, shape[0])), int(rng.integers(0, shape[1]))
        r = int(rng.integers(0, 4))
        # The reference: classify the square grown by one cell, find its frontier cells, keep the inner square.
        r0, r1 = max(row - r - 1, 0), min(row + r + 2, shape[0])
        c0, c1 = max(col - r - 1, 0), min(col + r + 2, shape[1])
        expect = frontier_mask(classes[r0:r1, c0:c1].astype(np.int8))[1:-1, 1:-1].any()
        assert frontier_near(logodds, row, col, r, free_below, occupied_above) == expect
