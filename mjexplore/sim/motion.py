"""`MotionModel`: how long the physics robot takes to drive an A* path, without simulating it.

The event backend moves robots along their paths by whole segments; this module says when each vertex is
passed and where a robot is in between. The model mirrors `WaypointController` (pure pursuit on the dense
A* cells, turning in place above ``turn_in_place_rad``, slowing near walls and near the goal), with the
physics' own effects in a few parameters that ``mjexplore fit-motion`` fits to physics runs
(`mjexplore.app.motion_fit`) and stores in the package's ``motion_model.json``:

- the robot cruises at ``cruise_speed_mps`` times the navigator's clearance factor (`speed_scales`);
- its heading lags the pure-pursuit target (the direction from a vertex to the path point ``lookahead_m``
  further on); the error decays at ``heading_rate_per_s`` while it drives, and every radian squared of error
  taken out on the move costs ``arc_s_per_rad2`` (the controller slows by cos(error) squared);
- an error above ``turn_in_place_rad`` stops it: it turns in place at ``turn_rate_radps`` (an effective
  rate, braking and starting again included) down to the threshold;
- starting from rest costs ``start_s``; within ``slow_down_m`` of the goal the speed falls in proportion to
  the distance left (to ``goal_min_speed_frac``), and the goal counts as reached ``goal_tolerance_m`` before
  its end, as the controller has it.

All times come from one compiled pass over the path: 30-40 ns a vertex, a path of 100 vertices in about 10 us
with the call. For a navigator's `Path` on its costmap::

    xy = np.column_stack(costmap.frame.cell_to_world(path.cells[:, 0], path.cells[:, 1]))
    table = timetable(xy, yaw, speed_scale=speed_scales(costmap, path.cells, config.clearance_cost_weight))
    table.vertex_time_s[k]             # when vertex k is passed; table.total_s: the goal reached
    x, y, yaw = pose_at(xy, table, t)  # where the robot is t seconds after the start
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from mjexplore.errors import MjexploreError
from mjexplore.paths import PACKAGE_DIR

MODEL_FILE = PACKAGE_DIR / "sim" / "motion_model.json"
"""The fitted model the package ships (``mjexplore fit-motion`` writes it)."""

FITTED_FIELDS = ("cruise_speed_mps", "turn_rate_radps", "start_s", "heading_rate_per_s", "arc_s_per_rad2")
"""`MotionModel` fields that the fit adjusts; the others are copied from the controller's config."""


@dataclass(frozen=True)
class MotionModel:
    """Travel-time model of the physics robot following a path (see the module docstring)."""

    cruise_speed_mps: float = 0.8
    """Speed on a straight path in the open (the controller's cruise speed, less what the physics loses)."""
    turn_rate_radps: float = 2.0
    """Rate of a turn in place, braking before and starting after it included."""
    start_s: float = 0.0
    """Time lost to accelerating from rest at the start of a path."""
    heading_rate_per_s: float = 2.5
    """Rate at which the heading error decays while driving (the controller's heading gain, in effect)."""
    arc_s_per_rad2: float = 0.2
    """Time lost per squared radian of heading error turned away on the move."""
    lookahead_m: float = 0.5
    """Pure-pursuit lookahead (`ControllerConfig.lookahead_m`): the heading target of a vertex."""
    turn_in_place_rad: float = 1.0
    """Heading errors above this turn the robot in place (`ControllerConfig.turn_in_place_rad`)."""
    goal_tolerance_m: float = 0.35
    """The goal counts as reached this far before the path's end (`ControllerConfig.goal_tolerance_m`)."""
    slow_down_m: float = 1.0
    """Slow down this far from the goal (`ControllerConfig.slow_down_m`)."""
    goal_min_speed_frac: float = 0.25
    """Near the goal the speed falls with the distance left, to at least this fraction of cruise."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_nonnegative, require_positive, require_within

        require_positive(self, "cruise_speed_mps", "turn_rate_radps", "heading_rate_per_s", "lookahead_m",
                         "turn_in_place_rad", "slow_down_m")
        require_nonnegative(self, "start_s", "arc_s_per_rad2", "goal_tolerance_m")
        require_within(self, "goal_min_speed_frac", 0.0, 1.0, low_open=True)

    @classmethod
    def default(cls) -> "MotionModel":
        """The model fitted to physics and shipped in the package (`MODEL_FILE`)."""
        return _packaged()

    @classmethod
    def from_json(cls, path: str | Path) -> "MotionModel":
        """The model in a file written by ``mjexplore fit-motion`` (its ``"model"`` object).

        Raises:
            MjexploreError: the file is not JSON, has no ``"model"`` object, or its fields are wrong.
        """
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise MjexploreError(f"{path}:{exc.lineno}: not JSON ({exc.msg})") from None
        values = doc.get("model") if isinstance(doc, dict) else None
        if not isinstance(values, dict):
            raise MjexploreError(f"{path}: no \"model\" object (write it with mjexplore fit-motion)")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise MjexploreError(f"{path}: unknown motion model field(s) {', '.join(unknown)}; known: "
                                 f"{', '.join(sorted(known))}")
        try:
            return cls(**values)
        except (TypeError, ValueError) as exc:
            raise MjexploreError(f"{path}: {exc}") from None

    def to_dict(self) -> dict:
        return asdict(self)


@functools.lru_cache(maxsize=1)
def _packaged() -> MotionModel:
    return MotionModel.from_json(MODEL_FILE)


class Timetable(NamedTuple):
    """When a robot passes each vertex of a path, and its trajectory as piecewise-linear knots.

    Attributes:
        arc_m: (K,) float64 path length from the start to each vertex.
        vertex_time_s: (K,) float64 when the robot passes each vertex, non-decreasing; vertices within
            ``goal_tolerance_m`` of the end (never driven over) get the time the goal is reached.
        knot_time_s: (M,) float64 non-decreasing times of the trajectory's knots: every vertex's arrival and
            departure (they differ by a turn in place) and, last, the goal reached.
        knot_arc_m: (M,) float64 path length at each knot, non-decreasing; the last is where the robot stops.
        knot_yaw_rad: (M,) float64 heading at each knot, unwrapped (consecutive knots differ by the turn made).
    """

    arc_m: np.ndarray
    vertex_time_s: np.ndarray
    knot_time_s: np.ndarray
    knot_arc_m: np.ndarray
    knot_yaw_rad: np.ndarray

    @property
    def total_s(self) -> float:
        """When the goal is reached (the navigator's "reached")."""
        return float(self.knot_time_s[-1])

    @property
    def final_yaw_rad(self) -> float:
        """Heading when the goal is reached, in [-pi, pi)."""
        return _wrap(float(self.knot_yaw_rad[-1]))

    @property
    def final_arc_m(self) -> float:
        """Path length driven when the goal is reached: the path's length less the goal tolerance."""
        return float(self.knot_arc_m[-1])


def timetable(path_xy, start_yaw_rad: float, model: MotionModel | None = None, speed_scale=None,
              from_rest: bool = True) -> Timetable:
    """The times at which a robot on ``path_xy[0]`` heading ``start_yaw_rad`` passes each vertex.

    Args:
        path_xy: (K, 2) world metres, start to goal: the dense A* cells that the navigator follows.
        start_yaw_rad: the robot's heading at the start.
        model: default `MotionModel.default()`.
        speed_scale: (K,) the navigator's clearance factor at each vertex (`speed_scales`); default 1.
        from_rest: False for a robot already driving (a replan): no ``start_s``.

    Raises:
        ValueError: a path that is not (K, 2) finite with K >= 1, a ``speed_scale`` of another length, a
            non-finite heading.
    """
    pts = np.ascontiguousarray(path_xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
        raise ValueError(f"path_xy must be (K, 2) with K >= 1, got shape {pts.shape}")
    if speed_scale is None:
        scale = np.ones(pts.shape[0])
    else:
        scale = np.ascontiguousarray(speed_scale, dtype=np.float64)
        if scale.shape != (pts.shape[0],):
            raise ValueError(f"speed_scale must have shape ({pts.shape[0]},), got {scale.shape}")
    if not math.isfinite(start_yaw_rad):
        raise ValueError(f"start_yaw_rad must be finite, got {start_yaw_rad}")
    m = model if model is not None else _packaged()
    return Timetable(*_timetable(pts, scale, _wrap(float(start_yaw_rad)), m.cruise_speed_mps, m.turn_rate_radps,
                                 m.start_s if from_rest else 0.0, m.heading_rate_per_s, m.arc_s_per_rad2,
                                 m.lookahead_m, m.turn_in_place_rad, m.goal_tolerance_m, m.slow_down_m,
                                 m.goal_min_speed_frac))


def pose_at(path_xy, table: Timetable, time_s):
    """Where the robot is at ``time_s`` (seconds since the path's start): (x, y, yaw) world metres and radians.

    Before the start it is at the start, after the goal is reached where it stopped. ``time_s`` a float gives a
    (3,) array; an array of N times gives (N, 3).
    """
    pts = np.ascontiguousarray(path_xy, dtype=np.float64)
    t = np.asarray(time_s, dtype=np.float64)
    out = _poses_at(pts, table.arc_m, table.knot_time_s, table.knot_arc_m, table.knot_yaw_rad, t.reshape(-1))
    return out[0] if t.ndim == 0 else out


def arc_at_time(table: Timetable, time_s: float) -> float:
    """Path length driven by ``time_s``."""
    return float(_interp_clamped(table.knot_time_s, table.knot_arc_m, float(time_s)))


def time_at_arc(table: Timetable, arc_m: float) -> float:
    """When the robot first reaches path length ``arc_m`` (before any turn in place there); past where it stops:
    the time the goal is reached."""
    return float(_first_time_at(table.knot_arc_m, table.knot_time_s, float(arc_m)))


def speed_scales(costmap, cells, clearance_cost_weight: float) -> np.ndarray:
    """The navigator's clearance speed factor at path cells: (K,) float64 in [0.4, 1].

    Where a cell's extra cost is ``c`` (0 in the open, ``clearance_cost_weight`` at the edge of the lethal zone)
    the navigator drives at ``1 - 0.6 min(c / weight, 1)`` of its speed (`Navigator._speed_scale`).

    Args:
        costmap: the `Costmap` the path was planned on.
        cells: (K, 2) int (row, col), e.g. `Path.cells`.
        clearance_cost_weight: `CostmapConfig.clearance_cost_weight`.
    """
    rc = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    extra = costmap.cost[rc[:, 0], rc[:, 1]].astype(np.float64)
    scale = 1.0 - 0.6 * np.minimum(extra / max(clearance_cost_weight, 1e-9), 1.0)
    return np.where(np.isfinite(extra), scale, 0.4)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@njit(cache=True)
def _wrapped(a):  # pragma: no cover - compiled
    """``a`` in [-pi, pi): `_wrap` without the float modulo for the angles of one step (a few turns at most)."""
    while a >= np.pi:
        a -= 2 * np.pi
    while a < -np.pi:
        a += 2 * np.pi
    return a


@njit(cache=True)
def _goal_stretch(r_far, r_near, slow_down, min_frac):  # pragma: no cover - compiled
    """Integral of 1 / speed fraction over the distance left to the goal from ``r_far`` down to ``r_near``: the
    fraction is ``clip(r / slow_down, min_frac, 1)``."""
    total = 0.0
    knee = min_frac * slow_down
    hi = r_far
    lo = max(r_near, slow_down)
    if hi > lo:  # at full speed
        total += hi - lo
        hi = lo
    lo = max(r_near, knee)
    if hi > lo:  # slowing in proportion to the distance left
        total += slow_down * np.log(hi / lo)
        hi = lo
    if hi > r_near:  # at the floor
        total += (hi - r_near) / min_frac
    return total


@njit(cache=True)
def _timetable(pts, scale, yaw0, cruise, turn_rate, start, heading_rate, arc_cost, lookahead, in_place, tolerance,
               slow_down, min_frac):  # pragma: no cover - compiled
    """`timetable`'s arrays: (arc, vertex times, knot times, knot arcs, knot yaws)."""
    k_n = pts.shape[0]
    arc = np.zeros(k_n)
    for k in range(1, k_n):
        arc[k] = arc[k - 1] + np.sqrt((pts[k, 0] - pts[k - 1, 0]) ** 2 + (pts[k, 1] - pts[k - 1, 1]) ** 2)
    total = arc[k_n - 1]
    if not np.isfinite(total) or not np.isfinite(pts[0, 0] + pts[0, 1]):
        raise ValueError("path_xy must be finite")
    reach = max(total - tolerance, 0.0)
    vertex_t = np.zeros(k_n)
    knot_t = np.zeros(2 * k_n + 1)
    knot_s = np.zeros(2 * k_n + 1)
    knot_yaw = np.zeros(2 * k_n + 1)
    knot_yaw[0] = yaw0
    if reach <= 0.0:  # reached where it stands
        return arc, vertex_t, knot_t[:1], knot_s[:1], knot_yaw[:1]
    # Pure-pursuit targets: the heading from each vertex to the path point one lookahead further on.
    target = np.empty(k_n)
    j = 0
    for k in range(k_n):
        a = arc[k] + lookahead
        while j < k_n - 2 and arc[j + 1] < a:
            j += 1
        if a >= total:
            tx, ty = pts[k_n - 1, 0], pts[k_n - 1, 1]
        else:
            seg = arc[j + 1] - arc[j]
            f = (a - arc[j]) / seg if seg > 0 else 1.0
            tx = pts[j, 0] + f * (pts[j + 1, 0] - pts[j, 0])
            ty = pts[j, 1] + f * (pts[j + 1, 1] - pts[j, 1])
        dx, dy = tx - pts[k, 0], ty - pts[k, 1]
        if dx * dx + dy * dy > 1e-18:
            target[k] = np.arctan2(dy, dx)
        else:
            target[k] = target[k - 1] if k > 0 else yaw0
    t = 0.0
    theta = yaw0  # unwrapped, for the knots
    heading = yaw0  # the same in [-pi, pi)
    n = 0
    for k in range(k_n):
        if arc[k] >= reach:
            break
        vertex_t[k] = t
        knot_t[n], knot_s[n], knot_yaw[n] = t, arc[k], theta
        n += 1
        err = _wrapped(target[k] - heading)
        if abs(err) > in_place:  # stop and turn in place down to the threshold
            turn = abs(err) - in_place
            t += turn / turn_rate
            sign = 1.0 if err > 0 else -1.0
            theta += sign * turn
            heading = _wrapped(heading + sign * turn)
            err = sign * in_place
        knot_t[n], knot_s[n], knot_yaw[n] = t, arc[k], theta
        n += 1
        # Drive to the next vertex, or to where the goal counts as reached.
        end = min(arc[k + 1], reach)
        c = 0.5 * (scale[k] + scale[k + 1])
        c = min(max(c, 0.1), 1.0)
        dt = _goal_stretch(total - arc[k], total - end, slow_down, min_frac) / (cruise * c)
        if k == 0:
            dt += start
        left = err * np.exp(-heading_rate * dt)
        dt += arc_cost * (err * err - left * left)
        theta += err - left
        heading = _wrapped(heading + err - left)
        t += dt
    knot_t[n], knot_s[n], knot_yaw[n] = t, reach, theta
    n += 1
    for k in range(k_n):
        if arc[k] >= reach:
            vertex_t[k] = t
    return arc, vertex_t, knot_t[:n], knot_s[:n], knot_yaw[:n]


@njit(cache=True)
def _interp_clamped(xs, ys, x):  # pragma: no cover - compiled
    """``ys`` at ``x`` interpolated over non-decreasing ``xs`` (the last of equal xs wins), clamped at the ends."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    i = np.searchsorted(xs, x, side="right") - 1
    span = xs[i + 1] - xs[i]
    return ys[i] + (ys[i + 1] - ys[i]) * ((x - xs[i]) / span if span > 0 else 1.0)


@njit(cache=True)
def _first_time_at(knot_s, knot_t, s):  # pragma: no cover - compiled
    """The first knot time at which the arc reaches ``s``, interpolated; the last time beyond the end."""
    n = knot_s.shape[0]
    if s <= knot_s[0]:
        return knot_t[0]
    if s >= knot_s[n - 1]:
        return knot_t[n - 1]
    i = np.searchsorted(knot_s, s, side="left")  # knot_s[i - 1] < s <= knot_s[i]
    span = knot_s[i] - knot_s[i - 1]
    return knot_t[i - 1] + (knot_t[i] - knot_t[i - 1]) * (s - knot_s[i - 1]) / span


@njit(cache=True)
def _poses_at(pts, arc, knot_t, knot_s, knot_yaw, times):  # pragma: no cover - compiled
    out = np.empty((times.shape[0], 3))
    k_n = pts.shape[0]
    for i in range(times.shape[0]):
        s = _interp_clamped(knot_t, knot_s, times[i])
        yaw = _interp_clamped(knot_t, knot_yaw, times[i])
        if k_n == 1 or s <= 0.0:
            out[i, 0], out[i, 1] = pts[0, 0], pts[0, 1]
        else:
            j = min(np.searchsorted(arc, s, side="right") - 1, k_n - 2)
            span = arc[j + 1] - arc[j]
            f = min((s - arc[j]) / span, 1.0) if span > 0 else 1.0
            out[i, 0] = pts[j, 0] + f * (pts[j + 1, 0] - pts[j, 0])
            out[i, 1] = pts[j, 1] + f * (pts[j + 1, 1] - pts[j, 1])
        out[i, 2] = _wrapped(yaw)
    return out
