"""Paired comparisons of planners on the same missions: completion-time ratios with bootstrap intervals.

    python -m mjexplore.experiments.paired DIR [DIR ...] --method M --baselines nearest infogain [--out F.json]

Runs are paired by (map, robots, comm success, seed): both planners faced the same start poses and link
draws (pool folders of one protocol: the same backend and time limit; a run found twice is refused). A run
that ends without completing counts at its time limit (so a failure is never faster than a
success), and failures are counted apart. Per (map, robots, comm) cell the ratio is the method's mean completion
time over the baseline's, with a 95 % interval from a paired bootstrap over seeds (2000 resamples, fixed RNG);
the summary says in how many cells the method meets each target ratio (the issue's goal: <= 0.90 x nearest
frontier and <= 0.95 x information gain) and whether it failed no more often than the baseline.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mjexplore.errors import MjexploreError, error_line
from mjexplore.experiments.runs import load_results, read_results_csv
from mjexplore.fileio import atomic_write_json, atomic_write_text
from mjexplore.mission.metrics import completion_or_limit_s

TARGETS = {"nearest": 0.90, "infogain": 0.95}
"""The goal's ratios; any other baseline is held to 1.0 (no slower)."""
RESAMPLES = 2000


@dataclass(frozen=True)
class CellComparison:
    map: str
    robots: int
    comm_success: float
    baseline: str
    seeds: int
    method_mean_s: float
    baseline_mean_s: float
    ratio: float
    ratio_ci95: tuple[float, float]
    method_failures: int
    baseline_failures: int
    meets_target: bool
    """ratio <= target and no more failures than the baseline."""


def _paired_times(rows: list[dict], method: str, baseline: str
                  ) -> dict[tuple, tuple[tuple[int, ...], np.ndarray, np.ndarray, int, int]]:
    """Per (map, robots, comm) cell with common seeds: the seeds, both planners' times (failures at the limit),
    their failures."""
    runs: dict[tuple, dict[str, dict[int, dict]]] = {}
    for r in rows:
        cell = (r["map"], int(r["robots"]), float(r["comm_success"]))
        seeds = runs.setdefault(cell, {}).setdefault(r["planner"], {})
        if int(r["seed"]) in seeds:
            raise MjexploreError(f"{r['planner']} on {r['map']}, {r['robots']} robots, comm {r['comm_success']}, seed "
                                 f"{r['seed']} is in the results twice (pooled folders overlap); pool disjoint sweeps")
        seeds[int(r["seed"])] = r
    out = {}
    for cell, by_planner in sorted(runs.items(), key=lambda kv: (kv[0][1], kv[0][2], kv[0][0])):
        a, b = by_planner.get(method, {}), by_planner.get(baseline, {})
        seeds = sorted(set(a) & set(b))
        if seeds:
            out[cell] = (tuple(seeds), np.array([completion_or_limit_s(a[s]) for s in seeds]),
                         np.array([completion_or_limit_s(b[s]) for s in seeds]),
                         sum(not a[s]["completed"] for s in seeds), sum(not b[s]["completed"] for s in seeds))
    return out


def compare(rows: list[dict], method: str, baseline: str, target: float, rng_seed: int = 0) -> list[CellComparison]:
    """One comparison per (map, robots, comm) cell where both planners ran on the same seeds."""
    out = []
    rng = np.random.default_rng(rng_seed)
    for (map_name, robots, comm), (_, ta, tb, fa, fb) in _paired_times(rows, method, baseline).items():
        idx = rng.integers(0, len(ta), size=(RESAMPLES, len(ta)))
        boot = ta[idx].mean(axis=1) / np.maximum(tb[idx].mean(axis=1), 1e-9)
        ratio = float(ta.mean() / max(tb.mean(), 1e-9))
        out.append(CellComparison(map_name, robots, comm, baseline, len(ta), round(float(ta.mean()), 1),
                                  round(float(tb.mean()), 1), round(ratio, 3),
                                  tuple(round(float(v), 3) for v in np.percentile(boot, [2.5, 97.5])),
                                  fa, fb, bool(ratio <= target and fa <= fb)))
    return out


def pooled_ratio(rows: list[dict], method: str, baseline: str,
                 rng_seed: int = 0) -> tuple[float, tuple[float, float], int] | None:
    """The geometric mean over cells of the per-cell ratios, its 95 % interval and the number of cells.

    The interval resamples seeds, one draw per replicate for every cell with the same seeds: a seed fixes the
    start poses of a (map, team), so the cells of its comm rates are correlated and must move together. None
    when no cell is paired."""
    pairs = _paired_times(rows, method, baseline)
    if not pairs:
        return None
    rng = np.random.default_rng(rng_seed)
    draws: dict[tuple, np.ndarray] = {}  # one per seed set (a single one in a full protocol)
    point, boot = 0.0, np.zeros(RESAMPLES)
    for seeds, ta, tb, _, _ in pairs.values():
        if seeds not in draws:
            draws[seeds] = rng.integers(0, len(seeds), size=(RESAMPLES, len(seeds)))
        idx = draws[seeds]
        boot += np.log(np.maximum(ta[idx].mean(axis=1), 1e-9) / np.maximum(tb[idx].mean(axis=1), 1e-9))
        point += math.log(max(ta.mean(), 1e-9) / max(tb.mean(), 1e-9))
    k = len(pairs)
    lo, hi = np.exp(np.percentile(boot / k, [2.5, 97.5]))
    return math.exp(point / k), (float(lo), float(hi)), k


def summarise(rows: list[dict], method: str, baselines: list[str]) -> dict:
    """Per baseline: the cells, how many meet the target, and the geometric mean ratio over cells."""
    result: dict = {"method": method, "baselines": {}}
    met: dict[tuple, list[bool]] = {}
    for base in baselines:
        target = TARGETS.get(base, 1.0)
        cells = compare(rows, method, base, target)
        for c in cells:
            met.setdefault((c.map, c.robots, c.comm_success), []).append(c.meets_target)
        pooled = pooled_ratio(rows, method, base)
        result["baselines"][base] = {
            "target_ratio": target, "cells": len(cells), "cells_meeting_target": sum(c.meets_target for c in cells),
            # 6 digits, not 3: the markdown's 2 would otherwise round twice and differ from docs/results.md's.
            "geometric_mean_ratio": round(pooled[0], 6) if pooled else None,
            "geometric_mean_ci95": [round(v, 6) for v in pooled[1]] if pooled else None,
            "method_failures": sum(c.method_failures for c in cells),
            "baseline_failures": sum(c.baseline_failures for c in cells),
            "per_cell": [asdict(c) for c in cells],
        }
    full = [v for v in met.values() if len(v) == len(baselines)]  # cells compared with every baseline
    result["cells_meeting_every_target"] = sum(all(v) for v in full)
    result["cells_compared"] = len(full)
    return result


def markdown(result: dict) -> str:
    """A table per baseline: each cell's means, ratio and interval, failures; then the count of cells meeting it."""
    lines = []
    for base, s in result["baselines"].items():
        lines += [f"{result['method']} against {base} (target ratio {s['target_ratio']:g}):", "",
                  "| map | robots | comm | seeds | method (s) | baseline (s) | ratio [95 % CI] "
                  "| failures (method / baseline) |",
                  "|---|---:|---:|---:|---:|---:|---|---|"]
        for c in s["per_cell"]:
            mark = " **met**" if c["meets_target"] else ""
            lines.append(f"| {c['map']} | {c['robots']} | {c['comm_success']:g} | {c['seeds']} "
                         f"| {c['method_mean_s']:.0f} "
                         f"| {c['baseline_mean_s']:.0f} | {c['ratio']:.2f} [{c['ratio_ci95'][0]:.2f}, "
                         f"{c['ratio_ci95'][1]:.2f}]{mark} | {c['method_failures']} / {c['baseline_failures']} |")
        gm, ci = s["geometric_mean_ratio"], s.get("geometric_mean_ci95")
        pooled = "—" if gm is None else f"{gm:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")
        lines += ["", f"Target met in {s['cells_meeting_target']} of {s['cells']} cells; geometric mean ratio "
                  f"{pooled}.", ""]
    lines.append(f"Every target met in {result['cells_meeting_every_target']} of {result['cells_compared']} cells.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mjexplore.experiments.paired", description=__doc__.splitlines()[0])
    p.add_argument("dirs", nargs="*", type=Path, help="benchmark folders (their results.csv are pooled)")
    p.add_argument("--csv", nargs="+", type=Path, default=[], metavar="FILE",
                   help="also results CSVs kept without their folder (e.g. benchmarks/results/imitation/*.csv)")
    p.add_argument("--method", required=True, help="the planner compared, as the sweep names it")
    p.add_argument("--baselines", nargs="+", default=["nearest", "infogain"])
    p.add_argument("--out", type=Path, default=None, help="write the comparison as JSON")
    p.add_argument("--markdown", type=Path, default=None, help="write the tables as markdown")
    ns = p.parse_args(argv)
    try:
        if not ns.dirs and not ns.csv:
            raise MjexploreError("name benchmark folders or --csv files to compare")
        rows = [r for d in ns.dirs for r in load_results(d)[0]] + [r for f in ns.csv for r in read_results_csv(f)]
        planners = {r["planner"] for r in rows}
        missing = [m for m in [ns.method, *ns.baselines] if m not in planners]
        if missing:
            raise MjexploreError(f"no runs of {missing[0]!r} in {', '.join(map(str, [*ns.dirs, *ns.csv]))}; "
                                 f"planners there: {', '.join(sorted(planners))}")
    except MjexploreError as exc:
        print(error_line(exc), file=sys.stderr)
        return 2
    result = summarise(rows, ns.method, ns.baselines)
    if ns.out is not None:
        atomic_write_json(ns.out, result)
    if ns.markdown is not None:
        atomic_write_text(ns.markdown, markdown(result) + "\n")
    brief = {k: v for k, v in result.items() if k != "baselines"} | {
        b: {k: v for k, v in s.items() if k != "per_cell"} for b, s in result["baselines"].items()}
    print(json.dumps(brief, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
