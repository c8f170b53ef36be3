"""Drive one robot to a goal in the physics world while it maps: the navigation stack end to end."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from mjexplore.errors import MjexploreError, PhysicsError
from mjexplore.mapping import OccupancyConfig, OccupancyMap, reachable_free_truth
from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus
from mjexplore.sim.physics import SimConfig, Simulation
from mjexplore.world.builder import World

CONTROL_PERIOD_S = 0.1


@dataclass(frozen=True)
class GotoResult:
    reached: bool
    reason: str
    """"reached", "unreachable", "stuck", "timeout" or "physics: ..."."""
    sim_time_s: float
    path_length_m: float
    """Distance the robot actually drove."""
    planned_length_m: float
    """Length of the first A* plan (on the initially unknown map)."""
    collisions: int
    plans: int
    wall_time_s: float

    def to_dict(self) -> dict:
        return asdict(self)


def check_goal(world: World, goal_xy) -> None:
    """Refuse goals off the map, in a wall, or cut off from the start, with a message that says which."""
    grid = world.grid
    x, y = float(goal_xy[0]), float(goal_xy[1])
    r, c = grid.world_to_cell(x, y)
    if not grid.in_bounds(r, c):
        w, h = grid.size_m
        ox, oy = grid.origin_xy_m
        raise MjexploreError(f"goal ({x:g}, {y:g}) is outside the map (x in [{ox:g}, {ox + w:g}], y in [{oy:g}, {oy + h:g}])")
    if grid.occupied[r, c]:
        raise MjexploreError(f"goal ({x:g}, {y:g}) is inside a wall (map cell row {r}, col {c})")
    start = np.array([world.start_poses[0][:2]])
    reach = reachable_free_truth(grid, start, resolution_m=grid.cell_size_m)
    if not reach[r, c]:
        raise MjexploreError(f"goal ({x:g}, {y:g}) is unreachable: no free path connects it to the start")


def goto(
    world: World,
    goal_xy,
    *,
    seed: int = 0,
    time_limit_s: float = 120.0,
    sim_config: SimConfig = SimConfig(),
    nav_config: NavigatorConfig = NavigatorConfig(),
    occupancy: OccupancyConfig = OccupancyConfig(),
) -> GotoResult:
    """Robot 0 maps with its LiDAR and drives to ``goal_xy`` along A* paths replanned on its growing map."""
    if world.n_robots < 1:
        raise MjexploreError("goto needs a world with a robot")
    check_goal(world, goal_xy)
    t0 = time.perf_counter()
    sim = Simulation(world, sim_config, seed=seed)
    occ = OccupancyMap.for_grid(world.grid, occupancy)
    for scan in sim.scans:
        occ.update(scan)
    nav = Navigator(world.robot_params, nav_config)
    nav.set_goal(goal_xy, occ, sim.estimated_poses()[0], sim.time_s)
    planned = nav.path.length_m if nav.path is not None else 0.0
    wheels = np.zeros((world.n_robots, 2))
    reason = "timeout"
    try:
        while sim.time_s < time_limit_s:
            out = nav.update(sim.estimated_poses()[0], occ, sim.time_s)
            if out.status is not NavStatus.DRIVING:
                reason = out.status.value
                break
            wheels[0] = out.wheels_radps
            for sweep in sim.step(wheels, CONTROL_PERIOD_S):
                occ.update(sweep[0])
    except PhysicsError as exc:
        reason = f"physics: {exc}"
    return GotoResult(
        reached=reason == "reached", reason=reason, sim_time_s=round(sim.time_s, 3),
        path_length_m=round(float(sim.distance_m[0]), 3), planned_length_m=round(planned, 3),
        collisions=int(sim.collisions[0]), plans=nav.plans, wall_time_s=round(time.perf_counter() - t0, 3),
    )
