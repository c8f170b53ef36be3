"""Occupancy mapping: analytic scans of a known room, the sensor model's rules, merging and coverage."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import ndimage

from mjexplore.sim.lidar import Scan
from mjexplore.mapping import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyConfig,
    OccupancyMap,
    coverage,
    merge,
    reachable_free_truth,
    world_to_fractional_cell,
)
from mjexplore.maps import GridMap, parse_ascii
from mjexplore.planning.costmap import costmap_of

ROOM = parse_ascii(
    """
    #########
    #.......#
    #.......#
    #.......#
    #.......#
    #########
    """
)
"""Interior x in [1, 8] m, y in [1, 5] m."""
FACTOR = 4  # 1 m truth cells at the default 0.25 m


def room_ranges(pose: tuple[float, float, float], angles: np.ndarray, box: tuple[float, float, float, float]):
    """Exact distance from a pose inside an axis-aligned box (x_lo, x_hi, y_lo, y_hi) to its walls."""
    x, y, yaw = pose
    x_lo, x_hi, y_lo, y_hi = box
    c, s = np.cos(yaw + angles), np.sin(yaw + angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (x_hi - x) / c, np.where(c < 0, (x_lo - x) / c, np.inf))
        ty = np.where(s > 0, (y_hi - y) / s, np.where(s < 0, (y_lo - y) / s, np.inf))
    return np.minimum(tx, ty)


def make_scan(pose, ranges, hit=None, valid=None, max_range_m: float = 25.0) -> Scan:
    n = len(ranges)
    angles = np.arange(n) * (2 * np.pi / n)
    return Scan(
        ranges_m=np.asarray(ranges, dtype=np.float32),
        angles_rad=angles.astype(np.float32),
        hit=np.ones(n, dtype=bool) if hit is None else np.asarray(hit, dtype=bool),
        valid=np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool),
        pose=pose,
        time_s=0.0,
        max_range_m=max_range_m,
    )


def room_scan(pose, n_beams: int = 360) -> Scan:
    angles = np.arange(n_beams) * (2 * np.pi / n_beams)
    return make_scan(pose, room_ranges(pose, angles, (1.0, 8.0, 1.0, 5.0)))


def fine(mask: np.ndarray) -> np.ndarray:
    return np.repeat(np.repeat(mask, FACTOR, axis=0), FACTOR, axis=1)


def test_for_grid_covers_the_grid_and_shares_its_convention():
    grid = GridMap(np.zeros((5, 7), dtype=bool), cell_size_m=1.0, origin_xy_m=(-3.2, 11.5))
    occ = OccupancyMap.for_grid(grid)
    assert occ.shape == (20, 28)
    assert occ.frame.origin_xy_m == grid.origin_xy_m
    assert occ.frame.size_m == grid.size_m
    assert occ.classes().dtype == np.int8 and (occ.classes() == UNKNOWN).all()
    rng = np.random.default_rng(0)
    xy = rng.uniform((-3.2, 11.5), (-3.2 + 7, 11.5 + 5), size=(500, 2))
    rc = np.floor(world_to_fractional_cell(occ.frame, xy)).astype(np.int64)
    rows, cols = occ.frame.world_to_cell(xy[:, 0], xy[:, 1])
    np.testing.assert_array_equal(rc[:, 0], rows)
    np.testing.assert_array_equal(rc[:, 1], cols)


def test_any_cell_size_works_with_any_resolution():
    # Mode "map" rounds the resolution to a whole fraction of the map's 1 m cells; "fixed" keeps it and covers
    # the 9 x 6 m rectangle with whole cells (a strip beyond the top and right edges).
    assert OccupancyMap.for_grid(ROOM, OccupancyConfig(resolution_m=0.3)).resolution_m == pytest.approx(1 / 3)
    fixed = OccupancyMap.for_grid(ROOM, OccupancyConfig(resolution_m=0.3, mode="fixed"))
    assert fixed.resolution_m == 0.3 and fixed.shape == (20, 30)
    assert OccupancyMap.for_grid(ROOM.with_cell_size(0.5), OccupancyConfig(resolution_m=0.125)).shape == (24, 36)
    with pytest.raises(ValueError, match="differs from OccupancyConfig.resolution_m"):
        OccupancyMap(fixed.frame, OccupancyConfig(resolution_m=0.25, mode="fixed"))


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="free_below"):
        OccupancyConfig(free_below=0.6)
    with pytest.raises(ValueError, match="l_miss"):
        OccupancyConfig(l_miss=0.1)


@pytest.mark.parametrize("pose", [(3.3, 2.7, 0.4), (6.9, 4.1, -2.0), (1.6, 1.2, 3.0)])
def test_one_scan_of_a_room_hits_its_walls_and_clears_its_inside(pose):
    occ = OccupancyMap.for_grid(ROOM)
    scan = room_scan(pose)
    scanned = occ.update(scan)
    classes = occ.classes()
    walls = fine(ROOM.occupied)
    inside = fine(ROOM.free)
    face = walls & ndimage.binary_dilation(inside)  # wall cells 4-adjacent to the room
    assert (classes[inside] == FREE).all()
    assert (classes[~face] != OCCUPIED).all()
    assert (classes[walls & ~face] == UNKNOWN).all()  # nothing seen through or behind a wall
    # Each beam's end, just past the wall surface (float32 ranges are off by up to ~1e-6 m), is a hit.
    a = pose[2] + scan.angles_rad.astype(np.float64)
    ends = scan.endpoints_world() + 1e-3 * np.stack([np.cos(a), np.sin(a)], axis=1)
    rows, cols = occ.frame.world_to_cell(ends[:, 0], ends[:, 1])
    assert (classes[rows, cols] == OCCUPIED).all()
    np.testing.assert_array_equal(scanned, occ.known_mask)
    np.testing.assert_array_equal(occ.free, classes == FREE)
    np.testing.assert_array_equal(occ.occupied, classes == OCCUPIED)
    np.testing.assert_array_equal(occ.unknown, classes == UNKNOWN)
    assert occ.explored_free_area_m2() == pytest.approx(ROOM.free_area_m2)


def test_a_scan_from_the_middle_of_the_room_hits_every_wall_face_cell():
    occ = OccupancyMap.for_grid(ROOM)
    occ.update(room_scan((4.3, 2.9, 0.2)))
    walls = fine(ROOM.occupied)
    face = walls & ndimage.binary_dilation(fine(ROOM.free))
    np.testing.assert_array_equal(occ.occupied, face)  # at 1 degree spacing no face cell is skipped


def test_max_range_returns_clear_but_do_not_mark():
    grid = GridMap(np.zeros((6, 6), dtype=bool))
    pose = (0.6, 3.1, 0.0)
    hit = OccupancyMap.for_grid(grid)
    hit.update(make_scan(pose, [4.0]))
    miss = OccupancyMap.for_grid(grid)
    scanned = miss.update(make_scan(pose, [4.0], hit=[False], max_range_m=4.0))
    end = miss.frame.world_to_cell(4.6, 3.1)
    assert hit.classes()[end] == OCCUPIED
    assert miss.classes()[end] == FREE
    assert not miss.occupied.any()
    np.testing.assert_array_equal(scanned, miss.free)
    assert np.count_nonzero(scanned) == 17  # 0.5 m to 4.5 m along one row: cells 2..18


def test_dropped_beams_are_ignored():
    pose = (4.2, 3.3, 0.1)
    full = room_scan(pose)
    valid = np.random.default_rng(3).random(360) > 0.3
    garbage = np.where(valid, full.ranges_m, 0.4)  # a dropped beam's range means nothing
    dropped = make_scan(pose, garbage, valid=valid)
    kept = Scan(full.ranges_m[valid], full.angles_rad[valid], full.hit[valid], full.valid[valid], pose, 0.0, 25.0)
    a, b = OccupancyMap.for_grid(ROOM), OccupancyMap.for_grid(ROOM)
    np.testing.assert_array_equal(a.update(dropped), b.update(kept))
    np.testing.assert_array_equal(a.logodds, b.logodds)


def test_beams_leaving_the_map_stay_inside_it():
    grid = GridMap(np.zeros((3, 3), dtype=bool), origin_xy_m=(10.0, -4.0))
    occ = OccupancyMap.for_grid(grid)
    n = 360
    scanned = occ.update(make_scan((11.5, -2.5, 0.0), np.full(n, 25.0), hit=np.ones(n, dtype=bool)))
    assert scanned.all() and occ.free.all()  # every end point lies outside: nothing is marked hit


def test_each_cell_changes_once_per_scan_and_stays_clamped():
    config = OccupancyConfig()
    occ = OccupancyMap.for_grid(ROOM, config)
    scan = room_scan((4.0, 3.0, 0.0), n_beams=2000)  # many beams cross the same cells
    occ.update(scan)
    assert set(np.unique(occ.logodds)) == {np.float32(0.0), np.float32(config.l_miss), np.float32(config.l_hit)}
    for _ in range(20):
        occ.update(scan)
    assert occ.logodds.min() == pytest.approx(config.l_min)
    assert occ.logodds.max() == pytest.approx(config.l_max)


def random_maps(rng: np.random.Generator, n: int) -> list[OccupancyMap]:
    base = OccupancyMap.for_grid(ROOM)
    values = np.array([-2.0, -0.8, -0.4, 0.0, 0.4, 0.8, 2.0], dtype=np.float32)  # ties of magnitude included
    return [OccupancyMap(base.frame, base.config, rng.choice(values, size=base.shape)) for _ in range(n)]


def test_merge_is_order_independent_and_idempotent():
    rng = np.random.default_rng(5)
    for _ in range(5):
        maps = random_maps(rng, 4)
        reference = merge(maps).logodds
        for perm in itertools.permutations(maps):
            np.testing.assert_array_equal(merge(list(perm)).logodds, reference)
        a, b, c = maps[:3]
        np.testing.assert_array_equal(merge([merge([a, b]), c]).logodds, merge([a, merge([b, c])]).logodds)
        np.testing.assert_array_equal(merge([a, a]).logodds, a.logodds)
        absorbed = a.copy()
        absorbed.absorb(b)
        np.testing.assert_array_equal(absorbed.logodds, merge([a, b]).logodds)
        assert not np.array_equal(absorbed.logodds, a.logodds)  # the copy is independent


def test_merge_of_two_robots_views_knows_what_either_saw():
    left, right = OccupancyMap.for_grid(ROOM), OccupancyMap.for_grid(ROOM)
    left.update(room_scan((2.0, 3.0, 0.0)))
    right.update(room_scan((7.0, 2.0, 0.0)))
    fused = merge([left, right])
    np.testing.assert_array_equal(fused.known_mask, left.known_mask | right.known_mask)


def test_merge_refuses_other_frames():
    a = OccupancyMap.for_grid(ROOM)
    b = OccupancyMap.for_grid(GridMap(ROOM.occupied, origin_xy_m=(1.0, 0.0)))
    with pytest.raises(ValueError, match="different frames"):
        merge([a, b])
    with pytest.raises(ValueError, match="at least one"):
        merge([])


def test_bytes_round_trip():
    occ = random_maps(np.random.default_rng(0), 1)[0]
    data = occ.to_bytes()
    assert len(data) == occ.nbytes == occ.shape[0] * occ.shape[1] * 4
    back = OccupancyMap.from_bytes(data, occ.frame, occ.config)
    np.testing.assert_array_equal(back.logodds, occ.logodds)


def test_coverage_of_a_fully_known_map_is_one_and_of_an_empty_map_zero():
    reachable = reachable_free_truth(ROOM, np.array([[2.5, 2.5]]))
    np.testing.assert_array_equal(reachable, fine(ROOM.free))
    empty = OccupancyMap.for_grid(ROOM)
    assert coverage(empty.free, reachable) == 0.0
    known = OccupancyMap(empty.frame, empty.config, np.where(fine(ROOM.free), -2.0, 3.5))
    assert coverage(known.free, reachable) == 1.0
    scanned = OccupancyMap.for_grid(ROOM)
    scanned.update(room_scan((4.4, 3.1, 0.0)))
    assert coverage(scanned.free, reachable) == pytest.approx(1.0)


def test_reachable_excludes_a_sealed_room():
    grid = parse_ascii(
        """
        #########
        #...#...#
        #...#...#
        #...##.##
        #########
        """
    )
    left = reachable_free_truth(grid, np.array([[1.5, 2.5]]))
    assert left.shape == (20, 36)
    expected = np.zeros(grid.shape, dtype=bool)
    expected[1:4, 1:4] = True
    np.testing.assert_array_equal(left, fine(expected))
    both = reachable_free_truth(grid, np.array([[1.5, 2.5], [6.5, 1.5]]))
    np.testing.assert_array_equal(both, fine(grid.free))
    with pytest.raises(ValueError, match="free cell"):
        reachable_free_truth(grid, np.array([[4.5, 2.5]]))  # on the dividing wall


def test_reachable_connectivity_at_diagonal_gaps():
    grid = parse_ascii(
        """
        #####
        #.#.#
        ##.##
        #####
        """
    )
    four = reachable_free_truth(grid, np.array([[1.5, 2.5]]), connectivity=4)
    eight = reachable_free_truth(grid, np.array([[1.5, 2.5]]), connectivity=8)
    assert np.count_nonzero(four) == 16 and np.count_nonzero(eight) == 3 * 16


@pytest.mark.parametrize("push_sigmas, min_free", [(2.0, 0.97), (0.0, None)])
def test_range_noise_does_not_grow_the_walls(monkeypatch, push_sigmas, min_free):
    # 40 sweeps with 5 cm Gaussian range noise from a few poses: pushed 2 sigma into the wall, the hits leave
    # the free cells along the walls free; unpushed (the old model), half the returns mark them occupied.
    import dataclasses

    import mjexplore.mapping.occupancy as occupancy

    monkeypatch.setattr(occupancy, "HIT_PUSH_SIGMAS", push_sigmas)
    rng = np.random.default_rng(0)
    occ = OccupancyMap.for_grid(ROOM)
    for k in range(40):
        pose = (2.5 + 3.0 * (k % 3) / 2, 2.0 + (k % 2) * 2.0, 0.1 * k)
        clean = room_scan(pose)
        noisy = clean.ranges_m + 0.05 * rng.standard_normal(clean.ranges_m.shape).astype(np.float32)
        occ.update(dataclasses.replace(clean, ranges_m=noisy, range_sigma_m=0.05))
    inside = fine(ROOM.free)
    rim = inside & ndimage.binary_dilation(fine(ROOM.occupied))  # free cells touching a wall
    free_rim = float((occ.classes()[rim] == FREE).mean())
    if min_free is not None:
        assert free_rim >= min_free
        assert (occ.classes()[fine(ROOM.occupied) & ndimage.binary_dilation(inside)] == OCCUPIED).mean() > 0.95
    else:
        assert free_rim < 0.5  # why the push exists


def test_caches_follow_the_classes_and_the_walls_they_depend_on():
    """A sweep that only confirms what the map holds keeps its classes and costmap; new walls renew both."""
    occ = OccupancyMap.for_grid(ROOM)
    pose = (4.5, 3.0, 0.0)
    angles = np.arange(360) * (2 * np.pi / 360)
    scan = make_scan(pose, room_ranges(pose, angles, (1.0, 8.0, 1.0, 5.0)))
    for _ in range(30):  # saturate the log-odds
        occ.update_cells(scan)
    classes, costmap = occ.classes(), costmap_of(occ)
    occ.update_cells(scan)
    assert occ.classes() is classes and costmap_of(occ) is costmap
    other = OccupancyMap.for_grid(ROOM)
    other.logodds[:] = 0.0
    wall = occ.frame.world_to_cell(4.5, 2.0)
    other.logodds[wall] = 3.0  # a teammate saw an obstacle in the middle of the room
    occ.absorb(other)
    assert occ.classes()[wall] == OCCUPIED and costmap_of(occ) is not costmap
    assert not costmap_of(occ).traversable[wall]
    before = occ.class_revision, occ.occupied_revision
    occ.absorb(OccupancyMap.for_grid(ROOM))  # an empty map teaches nothing
    assert (occ.class_revision, occ.occupied_revision) == before


def test_union_of_the_team_free_cells_is_that_of_the_merged_map():
    from mjexplore.mapping import union_team_free

    rng = np.random.default_rng(4)
    for n in (1, 3):
        maps = [OccupancyMap.for_grid(ROOM) for _ in range(n)]
        for m in maps:
            m.logodds[:] = rng.choice([-2.0, -0.1, 0.0, 0.1, 2.0], size=m.shape)
        ever = rng.random(maps[0].shape) < 0.1
        reachable = rng.random(maps[0].shape) < 0.7
        expect = ever | merge(maps).free
        added = expect & ~ever
        known, count = union_team_free(maps, ever, reachable)
        np.testing.assert_array_equal(ever, expect)
        assert (known, count) == (np.count_nonzero(added & reachable), np.count_nonzero(added))
        # At given cells (repeats allowed) only: the others stay as they were.
        ever2 = np.zeros_like(ever)
        cells = rng.integers(0, ever.size, size=50)
        known, count = union_team_free(maps, ever2, reachable, np.concatenate([cells, cells]))
        at = np.zeros(ever.size, dtype=bool)
        at[cells] = True
        np.testing.assert_array_equal(ever2.reshape(-1), at & merge(maps).free.reshape(-1))
        assert count == np.count_nonzero(ever2) and known == np.count_nonzero(ever2 & reachable)


def test_a_costmap_that_counts_unknown_as_obstacle_follows_every_class_change():
    from mjexplore.planning import CostmapConfig

    other = OccupancyMap.for_grid(ROOM)
    block = other.frame.world_to_cell(np.array([2.0, 4.0]), np.array([4.0, 2.0]))
    rows, cols = slice(block[0][0], block[0][1]), slice(block[1][0], block[1][1])
    other.logodds[rows, cols] = -3.0  # a teammate saw a 2 m x 2 m patch free
    for config in (CostmapConfig(), CostmapConfig(unknown_is_free=False)):
        occ = OccupancyMap.for_grid(ROOM)  # knows nothing yet
        costmap, classes = costmap_of(occ, config), occ.classes()
        occ.absorb(other)
        assert occ.classes() is not classes and (occ.classes()[rows, cols] == FREE).all()
        # No wall appeared: the default costmap stands; one that counts unknown cells as obstacles is renewed.
        assert (costmap_of(occ, config) is costmap) == config.unknown_is_free
        if not config.unknown_is_free:  # the patch's middle opened up
            assert not costmap.traversable[rows, cols].any() and costmap_of(occ, config).traversable[rows, cols].any()


def test_an_exchange_gives_each_map_what_its_partners_knew_before_it():
    from mjexplore.mapping import exchange_maps

    rng = np.random.default_rng(6)
    for _ in range(10):
        maps = [OccupancyMap.for_grid(ROOM) for _ in range(4)]
        for m in maps:
            m.logodds[:] = rng.choice([-2.0, -0.1, 0.0, 0.1, 2.0, 3.0], size=m.shape)
        partners = [[int(b) for b in np.flatnonzero(rng.random(4) < 0.5) if b != a] for a in range(4)]
        before = [m.logodds.copy() for m in maps]
        held = [m.logodds for m in maps]
        exchange_maps(maps, partners)
        for a, ps in enumerate(partners):
            expect = merge([OccupancyMap(maps[a].frame, maps[a].config, before[b]) for b in [a, *ps]])
            np.testing.assert_array_equal(maps[a].logodds, expect.logodds)
            np.testing.assert_array_equal(held[a], before[a])  # arrays handed out are never written to
