"""A sweep's life through the CLI: killed (SIGTERM or SIGKILL) it leaves no worker running, one folder takes one
sweep at a time, and a sweep whose runs all failed says so in its exit status."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjexplore.app.cli import main as cli
from mjexplore.experiments.sweep import LOCK_FILE, RunSpec, folder_lock, load_results, run_sweep, SweepConfig
from test_sweep import fake_runner

TESTS_DIR = os.path.dirname(os.path.abspath(__file__))


def sleeping_runner(spec: RunSpec) -> dict:
    """A run that outlasts any test: its worker is alive until someone stops it."""
    time.sleep(600)
    raise AssertionError("a sleeping run was not stopped")


def failing_runner(spec: RunSpec) -> dict:
    if spec.seed == 0 or spec.planner == "random":
        raise RuntimeError(f"no luck with seed {spec.seed}")
    return fake_runner(spec)


# `mjexplore benchmark` with the runs replaced by sleeping_runner (the workers import it from this file).
SLEEPY_CLI = """
import sys
sys.path.insert(0, {tests_dir!r})
import mjexplore.experiments.sweep
from test_sweep_lifecycle import sleeping_runner
mjexplore.experiments.sweep.default_runner = sleeping_runner
from mjexplore.app.cli import main
sys.exit(main(sys.argv[1:]))
"""


def flags(out: Path, jobs: int = 2, planners=("nearest",)) -> list[str]:
    return ["--maps", "tiny/room5", "--planners", *planners, "--robots", "1", "--comm-success", "0.8", "--seeds", "2",
            "--jobs", str(jobs), "--time-limit", "100000", "--out", str(out), "--no-progress"]


def _stat(pid: int) -> list[str] | None:
    """Fields of /proc/PID/stat after the command name (state first), or None when the process is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text.rsplit(")", 1)[1].split()


def alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] not in ("Z", "X")  # a zombie has ended (its new parent may not reap it)


def workers_of(pid: int) -> list[int]:
    """Pool worker processes (multiprocessing spawn children) of ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _stat(int(entry.name))) is not None and int(stat[1]) == pid:
            try:
                if b"spawn_main" in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the workers through Linux's /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_sweep_leaves_no_worker_running_and_its_folder_free(tmp_path, sig, capsys):
    out = tmp_path / "sweep"
    # Files, not pipes: workers that outlive the sweep hold its stdout and stderr open.
    stdout_path, stderr_path = tmp_path / "stdout", tmp_path / "stderr"
    with open(stdout_path, "w") as stdout, open(stderr_path, "w") as stderr:
        proc = subprocess.Popen([sys.executable, "-c", SLEEPY_CLI.format(tests_dir=TESTS_DIR), "benchmark",
                                 *flags(out)], stdout=stdout, stderr=stderr)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
            workers = workers_of(proc.pid)
        assert len(workers) == 2, stderr_path.read_text() if proc.poll() is not None else "no workers started"
        # A second sweep into the same folder while this one runs is refused, naming the first one.
        assert cli(["benchmark", *flags(out, jobs=1)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{out} is in use by another sweep (pid {proc.pid})" in err
        os.kill(proc.pid, sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 5
    while any(alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [p for p in workers if alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"workers {left} outlived the sweep killed by {sig.name}"
    if sig == signal.SIGTERM:
        stderr = stderr_path.read_text()
        assert proc.returncode == 128 + signal.SIGTERM and stdout_path.read_text() == ""
        assert stderr.count("\n") == 1 and stderr.startswith("mjexplore: terminated (SIGTERM); finished runs are kept")
    assert load_results(out) == ([], 0)  # results.csv intact: its header, no torn line
    # The kernel dropped the dead sweep's lock: the folder takes a new sweep.
    cfg = SweepConfig(maps=("tiny/room5",), planners=("nearest",), robots=(1,), comm_success=(0.8,), seeds=2,
                      time_limit_s=100000.0, out_dir=out)
    assert run_sweep(cfg, fake_runner, progress=False).ran == 2


def test_a_folder_in_use_is_refused_in_one_line_and_free_again_after(tmp_path, capsys):
    out = tmp_path / "busy"
    with folder_lock(out):
        assert cli(["benchmark", *flags(out, jobs=1)]) == 2
        err = capsys.readouterr().err
        assert err == f"mjexplore: error: {out} is in use by another sweep (pid {os.getpid()}); wait for it to " \
                      "finish, stop it, or use another --out folder\n"
        assert not (out / "results.csv").exists()  # refused before touching anything
    assert (out / LOCK_FILE).read_text() == f"{os.getpid()}\n"
    with folder_lock(out):  # released when its holder is done
        pass


def test_a_sweep_whose_runs_all_fail_exits_1_and_a_partial_failure_says_how_many(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("mjexplore.experiments.sweep.default_runner", failing_runner)
    assert cli(["benchmark", *flags(tmp_path / "all", jobs=1, planners=("random",))]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["failed"] == 2
    assert captured.err == (f"mjexplore: error: all 2 runs failed (first: RuntimeError: no luck with seed 0); their "
                            f"error rows are in {tmp_path / 'all' / 'results.csv'}; --retry-errors runs them again\n")
    assert cli(["benchmark", *flags(tmp_path / "some", jobs=1)]) == 0
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith("mjexplore: warning: 1 of 2 runs failed (first: ")
    assert cli(["benchmark", *flags(tmp_path / "some", jobs=1)]) == 0  # nothing ran this time: nothing failed
    assert capsys.readouterr().err == ""
