"""Robot constants, read once from `a1.xml` so the MJCF is the single source of truth.

Leg order is FR, FL, RR, RL (MuJoCo/Unitree order) everywhere in skillswitch;
per leg the joints are hip abduction, hip (thigh), knee (calf).
"""
from __future__ import annotations

import copy
from functools import lru_cache
from pathlib import Path

import mujoco

A1_XML = Path(__file__).with_name("a1.xml")

LEGS = ("FR", "FL", "RR", "RL")
JOINT_KINDS = ("hip", "thigh", "calf")
JOINT_NAMES = tuple(f"{leg}_{kind}_joint" for leg in LEGS for kind in JOINT_KINDS)
FOOT_NAMES = tuple(f"{leg}_foot" for leg in LEGS)
NUM_JOINTS = len(JOINT_NAMES)

PHYSICS_HZ = 1000
CONTROL_HZ = 25
SUBSTEPS = PHYSICS_HZ // CONTROL_HZ  # 40 physics steps per policy step


@lru_cache(maxsize=1)
def _compiled() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(A1_XML))


def load_model() -> mujoco.MjModel:
    """A fresh copy of the compiled A1 model (each robot of a batch owns one,
    so friction, masses or gains can differ per robot); copying is ~50x
    cheaper than compiling the XML again."""
    return copy.copy(_compiled())


def _read_constants():
    model = _compiled()
    names = tuple(model.joint(i).name for i in range(1, model.njnt))
    if names != JOINT_NAMES:
        raise RuntimeError(f"a1.xml joint order {names} differs from {JOINT_NAMES}")
    if model.opt.timestep != 1.0 / PHYSICS_HZ:
        raise RuntimeError(f"a1.xml timestep {model.opt.timestep} is not 1/{PHYSICS_HZ} s")
    home = model.key("home")
    lower, upper = model.jnt_range[1:].T.copy()
    return (
        home.qpos[7:].copy(),
        lower,
        upper,
        model.actuator_gainprm[:, 0].copy(),
        -model.actuator_biasprm[:, 2].copy(),
        model.actuator_forcerange[:, 1].copy(),
    )


NOMINAL_POSE, JOINT_LOWER, JOINT_UPPER, KP, KD, TORQUE_LIMIT = _read_constants()
for _array in (NOMINAL_POSE, JOINT_LOWER, JOINT_UPPER, KP, KD, TORQUE_LIMIT):
    _array.setflags(write=False)

GRAVITY = 9.81   # m/s^2, as the model's option/gravity
