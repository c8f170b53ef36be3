"""Names of model elements, in one place: the MJCF asset, the world builder and the simulation agree here."""

ROBOT_ASSET = "diffdrive.xml"
BASE_BODY = "base"
ROOT_JOINT = "root"
CHASSIS_GEOM = "chassis"
LEFT_WHEEL_BODY = "left_wheel"
RIGHT_WHEEL_BODY = "right_wheel"
LEFT_WHEEL_JOINT = "left_wheel"
RIGHT_WHEEL_JOINT = "right_wheel"
LEFT_WHEEL_GEOM = "left_wheel"
RIGHT_WHEEL_GEOM = "right_wheel"
VISUAL_SUFFIX = "_visual"  # a wheel's drawn cylinder, "left_wheel_visual"; the wheel geom itself is its contact
LEFT_MOTOR = "left_motor"
RIGHT_MOTOR = "right_motor"
LIDAR_SITE = "lidar"
BEAM_SITE = "beam"  # beam sites and rangefinders are "beam_000", "beam_001", ...
FLOOR_GEOM = "floor"
WALLS_BODY = "walls"
WALL_GEOM = "wall"  # wall boxes are "wall_0", "wall_1", ...
WALL_SLOT_GEOM = "wall_slot"  # a ring model's wall boxes: "wall_slot_0", ... (see World.ring_model)
TOPDOWN_CAMERA = "topdown"


def robot_prefix(index: int) -> str:
    """Prefix of every element of robot ``index`` once attached to a world ("r0/", "r1/", ...)."""
    return f"r{index}/"


def beam_name(index: int) -> str:
    return f"{BEAM_SITE}_{index:03d}"
