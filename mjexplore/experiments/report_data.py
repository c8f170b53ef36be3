"""What the report keeps under ``docs/data/`` beside each sweep's rows, and how a work folder takes it all back.

Why: the report's sweeps are hours of physics runs in an ignored work folder, and a fresh clone has only the
committed copies. ``--restore`` seeds every empty sweep folder from them, so that the report continues instead of
starting again; each sweep's record of the checkpoints its learned planners ran (``checkpoints.json``, by SHA-256)
makes the rows of a planner whose checkpoint has changed since run again, and nothing else.

Per sweep ``NAME`` (`mjexplore.experiments.results.sweeps`) ``docs/data`` holds ``NAME.csv`` (its rows),
``NAME.conditions.json`` (a noisy sweep's conditions), ``NAME.checkpoints.json`` and ``NAME.figures.json``
(the free area of each map and the explored-area curves of Figure 9's runs, which the rows do not hold).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from mjexplore.errors import MjexploreError
from mjexplore.experiments.report import figure9_cell
from mjexplore.experiments.runs import (CONDITIONS_JSON, RESULTS_CSV, RUNS_DIR, SweepConfig, load_results,
                                        read_results_csv, spec_of, write_results_csv)
from mjexplore.fileio import atomic_write_json, atomic_write_text
from mjexplore.policies.planners import checkpoint_for
from mjexplore.policies.registry import LEARNED

CHECKPOINTS_JSON = "checkpoints.json"
FIGURES_JSON = "figures.json"
RESTORED = "restored_from"
"""The key of a restored run's record: the committed file its row came from (the run's full metrics are not kept)."""


def checkpoint_hashes(sweep: SweepConfig) -> dict[str, str]:
    """``"PLANNER|ROBOTS"`` -> the SHA-256 of the checkpoint that learned planner loads, for the sweep's cells."""
    out = {}
    for planner in sweep.planners:
        name, sep, path = planner.partition("=")
        if name not in LEARNED:
            continue
        for n in sweep.robots:
            try:
                file = checkpoint_for(path if sep else None, name, n)
                out[f"{planner}|{n}"] = hashlib.sha256(file.read_bytes()).hexdigest()
            except (MjexploreError, OSError):
                continue  # no checkpoint: the sweep's own input check says so
    return out


def drop_stale(sweep: SweepConfig, name: str) -> int:
    """Drop the rows (and run records) of learned planners whose checkpoint differs from the one they ran with;
    returns how many. A folder without a record (made before records were kept) is taken as current."""
    folder = sweep.out_dir
    now = checkpoint_hashes(sweep)
    record = folder / CHECKPOINTS_JSON
    if not record.exists():
        return 0
    then = json.loads(record.read_text(encoding="utf-8"))
    stale = {k for k, h in now.items() if then.get(k, h) != h}
    rows, _ = load_results(folder)
    keep = [r for r in rows if f"{r['planner']}|{r['robots']}" not in stale]
    if len(keep) == len(rows):
        return 0
    for r in rows:
        if f"{r['planner']}|{r['robots']}" in stale:
            (folder / RUNS_DIR / f"{spec_of(r).safe_key}.json").unlink(missing_ok=True)
    write_results_csv(folder / RESULTS_CSV, keep)
    print(f"report: {name}: {len(rows) - len(keep)} runs of {', '.join(sorted(stale))} are run again (their "
          "checkpoint changed)", file=sys.stderr)
    return len(rows) - len(keep)


def stamp(sweep: SweepConfig) -> None:
    """Record the checkpoints the sweep's learned planners run with now (once its stale rows are dropped)."""
    sweep.out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(sweep.out_dir / CHECKPOINTS_JSON, checkpoint_hashes(sweep))


def restore(sweep: SweepConfig, name: str, data: Path, figure9: bool = False) -> int:
    """Seed an empty sweep folder from ``data/NAME.*``; returns the rows restored (0: the folder had rows, or
    there is no committed copy). ``figure9``: the sweep draws Figure 9, whose runs' curves are not in the rows;
    those of them without committed curves are left out, so that the sweep runs them again."""
    folder, rows_file = sweep.out_dir, data / f"{name}.csv"
    if load_results(folder)[0] or not rows_file.exists():
        return 0
    rows = read_results_csv(rows_file)
    figures = _read_json(data / f"{name}.{FIGURES_JSON}") or {}
    areas, curves = dict(figures.get("free_area_m2", {})), figures.get("curves", {})
    for r in rows:  # committed before the figure data was kept: the mission says its free area
        if r["map"] not in areas:
            areas[r["map"]] = _free_area_m2(r["map"], r["robots"], r["seed"])
    cell = figure9_cell(rows, areas) if figure9 else None
    committed = len(rows)
    rows = [r for r in rows if (r["map"], r["robots"], r["comm_success"]) != cell or r["key"] in curves]
    (folder / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    for r in rows:
        body = {RESTORED: f"{data.name}/{rows_file.name}", "spec": {"map": r["map"]}}
        if r["map"] in areas:
            body["free_area_m2"] = areas[r["map"]]
        if r["key"] in curves:
            body["curve"] = curves[r["key"]]
        atomic_write_json(folder / RUNS_DIR / f"{spec_of(r).safe_key}.json", body)
    write_results_csv(folder / RESULTS_CSV, rows)
    for suffix, target in ((CONDITIONS_JSON, CONDITIONS_JSON), (CHECKPOINTS_JSON, CHECKPOINTS_JSON)):
        source = data / f"{name}.{suffix}"
        if source.exists():
            atomic_write_text(folder / target, source.read_text(encoding="utf-8"))
    if not (folder / CHECKPOINTS_JSON).exists():  # committed before the record was kept: taken as current
        stamp(sweep)
    left = (f"; {committed - len(rows)} runs of Figure 9's cell {cell} run again (their curves are not committed)"
            if committed > len(rows) else "")
    print(f"report: {name}: {len(rows)} runs restored from {rows_file}{left}", file=sys.stderr)
    return len(rows)


def save(sweep: SweepConfig, name: str, data: Path, figure_keys: set[str]) -> None:
    """The sweep's checkpoint record and figure data beside its rows in ``data`` (its rows: the caller's)."""
    folder = sweep.out_dir
    if (folder / CHECKPOINTS_JSON).exists():
        atomic_write_text(data / f"{name}.{CHECKPOINTS_JSON}", (folder / CHECKPOINTS_JSON).read_text(encoding="utf-8"))
    rows, _ = load_results(folder)
    areas, curves = {}, {}
    for r in rows:
        m = _read_json(folder / RUNS_DIR / f"{spec_of(r).safe_key}.json") or {}
        if isinstance(m.get("free_area_m2"), (int, float)):
            areas[r["map"]] = m["free_area_m2"]
        if r["key"] in figure_keys and m.get("curve"):
            curves[r["key"]] = {k: m["curve"][k] for k in ("t_s", "explored_m2") if k in m["curve"]}
    if areas or curves:
        text = json.dumps({"free_area_m2": areas, "curves": curves}, separators=(",", ":"))
        atomic_write_text(data / f"{name}.{FIGURES_JSON}", text + "\n")


def _free_area_m2(map_spec: str, robots: int, seed: int) -> float:
    """The reachable free area a run's metrics report (``free_area_m2``), from its mission's start."""
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.mission.runner import Exploration
    from mjexplore.policies.registry import make_selector
    from mjexplore.world.builder import build_world

    exp = Exploration(build_world(resolve_map(map_spec), robots, seed=seed), make_selector("nearest"), seed=seed)
    return round(exp.reachable_cells * exp.cell_area_m2, 3)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
