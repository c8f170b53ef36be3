"""The main job until the exploration runner exists: build a world, let the robots wander, render it."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjexplore.fileio import atomic_write_json, atomic_write_png
from mjexplore.viz.render import TopDownRenderer
from mjexplore.sim.physics import SimConfig, Simulation
from mjexplore.navigation.wander import wander_wheel_speeds
from mjexplore.world.builder import World

CONTROL_PERIOD_S = 0.1


@dataclass(frozen=True)
class DemoResult:
    picture: Path
    summary: Path
    sim_time_s: float
    distance_m: list[float]
    collisions: list[int]


def run_demo(world: World, seconds: float, out_dir: Path, seed: int = 0, sim_config: SimConfig = SimConfig(),
             size_px: int = 768) -> DemoResult:
    """Wander for ``seconds`` of simulated time; write ``world.png`` and ``summary.json`` into ``out_dir``."""
    sim = Simulation(world, sim_config, seed=seed)
    t0 = time.perf_counter()
    for _ in range(max(1, int(round(seconds / CONTROL_PERIOD_S)))):
        sim.step(wander_wheel_speeds(sim.scans, world.robot_params), CONTROL_PERIOD_S)
    wall = time.perf_counter() - t0
    with TopDownRenderer(world, size_px) as renderer:
        picture = atomic_write_png(out_dir / "world.png", renderer.render(sim.data))
    summary = world.summary() | {
        "seed": seed,
        "sim_time_s": round(sim.time_s, 3),
        "wall_time_s": round(wall, 3),
        "real_time_factor": round(sim.time_s / wall, 2),
        "final_poses": np.round(sim.true_poses(), 3).tolist(),
        "distance_m": np.round(sim.distance_m, 3).tolist(),
        "collisions": sim.collisions.tolist(),
    }
    path = atomic_write_json(out_dir / "summary.json", summary)
    return DemoResult(picture, path, sim.time_s, summary["distance_m"], summary["collisions"])
