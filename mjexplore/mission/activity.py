"""Per-robot idle and stuck time: where a team's simulated seconds went that no robot spent exploring.

A robot left behind (one that drives 48 m while its teammates drive 580 m) shows in these two numbers long
before it shows in the coverage curve. `ActivityClock` is fed once per control tick by the exploration loop,
which runs the same way on every backend, so the figures mean the same on physics and kinematic runs.

Definitions (simulated seconds, per robot, measured on true poses):

- **idle**: the robot has no goal (none was given, or its goal was dropped and it waits for the next
  decision or for ``idle_redecide_s``).
- **stuck**: the robot has a goal but makes no progress towards it; the union, each second counted once, of
  (a) control ticks in which the right-of-way rule held it (it waited for or backed off from a teammate);
  (b) stretches in which it did not get ``progress_m`` away from where it last made progress, counted
  whole once they last ``stuck_after_s`` (pinned on a wall or a teammate, turning or replanning in a loop);
  (c) the stretch before its navigator gave the goal up as stuck (no progress, or going back and forth in a
  small disc), from the time the navigator says it began.
"""

from __future__ import annotations

import numpy as np
from numba import njit


class ActivityClock:
    """Idle and stuck time of a team, advanced tick by tick.

    Args:
        n_robots: team size.
        progress_m: moving less than this from the last progress point is no progress (the controller's
            ``stuck_progress_m``).
        stuck_after_s: a stretch without progress counts as stuck once it lasts this long; shorter ones are
            the turns and waits of normal driving.
    """

    def __init__(self, n_robots: int, progress_m: float, stuck_after_s: float):
        if not (progress_m > 0 and stuck_after_s > 0):
            raise ValueError(f"progress_m and stuck_after_s must be positive, got {progress_m}, {stuck_after_s}")
        self.progress_m = float(progress_m)
        self.stuck_after_s = float(stuck_after_s)
        self.idle_s = np.zeros(n_robots)
        self.stuck_s = np.zeros(n_robots)
        self._anchor_xy = np.full((n_robots, 2), np.nan)  # where each robot last made progress (nan: no goal)
        self._anchor_s = np.zeros(n_robots)
        self._counted_to = np.zeros(n_robots)  # stuck time is counted up to here: never twice

    def tick(self, t0_s: float, t1_s: float, xy: np.ndarray, has_goal: np.ndarray, held: np.ndarray) -> None:
        """Account for the tick (t0_s, t1_s].

        Args:
            xy: (N, 2) true positions at ``t1_s``.
            has_goal: (N,) bool, robots pursuing a goal during the tick.
            held: (N,) bool, robots the right-of-way rule stopped or backed off during the tick.
        """
        _tick(float(t0_s), float(t1_s), np.ascontiguousarray(xy, dtype=np.float64),
              np.ascontiguousarray(has_goal, dtype=np.bool_), np.ascontiguousarray(held, dtype=np.bool_),
              self.progress_m, self.stuck_after_s, self.idle_s, self.stuck_s, self._anchor_xy, self._anchor_s,
              self._counted_to)

    def gave_up(self, i: int, since_s: float, now_s: float) -> None:
        """Robot i's navigator gave its goal up as stuck; it had been so since ``since_s``."""
        _count(i, float(since_s), float(now_s), self.stuck_s, self._counted_to)


@njit(cache=True)
def _count(i, start_s, end_s, stuck_s, counted_to):  # pragma: no cover - compiled
    """Add (start_s, end_s] to robot i's stuck time, the part not counted yet (each second once)."""
    start = max(start_s, counted_to[i])
    if end_s > start:
        stuck_s[i] += end_s - start
        counted_to[i] = end_s


@njit(cache=True)
def _tick(t0, t1, xy, has_goal, held, progress_m, stuck_after_s, idle_s, stuck_s, anchor_xy, anchor_s,
          counted_to):  # pragma: no cover - compiled
    """`ActivityClock.tick` on its arrays, in place (every robot, every control tick)."""
    for i in range(idle_s.shape[0]):
        if not has_goal[i]:
            idle_s[i] += t1 - t0
            anchor_xy[i, 0] = np.nan
            continue
        if np.isnan(anchor_xy[i, 0]):  # a pursuit starts where the robot is
            anchor_xy[i, 0], anchor_xy[i, 1], anchor_s[i] = xy[i, 0], xy[i, 1], t0
        elif np.sqrt((xy[i, 0] - anchor_xy[i, 0]) ** 2 + (xy[i, 1] - anchor_xy[i, 1]) ** 2) >= progress_m:
            anchor_xy[i, 0], anchor_xy[i, 1], anchor_s[i] = xy[i, 0], xy[i, 1], t1
        if t1 - anchor_s[i] >= stuck_after_s - 1e-9:
            _count(i, anchor_s[i], t1, stuck_s, counted_to)
        elif held[i]:
            _count(i, t0, t1, stuck_s, counted_to)
