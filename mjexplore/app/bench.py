"""Simulation throughput: steps/s and real-time factor with LiDAR on and off, in one run."""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from mjexplore.sim.physics import Simulation
from mjexplore.navigation.wander import wander_wheel_speeds
from mjexplore.world.builder import World

CONTROL_PERIOD_S = 0.1


def _threads() -> list[int]:
    """Ids of this process's threads (Linux affinity is per thread; new threads inherit their creator's)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def _set_affinity(cpus: set[int]) -> None:
    for tid in _threads():
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:
            pass  # a thread that ended meanwhile


@contextlib.contextmanager
def one_core():
    """Make "per core" figures true while inside: every thread of this process on one CPU (threads started
    meanwhile too), OpenCV without worker threads. Restores both on exit, so a caller that runs more
    afterwards (a test session, a sweep) is not left on one core."""
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_setaffinity") else None
    threads = cv2.getNumThreads()
    try:
        if affinity is not None:
            _set_affinity({min(affinity)})
        cv2.setNumThreads(1)
        yield
    finally:
        cv2.setNumThreads(threads)
        if affinity is not None:
            _set_affinity(affinity)


@dataclass(frozen=True)
class SimBenchResult:
    map: str
    robots: int
    beams: int
    lidar_rate_hz: float
    timestep_s: float
    sim_seconds: float
    wall_time_s: float
    steps_per_s: float
    real_time_factor: float
    """Physics + LiDAR at its rate + wander control, single thread, fastest of ``repeats`` runs."""
    bare_physics_wall_time_s: float
    bare_physics_real_time_factor: float
    """The same wheel commands replayed with LiDAR off."""
    lidar_share: float
    """Fraction of the LiDAR-on wall time not explained by bare physics."""
    ngeom: int
    n_wall_boxes: int
    collisions: int
    repeats: int = 1

    def to_dict(self) -> dict:
        return asdict(self)


def bench_sim(world: World, seconds: float = 20.0, seed: int = 0, repeats: int = 3) -> SimBenchResult:
    """Drive the world's robots with the wanderer for ``seconds``, then replay the commands without LiDAR.

    Each is timed ``repeats`` times from the same reset (the same seed drives the same run) and the fastest
    counts, as ``timeit`` does: on a shared machine the slower runs measure the neighbours.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    sim = Simulation(world, seed=seed)
    n_ctrl = max(1, int(round(seconds / CONTROL_PERIOD_S)))
    wall = bare = np.inf
    for _ in range(repeats):
        sim.reset()
        commands = []
        t0 = time.perf_counter()
        for _ in range(n_ctrl):
            cmd = wander_wheel_speeds(sim.scans, world.robot_params)
            commands.append(cmd)
            sim.step(cmd, CONTROL_PERIOD_S)
        wall = min(wall, time.perf_counter() - t0)
        sim_seconds = sim.time_s
        collisions = int(sim.collisions.sum())
    for _ in range(repeats):
        sim.reset()
        t0 = time.perf_counter()
        for cmd in commands:
            sim.step(cmd, CONTROL_PERIOD_S, lidar=False)
        bare = min(bare, time.perf_counter() - t0)
    steps = sim_seconds / world.model.opt.timestep
    return SimBenchResult(
        map=world.grid.name, robots=world.n_robots, beams=world.lidar.n_beams, lidar_rate_hz=world.lidar.rate_hz,
        timestep_s=float(world.model.opt.timestep), sim_seconds=round(sim_seconds, 3),
        wall_time_s=round(wall, 4), steps_per_s=round(steps / wall, 1),
        real_time_factor=round(sim_seconds / wall, 2), bare_physics_wall_time_s=round(bare, 4),
        bare_physics_real_time_factor=round(sim_seconds / bare, 2),
        lidar_share=round(max(0.0, 1 - bare / wall), 3), ngeom=int(world.model.ngeom),
        n_wall_boxes=int(world.wall_rects.shape[0]), collisions=collisions, repeats=repeats,
    )
