"""The LiDAR ring as part of the robot model: its config and the rangefinder sites it adds to a robot's spec.

Each beam is a site on the robot base whose +z axis points along the beam, with a ``rangefinder`` sensor on it.
What the sweeps read and make of it (`Scan`, noise) is the simulation's (`mjexplore.sim.lidar`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from mjexplore.validation import require_int, require_positive, require_within
from mjexplore.world import names


@functools.lru_cache(maxsize=32)
def beam_angles(n_beams: int, fov_rad: float) -> np.ndarray:
    """(n_beams,) float64 beam angles in the robot frame, one read-only array shared by the ring and its scans."""
    if np.isclose(fov_rad, 2 * np.pi):
        angles = np.arange(n_beams) * (2 * np.pi / n_beams)
    else:
        angles = np.linspace(-fov_rad / 2, fov_rad / 2, n_beams)
    angles.setflags(write=False)
    return angles


@dataclass(frozen=True)
class LidarConfig:
    """A planar LiDAR ring."""

    n_beams: int = 360
    max_range_m: float = 25.0
    rate_hz: float = 10.0
    fov_rad: float = 2 * np.pi
    """Angular span of the ring, centred on the robot's heading (2*pi: all around)."""

    def __post_init__(self) -> None:
        require_int(self, "n_beams", minimum=1)
        require_positive(self, "max_range_m", "rate_hz")
        require_within(self, "fov_rad", 0.0, 2 * np.pi, low_open=True)

    @property
    def angles_rad(self) -> np.ndarray:
        """(n_beams,) float64 beam angles in the robot frame (0 = forward, counter-clockwise); a fresh copy."""
        return beam_angles(self.n_beams, self.fov_rad).copy()

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


def add_lidar_ring(spec: mujoco.MjSpec, config: LidarConfig, prefix: str = "") -> None:
    """Add one site + rangefinder per beam to the robot ``prefix`` of ``spec``, at its ``lidar`` site."""
    base = spec.body(prefix + names.BASE_BODY)
    origin = np.array(spec.site(prefix + names.LIDAR_SITE).pos, dtype=float)
    for i, angle in enumerate(config.angles_rad):
        # Rotate about z by the beam angle, then tilt the site's z axis onto the body's x axis.
        qz = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
        qy = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, qz, qy)
        name = prefix + names.beam_name(i)
        base.add_site(name=name, pos=origin, quat=quat, size=[0.005, 0, 0], group=5)
        spec.add_sensor(
            name=name,
            type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=name,
            cutoff=config.max_range_m,
            intprm=[1 << int(mujoco.mjtRayDataField.mjRAYDATA_DIST), 0, 0],  # distance only
        )
