"""Left-right mirror symmetry of the single-skill tasks, for data augmentation.

The A1 is left-right symmetric (to 2 mm of trunk centre of mass), so a
transition (s, a, r, s') mirrored through the robot's sagittal plane is a
transition of the same task with the same reward, wherever the task itself is
symmetric.  Each observation block says once how it mirrors (a linear map):
  gravity_base, lin_vel_heading   the lateral component changes sign;
  ang_vel_base                    roll and yaw rates change sign (an axial vector);
  joint_pos_minus_nominal,        legs swap (FR <-> FL, RR <-> RL), the abduction
  previous_action, the action     angle changes sign (thigh and calf turn about
                                  the lateral axis and keep theirs);
  yaw_rate_command                changes sign;
  speed_command                   keeps its value;
  desired_contact                 feet swap (FR <-> FL, RR <-> RL): the mirrored
                                  pattern at the shifted clock is the mirror legs';
  phase_sin_cos                   the clock shifts by the gait's mirror shift: a
                                  contact pattern is symmetric if every leg's stance
                                  offset differs from its mirror leg's by one shift s
                                  (bound 0, trot and pace 1/2); the transverse and
                                  rotary gallops have a lead leg and none.
`observation_mirror` builds a layout's map (None where a block or the pattern
has no mirror); `mirror_rows` applies it to part of a sampled batch.
"""
from __future__ import annotations

import numpy as np

from skillswitch.gaits import ContactPattern
from skillswitch.robot.constants import LEGS, NUM_JOINTS
from skillswitch.tasks.layout import ObservationLayout

MIRROR_LEG = {"FR": "FL", "FL": "FR", "RR": "RL", "RL": "RR"}
JOINTS_PER_LEG = NUM_JOINTS // len(LEGS)   # (abduction, thigh, calf)


def _joint_mirror() -> np.ndarray:
    m = np.zeros((NUM_JOINTS, NUM_JOINTS))
    for i, leg in enumerate(LEGS):
        j = LEGS.index(MIRROR_LEG[leg])
        for k, sign in enumerate((-1.0, 1.0, 1.0)):
            m[JOINTS_PER_LEG * i + k, JOINTS_PER_LEG * j + k] = sign
    return m


JOINT_MIRROR = _joint_mirror()     # mirrored joints = JOINT_MIRROR @ joints; also the action's map

_FIXED_BLOCKS = {
    "gravity_base": np.diag([1.0, -1.0, 1.0]),
    "lin_vel_heading": np.diag([1.0, -1.0, 1.0]),
    "ang_vel_base": np.diag([-1.0, 1.0, -1.0]),
    "joint_pos_minus_nominal": JOINT_MIRROR,
    "previous_action": JOINT_MIRROR,
    "yaw_rate_command": np.array([[-1.0]]),
    "speed_command": np.array([[1.0]]),
    "desired_contact": np.eye(len(LEGS))[[LEGS.index(MIRROR_LEG[leg]) for leg in LEGS]],
}


def mirror_shift(contact: ContactPattern) -> float | None:
    """The phase shift s (in strides, [0, 1)) under which `contact`'s mirror image is itself:
    offset[leg] - offset[mirror leg] = s for every leg; None if there is none."""
    offsets = dict(zip(LEGS, contact.offsets))
    shifts = [(offsets[leg] - offsets[MIRROR_LEG[leg]]) % 1.0 for leg in LEGS]
    s = shifts[0]
    if any(min(abs(d - s), 1.0 - abs(d - s)) > 1e-9 for d in shifts):
        return None
    return 0.0 if min(s, 1.0 - s) < 1e-9 else s


def _clock_shift(s: float) -> np.ndarray:
    """(sin, cos) of phase phi -> (sin, cos) of phi + s: a rotation by 2 pi s."""
    c, n = np.cos(2 * np.pi * s), np.sin(2 * np.pi * s)
    return np.array([[c, n], [-n, c]])


def observation_mirror(layout: ObservationLayout, contact: ContactPattern | None) -> np.ndarray | None:
    """The (dim, dim) map M with mirrored obs = M @ obs for a task of `layout` whose gait is
    `contact` (None: no clock), or None if a block or the gait has no mirror image."""
    m = np.zeros((layout.dim, layout.dim))
    for name, where in layout.slices.items():
        if name == "phase_sin_cos":
            s = None if contact is None else mirror_shift(contact)
            if s is None:
                return None
            block = _clock_shift(s)
        elif name in _FIXED_BLOCKS:
            block = _FIXED_BLOCKS[name]
        else:
            return None
        m[where, where] = block
    return m


def mirror_rows(batches: dict, obs_mirror: np.ndarray, fraction: float) -> dict:
    """`batches` ((..., B, dim) arrays from `ReplayBuffer.sample`) with the first `fraction` of
    each batch's B rows replaced by their mirror images: obs, next_obs and action mirrored, the
    reward and everything else as sampled (the rows are a random draw, so the first ones are as
    good as any).  The arrays given are not modified."""
    n = int(round(fraction * batches["obs"].shape[-2]))
    if n == 0:
        return batches
    out = dict(batches)
    for key, m in (("obs", obs_mirror), ("next_obs", obs_mirror), ("action", JOINT_MIRROR)):
        x = np.array(batches[key])
        x[..., :n, :] = x[..., :n, :] @ m.T.astype(x.dtype)
        out[key] = x
    return out


__all__ = ["JOINT_MIRROR", "MIRROR_LEG", "mirror_rows", "mirror_shift", "observation_mirror"]
