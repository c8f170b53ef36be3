"""One sweep run and the results table: what local worker processes and Ray tasks share.

A `RunSpec` names one episode; `SweepConfig` the grid; `expand` lists its runs; `default_runner` (or
`NoisyRunner`, LiDAR noise on every robot) runs one with `run_episode`; `call_runner` turns a run's exception into
an error message (workers are set up by `mjexplore.procpool.init_worker`). Rows of ``results.csv`` are built by
`row_from_metrics` and read back by `load_results`.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_json, atomic_write_text

BACKENDS = ("local", "ray")
"""Where the runs execute: local worker processes, or tasks on a Ray cluster."""
RESULTS_CSV = "results.csv"
RUNS_DIR = "runs"
LOCK_FILE = ".lock"
"""Held (``flock``) by the sweep running in the folder; holds its pid, for the message that refuses a second one."""
COVERAGE_LEVELS = ("0.8", "0.9", "0.95", "0.99")
"""Keys of ``time_to_coverage_s`` in the metrics; columns ``t80`` ... ``t99`` in the CSV."""

COLUMNS = (
    "key", "map", "planner", "robots", "comm_success", "seed", "time_limit_s",
    "completed", "termination_reason", "coverage", "sim_time_s", "t80", "t90", "t95", "t99",
    "distance_total_m", "distance_max_m", "overlap_sum_minus_one", "overlap_multi_seen",
    "decisions", "collisions", "comm_messages", "comm_bytes", "wall_time_s", "real_time_factor",
)
WALL_CLOCK_COLUMNS = ("wall_time_s", "real_time_factor")
"""Columns that depend on the machine and its load, not on the run's seed."""

REQUIRED_METRICS = (
    "completed", "termination_reason", "coverage", "sim_time_s", "time_to_coverage_s", "distance_m", "overlap",
    "decisions", "collisions", "comm_messages", "comm_bytes", "wall_time_s", "real_time_factor", "seed",
    "free_area_m2", "curve",
)


@dataclass(frozen=True)
class RunSpec:
    """One episode of the sweep: everything ``run_episode`` needs, and nothing that varies by machine."""

    map: str
    """Map spec as ``resolve_map`` reads it (bundled name, file, or ``maze:SEED``)."""
    planner: str
    robots: int
    comm_success: float
    """Probability that one message between two robots gets through."""
    seed: int
    time_limit_s: float | None
    """Simulated seconds before the episode is stopped as not completed; None: the map's automatic limit
    (`mjexplore.mission.runner.auto_time_limit_s`, recorded in the run's metrics)."""

    @property
    def key(self) -> str:
        """Stable id, e.g. ``room-64-64-8|nearest|3|0.8|0``; the time limit is checked separately."""
        return f"{self.map}|{self.planner}|{int(self.robots)}|{float(self.comm_success)!r}|{int(self.seed)}"

    @property
    def safe_key(self) -> str:
        """File-name form of :attr:`key`, with a short hash so that distinct keys never share a file."""
        readable = re.sub(r"[^A-Za-z0-9._-]+", "_", self.key)[:120]
        return f"{readable}-{hashlib.sha1(self.key.encode()).hexdigest()[:8]}"


@dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """The grid of experiments and where its results go."""

    maps: tuple[str, ...]
    planners: tuple[str, ...]
    robots: tuple[int, ...] = (3, 4, 5)
    """Team sizes (the paper's Figure 8 has 3, 4 and 5)."""
    comm_success: tuple[float, ...] = (0.8, 0.6)
    """Communication success rates (the paper uses 0.8 and 0.6)."""
    seeds: int = 5
    """Number of seeds per cell: seeds 0 .. seeds-1."""
    time_limit_s: float | None = None
    """Simulated seconds per episode before it counts as not completed; None: each map's automatic limit, as
    ``mjexplore explore`` has it."""
    jobs: int = 1
    """Concurrent runs: local worker processes (1 runs in this process), or the CPUs of the local Ray started
    without ``address``; a cluster uses all its CPUs."""
    backend: str = "local"
    """One of :data:`BACKENDS`."""
    address: str | None = None
    """Ray cluster to join (``HOST:6379``); None starts a local Ray for the sweep. Ray backend only."""
    out_dir: Path

    def __post_init__(self) -> None:
        for name, kind in (("maps", str), ("planners", str), ("robots", int), ("comm_success", float)):
            raw = getattr(self, name)
            values = (raw,) if isinstance(raw, (str, int, float)) else tuple(raw)
            try:
                values = tuple(kind(v) for v in values)
            except (TypeError, ValueError):
                raise MjexploreError(f"{name} must be {kind.__name__} values, got {raw!r}") from None
            if not values:
                raise MjexploreError(f"{name} must name at least one value")
            if len(set(values)) != len(values):
                raise MjexploreError(f"{name} lists a value twice: {', '.join(map(str, values))}")
            object.__setattr__(self, name, values)
        for name in ("maps", "planners"):
            bad = [v for v in getattr(self, name) if not v or "|" in v or "\n" in v]
            if bad:
                raise MjexploreError(f"{name}: {bad[0]!r} cannot be used (empty, or has '|' or a newline)")
        if min(self.robots) < 1:
            raise MjexploreError(f"robots must be at least 1, got {min(self.robots)}")
        if not all(0.0 <= c <= 1.0 for c in self.comm_success):
            raise MjexploreError(f"comm_success values must be in [0, 1], got {self.comm_success}")
        if not (isinstance(self.seeds, int) and self.seeds >= 1):
            raise MjexploreError(f"seeds must be a positive count, got {self.seeds!r}")
        if not (isinstance(self.jobs, int) and self.jobs >= 1):
            raise MjexploreError(f"jobs must be at least 1, got {self.jobs!r}")
        if self.backend not in BACKENDS:
            raise MjexploreError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.address is not None and self.backend != "ray":
            raise MjexploreError(f"address {self.address!r} is for the Ray backend; add --backend ray")
        try:
            limit = None if self.time_limit_s is None else float(self.time_limit_s)
        except (TypeError, ValueError):
            limit = math.nan
        if limit is not None and not (math.isfinite(limit) and limit > 0):
            raise MjexploreError(f"time_limit_s must be a positive number of seconds, got {self.time_limit_s!r}")
        object.__setattr__(self, "time_limit_s", limit)
        object.__setattr__(self, "out_dir", Path(self.out_dir))


@dataclass(frozen=True)
class SweepOutcome:
    """What one call of :func:`run_sweep` did."""

    out_dir: Path
    results_csv: Path
    summary: Path | None
    """``summary.md``, or None when the report could not be written (e.g. matplotlib missing)."""
    planned: int
    """Runs in the grid."""
    skipped: int
    """Runs already in ``results.csv``."""
    ran: int
    failed: int
    """Runs of this call that raised (recorded as error rows)."""
    dropped_rows: int
    """Malformed, duplicate or JSON-less rows (and error rows, when retrying) removed before resuming."""
    first_error: str | None = None
    """The error message of the first run of this call that failed, if any."""

    def to_dict(self) -> dict:
        return {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(self).items()}


def expand(config: SweepConfig) -> list[RunSpec]:
    """Every run of the grid, maps outermost and seeds innermost, in the order the config lists them."""
    return [
        RunSpec(m, p, r, c, s, config.time_limit_s)
        for m, p, r, c, s in itertools.product(
            config.maps, config.planners, config.robots, config.comm_success, range(config.seeds))
    ]


def default_runner(spec: RunSpec) -> dict:

    return run_episode(spec)


CONDITIONS_JSON = "conditions.json"
"""What every run of a sweep folder shares beyond its `RunSpec` (sensor noise, backend, full communication); a
resume must match it."""


@dataclass(frozen=True)
class NoisyRunner:
    """``run_episode`` with LiDAR noise on every robot, on a training backend, or with full communication for
    every planner (picklable, so it runs in worker processes and on Ray).

    These are properties of the whole sweep folder (``conditions.json``), not columns: one folder per condition
    keeps ``results.csv`` and its keys the same as a plain (noise-free, physics, range-limited links) sweep's.
    """

    range_sigma_m: float = 0.0
    dropout_prob: float = 0.0
    sim_backend: str = "physics"
    full_comm: bool = False
    """Every pair linked every round, for every planner (the MR-SAC teacher always is): a like-for-like
    comparison with the teacher."""

    def __post_init__(self) -> None:
        from mjexplore.sim import check_backend
        from mjexplore.validation import nonnegative, probability

        nonnegative(self.range_sigma_m, "--range-noise")  # NaN and inf refused too
        probability(self.dropout_prob, "--dropout")
        try:
            check_backend("--sim-backend", self.sim_backend)
        except ValueError as exc:
            raise MjexploreError(str(exc)) from None

    def __call__(self, spec: RunSpec) -> dict:
        from mjexplore.sim.lidar import LidarNoise

        return run_episode(spec, LidarNoise(range_sigma_m=self.range_sigma_m, dropout_prob=self.dropout_prob),
                           sim_backend=self.sim_backend, full_comm=self.full_comm)

    def conditions(self) -> dict:
        """{} without noise on physics with range-limited links: such a folder is interchangeable with a plain
        sweep's."""
        out = {}
        if self.range_sigma_m or self.dropout_prob:
            out["lidar_noise"] = {"range_sigma_m": self.range_sigma_m, "dropout_prob": self.dropout_prob}
        if self.sim_backend != "physics":
            out["sim_backend"] = self.sim_backend
        if self.full_comm:
            out["full_comm"] = True
        return out


def _check_conditions(out_dir: Path, runner) -> None:
    """Record the sweep's shared conditions on its first call; refuse to mix conditions in one folder."""
    conditions = runner.conditions() if hasattr(runner, "conditions") else {}
    path = out_dir / CONDITIONS_JSON
    saved = json.loads(path.read_text()) if path.exists() else None
    if saved is None and load_results(out_dir)[0]:
        saved = {}  # runs made before any conditions were recorded: a plain sweep's
    if saved is not None:
        if saved != conditions:
            raise MjexploreError(f"{path}: this folder's runs were made under {saved}, not {conditions}; "
                                 "use a new --out folder")
    elif conditions:
        out_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, conditions)


# --- results.csv ---------------------------------------------------------------------------------------------

def _to_bool(text: str) -> bool:
    if text in ("True", "False"):
        return text == "True"
    raise ValueError(text)


def _optional(kind: Callable[[str], object]) -> Callable[[str], object]:
    return lambda text: None if text == "" else kind(text)


_PARSERS: dict[str, Callable[[str], object]] = {
    "key": str, "map": str, "planner": str, "robots": int, "comm_success": float, "seed": int,
    "time_limit_s": _optional(float), "completed": _to_bool, "termination_reason": str,
    **{c: _optional(float) for c in ("coverage", "sim_time_s", "t80", "t90", "t95", "t99", "distance_total_m",
                                     "distance_max_m", "overlap_sum_minus_one", "overlap_multi_seen",
                                     "wall_time_s", "real_time_factor")},
    **{c: _optional(int) for c in ("decisions", "collisions", "comm_messages", "comm_bytes")},
}


def _parse_row(fields: list[str]) -> dict | None:
    """A typed row, or None when it is malformed (wrong width, bad value, key not matching its fields)."""
    if len(fields) != len(COLUMNS):
        return None
    try:
        row = {c: _PARSERS[c](v) for c, v in zip(COLUMNS, fields)}
    except ValueError:
        return None
    spec = spec_of(row)
    return row if spec.key == row["key"] else None


def spec_of(row: dict) -> RunSpec:
    return RunSpec(row["map"], row["planner"], row["robots"], row["comm_success"], row["seed"], row["time_limit_s"])


def read_results_csv(path: str | Path) -> list[dict]:
    """Typed rows of a results CSV kept apart from its sweep folder (as the committed ones in
    ``benchmarks/results/`` are), without the check that each run's JSON exists; malformed rows are skipped.

    Raises:
        MjexploreError: the file is missing or its header is not :data:`COLUMNS`.
    """
    path = Path(path)
    if not path.is_file():
        raise MjexploreError(f"{path}: no such results file")
    records = list(csv.reader(path.read_text(encoding="utf-8", errors="replace").splitlines()))
    if not records or tuple(records[0]) != COLUMNS:
        raise MjexploreError(f"{path}: not a results.csv of `mjexplore benchmark` (its columns differ)")
    return [row for row in (_parse_row(f) for f in records[1:]) if row is not None]


def load_results(out_dir: str | Path) -> tuple[list[dict], int]:
    """Typed rows of ``out_dir/results.csv`` (empty if there is none) and how many lines were dropped.

    Dropped: a last line without its newline (torn by a killed writer), malformed rows, repeated keys
    (the first is kept) and rows whose ``runs/<key>.json`` is missing.

    Raises:
        MjexploreError: the file's header is not :data:`COLUMNS` (a different tool or version made it).
    """
    out_dir = Path(out_dir)
    path = out_dir / RESULTS_CSV
    if not path.exists():
        return [], 0
    text = path.read_bytes().decode("utf-8", errors="replace")
    lines = text.splitlines(keepends=True)
    dropped = 0
    if lines and not lines[-1].endswith("\n"):
        lines.pop()
        dropped += 1
    if not lines:
        return [], dropped
    records = list(csv.reader(lines))
    if tuple(records[0]) != COLUMNS:
        raise MjexploreError(f"{path}: unexpected columns {records[0][:4]}...; expected {', '.join(COLUMNS)} "
                             "(use a new --out folder)")
    rows, seen = [], set()
    for fields in records[1:]:
        row = _parse_row(fields)
        if row is None or row["key"] in seen or not (out_dir / RUNS_DIR / f"{spec_of(row).safe_key}.json").exists():
            dropped += 1
            continue
        seen.add(row["key"])
        rows.append(row)
    return rows, dropped


def _format(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv_line(values: Sequence) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_format(v) for v in values])
    return buf.getvalue()


def write_results_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` as a results.csv file, written atomically."""
    atomic_write_text(path, _csv_line(COLUMNS) + "".join(_csv_line([r[c] for c in COLUMNS]) for r in rows))


def _float_or_none(value) -> float | None:
    return None if value is None else float(value)


def _limit_text(limit_s: float | None) -> str:
    return "auto" if limit_s is None else f"{limit_s:g} s"


def row_from_metrics(spec: RunSpec, metrics: dict) -> dict:
    """The CSV row of one finished run (``ValueError``/``KeyError``/``TypeError`` if metrics are malformed)."""
    missing = [k for k in REQUIRED_METRICS if k not in metrics]
    if missing:
        raise KeyError(f"runner returned metrics without {', '.join(missing)}")
    ttc = metrics["time_to_coverage_s"]
    distance = [float(d) for d in metrics["distance_m"]]
    row = {
        "key": spec.key, "map": spec.map, "planner": spec.planner, "robots": int(spec.robots),
        "comm_success": float(spec.comm_success), "seed": int(spec.seed),
        "time_limit_s": _float_or_none(spec.time_limit_s), "completed": bool(metrics["completed"]),
        "termination_reason": one_line(str(metrics["termination_reason"])),
        "coverage": float(metrics["coverage"]), "sim_time_s": float(metrics["sim_time_s"]),
        **{f"t{level[2:].ljust(2, '0')}": _float_or_none(ttc.get(level)) for level in COVERAGE_LEVELS},
        "distance_total_m": sum(distance), "distance_max_m": max(distance, default=0.0),
        "overlap_sum_minus_one": float(metrics["overlap"]["sum_minus_one"]),
        "overlap_multi_seen": float(metrics["overlap"]["multi_seen"]),
        **{c: int(metrics[c]) for c in ("decisions", "collisions", "comm_messages", "comm_bytes")},
        "wall_time_s": float(metrics["wall_time_s"]), "real_time_factor": float(metrics["real_time_factor"]),
    }
    assert tuple(row) == COLUMNS
    return row


def _error_row(spec: RunSpec, message: str) -> dict:
    row = dict.fromkeys(COLUMNS)
    row.update(key=spec.key, map=spec.map, planner=spec.planner, robots=int(spec.robots),
               comm_success=float(spec.comm_success), seed=int(spec.seed),
               time_limit_s=_float_or_none(spec.time_limit_s), completed=False,
               termination_reason=f"error: {message}")
    return row


def one_line(text: str, limit: int = 300) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --- running -------------------------------------------------------------------------------------------------

def call_runner(runner: Callable[[RunSpec], dict], spec: RunSpec) -> tuple[dict | None, str | None]:
    """Run one spec, turning an exception into its one-line message (exceptions may not pickle)."""
    try:
        return runner(spec), None
    except Exception as exc:  # noqa: BLE001  (every failure becomes an error row, none stops the sweep)
        return None, one_line(f"{type(exc).__name__}: {exc}")


def run_episode(spec: "RunSpec", lidar_noise=None, sim_backend: str = "physics", full_comm: bool = False) -> dict:
    """One sweep run: ``spec`` has ``map, planner, robots, comm_success, seed, time_limit_s`` (a `RunSpec`);
    ``lidar_noise`` perturbs every robot's LiDAR (robustness studies); ``sim_backend`` as `ExploreConfig.backend`
    (physics for every reported figure); ``full_comm`` links every pair every round, whatever the planner."""
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.mission.comm import CommConfig
    from mjexplore.mission.runner import Exploration, ExploreConfig, explore
    from mjexplore.policies.registry import make_selector
    from mjexplore.sim.lidar import LidarNoise
    from mjexplore.sim.physics import SimConfig
    from mjexplore.world.builder import build_world

    world = build_world(resolve_map(spec.map), spec.robots, seed=spec.seed)
    selector = make_selector(spec.planner)
    # The MR-SAC teacher is the centralized reference (paper section 5): it always has full communication.
    comm = CommConfig(success_prob=spec.comm_success, full=full_comm or selector.name == "mrsac")
    config = ExploreConfig(time_limit_s=spec.time_limit_s, comm=comm, backend=sim_backend,
                           sim=SimConfig(lidar_noise=lidar_noise or LidarNoise()))
    exp = Exploration(world, selector, config, seed=spec.seed)
    return explore(exp)
