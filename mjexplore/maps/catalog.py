"""Resolve what a user types as MAP: a file, a bundled map's name, or a procedural recipe."""

from __future__ import annotations

from pathlib import Path

from mjexplore.errors import MapError
from mjexplore.maps.grid import GridMap
from mjexplore.maps.loaders import SUPPORTED_SUFFIXES, load_map
from mjexplore.maps.mesh import MeshSliceConfig
from mjexplore.maps.procedural import hall_map, maze_map, rooms_map
from mjexplore.paths import MAPS_DIR

_GENERATORS = {"maze": maze_map, "rooms": rooms_map, "hall": hall_map}


def _bundled_files() -> dict[str, Path]:
    """Bundled map name (its path below ``MAPS_DIR`` without suffix, e.g. ``tiny/room5``) -> its file.

    Where two files share a name (a ROS map's YAML and its image), the format listed first in
    ``SUPPORTED_SUFFIXES`` wins: the YAML, which names its image.
    """
    rank = {suffix: i for i, suffix in enumerate(SUPPORTED_SUFFIXES)}
    found: dict[str, Path] = {}
    for p in sorted(MAPS_DIR.rglob("*")):
        if p.suffix in rank and p.is_file():
            name = p.relative_to(MAPS_DIR).with_suffix("").as_posix()
            if name not in found or rank[p.suffix] < rank[found[name].suffix]:
                found[name] = p
    return found


def bundled_maps() -> list[str]:
    """Names of the maps shipped in ``maps/`` (without suffix), tiny test maps included."""
    return sorted(_bundled_files())


def resolve_map(spec: str, cell_size_m: float | None = None, mesh: MeshSliceConfig | None = None) -> GridMap:
    """Load ``spec``: a path; a bundled map name like ``room-64-64-8`` or ``tiny/room5``; or
    ``maze:SEED`` / ``rooms:SEED`` / ``hall:SEED`` for a procedural map. ``mesh`` says how a building mesh file is sliced.

    Raises:
        MapError: naming the spec and, for a name that matches nothing, the bundled maps.
    """
    kind, sep, arg = spec.partition(":")
    if sep and kind in _GENERATORS:
        try:
            seed = int(arg)
        except ValueError:
            raise MapError(f"procedural map seed must be an integer, got {arg!r}", spec) from None
        grid = _GENERATORS[kind](seed)
        return grid if cell_size_m is None else grid.with_cell_size(cell_size_m)
    path = Path(spec)
    if path.exists():
        return load_map(path, cell_size_m=cell_size_m, mesh=mesh)
    bundled = _bundled_files().get(spec)  # the exact name: what a user types is never a glob pattern
    if bundled is not None:
        return load_map(bundled, cell_size_m=cell_size_m, mesh=mesh)
    if path.suffix:
        return load_map(path, cell_size_m=cell_size_m, mesh=mesh)  # reports the missing file
    raise MapError(
        f"no such map file or bundled map; bundled: {', '.join(bundled_maps())}; procedural: maze:SEED, rooms:SEED, hall:SEED",
        spec,
    )
