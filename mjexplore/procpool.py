"""Worker processes for the parallel parts (sweeps, DAgger's missions): set-up, and how to stop them.

Why one place: a worker must not oversubscribe the cores, must end when the process that started it ends (even by
SIGKILL), and a pool must stop at once on an error or Ctrl-C rather than wait for runs of minutes.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor


def init_worker(parent_pid: int | None = None) -> None:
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


def terminate_pool(executor: ProcessPoolExecutor) -> None:
    # Python 3.11 has no public way to stop workers mid-run (3.14 adds terminate_workers()). Take the processes
    # before shutdown(), which forgets them.
    processes = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5.0)
