"""A built `World` as a triangle mesh (``.glb``, ``.obj``, ``.stl``, ``.ply``), for viewers and other simulators.

The mesh holds the building only: the floor (one upward-facing rectangle over the map at z = 0) and every wall
box, read from the compiled model, so it is the geometry the physics and the LiDAR meet. Robots are left out:
they move, and a mesh is a still scene. Metres, in the world frame of the MuJoCo model, z up; a ``.glb`` is
written Y-up as glTF specifies (x kept, glTF y = world z, glTF z = -world y), so that every glTF viewer shows it
upright, and `mjexplore.maps.mesh` turns it back when it reads one.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjexplore.world import names
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes
from mjexplore.maps.mesh import Y_UP_TO_Z_UP
from mjexplore.world.builder import WALL_RGBA, World

MESH_SUFFIXES = (".glb", ".obj", ".stl", ".ply")
FLOOR_RGBA = (0.30, 0.32, 0.34, 1.0)
"""The floor texture's mean colour."""


def check_mesh_path(path: str | Path) -> Path:
    """``path`` if its suffix names a format `save_world_mesh` writes, so a bad name fails before any work."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MjexploreError(f"--save-mesh {path}: unknown mesh suffix {path.suffix or '(none)'!r}; "
                             f"supported: {', '.join(MESH_SUFFIXES)}")
    return path


def world_meshes(world: World) -> dict:
    """``{"floor": Trimesh, "walls": Trimesh}`` in the world frame (z up), coloured as rendered; ``walls`` has one
    closed box of 12 triangles per wall geom, in geom order."""
    import trimesh

    model = world.physics_model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.WALLS_BODY)
    ids = np.flatnonzero((model.geom_bodyid == body) & (model.geom_type == mujoco.mjtGeom.mjGEOM_BOX))
    template = trimesh.creation.box(extents=(2.0, 2.0, 2.0))  # corners at +-1: scaled by each half-size
    corners = np.asarray(template.vertices)  # (8, 3)
    local = corners[None] * model.geom_size[ids][:, None, :]  # (N, 8, 3)
    xmat = data.geom_xmat[ids].reshape(-1, 3, 3)
    vertices = np.einsum("nij,nkj->nki", xmat, local) + data.geom_xpos[ids][:, None, :]
    faces = np.asarray(template.faces)[None] + 8 * np.arange(len(ids))[:, None, None]
    walls = trimesh.Trimesh(vertices.reshape(-1, 3), faces.reshape(-1, 3), process=False)
    walls.visual.face_colors = np.round(np.asarray(WALL_RGBA) * 255).astype(np.uint8)

    grid = world.grid
    (x0, y0), (w, h) = grid.origin_xy_m, grid.size_m
    floor = trimesh.Trimesh([[x0, y0, 0.0], [x0 + w, y0, 0.0], [x0 + w, y0 + h, 0.0], [x0, y0 + h, 0.0]],
                            [[0, 1, 2], [0, 2, 3]], process=False)
    floor.visual.face_colors = np.round(np.asarray(FLOOR_RGBA) * 255).astype(np.uint8)
    return {"floor": floor, "walls": walls}


def save_world_mesh(world: World, path: str | Path) -> Path:
    """Write the world's floor and walls to ``path`` (format by suffix: `MESH_SUFFIXES`), atomically.

    A ``.glb`` holds two coloured nodes, ``floor`` and ``walls``, Y-up; the other formats one z-up mesh (with
    vertex colours in ``.obj`` and ``.ply``; ``.stl`` has none).
    """
    import trimesh

    path = check_mesh_path(path)
    meshes = world_meshes(world)
    if path.suffix.lower() == ".glb":
        scene = trimesh.Scene()
        to_y_up = np.linalg.inv(Y_UP_TO_Z_UP)
        for name, mesh in meshes.items():
            if len(mesh.faces):
                scene.add_geometry(mesh, geom_name=name, node_name=name, transform=to_y_up)
        data = scene.export(file_type="glb")
    else:
        parts = [m for m in meshes.values() if len(m.faces)]
        data = trimesh.util.concatenate(parts).export(file_type=path.suffix.lower()[1:])
    return atomic_write_bytes(path, data.encode("utf-8") if isinstance(data, str) else data)
