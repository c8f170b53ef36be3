"""Table 1 of the paper: every student variant distilled from one teacher per team size, then evaluated.

Run::

    python -m mjexplore.learning.table1 --teacher 3=RUN3/checkpoint.pt --teacher 4=RUN4/checkpoint.pt \\
        --map orz201d --runs 100 --out out/table1 [--variants 1 2 ... 12] [--config distill.yaml]

Each ``--teacher N=CKPT`` names an MR-SAC checkpoint for a team of N (its run folder holds the records).
For each team size and variant the students are distilled (resumable: an existing ``best.pt`` is reused)
and run ``--runs`` times on ``--map`` (communication success from the config, physics backend), and
``table1.md`` lists the mean completion time (s) per variant and team size, like the paper's Table 1.
Results stream into ``table1.csv`` as they come, so an interrupted run keeps what it had.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mjexplore.mission.comm import CommConfig
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.fileio import atomic_write_text
from mjexplore.maps.catalog import resolve_map
from mjexplore.policies.student import StudentConfig
from mjexplore.policies.planners import StudentPlanner
from mjexplore.world.builder import build_world
from mjexplore.learning.csvlog import append_rows, read_rows
from mjexplore.learning.distill import DistillConfig, distill, read_config

FIELDS = ["robots", "variant", "run", "completed", "sim_time_s", "coverage"]


def evaluate(checkpoint: Path, robots: int, map_spec: str, runs: int, comm: CommConfig, time_limit_s: float,
             seed: int = 0) -> list[dict]:
    rows = []
    for k in range(runs):
        world = build_world(resolve_map(map_spec), robots, seed=seed + k)
        config = ExploreConfig(time_limit_s=time_limit_s, comm=comm)
        m = explore(Exploration(world, StudentPlanner(checkpoint), config, seed=seed + k))
        rows.append({"run": k, "completed": m["completed"], "sim_time_s": m["sim_time_s"], "coverage": m["coverage"]})
    return rows


def write_table(rows: list[dict], out: Path) -> Path:
    sizes = sorted({int(r["robots"]) for r in rows})
    lines = ["| Index | C1 | RNN | TC | C2 | " + " | ".join(f"{n} robots: time (s)" for n in sizes) + " |",
             "|---|---|---|---|---|" + "---|" * len(sizes)]
    for variant in sorted({int(r["variant"]) for r in rows}):
        cfg = StudentConfig.table1(variant)
        cells = []
        for n in sizes:
            times = [float(r["sim_time_s"]) for r in rows if int(r["robots"]) == n and int(r["variant"]) == variant
                     and str(r["completed"]) == "True"]
            runs = [r for r in rows if int(r["robots"]) == n and int(r["variant"]) == variant]
            cells.append(f"{np.mean(times):.1f} ({len(times)}/{len(runs)})" if times else f"— (0/{len(runs)})")
        lines.append(f"| {variant} | {cfg.c1} | {cfg.rnn.upper()} | {cfg.tc} | {cfg.c2} | " + " | ".join(cells) + " |")
    text = ("# Student network depths (paper Table 1)\n\nMean completion time of completed runs "
            "(completed/runs in brackets).\n\n" + "\n".join(lines) + "\n")
    return atomic_write_text(out / "table1.md", text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--teacher", action="append", required=True, metavar="N=CKPT")
    ap.add_argument("--map", required=True)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--variants", type=int, nargs="+", default=list(range(1, 13)))
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--time-limit", type=float, default=900.0)
    ap.add_argument("--out", type=Path, required=True)
    ns = ap.parse_args(argv)
    config = read_config(ns.config) if ns.config else DistillConfig()
    ns.out.mkdir(parents=True, exist_ok=True)
    path = ns.out / "table1.csv"
    done = set()
    rows: list[dict] = []
    if path.exists():
        rows = read_rows(path)
        done = {(int(r["robots"]), int(r["variant"])) for r in rows}
    for spec in ns.teacher:
        n_text, _, ckpt = spec.partition("=")
        robots, ckpt = int(n_text), Path(ckpt)
        for variant in ns.variants:
            if (robots, variant) in done:
                continue
            run_dir = ns.out / f"{robots}robots" / f"variant{variant}"
            best = run_dir / "best.pt"
            if not best.exists():
                distill(ckpt, ckpt.parent, variant, run_dir, config, resume=(run_dir / "checkpoint.pt").exists())
            new = [{"robots": robots, "variant": variant} | r
                   for r in evaluate(best, robots, ns.map, ns.runs, config.comm, ns.time_limit)]
            append_rows(path, new, FIELDS)
            rows += new
    print(write_table(rows, ns.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
