"""What the report keeps under ``docs/data/`` beside each sweep's rows, and how a work folder takes it all back.

Why: the report's sweeps are hours of physics runs in an ignored work folder, and a fresh clone has only the
committed copies. ``--restore`` seeds every empty sweep folder from them, so that the report continues instead of
starting again; each sweep's record of the checkpoints its learned planners ran (``checkpoints.json``, by SHA-256)
makes the rows of a planner whose checkpoint (or rules revision) has changed since run again, and nothing else.

Per sweep ``NAME`` (`mjexplore.experiments.results.sweeps`) ``docs/data`` holds ``NAME.csv`` (its rows),
``NAME.conditions.json`` (a noisy sweep's conditions), ``NAME.checkpoints.json`` and ``NAME.figures.json``
(the free area of each map and the explored-area curves of Figure 9's runs, which the rows do not hold).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mjexplore.errors import MjexploreError
from mjexplore.experiments.report import figure9_cell
from mjexplore.experiments.runs import (CONDITIONS_JSON, RESULTS_CSV, RUNS_DIR, SweepConfig, load_results,
                                        read_results_csv, spec_of, write_results_csv)
from mjexplore.experiments.sweep import folder_lock
from mjexplore.fileio import atomic_write_json, atomic_write_text, sha256_file
from mjexplore.policies.planners import checkpoint_for
from mjexplore.policies.registry import LEARNED, make_selector

CHECKPOINTS_JSON = "checkpoints.json"
FIGURES_JSON = "figures.json"
RESTORED = "restored_from"
"""The key of a restored run's record: the committed file its row came from (the run's full metrics are not kept)."""


def checkpoint_hashes(sweep: SweepConfig) -> dict[str, str]:
    """``"PLANNER|ROBOTS"`` -> the SHA-256 of the checkpoint that learned planner loads, for the sweep's cells,
    followed by ``+rules=N`` for a planner whose `GoalSelector.rules_revision` N is not 0."""
    out = {}
    for planner in sweep.planners:
        name, sep, path = planner.partition("=")
        if name not in LEARNED:
            continue
        revision = make_selector(name).rules_revision
        for n in sweep.robots:
            try:
                file = checkpoint_for(path if sep else None, name, n)
                out[f"{planner}|{n}"] = sha256_file(file) + (f"+rules={revision}" if revision else "")
            except (MjexploreError, OSError):
                continue  # no checkpoint: the sweep's own input check says so
    return out


def drop_stale(sweep: SweepConfig, name: str) -> int:
    """Drop the rows (and run records) of learned planners whose checkpoint differs from the one they ran with,
    or that the record does not name; returns how many. A folder with rows and no record (made before records
    were kept) is taken as current, and says so."""
    folder = sweep.out_dir
    with folder_lock(folder):
        rows, _ = load_results(folder)
        then = _record(folder)
        if then is None:
            if rows:
                print(f"report: {name}: {folder / CHECKPOINTS_JSON} is missing; its rows are taken as made with the "
                      "current checkpoints", file=sys.stderr)
            return 0
        now = checkpoint_hashes(sweep)
        stale = {k for k, h in now.items() if then.get(k) != h}
        gone = [r for r in rows if f"{r['planner']}|{r['robots']}" in stale]
        if not gone:
            return 0
        for r in gone:
            (folder / RUNS_DIR / f"{spec_of(r).safe_key}.json").unlink(missing_ok=True)
        write_results_csv(folder / RESULTS_CSV, [r for r in rows if r not in gone])
    print(f"report: {name}: {len(gone)} runs of {', '.join(sorted(stale))} are run again (their checkpoint or rules "
          "changed)",
          file=sys.stderr)
    return len(gone)


def stamp(sweep: SweepConfig) -> None:
    """Record the checkpoints the sweep's learned planners run with now (once its stale rows are dropped); an entry
    whose checkpoint cannot be read now keeps its hash, so that its rows are judged when it can."""
    with folder_lock(sweep.out_dir):
        kept = _record(sweep.out_dir) or {}
        atomic_write_json(sweep.out_dir / CHECKPOINTS_JSON, kept | checkpoint_hashes(sweep))


def restore(sweep: SweepConfig, name: str, data: Path, figure9: bool = False) -> int:
    """Seed an empty sweep folder from ``data/NAME.*``; returns the rows restored (0: the folder had rows, or
    there is no committed copy). ``figure9``: the sweep draws Figure 9, whose runs' curves are not in the rows;
    those of them without committed curves are left out, so that the sweep runs them again. The rows are written
    last: a restore cut short leaves a folder without rows, which the next one restores again."""
    folder, rows_file = sweep.out_dir, data / f"{name}.csv"
    if not rows_file.exists():
        return 0
    with folder_lock(folder):
        if load_results(folder)[0]:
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
        for suffix in (CONDITIONS_JSON, CHECKPOINTS_JSON):
            source = data / f"{name}.{suffix}"
            if source.exists():
                atomic_write_text(folder / suffix, source.read_text(encoding="utf-8"))
        if not (data / f"{name}.{CHECKPOINTS_JSON}").exists():  # committed before the record was kept
            print(f"report: {name}: {data / (name + '.' + CHECKPOINTS_JSON)} is missing; the committed rows are "
                  "taken as made with the current checkpoints", file=sys.stderr)
            atomic_write_json(folder / CHECKPOINTS_JSON, checkpoint_hashes(sweep))
        (folder / RUNS_DIR).mkdir(parents=True, exist_ok=True)
        for r in rows:
            body = {RESTORED: f"{data.name}/{rows_file.name}", "spec": {"map": r["map"]}}
            if r["map"] in areas:
                body["free_area_m2"] = areas[r["map"]]
            if r["key"] in curves:
                body["curve"] = curves[r["key"]]
            atomic_write_json(folder / RUNS_DIR / f"{spec_of(r).safe_key}.json", body)
        write_results_csv(folder / RESULTS_CSV, rows)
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
    target = data / f"{name}.{FIGURES_JSON}"
    if areas or curves:
        text = json.dumps({"free_area_m2": areas, "curves": curves}, separators=(",", ":"))
        atomic_write_text(target, text + "\n")
    else:
        target.unlink(missing_ok=True)  # a stale copy from an earlier report


def _record(folder: Path) -> dict[str, str] | None:
    """The folder's checkpoint record; None where there is none."""
    path = folder / CHECKPOINTS_JSON
    if not path.exists():
        return None
    record = _read_json(path)
    if not isinstance(record, dict):
        raise MjexploreError(f"{path}: not a checkpoint record (JSON of planner|robots -> SHA-256); delete it to "
                             "take the folder's rows as current, or the folder to run them again")
    return record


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
