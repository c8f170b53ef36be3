"""The sweep's Ray backend: each run is one Ray task (1 CPU); rows are recorded by the driver as tasks finish.

Only the execution differs from the local backend: :func:`mjexplore.experiments.sweep.run_sweep` still expands the grid,
resumes from ``results.csv`` and records every result through the same ``_Recorder`` (JSON first, then the
row, fsynced), on the machine that runs the sweep. Workers only compute metrics and send them back.

Failures:

- a run that raises is an error row, as locally (the exception is caught inside the task, so Ray does not
  retry it: a deterministic failure would fail again);
- a worker process that dies (crash, ``os._exit``, out of memory, a node lost) makes Ray run the task
  again, up to :data:`MAX_RETRIES` times; runs are deterministic in their seed, so the retry gives the
  row the first attempt would have. Past that the run becomes an error row (``error: WorkerCrashedError
  ...``) and ``--retry-errors`` runs it again later. The other runs go on either way;
- the driver killed: rows already written stay, and running the same command again resumes.

Every node of a cluster needs mjexplore (and its maps) installed at the same version as the driver.
"""

from __future__ import annotations

from collections.abc import Callable

from mjexplore.experiments.runs import RunSpec, SweepConfig, call_runner, one_line
from mjexplore.procpool import init_worker
from mjexplore.ray_cluster import connect, require_ray

MAX_RETRIES = 3
"""Times Ray runs a task again after its worker process died."""
def _task(runner: Callable[[RunSpec], dict], spec: RunSpec) -> tuple[dict | None, str | None]:
    init_worker()
    return call_runner(runner, spec)


def _connect(ray, config: SweepConfig) -> bool:
    return connect(ray, config.address, config.jobs)


def run_on_ray(config: SweepConfig, runner: Callable[[RunSpec], dict], todo: list[RunSpec],
               finished: Callable[[RunSpec, tuple[dict | None, str | None]], None]) -> None:
    """Run ``todo`` as Ray tasks, calling ``finished(spec, (metrics, error))`` in completion order.

    A local Ray gets ``config.jobs`` CPUs (one run each); on a cluster every free CPU takes a run.
    A Ray session already open in this process is used as it is and left open.
    """
    ray = require_ray()
    started = _connect(ray, config)
    remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_task)
    pending: dict = {}
    try:
        runner_ref = ray.put(runner)
        pending = {remote.remote(runner_ref, spec): spec for spec in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                spec = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:  # worker died past its retries, result not unpicklable...
                    result = None, one_line(f"{type(exc).__name__}: {exc}")
                finished(spec, result)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
