"""`LidarRig`: the robots' rings of rangefinders, read at the LiDAR rate from the state the physics gives.

The physics steps ``World.physics_model``, which has no beam sites (MuJoCo would otherwise update 1440
sites on every step for nothing). Each robot's ring lives in its own `World.ring_model` (that robot, the
walls and the floor) with its own MjData: before a sweep the rig copies the robot's free-joint qpos from
the physics into it and computes kinematics there, so every beam site sits where the robot really is, tilt
included, and MuJoCo's rangefinders are read with only the walls this robot's beams can end on visible.
Walls and floor are compiled from the same boxes as the physics model's (same ids, sizes and places), so
what the rays hit is what the robots collide with.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjexplore import names
from mjexplore.ray_culling import WallCuller
from mjexplore.world import World


class _Ring:
    """One robot's ring model, its MjData, beam sites, readings and wall culler."""

    def __init__(self, world: World, i: int):
        m = world.ring_model(i)
        self.model = m
        self.data = mujoco.MjData(m)
        p = names.robot_prefix(i)
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, p + names.ROOT_JOINT)
        self.qpos_adr = int(m.jnt_qposadr[root])
        self.base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, p + names.BASE_BODY)
        n_beams = world.lidar.n_beams
        sensors = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, p + names.beam_name(b)) for b in range(n_beams)]
        self.readings = np.array([m.sensor_adr[s] for s in sensors], dtype=np.int64)
        self.sites = np.array([[m.sensor_objid[s] for s in sensors]], dtype=np.int64)  # (1, B)
        robot_geoms = np.flatnonzero(m.body_rootid[m.geom_bodyid] == m.body_rootid[self.base])
        # What the culler relies on: one origin for the ring (its grid walk starts at beam 0's site) and wall
        # geoms with the ids the world's cell -> geom index uses.
        if not np.allclose(m.site_pos[self.sites[0]], m.site_pos[self.sites[0, 0]]):
            raise ValueError(f"robot {i}: the beam sites do not share one origin")
        first_wall = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{names.WALL_GEOM}_0")
        if len(world.wall_rects) and first_wall != world.wall_geom_adr:
            raise ValueError(f"robot {i}: ring model wall ids differ from the world's "
                             f"({first_wall} vs {world.wall_geom_adr})")
        self.culler = WallCuller(world, robot_geoms, model=m)


class LidarRig:
    """Reads each robot's rangefinders for a given physics state."""

    def __init__(self, world: World):
        self.world = world
        self._rings = [_Ring(world, i) for i in range(world.n_robots)]
        self._free_qpos = [h.qpos_adr for h in world.robots]

    def ring(self, i: int) -> _Ring:
        return self._rings[i]

    def rangefinders(self, qpos: np.ndarray, robots=None) -> dict[int, np.ndarray]:
        """Raw readings (-1: no hit) of the rangefinders of ``robots`` (default: all) where ``qpos`` puts them.

        Args:
            qpos: the physics model's qpos (`World.physics_model` layout).

        Returns:
            robot index -> (B,) float64, a fresh array.

        MuJoCo's ray casting tests every geom, so the walls no beam of this robot can end on are hidden from
        its rays for the duration of its sweep (`WallCuller`: the first wall each beam meets on the grid).
        The rangefinders read the same; the sweep gets several times cheaper.
        """
        out = {}
        for i in range(self.world.n_robots) if robots is None else robots:
            ring = self._rings[int(i)]
            m, d = ring.model, ring.data
            a = self._free_qpos[int(i)]
            d.qpos[ring.qpos_adr:ring.qpos_adr + 7] = qpos[a:a + 7]
            mujoco.mj_kinematics(m, d)
            ring.culler.hide(ring.culler.visible_from_sites(d, ring.sites))
            try:
                mujoco.mj_sensorPos(m, d)  # ring models keep their sensors enabled; nothing steps them
            finally:
                ring.culler.restore()
            out[int(i)] = d.sensordata[ring.readings]
        return out
