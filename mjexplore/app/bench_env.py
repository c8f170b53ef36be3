"""``mjexplore bench env``: the team environment's decisions per second on each backend, side by side.

The same seeded episodes (seeds ``seed .. seed + episodes - 1``) run on every backend named, in one process
and on one core, with a classic planner choosing the actions through the environment (`expert_action`), so
that a decision costs what it costs in training (observation, mask, reward) less the network. Only the steps
are timed (a reset builds the world), after one untimed warm-up episode per backend (numba's caches, the
first world). Quote the ratios between backends of one run, not the absolute rates::

    mjexplore bench env room-64-64-8 --robots 3 --backends physics kinematic event --planner nearest \\
        --episodes 3 --seed 0
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from mjexplore.envs import TEAM_EXPLORE, EnvConfig, TeamExploreEnv
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_json
from mjexplore.sim import BACKENDS
from mjexplore.sim.kinematic import SCAN_MODES, KinematicConfig


@dataclasses.dataclass(frozen=True)
class BackendFigures:
    """One backend's totals over the episodes."""

    decisions: int
    decisions_per_s: float
    wall_time_s: float
    sim_time_s: float
    mean_completion_time_s: float
    """Mean simulated time to the coverage goal; an episode that ended otherwise (time limit, frontiers given
    up) counts as the time limit."""
    completed: int
    """Episodes that reached the coverage goal."""
    completion_time_s: list[float]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _episode(env: TeamExploreEnv, planner: str, seed: int) -> tuple[int, float]:
    """One episode from a reset with ``seed``: (decisions, wall seconds of its steps)."""
    from mjexplore.policies.expert import expert_action
    from mjexplore.policies.registry import make_selector

    selector = make_selector(planner)
    selector.reset(env.config.robots, np.random.default_rng(seed))
    env.reset(seed=seed)
    decisions, wall, done = 0, 0.0, False
    while not done:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(expert_action(env, selector))
        wall += time.perf_counter() - t0
        decisions += 1
        done = terminated or truncated
    return decisions, wall


def run_backend(config: EnvConfig, planner: str, episodes: int, seed: int) -> BackendFigures:
    """The episodes of ``config`` driven by ``planner`` (after an untimed warm-up episode)."""
    env = TeamExploreEnv(config)
    _episode(env, planner, seed + episodes)  # warm-up, on a seed of its own
    decisions, wall, sim, times, completed = 0, 0.0, 0.0, [], 0
    for k in range(episodes):
        d, w = _episode(env, planner, seed + k)
        decisions += d
        wall += w
        exp = env.exp
        sim += exp.sim.time_s
        done = exp.termination_reason == "coverage"
        times.append(round(exp.sim.time_s if done else exp.time_limit_s, 3))
        completed += done
    return BackendFigures(decisions=decisions, decisions_per_s=decisions / wall if wall > 0 else math.inf,
                          wall_time_s=wall, sim_time_s=sim, mean_completion_time_s=float(np.mean(times)),
                          completed=completed, completion_time_s=times)


def bench_env(map_spec: str, robots: int, backends: list[str], planner: str, episodes: int, seed: int,
              env: EnvConfig | None = None) -> dict:
    """Per backend `BackendFigures`, and the event backend's ratios to physics when both ran."""
    base = env if env is not None else EnvConfig()
    base = dataclasses.replace(base, maps=(map_spec,), robots=robots)
    out: dict = {"map": map_spec, "robots": robots, "planner": planner, "episodes": episodes, "seed": seed,
                 "kinematic_scan_mode": base.explore.kinematic.scan_mode,
                 "kinematic_scan_distance_m": base.explore.kinematic.scan_distance_m,
                 "event_scan_distance_m": base.explore.event.scan_distance_m, "backends": {}}
    for b in backends:
        out["backends"][b] = run_backend(dataclasses.replace(base, backend=b), planner, episodes, seed).to_dict()
    figs = out["backends"]
    if "event" in figs and "physics" in figs:
        ev, ph = figs["event"], figs["physics"]
        out["event_vs_physics_decisions_ratio"] = ev["decisions_per_s"] / ph["decisions_per_s"]
        out["event_vs_physics_completion_gap"] = (ev["mean_completion_time_s"] - ph["mean_completion_time_s"]) \
            / ph["mean_completion_time_s"]
    if "event" in figs and "kinematic" in figs:
        out["event_vs_kinematic_decisions_ratio"] = figs["event"]["decisions_per_s"] / figs["kinematic"]["decisions_per_s"]
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("map", help="map spec (bundled name, file, maze:SEED, rooms:SEED, hall:SEED)")
    p.add_argument("--robots", type=int, default=3, metavar="N")
    p.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=BACKENDS, metavar="B",
                   help=f"backends to run, in order ({', '.join(BACKENDS)})")
    p.add_argument("--planner", default="nearest", help="classic planner that chooses the actions")
    p.add_argument("--episodes", type=int, default=3, metavar="E")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first episode's seed")
    p.add_argument("--kinematic-scan-mode", default="distance", choices=SCAN_MODES,
                   help="the kinematic backend's scan mode (default: distance, as the training configs use it)")
    p.add_argument("--kinematic-scan-distance-m", type=float, default=0.25, metavar="M",
                   help="its scan spacing in distance mode (default: 0.25, as the training configs use it)")
    p.add_argument("--time-limit", type=float, default=900.0, metavar="S", help="simulated seconds per episode")
    p.add_argument("--full-comm", action=argparse.BooleanOptionalAction, default=True,
                   help="every pair always linked (the teacher's case; default)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.json", help="also write the JSON here")


def cmd_bench_env(ns: argparse.Namespace) -> int:
    from mjexplore.app.bench import one_core
    from mjexplore.policies.registry import LEARNED, make_selector

    if ns.robots < 1 or ns.episodes < 1:
        raise MjexploreError(f"--robots and --episodes must be at least 1, got {ns.robots}, {ns.episodes}")
    if ns.planner.split("=", 1)[0] in LEARNED:
        raise MjexploreError(f"--planner must be a classic planner, got {ns.planner!r}")
    try:
        selector = make_selector(ns.planner)  # parameterised forms too (infogain:1,2,2, adaptive:1.0)
    except MjexploreError as exc:
        raise MjexploreError(f"--planner: {exc}") from None
    if selector.needs_mission:
        raise MjexploreError(f"--planner must be a classic planner, got {ns.planner!r} (it simulates the mission "
                             "ahead: a DAgger expert)")
    if not (math.isfinite(ns.time_limit) and ns.time_limit > 0):
        raise MjexploreError(f"--time-limit must be a positive number of seconds, got {ns.time_limit}")
    try:
        kinematic = KinematicConfig(scan_mode=ns.kinematic_scan_mode, scan_distance_m=ns.kinematic_scan_distance_m)
    except ValueError as exc:
        raise MjexploreError(f"--kinematic-scan-distance-m: {exc}") from None
    explore = dataclasses.replace(TEAM_EXPLORE, time_limit_s=ns.time_limit, kinematic=kinematic,
                                  comm=dataclasses.replace(TEAM_EXPLORE.comm, full=ns.full_comm))
    env = EnvConfig(maps=(ns.map,), robots=ns.robots, explore=explore, max_decisions=1_000_000)
    with one_core():
        result = bench_env(ns.map, ns.robots, list(dict.fromkeys(ns.backends)), ns.planner, ns.episodes, ns.seed, env)
    print(json.dumps(result))
    if ns.out is not None:
        atomic_write_json(ns.out, result)
    return 0
