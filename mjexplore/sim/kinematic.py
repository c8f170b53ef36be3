"""`KinematicSimulation`: the same interface as `Simulation`, with robots moved along their commanded arcs.

A speed lever for training, not a second reference: there is no dynamics (no ``mj_step``). Each robot
follows the unicycle arc of its commanded twist within the robot's speed and turn limits; its pose is
written into MjData of ``World.physics_model`` (the free joint's qpos, then ``mj_kinematics``), so a
`TopDownRenderer` can draw the data, and the LiDAR is the robots' own rangefinders, read by the same
`LidarRig` as `Simulation`'s against the same wall geoms.
Walls and teammates block motion: a move that would put a robot's disc into a wall cell of the truth grid
or into another robot's disc is cut short or slid along, and counted like a contact onset in `Simulation`.

Physics stays the default; compare with it (``benchmarks/bench_backends.py``) before trusting a result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from mjexplore.sim.lidar import Scan, make_scan
from mjexplore.maps.grid import GridMap
from mjexplore.sim.rig import LidarRig
from mjexplore.sim.physics import SimConfig, count_onsets, odometry_step, start_poses
from mjexplore.world.spawn import Pose2D
from mjexplore.world.builder import World

SCAN_MODES = ("rate", "distance")


@dataclass(frozen=True)
class KinematicConfig:
    """Options of the kinematic backend (the sensing options stay in `SimConfig`)."""

    scan_mode: str = "rate"
    """"rate": every robot scans every LiDAR period, as in `Simulation`. "distance": at a LiDAR period a
    robot scans only if it moved ``scan_distance_m`` or turned ``scan_turn_rad`` since its last scan, or
    ``max_scan_interval_s`` passed; the others' entries in that sweep are None."""
    scan_distance_m: float = 1.0
    """Straight-line displacement since a robot's last scan that makes it scan again ("distance" mode).
    ``python benchmarks/bench_backends.py`` measures the completion-time gap to physics for a setting
    (``benchmarks/results/backends.json``). Every robot also scans before each decision (`refresh_scans`),
    which is what keeps a metre between scans close to physics (docs/performance.md)."""
    scan_turn_rad: float = 0.5
    """Heading change since the last scan that makes a robot scan again (inf: never for turning; a full
    360-degree ring sees little new when it turns in place)."""
    max_scan_interval_s: float = 5.0
    """A robot scans at least this often even when standing still ("distance" mode)."""
    integration_dt_s: float = 0.05
    """Longest arc integrated at once. Arcs are exact; this is the granularity of the collision check
    (a robot at full speed moves 5 cm, far less than its radius, so it cannot jump through a wall)."""
    max_accel_mps2: float = np.inf
    """Linear acceleration limit; inf: the twist follows the command at once. The physics robot reaches
    1 m/s from rest in about 0.2 s (about 5 m/s^2, its wheel torque limit)."""
    max_angular_accel_radps2: float = np.inf
    """Angular acceleration limit; inf: at once (the physics robot reaches 2 rad/s in about 0.05 s)."""
    contact_bisections: int = 8
    """Halvings used to find how far a blocked robot gets before it touches the wall (2^-8 of a substep)."""

    def __post_init__(self) -> None:
        if self.scan_mode not in SCAN_MODES:
            raise ValueError(f"KinematicConfig.scan_mode must be one of {SCAN_MODES}, got {self.scan_mode!r}")
        from mjexplore.validation import require_int, require_positive

        # inf disables a scan trigger or an acceleration limit; the integration step must be a real step.
        require_positive(self, "scan_distance_m", "scan_turn_rad", "max_scan_interval_s", "max_accel_mps2",
                         "max_angular_accel_radps2", allow_inf=True)
        require_positive(self, "integration_dt_s")
        require_int(self, "contact_bisections", minimum=0)


# --------------------------------------------------------------------------------- pure algorithms
def wall_clearance(grid: GridMap, xy: np.ndarray, reach_m: float) -> np.ndarray:
    """Exact distance from points to the nearest wall cell (a square), capped at ``reach_m``.

    Only the cells within ``reach_m`` of each point are looked at, so the cost does not grow with the map.
    Cells outside the map count as walls.

    Args:
        xy: (N, 2) float64 world points.

    Returns:
        (N,) float64 distances in metres; 0 for a point inside a wall cell.
    """
    xy = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    ox, oy = grid.origin_xy_m
    out = np.empty(len(xy))
    for i in range(len(xy)):
        out[i] = _point_clearance(grid.occupied, float(grid.cell_size_m), float(ox), float(oy), xy[i, 0], xy[i, 1],
                                  float(reach_m))
    return out


@njit(cache=True)
def _nearest_wall(occupied, cell, ox, oy, px, py, reach):
    """(distance, x, y) of the nearest point of a wall cell (or of the outside of the map) to (px, py);
    ``reach`` and the point itself when nothing is nearer than ``reach``."""
    h, w = occupied.shape
    best = reach * reach
    qx, qy = px, py
    c0 = int(np.floor((px - reach - ox) / cell))
    c1 = int(np.floor((px + reach - ox) / cell))
    u0 = int(np.floor((py - reach - oy) / cell))  # rows counted from the bottom of the map
    u1 = int(np.floor((py + reach - oy) / cell))
    for u in range(u0, u1 + 1):
        y_lo = oy + u * cell
        ny = min(max(py, y_lo), y_lo + cell)
        row = h - 1 - u
        for c in range(c0, c1 + 1):
            if 0 <= row < h and 0 <= c < w and not occupied[row, c]:
                continue
            x_lo = ox + c * cell
            nx = min(max(px, x_lo), x_lo + cell)
            d2 = (nx - px) ** 2 + (ny - py) ** 2
            if d2 < best:
                best = d2
                qx, qy = nx, ny
    return np.sqrt(best), qx, qy


@njit(cache=True)
def _point_clearance(occupied, cell, ox, oy, px, py, reach):
    return _nearest_wall(occupied, cell, ox, oy, px, py, reach)[0]


@njit(cache=True)
def _slide(occupied, cell, ox, oy, x, y, rx, ry, reach, lim, bisections):
    """From (x, y), touching a wall, the end of the move (rx, ry) with its part into the wall dropped, as a
    contact lets a body slide along a wall; cut short (bisection) where it would go deeper into another."""
    d, qx, qy = _nearest_wall(occupied, cell, ox, oy, x, y, reach)
    if d <= 0.0 or d >= reach:
        return x, y
    nx, ny = (x - qx) / d, (y - qy) / d  # from the wall to the disc centre
    into = rx * nx + ry * ny
    if into < 0.0:
        rx -= into * nx
        ry -= into * ny
    floor = min(lim, d)
    lo, hi = 0.0, 1.0
    if _point_clearance(occupied, cell, ox, oy, x + rx, y + ry, reach) >= floor:
        lo = 1.0
    else:
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            if _point_clearance(occupied, cell, ox, oy, x + mid * rx, y + mid * ry, reach) >= floor:
                lo = mid
            else:
                hi = mid
    return x + lo * rx, y + lo * ry


@njit(cache=True)
def _arc_end(x, y, yaw, v, w, dt):
    """End point of a unicycle arc, exactly: the chord ``v dt sinc(w dt / 2)`` along the mean heading."""
    half = 0.5 * w * dt
    chord = v * dt * (np.sin(half) / half if abs(half) > 1e-9 else 1.0)
    return x + chord * np.cos(yaw + half), y + chord * np.sin(yaw + half)


@njit(cache=True)
def advance_discs(pose, twist, dt, occupied, cell, ox, oy, radius, bisections, travelled, blocked):
    """Move unicycle discs along their arcs for ``dt``, stopped and slid by walls and by each other.

    A disc whose arc ends inside a wall (and deeper than it started) goes as far as it can (found by
    bisection), then slides along the wall with the rest of the move less its part into the wall (as a
    contact lets a robot scrape along a wall instead of sticking to it), and keeps its full turn; a disc
    that would end closer than ``2 radius`` to another (and closer than before) slides past it with its move
    less its part towards the other, or does not translate where that is still too close. Grid convention as
    `GridMap` (row 0 at the top).

    Args:
        pose: (N, 3) float64 (x, y, yaw), advanced in place (yaw not wrapped).
        twist: (N, 2) float64 (v m/s, w rad/s) held over ``dt``.
        occupied: (H, W) bool truth grid; ``cell``, ``ox``, ``oy``: its cell size and origin.
        travelled: (N,) float64 out, signed arc length driven.
        blocked: (N,) bool out, True where the motion was cut short.
    """
    n = pose.shape[0]
    reach = radius * 1.01 + 1e-6
    lim = radius - 1e-9
    x1 = np.empty(n)
    y1 = np.empty(n)
    for i in range(n):
        x, y, yaw = pose[i, 0], pose[i, 1], pose[i, 2]
        v, w = twist[i, 0], twist[i, 1]
        ex, ey = _arc_end(x, y, yaw, v, w, dt)
        blocked[i] = False
        travelled[i] = v * dt
        c1 = _point_clearance(occupied, cell, ox, oy, ex, ey, reach)
        if c1 < lim and c1 < _point_clearance(occupied, cell, ox, oy, x, y, reach):
            blocked[i] = True
            lo, hi = 0.0, 1.0
            for _ in range(bisections):
                mid = 0.5 * (lo + hi)
                mx, my = _arc_end(x, y, yaw, v, w, mid * dt)
                if _point_clearance(occupied, cell, ox, oy, mx, my, reach) >= lim:
                    lo = mid
                else:
                    hi = mid
            fx, fy = ex, ey  # the arc's full end
            ex, ey = _arc_end(x, y, yaw, v, w, lo * dt)
            sx, sy = _slide(occupied, cell, ox, oy, ex, ey, fx - ex, fy - ey, reach, lim, bisections)
            slid = np.sqrt((sx - ex) ** 2 + (sy - ey) ** 2)
            ex, ey = sx, sy
            travelled[i] = v * dt * lo + (slid if v >= 0 else -slid)
        x1[i] = ex
        y1[i] = ey
    # Teammates: a mover that ends too close to another (and closer than it was) slides past it once, its move
    # less its part towards the other (as two pushing discs would), then reverts if that is still too close or
    # would take it deeper into a wall. A few passes settle, since reverting only restores positions that were
    # acceptable before. Without the slide two robots meeting nose to nose in a corridor stood forever.
    gap2 = 4.0 * radius * radius
    stay = np.zeros(n, dtype=np.bool_)
    slid = np.zeros(n, dtype=np.bool_)
    for _ in range(2 * n + 1):
        changed = False
        for i in range(n):
            if stay[i]:
                continue
            for j in range(n):
                if j == i:
                    continue
                xj = pose[j, 0] if stay[j] else x1[j]
                yj = pose[j, 1] if stay[j] else y1[j]
                d1 = (x1[i] - xj) ** 2 + (y1[i] - yj) ** 2
                d0 = (pose[i, 0] - pose[j, 0]) ** 2 + (pose[i, 1] - pose[j, 1]) ** 2
                if d1 < gap2 and d1 < d0 - 1e-12:
                    changed = True
                    if not slid[i] and d0 > 0.0:
                        slid[i] = True
                        blocked[i] = True
                        nx = (pose[i, 0] - pose[j, 0]) / np.sqrt(d0)  # from the other to this disc
                        ny = (pose[i, 1] - pose[j, 1]) / np.sqrt(d0)
                        mx, my = x1[i] - pose[i, 0], y1[i] - pose[i, 1]
                        into = mx * nx + my * ny
                        if into < 0.0:
                            mx -= into * nx
                            my -= into * ny
                        sx, sy = pose[i, 0] + mx, pose[i, 1] + my
                        c = _point_clearance(occupied, cell, ox, oy, sx, sy, reach)
                        if c >= lim or c >= _point_clearance(occupied, cell, ox, oy, pose[i, 0], pose[i, 1], reach):
                            x1[i], y1[i] = sx, sy
                            travelled[i] = np.sqrt(mx * mx + my * my) * (1.0 if travelled[i] >= 0 else -1.0)
                            break
                    stay[i] = True
                    break
        if not changed:
            break
    for i in range(n):
        if stay[i]:
            blocked[i] = True
            travelled[i] = 0.0
        else:
            pose[i, 0] = x1[i]
            pose[i, 1] = y1[i]
        pose[i, 2] += twist[i, 1] * dt


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


@njit(cache=True)
def _roll_wheels(ds, twist, h, half_track, wheel_r, wheel_qpos, distance, chunk_motion, qpos):
    """After a substep of ``h`` s in which each robot drove ``ds`` and turned ``twist[:, 1] * h``: its distance,
    its motion since the last odometry update, and its wheels' angles in ``qpos`` (as rolling without slip)."""
    for i in range(ds.shape[0]):
        dth = twist[i, 1] * h
        distance[i] += abs(ds[i])
        chunk_motion[i, 0] += ds[i]
        chunk_motion[i, 1] += dth
        qpos[wheel_qpos[i, 0]] += (ds[i] - dth * half_track) / wheel_r
        qpos[wheel_qpos[i, 1]] += (ds[i] + dth * half_track) / wheel_r


@njit(cache=True)
def _commanded_twist(cmd, max_wheel, wheel_r, track, max_speed, max_turn, target):
    """Wheel commands clipped to the motors' range (in place), and the body twist they ask for clipped to the
    robot's speed and turn limits into ``target`` (`RobotParams.twist`'s formula)."""
    for i in range(cmd.shape[0]):
        left = min(max(cmd[i, 0], -max_wheel), max_wheel)
        right = min(max(cmd[i, 1], -max_wheel), max_wheel)
        cmd[i, 0] = left
        cmd[i, 1] = right
        target[i, 0] = min(max(0.5 * wheel_r * (left + right), -max_speed), max_speed)
        target[i, 1] = min(max(wheel_r * (right - left) / track, -max_turn), max_turn)


@njit(cache=True)
def _drive(ticks, ticks_now, tick_s, substep_ticks, target, instant, max_accel, pose, twist, mean, occupied, cell,
           ox, oy, radius, bisections, ds, blocked, half_track, wheel_r, wheel_qpos, distance, chunk_motion, qpos,
           gap_s, last_contact_s, collisions):
    """Advance every robot ``ticks`` timesteps along its arc in substeps of at most ``substep_ticks``, stopped and
    slid by walls and teammates (`advance_discs`); rolls the wheels and counts collision onsets. The whole loop is one
    compiled call: per-substep work from Python had been most of the backend's own cost.

    ``twist`` follows ``target`` at once (``instant``) or within ``max_accel`` (v, w) per second; a blocked robot
    (a wall or teammate cut or slid its move) loses its forward speed, so with acceleration limits robots
    scraping along walls or past each other creep. Returns the new tick count."""
    n = pose.shape[0]
    while ticks > 0:
        j = min(ticks, substep_ticks)
        h = j * tick_s
        for i in range(n):
            if instant:
                twist[i, 0] = target[i, 0]
                twist[i, 1] = target[i, 1]
                mean[i, 0] = target[i, 0]
                mean[i, 1] = target[i, 1]
            else:  # constant acceleration up to the target: the exact mean twist over the substep
                for a in range(2):
                    old = twist[i, a]
                    delta = target[i, a] - old
                    step = max_accel[a] * h
                    if abs(delta) <= step:  # reached after abs(delta) / accel (at once where the limit is inf)
                        twist[i, a] = target[i, a]
                        mean[i, a] = target[i, a] - 0.5 * delta * (abs(delta) / max_accel[a]) / h
                    else:
                        twist[i, a] = old + (step if delta > 0 else -step)
                        mean[i, a] = 0.5 * (old + twist[i, a])
        advance_discs(pose, mean, h, occupied, cell, ox, oy, radius, bisections, ds, blocked)
        for i in range(n):
            pose[i, 2] = np.arctan2(np.sin(pose[i, 2]), np.cos(pose[i, 2]))
        _roll_wheels(ds, mean, h, half_track, wheel_r, wheel_qpos, distance, chunk_motion, qpos)
        ticks_now += j
        ticks -= j
        if not instant:
            for i in range(n):
                if blocked[i]:
                    twist[i, 0] = 0.0  # a blocked robot has lost its forward speed
        count_onsets(blocked, ticks_now * tick_s, gap_s, last_contact_s, collisions)
    return ticks_now


@njit(cache=True)
def _scan_due(pose, last_scan_pose, ticks_now, last_scan_tick, distance_m, turn_rad, max_interval_ticks, due):
    """Into ``due``: robots that moved ``distance_m``, turned ``turn_rad`` or waited ``max_interval_ticks``
    since their last scan."""
    for i in range(pose.shape[0]):
        dx = pose[i, 0] - last_scan_pose[i, 0]
        dy = pose[i, 1] - last_scan_pose[i, 1]
        dyaw = pose[i, 2] - last_scan_pose[i, 2]
        turned = abs(np.arctan2(np.sin(dyaw), np.cos(dyaw)))
        due[i] = (np.sqrt(dx * dx + dy * dy) >= distance_m or turned >= turn_rad
                  or ticks_now - last_scan_tick[i] >= max_interval_ticks)


@njit(cache=True)
def pose_into_data(pose, twist, qpos_adr, qvel_adr, height, qpos, qvel):
    """Each robot's (x, y, yaw) and twist into its free joint: at ``height``, upright, moving along its heading
    (every LiDAR period: compiled)."""
    for i in range(pose.shape[0]):
        a, b = qpos_adr[i], qvel_adr[i]
        yaw = pose[i, 2]
        qpos[a] = pose[i, 0]
        qpos[a + 1] = pose[i, 1]
        qpos[a + 2] = height
        qpos[a + 3] = np.cos(yaw / 2)
        qpos[a + 4] = 0.0
        qpos[a + 5] = 0.0
        qpos[a + 6] = np.sin(yaw / 2)
        qvel[b] = twist[i, 0] * np.cos(yaw)
        qvel[b + 1] = twist[i, 0] * np.sin(yaw)
        qvel[b + 5] = twist[i, 1]


# ------------------------------------------------------------------------------------- simulation
class KinematicSimulation:
    """`Simulation`'s interface without dynamics: commanded arcs, blocked by walls and teammates.

    Differences from `Simulation`, by design:
        * Wheel commands are clipped to the motors' range, then the body twist to the robot's speed and turn
          limits, and followed at once (or within ``max_accel_*`` limits). No slip, no tilt, so no
          `PhysicsError`.
        * A robot whose move would put its disc (``body_radius_m``) into a wall stops where it touches and
          slides along the wall (it still turns); into a teammate, it slides past it, or does not move that
          substep where it cannot. Each onset of blocked motion is a collision, debounced by
          ``SimConfig.collision_gap_s`` like contacts.
        * With ``scan_mode="distance"`` a sweep holds None for robots that did not scan, and ``scans`` holds
          each robot's latest scan; `refresh_scans` brings them to the robots' poses before a decision.
        * ``odometry`` is the truth unless ``SimConfig.odometry_noise`` is set; then it integrates the
          robot's real motion with the same noise model, once per LiDAR period as `Simulation` does.
    """

    def __init__(self, world: World, config: SimConfig = SimConfig(), seed: int = 0,
                 kinematic: KinematicConfig = KinematicConfig()):
        self.world = world
        self.config = config
        self.kinematic = kinematic
        self.model = world.physics_model
        self.data = mujoco.MjData(self.model)
        self._seed = seed
        self.lidar_wall_s = 0.0
        """Wall seconds spent in the sweeps of `step` (as `Simulation.lidar_wall_s`)."""
        m = self.model
        n = world.n_robots
        self._qpos = np.array([h.qpos_adr for h in world.robots], dtype=np.int64)
        self._qvel = np.array([h.qvel_adr for h in world.robots], dtype=np.int64)
        self._wheel_qpos = np.array([h.wheel_qpos_adr for h in world.robots], dtype=np.int64).reshape(n, 2)
        self._act = np.array([h.actuators for h in world.robots], dtype=np.int64).reshape(n, 2)
        # The robots' own rings of rangefinders: the rays go where the physics LiDAR's go.
        self.lidar_rig = LidarRig(world)
        tick = float(m.opt.timestep)
        self._tick_s = tick
        self._scan_period_ticks = max(1, int(round(world.lidar.period_s / tick)))
        self._substep_ticks = max(1, int(round(kinematic.integration_dt_s / tick)))
        self._instant = np.isinf(kinematic.max_accel_mps2) and np.isinf(kinematic.max_angular_accel_radps2)
        self._cell = float(world.grid.cell_size_m)
        self._ox, self._oy = (float(v) for v in world.grid.origin_xy_m)
        self._act_flat = self._act.reshape(-1)
        self._max_accel = np.array([kinematic.max_accel_mps2, kinematic.max_angular_accel_radps2])
        self._ds = np.zeros(n)
        self._blocked = np.zeros(n, dtype=bool)
        self._target = np.zeros((n, 2))  # the twist the latest wheel commands ask for
        self._mean = np.zeros((n, 2))  # the mean twist over a substep
        self._due_mask = np.zeros(n, dtype=bool)
        self._max_interval_ticks = int(np.ceil(kinematic.max_scan_interval_s / tick)) if np.isfinite(
            kinematic.max_scan_interval_s) else np.iinfo(np.int64).max
        self.reset()

    # ----------------------------------------------------------------------------------------- state
    def reset(self, poses: list[Pose2D] | None = None, seed: int | None = None) -> list[Scan]:
        """Put robots at ``poses`` (default: the world's start poses), at rest; return the first scans."""
        poses = start_poses(self.world, poses)
        n = self.world.n_robots
        if seed is not None:
            self._seed = seed
        self.rng = np.random.default_rng(self._seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._pose = np.array([list(p) for p in poses], dtype=np.float64).reshape(n, 3)
        self._pose[:, 2] = _wrap(self._pose[:, 2])
        self._twist = np.zeros((n, 2))
        self._ticks = 0
        self._ticks_since_scan = 0
        self.collisions = np.zeros(n, dtype=np.int64)
        self._last_contact_s = np.full(n, -np.inf)
        self.distance_m = np.zeros(n)
        self.odometry = self._pose.copy()
        self._chunk_motion = np.zeros((n, 2))  # (ds, dth) since the last odometry update
        self._write_poses()
        # One full forward pass fills what mj_kinematics leaves alone, e.g. cameras for rendering.
        mujoco.mj_forward(m, d)
        self._last_scan_pose = self._pose.copy()
        self._last_scan_tick = np.zeros(n, dtype=np.int64)
        self.scans = self.scan()
        return self.scans

    @property
    def time_s(self) -> float:
        return self._ticks * self._tick_s

    def true_poses(self) -> np.ndarray:
        """(N, 3) float64 ground-truth (x, y, yaw) of every robot base."""
        return self._pose.copy()

    def estimated_poses(self) -> np.ndarray:
        """(N, 3) poses the robots believe they have (truth, or odometry when so configured)."""
        return self.odometry.copy() if self.config.pose_source == "odometry" else self.true_poses()

    def _write_poses(self) -> None:
        """Robot poses and twists into MjData (free joints at wheel height, upright)."""
        d = self.data
        pose_into_data(self._pose, self._twist, self._qpos, self._qvel, self.world.robot_params.wheel_radius_m,
                        d.qpos, d.qvel)
        d.time = self.time_s

    # ------------------------------------------------------------------------------------------ step
    def step(self, wheel_speeds: np.ndarray, duration_s: float, lidar: bool = True) -> list[list[Scan | None]]:
        """Hold wheel speed commands for ``duration_s`` of simulated time.

        Args:
            wheel_speeds: (N, 2) float wheel speeds in rad/s (left, right), clipped to the motors' range.
            duration_s: simulated seconds; rounded to whole model timesteps (at least one), as in `Simulation`.
            lidar: False skips the sweeps.

        Returns:
            One list of N entries per LiDAR period at which someone scanned. In "rate" mode every period and
            every entry is a `Scan`; in "distance" mode an entry is None for a robot that did not scan then.
        """
        n = self.world.n_robots
        cmd = np.array(wheel_speeds, dtype=np.float64).reshape(n, 2)  # a copy: clipped in place
        if not np.isfinite(cmd).all():
            raise ValueError(f"wheel speeds must be finite, got {cmd.tolist()}")
        rp = self.world.robot_params
        _commanded_twist(cmd, rp.max_wheel_speed_radps, rp.wheel_radius_m, rp.track_width_m, rp.max_speed_mps,
                         rp.max_turn_rate_radps, self._target)
        self.data.ctrl[self._act_flat] = cmd.reshape(-1)
        remaining = max(1, int(round(duration_s / self._tick_s)))
        sweeps: list[list[Scan | None]] = []
        while remaining > 0:
            k = min(remaining, self._scan_period_ticks - self._ticks_since_scan)
            self._move(k)
            remaining -= k
            self._ticks_since_scan += k
            self._update_odometry()
            if self._ticks_since_scan >= self._scan_period_ticks:
                self._ticks_since_scan = 0
                if lidar:
                    sweep = self._sweep()
                    if sweep is not None:
                        sweeps.append(sweep)
        self._write_poses()
        mujoco.mj_kinematics(self.model, self.data)
        return sweeps

    def _move(self, ticks: int) -> None:
        """Advance every robot by ``ticks`` timesteps towards `_target`, stopped and slid by walls and teammates."""
        rp = self.world.robot_params
        grid = self.world.grid
        self._ticks = _drive(ticks, self._ticks, self._tick_s, self._substep_ticks, self._target, self._instant,
                             self._max_accel, self._pose, self._twist, self._mean, grid.occupied, self._cell,
                             self._ox, self._oy, rp.body_radius_m, self.kinematic.contact_bisections, self._ds,
                             self._blocked, 0.5 * rp.track_width_m, rp.wheel_radius_m, self._wheel_qpos,
                             self.distance_m, self._chunk_motion, self.data.qpos, self.config.collision_gap_s,
                             self._last_contact_s, self.collisions)

    def _update_odometry(self) -> None:
        noise = self.config.odometry_noise
        if noise.trans_sigma_frac > 0 or noise.rot_sigma_frac > 0:
            odometry_step(self.odometry, self._chunk_motion[:, 0], self._chunk_motion[:, 1], noise, self.rng)
        else:
            self.odometry[:] = self._pose
        self._chunk_motion[:] = 0.0

    # ------------------------------------------------------------------------------------------ scan
    def _due(self) -> np.ndarray:
        """(N,) bool: robots that scan at this LiDAR period (a buffer reused by the next call)."""
        if self.kinematic.scan_mode == "rate":
            self._due_mask[:] = True
        else:
            kc = self.kinematic
            _scan_due(self._pose, self._last_scan_pose, self._ticks, self._last_scan_tick, kc.scan_distance_m,
                      kc.scan_turn_rad, self._max_interval_ticks, self._due_mask)
        return self._due_mask

    def _sweep(self) -> list[Scan | None] | None:
        due = self._due()
        if not due.any():
            return None
        self._write_poses()
        t0 = time.perf_counter()
        scans = self._scan_robots(np.flatnonzero(due))
        self.lidar_wall_s += time.perf_counter() - t0
        return self._sweep_of(scans)

    def _sweep_of(self, scans: dict[int, Scan]) -> list[Scan | None]:
        """The sweep entries of new ``scans`` (None for the robots that did not scan), kept as their latest."""
        sweep: list[Scan | None] = [None] * self.world.n_robots
        latest = list(self.scans)
        for i, s in scans.items():
            sweep[i] = latest[i] = s
        self.scans = latest
        return sweep

    def refresh_scans(self, robots: np.ndarray) -> list[list[Scan | None]]:
        """In "distance" mode, a sweep of those of ``robots`` (indices) that moved or turned since their last scan (their
        entries, None for the others), so that a decision reads maps as fresh as `Simulation`'s (a LiDAR
        period old at most); ``[]`` when none did, and always in "rate" mode. The runner asks for it before
        every decision.

        Without it a robot that arrived at a frontier up to ``scan_distance_m`` after its last scan has not seen
        that frontier's last corner, and the team gives up frontiers it has in fact reached.
        """
        if self.kinematic.scan_mode == "rate":
            return []
        robots = np.asarray(robots, dtype=np.int64).reshape(-1)
        # Moved or turned at all; not bitwise, as every substep rewraps the heading, which can change its last bit.
        delta = self._pose[robots] - self._last_scan_pose[robots]
        moved = (np.hypot(delta[:, 0], delta[:, 1]) > 1e-9) | (np.abs(_wrap(delta[:, 2])) > 1e-9)
        if not moved.any():
            return []
        self._write_poses()
        t0 = time.perf_counter()
        scans = self._scan_robots(robots[moved])
        self.lidar_wall_s += time.perf_counter() - t0
        return [self._sweep_of(scans)]

    def scan(self) -> list[Scan]:
        """One LiDAR sweep for every robot at the current state (also resets the "distance" triggers)."""
        self._write_poses()
        scans = self._scan_robots(np.arange(self.world.n_robots))
        return [scans[i] for i in range(self.world.n_robots)]

    def _scan_robots(self, robots: np.ndarray) -> dict[int, Scan]:
        """Scans of ``robots`` (indices) at the current state, keyed by robot index.

        The robots' own rangefinders (`LidarRig`), read for those that scan.
        """
        raws = self.lidar_rig.rangefinders(self.data.qpos, robots)
        lidar = self.world.lidar
        noise = self.config.lidar_noise
        poses = self.estimated_poses()
        out: dict[int, Scan] = {}
        for i in robots:
            out[int(i)] = make_scan(raws[int(i)], lidar, tuple(poses[i]), self.time_s, noise, self.rng)
        self._last_scan_pose[robots] = self._pose[robots]
        self._last_scan_tick[robots] = self._ticks
        return out
