"""Costmap inflation and A*: optimal against Dijkstra, valid paths, safe waypoints, None when no path."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from mjexplore.mapping import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps import GridMap
from mjexplore.planning import (
    costmap_of,
    Costmap,
    CostmapConfig,
    astar,
    build_costmap,
    nearest_traversable,
    segment_is_traversable,
)

SQRT2 = np.sqrt(2.0)
STEPS = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]


def frame_for(shape: tuple[int, int], resolution_m: float = 0.25) -> GridMap:
    return GridMap(np.zeros(shape, dtype=bool), resolution_m, (3.0, -1.0))


def random_costmap(rng: np.random.Generator) -> Costmap:
    shape = tuple(rng.integers(2, 30, size=2))
    lethal = rng.random(shape) < rng.uniform(0.0, 0.4)
    cost = rng.choice([0.0, 0.0, 0.5, 1.0, 3.0], size=shape).astype(np.float32)  # ties of path cost included
    cost[lethal] = np.inf
    return Costmap(traversable=~lethal, cost=cost, frame=frame_for(shape))


def reference_costs(costmap: Costmap, start: tuple[int, int]) -> np.ndarray:
    """(H, W) cheapest cost from ``start`` by Dijkstra on the same 8-connected graph (no corner cutting)."""
    h, w = costmap.shape
    ok = costmap.traversable
    src, dst, weight = [], [], []
    rows, cols = np.nonzero(ok)
    for dr, dc in STEPS:
        nr, nc = rows + dr, cols + dc
        inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        r, c, nr, nc = rows[inside], cols[inside], nr[inside], nc[inside]
        allowed = ok[nr, nc]
        if dr and dc:
            allowed &= ok[nr, c] & ok[r, nc]
        r, c, nr, nc = r[allowed], c[allowed], nr[allowed], nc[allowed]
        length = SQRT2 if dr and dc else 1.0
        src.append(r * w + c)
        dst.append(nr * w + nc)
        weight.append(length * (1.0 + costmap.cost[nr, nc].astype(np.float64)))
    graph = coo_matrix((np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))), shape=(h * w, h * w))
    return dijkstra(graph.tocsr(), indices=start[0] * w + start[1]).reshape(h, w)


def check_path_cells(costmap: Costmap, cells: np.ndarray) -> None:
    assert cells.dtype == np.int64 and cells.ndim == 2 and cells.shape[1] == 2
    assert costmap.traversable[cells[:, 0], cells[:, 1]].all()
    steps = np.diff(cells, axis=0)
    assert (np.abs(steps).max(axis=1) == 1).all()  # 8-neighbours, never standing still
    diagonal = np.abs(steps).sum(axis=1) == 2
    before = cells[:-1][diagonal]
    after = cells[1:][diagonal]
    assert costmap.traversable[before[:, 0], after[:, 1]].all()  # no corner cutting
    assert costmap.traversable[after[:, 0], before[:, 1]].all()


def check_waypoints(costmap: Costmap, waypoints_xy: np.ndarray, cells: np.ndarray) -> None:
    """Start and goal included; dense samples of every straight segment lie on traversable cells."""
    x, y = costmap.frame.cell_to_world(cells[[0, -1], 0], cells[[0, -1], 1])
    np.testing.assert_allclose(waypoints_xy[[0, -1]], np.stack([x, y], axis=1))
    t = np.linspace(0.0, 1.0, 400)[:, None]
    for a, b in zip(waypoints_xy[:-1], waypoints_xy[1:]):
        points = a + t * (b - a)
        rows, cols = costmap.frame.world_to_cell(points[:, 0], points[:, 1])
        assert costmap.traversable[rows, cols].all()


def test_paths_are_optimal_and_valid_on_random_grids():
    rng = np.random.default_rng(0)
    n_paths = n_none = 0
    for _ in range(120):
        costmap = random_costmap(rng)
        free = np.argwhere(costmap.traversable)
        if len(free) == 0:
            continue
        start = tuple(free[rng.integers(len(free))])
        reference = reference_costs(costmap, start)
        for goal in free[rng.integers(len(free), size=4)]:
            goal = tuple(goal)
            path = astar(costmap, start, goal)
            if not np.isfinite(reference[goal]):
                assert path is None
                n_none += 1
                continue
            n_paths += 1
            assert path.cost == pytest.approx(reference[goal], rel=1e-9, abs=1e-9)
            assert tuple(path.cells[0]) == start and tuple(path.cells[-1]) == goal
            check_path_cells(costmap, path.cells)
            steps = np.abs(np.diff(path.cells, axis=0)).sum(axis=1)
            lengths = np.where(steps == 2, SQRT2, 1.0)
            entered = costmap.cost[path.cells[1:, 0], path.cells[1:, 1]].astype(np.float64)
            assert path.cost == pytest.approx(float(np.sum(lengths * (1.0 + entered))), rel=1e-9, abs=1e-12)
            assert path.length_m == pytest.approx(float(lengths.sum()) * 0.25)
            check_waypoints(costmap, path.waypoints_xy, path.cells)
    assert n_paths > 200 and n_none > 10  # both outcomes were exercised


def test_blocked_start_or_goal_gives_none_and_outside_cells_raise():
    costmap = build_costmap(np.full((10, 10), FREE, dtype=np.int8), frame_for((10, 10)))
    walled = np.full((10, 10), FREE, dtype=np.int8)
    walled[:, 5] = OCCUPIED
    split = build_costmap(walled, frame_for((10, 10)))
    assert astar(split, (2, 1), (2, 8)) is None  # the wall cuts the map in two
    assert astar(split, (2, 5), (2, 1)) is None  # start on the wall
    assert astar(split, (2, 1), (2, 4)) is None  # goal inside the inflated zone
    assert astar(costmap, (0, 0), (9, 9)) is not None
    with pytest.raises(ValueError, match="outside"):
        astar(costmap, (0, 0), (10, 3))


def test_start_equals_goal():
    costmap = build_costmap(np.full((4, 4), FREE, dtype=np.int8), frame_for((4, 4)))
    path = astar(costmap, (1, 2), (1, 2))
    assert path.cost == 0.0 and path.length_m == 0.0
    np.testing.assert_array_equal(path.cells, [[1, 2]])
    np.testing.assert_allclose(path.waypoints_xy, [costmap.frame.cell_to_world(1, 2)])


def test_open_space_path_is_one_straight_segment():
    costmap = build_costmap(np.full((30, 40), FREE, dtype=np.int8), frame_for((30, 40)))
    path = astar(costmap, (3, 2), (25, 37))
    assert len(path.waypoints_xy) == 2
    assert path.length_m == pytest.approx((22 * SQRT2 + 13) * 0.25)


def test_costmap_inflates_obstacles_by_the_robot_radius_and_charges_clearance():
    classes = np.full((40, 40), FREE, dtype=np.int8)
    classes[:, 20] = OCCUPIED
    config = CostmapConfig(robot_radius_m=0.2, inflation_margin_m=0.3, clearance_cost_weight=2.0,
                           clearance_cost_range_m=1.5)
    costmap = build_costmap(classes, frame_for(classes.shape), config)
    # Face distance from column c's centre to the wall at column 20: (|c - 20| - 0.5) * 0.25 m.
    face_m = (np.abs(np.arange(40) - 20) - 0.5).clip(0) * 0.25
    np.testing.assert_array_equal(costmap.traversable[7], face_m >= 0.5)
    row = costmap.cost[7].astype(np.float64)
    ok = costmap.traversable[7]
    np.testing.assert_allclose(row[ok], 2.0 * np.clip((1.5 - face_m[ok]) / 1.0, 0.0, 1.0), rtol=1e-6)
    assert np.isinf(row[~ok]).all()
    assert costmap.cost.dtype == np.float32 and costmap.traversable.dtype == bool


def test_unknown_space_is_free_or_an_obstacle_as_configured():
    classes = np.full((20, 20), UNKNOWN, dtype=np.int8)
    classes[5:15, 5:15] = FREE
    frame = frame_for(classes.shape)
    optimistic = build_costmap(classes, frame)
    assert optimistic.traversable.all() and (optimistic.cost == 0).all()
    cautious = build_costmap(classes, frame, CostmapConfig(unknown_is_free=False))
    assert not cautious.traversable[classes == UNKNOWN].any()
    assert cautious.traversable[7:13, 7:13].all() and not cautious.traversable[5].any()
    assert astar(optimistic, (0, 0), (19, 19)) is not None
    assert astar(cautious, (8, 8), (0, 0)) is None


def test_path_keeps_off_walls_when_clearance_costs():
    classes = np.full((24, 60), FREE, dtype=np.int8)
    classes[[0, -1], :] = OCCUPIED
    classes[:, [0, -1]] = OCCUPIED
    frame = frame_for(classes.shape)
    cheap = build_costmap(classes, frame, CostmapConfig(clearance_cost_weight=0.0))
    careful = build_costmap(classes, frame, CostmapConfig(clearance_cost_weight=3.0, clearance_cost_range_m=2.0))
    hugging = astar(cheap, (2, 2), (2, 57))
    centred = astar(careful, (2, 2), (2, 57))
    assert hugging.cells[:, 0].max() == 2  # nothing to gain by leaving the wall
    assert centred.cells[:, 0].max() >= 8  # drifts towards the middle, 2 m from the wall


def test_config_is_validated():
    with pytest.raises(ValueError, match="robot_radius_m"):
        CostmapConfig(robot_radius_m=-0.1)


def test_nearest_traversable_snaps_a_start_out_of_the_inflated_zone():
    classes = np.full((20, 20), FREE, dtype=np.int8)
    classes[:, 10] = OCCUPIED
    costmap = build_costmap(classes, frame_for(classes.shape))
    assert not costmap.traversable[5, 11]
    assert nearest_traversable(costmap, (5, 11), 3) == (5, 12)
    assert nearest_traversable(costmap, (5, 13), 3) == (5, 13)
    assert nearest_traversable(costmap, (5, 10), 1) is None  # both sides are two cells away
    assert nearest_traversable(costmap, (5, 10), 2) == (5, 8)  # a tie: raster order picks the left


def test_segment_check_agrees_with_dense_sampling_and_guards_corners():
    rng = np.random.default_rng(7)
    frame = frame_for((25, 25))
    t = np.linspace(0.0, 1.0, 2000)[:, None]
    for _ in range(300):
        traversable = rng.random((25, 25)) > 0.15
        a, b = rng.integers(0, 25, size=(2, 2))
        xy = np.array(frame.cell_to_world(a[0], a[1])) + t * (
            np.array(frame.cell_to_world(b[0], b[1])) - np.array(frame.cell_to_world(a[0], a[1]))
        )
        rows, cols = frame.world_to_cell(xy[:, 0], xy[:, 1])
        sampled_clear = bool(traversable[rows, cols].all())
        if segment_is_traversable(traversable, a, b):
            assert sampled_clear
        if not sampled_clear:
            assert not segment_is_traversable(traversable, a, b)
    corner = np.array([[True, False], [True, True]])
    assert not segment_is_traversable(corner, (0, 0), (1, 1))  # only touches (0, 1) at a corner: still refused
    assert segment_is_traversable(corner, (0, 0), (1, 0))


@pytest.mark.parametrize("seed", range(8))
def test_distance_field_matches_astar_costs(seed):
    from mjexplore.planning import distance_field

    rng = np.random.default_rng(100 + seed)
    classes = np.where(rng.random((30, 30)) < 0.2, OCCUPIED, FREE).astype(np.int8)
    frame = GridMap(np.zeros(classes.shape, bool), 0.25)
    cm = build_costmap(classes, frame, CostmapConfig(robot_radius_m=0.0, inflation_margin_m=0.0))
    free = np.argwhere(cm.traversable)
    start = tuple(free[rng.integers(len(free))])
    field = distance_field(cm, start)
    for goal in free[rng.choice(len(free), 10, replace=False)]:
        path = astar(cm, start, tuple(goal))
        if path is None:
            assert np.isinf(field[tuple(goal)])
        else:
            assert field[tuple(goal)] == pytest.approx(path.cost * 0.25, rel=1e-5)
    assert np.isinf(field[~cm.traversable]).all()
    capped = distance_field(cm, start, max_cost_m=1.0)
    assert np.all(np.isinf(capped) | (capped <= 1.0 + 1e-6))


def test_path_costs_to_agrees_with_the_full_field():
    from mjexplore.planning import distance_field, path_costs_to

    rng = np.random.default_rng(7)
    classes = np.where(rng.random((40, 40)) < 0.2, OCCUPIED, FREE).astype(np.int8)
    frame = GridMap(np.zeros(classes.shape, bool), 0.25)
    cm = build_costmap(classes, frame, CostmapConfig(robot_radius_m=0.0, inflation_margin_m=0.0))
    free = np.argwhere(cm.traversable)
    start = tuple(free[0])
    targets = np.concatenate([free[rng.choice(len(free), 12, replace=False)], [[-1, 3]]])
    field = distance_field(cm, start)
    got = path_costs_to(cm, start, targets)
    assert np.isinf(got[-1])  # outside the map
    assert np.allclose(got[:-1], field[targets[:-1, 0], targets[:-1, 1]], equal_nan=False)
    capped = path_costs_to(cm, start, targets[:-1], max_cost_m=2.0)
    expect = np.where(field[targets[:-1, 0], targets[:-1, 1]] <= 2.0, field[targets[:-1, 0], targets[:-1, 1]], np.inf)
    assert np.allclose(capped, expect)


@pytest.mark.parametrize("res, radius", [(0.25, 0.3), (0.1, 0.37), (0.05, 0.2)])
def test_lethal_zone_is_exact_on_random_maps(res, radius):
    """The soft cost comes from a chamfer distance; the lethal zone must still be the exact Euclidean one."""
    import cv2

    rng = np.random.default_rng(int(res * 100))
    classes = np.full((120, 120), FREE, dtype=np.int8)
    classes[rng.random(classes.shape) < 0.02] = OCCUPIED
    frame = GridMap(np.zeros(classes.shape, dtype=bool), res, (0.0, 0.0))
    costmap = build_costmap(classes, frame, CostmapConfig(robot_radius_m=radius, inflation_margin_m=0.0))
    exact = cv2.distanceTransform((classes != OCCUPIED).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    lethal = (np.maximum(exact - 0.5, 0.0) * res < radius) | (classes == OCCUPIED)
    np.testing.assert_array_equal(~costmap.traversable, lethal)


@pytest.mark.parametrize("shape", [(8, 12), (7, 12), (9, 5)])
def test_coarsen_keeps_cells_and_world_points_together(shape):
    """Odd sides are padded; fine cell (r, c) must be coarse cell (r // 2, c // 2) in world terms as well."""
    from mjexplore.planning import coarsen

    rng = np.random.default_rng(sum(shape))
    cost = rng.random(shape).astype(np.float32)
    cost[rng.random(shape) < 0.2] = np.inf
    frame = GridMap(np.zeros(shape, dtype=bool), 0.25, (1.0, -2.0))
    fine = Costmap(traversable=np.isfinite(cost), cost=cost, frame=frame)
    coarse = coarsen(fine, 2)
    assert coarse.shape == (-(-shape[0] // 2), -(-shape[1] // 2))
    for r in range(shape[0]):
        for c in range(shape[1]):
            x, y = frame.cell_to_world(r, c)
            assert coarse.frame.world_to_cell(x, y) == (r // 2, c // 2)
            assert coarse.cost[r // 2, c // 2] <= cost[r, c]  # the block's cheapest cell


def test_costmap_of_walls_in_a_corner_of_a_large_frame_is_the_whole_frame_transform():
    """The transforms run on the walls' bounding box alone; the costs must be those of the whole frame."""
    from mjexplore.planning.costmap import _costs

    rng = np.random.default_rng(7)
    config = CostmapConfig(clearance_cost_range_m=1.5)
    for _ in range(20):
        shape = tuple(int(s) for s in rng.integers(40, 90, size=2))
        classes = np.full(shape, UNKNOWN, dtype=np.int8)
        r, c = (int(v) for v in rng.integers(0, 30, size=2))
        classes[r:r + 12, c:c + 15] = FREE
        classes[r + rng.integers(0, 12), c:c + 15] = OCCUPIED
        classes[r:r + 12, c + rng.integers(0, 15)] = OCCUPIED
        costmap = build_costmap(classes, frame_for(shape), config)
        whole_cost, whole_lethal = _costs(classes == OCCUPIED, 0.25, config)
        whole_cost[whole_lethal] = np.inf
        np.testing.assert_array_equal(costmap.cost, whole_cost)
        np.testing.assert_array_equal(costmap.traversable, ~whole_lethal)


def test_costs_from_several_starts_are_the_minimum_of_their_own_searches_to_the_bit():
    """MinPos asks whether any teammate is nearer with one search from all of them; it must agree exactly."""
    from mjexplore.planning import path_costs_to

    rng = np.random.default_rng(11)
    for _ in range(30):
        cm = random_costmap(rng)
        cells = np.argwhere(cm.traversable)
        if len(cells) < 4:
            continue
        starts = cells[rng.choice(len(cells), size=min(3, len(cells)), replace=False)]
        targets = np.vstack([cells[rng.integers(len(cells), size=6)], [[-1, 0]]])  # one off the map
        targets = np.vstack([targets, targets[:2]])  # repeated targets
        cap = float(rng.choice([np.inf, 2.0]))
        single = np.min([path_costs_to(cm, tuple(s), targets, cap) for s in starts], axis=0)
        np.testing.assert_array_equal(path_costs_to(cm, starts, targets, cap), single)
    assert np.isinf(path_costs_to(cm, np.zeros((0, 2), dtype=np.int64), targets)).all()


def test_first_unbeaten_is_the_first_target_whose_cost_from_the_starts_is_not_below_its_own():
    """MinPos's rank-0 test by a search that stops early gives what comparing full `path_costs_to` costs gives,
    ties (own cost equal to the starts' cost) included."""
    from mjexplore.planning import first_unbeaten, path_costs_to

    rng = np.random.default_rng(12)
    checked = {"unbeaten": 0, "none": 0, "tie": 0}
    for _ in range(200):
        cm = random_costmap(rng)
        cells = np.argwhere(cm.traversable)
        if len(cells) < 4:
            continue
        starts = cells[rng.choice(len(cells), size=min(int(rng.integers(1, 4)), len(cells)), replace=False)]
        me = tuple(cells[rng.integers(len(cells))])
        targets = np.vstack([cells[rng.integers(len(cells), size=8)], [[-1, 0]]])  # one off the map
        own = path_costs_to(cm, me, targets)
        if rng.random() < 0.3:  # own costs equal to the starts' cost: a tie is not beaten
            own = path_costs_to(cm, starts, targets)
        if rng.random() < 0.2:
            own = own * rng.choice([0.5, 2.0])
        finite = np.isfinite(own) if rng.random() < 0.7 else np.ones(len(own), dtype=bool)
        order = np.argsort(own[finite], kind="stable")
        t, o = targets[finite][order], own[finite][order]
        expected = np.flatnonzero(path_costs_to(cm, starts, t) >= o)
        got = first_unbeaten(cm, starts, t, o)
        assert got == (int(expected[0]) if len(expected) else -1)
        checked["none" if got < 0 else "unbeaten"] += 1
        checked["tie"] += int(got >= 0 and path_costs_to(cm, starts, t[got:got + 1])[0] == o[got])
    assert min(checked.values()) > 5, checked
    cm = random_costmap(rng)
    assert first_unbeaten(cm, np.zeros((0, 2), dtype=np.int64), [[0, 0]], [1.0]) == 0  # nobody to beat it
    assert first_unbeaten(cm, [[0, 0]], np.zeros((0, 2), dtype=np.int64), []) == -1
    with pytest.raises(ValueError, match="non-decreasing"):
        first_unbeaten(cm, [[0, 0]], [[0, 0], [0, 1]], [2.0, 1.0])
    with pytest.raises(ValueError, match="NaN"):
        first_unbeaten(cm, [[0, 0]], [[0, 0]], [np.nan])


def _heap_dijkstra(costmap: Costmap, start: tuple[int, int]) -> np.ndarray:
    """A textbook heap Dijkstra with the planner's step costs and float64 sums, for bit-exact comparison."""
    import heapq

    h, w = costmap.shape
    cost = costmap.cost.astype(np.float64)
    g = np.full((h, w), np.inf)
    g[start] = 0.0
    queue = [(0.0, start)]
    done = np.zeros((h, w), dtype=bool)
    while queue:
        d, (r, c) = heapq.heappop(queue)
        if done[r, c]:
            continue
        done[r, c] = True
        for dr, dc in STEPS:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < h and 0 <= nc < w) or not np.isfinite(cost[nr, nc]):
                continue
            if dr and dc and not (np.isfinite(cost[nr, c]) and np.isfinite(cost[r, nc])):
                continue
            step = (SQRT2 if dr and dc else 1.0) * (1.0 + cost[nr, nc])
            if d + step < g[nr, nc]:
                g[nr, nc] = d + step
                heapq.heappush(queue, (d + step, (nr, nc)))
    return g


def test_distance_search_equals_a_heap_dijkstra_to_the_bit():
    """The bucket queue settles cells in another order than a heap; the costs must not differ at all."""
    from mjexplore.planning import path_costs_to

    rng = np.random.default_rng(21)
    for _ in range(25):
        shape = tuple(int(s) for s in rng.integers(3, 25, size=2))
        lethal = rng.random(shape) < 0.2
        cost = (rng.random(shape) * rng.choice([0.3, 1.0, 7.0])).astype(np.float32)  # fractional extras
        cost[lethal] = np.inf
        cm = Costmap(traversable=~lethal, cost=cost, frame=frame_for(shape, 1.0))
        cells = np.argwhere(~lethal)
        start = tuple(int(v) for v in cells[rng.integers(len(cells))])
        every = np.argwhere(np.ones(shape, dtype=bool))  # float64 costs of every cell (1 m cells: no scaling)
        np.testing.assert_array_equal(path_costs_to(cm, start, every), _heap_dijkstra(cm, start).reshape(-1))


def test_distance_search_refuses_negative_costs():
    from mjexplore.planning import path_costs_to

    cost = np.zeros((4, 4), dtype=np.float32)
    cost[2, 2] = -0.5
    cm = Costmap(traversable=np.ones((4, 4), dtype=bool), cost=cost, frame=frame_for((4, 4)))
    with pytest.raises(ValueError, match=">= 0"):
        path_costs_to(cm, (0, 0), np.array([[3, 3]]))
    with pytest.raises(ValueError, match="at most 1000"):
        CostmapConfig(clearance_cost_weight=5000.0)


@pytest.mark.parametrize("config", [CostmapConfig(unknown_is_free=False), CostmapConfig(robot_radius_m=1.2),
                                    CostmapConfig(clearance_cost_weight=0.0)])
def test_costmap_window_agrees_with_the_whole_frame_for_every_config(config):
    from mjexplore.planning.costmap import _costs

    rng = np.random.default_rng(8)
    for _ in range(10):
        shape = tuple(int(s) for s in rng.integers(30, 70, size=2))
        classes = np.full(shape, FREE, dtype=np.int8)
        r, c = (int(v) for v in rng.integers(0, 20, size=2))
        classes[r:r + 8, c:c + 9] = rng.choice([FREE, OCCUPIED, UNKNOWN], size=(8, 9), p=[0.6, 0.2, 0.2])
        obstacle = (classes == OCCUPIED) | ((classes == UNKNOWN) & (not config.unknown_is_free))
        costmap = build_costmap(classes, frame_for(shape), config)
        whole_cost, whole_lethal = _costs(obstacle, 0.25, config)
        whole_cost[whole_lethal] = np.inf
        np.testing.assert_array_equal(costmap.cost, whole_cost)
    empty = build_costmap(np.full((9, 9), FREE, dtype=np.int8), frame_for((9, 9)), config)
    assert empty.traversable.all() and (empty.cost == 0).all()


@pytest.mark.parametrize("config", [CostmapConfig(), CostmapConfig(unknown_is_free=False),
                                    CostmapConfig(robot_radius_m=0.6, clearance_cost_range_m=1.6)])
def test_costmap_builder_rebuilds_a_growing_map_as_build_costmap_does_to_the_bit(config, monkeypatch):
    """A map changed a patch at a time (walls added and cleared, unknown cells learnt, at the edges too, now
    and then everywhere): each costmap the builder patches is the one built from scratch."""
    from mjexplore.planning import CostmapBuilder, costmap as costmap_module

    patched = []
    real = costmap_module._patched
    monkeypatch.setattr(costmap_module, "_patched", lambda *a: patched.append(1) or real(*a))
    rng = np.random.default_rng(9)
    for _ in range(4):
        shape = tuple(int(s) for s in rng.integers(40, 90, size=2))
        frame = frame_for(shape)
        classes = np.full(shape, UNKNOWN, dtype=np.int8)
        builder = CostmapBuilder(frame, config)
        kinds = set()
        for step in range(25):
            if rng.random() < 0.1:  # a merge: changes everywhere
                classes = rng.choice([FREE, OCCUPIED, UNKNOWN], size=shape, p=[0.7, 0.1, 0.2]).astype(np.int8)
            elif rng.random() < 0.9:
                r, c = (int(rng.integers(-3, s)) for s in shape)
                patch = classes[max(r, 0):r + 6, max(c, 0):c + 6]
                patch[...] = rng.choice([FREE, OCCUPIED, UNKNOWN], size=patch.shape, p=[0.6, 0.25, 0.15])
            before = builder._costmap
            built = builder.build(classes)
            kinds.add("same" if built is before else "first" if before is None else "new")
            expected = build_costmap(classes, frame, config)
            np.testing.assert_array_equal(built.cost, expected.cost)
            np.testing.assert_array_equal(built.traversable, expected.traversable)
            assert not built.cost.flags.writeable and not built.traversable.flags.writeable
        assert {"first", "new"} <= kinds
    assert len(patched) > 30  # most rebuilds were patches, not whole-map builds
    with pytest.raises(ValueError, match="shape"):
        builder.build(np.zeros((3, 3), dtype=np.int8))


def test_costmap_builder_rebuilds_long_reaches_whole():
    """From a chamfer distance of about 32 cells on, OpenCV's transform rounds with the window's column
    alignment: a reach that long is rebuilt whole, so the costmaps still equal `build_costmap`'s (found by review:
    a patch differed by an ulp here)."""
    from mjexplore.planning import CostmapBuilder

    config = CostmapConfig(clearance_cost_range_m=3.0)
    frame = GridMap(np.zeros((172, 163), dtype=bool), 0.07, (0.0, 0.0))
    classes = np.full(frame.shape, FREE, dtype=np.int8)
    classes[91, 140] = OCCUPIED
    builder = CostmapBuilder(frame, config)
    builder.build(classes.copy())
    classes[1, 111] = OCCUPIED
    got, expected = builder.build(classes.copy()), build_costmap(classes, frame, config)
    np.testing.assert_array_equal(got.cost, expected.cost)
    np.testing.assert_array_equal(got.traversable, expected.traversable)


def test_map_costmaps_are_patched_yet_the_same_as_built_and_earlier_ones_stay_as_they_were():
    """`OccupancyMap.costmap` keeps a builder per config; a costmap handed out earlier is a value: later
    patches copy it rather than write into it."""
    from mjexplore.mapping import OccupancyMap

    occ = OccupancyMap(frame_for((40, 50)))
    occ.logodds[5:9, 5:30] = 3.0
    occ._changed(3)
    first = costmap_of(occ)
    kept = first.cost.copy()
    occ.logodds[20:22, 10:14] = 3.0
    occ._changed(3)
    second = costmap_of(occ)
    assert second is not first
    np.testing.assert_array_equal(first.cost, kept)
    np.testing.assert_array_equal(second.cost, build_costmap(occ.classes(), occ.frame).cost)
    assert costmap_of(occ, CostmapConfig(unknown_is_free=False)).traversable.sum() < second.traversable.sum()


def test_framed_cost_frames_the_grid_with_lethal_cells_and_is_kept_with_the_costmap():
    cost = np.arange(12, dtype=np.float32).reshape(3, 4)
    cost[1, 2] = np.inf
    cm = Costmap(traversable=np.isfinite(cost), cost=cost, frame=frame_for((3, 4), 1.0))
    framed, offsets = cm.framed
    assert cm.framed[0] is framed  # built once per costmap
    grid = framed.reshape(5, 6)
    np.testing.assert_array_equal(grid[1:-1, 1:-1], cost)
    assert np.isinf(grid[[0, -1], :]).all() and np.isinf(grid[:, [0, -1]]).all()
    node = 2 * 6 + 2  # cell (1, 1)
    for k, (dr, dc) in enumerate(STEPS):  # the searches' neighbour order
        assert node + offsets[0, k] == (2 + dr) * 6 + 2 + dc
        assert (offsets[3, k], offsets[4, k]) == (dr, dc)
        assert (offsets[1, k], offsets[2, k]) == (dr * 6, dc)


def test_paths_along_the_map_border_match_a_graph_search():
    """Corridors on the edge rows and columns: the framed searches must neither leave the map nor cut its corners."""
    from mjexplore.planning import path_costs_to

    cost = np.full((9, 11), np.inf, dtype=np.float32)
    cost[0, :] = cost[-1, :] = cost[:, 0] = cost[:, -1] = 0.5  # a ring corridor round the map's edge
    cost[4, :6] = 0.0  # and a spur into the middle from the left edge
    cm = Costmap(traversable=np.isfinite(cost), cost=cost, frame=frame_for(cost.shape, 1.0))
    every = np.argwhere(np.ones(cost.shape, dtype=bool))
    expected = _heap_dijkstra(cm, (0, 0)).reshape(-1)
    np.testing.assert_array_equal(path_costs_to(cm, (0, 0), every), expected)
    path = astar(cm, (0, 0), (8, 10))
    assert path is not None and path.cost == pytest.approx(expected[8 * 11 + 10])
    assert astar(cm, (4, 5), (0, 10)).cost == pytest.approx(_heap_dijkstra(cm, (4, 5))[0, 10])


def test_astar_reuses_its_scratch_arrays_without_leaking_between_searches():
    """Searches of same-size maps share the scratch arrays (stamped, never cleared): a search must not see the
    cells an earlier one reached, also across the stamps' wrap-around."""
    import importlib

    astar_module = importlib.import_module("mjexplore.planning.astar")
    rng = np.random.default_rng(5)
    maps = []
    for _ in range(3):
        cost = np.where(rng.random((20, 24)) < 0.25, np.inf, rng.random((20, 24)) * 2.0).astype(np.float32)
        cost[0, 0] = cost[-1, -1] = 0.0
        maps.append(Costmap(traversable=np.isfinite(cost), cost=cost, frame=frame_for(cost.shape, 1.0)))

    def plans():
        out = []
        for cm in maps:
            p = astar(cm, (0, 0), (19, 23))
            out.append(None if p is None else (p.cells.tolist(), p.cost))
        return out

    first = plans()
    assert plans() == first  # the same searches again, over the stamps the first ones left
    scratch = astar_module._SCRATCH[22 * 26]
    scratch[3] = np.iinfo(np.int32).max - 3  # the next search starts the stamps over
    assert plans() == first
    assert scratch[3] < 100
