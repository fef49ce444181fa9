"""Facts about the A1 model, measured on the compiled model (`skillswitch info`)."""
from __future__ import annotations

import mujoco
import numpy as np

from skillswitch.robot import constants as c


def standing_height(hold_s: float = 2.0) -> float:
    """Trunk height after holding the nominal pose under the PD for `hold_s` s,
    starting from the nominal pose with the feet on the floor."""
    from skillswitch.sim.physics import A1Batch

    sim = A1Batch(1)
    targets = c.NOMINAL_POSE[None]
    for _ in range(int(round(hold_s * c.CONTROL_HZ))):
        state = sim.step(targets)
    return float(state.base_pos[0, 2])


def model_facts() -> dict:
    model = c.load_model()
    return {
        "total_mass_kg": round(float(np.sum(model.body_mass)), 4),
        "joint_names": list(c.JOINT_NAMES),
        "nominal_pose": c.NOMINAL_POSE.tolist(),
        "standing_height_m": round(standing_height(), 4),
        "control_hz": c.CONTROL_HZ,
        "physics_hz": c.PHYSICS_HZ,
        "physics_steps_per_control_step": c.PHYSICS_HZ // c.CONTROL_HZ,
        "joint_lower_rad": np.round(c.JOINT_LOWER, 4).tolist(),
        "joint_upper_rad": np.round(c.JOINT_UPPER, 4).tolist(),
        "kp": float(c.KP[0]),
        "kd": float(c.KD[0]),
        "torque_limit_nm": float(c.TORQUE_LIMIT[0]),
        "foot_radius_m": float(model.geom(c.FOOT_NAMES[0]).size[0]),
        "mujoco_version": mujoco.__version__,
    }
