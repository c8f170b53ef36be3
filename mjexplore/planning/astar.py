"""8-connected A* on a `Costmap`, compiled with numba, and line-of-sight waypoint simplification."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from mjexplore.maps.grid import nearest_true_cell
from mjexplore.planning.costmap import Costmap

_SQRT2 = float(np.sqrt(2.0))
_MAX_CELLS = 2**31 - 1
"""Parents are int32 flat indices (half the memory of int64), which bounds the map size."""


@dataclass(frozen=True)
class Path:
    """A planned path.

    Attributes:
        cells: (K, 2) int64 (row, col) from start to goal, consecutive cells 8-neighbours.
        cost: sum over steps of length in cells (1 or sqrt 2) times (1 + extra cost of the entered cell).
        length_m: geometric length of ``cells`` in metres.
        costmap: the costmap it was planned on.
    """

    cells: np.ndarray
    cost: float
    length_m: float
    costmap: Costmap = field(repr=False, compare=False)

    @functools.cached_property
    def waypoints_xy(self) -> np.ndarray:
        """(M, 2) float64 world points, start and goal included, such that each straight segment between
        consecutive waypoints crosses only traversable cells; what a waypoint controller follows. Computed on
        first use (the navigator follows the dense cells)."""
        keep = _line_of_sight_waypoints(self.costmap.traversable, self.cells)
        x, y = self.costmap.frame.cell_to_world(self.cells[keep, 0], self.cells[keep, 1])
        return np.stack([np.atleast_1d(x), np.atleast_1d(y)], axis=1).astype(np.float64)


def astar(costmap: Costmap, start_rc: tuple[int, int], goal_rc: tuple[int, int]) -> Path | None:
    """Cheapest 8-connected path, or None when the start or goal is not traversable or no path exists.

    A diagonal step needs both cells beside it traversable (no corner cutting past an obstacle). The octile
    heuristic is admissible and consistent because every step costs at least its length, so the path is optimal.
    Equal-f ties favour the deeper node, which keeps open-space searches narrow.

    Raises:
        ValueError: start or goal outside the map.
    """
    height, width = costmap.shape
    if (height + 2) * (width + 2) > _MAX_CELLS:  # int32 parents over the framed grid
        raise ValueError(f"costmap of {height}x{width} cells is too large for A* (at most {_MAX_CELLS} cells)")
    for label, rc in (("start", start_rc), ("goal", goal_rc)):
        if not (0 <= rc[0] < height and 0 <= rc[1] < width):
            raise ValueError(f"{label} cell {tuple(rc)} is outside the {height}x{width} costmap")
    if not (costmap.traversable[start_rc[0], start_rc[1]] and costmap.traversable[goal_rc[0], goal_rc[1]]):
        return None
    framed, offsets = costmap.framed
    g, parent, stamp, gen = _scratch(framed.shape[0])
    cells, total = _astar(framed, offsets, width, int(start_rc[0]), int(start_rc[1]), int(goal_rc[0]),
                          int(goal_rc[1]), g, parent, stamp, gen)
    if cells.shape[0] == 0:
        return None
    steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    length_cells = float(np.count_nonzero(steps == 1) + _SQRT2 * np.count_nonzero(steps == 2))
    length_m = length_cells * costmap.frame.cell_size_m
    return Path(cells=cells, cost=float(total), length_m=length_m, costmap=costmap)


def nearest_traversable(costmap: Costmap, rc: tuple[int, int], max_radius_cells: int) -> tuple[int, int] | None:
    """The traversable cell nearest ``rc`` (Euclidean, ties in raster order) within a radius, or None.

    For a robot that stands slightly inside the inflated zone (it brushed a wall, or the map just grew a wall
    next to it): plan from the nearest cell it may occupy instead of failing.
    """
    return nearest_true_cell(costmap.traversable, rc, max_radius_cells)


def segment_is_traversable(traversable: np.ndarray, a_rc: np.ndarray, b_rc: np.ndarray) -> bool:
    """True when the straight segment between two cell centres crosses only traversable cells.

    Where it passes exactly through a cell corner, both cells beside the corner must be traversable too,
    matching A*'s no-corner-cutting rule.
    """
    grid = np.ascontiguousarray(traversable, dtype=np.bool_).view()
    grid.setflags(write=False)  # the type the planner compiled for
    return bool(_segment_clear(grid, int(a_rc[0]), int(a_rc[1]), int(b_rc[0]), int(b_rc[1])))


@njit(cache=True)
def _heap_push(heap, size, f, g, node):  # pragma: no cover - compiled
    """Push onto a binary min-heap of rows (f, g, node) ordered by (f, -g); ``heap`` has room for one more.

    One interleaved (cap, 3) float64 array: a sift step touches one cache line instead of three.
    """
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        pf = heap[parent, 0]
        if pf < f or (pf == f and heap[parent, 1] >= g):
            break
        heap[i, 0] = pf
        heap[i, 1] = heap[parent, 1]
        heap[i, 2] = heap[parent, 2]
        i = parent
    heap[i, 0] = f
    heap[i, 1] = g
    heap[i, 2] = node
    return size + 1


@njit(cache=True)
def _heap_pop(heap, size):  # pragma: no cover - compiled
    """Pop the minimum; returns (node, new size)."""
    node = int(heap[0, 2])
    size -= 1
    f = heap[size, 0]
    g = heap[size, 1]
    last = heap[size, 2]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and (
            heap[right, 0] < heap[child, 0] or (heap[right, 0] == heap[child, 0] and heap[right, 1] > heap[child, 1])
        ):
            child = right
        if f < heap[child, 0] or (f == heap[child, 0] and g >= heap[child, 1]):
            break
        heap[i, 0] = heap[child, 0]
        heap[i, 1] = heap[child, 1]
        heap[i, 2] = heap[child, 2]
        i = child
    if size > 0:
        heap[i, 0] = f
        heap[i, 1] = g
        heap[i, 2] = last
    return node, size


@njit(cache=True, inline="always")
def _push(heap, size, f, g, node):  # pragma: no cover - compiled
    """`_heap_push` that doubles the heap first when it is full; returns (heap, new size)."""
    if size == heap.shape[0]:
        grown = np.empty((2 * heap.shape[0], 3))
        grown[:size] = heap[:size]
        heap = grown
    return heap, _heap_push(heap, size, f, g, node)


@njit(cache=True)
def _octile(r, c, gr, gc):  # pragma: no cover - compiled
    dr = abs(r - gr)
    dc = abs(c - gc)
    return max(dr, dc) + (np.sqrt(2.0) - 1.0) * min(dr, dc)


_SCRATCH: dict[int, list] = {}
"""Arrays A* reuses between searches, by grid size: [g, parent, stamp, generation]."""


def _scratch(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(g, parent, stamp, gen) for a search over ``m`` cells: a cell's g and parent are its own only where
    ``stamp`` is ``gen`` (reached) or ``gen + 1`` (closed), so a search starts without clearing whole-grid
    arrays (13 MB a replan on a 1024-cell map, more than most searches touch). One process at a time: the
    planners run single-threaded (parallel sweeps use processes)."""
    s = _SCRATCH.get(m)
    if s is None:
        if len(_SCRATCH) >= 4:
            _SCRATCH.clear()
        s = _SCRATCH[m] = [np.empty(m), np.empty(m, dtype=np.int32), np.zeros(m, dtype=np.int32), 0]
    s[3] += 2
    if s[3] >= np.iinfo(np.int32).max - 2:  # after a billion searches: start the stamps over
        s[2][:] = 0
        s[3] = 2
    return s[0], s[1], s[2], s[3]


@njit(cache=True)
def _astar(framed, offsets, width, sr, sc, gr, gc, g, parent, stamp, gen):  # pragma: no cover - compiled
    """A* with a lazy-deletion binary heap (a node is expanded once, at its first pop), on the `Costmap.framed`
    grid (``framed``, ``offsets``) of a costmap ``width`` cells wide, in `_scratch` arrays (``g``, ``parent``
    valid where ``stamp`` >= ``gen``; ``gen + 1`` marks closed cells).

    Returns:
        ((K, 2) int64 cells start..goal, or (0, 2) when unreachable; total cost).
    """
    inf = np.inf
    wp = width + 2
    closed = gen + 1
    heap = np.empty((1024, 3))  # grows by doubling (`_push`)
    start = (sr + 1) * wp + sc + 1
    goal = (gr + 1) * wp + gc + 1
    g[start] = 0.0
    stamp[start] = gen
    size = _heap_push(heap, 0, _octile(sr, sc, gr, gc), 0.0, start)
    found = False
    while size > 0:
        node, size = _heap_pop(heap, size)
        if stamp[node] == closed:
            continue
        stamp[node] = closed
        if node == goal:
            found = True
            break
        g_node = g[node]
        r = node // wp - 1
        c = node % wp - 1
        for k in range(8):  # `Costmap.framed`'s steps
            nb = node + offsets[0, k]
            extra = framed[nb]
            if extra == inf or stamp[nb] == closed:
                continue
            if k >= 4:
                if framed[node + offsets[1, k]] == inf or framed[node + offsets[2, k]] == inf:
                    continue
                g_new = g_node + np.sqrt(2.0) * (1.0 + extra)
            else:
                g_new = g_node + (1.0 + extra)
            if stamp[nb] != gen or g_new < g[nb]:  # a cell not reached yet stands at inf
                g[nb] = g_new
                stamp[nb] = gen
                parent[nb] = node
                heap, size = _push(heap, size, g_new + _octile(r + offsets[3, k], c + offsets[4, k], gr, gc), g_new,
                                   nb)
    if not found:
        return np.empty((0, 2), dtype=np.int64), inf
    count = 1
    node = goal
    while node != start:
        node = parent[node]
        count += 1
    cells = np.empty((count, 2), dtype=np.int64)
    node = goal
    for i in range(count - 1, -1, -1):
        cells[i, 0] = node // wp - 1
        cells[i, 1] = node % wp - 1
        node = parent[node]
    return cells, g[goal]


@njit(cache=True)
def _segment_clear(traversable, r0, c0, r1, c1):  # pragma: no cover - compiled
    """Walk the cells between two cell centres; False at the first one not traversable.

    Between centres, the k-th row boundary is crossed at t = (2k - 1) / (2 |dr|) and the k-th column boundary
    at (2k - 1) / (2 |dc|), so integer cross-multiplication orders the crossings exactly and finds every corner.
    (A walk of its own rather than the mapper's: numba's cache does not see changes to functions of other files.)
    """
    if not traversable[r0, c0]:
        return False
    n_r = abs(r1 - r0)
    n_c = abs(c1 - c0)
    step_r = 1 if r1 > r0 else -1
    step_c = 1 if c1 > c0 else -1
    row = r0
    col = c0
    i = 0  # row boundaries crossed
    j = 0  # column boundaries crossed
    while i < n_r or j < n_c:
        if i == n_r:
            col += step_c
            j += 1
        elif j == n_c:
            row += step_r
            i += 1
        else:
            when_r = (2 * i + 1) * n_c  # both scaled by 2 * n_r * n_c
            when_c = (2 * j + 1) * n_r
            if when_r == when_c:  # through a corner: the cells beside it must be clear too
                if not (traversable[row + step_r, col] and traversable[row, col + step_c]):
                    return False
                row += step_r
                col += step_c
                i += 1
                j += 1
            elif when_r < when_c:
                row += step_r
                i += 1
            else:
                col += step_c
                j += 1
        if not traversable[row, col]:
            return False
    return True


@njit(cache=True)
def _line_of_sight_waypoints(traversable, cells):  # pragma: no cover - compiled
    """Indices into ``cells`` of the waypoints: from each anchor, go as far along the path as stays in sight.

    Returns:
        (M,) int64 increasing indices, first 0 and last K - 1.
    """
    k = cells.shape[0]
    keep = np.empty(k, dtype=np.int64)
    m = 0
    keep[m] = 0
    m += 1
    anchor = 0
    j = 1
    while j < k:
        # Extend while the next cell stays in sight of the anchor.
        while j + 1 < k and _segment_clear(
            traversable, cells[anchor, 0], cells[anchor, 1], cells[j + 1, 0], cells[j + 1, 1]
        ):
            j += 1
        keep[m] = j
        m += 1
        anchor = j
        j += 1
    return keep[:m]


def distance_field(costmap: Costmap, start_rc: tuple[int, int], max_cost_m: float = np.inf) -> np.ndarray:
    """Path cost in metres from ``start_rc`` to every cell (Dijkstra, A*'s step costs), inf where unreached.

    One search gives a robot's distance to every frontier at once, which goal selectors need for each robot
    (and, for MinPos, for each teammate); ``max_cost_m`` stops it early.

    Returns:
        (H, W) float32; inf for cells not reached, lethal cells, or when the start is not traversable.
    """
    height, width = costmap.shape
    r, c = int(start_rc[0]), int(start_rc[1])
    if not (0 <= r < height and 0 <= c < width) or not costmap.traversable[r, c]:
        return np.full(costmap.shape, np.inf, dtype=np.float32)
    res = costmap.frame.cell_size_m
    g, _ = _dijkstra(*costmap.framed, height, width, costmap.dearest_extra,
                     np.array([r * width + c], dtype=np.int64), max_cost_m / res if np.isfinite(max_cost_m) else np.inf,
                     _NO_CELLS, _NO_CELLS, _NO_COSTS, res)
    return (g * res).astype(np.float32).reshape(costmap.shape)


def path_costs_to(costmap: Costmap, start_rc, targets_rc: np.ndarray, max_cost_m: float = np.inf) -> np.ndarray:
    """Path cost in metres from ``start_rc`` to each target cell, inf where unreachable.

    The same search as `distance_field`, stopped as soon as every target is settled: goal selectors need
    costs to a handful of frontier centres, usually far fewer cells than the whole map.

    Args:
        start_rc: one (row, col), or (S, 2) of them: then the cost from the nearest start, by one search with
            every start at cost 0 (the minimum over the starts' own searches, to the last bit: each cell's cost
            is the same rounded sum of steps either way).
        targets_rc: (K, 2) int (row, col).
        max_cost_m: stop searching beyond this cost; targets farther away come back inf.

    Returns:
        (K,) float64.
    """
    targets = np.asarray(targets_rc, dtype=np.int64).reshape(-1, 2)
    starts = np.asarray(start_rc, dtype=np.int64).reshape(-1, 2)
    height, width = costmap.shape
    out = np.full(len(targets), np.inf)
    starts = starts[_open_cells(costmap, starts)]
    if len(targets) == 0 or len(starts) == 0:
        return out
    reachable = _open_cells(costmap, targets)
    flat = np.where(reachable, targets[:, 0] * width + targets[:, 1], -1)
    if not reachable.any():
        return out
    res = costmap.frame.cell_size_m
    g, _ = _dijkstra(*costmap.framed, height, width, costmap.dearest_extra, starts[:, 0] * width + starts[:, 1],
                     max_cost_m / res if np.isfinite(max_cost_m) else np.inf, flat[reachable], _NO_CELLS, _NO_COSTS,
                     res)
    out[reachable] = g[flat[reachable]] * res
    return out


def first_unbeaten(costmap: Costmap, starts_rc, targets_rc: np.ndarray, own_costs_m: np.ndarray) -> int:
    """The first target that no start reaches for less than its own cost: the least k with
    ``path_costs_to(costmap, starts_rc, targets_rc)[k] >= own_costs_m[k]``, to the bit; -1 when there is none.

    MinPos's question (is any teammate nearer to this frontier than I am?) for frontiers in order of the
    robot's own cost, where the answer is the first frontier of rank 0. ``path_costs_to`` would search up to
    the farthest frontier; this search stops as soon as the first target is decided, which is usually near.

    Args:
        starts_rc: (S, 2) int (row, col), every one at cost 0 (cells off the map or lethal are dropped).
        targets_rc: (K, 2) int (row, col); off the map or lethal ones are never reached (cost inf).
        own_costs_m: (K,) float64, non-decreasing: a target is decided once every cell nearer than its own cost
            is settled, which the search's cost order guarantees for the earlier targets first.

    Raises:
        ValueError: ``own_costs_m`` decreases somewhere or holds NaN, or its length is not the targets'.
    """
    targets = np.asarray(targets_rc, dtype=np.int64).reshape(-1, 2)
    own = np.asarray(own_costs_m, dtype=np.float64).reshape(-1)
    if own.shape[0] != targets.shape[0]:
        raise ValueError(f"{own.shape[0]} own costs for {targets.shape[0]} targets")
    if np.isnan(own).any() or (own[1:] < own[:-1]).any():
        raise ValueError("own_costs_m must be non-decreasing and not NaN (targets in order of the own cost)")
    if len(targets) == 0:
        return -1
    height, width = costmap.shape
    starts = np.asarray(starts_rc, dtype=np.int64).reshape(-1, 2)
    starts = starts[_open_cells(costmap, starts)]
    inside = _open_cells(costmap, targets)
    if len(starts) == 0 or not inside.any():  # nobody is anywhere near: unbeaten wherever the own cost is finite
        return 0
    flat = np.where(inside, targets[:, 0] * width + targets[:, 1], -1)
    _, first = _dijkstra(*costmap.framed, height, width, costmap.dearest_extra, starts[:, 0] * width + starts[:, 1],
                         np.inf, _NO_CELLS, flat, own, costmap.frame.cell_size_m)
    return int(first)


def _open_cells(costmap: Costmap, cells: np.ndarray) -> np.ndarray:
    """(K,) bool: which of the (K, 2) int64 cells are on the map and traversable (a search can start or end there)."""
    height, width = costmap.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < height) & (cells[:, 1] >= 0) & (cells[:, 1] < width)
    inside[inside] = costmap.traversable[cells[inside, 0], cells[inside, 1]]
    return inside


_NO_CELLS = np.zeros(0, dtype=np.int64)
_NO_COSTS = np.zeros(0, dtype=np.float64)


@njit(cache=True)
def _dijkstra(framed, offsets, height, width, dearest, starts, max_g, targets, ranked, own_m,
              res):  # pragma: no cover - compiled
    """Dijkstra from the flat indices ``starts`` (each at cost 0); stops beyond ``max_g`` or once every flat
    index in ``targets`` is settled (an empty ``targets`` means: search everything), or once `first_unbeaten`'s
    answer for ``ranked`` (flat indices, -1 for none) and their non-decreasing own costs ``own_m`` is known.

    The queue is a bucket per unit of cost (Dial's algorithm) rather than a heap: every step costs at least 1
    (its length times 1 + a non-negative extra), so no cell can lower another of its own bucket, the cells of a
    bucket are final in any order, and the costs come out as a heap's to the last bit, sooner. Queued
    costs span less than the dearest step, so a ring of that many buckets holds them all. It searches the
    `Costmap.framed` grid (``framed``, ``offsets``) of a ``height`` x ``width`` costmap: a neighbour is a fixed
    flat offset, with no integer division or bounds test per neighbour. ``dearest``:
    `Costmap.dearest_extra`, which also checks the costs the queue relies on.

    When bucket b comes up, every cell cheaper than b is final and every other costs at least b: the ranked
    target k is then decided if it is final (its cost in metres, ``g * res``, against ``own_m[k]``, as the
    callers compare), or if ``b * res >= own_m[k]`` (whatever its cost, it is not below its own).

    Returns:
        (H * W,) float64 costs in cells (inf beyond ``max_g`` or not reached); and the first ranked target not
        beaten (-1 when every one is, or when none is ranked).
    """
    n = height * width
    wp = width + 2  # the framed grid's row length
    m = framed.shape[0]
    is_target = np.zeros(m, dtype=np.bool_)
    remaining = 0  # distinct targets (two frontier centres may share a coarse cell)
    for t in targets:
        tf = (t // width + 1) * wp + t % width + 1
        if not is_target[tf]:
            is_target[tf] = True
            remaining += 1
    ring = int(np.sqrt(2.0) * (1.0 + dearest)) + 2
    inf = np.inf
    g = np.full(m, inf)
    closed = np.zeros(m, dtype=np.bool_)
    # Bucket k % ring heads a linked list (head, then nxt) of queue entries (cells queued at a cost in
    # [k, k + 1)). A cell queued again at a lower cost leaves a stale entry, which its closed flag skips; a cell
    # is lowered at most once per neighbour, so 8 entries a cell (plus the starts) always suffice.
    head = np.full(ring, -1, dtype=np.int32)
    cell = np.empty(8 * n + len(starts), dtype=np.int32)  # 64 bytes a cell at most; only those used are touched
    nxt = np.empty(8 * n + len(starts), dtype=np.int32)
    used = 0
    queued = 0  # entries not yet taken out
    for start in starts:
        sf = (start // width + 1) * wp + start % width + 1
        if g[sf] != 0.0:
            g[sf] = 0.0
            cell[used] = sf
            nxt[used] = head[0]
            head[0] = used
            used += 1
            queued += 1
    ranked_f = np.empty(len(ranked), dtype=np.int64)
    for k in range(len(ranked)):
        t = ranked[k]
        ranked_f[k] = (t // width + 1) * wp + t % width + 1 if t >= 0 else -1
    next_rank = 0  # the first ranked target not decided yet
    first = -1
    bucket = 0
    while queued > 0 and bucket <= max_g:
        next_rank, first = _decide_ranked(ranked_f, own_m, g, max_g, next_rank, float(bucket), res)
        if first >= 0 or (len(ranked_f) > 0 and next_rank == len(ranked_f)):  # decided, or every one beaten
            break
        slot = bucket % ring
        e = head[slot]
        head[slot] = -1  # entries pushed meanwhile go to later buckets
        while e >= 0:
            node = cell[e]
            e = nxt[e]
            queued -= 1
            if closed[node]:
                continue
            closed[node] = True
            g_node = g[node]
            if g_node > max_g:
                continue
            if is_target[node]:
                is_target[node] = False
                remaining -= 1
                if remaining == 0:
                    queued = 0
                    break
            for k in range(8):  # `Costmap.framed`'s steps
                nb = node + offsets[0, k]
                extra = framed[nb]
                if extra == inf or closed[nb]:
                    continue
                if k >= 4:
                    if framed[node + offsets[1, k]] == inf or framed[node + offsets[2, k]] == inf:
                        continue
                    g_new = g_node + np.sqrt(2.0) * (1.0 + extra)
                else:
                    g_new = g_node + (1.0 + extra)
                if g_new < g[nb]:
                    g[nb] = g_new
                    into = int(g_new) % ring
                    cell[used] = nb
                    nxt[used] = head[into]
                    head[into] = used
                    used += 1
                    queued += 1
        bucket += 1
    if first < 0:  # the search is over: every cost is final
        next_rank, first = _decide_ranked(ranked_f, own_m, g, max_g, next_rank, inf, res)
    out = np.empty(n)
    for r in range(height):
        for c in range(width):
            v = g[(r + 1) * wp + c + 1]
            out[r * width + c] = v if v <= max_g else inf
    return out, first


@njit(cache=True)
def _decide_ranked(ranked_f, own_m, g, max_g, next_rank, final_below, res):  # pragma: no cover - compiled
    """`_dijkstra`'s decisions on its ranked targets from ``next_rank`` on, when every cost below
    ``final_below`` is final and every other is at least that (inf once the search is over): returns (the
    first target not decided yet, the first unbeaten one or -1)."""
    while next_rank < len(ranked_f):
        t = ranked_f[next_rank]
        cost = g[t] if t >= 0 and g[t] <= max_g else np.inf
        if cost < final_below:
            if cost * res >= own_m[next_rank]:
                return next_rank, next_rank
            next_rank += 1
        elif final_below * res >= own_m[next_rank]:
            return next_rank, next_rank
        else:
            break
    return next_rank, -1
