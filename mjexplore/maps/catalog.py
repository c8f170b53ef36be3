"""Resolve what a user types as MAP: a file, a bundled map's name, or a procedural recipe."""

from __future__ import annotations

from pathlib import Path

from mjexplore.errors import MapError
from mjexplore.maps.grid import GridMap
from mjexplore.maps.loaders import load_map
from mjexplore.maps.procedural import maze_map, rooms_map
from mjexplore.paths import MAPS_DIR

_GENERATORS = {"maze": maze_map, "rooms": rooms_map}


def bundled_maps() -> list[str]:
    """Names of the maps shipped in ``maps/`` (without suffix), tiny test maps included."""
    return sorted(p.stem if p.parent == MAPS_DIR else f"{p.parent.name}/{p.stem}"
                  for p in MAPS_DIR.rglob("*") if p.suffix in (".map", ".txt", ".yaml", ".png", ".pgm"))


def resolve_map(spec: str, cell_size_m: float | None = None) -> GridMap:
    """Load ``spec``: a path; a bundled map name like ``room-64-64-8`` or ``tiny/room5``; or
    ``maze:SEED`` / ``rooms:SEED`` for a procedural map.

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
        return load_map(path, cell_size_m=cell_size_m)
    for candidate in sorted(MAPS_DIR.glob(f"{spec}.*")):
        return load_map(candidate, cell_size_m=cell_size_m)
    if path.suffix:
        return load_map(path, cell_size_m=cell_size_m)  # reports the missing file
    raise MapError(
        f"no such map file or bundled map; bundled: {', '.join(bundled_maps())}; procedural: maze:SEED, rooms:SEED",
        spec,
    )
