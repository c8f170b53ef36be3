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
local process (``mjexplore.experiments.ray_backend``); rows, files and resuming are the same.

    python -m mjexplore.experiments.sweep --maps tiny/two_rooms --planners nearest --robots 2 --comm-success 0.8 \
        --seeds 2 --out out/sweep --jobs 2 --time-limit 60
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from mjexplore.errors import MjexploreError, error_line
from mjexplore.fileio import atomic_write_json
from mjexplore.sim import BACKENDS as SIM_BACKENDS
from mjexplore.procpool import init_worker, terminate_pool
from mjexplore.experiments.runs import (BACKENDS, RESULTS_CSV, RUNS_DIR, LOCK_FILE, COLUMNS, RunSpec, SweepConfig,
                                        SweepOutcome, expand, default_runner, NoisyRunner, _check_conditions,
                                        load_results, _csv_line, write_results_csv, _limit_text, row_from_metrics,
                                        _error_row, one_line, call_runner)

try:
    import fcntl
except ImportError:  # Windows: no flock; sweeps of one folder are then not kept apart
    fcntl = None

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
def folder_lock(out_dir: Path):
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
                error = one_line(f"bad metrics from runner: {type(exc).__name__}: {exc}")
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
        write_results_csv(path, rows)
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
        from mjexplore.ray_cluster import require_ray

        require_ray()
    for name in config.maps:
        resolve_map(name)
    if runner is default_runner or isinstance(runner, NoisyRunner):
        from mjexplore.policies.registry import make_selector

        for planner in config.planners:
            make_selector(planner)  # unknown names fail here, listing the valid ones
            _, sep, checkpoint = planner.partition("=")
            for n in config.robots if sep else ():
                path = Path(checkpoint.replace("{n}", str(n)))
                if not path.is_file():
                    raise MjexploreError(f"planner {planner!r}: no such checkpoint {path}")
        try:
            from mjexplore.mission.runner import explore  # noqa: F401  (what run_episode runs)
        except ImportError as exc:
            raise MjexploreError(f"the exploration runner mjexplore.mission.runner cannot be imported: {exc}") from None


def run_sweep(config: SweepConfig, runner: Callable[[RunSpec], dict] = default_runner,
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
    with folder_lock(config.out_dir), _stop_on_sigterm():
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
            from mjexplore.experiments.ray_backend import run_on_ray

            run_on_ray(config, runner, todo, finished)
        elif config.jobs == 1 or len(todo) <= 1:
            for spec in todo:
                finished(spec, call_runner(runner, spec))
        else:
            _run_parallel(config, runner, todo, finished)
    finally:
        recorder.close()
        if bar is not None:
            bar.close()
    summary = None
    try:
        from mjexplore.experiments.report import write_report

        summary = write_report(config.out_dir)
    except ImportError as exc:
        print(f"mjexplore: warning: no report ({exc}); install matplotlib", file=sys.stderr)
    return SweepOutcome(config.out_dir, config.out_dir / RESULTS_CSV, summary, planned=skipped + len(todo),
                        skipped=skipped, ran=len(todo), failed=recorder.failed, dropped_rows=dropped,
                        first_error=recorder.first_error)


def _run_parallel(config: SweepConfig, runner, todo: list[RunSpec], finished) -> None:
    executor = ProcessPoolExecutor(max_workers=min(config.jobs, len(todo)),
                                   mp_context=multiprocessing.get_context("spawn"), initializer=init_worker,
                                   initargs=(os.getpid(),))
    pending: dict[Future, RunSpec] = {}
    try:
        pending = {executor.submit(call_runner, runner, spec): spec for spec in todo}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                spec = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool:
                    raise
                except Exception as exc:  # noqa: BLE001  (e.g. metrics that do not pickle back)
                    result = None, one_line(f"{type(exc).__name__}: {exc}")
                finished(spec, result)
    except BrokenProcessPool:
        terminate_pool(executor)
        raise MjexploreError(f"a worker process died (crash or out of memory) with {len(pending)} runs unfinished; "
                             f"finished rows are kept in {config.out_dir / RESULTS_CSV}; run again to resume, "
                             f"with --jobs 1 to see which run kills it") from None
    except BaseException:
        terminate_pool(executor)
        raise
    executor.shutdown(wait=True)


# --- command line --------------------------------------------------------------------------------------------

def _default(name: str):
    return next(f.default for f in dataclasses.fields(SweepConfig) if f.name == name)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The sweep's flags, shared by ``python -m mjexplore.experiments.sweep`` and ``mjexplore benchmark``."""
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
    parser.add_argument("--sim-backend", choices=SIM_BACKENDS, default="physics",
                        help="simulation backend of every run: physics (default; every reported figure) or the "
                             "training backends kinematic and event (kept in DIR/conditions.json)")
    parser.add_argument("--full-comm", action="store_true",
                        help="every pair of robots linked every round, for every planner, as the MR-SAC teacher "
                             "always is (kept in DIR/conditions.json)")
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
    runner = default_runner
    if ns.range_noise or ns.dropout or ns.sim_backend != "physics" or ns.full_comm:
        runner = NoisyRunner(range_sigma_m=ns.range_noise, dropout_prob=ns.dropout, sim_backend=ns.sim_backend,
                             full_comm=ns.full_comm)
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
    parser = argparse.ArgumentParser(prog="python -m mjexplore.experiments.sweep", description=__doc__.splitlines()[0])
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
    # Call the imported module, not this __main__ copy, so runners and specs pickle as mjexplore.experiments.sweep.*.
    from mjexplore.experiments.sweep import main as _main

    sys.exit(_main())
