"""A benchmark sweep: map x planner x team size x comm success x seed, run in parallel, resumable.

Each finished run becomes one row of ``DIR/results.csv`` (appended and fsynced at once, in completion
order) and one ``DIR/runs/<key>.json`` with its full metrics, written first so that a row never exists
without its JSON. A sweep killed at any point and started again skips the runs already recorded; a torn
last line from the killed writer is dropped and the file rewritten atomically without it. A run that
raises is recorded as a failed row (``termination_reason="error: ..."``) and is not retried unless asked
(``retry_errors`` / ``--retry-errors``).

One sweep at a time per folder: a sweep holds an exclusive lock on ``DIR/.lock`` (``flock``, released by the
kernel however the sweep ends) and a second one started on the same folder is refused, naming the first's pid.
SIGTERM stops a sweep as Ctrl-C does (pending runs cancelled, workers stopped, finished rows kept); worker
processes also die with the sweep when it is killed outright (SIGKILL), so none is left running.

Exit status of ``mjexplore benchmark``: 0 when the sweep finished, also when some of its runs failed (a warning
line says how many: their rows are kept as errors); 1 when every run of this call failed; 2 on bad input or a
folder in use; 130 on Ctrl-C; 143 on SIGTERM.

``backend="ray"`` (``--backend ray [--address HOST:6379]``) runs each experiment as a Ray task instead of a
local process (``mjexplore.sweep_ray``); rows, files and resuming are the same.

    python -m mjexplore.sweep --maps tiny/two_rooms --planners nearest --robots 2 --comm-success 0.8 \
        --seeds 2 --out out/sweep --jobs 2 --time-limit 60
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import ctypes
import dataclasses
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from mjexplore.errors import MjexploreError, error_line
from mjexplore.fileio import atomic_write_json, atomic_write_text

try:
    import fcntl
except ImportError:  # Windows: no flock; sweeps of one folder are then not kept apart
    fcntl = None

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
    (`mjexplore.explore.auto_time_limit_s`, recorded in the run's metrics)."""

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


def _default_runner(spec: RunSpec) -> dict:
    from mjexplore.explore import run_episode

    return run_episode(spec)


CONDITIONS_JSON = "conditions.json"
"""What every run of a sweep folder shares beyond its `RunSpec` (sensor noise); a resume must match it."""


@dataclass(frozen=True)
class NoisyRunner:
    """``run_episode`` with LiDAR noise on every robot (picklable, so it runs in worker processes and on Ray).

    The noise is a property of the whole sweep folder (``conditions.json``), not a column: one folder per
    noise condition keeps ``results.csv`` and its keys the same as a noise-free sweep's.
    """

    range_sigma_m: float = 0.0
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        if not (self.range_sigma_m >= 0 and 0 <= self.dropout_prob <= 1):
            raise MjexploreError(f"LiDAR noise needs range sigma >= 0 and dropout in [0, 1], got "
                                 f"{self.range_sigma_m}, {self.dropout_prob}")

    def __call__(self, spec: RunSpec) -> dict:
        from mjexplore.explore import run_episode
        from mjexplore.lidar import LidarNoise

        return run_episode(spec, LidarNoise(range_sigma_m=self.range_sigma_m, dropout_prob=self.dropout_prob))

    def conditions(self) -> dict:
        """{} without noise: such a folder is interchangeable with a plain sweep's."""
        return {"lidar_noise": dataclasses.asdict(self)} if self.range_sigma_m or self.dropout_prob else {}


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


def _write_results(path: Path, rows: list[dict]) -> None:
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
        "termination_reason": _one_line(str(metrics["termination_reason"])),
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


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --- running -------------------------------------------------------------------------------------------------

def _call(runner: Callable[[RunSpec], dict], spec: RunSpec) -> tuple[dict | None, str | None]:
    """Run one spec, turning an exception into its one-line message (exceptions may not pickle)."""
    try:
        return runner(spec), None
    except Exception as exc:  # noqa: BLE001  (every failure becomes an error row, none stops the sweep)
        return None, _one_line(f"{type(exc).__name__}: {exc}")


def _init_worker(parent_pid: int | None = None) -> None:
    """Set up a worker process; with ``parent_pid`` (local workers) it also dies when that sweep dies."""
    # J workers each spawning one thread per core would oversubscribe the machine.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if parent_pid is not None:
        _die_with_parent(parent_pid)


PR_SET_PDEATHSIG = 1
"""Linux ``prctl`` option: the signal the kernel sends a process when its parent dies."""


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker end when the sweep that started it ends, however it ends.

    A sweep killed with SIGKILL cannot stop its workers, and they would run their episode to the end and then
    wait for work for ever. On Linux the kernel sends them SIGTERM (``PR_SET_PDEATHSIG``); elsewhere a daemon
    thread polls the parent pid once a second.
    """
    watch = True
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            watch = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0
        except (OSError, AttributeError):  # no prctl in this libc: fall back to polling
            watch = True
    if os.getppid() != parent_pid:  # the sweep died before the request was made: no one would signal
        os._exit(1)
    if watch:
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="parent-watch").start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(1.0)
    os._exit(1)


class SweepTerminated(KeyboardInterrupt):
    """SIGTERM reached the sweep. A KeyboardInterrupt, so that it stops the sweep exactly as Ctrl-C does (and is
    never caught as a failed run); ``mjexplore benchmark`` turns it into one line and exit status 143."""


@contextlib.contextmanager
def _stop_on_sigterm():
    """While the sweep runs in this thread, SIGTERM raises `SweepTerminated` instead of killing the process at once,
    so that the sweep stops as after Ctrl-C: workers terminated, results.csv closed, one line said. Only where
    SIGTERM still has its default action (a host program's own handler is left alone) and only in the main thread
    (Python's rule for handlers). A second SIGTERM kills at once."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        yield
        return

    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        raise SweepTerminated(f"terminated by signal {signum}")

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def _folder_lock(out_dir: Path):
    """Hold ``out_dir/.lock`` for the sweep's life; refuse when another sweep holds it.

    Two sweeps in one folder would both run every run (each reads ``results.csv`` before the other writes) and
    record every key twice. ``flock`` is released by the kernel when the holder exits, even by SIGKILL, so a
    killed sweep never leaves the folder locked.

    Raises:
        MjexploreError: another sweep holds the folder (the message names its pid).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    if fcntl is None:
        yield
        return
    path = out_dir / LOCK_FILE
    with open(path, "a+", encoding="utf-8") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            pid = f.read().strip() or "unknown"
            raise MjexploreError(f"{out_dir} is in use by another sweep (pid {pid}); wait for it to finish, stop it, "
                                 "or use another --out folder") from None
        except OSError as exc:  # a file system without locks (some network mounts): run unguarded, say so
            print(f"mjexplore: warning: cannot lock {path} ({exc.strerror or exc}); do not start a second sweep "
                  "in this folder", file=sys.stderr)
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        yield


class _Recorder:
    """Writes each finished run: its JSON first, then its row, appended, flushed and fsynced."""

    def __init__(self, out_dir: Path):
        self.out_dir = out_dir
        self.failed = 0
        self.first_error: str | None = None
        self._file = open(out_dir / RESULTS_CSV, "a", encoding="utf-8", newline="")

    def record(self, spec: RunSpec, metrics: dict | None, error: str | None) -> None:
        if error is None:
            try:
                row = row_from_metrics(spec, metrics)
                payload = json.loads(json.dumps({"spec": dataclasses.asdict(spec), "key": spec.key, **metrics}))
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                error = _one_line(f"bad metrics from runner: {type(exc).__name__}: {exc}")
        if error is not None:
            self.failed += 1
            self.first_error = self.first_error or error
            row = _error_row(spec, error)
            payload = {"spec": dataclasses.asdict(spec), "key": spec.key, "completed": False,
                       "termination_reason": row["termination_reason"]}
        atomic_write_json(self.out_dir / RUNS_DIR / f"{spec.safe_key}.json", payload)
        self._file.write(_csv_line([row[c] for c in COLUMNS]))
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


def _terminate(executor: ProcessPoolExecutor) -> None:
    # Python 3.11 has no public way to stop workers mid-run (3.14 adds terminate_workers()). Take the processes
    # before shutdown(), which forgets them.
    processes = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5.0)


def _resume(config: SweepConfig, retry_errors: bool) -> tuple[list[RunSpec], int, int]:
    """Repair ``results.csv`` and return the specs still to run, how many were skipped and rows dropped."""
    out_dir = config.out_dir
    (out_dir / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    path = out_dir / RESULTS_CSV
    rows, dropped = load_results(out_dir)
    if retry_errors:
        kept = [r for r in rows if not r["termination_reason"].startswith("error: ")]
        dropped, rows = dropped + len(rows) - len(kept), kept
    if dropped or not path.exists():
        _write_results(path, rows)
    done = {r["key"]: r for r in rows}
    todo, skipped = [], 0
    for spec in expand(config):
        row = done.get(spec.key)
        if row is None:
            todo.append(spec)
            continue
        if row["time_limit_s"] != spec.time_limit_s:
            raise MjexploreError(f"{path} has {spec.key} with time limit {_limit_text(row['time_limit_s'])}, not "
                                 f"{_limit_text(spec.time_limit_s)}; use the same --time-limit or a new --out folder")
        skipped += 1
    return todo, skipped, dropped


def _check_inputs(config: SweepConfig, runner: Callable[[RunSpec], dict]) -> None:
    """Fail before running anything on a wrong map name or a missing runner, not with one error row per run."""
    from mjexplore.maps.catalog import resolve_map

    if config.backend == "ray":
        from mjexplore.sweep_ray import require_ray

        require_ray()
    for name in config.maps:
        resolve_map(name)
    if runner is _default_runner or isinstance(runner, NoisyRunner):
        from mjexplore.selectors import make_selector

        for planner in config.planners:
            make_selector(planner)  # unknown names fail here, listing the valid ones
            _, sep, checkpoint = planner.partition("=")
            for n in config.robots if sep else ():
                path = Path(checkpoint.replace("{n}", str(n)))
                if not path.is_file():
                    raise MjexploreError(f"planner {planner!r}: no such checkpoint {path}")
        try:
            from mjexplore.explore import run_episode  # noqa: F401
        except ImportError as exc:
            raise MjexploreError(f"the exploration runner mjexplore.explore.run_episode cannot be imported: {exc}") \
                from None


def run_sweep(config: SweepConfig, runner: Callable[[RunSpec], dict] = _default_runner,
              progress: bool = True, retry_errors: bool = False) -> SweepOutcome:
    """Run the runs of ``config`` not yet in ``results.csv``, recording each as it finishes, then the report.

    Args:
        runner: ``RunSpec -> metrics dict``; with ``jobs > 1`` or the Ray backend it must pickle (a
            module-level function).
        progress: show a progress bar on stderr.
        retry_errors: run again the runs recorded as errors (their rows are removed first).

    Raises:
        MjexploreError: bad map name, a results file made with other columns or another time limit, a
            worker process that died (finished rows are kept; run again to resume), the Ray backend
            without ray installed or without a reachable cluster, or another sweep running in the folder.
        KeyboardInterrupt: after cancelling the pending runs; finished rows are kept. `SweepTerminated` (a
            KeyboardInterrupt) when SIGTERM stopped the sweep.
    """
    _check_inputs(config, runner)
    with _folder_lock(config.out_dir), _stop_on_sigterm():
        return _locked_sweep(config, runner, progress, retry_errors)


def _locked_sweep(config: SweepConfig, runner: Callable[[RunSpec], dict], progress: bool,
                  retry_errors: bool) -> SweepOutcome:
    _check_conditions(config.out_dir, runner)
    todo, skipped, dropped = _resume(config, retry_errors)
    recorder = _Recorder(config.out_dir)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=skipped + len(todo), initial=skipped, file=sys.stderr, unit="run", desc="sweep",
                   dynamic_ncols=True)

    def finished(spec: RunSpec, result: tuple[dict | None, str | None]) -> None:
        recorder.record(spec, *result)
        if bar is not None:
            bar.set_postfix_str(spec.key + (" (error)" if result[1] else ""), refresh=False)
            bar.update(1)

    try:
        if config.backend == "ray" and todo:
            from mjexplore.sweep_ray import run_on_ray

            run_on_ray(config, runner, todo, finished)
        elif config.jobs == 1 or len(todo) <= 1:
            for spec in todo:
                finished(spec, _call(runner, spec))
        else:
            _run_parallel(config, runner, todo, finished)
    finally:
        recorder.close()
        if bar is not None:
            bar.close()
    summary = None
    try:
        from mjexplore.sweep_report import write_report

        summary = write_report(config.out_dir)
    except ImportError as exc:
        print(f"mjexplore: warning: no report ({exc}); install matplotlib", file=sys.stderr)
    return SweepOutcome(config.out_dir, config.out_dir / RESULTS_CSV, summary, planned=skipped + len(todo),
                        skipped=skipped, ran=len(todo), failed=recorder.failed, dropped_rows=dropped,
                        first_error=recorder.first_error)


def _run_parallel(config: SweepConfig, runner, todo: list[RunSpec], finished) -> None:
    executor = ProcessPoolExecutor(max_workers=min(config.jobs, len(todo)),
                                   mp_context=multiprocessing.get_context("spawn"), initializer=_init_worker,
                                   initargs=(os.getpid(),))
    pending: dict[Future, RunSpec] = {}
    try:
        pending = {executor.submit(_call, runner, spec): spec for spec in todo}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                spec = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool:
                    raise
                except Exception as exc:  # noqa: BLE001  (e.g. metrics that do not pickle back)
                    result = None, _one_line(f"{type(exc).__name__}: {exc}")
                finished(spec, result)
    except BrokenProcessPool:
        _terminate(executor)
        raise MjexploreError(f"a worker process died (crash or out of memory) with {len(pending)} runs unfinished; "
                             f"finished rows are kept in {config.out_dir / RESULTS_CSV}; run again to resume, "
                             f"with --jobs 1 to see which run kills it") from None
    except BaseException:
        _terminate(executor)
        raise
    executor.shutdown(wait=True)


# --- command line --------------------------------------------------------------------------------------------

def _default(name: str):
    return next(f.default for f in dataclasses.fields(SweepConfig) if f.name == name)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The sweep's flags, shared by ``python -m mjexplore.sweep`` and ``mjexplore benchmark``."""
    parser.add_argument("--maps", nargs="+", required=True, metavar="MAP",
                        help="maps (bundled names, files, or maze:SEED / rooms:SEED)")
    parser.add_argument("--planners", nargs="+", required=True, metavar="NAME", help="goal selectors to compare")
    parser.add_argument("--robots", nargs="+", type=int, default=list(_default("robots")), metavar="N",
                        help=f"team sizes (default: {' '.join(map(str, _default('robots')))})")
    parser.add_argument("--comm-success", nargs="+", type=float, default=list(_default("comm_success")),
                        metavar="P", help=f"communication success rates (default: "
                                          f"{' '.join(map(str, _default('comm_success')))})")
    parser.add_argument("--seeds", type=int, default=_default("seeds"), metavar="K",
                        help=f"seeds 0..K-1 per cell (default: {_default('seeds')})")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder (results.csv, runs/, summary.md, figures); reused to resume")
    parser.add_argument("--jobs", type=int, default=_default("jobs"), metavar="J",
                        help=f"concurrent runs: local worker processes, or the CPUs of the local Ray a sweep without "
                             f"--address starts (default: {_default('jobs')})")
    parser.add_argument("--backend", choices=BACKENDS, default=_default("backend"),
                        help="local: worker processes here; ray: one Ray task per run, on a local Ray or the "
                             "cluster at --address (default: %(default)s)")
    parser.add_argument("--address", default=_default("address"), metavar="HOST:PORT",
                        help="Ray cluster to join, e.g. HEAD:6379 (default: start a local Ray for the sweep)")
    parser.add_argument("--time-limit", type=float, default=_default("time_limit_s"), metavar="S",
                        help="simulated seconds per episode (default: auto, from each map's free area and the team "
                             "size)")
    parser.add_argument("--range-noise", type=float, default=0.0, metavar="M",
                        help="Gaussian LiDAR range noise, metres (default: 0; kept in DIR/conditions.json)")
    parser.add_argument("--dropout", type=float, default=0.0, metavar="P",
                        help="probability that a LiDAR beam returns nothing (default: 0)")
    parser.add_argument("--retry-errors", action="store_true", help="run again the runs recorded as errors")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.epilog = ("exit status: 0 when the sweep finished, also when some runs failed (a warning says how many); "
                     "1 when every run of this call failed; 2 on bad input or a folder another sweep is using; "
                     "130 on Ctrl-C; 143 on SIGTERM (finished rows are kept either way)")


def config_from_args(ns: argparse.Namespace) -> SweepConfig:
    return SweepConfig(maps=ns.maps, planners=ns.planners, robots=ns.robots, comm_success=ns.comm_success,
                       seeds=ns.seeds, time_limit_s=ns.time_limit, jobs=ns.jobs, backend=ns.backend,
                       address=ns.address, out_dir=ns.out)


def cmd_benchmark(ns: argparse.Namespace) -> int:
    """Run the sweep from parsed flags and print its outcome as one JSON line (exit status: module docstring)."""
    runner = _default_runner
    if ns.range_noise or ns.dropout:
        runner = NoisyRunner(range_sigma_m=ns.range_noise, dropout_prob=ns.dropout)
    config = config_from_args(ns)
    try:
        outcome = run_sweep(config, runner, progress=not ns.no_progress, retry_errors=ns.retry_errors)
    except SweepTerminated:
        print(f"mjexplore: terminated (SIGTERM); finished runs are kept in {config.out_dir / RESULTS_CSV}, "
              "run the same command again to resume", file=sys.stderr)
        return 128 + int(signal.SIGTERM)
    print(json.dumps(outcome.to_dict()))
    if outcome.failed:
        hint = f"their error rows are in {outcome.results_csv}; --retry-errors runs them again"
        if outcome.failed == outcome.ran:
            print(f"mjexplore: error: all {outcome.ran} runs failed (first: {outcome.first_error}); {hint}",
                  file=sys.stderr)
            return 1
        print(f"mjexplore: warning: {outcome.failed} of {outcome.ran} runs failed (first: {outcome.first_error}); "
              f"{hint}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mjexplore.sweep", description=__doc__.splitlines()[0])
    add_arguments(parser)
    ns = parser.parse_args(argv)
    try:
        return cmd_benchmark(ns)
    except (MjexploreError, OSError) as exc:
        print(f"mjexplore: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mjexplore: interrupted; finished runs are kept, run again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # Call the imported module, not this __main__ copy, so runners and specs pickle as mjexplore.sweep.*.
    from mjexplore.sweep import main as _main

    sys.exit(_main())
