"""Every MJCF name the articulated-pedestrian code refers to (Menagerie convention).

The names must match ``assets/mjcf/pedestrian/articulated.xml``; the asset tests check
that each one exists. Sizes, masses and limits live in the XML and its
``README_articulated.md``; the gait reads segment lengths from the compiled model.
"""

from __future__ import annotations

from pathlib import Path

from saatt_mj.paths import assets_dir


def articulated_xml() -> Path:
    """``assets/mjcf/pedestrian/articulated.xml`` (source checkout or installed wheel)."""
    return assets_dir() / "mjcf" / "pedestrian" / "articulated.xml"


def articulated_scene_xml() -> Path:
    return assets_dir() / "mjcf" / "pedestrian" / "articulated_scene.xml"


# Bodies, in the order of SegmentPoses.pos / .quat.
SEGMENTS: tuple[str, ...] = (
    "pelvis",
    "torso",
    "head",
    "left_upper_arm",
    "left_lower_arm",
    "right_upper_arm",
    "right_lower_arm",
    "left_thigh",
    "left_shin",
    "left_foot",
    "right_thigh",
    "right_shin",
    "right_foot",
)

ROOT_JOINT = "root"  # free joint of the IK model (pelvis pose)
# The entity replaces the free joint with these scalar joints (slides along world x, y,
# z, then hinges about z, y, x: yaw, pitch, roll of the pelvis).
ENTITY_ROOT_JOINTS: tuple[str, ...] = (
    "root_x",
    "root_y",
    "root_z",
    "root_yaw",
    "root_pitch",
    "root_roll",
)
HINGES: tuple[str, ...] = (
    "lumbar_yaw",
    "lumbar_pitch",
    "lumbar_roll",
    "neck_yaw",
    "neck_pitch",
    "left_shoulder_flex",
    "left_shoulder_abd",
    "left_elbow",
    "right_shoulder_flex",
    "right_shoulder_abd",
    "right_elbow",
    "left_hip_flex",
    "left_hip_abd",
    "left_hip_rot",
    "left_knee",
    "left_ankle",
    "left_subtalar",
    "right_hip_flex",
    "right_hip_abd",
    "right_hip_rot",
    "right_knee",
    "right_ankle",
    "right_subtalar",
)

# Sites.
PELVIS_SITE = "pelvis_centre"
CHEST_SITE = "chest"  # its x axis is the body (torso) facing
GAZE_SITE = "gaze"  # between the eyes; its x axis is the gaze direction
LEFT_ANKLE_SITE = "left_ankle"  # ankle-joint centre, the foot's gait target
RIGHT_ANKLE_SITE = "right_ankle"
LEFT_SOLE_SITE = "left_sole"
RIGHT_SOLE_SITE = "right_sole"

# Geoms.
FOOTPRINT_GEOM = "footprint"  # the metrics' 0.3 m radius; collides with the wheelchair bumper
SEGMENT_GEOMS: tuple[str, ...] = SEGMENTS  # one collision geom per body, named like it

# Actuators the entity adds (walking drives on root_x, root_y, as in pedestrian.xml).
WALK_ACTUATORS: tuple[str, ...] = ("walk_x", "walk_y")

# Sensors.
SENSOR_POSITION = "position"
SENSOR_BODY_AXIS = "body_axis"
SENSOR_GAZE_AXIS = "gaze_axis"

DEFAULT_CLASSES: tuple[str, ...] = ("articulated", "visual", "collision", "footprint", "segment")
