"""`LidarRig`: the robots' rings of rangefinders, read at the LiDAR rate from the state the physics gives.

The physics steps ``World.physics_model``, which has no beam sites (MuJoCo would otherwise update 1440
sites on every step for nothing). The rings live in a `World.ring_model`: one robot, the floor and a few
empty wall boxes ("slots"); the robots are identical, so robot 0's model serves them all, each robot with an
MjData of its own. For a sweep the rig copies the robot's free-joint qpos from the physics into its MjData
and computes kinematics there, so every beam site sits where the robot really is, tilt included;
`WallCuller` finds the walls its beams can end on, the rig copies those walls' boxes (the same places and
sizes as the physics model's) into the slots, and MuJoCo's rangefinders are read. What the rays hit
is what the robots collide with, and a ray tests a dozen boxes instead of every wall of the building.

Ring models come in a few slot counts (`WALL_SLOT_TIERS`): an unused slot still costs its test, so a sweep
uses the smallest model its walls fit in. More walls than the largest holds are read in several passes,
keeping each beam's nearest hit.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from mjexplore.world import names
from mjexplore.sim.culling import WallCuller
from mjexplore.world.builder import World

WALL_SLOT_TIERS = (8, 16, 32, 64)
"""Slot counts of the ring models (capped at the world's wall count)."""


@njit(cache=True)
def _fill_slots(walls, first, slot0, n_slots, wall_pos, wall_size, wall_rbound, wall_aabb,
                geom_pos, geom_xpos, geom_size, geom_rbound, geom_aabb, geom_rgba):  # pragma: no cover - compiled
    """Put walls ``walls[first:first + n_slots]`` into the slots (model and data: the slots' body is the static
    world frame, so a slot's world position is its ``geom_pos``); slots left over become invisible (alpha 0,
    which rays skip). Returns how many walls went in."""
    count = min(n_slots, len(walls) - first)
    for j in range(n_slots):
        g = slot0 + j
        if j < count:
            k = walls[first + j]
            for a in range(3):
                geom_pos[g, a] = wall_pos[k, a]
                geom_xpos[g, a] = wall_pos[k, a]
                geom_size[g, a] = wall_size[k, a]
            for a in range(6):
                geom_aabb[g, a] = wall_aabb[k, a]
            geom_rbound[g] = wall_rbound[k]
            geom_rgba[g, 3] = 1.0
        else:
            geom_rgba[g, 3] = 0.0
    return count


class _Tier:
    """One robot's ring model with ``n_slots`` wall slots: the model (robot 0's, shared by the team), the
    robot's own MjData, and the ids the rig needs.

    The robots are identical (one `RobotParams`, one ring), so robot 0's ring model serves every robot: a
    sweep poses the robot's free joint there and fills the slots before it reads. The team compiles each tier
    once instead of once per robot."""

    def __init__(self, world: World, n_slots: int):
        m = world.ring_model(0, n_slots)
        self.model = m
        self.data = mujoco.MjData(m)
        self.n_slots = n_slots
        p = names.robot_prefix(0)
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, p + names.ROOT_JOINT)
        self.qpos_adr = int(m.jnt_qposadr[root])
        sensors = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, p + names.beam_name(b))
                   for b in range(world.lidar.n_beams)]
        self.readings = np.array([m.sensor_adr[s] for s in sensors], dtype=np.int64)
        self.sites = np.array([[m.sensor_objid[s] for s in sensors]], dtype=np.int64)  # (1, B)
        self.slot0 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{names.WALL_SLOT_GEOM}_0") if n_slots else 0

    def pose(self, robot_qpos: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr:self.qpos_adr + 7] = robot_qpos
        mujoco.mj_kinematics(self.model, self.data)


class _Ring:
    """One robot's ring: its MjData in each slot tier's ring model (the team's, compiled on first use), the team's
    wall culler and the boxes of the world's walls."""

    def __init__(self, world: World, walls: tuple[np.ndarray, ...], culler: WallCuller):
        n_walls = len(world.wall_rects)
        self._world = world
        self._slot_counts = sorted({min(k, n_walls) for k in WALL_SLOT_TIERS})
        self._tiers: dict[int, _Tier] = {}
        first = self._tier(self._slot_counts[0])
        # What the culler relies on: one origin for the ring (its grid walk starts at beam 0's site).
        if not np.allclose(first.model.site_pos[first.sites[0]], first.model.site_pos[first.sites[0, 0]]):
            raise ValueError("the ring's beam sites do not share one origin")
        self.culler = culler
        self._walls = walls
        self._last = first

    def _tier(self, n_slots: int) -> _Tier:
        """The ring model with ``n_slots`` slots, compiled the first time a sweep needs it."""
        if n_slots not in self._tiers:
            self._tiers[n_slots] = _Tier(self._world, n_slots)
        return self._tiers[n_slots]

    @property
    def model(self) -> mujoco.MjModel:
        """The ring model of the latest sweep (``data``: its MjData, posed there; ``sites``: its beam sites)."""
        return self._last.model

    @property
    def data(self) -> mujoco.MjData:
        return self._last.data

    @property
    def sites(self) -> np.ndarray:
        return self._last.sites

    def sweep(self, robot_qpos: np.ndarray) -> np.ndarray:
        """(B,) raw readings of the ring with the robot's free joint at ``robot_qpos`` (7 values)."""
        posed = self._last  # sweeps in a row mostly fit the same tier: pose that one first
        posed.pose(robot_qpos)
        visible = np.flatnonzero(self.culler.visible_from_sites(posed.data, posed.sites))
        tier = self._tier(next((k for k in self._slot_counts if k >= len(visible)), self._slot_counts[-1]))
        if tier is not posed:
            tier.pose(robot_qpos)
        self._last = tier
        m, d = tier.model, tier.data
        out = None
        start = 0
        while True:
            start += _fill_slots(visible, start, tier.slot0, tier.n_slots, *self._walls, m.geom_pos, d.geom_xpos,
                                 m.geom_size, m.geom_rbound, m.geom_aabb, m.geom_rgba)
            mujoco.mj_sensorPos(m, d)  # ring models keep their sensors enabled; nothing steps them
            raw = d.sensordata[tier.readings]
            if out is None:
                out = raw
            else:  # another pass over the walls that did not fit: each beam keeps its nearest hit
                nearer = (raw >= 0) & ((out < 0) | (raw < out))
                out[nearer] = raw[nearer]
            if start >= len(visible):
                return out


class LidarRig:
    """Reads each robot's rangefinders for a given physics state."""

    def __init__(self, world: World):
        self.world = world
        walls = _wall_boxes(world)
        culler = WallCuller(world)  # one for the team: a sweep reads its marks before the next robot's
        self._rings = [_Ring(world, walls, culler) for _ in range(world.n_robots)]
        self._free_qpos = [h.qpos_adr for h in world.robots]

    def ring(self, i: int) -> _Ring:
        return self._rings[i]

    def rangefinders(self, qpos: np.ndarray, robots=None) -> dict[int, np.ndarray]:
        """Raw readings (-1: no hit) of the rangefinders of ``robots`` (default: all) where ``qpos`` puts them.

        Args:
            qpos: the physics model's qpos (`World.physics_model` layout).

        Returns:
            robot index -> (B,) float64, a fresh array.
        """
        out = {}
        for i in range(self.world.n_robots) if robots is None else robots:
            a = self._free_qpos[int(i)]
            out[int(i)] = self._rings[int(i)].sweep(qpos[a:a + 7])
        return out


def _wall_boxes(world: World) -> tuple[np.ndarray, ...]:
    """(position, half sizes, bounding radius, local AABB) of every wall box of ``world.model``, in world
    coordinates (the walls' body is the static world frame: checked)."""
    m = world.model
    n = len(world.wall_rects)
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 6))
    ids = world.wall_geom_adr + np.arange(n)
    first = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{names.WALL_GEOM}_0")
    body = int(m.geom_bodyid[first])
    if first != world.wall_geom_adr or (m.geom_bodyid[ids] != body).any():
        raise ValueError("the world's wall geoms are not consecutive boxes of one body")
    if not (np.allclose(m.body_pos[body], 0.0) and np.allclose(m.body_quat[body], [1, 0, 0, 0])
            and np.allclose(m.geom_quat[ids], [1, 0, 0, 0])):
        raise ValueError("the walls' body is not the world frame, or a wall box is rotated")
    return (np.ascontiguousarray(m.geom_pos[ids]), np.ascontiguousarray(m.geom_size[ids]),
            np.ascontiguousarray(m.geom_rbound[ids]), np.ascontiguousarray(m.geom_aabb[ids]))
