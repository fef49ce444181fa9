"""Leg-kinematics odometry: the trunk's velocity from the stance feet, the classical estimator.

A foot in stance does not move, so the trunk moves opposite to the foot's motion
relative to it: in the base frame

    v_base = -(J_foot(q) qdot + omega x r_foot(q))       averaged over the feet in contact

with r_foot the foot (site) position relative to the trunk, J_foot its Jacobian
with respect to the leg's joints (the model's own, `mujoco.mj_jacSite`, at the
measured joint angles on a trunk fixed at the origin) and omega the IMU's angular
velocity.  The result is rotated into the heading frame (the trunk's yaw only) by
the roll and pitch the measured gravity direction gives, so it compares with
`RobotState.lin_vel_heading` and the estimator.  With no foot in contact (flight
phases of the bound and the gallop, a robot on its back) it holds its last value.
It reads any object with RobotState's field names: a RobotState, or
`tasks.sensors.Readings`.
"""
from __future__ import annotations

import mujoco
import numpy as np

from skillswitch.robot.constants import FOOT_NAMES, load_model


def heading_from_base(v_base: np.ndarray, gravity_base: np.ndarray) -> np.ndarray:
    """(N, 3) base-frame vectors in the heading frame, given the unit gravity direction in the base frame.

    R = R_yaw R_pitch R_roll, and the heading frame is R_yaw's, so v_heading = R_pitch R_roll v_base;
    the gravity direction in the base frame is minus R's last row, (sin p, -cos p sin r, -cos p cos r)."""
    g = gravity_base / np.linalg.norm(gravity_base, axis=1, keepdims=True)
    pitch = np.arcsin(np.clip(g[:, 0], -1.0, 1.0))
    roll = np.arctan2(-g[:, 1], -g[:, 2])
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    x, y, z = v_base[:, 0], v_base[:, 1], v_base[:, 2]
    y_r, z_r = cr * y - sr * z, sr * y + cr * z          # roll about x
    return np.stack((cp * x + sp * z_r, y_r, -sp * x + cp * z_r), axis=1)   # pitch about y


class LegOdometry:
    """Leg odometry for N robots: `__call__(readings)` gives (N, 3) heading-frame velocities."""

    def __init__(self, num: int):
        self.model = load_model()
        self.data = mujoco.MjData(self.model)
        self.sites = [self.model.site(name).id for name in FOOT_NAMES]
        self.last = np.zeros((int(num), 3))
        self._jac = np.zeros((3, self.model.nv))

    def reset(self, idx=None) -> None:
        """Robots `idx` (default all) start a new episode at rest."""
        self.last[slice(None) if idx is None else np.atleast_1d(idx)] = 0.0

    def feet(self, joint_pos: np.ndarray, joint_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(4, 3) foot positions relative to the trunk and (4, 3) their velocities from the joints, base frame."""
        d = self.data
        d.qpos[:7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        d.qpos[7:] = joint_pos
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        pos, vel = np.empty((4, 3)), np.empty((4, 3))
        for k, site in enumerate(self.sites):
            mujoco.mj_jacSite(self.model, d, self._jac, None, site)
            pos[k] = d.site_xpos[site]
            vel[k] = self._jac[:, 6:] @ joint_vel
        return pos, vel

    def base_velocity(self, joint_pos, joint_vel, ang_vel_base, contact) -> np.ndarray:
        """(N, 3) base-frame trunk velocity from the stance feet; NaN where no foot is in contact."""
        out = np.full((len(joint_pos), 3), np.nan)
        for n in range(len(joint_pos)):
            stance = np.asarray(contact[n], bool)
            if stance.any():
                pos, vel = self.feet(joint_pos[n], joint_vel[n])
                out[n] = -(vel[stance] + np.cross(ang_vel_base[n], pos[stance])).mean(axis=0)
        return out

    def __call__(self, s) -> np.ndarray:
        v = heading_from_base(self.base_velocity(s.joint_pos, s.joint_vel, s.ang_vel_base, s.foot_contact),
                              s.gravity_base)
        held = np.isnan(v).any(axis=1)
        self.last[~held] = v[~held]
        return self.last.copy()
