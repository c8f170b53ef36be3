"""Building meshes (``.obj``, ``.stl``, ``.glb``/``.gltf``, ``.ply``) -> `GridMap`, by slicing at the LiDAR's height.

The LiDAR sees the building in one horizontal plane, so that plane's section of the mesh is the map: trimesh cuts
the triangles into segments (pure numpy, no shapely), and each cell becomes

- a wall where a segment passes through it (exactly: every cell a segment enters, so walls thinner than a cell
  stay closed); a segment lying on a cell edge counts for the cell on its solid side, read from the face normal;
- a wall where its centre lies inside solid material: closed outlines (a watertight wall solid cut in two gives
  a closed loop) are filled by their nonzero winding number, so a wall thicker than a cell is solid, not two
  outlines around a hollow; open outlines (single-sided walls) are drawn but not filled;
- a wall where it lies outside the building, which is not explorable floor: outside is wherever a disk of
  diameter `MeshSliceConfig.seal_gap_m`, rolled in from beyond the mesh's footprint, can reach without touching
  a wall. It cannot pass an opening narrower than itself, so a building with an open front door keeps its
  inside (the doorway is walled where the disk reaches into it); with ``seal_gap_m = 0`` the outside is every
  free cell connected to the footprint's edge.

Frame: the mesh's x and y are the world's (metres after ``scale``), the map's lower-left corner is the lowest
x and y of the mesh, and z is up; glTF files are Y-up by their specification (trimesh loads them as stored), so
``up="auto"`` turns those upright. The floor is the mesh's lowest point unless ``floor_offset_m`` lifts it.
"""

from __future__ import annotations

import io
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mjexplore.errors import MapError
from mjexplore.maps.grid import MAX_CELLS, MAX_SIDE, GridMap, world_to_cell_affine

MESH_CELL_SIZE_M = 0.25
"""Default cell of a mesh map: the occupancy grid's resolution, fine enough for doors and 0.1-0.3 m walls."""
LIDAR_MOUNT_HEIGHT_M = 0.25
"""Height of the default robot's scan plane above the floor: the base body sits at the wheel radius (0.05 m)
and the ``lidar`` site 0.2 m above it (``assets/diffdrive.xml``); a test holds this to the compiled robot."""
UP_AXES = ("auto", "z", "y")
GLTF_SUFFIXES = (".glb", ".gltf")
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
"""Rotation taking a Y-up mesh (glTF's convention) to the world's Z-up frame: (x, y, z) -> (x, -z, y)."""
_EPS_CELLS = 1e-3
"""Tolerance in cells: a glTF stores float32 vertices, a few 1e-5 cells off on a large map, and a wall face on a
cell edge must land on its solid side, not on the floor beside it."""
_KEY_CELLS = 1e-6
"""Grid on which section endpoints are matched to find closed outlines (two faces compute a shared point a few
ulps apart)."""


@dataclass(frozen=True)
class MeshSliceConfig:
    """How a building mesh becomes a map (``--mesh-*`` flags)."""

    up: str = "auto"
    """Which mesh axis points up: z, y, or auto (y for glTF .glb/.gltf, whose convention it is; z otherwise)."""
    slice_height_m: float = LIDAR_MOUNT_HEIGHT_M
    """Height above the floor of the section that becomes the map: the default robot's LiDAR scan plane."""
    floor_offset_m: float = 0.0
    """Height of the floor above the mesh's lowest point (e.g. the thickness of a floor slab modelled below it)."""
    seal_gap_m: float = 1.2
    """The outside is where a disk this wide, rolled in from beyond the building, reaches: open doors up to this
    wide keep it out, and the inside stays explorable. 0: every free cell connected to the mesh's edge is outside."""
    scale: float = 1.0
    """Metres per mesh unit (0.001 for a mesh in millimetres)."""

    def __post_init__(self) -> None:
        if self.up not in UP_AXES:
            raise ValueError(f"MeshSliceConfig.up must be one of {', '.join(UP_AXES)}, got {self.up!r}")
        for name, low, strict in (("slice_height_m", 0.0, True), ("floor_offset_m", None, False),
                                  ("seal_gap_m", 0.0, False), ("scale", 0.0, True)):
            value = getattr(self, name)
            if not math.isfinite(value) or (low is not None and (value <= low if strict else value < low)):
                bound = "" if low is None else (" and positive" if strict else " and not negative")
                raise ValueError(f"MeshSliceConfig.{name} must be finite{bound}, got {value}")


def load_mesh_map(path: str | Path, cell_size_m: float | None = None,
                  config: MeshSliceConfig = MeshSliceConfig()) -> GridMap:
    """Load a building mesh and slice it into a map named after the file stem.

    Args:
        path: ``.obj``, ``.stl``, ``.glb``, ``.gltf`` or ``.ply`` file.
        cell_size_m: metres per cell (default `MESH_CELL_SIZE_M`).
        config: up axis, slice height, floor, door bridging, units.

    Raises:
        MapError: one line naming the file: unreadable or corrupt, no triangles, no wall at the slice height,
            too large a grid, or no enclosed free space.
    """
    path = Path(path)
    cell = MESH_CELL_SIZE_M if cell_size_m is None else float(cell_size_m)
    mesh = _read_mesh(path, config)
    return slice_mesh(mesh, cell, config, name=path.stem, where=path)


def _read_mesh(path: Path, config: MeshSliceConfig):
    """The file as one z-up `trimesh.Trimesh` in metres."""
    import trimesh

    suffix = path.suffix.lower()
    try:
        data = path.read_bytes()
    except OSError as err:
        raise MapError(f"cannot read file: {err.strerror}", path) from None
    # A corrupt file makes trimesh raise anything from struct.error to KeyError, and numpy warn on the way.
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            resolver = trimesh.resolvers.FilePathResolver(str(path.parent)) if suffix == ".gltf" else None
            mesh = trimesh.load(io.BytesIO(data), file_type=suffix[1:], resolver=resolver, force="mesh")
    except FileNotFoundError as err:  # a .gltf's buffer or texture beside it
        raise MapError(f"cannot read mesh: the file {err} it refers to is missing", path) from None
    except Exception as err:  # noqa: BLE001 (any failure of the parser is a bad file)
        detail = " ".join(str(err).split())[:120] or type(err).__name__
        raise MapError(f"cannot read mesh: {detail}", path) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MapError("mesh has no triangles", path)
    up = config.up if config.up != "auto" else ("y" if suffix in GLTF_SUFFIXES else "z")
    if up == "y":
        mesh.apply_transform(Y_UP_TO_Z_UP)
    if config.scale != 1.0:
        mesh.apply_scale(config.scale)
    return mesh


def slice_mesh(mesh, cell_size_m: float, config: MeshSliceConfig = MeshSliceConfig(), name: str = "",
               where: str | Path | None = None) -> GridMap:
    """The map of a z-up ``trimesh.Trimesh`` in metres, cut at ``config.slice_height_m`` above its floor.

    Raises:
        MapError: naming ``where``: bad vertices, no wall at the slice height, too large, nothing enclosed.
    """
    import trimesh

    if not (math.isfinite(cell_size_m) and cell_size_m > 0):
        raise MapError(f"cell size must be a positive number of metres, got {cell_size_m!r}", where)
    vertices = np.asarray(mesh.vertices, dtype=float)
    if not np.isfinite(vertices).all():
        raise MapError("mesh has non-finite vertex coordinates", where)
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    floor_z = low[2] + config.floor_offset_m
    cut_z = floor_z + config.slice_height_m
    if not cut_z < high[2]:
        raise MapError(f"mesh rises {high[2] - floor_z:.3g} m above its floor (z = {floor_z:.3g}), not up to the "
                       f"slice at {config.slice_height_m:g} m; is it Y-up (--mesh-up y) or in other units "
                       f"(--mesh-scale)?", where)
    span = high[:2] - low[:2]
    width, height = (max(1, math.ceil(s / cell_size_m - _EPS_CELLS)) for s in span)
    if width > MAX_SIDE or height > MAX_SIDE or width * height > MAX_CELLS:
        raise MapError(f"mesh spans {span[0]:.4g} x {span[1]:.4g} m, {height} x {width} cells of {cell_size_m:g} m: "
                       f"too large (at most {MAX_SIDE} per side and {MAX_CELLS} cells); in millimetres? "
                       f"(--mesh-scale 0.001)", where)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degenerate triangles divide by zero in the plane test
        lines, faces = trimesh.intersections.mesh_plane(mesh, [0.0, 0.0, 1.0], [0.0, 0.0, cut_z], return_faces=True)
    seg = np.asarray(lines, dtype=float).reshape(-1, 2, 3)[:, :, :2]
    normals = np.asarray(mesh.face_normals, dtype=float)[np.asarray(faces, dtype=np.int64)][:, :2]
    seg = _oriented(seg, normals)
    if seg.shape[0] == 0:
        raise MapError(f"mesh has no wall at the slice height z = {cut_z:.3g} ({config.slice_height_m:g} m above "
                       f"its floor)", where)

    # Work on the map with a free margin around it, wider than the outside's disk, so that the outside is one
    # region touching the margin's edge.
    radius = _disk_radius(config.seal_gap_m, cell_size_m)
    pad = radius + 2
    origin = (round(float(low[0]), 6), round(float(low[1]), 6))
    frame = GridMap(np.zeros((height + 2 * pad, width + 2 * pad), dtype=bool), cell_size_m,
                    (origin[0] - pad * cell_size_m, origin[1] - pad * cell_size_m))
    p00, inverse = world_to_cell_affine(frame)
    cells = (seg - p00) @ inverse.T + 0.5  # (N, 2, 2) fractional (row, col)
    walls = _segment_cells(_inset(seg, _EPS_CELLS * cell_size_m) - p00, inverse, frame.shape)
    closed = _closed_outlines(cells)
    walls |= _winding(cells[closed], frame.shape) != 0
    walls |= _outside(walls, radius)
    occupied = walls[pad : pad + height, pad : pad + width]
    if occupied.all():
        raise MapError(f"the section at {config.slice_height_m:g} m above the floor encloses no free space: the "
                       f"building is open to the outside wider than --mesh-seal-gap-m {config.seal_gap_m:g}, or "
                       f"its rooms are narrower than a cell", where)
    return GridMap(occupied, cell_size_m, origin, name)


def _disk_radius(seal_gap_m: float, cell_size_m: float) -> int:
    """Radius r in cells of the outside's disk (2r + 1 cells across): an opening ``seal_gap_m`` wide leaves at most
    ``floor(seal_gap_m / cell)`` free cells between its jambs, and a disk passes no fewer than 2r + 1."""
    return math.ceil(math.floor(seal_gap_m / cell_size_m + _EPS_CELLS) / 2)


def _oriented(seg: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N, 2, 2) segments turned so that the face's outward normal is on their right (solid on the left), without
    those of no length (a plane through a vertex makes points, not segments)."""
    d = seg[:, 1] - seg[:, 0]
    keep = np.hypot(d[:, 0], d[:, 1]) > 0
    seg, d, normals = seg[keep], d[keep], normals[keep]
    flip = d[:, 1] * normals[:, 0] - d[:, 0] * normals[:, 1] < 0
    seg[flip] = seg[flip][:, ::-1]
    return seg


def _inset(seg: np.ndarray, eps: float) -> np.ndarray:
    """Segments moved ``eps`` towards their solid side and shortened ``eps`` at each end, so that a wall face on
    a cell edge marks the wall's cells, not the floor's beside it or beyond its corner."""
    d = seg[:, 1] - seg[:, 0]
    unit = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    left = np.stack([-unit[:, 1], unit[:, 0]], axis=1)
    shrink = np.minimum(eps, 0.5 * np.hypot(d[:, 0], d[:, 1]))[:, None]
    out = seg + eps * left[:, None, :]
    out[:, 0] += shrink * unit
    out[:, 1] -= shrink * unit
    return out


def _segment_cells(seg_xy: np.ndarray, inverse: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: every cell that one of the segments (world offsets from cell (0, 0)'s centre) enters.

    A segment's cells are those of its ends and, at each grid line it crosses, the two cells either side of the
    crossing point."""
    ends = seg_xy @ inverse.T + 0.5  # (N, 2, 2) fractional (row, col)
    mask = np.zeros(shape, dtype=bool)
    rows, cols = [np.floor(ends[:, k, 0]) for k in (0, 1)], [np.floor(ends[:, k, 1]) for k in (0, 1)]
    for r, c in zip(rows, cols):
        mask[r.astype(np.int64), c.astype(np.int64)] = True
    for axis in (0, 1):  # lines of constant row, then of constant column
        a, b = ends[:, 0, axis], ends[:, 1, axis]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        first = np.floor(lo) + 1
        counts = np.maximum(np.ceil(hi) - first, 0).astype(np.int64)
        idx = np.repeat(np.arange(len(a)), counts)
        line = first[idx] + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
        t = (line - a[idx]) / (b[idx] - a[idx])
        other = np.floor(ends[idx, 0, 1 - axis] + t * (ends[idx, 1, 1 - axis] - ends[idx, 0, 1 - axis]))
        line, other = line.astype(np.int64), other.astype(np.int64)
        for side in (line - 1, line):
            if axis == 0:
                mask[side, other] = True
            else:
                mask[other, side] = True
    return mask


def _closed_outlines(cells: np.ndarray) -> np.ndarray:
    """(N,) bool: segments on closed outlines, whose every point has as many segments arriving as leaving (a
    watertight solid with consistent normals cuts into such loops; a single-sided wall does not)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = cells.shape[0]
    keys = np.round(cells.reshape(-1, 2) / _KEY_CELLS).astype(np.int64)
    _, ids = np.unique(keys, axis=0, return_inverse=True)
    ids = ids.reshape(n, 2)
    n_points = int(ids.max()) + 1
    balance = np.bincount(ids[:, 0], minlength=n_points) - np.bincount(ids[:, 1], minlength=n_points)
    graph = coo_matrix((np.ones(n), (ids[:, 0], ids[:, 1])), shape=(n_points, n_points))
    _, component = connected_components(graph, directed=False)
    open_component = np.zeros(int(component.max()) + 1, dtype=bool)
    open_component[component[balance != 0]] = True
    return ~open_component[component[ids[:, 0]]]


def _winding(cells: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32 winding number of the oriented segments around each cell centre, by a ray along +column."""
    height, width = shape
    diff = np.zeros((height, width + 1), dtype=np.int32)
    (r0, c0), (r1, c1) = cells[:, 0].T, cells[:, 1].T
    lo, hi = np.minimum(r0, r1), np.maximum(r0, r1)
    first = np.ceil(lo - 0.5)
    counts = np.maximum(np.ceil(hi - 0.5) - first, 0).astype(np.int64)  # centres r + 0.5 in [lo, hi)
    idx = np.repeat(np.arange(cells.shape[0]), counts)
    row = first[idx] + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
    t = (row + 0.5 - r0[idx]) / (r1[idx] - r0[idx])
    cross = c0[idx] + t * (c1[idx] - c0[idx])
    sign = np.where(r1[idx] > r0[idx], 1, -1).astype(np.int32)
    row = row.astype(np.int64)
    end = np.clip(np.ceil(cross - 0.5), 0, width).astype(np.int64)  # centres c + 0.5 < cross
    np.add.at(diff, (row, np.zeros_like(row)), sign)
    np.add.at(diff, (row, end), -sign)
    return np.cumsum(diff[:, :width], axis=1)


def _outside(walls: np.ndarray, radius: int) -> np.ndarray:
    """(H, W) bool: the free cells that a disk of ``radius`` cells reaches from the edge without touching a wall;
    ``walls`` has a free margin wider than ``radius``."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    clear = cv2.dilate(walls.astype(np.uint8), kernel) == 0  # where the disk's centre may be
    _, labels = cv2.connectedComponents(clear.astype(np.uint8), connectivity=4)
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    centres = np.isin(labels, edge[edge > 0])
    return cv2.dilate(centres.astype(np.uint8), kernel).astype(bool)  # no wall within a disk of a clear centre
