"""The event backend's mission loop: from one event to the next between two decisions, with nothing ticking.

`Exploration.run_until_decision` on ``backend="event"`` comes here instead of stepping every control period.
The same parts as on the other backends make every choice (each robot's map, its navigator's A* plans and
replanning rule, the comm model and its 1 s rounds, the goal checks and the coverage curve of
`Exploration.bookkeeping`); only motion and sensing differ: robots drive their plans on the motion model's
timetable (`EventSimulation`) and scan every ``scan_distance_m`` of path. Time jumps to the earliest of:

- a robot's next scan point, or its goal reached (it scans there and the step ends, "reached");
- a robot's replan period over (with ``EventConfig.periodic_replans``); a wall seen on a robot's path replans
  it at once, after the scan or the exchange that showed it; no path left ends the step ("unreachable");
- a comm round, a trail point, a goal check (explored goals, idle robots, coverage), a curve sample, the time
  limit (`Exploration.next_bookkeeping_s`).
"""

from __future__ import annotations

import math

import numpy as np

from mjexplore.navigation.navigator import Navigator, NavStatus
from mjexplore.navigation.traffic import blockers
from mjexplore.sim.event import EventSimulation
from mjexplore.sim.motion import speed_scales

_EPS_S = 1e-9


class EventLoop:
    """Which navigator plan each robot of an exploration drives, and the loop that moves them (see the module)."""

    def __init__(self, exp):
        self.exp = exp
        self.sim: EventSimulation = exp.sim
        self._plan_driven = [-1] * exp.world.n_robots  # the navigator's plan count of the path each robot drives

    def run(self) -> list[str]:
        """Advance the exploration from event to event until a decision is due or it ends; the step's triggers."""
        exp, sim = self.exp, self.sim
        n = exp.world.n_robots
        periodic = exp.config.event.periodic_replans
        triggers: list[str] = []
        no_one_held = np.zeros(n, dtype=bool)
        while not exp.done and not triggers:
            now = sim.time_s
            with exp.watch("control"):
                for i in range(n):
                    self._sync(i)
                    if exp.navigators[i].replan_due(exp.maps[i], now, periodic):
                        self._replan(i, triggers)
            if triggers:
                break
            t = self._next_event_s(periodic)
            with exp.watch("physics"):
                sim.advance_to(max(t, now))
            has_goal = np.array([g is not None for g in exp.goals])
            exp.activity.tick(now, sim.time_s, sim.true_poses()[:, :2], has_goal, no_one_held)
            self._scan_and_arrive(triggers)
            if exp.bookkeeping(triggers):
                break
        self._sense_blockers()  # the decision's plans go round teammates where they stand now, as on the others
        return triggers

    def _sense_blockers(self) -> None:
        truth = self.sim.true_poses()
        moving = np.array([self.sim.driving(j) for j in range(len(truth))])
        near = blockers(truth, moving, self.exp.config.traffic.blocker_range_m)
        for nav, xy in zip(self.exp.navigators, near):
            nav.blockers_xy = xy

    # ------------------------------------------------------------------------------------------ steps
    def _sync(self, i: int) -> None:
        """Robot i drives its navigator's latest plan (a new goal or replan since the last look) or stands."""
        nav = self.exp.navigators[i]
        if nav.status is not NavStatus.DRIVING or nav.path is None:
            self.sim.stop(i)
            self._plan_driven[i] = -1
        elif nav.plans != self._plan_driven[i]:
            self._drive(i, nav, from_rest=not self.sim.driving(i))

    def _drive(self, i: int, nav: Navigator, from_rest: bool) -> None:
        cells = nav.path.cells
        scale = speed_scales(nav.costmap, cells, nav.config.costmap.clearance_cost_weight)
        # From where the robot is along the points its navigator follows (the cells after its own).
        ahead = slice(1, None) if len(cells) > 1 else slice(0, None)
        xy = np.vstack([self.sim.true_poses()[i, :2], nav.followed_xy()])
        self.sim.follow(i, xy, np.concatenate([scale[:1], scale[ahead]]), from_rest=from_rest)
        self._plan_driven[i] = nav.plans

    def _replan(self, i: int, triggers: list[str]) -> None:
        exp = self.exp
        nav = exp.navigators[i]
        self._sense_blockers()
        with exp.watch("planning"):
            status = nav.replan(exp.maps[i], self.sim.estimated_poses()[i], self.sim.time_s)
        if status is NavStatus.DRIVING:
            self._drive(i, nav, from_rest=False)
        else:
            self._give_up(i, status, triggers)

    def _give_up(self, i: int, status: NavStatus, triggers: list[str]) -> None:
        """As on the other backends: the goal is not robot i's again, and the step ends."""
        self.sim.stop(i)
        self._plan_driven[i] = -1
        self.exp.drop_goal(i, status, triggers)

    def _next_event_s(self, periodic: bool) -> float:
        exp, sim = self.exp, self.sim
        t = exp.next_bookkeeping_s()
        for i, nav in enumerate(exp.navigators):
            if nav.status is NavStatus.DRIVING:
                t = min(t, sim.arrival_s(i), sim.next_scan_s(i), nav.next_replan_s() if periodic else math.inf)
        return t

    def _scan_and_arrive(self, triggers: list[str]) -> None:
        """Robots at a scan point or at their goal scan; those at their goal stop there ("reached")."""
        exp, sim = self.exp, self.sim
        now = sim.time_s
        scanning, arrived = [], []
        for i, nav in enumerate(exp.navigators):
            if nav.status is not NavStatus.DRIVING:
                continue
            if sim.arrival_s(i) <= now + _EPS_S:
                arrived.append(i)
                scanning.append(i)
            elif sim.next_scan_s(i) <= now + _EPS_S:
                scanning.append(i)
        if scanning:
            with exp.watch("lidar"):
                sweep = sim.scan(np.array(scanning))
            exp.integrate(sweep)
        for i in arrived:
            exp.navigators[i].arrive()
            self._give_up(i, NavStatus.REACHED, triggers)
