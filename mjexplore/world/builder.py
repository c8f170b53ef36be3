"""`World`: a grid map extruded into a MuJoCo model, with robots attached, built in memory with MjSpec."""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from mjexplore.world import names
from mjexplore.maps.covering import cover_walls
from mjexplore.errors import WorldError
from mjexplore.world.lidar import LidarConfig, add_lidar_ring
from mjexplore.maps.grid import GridMap
from mjexplore.world.robot import RobotParams, robot_spec
from mjexplore.world.spawn import Pose2D, check_poses, sample_poses

ROBOT_COLORS = (
    (0.90, 0.30, 0.20), (0.20, 0.60, 0.90), (0.30, 0.75, 0.30), (0.85, 0.60, 0.10),
    (0.60, 0.35, 0.80), (0.10, 0.75, 0.75), (0.90, 0.45, 0.65), (0.50, 0.50, 0.50),
)
MAX_ROBOTS = 8
WALL_RGBA = (0.36, 0.38, 0.43, 1.0)
"""Dark walls on a light floor, as on the map panel."""
FLOOR_SQUARE_MIN_M = 0.25
"""Smallest checker square of the floor: a SLAM map's 5 cm squares would render as grey noise."""
FLOOR_QUAD_M = 4.0
"""Side of the quads the renderer draws the floor plane with (a plane's third size; rendering only): a fine grid
makes every frame slow on a software renderer (docs/video.md)."""

_RING_MODELS: dict[tuple, mujoco.MjModel] = {}
"""`World.ring_model`s by what makes them (the map's rectangle, the configs, robot and slot count), shared by
the worlds of a process: a ring model holds no walls and the start pose only sets its qpos0, which the LiDAR
rig overwrites, so every world on one map rectangle has the same ones. A training run builds a world per
episode, and compiling a ring model is not free. The LiDAR rig fills a model's slots before every
read, so worlds can share them as long as sweeps run one at a time (one process each, as everywhere here)."""
_RING_MODELS_KEPT = 64
"""Ring models kept (the oldest goes first): a map rectangle needs up to 4 (one per slot tier), so 16
rectangles, more than a training run cycles through."""


@dataclass(frozen=True)
class WorldConfig:
    """How a map becomes a world."""

    wall_height_m: float = 1.0
    timestep_s: float = 0.01
    spawn_clearance_m: float = 0.15
    """Gap kept between a spawned robot's body and the nearest wall."""
    spawn_separation_m: float = 1.0
    """Minimum distance between spawned robots' centres."""
    spawn_cluster_radius_m: float = 3.0
    """If > 0, the team starts together (it enters the building as a group): every robot within this
    radius of the first; 0 scatters them anywhere."""
    render_size_px: int = 1024
    """Offscreen framebuffer side, the largest frame the renderer can draw."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_int, require_nonnegative, require_positive

        require_positive(self, "wall_height_m", "timestep_s")
        require_nonnegative(self, "spawn_clearance_m", "spawn_separation_m", "spawn_cluster_radius_m")
        require_int(self, "render_size_px", minimum=1)


@dataclass(frozen=True)
class RobotHandles:
    """Indices of one robot's elements in the compiled model, so hot loops never look names up."""

    index: int
    prefix: str
    base_body: int
    qpos_adr: int
    """Start of the free joint's 7 qpos (x, y, z, qw, qx, qy, qz)."""
    qvel_adr: int
    wheel_qpos_adr: tuple[int, int]
    """(left, right)."""
    wheel_qvel_adr: tuple[int, int]
    actuators: tuple[int, int]
    beam_adr: int
    """Start of the beams' readings in ``World.model``'s sensordata (consecutive, one value each); the physics
    model has no rangefinders, and each `World.ring_model` numbers its own."""
    geom_ids: tuple[int, ...]


@dataclass(frozen=True)
class World:
    """A compiled model of the building and its robots, plus what produced it.

    ``model`` is the world as built: every robot carries its ring of rangefinders. ``physics_model`` is the
    same world compiled without the beam sites and rangefinders, with identical bodies, joints, geoms and
    actuators (so the same qpos and ids): it is what the physics steps. MuJoCo updates every site on every
    step, and the beam sites of every ring would slow each step (docs/performance.md); the rings are needed only
    at the LiDAR rate, where `mjexplore.sim.rig.LidarRig` poses each robot in a `ring_model` (robot 0's serves the
    team: the robots are identical) from the physics state and reads its rangefinders.
    """

    model: mujoco.MjModel
    physics_model: mujoco.MjModel
    spec: mujoco.MjSpec
    grid: GridMap
    config: WorldConfig
    robot_params: RobotParams
    lidar: LidarConfig
    robots: tuple[RobotHandles, ...]
    start_poses: tuple[Pose2D, ...]
    wall_rects: np.ndarray
    """(N, 4) int64 ``(row, col, n_rows, n_cols)``, one per wall box geom."""
    wall_geom_adr: int
    """Id of the first wall geom; wall geoms are consecutive."""
    build_time_s: float

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    def ring_model(self, i: int, wall_slots: int) -> mujoco.MjModel:
        """Robot ``i`` alone (named as in ``model``) with its ring of rangefinders, the floor and ``wall_slots``
        empty wall boxes, for the LiDAR rig to fill with the walls a sweep can hit.

        MuJoCo's rangefinders test every geom the model has, hidden ones too: a model holding one robot and only
        the walls its beams can end on makes its rangefinders cheaper than among every wall, the others hidden. The slots are boxes ``wall_slot_k`` of the static body ``names.WALLS_BODY``, at the origin
        and invisible until filled (see `mjexplore.sim.rig`); the robot's own geoms are invisible to rays.
        Compiled on first use and kept for the process (`_RING_MODELS`).
        """
        if not 0 <= i < self.n_robots:
            raise IndexError(f"robot {i} of {self.n_robots}")
        g = self.grid
        key = (g.shape, float(g.cell_size_m), tuple(map(float, g.origin_xy_m)), self.config, self.robot_params,
               self.lidar, i, wall_slots)
        m = _RING_MODELS.get(key)
        if m is None:
            spec = _compose(self.grid, self.config, np.zeros((0, 4), dtype=np.int64), self.robot_params,
                            [(i, self.start_poses[i])], wall_slots=wall_slots)
            add_lidar_ring(spec, self.lidar, names.robot_prefix(i))
            m = spec.compile()
            # The robot's own geoms stay out of its rays (alpha 0): they lie below the scan plane, and a tilted
            # robot's beams would otherwise end on its own wheels.
            base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, names.robot_prefix(i) + names.BASE_BODY)
            m.geom_rgba[m.body_rootid[m.geom_bodyid] == m.body_rootid[base], 3] = 0.0
            if len(_RING_MODELS) >= _RING_MODELS_KEPT:
                _RING_MODELS.pop(next(iter(_RING_MODELS)))  # the oldest
            _RING_MODELS[key] = m
        return m

    def to_xml(self) -> str:
        """The compiled model as MJCF, for MuJoCo's viewer (``python -m mujoco.viewer --mjcf=F``)."""
        return self.spec.to_xml()

    def summary(self) -> dict:
        return {
            "map": self.grid.name,
            "map_shape": list(self.grid.shape),
            "cell_size_m": self.grid.cell_size_m,
            "robots": self.n_robots,
            "ngeom": int(self.model.ngeom),
            "nbody": int(self.model.nbody),
            "nsensor": int(self.model.nsensor),
            "n_wall_boxes": int(self.wall_rects.shape[0]),
            "free_area_m2": float(self.grid.free_area_m2),
            "build_time_s": round(self.build_time_s, 4),
            "start_poses": [[round(v, 3) for v in p] for p in self.start_poses],
        }


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def _add_walls(spec: mujoco.MjSpec, grid: GridMap, rects: np.ndarray, height: float, slots: int = 0) -> None:
    cell = grid.cell_size_m
    rows = rects[:, 0] + (rects[:, 2] - 1) / 2.0
    cols = rects[:, 1] + (rects[:, 3] - 1) / 2.0
    xs, ys = grid.cell_to_world(rows, cols)
    # Colour by geom rgba, not a shared material: a ring model's unused wall slots are hidden from the rays
    # per geom (rangefinders skip alpha-0 geoms), which a shared material's alpha could not do.
    # A static body of their own: robot bodies that cannot touch walls (wheels, casters) are then pruned
    # from collision with it as whole bodies, and only the floor is left in the world body.
    body = spec.worldbody.add_body(name=names.WALLS_BODY)
    for k in range(rects.shape[0]):
        body.add_geom(
            name=f"{names.WALL_GEOM}_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[float(xs[k]), float(ys[k]), height / 2],
            size=[rects[k, 3] * cell / 2, rects[k, 2] * cell / 2, height / 2],
            rgba=WALL_RGBA,
        )
    for k in range(slots):  # a ring model's wall boxes, placed and sized sweep by sweep
        body.add_geom(name=f"{names.WALL_SLOT_GEOM}_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.0, 0.0, 0.0],
                      size=[cell / 2, cell / 2, height / 2], rgba=[*WALL_RGBA[:3], 0.0], contype=0, conaffinity=0)


def _add_scenery(spec: mujoco.MjSpec, grid: GridMap, config: WorldConfig) -> None:
    width_m, height_m = grid.size_m
    cx = grid.origin_xy_m[0] + width_m / 2
    cy = grid.origin_xy_m[1] + height_m / 2
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.86, 0.86, 0.84], rgb2=[0.80, 0.80, 0.78], width=64, height=64)
    square = max(grid.cell_size_m, FLOOR_SQUARE_MIN_M)  # one checker square per map cell, but not finer
    spec.add_material(name="floor", textures=["", "grid"], texrepeat=[width_m / (2 * square), height_m / (2 * square)])
    spec.worldbody.add_geom(name=names.FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[cx, cy, 0],
                            size=[width_m / 2 + 1, height_m / 2 + 1, FLOOR_QUAD_M], material="floor",
                            friction=[1.0, 0.005, 0.0001],
                            contype=2, conaffinity=3)  # the ground bit, met by chassis too: see the robot asset
    sun = np.array([-0.3, -0.5, -1.0]) / np.linalg.norm([-0.3, -0.5, -1.0])
    # From the north-east, so that shadows fall towards a camera looking north. A directional light's shadow map
    # is taken from its position, within a depth range that scales with the model's extent: keep it near.
    sun_pos = np.array([cx, cy, 0.0]) - sun * 0.5 * max(width_m, height_m)
    spec.worldbody.add_light(name="sun", pos=sun_pos.tolist(), dir=sun.tolist(),
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.45, 0.45, 0.45],
                             specular=[0.05, 0.05, 0.05], castshadow=0)
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    fovy = 45.0
    z = max(width_m, height_m) / 2 / np.tan(np.radians(fovy / 2)) * 1.02 + config.wall_height_m
    spec.worldbody.add_camera(name=names.TOPDOWN_CAMERA, pos=[cx, cy, z], quat=[1, 0, 0, 0], fovy=fovy)
    spec.visual.global_.offwidth = config.render_size_px
    spec.visual.global_.offheight = config.render_size_px
    spec.visual.map.zfar = 4 * z
    spec.stat.extent = max(width_m, height_m)
    spec.stat.center = [cx, cy, 0]


def build_world(
    grid: GridMap,
    n_robots: int = 1,
    *,
    seed: int = 0,
    poses: list[Pose2D] | None = None,
    config: WorldConfig = WorldConfig(),
    robot: RobotParams = RobotParams(),
    lidar: LidarConfig = LidarConfig(),
) -> World:
    """Extrude ``grid`` into walls, add floor, lights, a top-down camera and ``n_robots`` LiDAR robots.

    Start poses are ``poses`` if given (checked), else drawn from ``seed`` on free cells with clearance.

    Raises:
        WorldError: too many robots, or given poses that are invalid.
    """
    t0 = time.perf_counter()
    if not 0 <= n_robots <= MAX_ROBOTS:
        raise WorldError(f"robots must be between 0 and {MAX_ROBOTS}, got {n_robots}")
    if grid.free_count == 0:
        raise WorldError(f"map {grid.name or '?'} has no free cell")
    clearance = robot.body_radius_m + config.spawn_clearance_m
    separation = max(config.spawn_separation_m, 2 * robot.body_radius_m + 0.1)
    if poses is not None:
        if len(poses) != n_robots:
            raise WorldError(f"{len(poses)} poses given for {n_robots} robots")
        poses = [Pose2D(*p) for p in poses]
        check_poses(grid, poses, clearance, separation)
    else:
        cluster = config.spawn_cluster_radius_m if config.spawn_cluster_radius_m > 0 else None
        poses = sample_poses(grid, n_robots, np.random.default_rng(seed), clearance, separation, cluster)

    rects = cover_walls(grid.occupied)
    spec = _compose(grid, config, rects, robot, list(enumerate(poses)))
    physics_model = spec.compile()
    for i in range(n_robots):
        add_lidar_ring(spec, lidar, names.robot_prefix(i))
    model = spec.compile()
    _check_same_physics(model, physics_model)
    handles = tuple(_robot_handles(model, i, lidar.n_beams) for i in range(n_robots))
    first_wall = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{names.WALL_GEOM}_0") if len(rects) else -1
    return World(
        model=model, physics_model=physics_model, spec=spec, grid=grid, config=config, robot_params=robot,
        lidar=lidar, robots=handles, start_poses=tuple(poses), wall_rects=rects, wall_geom_adr=first_wall,
        build_time_s=time.perf_counter() - t0,
    )


def _compose(grid: GridMap, config: WorldConfig, rects: np.ndarray, robot: RobotParams,
             robots: list[tuple[int, Pose2D]], wall_slots: int = 0) -> mujoco.MjSpec:
    """The world's spec with the given robots (index, start pose), ``wall_slots`` empty wall boxes, and no LiDAR
    rings yet."""
    spec = mujoco.MjSpec()
    spec.modelname = f"mjexplore-{grid.name or 'map'}"
    spec.option.timestep = config.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # MuJoCo would silently reset diverged state; keep it so Simulation reports the trouble instead.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    spec.compiler.degree = False
    _add_scenery(spec, grid, config)
    _add_walls(spec, grid, rects, config.wall_height_m, wall_slots)
    template = robot_spec(robot)
    for i, pose in robots:
        frame = spec.worldbody.add_frame(pos=[pose.x, pose.y, 0.0], quat=_yaw_quat(pose.yaw))
        # Attaching moves the body out of its spec, so each robot gets its own copy of the template.
        frame.attach_body(template.copy().body(names.BASE_BODY), names.robot_prefix(i), "")
        spec.geom(names.robot_prefix(i) + names.CHASSIS_GEOM).rgba = [*ROBOT_COLORS[i % len(ROBOT_COLORS)], 1.0]
    return spec


def _check_same_physics(model: mujoco.MjModel, physics: mujoco.MjModel) -> None:
    """The two compilations must agree on everything but sites and sensors, or ids would point astray."""
    for size in ("nq", "nv", "nu", "nbody", "njnt", "ngeom", "ncam"):
        if getattr(model, size) != getattr(physics, size):
            raise WorldError(f"the physics model differs from the world model in {size}")


def _robot_handles(model: mujoco.MjModel, i: int, n_beams: int) -> RobotHandles:
    p = names.robot_prefix(i)

    def oid(obj: mujoco.mjtObj, name: str) -> int:
        k = mujoco.mj_name2id(model, obj, p + name)
        if k < 0:
            raise WorldError(f"robot model has no element {p + name!r}")
        return k

    J = mujoco.mjtObj.mjOBJ_JOINT
    root = oid(J, names.ROOT_JOINT)
    lw, rw = oid(J, names.LEFT_WHEEL_JOINT), oid(J, names.RIGHT_WHEEL_JOINT)
    base = oid(mujoco.mjtObj.mjOBJ_BODY, names.BASE_BODY)
    beam0 = oid(mujoco.mjtObj.mjOBJ_SENSOR, names.beam_name(0))
    last = oid(mujoco.mjtObj.mjOBJ_SENSOR, names.beam_name(n_beams - 1))
    adr0, adr_last = int(model.sensor_adr[beam0]), int(model.sensor_adr[last])
    if adr_last - adr0 != n_beams - 1:
        raise WorldError(f"robot {i}: beam readings are not consecutive in sensordata")
    # Every geom of the base body and of its descendants (the wheels).
    bodies = {base} | {b for b in range(model.nbody) if model.body_rootid[b] == model.body_rootid[base]}
    geoms = tuple(int(g) for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies)
    return RobotHandles(
        index=i, prefix=p, base_body=base,
        qpos_adr=int(model.jnt_qposadr[root]), qvel_adr=int(model.jnt_dofadr[root]),
        wheel_qpos_adr=(int(model.jnt_qposadr[lw]), int(model.jnt_qposadr[rw])),
        wheel_qvel_adr=(int(model.jnt_dofadr[lw]), int(model.jnt_dofadr[rw])),
        actuators=(oid(mujoco.mjtObj.mjOBJ_ACTUATOR, names.LEFT_MOTOR), oid(mujoco.mjtObj.mjOBJ_ACTUATOR, names.RIGHT_MOTOR)),
        beam_adr=adr0, geom_ids=geoms,
    )
