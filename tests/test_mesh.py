"""Building meshes: a world exported as a mesh, a mesh sliced back into a map, and the round trip between them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh
from scipy import ndimage

from mjexplore.world import names
from mjexplore.app.cli import main
from mjexplore.errors import MapError
from mjexplore.maps import load_map, parse_ascii
from mjexplore.maps.catalog import resolve_map
from mjexplore.maps.mesh import LIDAR_MOUNT_HEIGHT_M, Y_UP_TO_Z_UP, MeshSliceConfig, slice_mesh
from mjexplore.world.builder import WALL_RGBA, build_world
from mjexplore.world.mesh import save_world_mesh

WALL_H = 2.5


def box(x0: float, y0: float, x1: float, y1: float, h: float = WALL_H) -> trimesh.Trimesh:
    """A closed wall box over [x0, x1] x [y0, y1], from the floor up to ``h``."""
    t = trimesh.transformations.translation_matrix([(x0 + x1) / 2, (y0 + y1) / 2, h / 2])
    return trimesh.creation.box(extents=[x1 - x0, y1 - y0, h], transform=t)


def ground(x0: float, y0: float, x1: float, y1: float) -> trimesh.Trimesh:
    return trimesh.Trimesh([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], [[0, 1, 2], [0, 2, 3]])


def two_room_building(entrance: bool = False) -> trimesh.Trimesh:
    """Two rooms in a 6 x 4 m shell of 0.2 m walls, joined by a 1 m door (y in [1.5, 2.5]) in the dividing wall
    at x = 3; the ground reaches 1 m beyond the shell. ``entrance``: a 0.9 m gap in the south wall at x in [1, 1.9]."""
    south = [box(0, 0, 1, 0.2), box(1.9, 0, 6, 0.2)] if entrance else [box(0, 0, 6, 0.2)]
    walls = [*south, box(0, 3.8, 6, 4), box(0, 0.2, 0.2, 3.8), box(5.8, 0.2, 6, 3.8),
             box(2.9, 0.2, 3.1, 1.5), box(2.9, 2.5, 3.1, 3.8)]
    return trimesh.util.concatenate([*walls, ground(-1, -1, 7, 5)])


def free_at(grid, x: float, y: float) -> bool:
    return bool(grid.is_free_world(x, y))


def write_mesh(mesh: trimesh.Trimesh, path: Path) -> Path:
    if path.suffix == ".glb":  # glTF is Y-up: store it the way a conforming exporter would
        mesh = mesh.copy()
        mesh.apply_transform(np.linalg.inv(Y_UP_TO_Z_UP))
    path.write_bytes(mesh.export(file_type=path.suffix[1:]) if path.suffix != ".obj"
                     else mesh.export(file_type="obj").encode())
    return path


# --- export ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".glb", ".obj", ".stl", ".ply"])
def test_exported_world_has_the_maps_extent_and_the_wall_boxes_volume(tmp_path, suffix):
    grid = resolve_map("tiny/two_rooms", cell_size_m=0.5)
    world = build_world(grid, 0)
    path = save_world_mesh(world, tmp_path / f"world{suffix}")
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # written in place of a temp file, none left over
    mesh = trimesh.load(path, force="mesh")
    if suffix == ".glb":
        assert mesh.bounds[:, 1] == pytest.approx([0.0, world.config.wall_height_m])  # stored Y-up
        mesh.apply_transform(Y_UP_TO_Z_UP)
    (x0, y0), (w, h) = grid.origin_xy_m, grid.size_m
    assert mesh.bounds == pytest.approx(np.array([[x0, y0, 0.0], [x0 + w, y0 + h, world.config.wall_height_m]]),
                                        abs=1e-6)
    rects = world.wall_rects
    boxes = float((rects[:, 2] * rects[:, 3]).sum()) * grid.cell_size_m**2 * world.config.wall_height_m
    assert mesh.volume == pytest.approx(boxes)  # the floor is one flat face at z = 0: no volume
    assert len(mesh.faces) == 12 * len(rects) + 2


def test_exported_glb_keeps_the_wall_colour(tmp_path):
    world = build_world(resolve_map("tiny/two_rooms"), 0)
    scene = trimesh.load(save_world_mesh(world, tmp_path / "w.glb"), force="scene")
    assert set(scene.geometry) == {"floor", "walls"}
    colours = scene.geometry["walls"].visual.vertex_colors
    assert (colours == np.round(np.asarray(WALL_RGBA) * 255)).all()


def test_cli_world_save_mesh_reports_the_file(tmp_path, capsys):
    out = tmp_path / "w.stl"
    assert main(["world", "tiny/two_rooms", "--robots", "1", "--save-mesh", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["mesh"] == str(out)
    assert len(trimesh.load(out, force="mesh").faces) > 0


def test_cli_refuses_an_unknown_mesh_suffix_before_building(tmp_path, capsys):
    assert main(["world", "tiny/two_rooms", "--save-mesh", str(tmp_path / "w.fbx")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown mesh suffix '.fbx'" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


# --- import ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".glb", ".ply"])
def test_two_room_building_becomes_two_connected_rooms(tmp_path, suffix):
    grid = load_map(write_mesh(two_room_building(), tmp_path / f"house{suffix}"))
    assert grid.cell_size_m == 0.25 and grid.origin_xy_m == pytest.approx((-1.0, -1.0))
    assert grid.shape == (24, 32)
    for x, y in [(1.5, 2.0), (4.5, 2.0), (3.0, 2.0), (0.35, 0.35), (5.65, 3.65)]:  # rooms, door, corners
        assert free_at(grid, x, y), (x, y)
    for x, y in [(3.0, 0.8), (3.0, 3.2), (0.1, 2.0), (5.9, 2.0), (3.0, 0.1), (3.0, 3.9)]:  # walls
        assert not free_at(grid, x, y), (x, y)
    for x, y in [(-0.5, 2.0), (6.5, 2.0), (3.0, -0.5), (3.0, 4.5)]:  # outside the shell, on the ground
        assert not free_at(grid, x, y), (x, y)
    assert ndimage.label(grid.free)[1] == 1  # both rooms, through the door
    # The free cells are the two rooms less the dividing wall's two columns beside the door.
    assert grid.free_count == 22 * 14 - 2 * (14 - 4)


def test_open_entrance_keeps_the_inside_and_walls_the_outside(tmp_path):
    path = write_mesh(two_room_building(entrance=True), tmp_path / "house.stl")
    grid = load_map(path)
    assert free_at(grid, 1.5, 0.4) and free_at(grid, 1.5, 2.0)  # the room behind the entrance
    assert not free_at(grid, 1.5, -0.5) and not free_at(grid, -0.5, 2.0)
    # The 1.2 m disk that finds the outside reaches into the 0.9 m doorway, no further: the rooms are as if closed.
    assert grid.free_count == 22 * 14 - 20 and ndimage.label(grid.free)[1] == 1
    with pytest.raises(MapError, match=r"house.stl: .*encloses no free space"):
        load_map(path, mesh=MeshSliceConfig(seal_gap_m=0.0))


def test_thick_walls_are_solid_and_open_walls_are_lines():
    # A 1 m thick shell: its inside (every cell centre within the solid) is wall, not a hollow between outlines.
    shell = trimesh.util.concatenate([box(0, 0, 6, 1), box(0, 5, 6, 6), box(0, 1, 1, 5), box(5, 1, 6, 5)])
    grid = slice_mesh(shell, 0.25)
    assert not grid.free[:, :4].any() and grid.free_count == 16 * 16
    # One single-sided wall (a quad, no solid) across the room: a line of wall, not a filled half-room.
    quad = trimesh.Trimesh([[3, 1, 0], [3, 5, 0], [3, 5, 2], [3, 1, 2]], [[0, 1, 2], [0, 2, 3]])
    split = slice_mesh(trimesh.util.concatenate([shell, quad]), 0.25)
    assert split.free_count == 16 * 16 - 16
    assert ndimage.label(split.free)[1] == 2


def test_y_up_flag_and_units(tmp_path):
    z_up = load_map(write_mesh(two_room_building(), tmp_path / "house.stl"))
    y_up = two_room_building()
    y_up.apply_transform(np.linalg.inv(Y_UP_TO_Z_UP))
    (tmp_path / "y.obj").write_text(y_up.export(file_type="obj"))
    assert load_map(tmp_path / "y.obj", mesh=MeshSliceConfig(up="y")) == z_up
    mm = two_room_building()
    mm.apply_scale(1000.0)
    (tmp_path / "mm.stl").write_bytes(mm.export(file_type="stl"))
    assert load_map(tmp_path / "mm.stl", mesh=MeshSliceConfig(scale=0.001)) == z_up
    with pytest.raises(MapError, match=r"mm.stl: .*too large.*--mesh-scale 0.001"):
        load_map(tmp_path / "mm.stl")


def test_default_slice_height_is_the_lidar_scan_plane():
    world = build_world(parse_ascii("#####\n#...#\n#...#\n#...#\n#####"), 1, seed=0)
    data = mujoco.MjData(world.model)
    mujoco.mj_kinematics(world.model, data)
    site = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, names.robot_prefix(0) + names.LIDAR_SITE)
    assert data.site_xpos[site, 2] == pytest.approx(LIDAR_MOUNT_HEIGHT_M)
    assert MeshSliceConfig().slice_height_m == LIDAR_MOUNT_HEIGHT_M


def test_low_walls_and_floor_offset(tmp_path):
    low = trimesh.util.concatenate([box(0, 0, 4, 0.2, h=0.2), box(0, 3.8, 4, 4, h=0.2), box(0, 0, 0.2, 4, h=0.2),
                                    box(3.8, 0, 4, 4, h=0.2)])
    with pytest.raises(MapError, match=r"low.stl: mesh rises 0.2 m above its floor"):
        load_map(write_mesh(low, tmp_path / "low.stl"))
    # A 0.3 m slab under the building: the floor is its top, and the section cuts the walls.
    slab = box(-1, -1, 7, 5, h=0.3)
    raised = two_room_building()
    raised.apply_translation([0, 0, 0.3])
    building = trimesh.util.concatenate([slab, raised])
    assert slice_mesh(building, 0.25, MeshSliceConfig(floor_offset_m=0.3)).free_count == 22 * 14 - 20


def test_gltf_reads_its_buffers_beside_it(tmp_path):
    y_up = two_room_building()
    y_up.apply_transform(np.linalg.inv(Y_UP_TO_Z_UP))
    files = trimesh.Scene(y_up).export(file_type="gltf")
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    assert load_map(tmp_path / "model.gltf").free_count == 22 * 14 - 20
    buffer = next(name for name in files if name.endswith(".bin"))
    (tmp_path / buffer).unlink()
    with pytest.raises(MapError, match=f"model.gltf: cannot read mesh: the file {buffer} it refers to is missing"):
        load_map(tmp_path / "model.gltf")


def test_a_mesh_that_misses_the_scan_plane(tmp_path):
    lamp = box(1, 1, 2, 2, h=1.0)
    lamp.apply_translation([0, 0, 1.0])  # from z = 1 to 2, above the LiDAR
    floating = trimesh.util.concatenate([ground(0, 0, 4, 4), lamp])
    with pytest.raises(MapError, match=r"float.stl: mesh has no wall at the slice height z = 0.25"):
        load_map(write_mesh(floating, tmp_path / "float.stl"))


@pytest.mark.parametrize("name,content", [
    ("bad.stl", b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n"),
    ("bad.glb", b"glTF\x02\x00\x00\x00junk"),
    ("empty.obj", b"# nothing here\n"),
    ("bad.ply", b"ply\nformat bogus\n"),
])
def test_bad_mesh_files_are_one_line_naming_the_file(tmp_path, capsys, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(MapError, match=f"^{re.escape(str(path))}: "):
        load_map(path)
    assert main(["world", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mjexplore: error: {path}: ") and err.count("\n") == 1 and "Traceback" not in err


def test_bad_mesh_options_are_one_line(tmp_path, capsys):
    path = write_mesh(two_room_building(), tmp_path / "house.stl")
    for flag, value in [("--mesh-up", "x"), ("--mesh-scale", "0"), ("--mesh-slice-height-m", "-1")]:
        assert main(["world", str(path), flag, value]) == 2
        err = capsys.readouterr().err
        assert err.startswith("mjexplore: error: MeshSliceConfig.") and err.count("\n") == 1


def test_cli_world_builds_from_a_mesh(tmp_path, capsys):
    path = write_mesh(two_room_building(), tmp_path / "house.stl")
    assert main(["world", str(path), "--robots", "2"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["map"] == "house" and summary["cell_size_m"] == 0.25 and summary["robots"] == 2
    assert summary["free_area_m2"] == pytest.approx((22 * 14 - 20) * 0.25**2)


# --- round trip -----------------------------------------------------------------------------------------------


THICK = """
###########
###########
###########
###.......#
###.###...#
###.###...#
###.###...#
###.......#
###########
"""


@pytest.mark.parametrize("spec,cell", [("tiny/two_rooms", 1.0), ("tiny/four_rooms", 0.25), ("thick", 0.5)])
@pytest.mark.parametrize("suffix", [".glb", ".stl"])
def test_world_to_mesh_to_map_gives_back_the_walls(tmp_path, spec, cell, suffix):
    grid = parse_ascii(THICK, cell_size_m=cell) if spec == "thick" else resolve_map(spec, cell_size_m=cell)
    path = save_world_mesh(build_world(grid, 0), tmp_path / f"world{suffix}")
    back = load_map(path, cell_size_m=cell)
    assert back.origin_xy_m == pytest.approx(grid.origin_xy_m, abs=1e-6)
    assert np.array_equal(back.occupied, grid.occupied)
