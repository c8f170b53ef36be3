"""The shared reach helpers: snapping a point onto a traversable cell, points within a radius, the backend check."""

from __future__ import annotations

import numpy as np
import pytest

from mjexplore.maps.grid import GridMap
from mjexplore.planning import Costmap
from mjexplore.planning.reach import snap_to_traversable, within_radius
from mjexplore.sim import check_backend


def _costmap(traversable: np.ndarray, cell_m: float = 1.0) -> Costmap:
    h, w = traversable.shape
    return Costmap(traversable=traversable, cost=np.where(traversable, 0.0, np.inf).astype(np.float32),
                   frame=GridMap(np.zeros((h, w), dtype=bool), cell_m))


def test_snap_keeps_a_traversable_cell_moves_off_a_lethal_one_within_the_radius_and_refuses_off_the_map():
    trav = np.zeros((5, 5), dtype=bool)
    trav[2, 3] = True  # the only open cell: row 2, col 3 (x = 3.5, y = 2.5 on a 5-row map)
    cm = _costmap(trav)
    assert snap_to_traversable(cm, (3.5, 2.5), 0.0) == (2, 3)
    assert snap_to_traversable(cm, (1.5, 2.5), 2.0) == (2, 3)  # two cells away, radius 2 m
    assert snap_to_traversable(cm, (0.5, 2.5), 2.0) is None  # three cells away
    assert snap_to_traversable(cm, (-0.5, 2.5), 10.0) is None  # off the map
    assert snap_to_traversable(_costmap(trav, 0.5), (0.75, 1.25), 1.0) == (2, 3)  # 1 m is two 0.5 m cells


def test_within_radius_counts_the_boundary_and_is_false_without_centres():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    np.testing.assert_array_equal(within_radius(pts, [[0.0, 0.0]], 1.0), [True, True, False])
    np.testing.assert_array_equal(within_radius(pts, np.zeros((0, 2)), 1.0), [False, False, False])
    assert within_radius(np.zeros((0, 2)), pts, 1.0).shape == (0,)


def test_every_config_rejects_an_unknown_backend_alike():
    from mjexplore.envs import EnvConfig
    from mjexplore.mission.runner import ExploreConfig

    check_backend("X", "kinematic")
    for config in (EnvConfig, ExploreConfig):
        with pytest.raises(ValueError, match=rf"{config.__name__}\.backend must be 'physics', 'kinematic' or 'event', got 'mj'"):
            config(backend="mj")


def test_nearest_index_takes_the_first_of_equals_and_none_of_nothing():
    from mjexplore.planning.reach import nearest_index

    assert nearest_index(np.array([[3.0, 0.0], [1.0, 0.0], [-1.0, 0.0]]), (0.0, 0.0)) == 1
    assert nearest_index(np.zeros((0, 2)), (0.0, 0.0)) is None
    assert nearest_index([[5.0, 5.0]], np.array([0.0, 0.0])) == 0
