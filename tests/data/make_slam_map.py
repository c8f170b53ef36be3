"""Write SLAM-like ROS map_server maps (PGM + YAML, as ``map_saver`` writes them) for tests and trials.

What a SLAM map looks like, and what these copy: grey (205) unknown around and behind the building, black
(0) walls a few pixels thick whose edges are ragged by a pixel here and there, white (254) free space with
a few dark specks (laser noise, chair legs) and a piece of furniture, a non-zero origin. The layout is
given in metres, so the same flat can be drawn at any cell size.

    python tests/data/make_slam_map.py                      # the committed tests/data/slam_flat_5cm.*
    python tests/data/make_slam_map.py --cell 0.03 --out /tmp/flat3cm
    python tests/data/make_slam_map.py --size 20x15 --out /tmp/office   # rooms along a corridor
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

FREE, UNKNOWN, WALL = 254, 205, 0
WALL_M = 0.1
"""Wall thickness."""
MARGIN_M = 0.3
"""Unknown band between the image border and the outer wall."""


def flat_layout(width_m: float, height_m: float) -> tuple[list, list, list]:
    """(walls, doors, furniture) as (x0, y0, x1, y1) rectangles in metres from the lower-left corner; doors
    are cut out of the walls.

    Two rooms joined by a 0.9 m door for a small flat; for a larger one, a 1.6 m corridor along the middle
    with rooms of about 4 m on both sides, each with a 1 m door.
    """
    x0, y0, x1, y1 = MARGIN_M, MARGIN_M, width_m - MARGIN_M, height_m - MARGIN_M
    t = WALL_M
    walls = [(x0, y0, x1, y0 + t), (x0, y1 - t, x1, y1), (x0, y0, x0 + t, y1), (x1 - t, y0, x1, y1)]
    doors, furniture = [], []
    if width_m < 10:
        xm = x0 + 0.55 * (x1 - x0)
        walls.append((xm, y0, xm + t, y1))
        doors.append((xm, y0 + 0.6, xm + t, y0 + 1.5))
        furniture.append((x0 + 0.8, y1 - 1.0, x0 + 1.4, y1 - 0.6))
        return walls, doors, furniture
    ym = 0.5 * (y0 + y1)
    lo, hi = ym - 0.8, ym + 0.8
    walls += [(x0, lo - t, x1, lo), (x0, hi, x1, hi + t)]
    n_rooms = max(1, round((x1 - x0) / 4.0))
    step = (x1 - x0) / n_rooms
    for k in range(n_rooms):
        left = x0 + k * step
        if k:
            walls += [(left, y0, left + t, lo), (left, hi, left + t, y1)]
        door = left + 0.5 * step
        doors += [(door - 0.5, lo - t, door + 0.5, lo), (door - 0.5, hi, door + 0.5, hi + t)]
        furniture += [(left + 0.6, y0 + 0.6, left + 1.4, y0 + 1.1), (left + step - 1.2, y1 - 1.0, left + step - 0.6,
                                                                     y1 - 0.5)]
    return walls, doors, furniture


def draw(width_m: float, height_m: float, cell_m: float, seed: int) -> np.ndarray:
    """(H, W) uint8 map_server image, row 0 at the top."""
    rng = np.random.default_rng(seed)
    h, w = int(round(height_m / cell_m)), int(round(width_m / cell_m))
    img = np.full((h, w), UNKNOWN, dtype=np.uint8)

    def box(x0, y0, x1, y1):  # metres, y up -> a slice of rows from the top
        c0, c1 = int(round(x0 / cell_m)), int(round(x1 / cell_m))
        r0, r1 = h - int(round(y1 / cell_m)), h - int(round(y0 / cell_m))
        return slice(max(r0, 0), min(r1, h)), slice(max(c0, 0), min(c1, w))

    walls, doors, furniture = flat_layout(width_m, height_m)
    img[box(MARGIN_M, MARGIN_M, width_m - MARGIN_M, height_m - MARGIN_M)] = FREE
    for wall in walls:
        img[box(*wall)] = WALL
    for door in doors:
        img[box(*door)] = FREE
    for item in furniture:
        img[box(*item)] = WALL
    # Ragged edges: a free pixel beside a wall turns wall, or a wall pixel beside free space turns free
    # (never both sides of a wall, so walls stay closed), each with a few percent chance.
    free = img == FREE
    wall = img == WALL
    near_wall = free & (np.roll(wall, 1, 0) | np.roll(wall, -1, 0) | np.roll(wall, 1, 1) | np.roll(wall, -1, 1))
    near_free = wall & (np.roll(free, 1, 0) | np.roll(free, -1, 0) | np.roll(free, 1, 1) | np.roll(free, -1, 1))
    thick = wall & np.roll(wall, 1, 0) & np.roll(wall, -1, 0) & np.roll(wall, 1, 1) & np.roll(wall, -1, 1)
    img[near_wall & (rng.random(img.shape) < 0.08)] = WALL
    dent = near_free & (rng.random(img.shape) < 0.05)
    dent &= np.roll(thick, 1, 0) | np.roll(thick, -1, 0) | np.roll(thick, 1, 1) | np.roll(thick, -1, 1)
    img[dent] = FREE
    # Specks: a few isolated dark pixels in free space, and unknown pixels the laser never saw near walls.
    specks = (img == FREE) & (rng.random(img.shape) < 0.0002)
    img[specks] = WALL
    unseen = near_wall & (img == FREE) & (rng.random(img.shape) < 0.02)
    img[unseen] = UNKNOWN
    return img


def write_map(out: Path, img: np.ndarray, cell_m: float, origin_xy: tuple[float, float]) -> Path:
    """``out``.pgm (binary P5, as map_saver writes it) and ``out``.yaml; returns the YAML's path."""
    out.parent.mkdir(parents=True, exist_ok=True)
    h, w = img.shape
    header = f"P5\n# CREATOR: make_slam_map.py {cell_m:.3f} m/pix\n{w} {h}\n255\n".encode("ascii")
    out.with_suffix(".pgm").write_bytes(header + img.tobytes())
    yaml = out.with_suffix(".yaml")
    yaml.write_text(f"image: {out.name}.pgm\nresolution: {cell_m:g}\norigin: [{origin_xy[0]:g}, {origin_xy[1]:g}, "
                    "0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return yaml


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="6x4", help="WIDTHxHEIGHT in metres (default 6x4: two rooms)")
    p.add_argument("--cell", type=float, default=0.05, help="metres per pixel")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "slam_flat_5cm", help="path without suffix")
    ns = p.parse_args(argv)
    width_m, height_m = (float(v) for v in ns.size.split("x"))
    img = draw(width_m, height_m, ns.cell, ns.seed)
    print(write_map(ns.out, img, ns.cell, (-1.5, -2.0)))


if __name__ == "__main__":
    main()
