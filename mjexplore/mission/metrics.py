"""A mission's record: what `Exploration.metrics` returns, computed from the exploration's state.

Kept apart from the runner so that the runner only runs the mission; these functions read its state and
never change it.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np


def mission_metrics(exp) -> dict:
    """The mission's record (JSON-ready) of ``exp``, an `mjexplore.mission.runner.Exploration`.

    ``completed`` is true only when the team reached ``coverage_goal`` of the free area reachable from the
    starts; ``termination_reason`` says how it ended: "coverage", "no_frontiers" (no robot had a frontier
    left, below the goal), "frontiers_given_up" (frontiers remain, every robot gave up on them),
    "time_limit" (``time_limit_s``, the limit applied), "physics_error: ..." or "running". Free space the
    robots cannot reach (sealed off, or behind gaps narrower than a robot) is not in ``free_area_m2`` nor
    in ``coverage``: it is ``unreachable_free_m2``. ``idle_time_s`` and ``stuck_time_s`` (per robot) are
    defined in `mjexplore.mission.activity`; ``time_split_s`` is the runner's `Stopwatch` per stage.
    """
    wall = exp.watch.elapsed_s()
    sim, comm = exp.sim, exp.comm
    sim_t = sim.time_s
    completed = exp.termination_reason == "coverage"  # no frontier left below the goal is not completion
    return {
        "map": exp.world.grid.name,
        "robots": exp.world.n_robots,
        "planner": exp.selector.name,
        "seed": exp.seed,
        "completed": completed,
        "termination_reason": exp.termination_reason or "running",
        "coverage": exp.curve_cov[-1] if exp.curve_cov else 0.0,
        "sim_time_s": round(sim_t, 3),
        "time_to_coverage_s": {str(m): t for m, t in exp.time_to.items()},
        "distance_m": [round(float(d), 3) for d in sim.distance_m],
        "idle_time_s": [round(float(t), 3) for t in exp.activity.idle_s],
        "stuck_time_s": [round(float(t), 3) for t in exp.activity.stuck_s],
        "overlap": overlap_metrics(exp.seen_bits),
        "decisions": exp.decisions,
        "collisions": int(sim.collisions.sum()),
        "collisions_per_robot": sim.collisions.tolist(),
        "comm_messages": comm.messages,
        "comm_bytes": comm.bytes,
        "comm_attempts": comm.attempts,
        "comm_failures": comm.failures,
        "wall_time_s": round(wall, 3),
        "real_time_factor": round(sim_t / wall, 2) if wall > 0 else None,
        "time_split_s": {k: round(v, 4) for k, v in exp.watch.totals.items()},
        "time_limit_s": round(exp.time_limit_s, 3),
        "free_area_m2": round(exp.reachable_cells * exp.cell_area_m2, 3),
        "unreachable_free_m2": round(exp.unreachable_free_m2, 3),
        "explored_m2": exp.curve_area[-1] if exp.curve_area else 0.0,
        "curve": {"t_s": exp.curve_t, "coverage": exp.curve_cov, "explored_m2": exp.curve_area},
        "occupancy": {"mode": exp.config.occupancy.mode, "resolution_m": exp.frame.cell_size_m,
                      "map_cell_size_m": exp.world.grid.cell_size_m},
        "config": asdict(exp.config),
    }


def completion_or_limit_s(metrics: dict) -> float:
    """Simulated seconds to the coverage goal; a mission that did not complete counts as its time limit, so that a
    failure is never faster than a success (``metrics`` or a sweep's results row)."""
    return float(metrics["sim_time_s"] if metrics["completed"] else (metrics["time_limit_s"] or metrics["sim_time_s"]))


def overlap_metrics(seen_bits: np.ndarray) -> dict[str, float]:
    """Redundant scanning over an episode, by the two usual definitions.

    Args:
        seen_bits: (H, W) uint8, bit i set where robot i's own LiDAR observed the cell.

    Returns:
        ``sum_minus_one``: the sum over robots of the area each scanned, over the area scanned by anyone,
        minus one (0: no cell seen twice; n - 1: every robot saw everything). ``multi_seen``: the fraction
        of the scanned area that more than one robot scanned.
    """
    counts = np.unpackbits(np.asarray(seen_bits, dtype=np.uint8)[..., None], axis=-1).sum(axis=-1)
    union = np.count_nonzero(counts)
    if union == 0:
        return {"sum_minus_one": 0.0, "multi_seen": 0.0}
    return {"sum_minus_one": round(float(counts.sum()) / union - 1.0, 5),
            "multi_seen": round(float(np.count_nonzero(counts >= 2)) / union, 5)}
