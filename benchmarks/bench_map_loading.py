"""How long a 512 x 512 MovingAI map takes to load, against reading its bytes and against a row-by-row
Python parse of the same text (the ratios are what to compare between machines).

Run: ``python benchmarks/bench_map_loading.py [--repeats 5]``; prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from mjexplore.maps.loaders import load_map


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ns = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    cells = np.where(rng.random((512, 512)) < 0.3, ord("@"), ord("."))
    rows = ["".join(map(chr, row)) for row in cells]
    text = "type octile\nheight 512\nwidth 512\nmap\n" + "\n".join(rows) + "\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.map"
        path.write_text(text)
        load = _best(lambda: load_map(path, close_boundary=False), ns.repeats)
        read = _best(path.read_bytes, ns.repeats)
        python = _best(lambda: [[ch != "." for ch in row] for row in path.read_text().splitlines()[4:]], ns.repeats)
    print(json.dumps({"cells": 512 * 512, "load_s": round(load, 5), "load_vs_read_bytes": round(load / read, 1),
                      "python_parse_vs_load": round(python / load, 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
