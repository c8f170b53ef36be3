"""Held-out maps at the test maps' scale: windows of the large Moving AI maps lak303d, ost003d and Berlin_1_256.

Why: teachers are chosen on held-out missions, and three of the report's five test maps are game maps of about
50 x 50 cells, which no held-out set had (the bundled game maps outside the report are training maps). The large
maps take 700-1,230 simulated seconds per mission, so this writes windows of them instead: the ``--per-map``
non-overlapping 56 x 56 windows (on a 28-cell stride) whose largest 4-connected free region is largest, at most
``--max-share`` of the window, as Moving AI ``.map`` files named ``crops/SOURCE-ROW-COL``. Missions count coverage
over the free area reachable from the start, so pockets cut off by a window's edge do not count. The city map's
open squares stand for arena, the open test map that the game windows do not resemble; its emptiest windows are
skipped, as they are empty maps.

    python benchmarks/game_crops.py --sources ../shared/maps/lak303d.map ../shared/maps/ost003d.map
    python benchmarks/game_crops.py --sources ../shared/maps/Berlin_1_256.map --max-share 0.95
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from mjexplore.errors import ConfigError
from mjexplore.fileio import atomic_write_text
from mjexplore.maps.loaders import load_map
from mjexplore.validation import within

OUT = Path(__file__).resolve().parents[1] / "mjexplore" / "maps" / "bundled" / "crops"


def windows(free: np.ndarray, size: int, stride: int, count: int,
            max_share: float = 1.0) -> list[tuple[int, int, float]]:
    """(row, col, share of the window in its largest free region) of the ``count`` best non-overlapping windows
    whose share is at most ``max_share`` (a window of open ground with nothing in it is an empty map)."""
    scored = []
    for r in range(0, free.shape[0] - size + 1, stride):
        for c in range(0, free.shape[1] - size + 1, stride):
            n, labels = cv2.connectedComponents(free[r:r + size, c:c + size].astype(np.uint8), connectivity=4)
            largest = np.bincount(labels.ravel())[1:].max() if n > 1 else 0
            scored.append((largest / size ** 2, r, c))
    chosen: list[tuple[int, int, float]] = []
    for share, r, c in sorted(scored, key=lambda s: (-s[0], s[1], s[2])):
        if share > max_share:
            continue
        if all(abs(r - r2) >= size or abs(c - c2) >= size for r2, c2, _ in chosen):
            chosen.append((r, c, share))
        if len(chosen) == count:
            break
    return chosen


def moving_ai(free: np.ndarray) -> str:
    rows = ["".join("." if f else "@" for f in row) for row in free]
    return "\n".join(["type octile", f"height {free.shape[0]}", f"width {free.shape[1]}", "map", *rows]) + "\n"


def _share(text: str) -> float:
    try:
        return within(float(text), "--max-share", 0.0, 1.0, low_open=True)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sources", type=Path, nargs="+", required=True)
    ap.add_argument("--size", type=int, default=56)
    ap.add_argument("--per-map", type=int, default=2)
    ap.add_argument("--max-share", type=_share, default=1.0,
                    help="skip windows whose largest free region is a larger share than this")
    ap.add_argument("--out", type=Path, default=OUT)
    ns = ap.parse_args(argv)
    for source in ns.sources:
        grid = load_map(source, close_boundary=False)
        for r, c, share in windows(grid.free, ns.size, ns.size // 2, ns.per_map, ns.max_share):
            path = ns.out / f"{source.stem}-{r}-{c}.map"
            atomic_write_text(path, moving_ai(grid.free[r:r + ns.size, c:c + ns.size]))
            print(f"{path}: largest free region {share:.0%} of the window")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
