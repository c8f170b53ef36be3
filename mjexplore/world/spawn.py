"""Seeded start poses: free cells with clearance from walls and from each other."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage

from mjexplore.errors import WorldError
from mjexplore.maps.grid import GridMap


class Pose2D(NamedTuple):
    """Planar pose in the world frame."""

    x: float
    y: float
    yaw: float


def clearance_m(grid: GridMap) -> np.ndarray:
    """(H, W) float64 distance from each free cell centre to the nearest wall cell edge, in metres."""
    # Distance between cell centres minus half a cell: the gap from this centre to the wall's face.
    d = ndimage.distance_transform_edt(grid.free) * grid.cell_size_m
    return np.where(grid.free, d - 0.5 * grid.cell_size_m, 0.0)


def sample_poses(
    grid: GridMap,
    n: int,
    rng: np.random.Generator,
    clearance: float,
    separation: float,
    cluster_radius_m: float | None = None,
) -> list[Pose2D]:
    """``n`` poses at cell centres with at least ``clearance`` m to walls and ``separation`` m between them.

    With ``cluster_radius_m`` the team starts together: the first robot anywhere, the others within that
    radius of it and connected to it through free space (a team that enters a building together).

    Raises:
        WorldError: when fewer than ``n`` such poses exist (after trying every candidate once).
    """
    if n < 0:
        raise WorldError(f"number of robots must be >= 0, got {n}")
    rows, cols = np.nonzero(clearance_m(grid) >= clearance)
    if rows.size < n:
        raise WorldError(
            f"map {grid.name or '?'}: only {rows.size} free cells have {clearance:.2f} m clearance for a robot, "
            f"cannot place {n} robots"
        )
    xs, ys = grid.cell_to_world(rows, cols)
    order = rng.permutation(rows.size)
    chosen: list[Pose2D] = []
    if cluster_radius_m is None or n == 0:
        chosen = _greedy(xs, ys, order, n, separation, rng)
    else:
        labels, _ = ndimage.label(grid.free)
        for first in order[:20]:  # a few team start points, in case the first one is cramped
            near = (xs - xs[first]) ** 2 + (ys - ys[first]) ** 2 <= cluster_radius_m**2
            near &= labels[rows, cols] == labels[rows[first], cols[first]]
            rest = order[near[order] & (order != first)]
            chosen = _greedy(xs, ys, np.concatenate([[first], rest]), n, separation, rng)
            if len(chosen) == n:
                break
    if len(chosen) < n:
        raise WorldError(
            f"map {grid.name or '?'}: only {len(chosen)} robots fit with {clearance:.2f} m clearance "
            f"and {separation:.2f} m between them, asked for {n}"
        )
    return chosen


def _greedy(xs, ys, order, n, separation, rng) -> list[Pose2D]:
    chosen: list[Pose2D] = []
    for k in order:
        if len(chosen) == n:
            break
        x, y = float(xs[k]), float(ys[k])
        if all((x - p.x) ** 2 + (y - p.y) ** 2 >= separation**2 for p in chosen):
            chosen.append(Pose2D(x, y, float(rng.uniform(-np.pi, np.pi))))
    return chosen


def check_poses(grid: GridMap, poses: list[Pose2D], clearance: float, separation: float) -> None:
    """Raise `WorldError` naming the first given pose that is off the map, in a wall or too close."""
    clear = clearance_m(grid)
    for i, p in enumerate(poses):
        r, c = grid.world_to_cell(p.x, p.y)
        if not grid.in_bounds(r, c):
            raise WorldError(f"robot {i} pose ({p.x:.2f}, {p.y:.2f}) is outside the map")
        if grid.occupied[r, c]:
            raise WorldError(f"robot {i} pose ({p.x:.2f}, {p.y:.2f}) is inside a wall (cell {r},{c})")
        if clear[r, c] < clearance - 0.5 * grid.cell_size_m:
            raise WorldError(f"robot {i} pose ({p.x:.2f}, {p.y:.2f}) is closer than {clearance:.2f} m to a wall")
        for j, q in enumerate(poses[:i]):
            if np.hypot(p.x - q.x, p.y - q.y) < separation:
                raise WorldError(f"robots {j} and {i} start closer than {separation:.2f} m")
