"""The report of a sweep folder: ``summary.md`` and the paper's Figures 8 and 9 as PNG.

Figure 8 (Wang, Lyu & Zhang 2025): mean +- std completion time, one subplot per team size; within each,
bars grouped by map for every planner, the highest communication success rate's block on the left.
Figure 9: mean explored area over time per planner on the map with the largest free area, for the
middle team size and the highest communication success rate (the paper: 4 robots, 80 %).
Completion time is ``sim_time_s`` of completed runs only; failures are counted separately.
"""

from __future__ import annotations

import io
import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjexplore.fileio import atomic_write_bytes, atomic_write_text
from mjexplore.experiments.runs import RUNS_DIR, load_results, spec_of

SUMMARY_MD = "summary.md"
FIG8_PNG = "fig8_completion_time.png"
FIG9_PNG = "fig9_explored_area.png"
CURVE_POINTS = 200
"""Points of the common time grid that Figure 9's curves are interpolated onto."""


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation (NaN when fewer than two values) of ``n`` values."""

    mean: float
    std: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float | None]) -> Stat:
        arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
        if arr.size == 0:
            return cls(math.nan, math.nan, 0)
        return cls(float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else math.nan, int(arr.size))

    def text(self, digits: int = 1, scale: float = 1.0, std: bool = True) -> str:
        """``mean ± std`` (``mean`` alone with ``std=False`` or one value; ``—`` with none)."""
        if self.n == 0:
            return "—"
        mean = f"{self.mean * scale:.{digits}f}"
        return mean if not std or math.isnan(self.std) else f"{mean} ± {self.std * scale:.{digits}f}"


@dataclass(frozen=True)
class Cell:
    """The runs of one map x planner x robots x comm success."""

    map: str
    planner: str
    robots: int
    comm_success: float
    runs: int
    failures: int
    completion_time: Stat
    coverage: Stat
    distance: Stat
    overlap: Stat
    collisions: Stat

    @property
    def failure_rate(self) -> float:
        return self.failures / self.runs

    @property
    def rank(self) -> tuple[float, float]:
        """Lower is better: fewer failures first, then faster completion."""
        return self.failure_rate, self.completion_time.mean


def cells_of(rows: list[dict]) -> list[Cell]:
    """The sweep's rows grouped into (map, planner, robots, comm) cells with their statistics."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["map"], row["planner"], row["robots"], row["comm_success"]), []).append(row)
    cells = []
    for (map_name, planner, robots, comm), group in groups.items():
        cells.append(Cell(
            map_name, planner, robots, comm, runs=len(group), failures=sum(not r["completed"] for r in group),
            completion_time=Stat.of([r["sim_time_s"] for r in group if r["completed"]]),
            coverage=Stat.of([r["coverage"] for r in group]),
            distance=Stat.of([r["distance_total_m"] for r in group]),
            overlap=Stat.of([r["overlap_sum_minus_one"] for r in group]),
            collisions=Stat.of([r["collisions"] for r in group]),
        ))
    return cells


def _best(cells: list[Cell]) -> Cell | None:
    ranked = [c for c in cells if c.completion_time.n > 0]
    return min(ranked, key=lambda c: (c.rank, c.planner)) if ranked else None


def load_metrics(out_dir: Path, rows: list[dict]) -> dict[str, dict]:
    """Each row's full metrics (its run's JSON) by row key; rows whose file is missing or torn are left out."""
    metrics = {}
    for row in rows:
        path = out_dir / RUNS_DIR / f"{spec_of(row).safe_key}.json"
        try:
            metrics[row["key"]] = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
    return metrics


def _map_areas(metrics: dict[str, dict]) -> dict[str, float]:
    areas: dict[str, float] = {}
    for m in metrics.values():
        if isinstance(m.get("free_area_m2"), (int, float)):
            areas[m["spec"]["map"]] = float(m["free_area_m2"])
    return areas


def write_report(out_dir: str | Path) -> Path:
    """Write ``summary.md``, Figure 8 and Figure 9 for the sweep in ``out_dir``; return ``summary.md``'s path."""
    out_dir = Path(out_dir)
    rows, _ = load_results(out_dir)
    metrics = load_metrics(out_dir, rows)
    areas = _map_areas(metrics)
    cells = cells_of(rows)
    maps = sorted({r["map"] for r in rows}, key=lambda m: (areas.get(m, math.inf), m))
    planners = sorted({r["planner"] for r in rows})
    order = {m: i for i, m in enumerate(maps)}
    cells.sort(key=lambda c: (order[c.map], c.robots, -c.comm_success, c.planner))

    fig9_title = write_figures(rows, metrics, out_dir / FIG8_PNG, out_dir / FIG9_PNG, planners)
    return atomic_write_text(out_dir / SUMMARY_MD, _summary(out_dir, rows, cells, maps, areas, fig9_title))


def write_figures(rows: list[dict], metrics: dict[str, dict], fig8: Path, fig9: Path,
                  planners: list[str] | None = None) -> tuple[str, int, float] | None:
    """Figures 8 and 9 of ``rows`` (results.csv rows, possibly of several sweeps; ``metrics`` by row key), the
    planners in the order given; returns Figure 9's (map, robots, comm)."""
    areas = _map_areas(metrics)
    cells = cells_of(rows)
    maps = sorted({r["map"] for r in rows}, key=lambda m: (areas.get(m, math.inf), m))
    planners = planners or sorted({r["planner"] for r in rows})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    palette = matplotlib.colormaps["tab10"]
    colors = {p: palette(i % 10) for i, p in enumerate(planners)}
    save_figure(fig8, _figure8(plt, cells, maps, planners, colors))
    choice = figure9_cell(rows, areas)
    save_figure(fig9, _figure9(plt, rows, metrics, choice, planners, colors))
    plt.close("all")
    return choice


# --- summary.md ----------------------------------------------------------------------------------------------

def _pct(rate: float) -> str:
    return f"{100 * rate:.0f}%"


def _summary(out_dir: Path, rows: list[dict], cells: list[Cell], maps: list[str], areas: dict[str, float],
             fig9: tuple | None) -> str:
    failures = [r for r in rows if not r["completed"]]
    lines = [
        f"# Sweep report: {out_dir.name}",
        "",
        f"{len(rows)} runs, {len(rows) - len(failures)} completed, {len(failures)} not completed"
        f" ({_pct(len(failures) / len(rows)) if rows else '0%'}).",
        "Completion time is the simulated time of completed runs, mean ± sample std over seeds; "
        "coverage, distance (team total), overlap (sum of robots' explored fractions minus one) and collisions "
        "are means over all runs that produced metrics. **Bold**: best planner of its map, team size and comm "
        "rate (fewest failures, then fastest).",
        "",
        f"Figures: [{FIG8_PNG}]({FIG8_PNG}), [{FIG9_PNG}]({FIG9_PNG})"
        + (f" ({fig9[0]}, {fig9[1]} robots, comm {fig9[2]:g})." if fig9 else "."),
        "",
        "## Completion time",
        "",
        "| map | planner | robots | comm | runs | failed | completion time (s) | coverage | distance (m) "
        "| overlap | collisions |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    groups: dict[tuple, list[Cell]] = {}
    for c in cells:
        groups.setdefault((c.map, c.robots, c.comm_success), []).append(c)
    best = {k: _best(v) for k, v in groups.items()}
    for c in cells:
        name = f"**{c.planner}**" if best[(c.map, c.robots, c.comm_success)] is c else c.planner
        lines.append(
            f"| {c.map} | {name} | {c.robots} | {c.comm_success:g} | {c.runs} | {c.failures} ({_pct(c.failure_rate)}) "
            f"| {c.completion_time.text(1)} | {c.coverage.text(1, 100, std=False)}% | {c.distance.text(1, std=False)} "
            f"| {c.overlap.text(3, std=False)} | {c.collisions.text(1, std=False)} |")
    comms = sorted({c.comm_success for c in cells}, reverse=True)
    lines += ["", "## Best planner per cell", "",
              "| map | free area (m²) | robots | " + " | ".join(f"comm {c:g}" for c in comms) + " |",
              "|---|---:|---:|" + "---|" * len(comms)]
    for m in maps:
        area = f"{areas[m]:.1f}" if m in areas else "—"
        for r in sorted({c.robots for c in cells if c.map == m}):
            winners = []
            for comm in comms:
                b = best.get((m, r, comm))
                winners.append(f"{b.planner} ({b.completion_time.mean:.1f} s)" if b else "—")
            lines.append(f"| {m} | {area} | {r} | " + " | ".join(winners) + " |")
    if failures:
        lines += ["", "## Runs not completed", "", "| reason | runs |", "|---|---:|"]
        for reason, count in Counter(r["termination_reason"] for r in failures).most_common():
            lines.append(f"| {reason.replace('|', '/')} | {count} |")
    return "\n".join(lines) + "\n"


# --- figures -------------------------------------------------------------------------------------------------

def save_figure(path: Path, fig) -> None:
    """A matplotlib figure as a PNG, written atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    atomic_write_bytes(path, buf.getvalue())


def _figure8(plt, cells: list[Cell], maps: list[str], planners: list[str], colors: dict):
    team_sizes = sorted({c.robots for c in cells}) or [0]
    comms = sorted({c.comm_success for c in cells}, reverse=True)
    by_key = {(c.map, c.planner, c.robots, c.comm_success): c for c in cells}
    width = 0.8 / max(len(planners), 1)
    block = len(maps) + 1
    fig, axes = plt.subplots(len(team_sizes), 1, figsize=(max(6.0, 1.2 * block * len(comms)), 3.2 * len(team_sizes)),
                             squeeze=False, layout="constrained")
    for ax, robots in zip(axes[:, 0], team_sizes):
        for j, planner in enumerate(planners):
            xs, heights, errs, notes = [], [], [], []
            for b, comm in enumerate(comms):
                for i, m in enumerate(maps):
                    c = by_key.get((m, planner, robots, comm))
                    if c is None:
                        continue
                    x = b * block + i + (j - (len(planners) - 1) / 2) * width
                    top = 0.0
                    if c.completion_time.n == 0:  # every run failed: a red cross on the axis, no bar
                        ax.plot([x], [0], "x", color="red", markersize=6, clip_on=False)
                    else:
                        xs.append(x)
                        heights.append(c.completion_time.mean)
                        errs.append(0.0 if math.isnan(c.completion_time.std) else c.completion_time.std)
                        top = heights[-1] + errs[-1]
                    notes.append((x, top, c))
            ax.bar(xs, heights, width, yerr=errs, capsize=2, color=colors[planner], label=planner,
                   error_kw={"linewidth": 0.8})
            for x, y, c in notes:  # n completed runs per bar; failures in red
                ax.annotate(f"{c.completion_time.n}", (x, y), xytext=(0, 2), textcoords="offset points",
                            ha="center", va="bottom", fontsize=5.5, color="0.25")
                if c.failures:
                    ax.annotate(f"{c.failures}\u2717", (x, y), xytext=(0, 9), textcoords="offset points",
                                ha="center", va="bottom", fontsize=5.5, color="red")
        ticks = [b * block + i for b in range(len(comms)) for i in range(len(maps))]
        ax.set_xticks(ticks, [m for _ in comms for m in maps], rotation=20, ha="right", fontsize=8)
        for b, comm in enumerate(comms):
            ax.text(b * block + (len(maps) - 1) / 2, 0.97, f"comm success {comm:.0%}", ha="center", va="top",
                    transform=ax.get_xaxis_transform(), fontsize=9)
        ax.set_ylabel("completion time (s)")
        ax.set_title(f"{robots} robots", fontsize=10)
        ax.set_ylim(0, ax.get_ylim()[1] * 1.15)  # room for the comm labels above the bars
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside upper center", ncols=min(len(planners), 6), fontsize=8)
    fig.supxlabel("bars: mean \u00b1 std of the completed runs; grey number: completed runs;\n"
                  "red n\u2717: runs that hit the time limit (a cross on the axis: none completed)", fontsize=8)
    return fig


def figure9_cell(rows: list[dict], areas: dict[str, float]) -> tuple[str, int, float] | None:
    """(map with the largest free area, middle team size, highest comm rate) among runs on that map."""
    if not areas:
        return None
    biggest = max(areas, key=lambda m: (areas[m], m))
    on_map = [r for r in rows if r["map"] == biggest]
    sizes = sorted({r["robots"] for r in on_map})
    robots = sizes[(len(sizes) - 1) // 2]
    comm = max(r["comm_success"] for r in on_map if r["robots"] == robots)
    return biggest, robots, comm


def _curve(m: dict) -> tuple[np.ndarray, np.ndarray] | None:
    curve = m.get("curve") or {}
    t = np.asarray(curve.get("t_s", []), dtype=np.float64)
    a = np.asarray(curve.get("explored_m2", []), dtype=np.float64)
    return (t, a) if t.size and t.shape == a.shape else None


def _figure9(plt, rows: list[dict], metrics: dict[str, dict], choice: tuple | None, planners: list[str],
             colors: dict):
    """Small multiples, one panel per planner on shared axes: every run thin, the median bold, the
    interquartile band shaded, and the other planners' medians in grey for comparison."""
    if choice is None:
        fig, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
        ax.set(xlabel="simulated time (s)", ylabel="explored area (m²)")
        ax.text(0.5, 0.5, "no runs with metrics", ha="center", va="center", transform=ax.transAxes)
        return fig
    map_name, robots, comm = choice
    curves: dict[str, list] = {}
    for r in rows:
        if (r["map"], r["robots"], r["comm_success"]) == choice and r["key"] in metrics:
            curve = _curve(metrics[r["key"]])
            if curve is not None:
                curves.setdefault(r["planner"], []).append(curve)
    shown = [p for p in planners if p in curves] or ["—"]
    cols = min(3, len(shown))
    nrows = math.ceil(len(shown) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.6 * cols, 2.8 * nrows + 0.6), sharex=True, sharey=True,
                             squeeze=False, layout="constrained")
    t_end = max((t[-1] for runs in curves.values() for t, _ in runs), default=1.0)
    grid = np.linspace(0.0, t_end, CURVE_POINTS)
    # np.interp holds each run at its last value after it ends (and at its first before it starts).
    stacked = {p: np.stack([np.interp(grid, t, a) for t, a in curves[p]]) for p in shown if p in curves}
    medians = {p: np.median(v, axis=0) for p, v in stacked.items()}
    free = max((float(metrics[r["key"]]["free_area_m2"]) for r in rows
                if r["map"] == map_name and "free_area_m2" in metrics.get(r["key"], {})), default=None)
    for ax, planner in zip(axes.flat, shown):
        if planner not in stacked:
            continue
        runs = stacked[planner]
        for other, med in medians.items():
            if other != planner:
                ax.plot(grid, med, color="0.75", linewidth=0.8)
        for run in runs:
            ax.plot(grid, run, color=colors[planner], linewidth=0.5, alpha=0.35)
        if len(runs) > 1:
            lo, hi = np.percentile(runs, [25, 75], axis=0)
            ax.fill_between(grid, lo, hi, color=colors[planner], alpha=0.25, linewidth=0)
        ax.plot(grid, medians[planner], color=colors[planner], linewidth=2)
        if free is not None:
            ax.axhline(free, color="0.4", linestyle="--", linewidth=0.8)
        ax.set_title(f"{planner} (n={len(runs)})", fontsize=9)
    for ax in axes.flat[len(shown):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("simulated time (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("explored area (m²)")
    axes[0, 0].set_xlim(0.0, t_end if t_end > 0 else 1.0)
    axes[0, 0].set_ylim(bottom=0)
    note = f"; dashed: free area {free:.0f} m²" if free is not None else ""
    fig.suptitle(f"Explored area, {map_name}, {robots} robots, comm success {comm:.0%}\n"
                 f"median bold, quartiles shaded, runs thin, other planners' medians grey{note}", fontsize=9)
    return fig
