"""`EventSimulation`: robots that follow their A* paths on a timetable instead of being stepped.

The training world of the event backend (``backend="event"``): between decisions nothing ticks. A robot given a
path drives it on the timetable of the fitted `MotionModel` (`mjexplore.sim.motion`), so its pose at any time
is a lookup; the mission's event loop (`mjexplore.mission.events`) jumps from event to event (a scan point, a
goal reached, a comm round, a replan, a goal check) and asks this class where the robots are and what they see.
Scans are cast on the truth grid (`GridLidar`, the MuJoCo rangefinders' readings) with the same noise models.

Simplifications, by design (their effect on completion times is measured by ``mjexplore bench env``):
    * teammates do not block each other: there is no right-of-way and no contact; robots that meet pass through;
    * there are no collisions and no physics failures (``collisions`` stays zero);
    * a robot scans every ``EventConfig.scan_distance_m`` of path, when it stops and before every decision
      (`refresh_scans`), not every LiDAR period;
    * robots drive their planned cells in true coordinates: odometry noise (``pose_source="odometry"``) errs the
      poses the robots believe, drawn once per event interval, but never moves them off the plan.

``data`` is MjData of ``World.physics_model`` posed at the current state when read, so the renderers work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjexplore.sim.kinematic import pose_into_data
from mjexplore.sim.lidar import Scan, make_scan
from mjexplore.sim.motion import MotionModel, Timetable, arc_at_time, pose_at, time_at_arc, timetable
from mjexplore.sim.physics import SimConfig, odometry_step, start_poses
from mjexplore.sim.raycast import GridLidar
from mjexplore.world.builder import World
from mjexplore.world.spawn import Pose2D


@dataclass(frozen=True)
class EventConfig:
    """Options of the event backend (the sensing options stay in `SimConfig`)."""

    scan_distance_m: float = 0.25
    """Path length between two scans of a driving robot (plus one where it stops and one before each decision).
    Sparser scans leave maps staler between scans, and the team drives further for the same coverage
    (``python benchmarks/bench_backends.py`` measures the completion-time gap to physics; docs/backends.md)."""
    periodic_replans: bool = True
    """Replan every ``NavigatorConfig.replan_period_s`` as the navigator does on the other backends (shortcuts
    through newly known space); False: only when a wall appears on the path."""
    motion_model: str | None = None
    """A motion model file written by ``mjexplore fit-motion``; None: the one fitted to physics and shipped."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_positive

        require_positive(self, "scan_distance_m")
        if not isinstance(self.periodic_replans, bool):
            raise ValueError(f"EventConfig.periodic_replans must be true or false, got {self.periodic_replans!r}")
        if self.motion_model is not None and not Path(self.motion_model).is_file():
            raise ValueError(f"EventConfig.motion_model must be a file written by mjexplore fit-motion, got "
                             f"{self.motion_model!r} (no such file)")

    def model(self) -> MotionModel:
        return MotionModel.default() if self.motion_model is None else MotionModel.from_json(Path(self.motion_model))


@dataclass
class _Trajectory:
    """One robot's drive along a path that began at ``start_s``."""

    xy: np.ndarray
    table: Timetable
    start_s: float
    arc_m: float = 0.0
    """Path length driven so far."""
    next_scan_arc_m: float = 0.0

    @property
    def end_s(self) -> float:
        return self.start_s + self.table.total_s


class EventSimulation:
    """`Simulation`'s state interface (time, poses, scans, distance, collisions) for robots on timetables.

    The event loop calls `follow` when a robot gets a path, `stop` when it gives one up, `advance_to` to move
    time forward, and `scan` for the robots that scan then. `step` does not exist here: nothing is stepped.
    """

    def __init__(self, world: World, config: SimConfig = SimConfig(), seed: int = 0,
                 event: EventConfig = EventConfig()):
        self.world = world
        self.config = config
        self.event = event
        self.motion = event.model()
        self.model = world.physics_model
        self._data = mujoco.MjData(self.model)
        self._qpos = np.array([h.qpos_adr for h in world.robots], dtype=np.int64)
        self._qvel = np.array([h.qvel_adr for h in world.robots], dtype=np.int64)
        self._seed = seed
        self.lidar = GridLidar(world)
        self.lidar_wall_s = 0.0
        """Wall seconds spent casting scans (as `Simulation.lidar_wall_s`)."""
        self.reset()

    # ----------------------------------------------------------------------------------------- state
    def reset(self, poses: list[Pose2D] | None = None, seed: int | None = None) -> list[Scan]:
        """Put robots at ``poses`` (default: the world's start poses), at rest; return the first scans."""
        poses = start_poses(self.world, poses)
        n = self.world.n_robots
        if seed is not None:
            self._seed = seed
        self.rng = np.random.default_rng(self._seed)
        self._time_s = 0.0
        self._pose = np.array([list(p) for p in poses], dtype=np.float64).reshape(n, 3)
        self._pose[:, 2] = np.arctan2(np.sin(self._pose[:, 2]), np.cos(self._pose[:, 2]))
        self._trajectories: list[_Trajectory | None] = [None] * n
        self.collisions = np.zeros(n, dtype=np.int64)
        self.distance_m = np.zeros(n)
        self.odometry = self._pose.copy()
        self._last_scan_pose = self._pose.copy()
        self._scan_distance_at = np.zeros(n)  # distance_m at each robot's last scan
        self._data_time = -1.0
        self.scans: list[Scan | None] = [None] * n
        self.scan(np.arange(n))
        return self.scans

    @property
    def time_s(self) -> float:
        return self._time_s

    def true_poses(self) -> np.ndarray:
        """(N, 3) float64 ground-truth (x, y, yaw) of every robot."""
        return self._pose.copy()

    def estimated_poses(self) -> np.ndarray:
        """(N, 3) poses the robots believe they have (truth, or odometry when so configured)."""
        return self.odometry.copy() if self.config.pose_source == "odometry" else self.true_poses()

    @property
    def data(self) -> mujoco.MjData:
        """MjData with the robots at their current poses (for renderers)."""
        if self._data_time != self._time_s:
            d = self._data
            pose_into_data(self._pose, np.zeros((len(self._pose), 2)), self._qpos, self._qvel,
                           self.world.robot_params.wheel_radius_m, d.qpos, d.qvel)
            d.time = self._time_s
            mujoco.mj_kinematics(self.model, d)
            self._data_time = self._time_s
        return self._data

    def step(self, wheel_speeds, duration_s, lidar: bool = True):
        raise RuntimeError("the event backend is not stepped: the mission's event loop moves it (advance_to)")

    # ------------------------------------------------------------------------------------ trajectories
    def follow(self, i: int, path_xy: np.ndarray, speed_scale: np.ndarray, from_rest: bool) -> None:
        """Robot i drives ``path_xy`` ((K, 2), its first point where the robot is) from now on.

        ``speed_scale``: (K,) the navigator's clearance factor at the vertices; ``from_rest``: False for a replan
        of a robot that is driving (no start-up time)."""
        table = timetable(path_xy, float(self._pose[i, 2]), self.motion, speed_scale, from_rest=from_rest)
        # The scan spacing runs on across replans: the next scan is due scan_distance_m after the last one.
        since_scan = self.distance_m[i] - self._scan_distance_at[i]
        self._trajectories[i] = _Trajectory(np.ascontiguousarray(path_xy, dtype=np.float64), table, self._time_s,
                                            next_scan_arc_m=max(self.event.scan_distance_m - since_scan, 0.0))

    def stop(self, i: int) -> None:
        """Robot i stands where it is."""
        self._trajectories[i] = None

    def driving(self, i: int) -> bool:
        """Whether robot i follows a path it has not reached the end of."""
        tr = self._trajectories[i]
        return tr is not None and self._time_s < tr.end_s

    def arrival_s(self, i: int) -> float:
        """When robot i reaches its goal (inf: it is not driving)."""
        tr = self._trajectories[i]
        return tr.end_s if tr is not None else math.inf

    def next_scan_s(self, i: int) -> float:
        """When robot i has driven ``scan_distance_m`` since its last scan (inf: it will stop first)."""
        tr = self._trajectories[i]
        if tr is None or tr.next_scan_arc_m >= tr.table.final_arc_m:
            return math.inf
        return tr.start_s + time_at_arc(tr.table, tr.next_scan_arc_m)

    def advance_to(self, t_s: float) -> None:
        """Move time to ``t_s`` (not backwards): every robot on a path goes where its timetable has it."""
        if t_s < self._time_s:
            raise ValueError(f"time cannot go back: {t_s} < {self._time_s}")
        noise = self.config.odometry_noise
        noisy = noise.trans_sigma_frac > 0 or noise.rot_sigma_frac > 0
        for i, tr in enumerate(self._trajectories):
            if tr is None:
                continue
            local = min(t_s, tr.end_s) - tr.start_s
            arc = arc_at_time(tr.table, local)
            pose = pose_at(tr.xy, tr.table, local)
            prev = self._pose[i].copy()
            dth = float(np.arctan2(np.sin(pose[2] - prev[2]), np.cos(pose[2] - prev[2])))
            self.distance_m[i] += arc - tr.arc_m
            tr.arc_m = arc
            self._pose[i] = pose
            if noisy:
                _odometry_advance(self.odometry[i:i + 1], prev, pose, dth, noise, self.rng)
            else:
                self.odometry[i] = pose
        self._time_s = float(t_s)

    # ------------------------------------------------------------------------------------------ scan
    def scan(self, robots: np.ndarray) -> list[Scan | None]:
        """A sweep of ``robots`` (indices) from where they are: their entries, None for the others."""
        robots = np.asarray(robots, dtype=np.int64).reshape(-1)
        t0 = time.perf_counter()
        raws = self.lidar.ranges(self._pose[robots])
        poses = self.estimated_poses()
        lidar, noise = self.world.lidar, self.config.lidar_noise
        sweep: list[Scan | None] = [None] * self.world.n_robots
        latest = list(self.scans)
        for k, i in enumerate(robots):
            sweep[i] = latest[i] = make_scan(raws[k], lidar, tuple(poses[i]), self._time_s, noise, self.rng)
            tr = self._trajectories[i]
            if tr is not None:
                tr.next_scan_arc_m = tr.arc_m + self.event.scan_distance_m
        self._last_scan_pose[robots] = self._pose[robots]
        self._scan_distance_at[robots] = self.distance_m[robots]
        self.scans = latest
        self.lidar_wall_s += time.perf_counter() - t0
        return sweep

    def refresh_scans(self, robots: np.ndarray) -> list[list[Scan | None]]:
        """A sweep of those of ``robots`` that moved or turned since their last scan (`KinematicSimulation`'s
        contract: the maps of a decision are as fresh as physics'); ``[]`` when none did."""
        robots = np.asarray(robots, dtype=np.int64).reshape(-1)
        delta = self._pose[robots] - self._last_scan_pose[robots]
        turned = np.abs(np.arctan2(np.sin(delta[:, 2]), np.cos(delta[:, 2])))
        moved = (np.hypot(delta[:, 0], delta[:, 1]) > 1e-9) | (turned > 1e-9)
        if not moved.any():
            return []
        return [self.scan(robots[moved])]


def _odometry_advance(odometry: np.ndarray, prev: np.ndarray, pose: np.ndarray, dth: float, noise, rng) -> None:
    """Dead reckoning of one robot's true motion from ``prev`` to ``pose`` with `odometry_step`'s noise: the
    motion split into its part along the mean heading (noisy, as wheel odometry measures it) and the sideways
    part a heading that lags the path leaves, which is added as it was (exact with the noise off)."""
    mid = prev[2] + 0.5 * dth
    dx, dy = pose[0] - prev[0], pose[1] - prev[1]
    forward = dx * np.cos(mid) + dy * np.sin(mid)
    sideways = -dx * np.sin(mid) + dy * np.cos(mid)
    odo_mid = odometry[0, 2] + 0.5 * dth
    odometry_step(odometry, np.array([forward]), np.array([dth]), noise, rng)
    odometry[0, 0] -= sideways * np.sin(odo_mid)
    odometry[0, 1] += sideways * np.cos(odo_mid)
