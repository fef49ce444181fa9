"""The Unitree A1 model: the MJCF and the constants read from it."""
from skillswitch.robot.constants import (
    A1_XML,
    CONTROL_HZ,
    FOOT_NAMES,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    KD,
    KP,
    LEGS,
    NOMINAL_POSE,
    NUM_JOINTS,
    PHYSICS_HZ,
    SUBSTEPS,
    TORQUE_LIMIT,
    load_model,
)

__all__ = [
    "A1_XML", "CONTROL_HZ", "FOOT_NAMES", "JOINT_LOWER", "JOINT_NAMES", "JOINT_UPPER", "KD", "KP",
    "LEGS", "NOMINAL_POSE", "NUM_JOINTS", "PHYSICS_HZ", "SUBSTEPS", "TORQUE_LIMIT", "load_model",
]
