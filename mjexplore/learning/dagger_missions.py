"""DAgger's missions (collection, validation, the expert's own score), in this process or on worker processes.

Why: labelling is most of a DAgger run's time (an expert that simulates the mission ahead costs minutes per
episode), and every mission of an iteration is independent: seeded by its episode alone and acted by the
iteration's fixed weights. So they run side by side on ``workers`` processes, and a run's chunks, log and
checkpoints are the same whatever ``workers`` is; only its wall time changes.

``config`` below is the run's `mjexplore.learning.dagger.DaggerConfig` and ``nets`` its networks (not imported:
that module builds on this one).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np
import torch

from mjexplore.errors import MjexploreError
from mjexplore.learning.imitation_data import Decision
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.metrics import completion_or_limit_s
from mjexplore.mission.runner import Exploration, explore
from mjexplore.policies.registry import make_selector
from mjexplore.procpool import init_worker, terminate_pool
from mjexplore.world.builder import build_world

if TYPE_CHECKING:
    from mjexplore.decision.selectors.base import GoalSelector

Kind = Literal["collect", "networks", "expert"]
KINDS: tuple[str, ...] = get_args(Kind)


@dataclass(frozen=True)
class Mission:
    """One episode: ``collect`` (the expert labels; it drives with probability ``beta``, else the networks do),
    ``networks`` (the networks alone) or ``expert`` (the expert alone)."""

    kind: Kind
    map_spec: str
    seed: int
    episode: int = 0
    beta: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"mission kind {self.kind!r} is not one of {', '.join(KINDS)}")


@dataclass(frozen=True)
class Outcome:
    completion_s: float
    """Simulated completion time; the time limit where the mission did not complete."""
    completed: bool
    decisions: list[Decision] = field(default_factory=list)
    """The decisions a ``collect`` mission recorded."""


def run_episode(selector: GoalSelector, map_spec: str, config, seed: int) -> dict:
    world = build_world(resolve_map(map_spec), config.robots, seed=seed)
    return explore(Exploration(world, selector, config.explore, seed=seed))


def run_mission(config, nets, mission: Mission) -> Outcome:
    if mission.kind == "collect":
        selector = nets.collector(make_selector(config.expert), mission.beta, np.random.default_rng(mission.seed),
                                  mission.episode, mission.seed)
    elif mission.kind == "networks":
        selector = nets.acting()
    else:
        selector = make_selector(config.expert)
    metrics = run_episode(selector, mission.map_spec, config, mission.seed)
    return Outcome(completion_or_limit_s(metrics), bool(metrics["completed"]),
                   list(selector.decisions) if mission.kind == "collect" else [])


class MissionRunner:
    """Runs missions, in order, here (``workers`` 1) or on a pool of spawned worker processes kept for the run;
    ``make_networks(config)`` builds a worker's networks, into which each call's weights are loaded."""

    def __init__(self, config, workers: int, make_networks: Callable):
        self.config = config
        self.pool = None
        if workers > 1:
            # Spawned: the parent's threads and torch state stay out of the children. Each child takes the parent's
            # torch thread count, so that its networks compute exactly what the parent's would.
            self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_init_worker,
                                            initargs=(config, make_networks, torch.get_num_threads(), os.getpid()))

    def run(self, nets, missions: list[Mission]) -> list[Outcome]:
        if self.pool is None or len(missions) < 2:
            return [run_mission(self.config, nets, m) for m in missions]
        payload = None if nets is None else nets.payload()
        try:
            return list(self.pool.map(_run_remote, [payload] * len(missions), missions))
        except BrokenProcessPool:
            self.close()
            raise MjexploreError("a DAgger worker process died (crash or out of memory); the iteration's missions "
                                 "are lost, the run's checkpoints kept: resume with --resume, with --workers 1 "
                                 "to see which mission kills it") from None

    def close(self) -> None:
        if self.pool is not None:
            terminate_pool(self.pool)  # at once: a mission of a dear expert runs for minutes
            self.pool = None

    def __enter__(self) -> MissionRunner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_WORKER: tuple | None = None
"""(config, make_networks) of this worker process."""


def _init_worker(config, make_networks: Callable, torch_threads: int, parent_pid: int) -> None:
    global _WORKER
    init_worker(parent_pid)
    torch.set_num_threads(torch_threads)
    _WORKER = (config, make_networks)


def _run_remote(payload: dict | None, mission: Mission) -> Outcome:
    config, make_networks = _WORKER
    nets = None
    if payload is not None:
        nets = make_networks(config)
        nets.load(payload)
    return run_mission(config, nets, mission)
