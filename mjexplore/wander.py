"""A reactive LiDAR wanderer: drives towards open space and away from walls.

It is the main job's driver until goal-directed navigation exists, and the benchmark's load: it needs
no map, only the latest scan, so it exercises physics + LiDAR exactly as a real controller would.
"""

from __future__ import annotations

import numpy as np

from mjexplore.lidar import Scan
from mjexplore.robot import RobotParams


def wander_twist(scan: Scan, robot: RobotParams, safe_m: float = 1.2) -> tuple[float, float]:
    """(linear m/s, angular rad/s) for one robot from its scan: forward while clear, turn to the open side."""
    r = np.where(scan.valid, scan.ranges_m, scan.max_range_m).astype(np.float64)
    a = np.angle(np.exp(1j * scan.angles_rad.astype(np.float64)))  # wrap to (-pi, pi]
    front = np.abs(a) < np.radians(30)
    clearance = float(r[front].min()) if front.any() else float(r.min())
    # Steer by a range-weighted mean direction of the forward half: open space pulls the heading.
    half = np.abs(a) < np.pi / 2
    w = np.minimum(r[half], 4.0 * safe_m) ** 2
    heading = float(np.arctan2((w * np.sin(a[half])).sum(), (w * np.cos(a[half])).sum()))
    speed = robot.max_speed_mps * float(np.clip((clearance - 0.5 * safe_m) / safe_m, 0.0, 1.0))
    turn = np.clip(2.5 * heading, -robot.max_turn_rate_radps, robot.max_turn_rate_radps)
    if clearance < 0.5 * safe_m:  # boxed in: turn in place towards the open side
        turn = robot.max_turn_rate_radps * (1.0 if heading >= 0 else -1.0)
    return speed, float(turn)


def wander_wheel_speeds(scans: list[Scan], robot: RobotParams) -> np.ndarray:
    """(N, 2) wheel speeds (rad/s) for every robot."""
    return np.array([robot.wheel_speeds(*wander_twist(s, robot)) for s in scans], dtype=np.float64)
