"""`LidarRig`: the robots' rings of rangefinders, read at the LiDAR rate from the state the physics gives.

The physics steps ``World.physics_model``, which has no beam sites (MuJoCo would otherwise update 1440
sites on every step for nothing). The rig keeps its own MjData of ``World.model`` (the same world, each
robot carrying its ring), copies the physics qpos into it before a sweep and computes kinematics there,
so every beam site sits where the robot really is, tilt included. Bodies, joints and geoms are the same in
both models, so what the rays hit is what the physics collides with.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjexplore.ray_culling import WallCuller, beam_sites
from mjexplore.world import World

_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


class LidarRig:
    """Reads every robot's rangefinders (or casts one robot's ring) for a given physics state."""

    def __init__(self, world: World):
        self.world = world
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        self._sites = beam_sites(world)
        self._base = np.array([h.base_body for h in world.robots], dtype=np.int64)
        self._readings = np.array([np.arange(h.beam_adr, h.beam_adr + world.lidar.n_beams) for h in world.robots],
                                  dtype=np.int64).reshape(world.n_robots, world.lidar.n_beams)
        robot_geoms = np.array([g for h in world.robots for g in h.geom_ids], dtype=np.int64)
        self._culler = WallCuller(world, robot_geoms)
        self._ray_geom = np.zeros(world.lidar.n_beams, dtype=np.int32)
        self._ray_dist = np.zeros(world.lidar.n_beams, dtype=np.float64)

    def pose(self, qpos: np.ndarray) -> None:
        """Put the robots where ``qpos`` (the physics model's, same layout) has them; beam sites follow."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)

    def rangefinders(self) -> np.ndarray:
        """(N, B) float64 raw readings of every robot's rangefinders (-1: no hit) at the posed state.

        MuJoCo's ray casting tests every geom, so the geoms no beam can end on are hidden from the rays for
        the duration of the sweep (`WallCuller`: the first wall each beam meets on the grid). The
        rangefinders read the same; the sweep gets several times cheaper.
        """
        m, d = self.model, self.data
        self._culler.hide(self._culler.visible_from_sites(d, self._sites))
        flags = m.opt.disableflags
        m.opt.disableflags = flags & ~_SENSOR_OFF
        try:
            mujoco.mj_sensorPos(m, d)
        finally:
            m.opt.disableflags = flags
            self._culler.restore()
        return d.sensordata[self._readings]

    def cast(self, robot: int, cutoff_m: float) -> np.ndarray:
        """(B,) float64 ranges robot ``robot``'s rangefinders would read (-1: no hit), by ``mj_multiRay``.

        One batched call from the ring's origin, with only the walls this robot's beams can end on visible:
        cheaper than the whole team's rangefinders when few robots scan (the kinematic backend's
        "distance" mode). The returned buffer is reused by the next call.
        """
        m, d = self.model, self.data
        sites = self._sites[robot]
        self._culler.hide(self._culler.visible_from_sites(d, sites[None]))
        try:
            vec = d.site_xmat[sites][:, 2::3].reshape(-1)  # each site's z axis: the beam direction
            mujoco.mj_multiRay(m, d, d.site_xpos[sites[0]].copy(), vec, None, 1, int(self._base[robot]),
                               self._ray_geom, self._ray_dist, None, sites.shape[0], cutoff_m)
        finally:
            self._culler.restore()
        return self._ray_dist

    def check_single_origin(self) -> None:
        """`cast` needs every robot's beam sites to share one point (``mj_multiRay`` casts from one)."""
        m = self.model
        for i, sites in enumerate(self._sites):
            if not np.allclose(m.site_pos[sites], m.site_pos[sites[0]]):
                raise ValueError(f"robot {i}: beam sites do not share one origin; mj_multiRay needs a single point")
