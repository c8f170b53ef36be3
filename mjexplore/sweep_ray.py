"""The sweep's Ray backend: each run is one Ray task (1 CPU); rows are recorded by the driver as tasks finish.

Only the execution differs from the local backend: :func:`mjexplore.sweep.run_sweep` still expands the grid,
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

from mjexplore.errors import MjexploreError
from mjexplore.sweep import RunSpec, SweepConfig, _call, _init_worker, _one_line

MAX_RETRIES = 3
"""Times Ray runs a task again after its worker process died."""
RAY_MISSING = "the Ray backend needs ray: pip install 'mjexplore[ray]'"


def require_ray():
    """The ``ray`` module.

    Raises:
        MjexploreError: ray is not installed (the message says how to install it).
    """
    try:
        import ray
    except ImportError:
        raise MjexploreError(RAY_MISSING) from None
    return ray


def _task(runner: Callable[[RunSpec], dict], spec: RunSpec) -> tuple[dict | None, str | None]:
    _init_worker()
    return _call(runner, spec)


def connect(ray, address: str | None, num_cpus: int) -> bool:
    """Join the cluster at ``address`` or start a local Ray with ``num_cpus``; True when this call started it."""
    if ray.is_initialized():
        return False  # the caller's own Ray session (e.g. a notebook, or tests sharing one instance)
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"the Ray cluster at {address}" if address else "a local Ray"
        hint = "; start it with `ray start --head` on the head node" if address else ""
        raise MjexploreError(f"cannot reach {where}: {_one_line(str(exc))}{hint}") from None
    return True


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
                    result = None, _one_line(f"{type(exc).__name__}: {exc}")
                finished(spec, result)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
