"""Team exploration in the physics world: robots map, talk when links allow, and get frontier goals.

`Exploration` is the orchestrator: it wires Simulation -> per-robot OccupancyMap -> comm exchanges ->
goal selector -> Navigator and holds no mapping, planning or frontier logic itself. It advances from
decision to decision (`run_until_decision`), which is also what the RL environment steps on.

Decision rule (paper 3.3.3): when any robot reaches its goal, or its goal becomes unreachable, hopeless
(stuck) or explored (no frontier left near it), every robot is given a goal again, in index order. Each
robot decides from what it knows: its own map (its scans plus what teammates sent), teammates' last
known positions and goals. A robot's new goal is announced at once to the teammates it is linked to in
the latest exchange round (all of them with full communication), so later robots avoid it. A robot whose
every reachable frontier is a teammate's goal shares one rather than stand (`all_reachable_claimed`); a
robot keeps its position only when it knows no frontier it can reach, and idle robots re-decide every
``idle_redecide_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numba import njit

from mjexplore.decision.candidates import drop_blacklisted
from mjexplore.decision.selectors.base import Goal, GoalSelector, MapRules, RobotView
from mjexplore.errors import PhysicsError
from mjexplore.mapping import (
    OccupancyConfig,
    OccupancyMap,
    coverage,
    exchange_maps,
    merge,
    reachable_free_truth,
    union_team_free,
)
from mjexplore.mapping.frontiers import GAIN_RAYS, find_frontiers, frontier_mask, frontier_near
from mjexplore.mapping.cells import FREE, OCCUPIED
from mjexplore.mapping.occupancy import free_truth
from mjexplore.mission.activity import ActivityClock
from mjexplore.mission.comm import CommConfig, CommModel, CommRound
from mjexplore.mission.events import EventLoop
from mjexplore.mission.metrics import mission_metrics
from mjexplore.mission.stopwatch import Stopwatch
from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus
from mjexplore.navigation.traffic import TrafficConfig, blockers, right_of_way
from mjexplore.planning import CostmapConfig, build_costmap, coarsen, costmap_of, first_unbeaten, path_costs_to
from mjexplore.planning.reach import reachable_from, reachable_from_any, snap_to_traversable
from mjexplore.sim import check_backend
from mjexplore.sim.event import EventConfig, EventSimulation
from mjexplore.sim.kinematic import KinematicConfig, KinematicSimulation
from mjexplore.sim.physics import SimConfig, Simulation
from mjexplore.world.builder import World

COVERAGE_MARKS = (0.8, 0.9, 0.95, 0.99)
COARSE_FACTOR = 2
"""Frontiers are ranked by path costs (the robot's own and its teammates') on a map this many times coarser."""
POSE_BYTES = 3 * 8
GOAL_BYTES = 2 * 8
TIME_LIMIT_FLOOR_S = 900.0
"""`auto_time_limit_s` never gives less: what small maps have always had."""
TIME_LIMIT_S_PER_M2 = 2.0
"""`auto_time_limit_s`'s seconds per m² of reachable free area for one robot, divided by the square root of the
team size (see there)."""


@dataclass(frozen=True)
class ExploreConfig:
    """One exploration mission; each component gets its own config."""

    time_limit_s: float | None = None
    """Simulated seconds at most; None: `auto_time_limit_s` of the map's reachable free area and the team size,
    so that a slow but healthy mission on a large map is not cut off (the limit applied is in the metrics)."""
    coverage_goal: float = 0.99
    """Done when the team knows this fraction of the free area reachable from the start; the only way a
    mission is ``completed``."""
    control_period_s: float = 0.1
    goal_check_period_s: float = 0.5
    """How often goals are checked for having been explored meanwhile."""
    idle_redecide_s: float = 5.0
    stuck_after_s: float = 3.0
    """A robot with a goal that has not moved the controller's ``stuck_progress_m`` for this long counts as
    stuck in the metrics (``stuck_time_s``, see `mjexplore.mission.activity`); shorter stops are turns and waits."""
    goal_explored_radius_m: float = 1.0
    """A goal with no frontier cell within this radius has been explored: re-decide."""
    blacklist_radius_m: float = 1.0
    """Frontiers this close to a goal a robot gave up on are not offered to it again."""
    frontier_min_size_cells: int = 4
    curve_period_s: float = 1.0
    trail_period_s: float = 0.5
    comm: CommConfig = field(default_factory=CommConfig)
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    backend: str = "physics"
    """"physics" (MuJoCo dynamics, the reference), "kinematic" (poses set along commanded arcs) or "event" (robots
    on motion-model timetables, nothing ticks); the last two are speed levers for training."""
    kinematic: KinematicConfig = field(default_factory=KinematicConfig)
    """Options of the kinematic backend (its scan mode above all); unused by the others."""
    event: EventConfig = field(default_factory=EventConfig)
    """Options of the event backend (scan spacing, periodic replans, motion model); unused by the others."""

    def __post_init__(self) -> None:
        check_backend("ExploreConfig.backend", self.backend)
        if (self.time_limit_s is not None and not (math.isfinite(self.time_limit_s) and self.time_limit_s > 0)) \
                or not 0 < self.coverage_goal <= 1:
            raise ValueError(f"invalid ExploreConfig time limit / coverage goal: {self.time_limit_s}, {self.coverage_goal}")
        if not (math.isfinite(self.stuck_after_s) and self.stuck_after_s > 0):
            raise ValueError(f"ExploreConfig.stuck_after_s must be a positive number of seconds, "
                             f"got {self.stuck_after_s}")
        from mjexplore.validation import require_int, require_nonnegative, require_positive

        require_positive(self, "control_period_s", "goal_check_period_s", "idle_redecide_s", "curve_period_s",
                         "trail_period_s")
        require_nonnegative(self, "goal_explored_radius_m", "blacklist_radius_m")
        require_int(self, "frontier_min_size_cells", minimum=1)


@dataclass(frozen=True)
class StepReport:
    """What happened between two decisions (the RL environment's reward terms are built from it).

    Attributes:
        duration_s: simulated time of the step.
        distance_m: (N,) distance each robot drove.
        new_area_m2: area unknown to the team before the step and scanned by some robot during it.
        scanned: (N, H, W) bool, cells each robot's own LiDAR observed during the step.
        triggers: why the step ended, e.g. ["r0:reached", "r2:explored"], or ["done"].
        new_free_m2: the part of ``new_area_m2`` that the team's merged map holds free after the step, within
            the free area reachable from the start (what coverage counts).
        new_overlap_m2: sum over robot pairs of that new free area that both scanned (seen twice for nothing).
        new_free_m2_by_robot: (N,) each robot's share of ``new_free_m2``: a cell scanned by k robots counts 1/k
            to each (the shares sum to ``new_free_m2``).
    """

    duration_s: float
    distance_m: np.ndarray
    new_area_m2: float
    scanned: np.ndarray
    triggers: list[str]
    new_free_m2: float = 0.0
    new_overlap_m2: float = 0.0
    new_free_m2_by_robot: np.ndarray | None = None


class Exploration:
    """State of one exploration episode."""

    def __init__(self, world: World, selector: GoalSelector, config: ExploreConfig = ExploreConfig(), seed: int = 0):
        self.world = world
        self.selector = selector
        self.config = config
        self.seed = seed
        self.reset()

    # ----------------------------------------------------------------------------------------- setup
    def reset(self) -> None:
        w, cfg = self.world, self.config
        n = w.n_robots
        seeds = np.random.SeedSequence(self.seed).spawn(3)
        self.sim = make_simulation(w, cfg, seed=int(seeds[0].generate_state(1)[0]))
        self.comm = CommModel(n, cfg.comm, np.random.default_rng(seeds[1]))
        self.rng = np.random.default_rng(seeds[2])
        self.selector.reset(n, self.rng)
        self.maps = [OccupancyMap.for_grid(w.grid, cfg.occupancy) for _ in range(n)]
        self.frame = self.maps[0].frame
        self.navigators = [Navigator(w.robot_params, cfg.navigator) for _ in range(n)]
        self.rules = MapRules(cfg.navigator.costmap, cfg.navigator.snap_radius_m, cfg.frontier_min_size_cells,
                              cfg.blacklist_radius_m)
        """How the views' choices are made, for selectors that make their own."""
        self.goals: list[Goal | None] = [None] * n
        self.blacklist: list[list[np.ndarray]] = [[] for _ in range(n)]
        # known[i, j]: what robot i last heard of robot j (its own row is always current).
        self.known_xy = np.full((n, n, 2), np.nan)
        self.known_goal = np.full((n, n, 2), np.nan)
        start_xy = np.array([p[:2] for p in w.start_poses]).reshape(n, 2)
        self.reachable = reachable_free_truth(w.grid, start_xy, self.frame.cell_size_m)  # mode "map" picks it
        self.reachable = within_drive(self.reachable, self.frame, start_xy, cfg.navigator.costmap,
                                      cfg.navigator.snap_radius_m)
        self.reachable_cells = int(self.reachable.sum())
        self.cell_area_m2 = self.frame.cell_size_m**2
        free = free_truth(w.grid, self.frame)
        if self.selector.privileged:
            self.selector.bind_truth(free)
            self.selector.bind_exploration(self)
        free_cells = int(free.sum())
        self.unreachable_free_m2 = (free_cells - self.reachable_cells) * self.cell_area_m2
        self.time_limit_s = (cfg.time_limit_s if cfg.time_limit_s is not None
                             else auto_time_limit_s(self.reachable_cells * self.cell_area_m2, n))
        """The limit this mission runs under (the config's, or the automatic one)."""
        self.activity = ActivityClock(n, cfg.navigator.controller.stuck_progress_m, cfg.stuck_after_s)
        shape = self.frame.shape
        self.seen_bits = np.zeros(shape, dtype=np.uint8)
        self.step_scanned = np.zeros((n, *shape), dtype=bool)
        self.decisions = 0
        self.done = False
        self.termination_reason = ""
        self.time_to: dict[float, float | None] = {m: None for m in COVERAGE_MARKS}
        self.curve_t: list[float] = []
        self.curve_cov: list[float] = []
        self.curve_area: list[float] = []
        self.trails: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self.watch = Stopwatch(("physics", "lidar", "mapping", "comm", "frontiers", "planning", "control"))
        """Wall seconds per stage: physics (or the kinematic backend's motion), LiDAR (posing the rings, culling,
        MuJoCo's rangefinders, scans), mapping, comm, frontiers, planning (views and selectors, first plans),
        control (navigators, replans, right of way)."""
        self._sim_watch = self.watch.split("physics", "lidar", self._lidar_wall_s)  # a bound method: a copy's own
        self._next_goal_check = 0.0
        self._next_curve = 0.0
        self._next_trail = 0.0
        self._idle_since = np.zeros(n)
        self._ever_free = np.zeros(shape, dtype=bool)
        self._ever_counts = (0, 0)  # cells of _ever_free: reachable ones, all
        self._seen_since_sample: list[np.ndarray] = []  # cells the sweeps observed since the last coverage sample
        self.tick_hooks: list = getattr(self, "tick_hooks", [])
        """Called after every advance (each control tick; each event on the event backend, where a hook's
        ``next_s`` attribute, if it has one, is an event too)."""
        self._events = EventLoop(self) if cfg.backend == "event" else None
        self.integrate(self.sim.scans)
        self._exchange()
        self._sample_curve(force=True)
        self.needs_decision = True
        self._triggers: list[str] = ["start"]

    def _lidar_wall_s(self) -> float:
        return self.sim.lidar_wall_s

    # ------------------------------------------------------------------------------------- knowledge
    def team_map(self) -> OccupancyMap:
        """What the team knows together (every robot's map merged): the global, communication-free view."""
        return merge(self.maps)

    def coverage(self) -> float:
        return coverage(self.team_map().free, self.reachable)

    def integrate(self, scans) -> None:
        """Each robot's entry of a sweep into its map (None: it did not scan), noted as seen this step."""
        with self.watch("mapping"):
            for i, scan in enumerate(scans):
                if scan is None:  # the kinematic backend's distance-triggered LiDAR: this robot did not scan
                    continue
                cells = self.maps[i].update_cells(scan)
                self._seen_since_sample.append(cells)
                _note_seen(cells, self.step_scanned[i].reshape(-1), self.seen_bits.reshape(-1), np.uint8(1 << i))

    def _exchange(self) -> CommRound:
        """One comm round: linked robots swap maps (as they were before the round), poses and goals."""
        with self.watch("comm"):
            poses = self.sim.estimated_poses()
            rnd = self.comm.round(self.sim.time_s, poses[:, :2])
            n = self.world.n_robots
            for i in range(n):
                self.known_xy[i, i] = poses[i, :2]
            pairs = rnd.pairs()
            if pairs:
                partners: list[list[int]] = [[] for _ in range(n)]
                for i, j in pairs:
                    for a, b in ((i, j), (j, i)):
                        partners[a].append(b)
                        self.known_xy[a, b] = poses[b, :2]
                        self.known_goal[a, b] = self._goal_xy(b)
                exchange_maps(self.maps, partners)
                map_bytes = self.maps[0].nbytes
                self.comm.count(2 * len(pairs), 2 * len(pairs) * (map_bytes + POSE_BYTES + GOAL_BYTES))
        return rnd

    def _goal_xy(self, j: int) -> np.ndarray:
        g = self.goals[j]
        return np.array(g.xy) if g is not None else np.full(2, np.nan)

    def _announce(self, i: int) -> None:
        """Robot i's new goal reaches the teammates it is linked to now."""
        rnd = self.comm.last_round
        n = self.world.n_robots
        linked = np.ones(n, dtype=bool) if self.config.comm.full else (
            rnd.links[i] if rnd is not None else np.zeros(n, dtype=bool))
        for j in np.flatnonzero(linked):
            self.known_goal[j, i] = self._goal_xy(i)

    def tell_everyone(self, i: int, goal: Goal | None) -> None:
        """Every robot hears robot i's goal (or that it has none) at once, whatever the links: how a decider that
        plans the team's goals one robot after another lets the later robots see the earlier ones'."""
        self.known_goal[:, i] = goal.xy if goal is not None else np.nan

    # -------------------------------------------------------------------------------------- decision
    def view(self, i: int, ignore_claims: bool = False, selector: GoalSelector | None = None) -> RobotView:
        """What robot i knows now, with its reachable frontiers and their path costs, as ``selector`` (default: the
        exploration's own) needs it: information gains for a selector that uses them, its claim radius."""
        selector = selector if selector is not None else self.selector
        with self.watch("planning"):
            occ = self.maps[i]
            classes = occ.classes()
            costmap = costmap_of(occ, self.config.navigator.costmap)
            pose = self.sim.estimated_poses()[i]
            start = snap_to_traversable(costmap, pose[:2], self.config.navigator.snap_radius_m)
            reachable = reachable_from(costmap, start)
        with self.watch("frontiers"):
            frontiers = find_frontiers(classes, self.frame, self.config.frontier_min_size_cells,
                                       reachable=reachable, max_range_m=self.world.lidar.max_range_m,
                                       n_rays=GAIN_RAYS if selector.uses_info_gain else 0)
            frontiers = drop_blacklisted(frontiers, self.blacklist[i], self.config.blacklist_radius_m)
            cells = np.array([f.centre_cell for f in frontiers], dtype=np.int64).reshape(-1, 2)
        with self.watch("planning"):
            # Goal selection ranks frontiers by path costs on a 2x coarser costmap (0.5 m cells, 4x fewer nodes; a
            # coarse cell is open where any of its cells is, so every reachable frontier keeps a finite cost). The
            # robot's own costs and its teammates' (MinPos, coordination) come from the same grid, so they compare
            # like with like; driving plans A* on the full-resolution costmap.
            coarse = coarsen(costmap, COARSE_FACTOR)
            coarse_cells = cells // COARSE_FACTOR

            def starts_at(xy: np.ndarray) -> np.ndarray:
                snapped = [snap_to_traversable(coarse, p, self.config.navigator.snap_radius_m)
                           for p in np.asarray(xy, dtype=np.float64).reshape(-1, 2)]
                return np.array([rc for rc in snapped if rc is not None], dtype=np.int64).reshape(-1, 2)

            def costs_from(xy: np.ndarray, max_cost_m: float = np.inf) -> np.ndarray:
                return path_costs_to(coarse, starts_at(xy), coarse_cells, max_cost_m)

            def unbeaten(xy: np.ndarray, frontiers: np.ndarray, own_costs_m: np.ndarray) -> int:
                return first_unbeaten(coarse, starts_at(xy), coarse_cells[np.asarray(frontiers, dtype=np.int64)],
                                      own_costs_m)

            path_cost = costs_from(pose[:2]) if start is not None else np.full(len(cells), np.inf)

            goals = self.known_goal[i].copy()
            goals[i] = np.nan
            if ignore_claims:
                goals[:] = np.nan
            view = RobotView(index=i, time_s=self.sim.time_s, pose=pose, classes=classes, frame=self.frame,
                             frontiers=frontiers, path_cost_m=path_cost, teammate_xy=self.known_xy[i].copy(),
                             teammate_goal_xy=goals, costs_from=costs_from, first_unbeaten=unbeaten,
                             max_range_m=self.world.lidar.max_range_m, rules=self.rules,
                             given_up_xy=np.array(self.blacklist[i], dtype=np.float64).reshape(-1, 2))
            if not ignore_claims and all_reachable_claimed(view, selector.claim_radius_m):
                view = replace(view, teammate_goal_xy=np.full_like(goals, np.nan))  # share a frontier, not stand
        return view

    def decide(self) -> list[Goal | None]:
        """Give every robot a goal with the selector (the classic path; the RL env calls `apply_goals`)."""
        n = self.world.n_robots
        for attempt in range(2):
            if self.selector.joint:
                views = [self.view(i, ignore_claims=attempt > 0) for i in range(n)]
                with self.watch("planning"):  # selectors search path costs too
                    goals = self.selector.choose_team(views)
                any_frontier = any(v.frontiers for v in views)
                for i, g in enumerate(goals):
                    self.set_goal(i, g)
            else:
                goals, any_frontier = [], False
                for i in range(n):
                    v = self.view(i, ignore_claims=attempt > 0)
                    any_frontier |= bool(v.frontiers)
                    with self.watch("planning"):
                        goals.append(self.selector.choose(v))
                    self.set_goal(i, goals[-1])
            # Everyone idle with frontiers left means stale claims (teammates' goals heard long ago): retry.
            if any(g is not None for g in goals) or not any_frontier:
                break
        self.end_decision()
        if all(g is None for g in goals) and not any_frontier and not self.done:
            # Frontiers that every robot gave up on (unreachable, hopeless, or reached without clearing them)
            # are not "no frontier": the mission ends, but not as a completed exploration.
            self.finish("frontiers_given_up" if self._given_up_frontiers_remain() else "no_frontiers")
        return goals

    def _given_up_frontiers_remain(self) -> bool:
        """Whether some robot's map still has a frontier that the blacklists hid."""
        if not any(self.blacklist):
            return False
        for m in self.maps:
            classes = m.classes()
            if frontier_mask(classes).any() and find_frontiers(classes, self.frame,
                                                               self.config.frontier_min_size_cells, n_rays=0):
                return True
        return False

    def apply_goals(self, goals: list[Goal | None]) -> None:
        """Assign a goal (or None: stay) to every robot at once."""
        if len(goals) != self.world.n_robots:
            raise ValueError(f"{len(goals)} goals for {self.world.n_robots} robots")
        for i, g in enumerate(goals):
            self.set_goal(i, g)
        self.end_decision()

    def set_goal(self, i: int, goal: Goal | None) -> None:
        """Give robot i ``goal`` (None: stay) and announce it; an unreachable goal is blacklisted. Call
        `end_decision` once every robot has its goal."""
        nav = self.navigators[i]
        current = self.goals[i]
        if (goal is not None and current is not None and nav.status is NavStatus.DRIVING
                and np.hypot(goal.xy[0] - current.xy[0], goal.xy[1] - current.xy[1]) < 0.1):
            self._announce(i)  # same goal again: keep the plan and its progress (and stuck) history
            return
        self.goals[i] = goal
        if goal is None:
            nav.cancel()
            self._idle_since[i] = self.sim.time_s
        else:
            with self.watch("planning"):
                status = nav.set_goal(goal.xy, self.maps[i], self.sim.estimated_poses()[i], self.sim.time_s)
            if status is NavStatus.UNREACHABLE:
                self.blacklist[i].append(np.array(goal.xy))
                self.goals[i] = None
                nav.cancel()
                self._idle_since[i] = self.sim.time_s
        self._announce(i)

    def end_decision(self) -> None:
        """The decision is made: count it, and start the next step's bookkeeping."""
        self.decisions += 1
        self.needs_decision = False
        self.step_scanned[:] = False
        self._team_unknown_at_decision = self.team_map().unknown

    # ------------------------------------------------------------------------------------------- run
    def run_until_decision(self) -> StepReport:
        """Drive until a decision is due or the episode ends."""
        if self.needs_decision and not self.done:
            raise RuntimeError("a decision is due: call decide() or apply_goals() first")
        t_start = self.sim.time_s
        dist_start = self.sim.distance_m.copy()
        triggers = self._events.run() if self._events is not None else self._run_ticks()
        if not self.done:
            if self._refresh_scans() and self._check_coverage(self.sim.time_s):  # they may complete the map
                triggers.append("done")
            else:
                self.needs_decision = True
        else:
            triggers.append("done")
        self._triggers = triggers
        scanned = self.step_scanned.copy()
        new = scanned.any(axis=0) & self._team_unknown_at_decision
        new_free = new & self.team_map().free & self.reachable
        a = self.cell_area_m2
        seen = scanned[:, new_free]  # (N, cells)
        share = (seen / np.maximum(seen.sum(axis=0), 1)).sum(axis=1) * a
        return StepReport(self.sim.time_s - t_start, self.sim.distance_m - dist_start, float(np.count_nonzero(new)) * a,
                          scanned, triggers, new_free_m2=float(new_free.sum()) * a,
                          new_overlap_m2=pair_overlaps(seen) * a, new_free_m2_by_robot=share)

    def _run_ticks(self) -> list[str]:
        """The stepped backends' loop: control, step, map, every control period until a trigger."""
        cfg = self.config
        n = self.world.n_robots
        wheels = np.zeros((n, 2))
        triggers: list[str] = []
        while not self.done and not triggers:
            with self.watch("control"):
                poses = self.sim.estimated_poses()
                truth = self.sim.true_poses()
                now = self.sim.time_s
                moving = np.array([nav.status is NavStatus.DRIVING for nav in self.navigators])
                near = blockers(truth, moving, cfg.traffic.blocker_range_m)
                for i, nav in enumerate(self.navigators):
                    nav.blockers_xy = near[i]
                    out = nav.update(poses[i], self.maps[i], now)
                    wheels[i] = out.wheels_radps
                    if (out.status in (NavStatus.REACHED, NavStatus.UNREACHABLE, NavStatus.STUCK)
                            and self.goals[i] is not None):
                        self.drop_goal(i, out.status, triggers)
                        if out.status is NavStatus.STUCK:
                            self.activity.gave_up(i, nav.stuck_since_s, now)
                if triggers:
                    break
                moving = np.array([nav.status is NavStatus.DRIVING for nav in self.navigators])
                wheels, yielded = right_of_way(truth, wheels, moving, self.world.robot_params, cfg.traffic)
                held = yielded >= 0
                for nav, h in zip(self.navigators, held):
                    nav.held = bool(h)
            try:
                with self._sim_watch:
                    sweeps = self.sim.step(wheels, cfg.control_period_s)
            except PhysicsError as exc:
                self.finish(f"physics_error: {exc}")
                break
            for sweep in sweeps:
                self.integrate(sweep)
            self.activity.tick(now, self.sim.time_s, self.sim.true_poses()[:, :2],
                               np.array([g is not None for g in self.goals]), held)
            if self.bookkeeping(triggers):
                break
        return triggers

    def drop_goal(self, i: int, status: NavStatus, triggers: list[str]) -> None:
        """Robot i's navigator is done with its goal (``status``): reached, unreachable or hopeless. Unreachable and
        hopeless goals are given up; a reached goal whose frontier is still there cannot be cleared by going there
        again. Either way, not this robot's goal again, and a decision is due."""
        if self.goals[i] is not None:
            self.blacklist[i].append(np.array(self.goals[i].xy))
            triggers.append(f"r{i}:{status.value}")

    def bookkeeping(self, triggers: list[str]) -> bool:
        """What follows every advance of the state to ``sim.time_s`` on every backend: the comm round when one is
        due, the trail, goal checks (coverage, explored goals, idle robots: appended to ``triggers``), tick hooks,
        the coverage curve and the time limit. True when the episode just ended at its coverage goal."""
        cfg = self.config
        now = self.sim.time_s
        if self.comm.due(now):
            self._exchange()
        if now + 1e-9 >= self._next_trail:
            self._next_trail = now + cfg.trail_period_s
            for i, p in enumerate(self.sim.true_poses()):
                self.trails[i].append((float(p[0]), float(p[1])))
        if now + 1e-9 >= self._next_goal_check:
            self._next_goal_check = now + cfg.goal_check_period_s
            if self._check_coverage(now):
                return True
            triggers += self._explored_goals()
            triggers += [f"r{i}:idle" for i in range(self.world.n_robots)
                         if self.goals[i] is None and now - self._idle_since[i] >= cfg.idle_redecide_s]
            triggers += self._revealed_enough()
        for hook in self.tick_hooks:
            hook(self)
        if self._sample_curve():
            return True
        if now + 1e-9 >= self.time_limit_s:
            self.finish("time_limit")
        return False

    def next_bookkeeping_s(self) -> float:
        """The earliest time at which `bookkeeping` has something due (the event backend jumps there)."""
        hooks = (getattr(hook, "next_s", math.inf) for hook in self.tick_hooks)  # e.g. a video's next frame
        return min(self.comm.next_round_s, self._next_trail, self._next_goal_check, self._next_curve,
                   self.time_limit_s, *hooks)

    def _refresh_scans(self) -> bool:
        """Before a decision, every robot's scan from where it is now: the kinematic backend's distance mode
        may not have scanned since a robot drove its last stretch (physics scans every LiDAR period: none).
        Returns whether there were any."""
        with self._sim_watch:
            sweeps = self.sim.refresh_scans(np.arange(self.world.n_robots))
        for sweep in sweeps:
            self.integrate(sweep)
        return bool(sweeps)

    def _revealed_enough(self) -> list[str]:
        """Robots with a goal whose scans since the decision revealed the selector's ``redecide_after_new_m2`` of
        what the team did not know then."""
        limit = self.selector.redecide_after_new_m2
        if not math.isfinite(limit):
            return []
        return [f"r{i}:revealed" for i, g in enumerate(self.goals) if g is not None and
                np.count_nonzero(self.step_scanned[i] & self._team_unknown_at_decision) * self.cell_area_m2 >= limit]

    def _explored_goals(self) -> list[str]:
        """Robots whose goal has no frontier cell near it on their own map any more."""
        out = []
        r = int(np.ceil(self.config.goal_explored_radius_m / self.frame.cell_size_m))
        c = self.config.occupancy
        for i, g in enumerate(self.goals):
            if g is None:
                continue
            row, col = self.frame.world_to_cell(*g.xy)
            if not frontier_near(self.maps[i].logodds, row, col, r, c.free_below, c.occupied_above):
                out.append(f"r{i}:explored")
        return out

    def explored_fraction(self) -> float:
        """The reachable fraction the team has ever known free: the measure that ends the mission."""
        return self._team_coverage()[0]

    def _team_coverage(self) -> tuple[float, float]:
        """(coverage, explored free m²) of what the team has ever known free.

        A running union, not the current map: a cell the LiDAR saw free stays explored even if later
        evidence (a teammate passing by) flips its log-odds, so the curve never goes down.
        """
        if self._seen_since_sample:  # only cells scanned since can have turned free in the team's merge
            seen = np.concatenate(self._seen_since_sample)
            self._seen_since_sample = []
            known, ever = union_team_free(self.maps, self._ever_free, self.reachable, seen)
            self._ever_counts = (self._ever_counts[0] + known, self._ever_counts[1] + ever)
        known, ever = self._ever_counts
        return known / self.reachable_cells, float(ever) * self.cell_area_m2

    def _check_coverage(self, now: float, cov: float | None = None) -> bool:
        """Note coverage marks and end the episode at the coverage goal; True when it ends.

        ``cov``: the team coverage when the caller has just computed it (it merges every map)."""
        if cov is None:
            cov, _ = self._team_coverage()
        for mark in COVERAGE_MARKS:
            if self.time_to[mark] is None and cov >= mark:
                self.time_to[mark] = round(now, 3)
        if cov >= self.config.coverage_goal and not self.done:
            self.finish("coverage")
            return True
        return False

    def _sample_curve(self, force: bool = False) -> bool:
        """Record coverage at the curve period (and check the goal). True when the episode ended."""
        now = self.sim.time_s
        if not force and now + 1e-9 < self._next_curve:
            return False
        self._next_curve = now + self.config.curve_period_s
        cov, area = self._team_coverage()
        ended = self._check_coverage(now, cov) if not self.done else False
        t = round(now, 3)
        if self.curve_t and self.curve_t[-1] == t:
            return ended  # reaching the goal here ended the episode, whose final sample is this one
        self.curve_t.append(t)
        self.curve_cov.append(round(float(cov), 5))
        self.curve_area.append(round(area, 3))
        return ended

    def finish(self, reason: str) -> None:
        """End the episode (public: the team env, which decides goals itself, ends it too). A mission out of
        goals ("no_frontiers", "frontiers_given_up") whose last scans reached the coverage goal ends as
        "coverage": goals are checked every ``goal_check_period_s`` only."""
        if reason in ("no_frontiers", "frontiers_given_up") and not self.done and self._check_coverage(self.sim.time_s):
            return
        self.done = True
        self.termination_reason = reason
        self._sample_curve(force=True)

    # --------------------------------------------------------------------------------------- metrics
    def metrics(self) -> dict:
        """The mission's record (JSON-ready); see `mjexplore.mission.metrics.mission_metrics`."""
        return mission_metrics(self)


def pair_overlaps(scanned: np.ndarray) -> int:
    """Sum over robot pairs i < j of the cells both scanned: ``scanned`` is (N, ...) bool, one row per robot."""
    seen_by = scanned.reshape(scanned.shape[0], -1).sum(axis=0, dtype=np.int64)
    return int(((seen_by * (seen_by - 1)) // 2).sum())


def auto_time_limit_s(free_area_m2: float, n_robots: int) -> float:
    """The default time limit: ``max(TIME_LIMIT_FLOOR_S, TIME_LIMIT_S_PER_M2 * free_area_m2 / sqrt(n_robots))``.

    Why: completion time grows with the free area (a fixed 900 s cut every 4-robot mission on the 14 784 m²
    lak303d, which take 1500-1800 s), and a team does not speed up in proportion to its size (3 -> 5
    robots: 1.0-1.65x), hence the square root. Measured slowest missions took 0.2-0.4 s/m² x sqrt(robots)
    on large building maps and up to 1.3 on small ones (rooms:3000); 2 leaves room for slower planners. The
    limit only ends missions that have stalled: a healthy one ends at its coverage goal long before.
    """
    return max(TIME_LIMIT_FLOOR_S, TIME_LIMIT_S_PER_M2 * float(free_area_m2) / math.sqrt(max(int(n_robots), 1)))


def within_drive(reachable: np.ndarray, frame, starts_xy: np.ndarray, costmap_config: CostmapConfig,
                 snap_radius_m: float) -> np.ndarray:
    """The cells of ``reachable`` that a robot's body can get to from one of the starts.

    `reachable_free_truth` joins free cells through any 4-connected gap; on a map finer than the robot (a
    SLAM map resampled to 0.25 m) a gap narrower than it joins space the team can never enter. Kept: cells
    within the lethal radius plus a cell of where the robot's centre can drive on the truth's costmap (every
    cell of the bundled 1 m maps). Falls back to ``reachable`` when no start can drive at all.

    Args:
        reachable: (H, W) bool on ``frame``, from `reachable_free_truth`.
        starts_xy: (N, 2) world positions of the robots.

    Returns:
        (H, W) bool, a subset of ``reachable``.
    """
    classes = np.where(reachable, np.uint8(FREE), np.uint8(OCCUPIED))
    costmap = build_costmap(classes, frame, costmap_config)
    drive = reachable_from_any(costmap, starts_xy, snap_radius_m)
    if not drive.any():
        return reachable
    reach = costmap_config.lethal_radius_m / frame.cell_size_m + 1.0  # cell centre to cell centre
    r = int(reach)
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = (dx * dx + dy * dy <= reach * reach).astype(np.uint8)
    return reachable & (cv2.dilate(drive.view(np.uint8), disc) != 0)


def all_reachable_claimed(view: RobotView, claim_radius_m: float) -> bool:
    """Whether the robot can reach some frontier and every one it can reach is a teammate's known goal.

    Such a robot is shown no claims (`Exploration.view`): it shares a frontier instead of standing still.
    Under lossy links it knows only its own part of the map, and the claims it heard may be long stale (a
    claim lasts until the next link with that teammate): standing left robots idle most of a mission (on
    maze:3001 with 4 robots at 60 % links, one drove 94 m and stood 472 of 608 s).
    """
    reachable = np.isfinite(view.path_cost_m)
    return bool(reachable.any() and view.claimed(claim_radius_m)[reachable].all())


def make_simulation(world: World, config: ExploreConfig, seed: int):
    """The simulation backend the config asks for (same interface either way)."""
    if config.backend == "event":
        return EventSimulation(world, config.sim, seed=seed, event=config.event)
    if config.backend == "kinematic":
        return KinematicSimulation(world, config.sim, seed=seed, kinematic=config.kinematic)
    return Simulation(world, config.sim, seed=seed)


@njit(cache=True)
def _note_seen(cells, scanned, seen_bits, bit):  # pragma: no cover - compiled
    """Marks flat ``cells`` in the robot's step mask ``scanned`` and sets its ``bit`` in ``seen_bits``."""
    for k in range(cells.shape[0]):
        scanned[cells[k]] = True
        seen_bits[cells[k]] |= bit


def explore(exp: Exploration, on_step=None) -> dict:
    """Run an episode to its end with the exploration's own selector; return its metrics."""
    while not exp.done:
        if exp.needs_decision:
            exp.decide()
            if exp.done:
                break
        report = exp.run_until_decision()
        if on_step is not None:
            on_step(exp, report)
    return exp.metrics()
