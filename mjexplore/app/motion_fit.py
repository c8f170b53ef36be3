"""``mjexplore fit-motion``: fit the `MotionModel` to physics runs and store it (by default in the package).

A trial puts one robot at rest on a random traversable cell of a fully known map (the truth, so the path does
not change as the robot maps), gives its navigator a random goal, and drives it there in the physics world as
``mjexplore goto`` does. The planned path, the time at which the robot passed each of its vertices (its
projection on the path crossing the vertex) and the time the goal was reached are kept; least squares then
fits the model's `FITTED_FIELDS` to the total times and to prefix times along the paths, relative to the
total. Everything is seeded: one seed, one set of trials, one model file.

    mjexplore fit-motion --maps room-32-32-4 maze-32-32-2 --trials 100 --seed 0 --out motion_model.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numba import njit

from mjexplore.navigation.control import ControllerConfig
from mjexplore.errors import MjexploreError, PhysicsError
from mjexplore.fileio import atomic_write_json
from mjexplore.app.goto import CONTROL_PERIOD_S
from mjexplore.mapping import OccupancyConfig, OccupancyMap
from mjexplore.mapping.occupancy import free_truth
from mjexplore.maps.catalog import resolve_map
from mjexplore.maps.grid import GridMap
from mjexplore.sim.motion import FITTED_FIELDS, MODEL_FILE, MotionModel, speed_scales, timetable
from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus
from mjexplore.world.robot import RobotParams
from mjexplore.sim.physics import Simulation
from mjexplore.world.builder import build_world
from mjexplore.planning.costmap import costmap_of

DEFAULT_MAPS = ("room-32-32-4", "maze-32-32-2", "random-32-32-10", "rooms:1", "rooms:2")
"""Maps of the shipped fit: rooms with doors, corridors, scattered obstacles, procedural buildings. The held-out
checks use others (``maze:7``, ``room-64-64-8``, ``tiny/four_rooms``)."""
DEFAULT_TRIALS = 150
"""Trials per map of the shipped fit (2-3 minutes of one core)."""
MIN_PATH_M = 1.0
"""Shorter paths are drawn again: the goal would be reached almost where the robot stands."""
PREFIX_VERTICES = 8
"""Prefix times per trial in the least squares (vertices evenly spaced along the path)."""
PREFIX_MIN_S = 5.0
"""Prefix errors relative to their own time are reported for prefixes at least this long."""
_DRAWS = 200
"""Start-goal draws per trial before a map is declared too small."""
HEADING_RATE_STARTS = (0.5, 1.0, 2.5)
"""The least squares starts from each of these heading rates and keeps the best fit: the corner terms
(``heading_rate_per_s``, ``arc_s_per_rad2``) trade off, and turns in place switching on and off make the
objective rugged, with local minima a few per cent apart."""
_FIT_BOUNDS = {
    "cruise_speed_mps": (0.1, 3.0),
    "turn_rate_radps": (0.1, 10.0),
    "start_s": (0.0, 5.0),
    "heading_rate_per_s": (0.05, 20.0),
    "arc_s_per_rad2": (0.0, 5.0),
}


@dataclass(frozen=True)
class Trial:
    """One physics run along a fixed path.

    Attributes:
        map_name: the map it ran on.
        path_xy: (K, 2) float64 world metres, the navigator's dense A* cells, start to goal.
        speed_scale: (K,) float64 the navigator's clearance factor at each vertex (`speed_scales`).
        start_yaw_rad: heading at the start (the robot starts at rest on ``path_xy[0]``).
        vertex_time_s: (K,) float64 when the robot passed each vertex; NaN for those it never passed (within the
            goal tolerance of the end, or after a failure).
        total_s: when the navigator reported the goal reached (or gave up).
        reason: "reached", or how the run failed ("stuck", "unreachable", "timeout", "physics: ...").
    """

    map_name: str
    path_xy: np.ndarray
    speed_scale: np.ndarray
    start_yaw_rad: float
    vertex_time_s: np.ndarray
    total_s: float
    reason: str


def known_map(grid: GridMap, config: OccupancyConfig | None = None) -> OccupancyMap:
    """An occupancy map that knows the whole truth: free where `free_truth` is, occupied elsewhere."""
    config = config if config is not None else OccupancyConfig()
    empty = OccupancyMap.for_grid(grid, config)
    free = free_truth(grid, empty.frame)
    return OccupancyMap(empty.frame, config, np.where(free, config.l_min, config.l_max).astype(np.float32))


def run_trials(grid: GridMap, n: int, rng: np.random.Generator, label: str = "",
               nav_config: NavigatorConfig = NavigatorConfig(), robot: RobotParams = RobotParams()) -> list[Trial]:
    """``n`` trials on one map (``label`` names it in the trials) between random start-goal pairs, random start
    headings.

    Raises:
        MjexploreError: the map has no two connected traversable cells `MIN_PATH_M` apart.
    """
    label = label or grid.name
    world = build_world(grid, 1, seed=0, robot=robot)  # the start pose is set per trial
    occ = known_map(grid)
    costmap = costmap_of(occ, nav_config.costmap)
    cells = np.argwhere(costmap.traversable)
    sim = Simulation(world)
    cruise = min(nav_config.controller.cruise_speed_mps, robot.max_speed_mps)
    trials = []
    for _ in range(n):
        drawn = _draw(rng, cells, occ, sim, nav_config, robot)
        if drawn is None:
            raise MjexploreError(f"map {label}: found no two connected traversable cells {MIN_PATH_M:g} m apart "
                                 f"in {_DRAWS} draws; fit on a larger map")
        nav, yaw = drawn
        path = nav.path
        xs, ys = occ.frame.cell_to_world(path.cells[:, 0], path.cells[:, 1])
        path_xy = np.column_stack([xs, ys]).astype(np.float64)
        time_limit_s = 30.0 + 4.0 * path.length_m / cruise
        trace = [sim.true_poses()[0, :2].copy()]
        reason = "timeout"
        try:
            while sim.time_s < time_limit_s:
                out = nav.update(sim.true_poses()[0], occ, sim.time_s)
                if out.status is not NavStatus.DRIVING:
                    reason = out.status.value
                    break
                sim.step(np.array([out.wheels_radps]), CONTROL_PERIOD_S, lidar=False)
                trace.append(sim.true_poses()[0, :2].copy())
        except PhysicsError as exc:
            reason = f"physics: {exc}"
        trials.append(Trial(
            map_name=label, path_xy=path_xy,
            speed_scale=speed_scales(costmap, path.cells, nav_config.costmap.clearance_cost_weight),
            start_yaw_rad=yaw, vertex_time_s=pass_times(path_xy, np.array(trace), CONTROL_PERIOD_S),
            total_s=round(sim.time_s, 6), reason=reason))
    return trials


def _draw(rng: np.random.Generator, cells: np.ndarray, occ: OccupancyMap, sim: Simulation,
          nav_config: NavigatorConfig, robot: RobotParams) -> tuple[Navigator, float] | None:
    """A robot reset at rest on a random cell of ``cells`` (traversable (row, col)) with a random heading, and its
    navigator holding a path of at least `MIN_PATH_M` to another; None after `_DRAWS` draws without one."""
    for _ in range(_DRAWS if len(cells) else 0):
        start, goal = np.column_stack(occ.frame.cell_to_world(*cells[rng.integers(len(cells), size=2)].T))
        yaw = float(rng.uniform(-math.pi, math.pi))
        sim.reset(poses=[(float(start[0]), float(start[1]), yaw)])
        nav = Navigator(robot, nav_config)
        nav.set_goal(goal, occ, sim.true_poses()[0], sim.time_s)
        if nav.path is not None and nav.path.length_m >= MIN_PATH_M:
            return nav, yaw
    return None


def pass_times(path_xy: np.ndarray, trace_xy: np.ndarray, period_s: float) -> np.ndarray:
    """When a robot sampled at ``trace_xy`` ((T, 2), every ``period_s`` from 0) passed each vertex of ``path_xy``.

    The robot's progress is its projection on the path (searched within 1.5 m past the previous one, so a path
    that doubles back is not skipped ahead), never decreasing; a vertex is passed when the progress reaches its
    arc length, interpolated between samples. (K,) float64, NaN for vertices never reached.
    """
    pts = np.ascontiguousarray(path_xy, dtype=np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    progress = _progress(pts, arc, np.ascontiguousarray(trace_xy, dtype=np.float64), 1.5)
    times = np.arange(len(progress)) * period_s
    out = np.full(len(pts), np.nan)
    idx = np.searchsorted(progress, arc - 1e-9)  # first sample at or past each vertex
    for k in np.flatnonzero(idx < len(progress)):
        i = idx[k]
        if i == 0:
            out[k] = 0.0
            continue
        p0, p1 = progress[i - 1], progress[i]
        out[k] = times[i - 1] + period_s * (arc[k] - p0) / max(p1 - p0, 1e-12)
    return out


@njit(cache=True)
def _progress(pts, arc, trace, window_m):  # pragma: no cover - compiled
    """Non-decreasing path length of the robot's projection at each sample of ``trace`` (see `pass_times`)."""
    k_n = pts.shape[0]
    out = np.zeros(trace.shape[0])
    if k_n < 2:
        return out
    done = 0.0
    seg = 0
    for t in range(trace.shape[0]):
        x, y = trace[t, 0], trace[t, 1]
        best, best_s = np.inf, done
        k = seg
        while k < k_n - 1 and arc[k] <= arc[seg] + window_m:
            ax, ay = pts[k, 0], pts[k, 1]
            bx, by = pts[k + 1, 0] - ax, pts[k + 1, 1] - ay
            length2 = bx * bx + by * by
            u = ((x - ax) * bx + (y - ay) * by) / length2 if length2 > 0 else 0.0
            u = min(max(u, 0.0), 1.0)
            d = (x - ax - u * bx) ** 2 + (y - ay - u * by) ** 2
            if d < best:
                best, best_s = d, arc[k] + u * (arc[k + 1] - arc[k])
            k += 1
        done = max(done, best_s)
        out[t] = done
        while seg < k_n - 2 and arc[seg + 1] <= done:
            seg += 1
    return out


def _observed(trial: Trial, model: MotionModel) -> np.ndarray:
    """Indices of up to `PREFIX_VERTICES` vertices, evenly spaced, that the robot passed before the goal."""
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(trial.path_xy, axis=0).T))])
    ok = np.flatnonzero(np.isfinite(trial.vertex_time_s) & (arc < arc[-1] - model.goal_tolerance_m))
    ok = ok[ok > 0]
    if len(ok) == 0:
        return ok
    return np.unique(ok[np.linspace(0, len(ok) - 1, min(PREFIX_VERTICES, len(ok))).round().astype(int)])


def _predict(trials: Sequence[Trial], model: MotionModel) -> list:
    return [timetable(t.path_xy, t.start_yaw_rad, model, t.speed_scale) for t in trials]


def fit(trials: Sequence[Trial], initial: MotionModel) -> MotionModel:
    """`initial` with `FITTED_FIELDS` set by least squares on the reached trials: each trial's total time and
    its prefix times (`PREFIX_VERTICES`), all relative to its total time, the prefixes weighted to count as
    much as the total together."""
    from scipy.optimize import least_squares

    reached = [t for t in trials if t.reason == "reached"]
    if not reached:
        raise MjexploreError("no trial reached its goal: nothing to fit")
    picks = [_observed(t, initial) for t in reached]
    observed = [t.vertex_time_s[p] for t, p in zip(reached, picks)]
    totals = np.array([t.total_s for t in reached])
    weights = [1.0 / (t.total_s * np.sqrt(max(len(p), 1))) for t, p in zip(reached, picks)]

    def residuals(x: np.ndarray) -> np.ndarray:
        model = dataclasses.replace(initial, **dict(zip(FITTED_FIELDS, map(float, x))))
        tables = _predict(reached, model)
        parts = [(table.vertex_time_s[p] - obs) * w for table, p, obs, w in zip(tables, picks, observed, weights)]
        parts.append(np.array([table.total_s for table in tables]) / totals - 1.0)
        return np.concatenate(parts)

    lo, hi = zip(*(_FIT_BOUNDS[name] for name in FITTED_FIELDS))
    best = None
    for rate in HEADING_RATE_STARTS:
        x0 = np.clip([rate if name == "heading_rate_per_s" else getattr(initial, name) for name in FITTED_FIELDS],
                     lo, hi)
        result = least_squares(residuals, x0, bounds=(lo, hi), diff_step=1e-3, x_scale="jac")
        if best is None or result.cost < best.cost:
            best = result
    return dataclasses.replace(initial, **{name: round(float(v), 6) for name, v in zip(FITTED_FIELDS, best.x)})


def errors(trials: Sequence[Trial], model: MotionModel) -> dict:
    """How well ``model`` predicts the reached trials: relative errors of total times (signed: predicted minus
    physics, over physics) and of prefix times (`PREFIX_VERTICES` a trial, those of at least `PREFIX_MIN_S`)."""
    reached = [t for t in trials if t.reason == "reached"]
    if not reached:
        return {"n_trials": 0}
    tables = _predict(reached, model)
    rel = np.array([table.total_s / t.total_s - 1.0 for table, t in zip(tables, reached)])
    prefix_s, prefix_rel = [], []
    for table, t in zip(tables, reached):
        pick = _observed(t, model)
        obs = t.vertex_time_s[pick]
        prefix_s.append(table.vertex_time_s[pick] - obs)
        long = obs >= PREFIX_MIN_S
        prefix_rel.append(table.vertex_time_s[pick][long] / obs[long] - 1.0)
    prefix_s, prefix_rel = np.concatenate(prefix_s), np.concatenate(prefix_rel)
    return {
        "n_trials": len(reached),
        "mean_total_s": round(float(np.mean([t.total_s for t in reached])), 3),
        "mean_rel_error": round(float(rel.mean()), 5),
        "rms_rel_error": round(float(np.sqrt(np.mean(rel**2))), 5),
        "max_abs_rel_error": round(float(np.abs(rel).max()), 5),
        "prefix_rms_error_s": round(float(np.sqrt(np.mean(prefix_s**2))), 4) if len(prefix_s) else None,
        "prefix_rms_rel_error": round(float(np.sqrt(np.mean(prefix_rel**2))), 5) if len(prefix_rel) else None,
    }


def collect(maps: Sequence[str], trials_per_map: int, seed: int) -> list[Trial]:
    """`run_trials` on each map (all resolved first, so a bad name fails at once), each with its own generator
    spawned from ``seed``."""
    grids = [resolve_map(name) for name in maps]
    streams = np.random.SeedSequence(seed).spawn(len(maps))
    return [t for name, grid, ss in zip(maps, grids, streams)
            for t in run_trials(grid, trials_per_map, np.random.default_rng(ss), label=name)]


def fit_motion(maps: Sequence[str], trials_per_map: int, seed: int, out: Path) -> dict:
    """Run the trials, fit, write the model file atomically; the summary that ``mjexplore fit-motion`` prints."""
    t0 = time.perf_counter()
    trials = collect(maps, trials_per_map, seed)
    controller = ControllerConfig()
    initial = MotionModel(
        cruise_speed_mps=min(controller.cruise_speed_mps, RobotParams().max_speed_mps),
        turn_rate_radps=RobotParams().max_turn_rate_radps, heading_rate_per_s=controller.heading_gain,
        lookahead_m=controller.lookahead_m, turn_in_place_rad=controller.turn_in_place_rad,
        goal_tolerance_m=controller.goal_tolerance_m, slow_down_m=controller.slow_down_m)
    model = fit(trials, initial)
    failed = [t for t in trials if t.reason != "reached"]
    stats = errors(trials, model)
    doc = {
        "model": model.to_dict(),
        "fit": {
            "command": "mjexplore fit-motion --maps " + " ".join(maps) + f" --trials {trials_per_map} --seed {seed}",
            "maps": list(maps), "trials_per_map": trials_per_map, "seed": seed,
            "failed_trials": len(failed), "failure_reasons": sorted({t.reason for t in failed}),
            **stats,
            "per_map": {name: errors([t for t in trials if t.map_name == name], model) for name in maps},
            "fitted_fields": list(FITTED_FIELDS),
            "mujoco": mujoco.__version__,
            "robot": dataclasses.asdict(RobotParams()),
            "controller": dataclasses.asdict(controller),
        },
    }
    atomic_write_json(out, doc)
    return {"out": str(out), **{k: stats.get(k) for k in ("n_trials", "mean_rel_error", "rms_rel_error",
                                                          "prefix_rms_rel_error")},
            "failed_trials": len(failed), **{name: getattr(model, name) for name in FITTED_FIELDS},
            "wall_time_s": round(time.perf_counter() - t0, 1)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--maps", nargs="+", default=list(DEFAULT_MAPS), metavar="MAP",
                        help=f"maps to drive on (default: {' '.join(DEFAULT_MAPS)})")
    parser.add_argument("--trials", type=int, default=DEFAULT_TRIALS, metavar="N",
                        help=f"physics runs per map (default: {DEFAULT_TRIALS})")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start-goal draws (default: 0)")
    parser.add_argument("--out", type=Path, default=MODEL_FILE, metavar="PATH",
                        help="model file to write (default: the package's motion_model.json)")


def cmd_fit_motion(ns: argparse.Namespace) -> int:
    from mjexplore.validation import integer

    integer(ns.trials, "--trials", minimum=1)
    print(json.dumps(fit_motion(ns.maps, ns.trials, ns.seed, ns.out)))
    return 0
