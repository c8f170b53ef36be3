"""The differential-drive robot: its parameters, its MJCF spec and its wheel kinematics."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjexplore.world import names
from mjexplore.paths import ASSETS_DIR
from mjexplore.validation import require_positive


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the robot; ``robot_spec`` writes them into the MJCF asset.

    Defaults describe a TurtleBot-sized base: 0.4 m across, ~9 kg, 1 m/s, 2 rad/s.
    """

    wheel_radius_m: float = 0.05
    track_width_m: float = 0.32
    """Distance between the two wheel contact points."""
    body_radius_m: float = 0.2
    """Radius of the chassis footprint (used for clearance and costmap inflation)."""
    max_speed_mps: float = 1.0
    max_turn_rate_radps: float = 2.0
    wheel_torque_limit_nm: float = 1.5
    motor_gain: float = 2.0
    """Velocity-actuator gain kv (N m per rad/s of wheel speed error)."""
    chassis_mass_kg: float = 8.0

    def __post_init__(self) -> None:
        require_positive(self, "wheel_radius_m", "track_width_m", "body_radius_m", "max_speed_mps",
                         "max_turn_rate_radps", "wheel_torque_limit_nm", "motor_gain", "chassis_mass_kg")
        if self.track_width_m / 2 + 0.015 > self.body_radius_m + 0.05:
            raise ValueError("RobotParams.track_width_m puts the wheels far outside the chassis")

    @property
    def max_wheel_speed_radps(self) -> float:
        return self.max_speed_mps / self.wheel_radius_m

    def wheel_speeds(self, linear_mps, angular_radps):
        """Left and right wheel speeds (rad/s) for a body twist, within the speed and turn limits.

        The turn rate has priority: if both limits bind, the forward speed is reduced so the robot still
        turns as asked (a robot that cannot turn cannot follow a path). Scalars give a pair of floats;
        arrays (one entry per robot) a pair of arrays.
        """
        half = 0.5 * self.track_width_m
        r = self.wheel_radius_m
        # One robot, every control tick: no numpy (the type test first: np.ndim alone costs a microsecond).
        scalars = type(linear_mps) is float and type(angular_radps) is float
        if scalars or (np.ndim(linear_mps) == 0 and np.ndim(angular_radps) == 0):
            w = min(max(float(angular_radps), -self.max_turn_rate_radps), self.max_turn_rate_radps)
            v_room = max(self.max_speed_mps - abs(w) * half, 0.0)
            v = min(max(float(linear_mps), -v_room), v_room)
            return (v - w * half) / r, (v + w * half) / r
        w = np.clip(angular_radps, -self.max_turn_rate_radps, self.max_turn_rate_radps)
        v_room = np.maximum(self.max_speed_mps - np.abs(w) * half, 0.0)
        v = np.clip(linear_mps, -v_room, v_room)
        return (v - w * half) / r, (v + w * half) / r

    def twist(self, left_radps: float, right_radps: float) -> tuple[float, float]:
        """Body (linear m/s, angular rad/s) from wheel speeds: the inverse of :meth:`wheel_speeds`."""
        r = self.wheel_radius_m
        return 0.5 * r * (left_radps + right_radps), r * (right_radps - left_radps) / self.track_width_m


def robot_spec(params: RobotParams = RobotParams()) -> mujoco.MjSpec:
    """The robot asset as an MjSpec with ``params`` written into it (no LiDAR ring yet)."""
    spec = mujoco.MjSpec.from_file(str(ASSETS_DIR / names.ROBOT_ASSET))
    r = params.wheel_radius_m
    base = spec.body(names.BASE_BODY)
    base.pos = [0.0, 0.0, r]
    for body_name, geom_name, side in (
        (names.LEFT_WHEEL_BODY, names.LEFT_WHEEL_GEOM, 1.0),
        (names.RIGHT_WHEEL_BODY, names.RIGHT_WHEEL_GEOM, -1.0),
    ):
        spec.body(body_name).pos = [0.0, side * params.track_width_m / 2, 0.0]
        spec.geom(geom_name).size = [r, 0.0, 0.0]  # the contact sphere
        visual = spec.geom(geom_name + names.VISUAL_SUFFIX)
        visual.size = [r, visual.size[1], 0.0]
    for caster in ("caster_front", "caster_rear"):
        g = spec.geom(caster)
        g.pos = [np.sign(g.pos[0]) * 0.75 * params.body_radius_m, 0.0, -(r - g.size[0])]
    chassis = spec.geom(names.CHASSIS_GEOM)
    chassis.size = [params.body_radius_m, chassis.size[1], 0.0]
    chassis.mass = params.chassis_mass_kg
    wmax = params.max_wheel_speed_radps
    for motor in (names.LEFT_MOTOR, names.RIGHT_MOTOR):
        act = spec.actuator(motor)
        act.ctrlrange = [-wmax, wmax]
        act.forcerange = [-params.wheel_torque_limit_nm, params.wheel_torque_limit_nm]
        act.gainprm[0] = params.motor_gain
        act.biasprm[2] = -params.motor_gain
    return spec
