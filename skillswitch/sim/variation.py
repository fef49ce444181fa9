"""One robot's model changed from the nominal A1: the physical quantities a deployment randomizes.

`ModelVariation` keeps the compiled model's nominal values and writes a variation into one
robot's own MjModel (`A1Batch.models[i]`), always relative to the nominal, so a new episode's
draw replaces the last instead of compounding on it.  Every quantity is a plain model array
that MuJoCo reads at each physics step, so a variation costs nothing while stepping.
"""
from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from skillswitch.robot.constants import NUM_JOINTS

_JOINT_DOFS = slice(6, 6 + NUM_JOINTS)   # after the trunk's free joint


class Variation(NamedTuple):
    """What one robot's model is, relative to the nominal A1; `NOMINAL` changes nothing."""

    damping_add: np.ndarray | float = 0.0         # (12,) N m s / rad added to each joint's damping
    frictionloss_scale: np.ndarray | float = 1.0  # (12,) x each joint's dry friction
    armature_add: np.ndarray | float = 0.0        # (12,) kg m^2 added to each joint's rotor inertia
    mass_scale: np.ndarray | float = 1.0          # (nbody - 1,) x each link's mass and inertia
    com_offset: np.ndarray | float = 0.0          # (3,) m added to the trunk's centre of mass, in the trunk frame
    kp_scale: np.ndarray | float = 1.0            # (12,) x each PD's proportional gain
    kd_scale: np.ndarray | float = 1.0            # (12,) x each PD's derivative gain
    torque_scale: np.ndarray | float = 1.0        # (12,) x each motor's torque limit
    pose_offset: np.ndarray | float = 0.0         # (12,) rad: each PD holds its target plus this (a calibration error)
    solref_timeconst: float | None = None         # s: every contact's time constant (None: the model's own)


NOMINAL = Variation()


class ModelVariation:
    """The nominal values of the quantities `Variation` changes, and `apply` to write one into a model."""

    def __init__(self, model: mujoco.MjModel):
        self.trunk = model.body("trunk").id
        self.damping = model.dof_damping[_JOINT_DOFS].copy()
        self.frictionloss = model.dof_frictionloss[_JOINT_DOFS].copy()
        self.armature = model.dof_armature[_JOINT_DOFS].copy()
        self.mass = model.body_mass[1:].copy()
        self.inertia = model.body_inertia[1:].copy()
        self.trunk_com = model.body_ipos[self.trunk].copy()
        self.kp = model.actuator_gainprm[:, 0].copy()
        self.kd = -model.actuator_biasprm[:, 2].copy()
        self.force_range = model.actuator_forcerange.copy()
        self.solref = model.geom_solref.copy()

    @property
    def links(self) -> int:
        """How many bodies a mass scale has one entry for (every body but the world)."""
        return len(self.mass)

    def apply(self, model: mujoco.MjModel, v: Variation) -> None:
        """Make `model` the nominal A1 changed by `v`."""
        model.dof_damping[_JOINT_DOFS] = self.damping + v.damping_add
        model.dof_frictionloss[_JOINT_DOFS] = self.frictionloss * v.frictionloss_scale
        model.dof_armature[_JOINT_DOFS] = self.armature + v.armature_add
        mass_scale = np.broadcast_to(v.mass_scale, self.mass.shape)
        model.body_mass[1:] = self.mass * mass_scale
        model.body_inertia[1:] = self.inertia * mass_scale[:, None]
        model.body_ipos[self.trunk] = self.trunk_com + v.com_offset
        # a position actuator's force is gain * ctrl + bias0 + bias1 * q + bias2 * qdot, so
        # kp (ctrl + offset - q) - kd qdot is gain kp, bias (kp offset, -kp, -kd)
        kp = self.kp * v.kp_scale
        model.actuator_gainprm[:, 0] = kp
        model.actuator_biasprm[:, 0] = kp * v.pose_offset
        model.actuator_biasprm[:, 1] = -kp
        model.actuator_biasprm[:, 2] = -self.kd * v.kd_scale
        model.actuator_forcerange[:] = self.force_range * np.asarray(v.torque_scale, dtype=float).reshape(-1, 1)
        model.geom_solref[:] = self.solref
        if v.solref_timeconst is not None:
            model.geom_solref[:, 0] = v.solref_timeconst
