"""Table 1 of the paper: every student variant trained for each team size, then evaluated.

Run::

    python -m mjexplore.learning.table1 --teacher 3=RUN3/checkpoint.pt --teacher 4=RUN4/checkpoint.pt \\
        --map rooms:1999 --runs 20 --out out/table1 [--variants 1 2 ... 12] [--config distill.yaml]
    python -m mjexplore.learning.table1 --dagger mjexplore/learning/configs/dagger_v1.yaml --robots 3 4 5 \\
        --map rooms:1999 --runs 20 --out out/table1-dagger [--variants ...]

Each ``--teacher N=CKPT`` names an MR-SAC checkpoint for a team of N (its run folder holds the records); the
students are distilled from it, as the paper does. ``--dagger CONFIG`` trains them instead as the shipped
students are trained: DAgger with CONFIG's expert and schedule, its ``variant`` and ``robots`` set per cell.
Either way each (team size, variant) trains in its own folder (resumable: a run cut short resumes and trains to
its end before it is scored), then runs ``--runs`` times on ``--map`` (physics backend, the config's link
success), and ``table1.md`` lists the mean completion time (s) per variant and team size, like the paper's Table 1.
Results stream into ``table1.csv`` as they come, so an interrupted run keeps what it had.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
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
from mjexplore.errors import MjexploreError, error_line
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


def table_lines(rows: list[dict]) -> list[str]:
    """The Markdown table: per variant its layers and, per team size, the mean completion time of completed runs
    with a 95 % interval (completed/runs in brackets)."""
    sizes = sorted({int(r["robots"]) for r in rows})
    lines = ["| Index | C1 | RNN | TC | C2 | " + " | ".join(f"{n} robots: time (s)" for n in sizes) + " |",
             "|---|---|---|---|---|" + "---|" * len(sizes)]
    for variant in sorted({int(r["variant"]) for r in rows}):
        cfg = StudentConfig.table1(variant)
        cells = []
        for n in sizes:
            runs = [r for r in rows if int(r["robots"]) == n and int(r["variant"]) == variant]
            times = [float(r["sim_time_s"]) for r in runs if str(r["completed"]) == "True"]
            if len(times) > 1:
                half = 1.96 * float(np.std(times, ddof=1)) / np.sqrt(len(times))
                cells.append(f"{np.mean(times):.1f} ± {half:.1f} ({len(times)}/{len(runs)})")
            else:
                cells.append(f"{times[0]:.1f} ({len(times)}/{len(runs)})" if times else f"— (0/{len(runs)})")
        lines.append(f"| {variant} | {cfg.c1} | {cfg.rnn.upper()} | {cfg.tc} | {cfg.c2} | " + " | ".join(cells) + " |")
    return lines


def write_table(rows: list[dict], out: Path) -> Path:
    text = ("# Student network depths (paper Table 1)\n\nMean completion time of completed runs, ± the half-width "
            "of its 95 % interval (completed/runs in brackets).\n\n" + "\n".join(table_lines(rows)) + "\n")
    return atomic_write_text(out / "table1.md", text)


def _distillers(teachers: list[str], config_path: Path | None
                ) -> tuple[dict[int, Callable[[int, Path], None]], CommConfig]:
    """Per team size: ``train(variant, run_dir)`` distilling from its teacher; the evaluation's links."""
    config = read_config(config_path) if config_path else DistillConfig()
    out = {}
    for spec in teachers:
        n_text, _, ckpt_text = spec.partition("=")
        if not n_text.isdigit() or not ckpt_text:
            raise MjexploreError(f"--teacher {spec!r}: expected N=CHECKPOINT, e.g. 3=runs/teacher-3/checkpoint.pt")
        ckpt = Path(ckpt_text)

        def train(variant: int, run_dir: Path, ckpt: Path = ckpt) -> None:
            distill(ckpt, ckpt.parent, variant, run_dir, config, resume=(run_dir / "checkpoint.pt").exists())

        out[int(n_text)] = train
    return out, config.comm


def run_table1(trainers: dict[int, Callable[[int, Path], None]], comm: CommConfig, variants: list[int],
               map_spec: str, runs: int, time_limit_s: float, out: Path) -> list[dict]:
    """Train (or finish training) and score every (team size, variant) not yet in ``out/table1.csv``; every row so
    far."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "table1.csv"
    rows = read_rows(path) if path.exists() else []
    done = {(int(r["robots"]), int(r["variant"])) for r in rows}
    for robots, train in trainers.items():
        for variant in variants:
            if (robots, variant) in done:
                continue
            run_dir = out / f"{robots}robots" / f"variant{variant}"
            train(variant, run_dir)  # resumes an interrupted run (best.pt exists from its first iteration on)
            new = [{"robots": robots, "variant": variant} | r
                   for r in evaluate(run_dir / "best.pt", robots, map_spec, runs, comm, time_limit_s)]
            append_rows(path, new, FIELDS)
            rows += new
    return rows


def dagger_trainers(config_path: Path, robots: list[int]) -> tuple[dict[int, Callable[[int, Path], None]], CommConfig]:
    """Per team size: ``train(variant, run_dir)`` by DAgger with the config's expert and schedule."""
    from mjexplore.learning.dagger import dagger
    from mjexplore.learning.dagger import read_config as read_dagger_config

    base = read_dagger_config(config_path)
    out = {}
    for n in robots:
        def train(variant: int, run_dir: Path, n: int = n) -> None:
            dagger(dataclasses.replace(base, robots=n, variant=variant), run_dir,
                   resume=(run_dir / "checkpoint.pt").exists())

        out[n] = train
    return out, base.explore.comm


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjexplore.learning.table1", description=__doc__.splitlines()[0])
    how = ap.add_mutually_exclusive_group(required=True)
    how.add_argument("--teacher", action="append", metavar="N=CKPT", help="distil from this MR-SAC teacher")
    how.add_argument("--dagger", type=Path, metavar="CONFIG", help="train by DAgger with this config")
    ap.add_argument("--robots", type=int, nargs="+", default=[3], help="team sizes, with --dagger (default: 3)")
    ap.add_argument("--map", required=True)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--variants", type=int, nargs="+", default=list(range(1, 13)))
    ap.add_argument("--config", type=Path, default=None, help="the distillation config, with --teacher")
    ap.add_argument("--time-limit", type=float, default=900.0)
    ap.add_argument("--out", type=Path, required=True)
    ns = ap.parse_args(argv)
    try:
        trainers, comm = dagger_trainers(ns.dagger, ns.robots) if ns.dagger else _distillers(ns.teacher, ns.config)
        rows = run_table1(trainers, comm, ns.variants, ns.map, ns.runs, ns.time_limit, ns.out)
    except MjexploreError as exc:
        print(f"table1: error: {error_line(exc)}", file=sys.stderr)
        return 2
    print(write_table(rows, ns.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
