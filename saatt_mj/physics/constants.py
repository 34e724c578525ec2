"""Every MJCF name the physics code refers to, in one place (Menagerie convention).

The names must match ``assets/mjcf/{wheelchair,pedestrian,room}/*.xml``; the asset tests
check that each one exists. Numbers (masses, sizes, gains) live in the XML and its
README, not here: the code reads wheel radius and track from the compiled model.
"""

from __future__ import annotations

from pathlib import Path

from saatt_mj.paths import assets_dir


def mjcf_dir() -> Path:
    """The ``assets/mjcf`` folder (source checkout or installed wheel)."""
    return assets_dir() / "mjcf"


def wheelchair_xml() -> Path:
    return mjcf_dir() / "wheelchair" / "wheelchair.xml"


def pedestrian_xml() -> Path:
    return mjcf_dir() / "pedestrian" / "pedestrian.xml"


def room_xml() -> Path:
    return mjcf_dir() / "room" / "room.xml"


def scene_xmls() -> dict[str, Path]:
    """Each model's stand-alone ``scene.xml`` by model name."""
    return {name: mjcf_dir() / name / "scene.xml" for name in ("wheelchair", "pedestrian", "room")}


# ------------------------------------------------------------------------ wheelchair
WC_ROOT_BODY = "chassis"
WC_FREEJOINT = "root"  # removed when attached to an arena (composer adds its own)
WC_SEAT_BODY = "seat"
WC_OCCUPANT_BODY = "occupant"
WC_REF_SITE = "chassis_ref"  # drive-axle midpoint: the wheelchair's (x, y, theta)
WC_IMU_SITE = "seat_imu"
WC_BUMPER_GEOM = "bumper"  # the paper's 0.4 m footprint, collides with people and walls
WC_LEFT_WHEEL_BODY = "left_drive_wheel"
WC_RIGHT_WHEEL_BODY = "right_drive_wheel"
WC_LEFT_TYRE_GEOM = "left_tyre"
WC_RIGHT_TYRE_GEOM = "right_tyre"
WC_LEFT_WHEEL_JOINT = "left_wheel"
WC_RIGHT_WHEEL_JOINT = "right_wheel"
WC_CASTER_SWIVEL_JOINTS = ("left_caster_swivel", "right_caster_swivel")
WC_CASTER_ROLL_JOINTS = ("left_caster_roll", "right_caster_roll")
WC_LEFT_MOTOR = "left_wheel_motor"
WC_RIGHT_MOTOR = "right_wheel_motor"
WC_SENSOR_LEFT_WHEEL_POS = "left_wheel_pos"
WC_SENSOR_RIGHT_WHEEL_POS = "right_wheel_pos"
WC_SENSOR_LEFT_WHEEL_VEL = "left_wheel_vel"
WC_SENSOR_RIGHT_WHEEL_VEL = "right_wheel_vel"
WC_SENSOR_SEAT_ACCEL = "seat_accel"
WC_SENSOR_SEAT_GYRO = "seat_gyro"
WC_SENSOR_CHASSIS_POS = "chassis_pos"
WC_SENSOR_CHASSIS_QUAT = "chassis_quat"
WC_SENSOR_CHASSIS_VEL = "chassis_vel"
WC_DEFAULT_CLASSES = ("visual", "collision", "bumper", "drive_wheel", "caster")

# ------------------------------------------------------------------------ pedestrian
PED_BODY = "pedestrian"
PED_JOINT_X = "slide_x"
PED_JOINT_Y = "slide_y"
PED_JOINT_YAW = "yaw"
PED_COLLISION_GEOM = "body"
PED_MOTOR_X = "walk_x"
PED_MOTOR_Y = "walk_y"
PED_SITE = "centre"
PED_SENSOR_POS = "position"

# ------------------------------------------------------------------------------ task
CONTACT_SENSOR_PREFIX = "bumper_contact_"  # + pedestrian index: bumper-person contact

# ------------------------------------------------------------------------------ room
ROOM_FLOOR_GEOM = "floor"
ROOM_WALLS = ("wall_south", "wall_north", "wall_west", "wall_east")
ROOM_CAMERA = "overview"

# ----------------------------------------------------------------- observable names
OBS_CHASSIS_POS = "wheelchair/chassis_pos"
OBS_CHASSIS_QUAT = "wheelchair/chassis_quat"
OBS_CHASSIS_VEL = "wheelchair/chassis_vel"
OBS_SEAT_GYRO = "wheelchair/seat_gyro"
OBS_SEAT_ACCEL = "wheelchair/seat_accel"


def obs_pedestrian_pos(index: int) -> str:
    """Observation key of pedestrian ``index`` (position in the layout's list)."""
    return f"pedestrian_{index}/position"
