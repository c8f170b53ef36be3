"""Cover the wall cells of a grid with few axis-aligned rectangles (pure numpy, no MuJoCo).

Walls become one box geom per rectangle, so the number of rectangles sets the model size and the LiDAR's
cost (every ray is tested against every box's bounding volume). The greedy scheme follows dm_control's
``covering``: take the first uncovered wall cell in row-major order, grow the largest rectangle of wall
cells anchored there (trying width-first and height-first), mark it covered, repeat. Rectangles may
overlap already-covered wall cells, which lets them stay maximal and keeps their number low.
"""

from __future__ import annotations

import numpy as np


def _run_lengths(mask: np.ndarray, axis: int) -> np.ndarray:
    """Length of the run of True cells starting at each cell and going along +axis (0 where False)."""
    m = np.moveaxis(mask, axis, -1)[..., ::-1].astype(np.int32)
    # Cumulative count that resets at every False: cumsum minus the cumsum value at the last reset.
    c = np.cumsum(m, axis=-1)
    reset = np.where(m == 0, c, 0)
    np.maximum.accumulate(reset, axis=-1, out=reset)
    runs = (c - reset)[..., ::-1]
    return np.ascontiguousarray(np.moveaxis(runs, -1, axis))


def cover_walls(occupied: np.ndarray) -> np.ndarray:
    """Rectangles whose union is exactly the True cells of ``occupied``.

    Args:
        occupied: (H, W) bool grid, True where a wall is.

    Returns:
        (N, 4) int64 array of ``(row, col, n_rows, n_cols)``, the top-left cell and size of each rectangle.
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupied must be 2D, got shape {occ.shape}")
    right = _run_lengths(occ, axis=1)  # wall cells to the right, this one included
    down = _run_lengths(occ, axis=0)  # wall cells downwards, this one included
    uncovered = occ.copy()
    flat = uncovered.reshape(-1)
    width = occ.shape[1]
    rects: list[tuple[int, int, int, int]] = []
    pos = 0
    while True:
        nxt = np.flatnonzero(flat[pos:])
        if nxt.size == 0:
            break
        # flatnonzero scans the rest once; walk through its hits, skipping those covered meanwhile.
        for idx in nxt + pos:
            if not flat[idx]:
                continue
            r, c = divmod(int(idx), width)
            # Width first: as wide as the row allows, as tall as every row keeps that width.
            w1 = int(right[r, c])
            col_runs = right[r:, c]
            h1 = int(np.argmin(col_runs >= w1)) if (col_runs < w1).any() else col_runs.size
            # Height first: as tall as the column allows, as wide as every column keeps that height.
            h2 = int(down[r, c])
            row_runs = down[r, c:]
            w2 = int(np.argmin(row_runs >= h2)) if (row_runs < h2).any() else row_runs.size
            cand = ((h1, w1), (h2, w2))
            gains = [int(uncovered[r : r + h, c : c + w].sum()) for h, w in cand]
            h, w = cand[int(np.argmax(gains))]
            uncovered[r : r + h, c : c + w] = False
            rects.append((r, c, h, w))
        pos = int(nxt[-1]) + 1
    return np.asarray(rects, dtype=np.int64).reshape(-1, 4)


def rasterize(rects: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool grid that is True on the union of ``rects`` (the inverse of :func:`cover_walls`)."""
    grid = np.zeros(shape, dtype=bool)
    for r, c, h, w in np.asarray(rects, dtype=np.int64).reshape(-1, 4):
        grid[r : r + h, c : c + w] = True
    return grid
