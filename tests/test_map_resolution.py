"""Maps at their own resolution: any truth cell size with any occupancy resolution, SLAM maps end to end."""

from __future__ import annotations

import importlib.util
import json
import math
from fractions import Fraction
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from mjexplore.app.cli import main
from mjexplore.errors import MapError
from mjexplore.mapping import occupancy
from mjexplore.mapping import (OccupancyConfig, OccupancyMap, free_truth, occupancy_frame,
                               reachable_free_truth)
from mjexplore.maps import GridMap, load_map
from mjexplore.sim.physics import Simulation
from mjexplore.world.builder import build_world

DATA = Path(__file__).parent / "data"
FLAT = DATA / "slam_flat_5cm.yaml"
"""A 6 x 4 m two-room flat as map_saver writes it: 120 x 80 px at 0.05 m (`data/make_slam_map.py`)."""
FLAT_GRID = load_map(FLAT)


def _slam_maps():
    spec = importlib.util.spec_from_file_location("make_slam_map", DATA / "make_slam_map.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def slam_flat(tmp_path: Path, cell_m: float) -> GridMap:
    """The committed flat's layout drawn at another cell size."""
    maps = _slam_maps()
    return load_map(maps.write_map(tmp_path / "flat", maps.draw(6.0, 4.0, cell_m, seed=0), cell_m, (-1.5, -2.0)))


@pytest.mark.parametrize("cell, mode, expected", [
    (1.0, "map", 0.25), (0.5, "map", 0.25), (2.0, "map", 0.25), (0.3, "map", 0.3), (0.05, "map", 0.25),
    (0.03, "map", 0.24), (0.1, "map", 0.3), (0.04, "map", 0.24), (0.05, "fixed", 0.25), (0.3, "fixed", 0.25),
])
def test_resolution_follows_the_map_or_stays_fixed(cell, mode, expected):
    assert OccupancyConfig(mode=mode).resolution_for(cell) == expected


def reference_free_truth(occupied: np.ndarray, cell: Fraction, res: Fraction, shape: tuple[int, int]) -> np.ndarray:
    """Exact (rational) rule, cell by cell: free where every map cell overlapping the occupancy cell with a
    positive area is free, and the occupancy cell lies inside the map."""
    h, w = occupied.shape
    out = np.zeros(shape, dtype=bool)
    for i in range(shape[0]):
        u = shape[0] - 1 - i  # rows counted from the bottom
        y0, y1 = u * res, (u + 1) * res
        us = [v for v in range(h) if v * cell < y1 and (v + 1) * cell > y0]
        for j in range(shape[1]):
            x0, x1 = j * res, (j + 1) * res
            if x1 > w * cell or y1 > h * cell:
                continue
            cs = [c for c in range(w) if c * cell < x1 and (c + 1) * cell > x0]
            out[i, j] = not any(occupied[h - 1 - v, c] for v in us for c in cs)
    return out


@pytest.mark.parametrize("cell, res, size", [
    (Fraction(1), Fraction(1, 4), (9, 11)),  # 1 m maps at 0.25 m: the cells repeated
    (Fraction(1, 2), Fraction(1, 8), (7, 5)),
    (Fraction(1, 20), Fraction(1, 4), (81, 77)),  # SLAM 0.05 m, 5 x 5 blocks, a partial block at the top/right
    (Fraction(3, 100), Fraction(6, 25), (130, 150)),  # SLAM 0.03 m, 8 x 8 blocks at 0.24 m
    (Fraction(3, 100), Fraction(1, 4), (130, 150)),  # edges that do not coincide
    (Fraction(7, 100), Fraction(1, 4), (60, 50)),
    (Fraction(3, 10), Fraction(1, 4), (9, 13)),  # a coarse map, not a multiple
    (Fraction(1), Fraction(3, 10), (6, 7)),
])
def test_free_truth_is_the_exact_rule_on_random_maps(cell, res, size):
    rng = np.random.default_rng(int(cell.denominator * 7 + res.denominator))
    for _ in range(3):
        # Walls of about an occupancy cell's size, at random offsets, and single-pixel specks.
        block = max(1, int(res / cell))
        coarse = rng.random((size[0] // block + 2, size[1] // block + 2)) < 0.2
        shift = rng.integers(0, block, size=2)
        occupied = np.repeat(np.repeat(coarse, block, axis=0), block, axis=1)[shift[0]:, shift[1]:][:size[0], :size[1]]
        occupied = occupied | (rng.random(size) < 0.002)
        grid = GridMap(occupied, float(cell), (-1.3, 2.7))
        frame = occupancy_frame(grid, float(res))
        assert frame.shape == tuple(math.ceil(side * cell / res) for side in size)  # exact, in fractions
        assert frame.origin_xy_m == grid.origin_xy_m
        expected = reference_free_truth(occupied, cell, res, frame.shape)
        assert 0.05 < expected.mean() < 0.95
        np.testing.assert_array_equal(free_truth(grid, frame), expected)


def test_free_truth_of_whole_subdivisions_is_the_map_repeated_either_way():
    occupied = np.random.default_rng(3).random((6, 8)) < 0.3
    grid = GridMap(occupied, 1.0)
    repeated = np.repeat(np.repeat(~occupied, 4, axis=0), 4, axis=1)
    np.testing.assert_array_equal(free_truth(grid, occupancy_frame(grid, 0.25)), repeated)
    # One row more than the map holds takes the general path: the same cells, and the extra top row not free.
    taller = GridMap(np.zeros((25, 32), dtype=bool), 0.25)
    general = free_truth(grid, taller)
    assert not general[0].any()
    np.testing.assert_array_equal(general[1:], repeated)


@pytest.mark.parametrize("cell, mode, res", [(0.05, "map", 0.25), (0.03, "map", 0.25), (0.03, "fixed", 0.25),
                                             (0.05, "fixed", 0.22)])
def test_free_area_of_a_slam_map_matches_within_a_cells_rim(tmp_path, cell, mode, res):
    """Truth free cells hold only free map pixels; every free pixel farther than one occupancy cell from any
    wall pixel lies in one; so the free area lost is the rim within a cell of the walls, and no more."""
    grid = FLAT_GRID if cell == 0.05 else slam_flat(tmp_path, cell)
    occ = OccupancyMap.for_grid(grid, OccupancyConfig(resolution_m=res, mode=mode))
    truth = free_truth(grid, occ.frame)
    rows, cols = np.indices(grid.shape)
    x, y = grid.cell_to_world(rows, cols)
    fr, fc = occ.frame.world_to_cell(x, y)  # the occupancy cell of every pixel centre (all on the frame)
    in_truth = truth[fr, fc]
    assert not (in_truth & grid.occupied).any()
    k = int(np.ceil(occ.resolution_m / cell + 0.5)) - 1  # wall pixels this many pixels away can reach the cell
    near_wall = cv2.dilate(grid.occupied.astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8)) != 0
    assert in_truth[grid.free & ~near_wall].all()
    free_m2, truth_m2 = grid.free_area_m2, truth.sum() * occ.resolution_m**2
    rim_m2 = np.count_nonzero(grid.free & near_wall) * cell**2
    assert free_m2 - rim_m2 - 1e-9 <= truth_m2 <= free_m2 + 1e-9
    assert truth_m2 > 0.7 * free_m2



def old_reachable(grid: GridMap, starts_xy: np.ndarray, factor: int, connectivity: int) -> np.ndarray:
    """What `reachable_free_truth` computed before any cell size worked: components of the map's own cells."""
    rows, cols = grid.world_to_cell(starts_xy[:, 0], starts_xy[:, 1])
    _, labels = cv2.connectedComponents(grid.free.astype(np.uint8), connectivity=connectivity)
    reach = np.isin(labels, np.unique(labels[rows, cols]))
    return np.repeat(np.repeat(reach, factor, axis=0), factor, axis=1)


@pytest.mark.parametrize("general", [False, True])
@pytest.mark.parametrize("factor, connectivity", [(4, 4), (4, 8), (2, 4), (1, 4)])
def test_reachable_truth_of_whole_subdivisions_is_as_before(monkeypatch, general, factor, connectivity):
    """The bundled 1 m maps at 0.25 m must score exactly as they did, by the shortcut for whole subdivisions
    and by the general rule (components of the resampled truth, at the occupancy resolution) alike."""
    if general:
        monkeypatch.setattr(occupancy, "_subdivision", lambda grid, frame: 0)
    rng = np.random.default_rng(factor * 10 + connectivity)
    for _ in range(20):
        occupied = rng.random((12, 15)) < 0.4
        occupied[0] = occupied[-1] = occupied[:, 0] = occupied[:, -1] = True
        grid = GridMap(occupied, 1.0, (2.0, -3.0))
        free = np.argwhere(grid.free)
        if len(free) == 0:
            continue
        picks = free[rng.choice(len(free), size=min(2, len(free)), replace=False)]
        x, y = grid.cell_to_world(picks[:, 0], picks[:, 1])
        starts = np.stack([x, y], axis=1) + rng.uniform(-0.49, 0.49, size=(len(picks), 2))
        np.testing.assert_array_equal(reachable_free_truth(grid, starts, 1.0 / factor, connectivity),
                                      old_reachable(grid, starts, factor, connectivity))


def test_a_crack_narrower_than_a_cell_connects_nothing():
    """A closed door's one-pixel gap joins the rooms at the map's 5 cm but no robot passes it; at the
    occupancy resolution it joins nothing."""
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[[0, -1]] = occupied[:, [0, -1]] = True
    occupied[:, 30:33] = True
    occupied[20, 30:33] = False  # the crack
    grid = GridMap(occupied, 0.05)
    start = np.array([[0.5, 1.0]])
    assert reachable_free_truth(grid, start, 0.05)[:, 40].any()  # through the crack at 5 cm
    coarse = reachable_free_truth(grid, start, 0.25)
    assert coarse[:, :6].any() and not coarse[:, 7:].any()


def test_a_start_beside_a_wall_pixel_seeds_from_the_nearest_free_cell():
    occupied = np.zeros((40, 40), dtype=bool)
    occupied[[0, -1]] = occupied[:, [0, -1]] = True
    occupied[20, 20] = True  # a speck in the start's 0.25 m cell
    grid = GridMap(occupied, 0.05)
    reach = reachable_free_truth(grid, np.array([[1.06, 0.9]]), 0.25)  # a free pixel beside the speck
    frame = occupancy_frame(grid, 0.25)
    assert not reach[frame.world_to_cell(1.06, 0.9)]
    assert reach.sum() == free_truth(grid, frame).sum() == 8 * 8 - 4 * 8 + 4 - 1  # the ring and the speck's cell
    with pytest.raises(MapError, match="no occupancy cell of 2 m wholly on free space"):
        reachable_free_truth(grid, np.array([[1.0, 1.0]]), 2.0)


def test_occupancy_grids_too_large_are_refused_in_one_line():
    grid = GridMap(np.zeros((4, 4), dtype=bool), 1000.0, name="huge")
    with pytest.raises(MapError, match=r"^huge: an occupancy grid of 0\.25 m cells .* 16000 x 16000 cells"):
        OccupancyMap.for_grid(grid, OccupancyConfig(mode="fixed"))


def _unculled(world, qpos) -> np.ndarray:
    """Every robot's rangefinders in the world model as built (every wall present), no return as max range."""
    d = mujoco.MjData(world.model)
    d.qpos[:] = qpos
    mujoco.mj_forward(world.model, d)
    n, far = world.lidar.n_beams, world.lidar.max_range_m
    raw = np.concatenate([d.sensordata[h.beam_adr:h.beam_adr + n] for h in world.robots])
    return np.where((raw < 0) | (raw >= far), far, raw)


@pytest.mark.parametrize("cell", [0.05, 0.03])
def test_culled_lidar_reads_what_unculled_does_on_fine_slam_maps(tmp_path, cell):
    """The culler walks beams over the truth grid; at 3-5 cm its many small ragged boxes must change nothing."""
    grid = FLAT_GRID if cell == 0.05 else slam_flat(tmp_path, cell)
    world = build_world(grid, 2, seed=1)
    sim = Simulation(world)
    rng = np.random.default_rng(0)
    for _ in range(6):
        sim.step(rng.uniform(-5, 15, size=(2, 2)), 0.5, lidar=False)
        culled = np.concatenate([s.ranges_m for s in sim.scan()])
        np.testing.assert_allclose(culled, _unculled(world, sim.data.qpos), atol=1e-5)


def test_explore_cli_on_a_slam_map_reaches_the_goal(tmp_path, capsys):
    code = main(["explore", str(FLAT), "--robots", "2", "--planner", "nearest", "--seed", "0", "--out",
                 str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "note:" not in err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] and m["termination_reason"] == "coverage" and m["coverage"] >= 0.99
    assert m["occupancy"] == {"mode": "map", "resolution_m": 0.25, "map_cell_size_m": 0.05, "cell_size_flag_m": None,
                              "map_file_resolution_m": 0.05}
    assert m["config"]["occupancy"]["mode"] == "map"


def test_cell_size_overriding_a_yaml_says_so_and_is_recorded(tmp_path, capsys):
    code = main(["explore", str(FLAT), "--robots", "1", "--cell-size", "0.04", "--occupancy-mode", "fixed",
                 "--occupancy-resolution-m", "0.22", "--out", str(tmp_path), "--time-limit", "60"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert [line for line in err.splitlines() if line.startswith("mjexplore")] == [
        "mjexplore: note: --cell-size 0.04 overrides slam_flat_5cm.yaml's resolution 0.05 m"]
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["occupancy"] == {"mode": "fixed", "resolution_m": 0.22, "map_cell_size_m": 0.04, "cell_size_flag_m": 0.04,
                              "map_file_resolution_m": 0.05}
    assert m["world"]["cell_size_m"] == 0.04


@pytest.mark.parametrize("args, message", [
    (["--cell-size", "0"], "--cell-size must be a positive number of metres, got 0.0"),
    (["--cell-size", "-0.05"], "--cell-size must be a positive number of metres, got -0.05"),
    (["--cell-size", "nan"], "--cell-size must be a positive number of metres, got nan"),
    (["--cell-size", "inf"], "--cell-size must be a positive number of metres, got inf"),
    (["--occupancy-mode", "exact"], "OccupancyConfig.mode must be one of map, fixed, got 'exact'"),
    (["--occupancy-resolution-m", "0"], "OccupancyConfig.resolution_m must be a positive length (m), got 0.0"),
    (["--occupancy-resolution-m", "0.0001"], "slam_flat_5cm: an occupancy grid of 0.0001 m cells"),
    (["--occupancy-resolution-m", "50"], "slam_flat_5cm: the start"),
])
def test_bad_cell_sizes_and_resolutions_are_one_line(tmp_path, capsys, args, message):
    assert main(["explore", str(FLAT), "--robots", "1", "--out", str(tmp_path)] + args) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjexplore: error: ") and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "metrics.json").exists()
