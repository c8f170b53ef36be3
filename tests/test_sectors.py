"""DME-DRL's sector actions on tiny maps: sector geometry, the nearest frontier cell of each sector, masks."""

import numpy as np
import pytest

from mjexplore.decision.sectors import FEATURE_DISTANCE_M, N_SECTORS, SECTOR_FEATURES, sector_choices, sector_of
from mjexplore.decision.selectors.base import RobotView
from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.mapping.frontiers import find_frontiers
from mjexplore.maps.grid import GridMap


def test_sectors_are_45_degree_wedges_counter_clockwise_from_east():
    dx = np.array([1.0, 1.0, 0.0, -1.0, -1.0, 0.0, 1.0, 1.0, 0.0])
    dy = np.array([0.0, 1.0, 1.0, 0.0, 1e-9, -1.0, -1e-9, 0.4, 0.0])
    assert sector_of(dx, dy).tolist() == [0, 1, 2, 4, 3, 6, 7, 0, 0]
    assert sector_of(np.array([-1.0]), np.array([1e-12]), 4).tolist() == [1]


def view_of(classes: np.ndarray, pose) -> RobotView:
    frame = GridMap(np.zeros(classes.shape, dtype=bool), 0.5)
    frontiers = find_frontiers(classes, frame, 1, n_rays=0)
    n = len(frontiers)
    return RobotView(index=0, time_s=0.0, pose=np.array(pose, dtype=np.float64), classes=classes, frame=frame,
                     frontiers=frontiers, path_cost_m=np.zeros(n), teammate_xy=np.array([pose[:2]]),
                     teammate_goal_xy=np.full((1, 2), np.nan), costs_from=None, first_unbeaten=None,
                     max_range_m=25.0)


@pytest.fixture
def walled_east_and_north():
    """A known free square in the middle of unknown space, walled on its east and north sides."""
    classes = np.full((21, 21), UNKNOWN, dtype=np.int8)
    classes[5:16, 5:16] = FREE
    classes[4, 4:17] = OCCUPIED  # north (row 4 is above the square)
    classes[4:17, 16] = OCCUPIED  # east
    return classes


def test_each_open_sector_goes_to_its_nearest_frontier_cell_and_walled_ones_are_masked(walled_east_and_north):
    v = view_of(walled_east_and_north, (5.25, 5.25, 0.3))  # the square's centre cell (10, 10)
    ch = sector_choices(v)
    rc = np.concatenate([f.cells for f in v.frontiers])
    x, y = v.frame.cell_to_world(rc[:, 0], rc[:, 1])
    sector = sector_of(x - 5.25, y - 5.25)
    d = np.hypot(x - 5.25, y - 5.25)
    assert ch.mask.tolist() == [bool((sector == s).any()) for s in range(N_SECTORS)]
    assert not ch.mask[0] and not ch.mask[1] and ch.mask[4] and ch.mask[5]  # walls east and north; open west, south
    for s in np.flatnonzero(ch.mask):
        gx, gy = ch.goal_xy[s]
        assert sector_of(np.array([gx - 5.25]), np.array([gy - 5.25]))[0] == s
        assert ch.distance_m[s] == pytest.approx(d[sector == s].min())
        goal = ch.goal(s)
        assert goal.xy == (gx, gy) and 0 <= goal.frontier < len(v.frontiers)
        cells = v.frontiers[goal.frontier].cells
        assert any(np.allclose(v.frame.cell_to_world(r, c), (gx, gy)) for r, c in cells)
    for s in np.flatnonzero(~ch.mask):
        assert ch.goal(s) is None and ch.frontier[s] == -1 and np.isnan(ch.goal_xy[s]).all()


def test_sector_features_are_the_counts_and_distances_of_each_sectors_frontier_cells(walled_east_and_north):
    v = view_of(walled_east_and_north, (5.25, 5.25, 0.3))
    ch = sector_choices(v)
    rc = np.concatenate([f.cells for f in v.frontiers])
    x, y = v.frame.cell_to_world(rc[:, 0], rc[:, 1])
    sector = sector_of(x - 5.25, y - 5.25)
    feat = ch.features()
    assert feat.shape == (N_SECTORS, SECTOR_FEATURES) and feat.dtype == np.float32
    assert (feat[~ch.mask] == 0).all() and (feat[ch.mask, 0] == 1).all()
    for s in np.flatnonzero(ch.mask):
        here = sector == s
        assert ch.cells[s] == here.sum()
        assert ch.centroid_distance_m[s] == pytest.approx(np.hypot(x[here].mean() - 5.25, y[here].mean() - 5.25))
        assert feat[s, 1] == pytest.approx(ch.distance_m[s] / FEATURE_DISTANCE_M)
        assert feat[s, 3] == pytest.approx(np.log1p(here.sum()) / 5.0)


def test_a_fully_known_map_masks_every_sector():
    classes = np.full((9, 9), OCCUPIED, dtype=np.int8)
    classes[1:8, 1:8] = FREE
    ch = sector_choices(view_of(classes, (2.25, 2.25, 0.0)))
    assert not ch.mask.any() and np.isinf(ch.distance_m).all()
