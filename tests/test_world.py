import mujoco
import numpy as np
import pytest

from mjexplore.world import names
from mjexplore.maps.covering import rasterize
from mjexplore.errors import WorldError
from mjexplore.maps import parse_ascii
from mjexplore.maps.catalog import resolve_map
from mjexplore.world.spawn import Pose2D
from mjexplore.world.builder import build_world


def _wall_cells_from_model(world):
    """Rasterise the compiled wall boxes back onto the map grid through the world geometry."""
    m, grid = world.model, world.grid
    occ = np.zeros(grid.shape, bool)
    for g in range(world.wall_geom_adr, world.wall_geom_adr + len(world.wall_rects)):
        x, y = m.geom_pos[g][:2]
        hx, hy = m.geom_size[g][:2]
        r0, c0 = grid.world_to_cell(x - hx + 1e-6, y + hy - 1e-6)  # top-left cell
        r1, c1 = grid.world_to_cell(x + hx - 1e-6, y - hy + 1e-6)  # bottom-right cell
        occ[r0 : r1 + 1, c0 : c1 + 1] = True
    return occ


def test_walls_in_the_model_are_the_map(two_rooms_grid):
    world = build_world(two_rooms_grid, 2, seed=0)
    assert np.array_equal(_wall_cells_from_model(world), two_rooms_grid.occupied)
    assert np.array_equal(rasterize(world.wall_rects, two_rooms_grid.shape), two_rooms_grid.occupied)
    heights = world.model.geom_size[world.wall_geom_adr : world.wall_geom_adr + len(world.wall_rects), 2]
    assert np.allclose(heights, world.config.wall_height_m / 2)


def test_world_with_cell_size_scales_geometry():
    grid = parse_ascii("#####\n#...#\n#...#\n#...#\n#####", cell_size_m=0.5)
    world = build_world(grid, 1, seed=0)
    assert np.array_equal(_wall_cells_from_model(world), grid.occupied)
    assert world.summary()["free_area_m2"] == pytest.approx(9 * 0.25)
    assert world.start_poses[0][:2] == (1.25, 1.25)  # the only cell with clearance: the room's centre


def test_summary_fields_and_counts():
    world = build_world(resolve_map("room-64-64-8"), 4, seed=3)
    s = world.summary()
    for key in ("ngeom", "n_wall_boxes", "free_area_m2", "build_time_s"):
        assert key in s
    per_robot = len(world.robots[0].geom_ids)
    assert s["ngeom"] == s["n_wall_boxes"] + 1 + 4 * per_robot  # walls + floor + robots
    assert s["free_area_m2"] == 3232.0
    assert s["n_wall_boxes"] < 200  # merged, not one per wall cell (864 of them)
    assert world.model.nsensor == 4 * 360


def test_physics_model_is_the_world_without_the_beams():
    world = build_world(resolve_map("tiny/two_rooms"), 2, seed=1)
    m, p = world.model, world.physics_model
    assert p.nsensor == 0 and p.nsite == m.nsite - 2 * world.lidar.n_beams  # each robot keeps its lidar site
    for size in ("nq", "nv", "nu", "nbody", "njnt", "ngeom"):
        assert getattr(p, size) == getattr(m, size)
    for obj, n in ((mujoco.mjtObj.mjOBJ_GEOM, m.ngeom), (mujoco.mjtObj.mjOBJ_BODY, m.nbody),
                   (mujoco.mjtObj.mjOBJ_JOINT, m.njnt)):
        assert [mujoco.mj_id2name(m, obj, i) for i in range(n)] == [mujoco.mj_id2name(p, obj, i) for i in range(n)]
    np.testing.assert_array_equal(p.geom_size, m.geom_size)
    np.testing.assert_array_equal(p.body_mass, m.body_mass)


def test_large_map_builds_with_few_geoms():
    world = build_world(resolve_map("maze-128-128-10"), 2, seed=0)
    assert world.model.ngeom < 3000
    assert world.build_time_s < 30  # generous; the real figure is ~0.1 s


def test_compiled_xml_reloads():
    world = build_world(resolve_map("tiny/two_rooms"), 2, seed=1)
    m = mujoco.MjModel.from_xml_string(world.to_xml())
    assert m.ngeom == world.model.ngeom and m.nsensor == world.model.nsensor and m.nu == 4


def test_spawn_is_seeded_clear_and_separated(two_rooms_grid):
    a = build_world(two_rooms_grid, 3, seed=7).start_poses
    b = build_world(two_rooms_grid, 3, seed=7).start_poses
    c = build_world(two_rooms_grid, 3, seed=8).start_poses
    assert a == b and a != c
    for p in a:
        assert two_rooms_grid.is_free_world(p.x, p.y)
    for i in range(3):
        for j in range(i):
            assert np.hypot(a[i].x - a[j].x, a[i].y - a[j].y) >= 1.0


def test_too_many_robots_is_a_clear_error(box_grid):
    tiny = parse_ascii("#####\n#...#\n#####")
    with pytest.raises(WorldError, match="robots"):
        build_world(tiny, 5, seed=0)
    with pytest.raises(WorldError, match="between 0 and 8"):
        build_world(box_grid, 9, seed=0)


def test_given_poses_are_checked(box_grid):
    world = build_world(box_grid, 2, poses=[Pose2D(2.0, 2.0, 0.0), Pose2D(5.0, 5.0, 1.0)])
    assert world.start_poses[1] == Pose2D(5.0, 5.0, 1.0)
    with pytest.raises(WorldError, match="inside a wall"):
        build_world(box_grid, 1, poses=[Pose2D(0.5, 0.5, 0.0)])
    with pytest.raises(WorldError, match="outside the map"):
        build_world(box_grid, 1, poses=[Pose2D(-3.0, 0.5, 0.0)])
    with pytest.raises(WorldError, match="closer than"):
        build_world(box_grid, 2, poses=[Pose2D(2.0, 2.0, 0.0), Pose2D(2.3, 2.0, 0.0)])
    with pytest.raises(WorldError, match="poses given"):
        build_world(box_grid, 2, poses=[Pose2D(2.0, 2.0, 0.0)])


def test_robot_elements_are_prefixed(box_grid):
    world = build_world(box_grid, 3, seed=0)
    for i, h in enumerate(world.robots):
        assert mujoco.mj_id2name(world.model, mujoco.mjtObj.mjOBJ_BODY, h.base_body) == f"r{i}/{names.BASE_BODY}"
    assert mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_CAMERA, names.TOPDOWN_CAMERA) >= 0


def test_ring_model_is_one_robot_with_its_ring_and_empty_wall_slots():
    world = build_world(resolve_map("tiny/two_rooms"), 2, seed=1)
    ring = world.ring_model(1, 5)
    assert ring is world.ring_model(1, 5)  # compiled once
    assert ring.nsensor == world.lidar.n_beams and ring.nu == 2
    assert mujoco.mj_name2id(ring, mujoco.mjtObj.mjOBJ_BODY, "r1/base") >= 0
    assert mujoco.mj_name2id(ring, mujoco.mjtObj.mjOBJ_BODY, "r0/base") < 0
    assert mujoco.mj_name2id(ring, mujoco.mjtObj.mjOBJ_GEOM, f"{names.WALL_GEOM}_0") < 0
    slots = [mujoco.mj_name2id(ring, mujoco.mjtObj.mjOBJ_GEOM, f"{names.WALL_SLOT_GEOM}_{k}") for k in range(5)]
    assert min(slots) >= 0 and (ring.geom_rgba[slots, 3] == 0).all()  # invisible until the rig fills them
    assert (ring.geom_contype[slots] == 0).all() and (ring.geom_conaffinity[slots] == 0).all()
    assert world.ring_model(1, 0).ngeom == ring.ngeom - 5
    with pytest.raises(IndexError):
        world.ring_model(2, 5)
