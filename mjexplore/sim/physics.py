"""`Simulation`: owns MjData; steps the physics with wheel commands, scans at the LiDAR rate, tracks truth.

The physics steps ``World.physics_model``, which carries no rangefinders: MuJoCo would evaluate them (and
update their sites) on every ``mj_step``. Once per LiDAR period a `LidarRig` poses the robots' rings from
the physics state and reads them, so LiDAR cost scales with the scan rate rather than the physics rate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit

from mjexplore.errors import PhysicsError
from mjexplore.sim.lidar import LidarNoise, Scan, make_scan
from mjexplore.sim.rig import LidarRig
from mjexplore.maps.grid import world_to_cell_affine
from mjexplore.world.spawn import Pose2D
from mjexplore.validation import require_nonnegative, require_positive
from mjexplore.world.builder import World


@dataclass(frozen=True)
class OdometryNoise:
    """Wheel-odometry drift (Thrun's motion model): noise grows with distance and rotation.

    With both zero the odometry is exact wheel dead-reckoning (still drifts if wheels slip).
    """

    trans_sigma_frac: float = 0.0
    """Std of the translation error per metre driven."""
    rot_sigma_frac: float = 0.0
    """Std of the heading error per radian turned (plus the same per metre driven, scaled by 0.1)."""

    def __post_init__(self) -> None:
        require_nonnegative(self, "trans_sigma_frac", "rot_sigma_frac")


@dataclass(frozen=True)
class SimConfig:
    """Sensing options of a simulation run."""

    lidar_noise: LidarNoise = field(default_factory=LidarNoise)
    pose_source: str = "truth"
    """Pose attached to scans: "truth" (perfect localisation, as in the paper) or "odometry"."""
    odometry_noise: OdometryNoise = field(default_factory=OdometryNoise)
    max_tilt_rad: float = 0.6
    """A robot tilted more than this (about 34 degrees) has flipped."""
    collision_gap_s: float = 1.0
    """Contact that resumes within this time of the last one is the same collision (scraping flickers)."""

    def __post_init__(self) -> None:
        if self.pose_source not in ("truth", "odometry"):
            raise ValueError(f"SimConfig.pose_source must be 'truth' or 'odometry', got {self.pose_source!r}")
        require_positive(self, "max_tilt_rad")
        require_nonnegative(self, "collision_gap_s")


def start_poses(world: World, poses: list[Pose2D] | None) -> list[Pose2D]:
    """A reset's poses: ``poses``, or the world's start poses; ValueError unless there is one per robot."""
    poses = list(world.start_poses if poses is None else poses)
    if len(poses) != world.n_robots:
        raise ValueError(f"{len(poses)} poses for {world.n_robots} robots")
    return poses


def odometry_step(odometry: np.ndarray, ds: np.ndarray, dth: np.ndarray, noise: OdometryNoise,
                  rng: np.random.Generator) -> None:
    """Advance (N, 3) dead-reckoned poses in place by travelled ``ds`` and turned ``dth``, with `OdometryNoise`.

    Thrun's motion model: the noise grows with the distance driven and the angle turned. Both backends use it.
    """
    if noise.trans_sigma_frac > 0 or noise.rot_sigma_frac > 0:
        ds = ds + rng.standard_normal(ds.shape) * noise.trans_sigma_frac * np.abs(ds)
        dth = dth + rng.standard_normal(dth.shape) * noise.rot_sigma_frac * (np.abs(dth) + 0.1 * np.abs(ds))
    mid = odometry[:, 2] + 0.5 * dth
    odometry[:, 0] += ds * np.cos(mid)
    odometry[:, 1] += ds * np.sin(mid)
    odometry[:, 2] = np.arctan2(np.sin(odometry[:, 2] + dth), np.cos(odometry[:, 2] + dth))


@njit(cache=True)
def _dead_reckon(qpos, wheel_qpos, last_wheels, wheel_r, track, odometry):
    """`odometry_step` without noise from the wheel angles in ``qpos`` (``last_wheels`` then updated), heading
    left unwrapped: the caller wraps it."""
    for i in range(odometry.shape[0]):
        dl = (qpos[wheel_qpos[i, 0]] - last_wheels[i, 0]) * wheel_r
        dr = (qpos[wheel_qpos[i, 1]] - last_wheels[i, 1]) * wheel_r
        last_wheels[i, 0] = qpos[wheel_qpos[i, 0]]
        last_wheels[i, 1] = qpos[wheel_qpos[i, 1]]
        ds = 0.5 * (dl + dr)
        dth = (dr - dl) / track
        mid = odometry[i, 2] + 0.5 * dth
        odometry[i, 0] += ds * np.cos(mid)
        odometry[i, 1] += ds * np.sin(mid)
        odometry[i, 2] += dth


_NAN, _FLIPPED, _AIRBORNE, _IN_WALL = 1, 2, 3, 4


@njit(cache=True)
def _trouble(qpos, qvel, xpos, xmat, bases, occupied, p00, inverse, wheel_r, cos_max_tilt):
    """(code, robot) of the first physics trouble (0 when healthy): NaN state, a flipped or airborne robot,
    a robot whose centre is on a wall cell or off the map (cells by `world_to_cell_affine`'s ``p00`` and
    ``inverse``). One compiled pass, run after every chunk of steps."""
    for k in range(qpos.shape[0]):
        if not np.isfinite(qpos[k]):
            return _NAN, -1
    for k in range(qvel.shape[0]):
        if not np.isfinite(qvel[k]):
            return _NAN, -1
    h, w = occupied.shape
    for i in range(bases.shape[0]):
        b = bases[i]
        if xmat[b, 8] < cos_max_tilt:
            return _FLIPPED, i
        z = xpos[b, 2]
        if z > wheel_r + 0.25 or z < wheel_r - 0.1:
            return _AIRBORNE, i
        dx, dy = xpos[b, 0] - p00[0], xpos[b, 1] - p00[1]
        row = int(np.floor(inverse[0, 0] * dx + inverse[0, 1] * dy + 0.5))
        col = int(np.floor(inverse[1, 0] * dx + inverse[1, 1] * dy + 0.5))
        if row < 0 or row >= h or col < 0 or col >= w or occupied[row, col]:
            return _IN_WALL, i
    return 0, -1


@njit(cache=True)
def _mark_touching(contact_geoms, owner, touching):
    """Sets ``touching`` to the robots in a contact with a wall (owner -1) or another robot; the floor (-2) and a
    robot's own geoms do not count."""
    touching[:] = False
    for k in range(contact_geoms.shape[0]):
        a, b = owner[contact_geoms[k, 0]], owner[contact_geoms[k, 1]]
        if a == -2 or b == -2 or a == b:
            continue
        if a >= 0:
            touching[a] = True
        if b >= 0:
            touching[b] = True


@njit(cache=True)
def count_onsets(touching, now, gap_s, last_contact_s, collisions):
    """Counts a collision for each touching robot whose last contact ended more than ``gap_s`` ago, and
    stamps the touching robots' contact time (both backends debounce contacts this way)."""
    for i in range(touching.shape[0]):
        if touching[i]:
            if now - last_contact_s[i] > gap_s:
                collisions[i] += 1
            last_contact_s[i] = now


def _base_poses(xpos, xmat, bases, last_xy, distance, poses):
    """(x, y, yaw) of each robot base into ``poses``; adds the planar distance from ``last_xy`` (then
    updated) to ``distance``."""
    _base_xy(xpos, bases, last_xy, distance, poses)
    poses[:, 2] = np.arctan2(xmat[bases, 3], xmat[bases, 0])  # numpy's atan2, not libm's: same bits as ever


@njit(cache=True)
def _base_xy(xpos, bases, last_xy, distance, poses):
    for i in range(bases.shape[0]):
        b = bases[i]
        x, y = xpos[b, 0], xpos[b, 1]
        distance[i] += np.sqrt((x - last_xy[i, 0]) ** 2 + (y - last_xy[i, 1]) ** 2)
        last_xy[i, 0] = x
        last_xy[i, 1] = y
        poses[i, 0] = x
        poses[i, 1] = y


class Simulation:
    """The physics of one world: reset, step with wheel commands, scans, truth, odometry, collisions."""

    def __init__(self, world: World, config: SimConfig = SimConfig(), seed: int = 0):
        self.world = world
        self.config = config
        self.model = world.physics_model
        self.data = mujoco.MjData(self.model)
        self._seed = seed
        self.lidar_wall_s = 0.0
        """Wall seconds spent in the sweeps of `step` (the stage timing of `Exploration` reads it)."""
        n = world.n_robots
        self._act = np.array([h.actuators for h in world.robots], dtype=np.int64).reshape(n, 2)
        self._wheel_qpos = np.array([h.wheel_qpos_adr for h in world.robots], dtype=np.int64).reshape(n, 2)
        self._base = np.array([h.base_body for h in world.robots], dtype=np.int64)
        # Owner of each geom: robot index, or -1 for walls/static, -2 for the floor (contacts ignored).
        owner = np.full(self.model.ngeom, -1, dtype=np.int64)
        for h in world.robots:
            owner[list(h.geom_ids)] = h.index
        floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        if floor >= 0:
            owner[floor] = -2
        self._geom_owner = owner
        self._scan_period_steps = max(1, int(round(world.lidar.period_s / self.model.opt.timestep)))
        self._affine = world_to_cell_affine(world.grid)
        self._cos_max_tilt = float(np.cos(config.max_tilt_rad))
        self.lidar_rig = LidarRig(world)
        self.reset()

    # ----------------------------------------------------------------------------------------- state
    def reset(self, poses: list[Pose2D] | None = None, seed: int | None = None) -> list[Scan]:
        """Put robots at ``poses`` (default: the world's start poses), at rest; return the first scans."""
        poses = start_poses(self.world, poses)
        if seed is not None:
            self._seed = seed
        self.rng = np.random.default_rng(self._seed)
        mujoco.mj_resetData(self.model, self.data)
        for h, p in zip(self.world.robots, poses):
            a = h.qpos_adr
            self.data.qpos[a : a + 3] = (p[0], p[1], self.world.robot_params.wheel_radius_m)
            self.data.qpos[a + 3 : a + 7] = (np.cos(p[2] / 2), 0.0, 0.0, np.sin(p[2] / 2))
        mujoco.mj_forward(self.model, self.data)
        self._steps_since_scan = 0
        self.collisions = np.zeros(self.world.n_robots, dtype=np.int64)
        self._last_contact_s = np.full(self.world.n_robots, -np.inf)
        self._touching = np.zeros(self.world.n_robots, dtype=np.bool_)
        self.distance_m = np.zeros(self.world.n_robots)
        self._poses = np.zeros((self.world.n_robots, 3))
        self._last_xy = np.zeros((self.world.n_robots, 2))
        _base_poses(self.data.xpos, self.data.xmat, self._base, self._last_xy, np.zeros(self.world.n_robots),
                    self._poses)
        self._last_wheels = self.data.qpos[self._wheel_qpos].copy()
        self.odometry = np.array([list(p) for p in poses], dtype=np.float64).reshape(-1, 3)
        self.scans = self.scan()
        return self.scans

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def true_poses(self) -> np.ndarray:
        """(N, 3) float64 ground-truth (x, y, yaw) of every robot base (a copy of those of the latest step)."""
        return self._poses.copy()

    def estimated_poses(self) -> np.ndarray:
        """(N, 3) poses the robots believe they have (truth, or odometry when so configured)."""
        return self.odometry.copy() if self.config.pose_source == "odometry" else self.true_poses()

    # ------------------------------------------------------------------------------------------ step
    def step(self, wheel_speeds: np.ndarray, duration_s: float, lidar: bool = True) -> list[list[Scan]]:
        """Hold wheel speed commands for ``duration_s`` of simulated time.

        Args:
            wheel_speeds: (N, 2) float wheel speed targets in rad/s (left, right), clipped to the motors' range.
            duration_s: simulated seconds; rounded to whole physics steps (at least one).
            lidar: False skips the sweeps (bare physics, for benchmarks and for backends that scan themselves).

        Returns:
            The scans taken meanwhile, one list of N scans per LiDAR sweep (usually ``duration * rate``).

        Raises:
            PhysicsError: NaN state, a flipped or airborne robot, or a robot inside a wall.
        """
        cmd = np.asarray(wheel_speeds, dtype=np.float64).reshape(self.world.n_robots, 2)
        if not np.isfinite(cmd).all():
            raise ValueError(f"wheel speeds must be finite, got {cmd.tolist()}")
        self.data.ctrl[self._act.reshape(-1)] = cmd.reshape(-1)
        remaining = max(1, int(round(duration_s / self.model.opt.timestep)))
        sweeps: list[list[Scan]] = []
        while remaining > 0:
            k = min(remaining, self._scan_period_steps - self._steps_since_scan)
            mujoco.mj_step(self.model, self.data, nstep=k)
            # mj_step leaves xpos/xmat at the start of its last step; poses, health checks and renders want
            # the state that qpos now holds (the LiDAR rig computes its own kinematics from qpos).
            mujoco.mj_kinematics(self.model, self.data)
            remaining -= k
            self._steps_since_scan += k
            self._after_physics()
            if self._steps_since_scan >= self._scan_period_steps:
                self._steps_since_scan = 0
                if not lidar:
                    continue
                t0 = time.perf_counter()
                self.scans = self.scan()
                self.lidar_wall_s += time.perf_counter() - t0
                sweeps.append(self.scans)
        return sweeps

    def _after_physics(self) -> None:
        """Bookkeeping after a chunk of steps: health checks, distance, odometry, collision onsets."""
        d = self.data
        r = self.world.robot_params.wheel_radius_m
        g = self.world.grid
        code, i = _trouble(d.qpos, d.qvel, d.xpos, d.xmat, self._base, g.occupied, *self._affine, r,
                           self._cos_max_tilt)
        if code:  # the poses read back are those of the failed state; distance stops at the last healthy chunk
            _base_poses(d.xpos, d.xmat, self._base, self._last_xy.copy(), self.distance_m.copy(), self._poses)
            self._raise_trouble(code, i)
        _base_poses(d.xpos, d.xmat, self._base, self._last_xy, self.distance_m, self._poses)
        self._update_odometry()
        self._count_collisions()

    def _raise_trouble(self, code: int, i: int) -> None:
        d = self.data
        if code == _NAN:
            raise PhysicsError(f"simulation state became NaN/inf at t={d.time:.2f} s")
        if code == _FLIPPED:
            tilt = np.degrees(np.arccos(np.clip(d.xmat[self._base[i], 8], -1.0, 1.0)))
            raise PhysicsError(f"robot {i} flipped at t={d.time:.2f} s (tilt {tilt:.0f} deg)")
        if code == _AIRBORNE:
            raise PhysicsError(f"robot {i} left the floor at t={d.time:.2f} s (base height {d.xpos[self._base[i], 2]:.2f} m)")
        x, y = d.xpos[self._base[i], :2]
        raise PhysicsError(f"robot {i} is inside a wall at ({x:.2f}, {y:.2f}), t={d.time:.2f} s")

    def _update_odometry(self) -> None:
        rp = self.world.robot_params
        noise = self.config.odometry_noise
        if noise.trans_sigma_frac == 0 and noise.rot_sigma_frac == 0:  # exact dead-reckoning: one compiled pass
            _dead_reckon(self.data.qpos, self._wheel_qpos, self._last_wheels, rp.wheel_radius_m, rp.track_width_m,
                         self.odometry)
            yaw = self.odometry[:, 2]
            self.odometry[:, 2] = np.arctan2(np.sin(yaw), np.cos(yaw))  # numpy's atan2, as `odometry_step`'s
            return
        wheels = self.data.qpos[self._wheel_qpos]
        dl, dr = (wheels - self._last_wheels).T * rp.wheel_radius_m
        self._last_wheels = wheels.copy()
        ds = 0.5 * (dl + dr)
        dth = (dr - dl) / rp.track_width_m
        odometry_step(self.odometry, ds, dth, noise, self.rng)

    def _count_collisions(self) -> None:
        d = self.data
        _mark_touching(d.contact.geom[:d.ncon], self._geom_owner, self._touching)
        count_onsets(self._touching, d.time, self.config.collision_gap_s, self._last_contact_s, self.collisions)

    # ------------------------------------------------------------------------------------------ scan
    def refresh_scans(self, robots: np.ndarray) -> list[list[Scan | None]]:
        """Sweeps that bring the scans of ``robots`` up to their current poses before a decision: none here,
        where every robot scans every LiDAR period (`KinematicSimulation`'s distance mode needs them)."""
        return []

    def scan(self) -> list[Scan]:
        """One LiDAR sweep for every robot at the current state: the rangefinders of `LidarRig`."""
        raw = self.lidar_rig.rangefinders(self.data.qpos)
        poses = self.estimated_poses()
        lidar = self.world.lidar
        noise = self.config.lidar_noise
        t = self.time_s
        return [make_scan(raw[i], lidar, tuple(poses[i]), t, noise, self.rng) for i in range(self.world.n_robots)]
