"""`Navigator`: one robot's pursuit of one goal on its own map — plan with A*, follow, replan, give up.

Reused by every planner (classic or learned): a goal selector hands out goals, the navigator turns them
into wheel commands and reports when a goal is reached, unreachable or hopeless (stuck too often).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from mjexplore.mapping.occupancy import OccupancyMap
from mjexplore.navigation.control import ControllerConfig, Status, WaypointController
from mjexplore.planning import Costmap, CostmapConfig, Path, astar, costmap_of, with_discs
from mjexplore.planning.reach import snap_to_traversable
from mjexplore.world.robot import RobotParams


@dataclass(frozen=True)
class NavigatorConfig:
    """Replanning and give-up rules of goal pursuit."""

    replan_period_s: float = 2.0
    """Replan on the grown map this often (new walls, shortcuts through newly known space)."""
    max_stuck_replans: int = 3
    """Stuck this many times on one goal and the goal is given up (the selector blacklists it)."""
    snap_radius_m: float = 1.0
    """A start or goal inside the inflated zone is moved to the nearest traversable cell within this radius."""
    dither_radius_m: float = 2.0
    """See ``dither_time_s``."""
    dither_time_s: float = 40.0
    """A robot that drives towards one goal for ``dither_time_s`` without leaving a disc of ``dither_radius_m``
    is stuck too: it goes back and forth (between two plans, e.g. round a teammate standing in a door and
    through it once it is out of sight), far enough each time to look like progress to the controller.
    Measured on the kinematic backend: 1 of 60 missions of a map-planner pair ran into the time limit so."""
    jam_time_s: float = 2.0
    """A robot whose centre has stayed inside the walls' inflated zone for this long while it was told to
    drive forward (at ``jam_progress_m / jam_time_s`` or faster, and not held by the right-of-way rule) and
    moved less than ``jam_progress_m`` is jammed against a wall: friction at the contact turns it into the
    wall whatever it steers, and it creeps along at a few cm/s, just fast enough to pass the controller's and
    the dither test (200 s in a 1 m warehouse aisle). It backs off, turning towards its path, for
    ``unjam_s`` at ``unjam_speed_mps``; a jam counts as being stuck once (``max_stuck_replans``)."""
    jam_progress_m: float = 0.15
    unjam_s: float = 1.5
    unjam_speed_mps: float = 0.15
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        from mjexplore.validation import require_int, require_nonnegative, require_positive

        require_positive(self, "replan_period_s", "dither_radius_m", "dither_time_s", "jam_time_s", "jam_progress_m",
                         "unjam_s", "unjam_speed_mps")
        require_int(self, "max_stuck_replans", minimum=0)
        require_nonnegative(self, "snap_radius_m")


class NavStatus(enum.Enum):
    IDLE = "idle"
    DRIVING = "driving"
    REACHED = "reached"
    UNREACHABLE = "unreachable"
    """No path on the robot's current map."""
    STUCK = "stuck"
    """No progress after ``max_stuck_replans`` replans, or going back and forth (`NavigatorConfig.dither_time_s`)."""


@dataclass(frozen=True)
class NavOutput:
    wheels_radps: tuple[float, float]
    status: NavStatus


STOP = (0.0, 0.0)


class Navigator:
    """Goal pursuit state of one robot."""

    def __init__(self, robot: RobotParams, config: NavigatorConfig = NavigatorConfig()):
        self.robot = robot
        self.config = config
        self.controller = WaypointController(robot, config.controller)
        self.goal_xy: np.ndarray | None = None
        self.path: Path | None = None
        self.status = NavStatus.IDLE
        self.stuck_count = 0
        self.stuck_since_s = math.nan
        """When status is STUCK: since when the robot made no progress (or went back and forth)."""
        self.plans = 0
        self._last_plan_s = -np.inf
        self._costmap: Costmap | None = None
        self._walls: Costmap | None = None  # the last plan's costmap without teammates' discs
        self._roam_xy = np.zeros(2)  # where the robot last left a disc of dither_radius_m, and when
        self._roam_s = 0.0
        self._jam_xy = np.zeros(2)  # where the robot was when it began pushing inside the inflated zone, and when
        self._jam_s = math.nan
        self._unjam_until_s = -math.inf
        self.blockers_xy = np.zeros((0, 2))
        """Teammates standing still nearby, set by the caller before each update; planned around."""
        self.held = False
        """Set by the caller: the right-of-way rule overrode the last command (it waited for a teammate), so
        that standing still then is no jam."""

    def set_goal(self, goal_xy, occ: OccupancyMap, pose: np.ndarray, now_s: float) -> NavStatus:
        """Plan to ``goal_xy`` on the robot's map; start driving if a path exists."""
        self.goal_xy = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        self.stuck_count = 0
        self._roam_xy = np.asarray(pose[:2], dtype=np.float64).copy()
        self._roam_s = now_s
        self._jam_s, self._unjam_until_s = math.nan, -math.inf
        self.status = NavStatus.DRIVING
        return self._plan(occ, pose, now_s, new_goal=True)

    def cancel(self) -> None:
        self.goal_xy = None
        self.path = None
        self.controller.clear()
        self.status = NavStatus.IDLE

    def _plan(self, occ: OccupancyMap, pose: np.ndarray, now_s: float, new_goal: bool = False) -> NavStatus:
        self._last_plan_s = now_s
        self.plans += 1
        costmap = self._walls = costmap_of(occ, self.config.costmap)
        if len(self.blockers_xy):
            # A teammate standing still is a disc of twice the footprint radius for this robot's centre.
            costmap = with_discs(costmap, self.blockers_xy, 2 * self.config.costmap.robot_radius_m
                                 + self.config.costmap.inflation_margin_m)
        path = plan_path(costmap, pose[:2], self.goal_xy, self.config.snap_radius_m)
        if path is None:
            self.path = None
            self.controller.clear()
            self.status = NavStatus.UNREACHABLE
            return self.status
        self.path = path
        self._costmap = costmap
        # Follow the dense A* cells, not the line-of-sight waypoints: the cells carry the clearance cost
        # that keeps the robot off walls, which straightened segments would throw away at every corner.
        self.controller.set_path(self.followed_xy(), now_s, reset_progress=new_goal)
        self.status = NavStatus.DRIVING
        return self.status

    def followed_xy(self) -> np.ndarray:
        """(K, 2) world points the robot follows: the plan's dense cells after its own (the whole path when it is
        one cell)."""
        cells = self.path.cells
        xs, ys = self._costmap.frame.cell_to_world(cells[:, 0], cells[:, 1])
        dense = np.column_stack([np.atleast_1d(xs), np.atleast_1d(ys)])
        return dense[1:] if len(dense) > 1 else dense

    @property
    def costmap(self) -> Costmap | None:
        """The costmap of the latest plan (teammates standing nearby included as discs)."""
        return self._costmap

    def arrive(self) -> None:
        """The robot is at its goal (the event backend's timetable says so; `update` finds it on the others)."""
        if self.status is NavStatus.DRIVING:
            self.status = NavStatus.REACHED

    def replan_due(self, occ: OccupancyMap, now_s: float, periodic: bool = True) -> bool:
        """Whether `update` would replan now: the replan period is over (``periodic``) or a wall appeared on the
        path. The event backend asks at its events instead of every control tick."""
        if self.status is not NavStatus.DRIVING:
            return False
        return (periodic and now_s + 1e-9 >= self.next_replan_s()) or self._path_blocked(occ)

    def next_replan_s(self) -> float:
        """When the replan period of the latest plan is over."""
        return self._last_plan_s + self.config.replan_period_s

    def replan(self, occ: OccupancyMap, pose: np.ndarray, now_s: float) -> NavStatus:
        """Plan again to the current goal from ``pose`` (DRIVING, or UNREACHABLE when no path is left)."""
        return self._plan(occ, pose, now_s)

    def _path_blocked(self, occ: OccupancyMap) -> bool:
        """A wall appeared on the planned cells (read from log-odds there, without classifying the map)."""
        if self.path is None:
            return False
        return _any_above(occ.logodds, self.path.cells, np.float32(occ.config.occupied_above))  # numpy's float32 test

    def update(self, pose: np.ndarray, occ: OccupancyMap, now_s: float) -> NavOutput:
        """Wheel speeds for this control tick, replanning when due, blocked or stuck."""
        if self.status is not NavStatus.DRIVING:
            return NavOutput(STOP, self.status)
        if now_s < self._unjam_until_s:
            return NavOutput(self._unjam_wheels(pose), self.status)
        if now_s - self._last_plan_s >= self.config.replan_period_s or self._path_blocked(occ):
            if self._plan(occ, pose, now_s) is not NavStatus.DRIVING:
                return NavOutput(STOP, self.status)
        cmd = self.controller.command(pose, now_s, self._speed_scale(pose))
        if cmd.status is Status.REACHED:
            self.status = NavStatus.REACHED
            return NavOutput(STOP, self.status)
        if self._dithering(pose, now_s):
            self.status, self.stuck_since_s = NavStatus.STUCK, self._roam_s
            return NavOutput(STOP, self.status)
        if cmd.status is Status.STUCK:
            self.stuck_count += 1
            if self.stuck_count > self.config.max_stuck_replans:
                self.status, self.stuck_since_s = NavStatus.STUCK, self.controller.progress_time_s
                return NavOutput(STOP, self.status)
            if self._plan(occ, pose, now_s, new_goal=True) is not NavStatus.DRIVING:  # a fresh start
                return NavOutput(STOP, self.status)
            cmd = self.controller.command(pose, now_s, self._speed_scale(pose))
        if self._jammed(pose, now_s, cmd.linear_mps):
            self.stuck_count += 1
            if self.stuck_count > self.config.max_stuck_replans:
                self.status, self.stuck_since_s = NavStatus.STUCK, self._jam_s
                return NavOutput(STOP, self.status)
            self._unjam_until_s = now_s + self.config.unjam_s
            self._last_plan_s = -math.inf  # plan afresh from where the back-off ends
            self._jam_s = math.nan
            return NavOutput(self._unjam_wheels(pose), self.status)
        return NavOutput(cmd.wheels_radps, self.status)

    def _jammed(self, pose: np.ndarray, now_s: float, forward_mps: float) -> bool:
        """Whether the robot is jammed against a wall (`NavigatorConfig.jam_time_s`): the map's inflated zone,
        not the discs of teammates standing nearby (those it is planned around)."""
        cfg = self.config
        if self.held or forward_mps < cfg.jam_progress_m / cfg.jam_time_s or not self._near_wall(pose):
            self._jam_s = math.nan
            return False
        moved = math.hypot(pose[0] - self._jam_xy[0], pose[1] - self._jam_xy[1])
        if math.isnan(self._jam_s) or moved >= cfg.jam_progress_m:
            self._jam_xy[:] = pose[:2]
            self._jam_s = now_s
            return False
        return now_s - self._jam_s >= cfg.jam_time_s

    def _near_wall(self, pose: np.ndarray) -> bool:
        """Whether the robot's centre is in the inflated zone of the walls on its map (at the last plan)."""
        cm = self._walls
        if cm is None:
            return False
        rc = cm.frame.world_to_cell(float(pose[0]), float(pose[1]))
        return cm.frame.in_bounds(*rc) and not cm.traversable[rc]

    def _unjam_wheels(self, pose: np.ndarray) -> tuple[float, float]:
        """Reverse at ``unjam_speed_mps`` while turning the nose towards the path."""
        turn = self.controller.heading_error(pose) * self.config.controller.heading_gain
        turn = min(max(turn, -self.robot.max_turn_rate_radps), self.robot.max_turn_rate_radps)
        return self.robot.wheel_speeds(-self.config.unjam_speed_mps, turn)

    def _dithering(self, pose: np.ndarray, now_s: float) -> bool:
        """Whether the robot has not left a disc of ``dither_radius_m`` for ``dither_time_s`` (the disc moves
        with it whenever it does)."""
        cfg = self.config
        if math.hypot(pose[0] - self._roam_xy[0], pose[1] - self._roam_xy[1]) >= cfg.dither_radius_m:
            self._roam_xy[:] = pose[:2]
            self._roam_s = now_s
            return False
        return now_s - self._roam_s > cfg.dither_time_s

    def _speed_scale(self, pose: np.ndarray) -> float:
        """Slow down in the clearance band near walls: 1 in the open, 0.4 at the edge of the lethal zone."""
        cm = self._costmap
        if cm is None:
            return 1.0
        f = cm.frame
        return _speed_scale_at(cm.cost, float(f.origin_xy_m[0]), float(f.origin_xy_m[1]), float(f.cell_size_m),
                               float(pose[0]), float(pose[1]), max(self.config.costmap.clearance_cost_weight, 1e-9))


@njit(cache=True)
def _any_above(values, cells, threshold):  # pragma: no cover - compiled
    """Whether ``values`` exceeds ``threshold`` at any of the (K, 2) ``cells`` (every robot, every tick)."""
    for k in range(cells.shape[0]):
        if values[cells[k, 0], cells[k, 1]] > threshold:
            return True
    return False


@njit(cache=True)
def _speed_scale_at(cost, ox, oy, cell, x, y, weight):  # pragma: no cover - compiled
    """`Navigator._speed_scale` at world (x, y) of a costmap (cells as `GridMap.world_to_cell`)."""
    height, width = cost.shape
    row = height - 1 - int(np.floor((y - oy) / cell))
    col = int(np.floor((x - ox) / cell))
    if not (0 <= row < height and 0 <= col < width):
        return 1.0
    extra = np.float64(cost[row, col])
    if not np.isfinite(extra):
        return 0.4
    return 1.0 - 0.6 * min(extra / weight, 1.0)


def plan_path(costmap: Costmap, start_xy, goal_xy, snap_radius_m: float) -> Path | None:
    """A* between world points, snapping either end out of the inflated zone; None when impossible."""
    ends = [snap_to_traversable(costmap, xy, snap_radius_m) for xy in (start_xy, goal_xy)]
    if ends[0] is None or ends[1] is None:
        return None
    return astar(costmap, ends[0], ends[1])
