"""Falls, defined once: down (`is_fallen`), back on its feet (`on_its_feet`), a fall (`FallCounter`),
and single-skill recovery's measure of success (`recovered_upright`).

Two standing standards, each named for what it measures:
  - on its feet (a fall is over): not down, trunk within 30 deg of upright and above 0.15 m, for
    0.5 s.  The shipped pace and bound ride at 0.19-0.21 m and pitch to 20-24 deg, so a stricter
    test counted a robot that got up and bounded on as down for the rest of the run.
  - recovered (the recovery skill did its job): trunk within 15 deg and above 0.22 m for 0.5 s,
    complete within 3 s; it judges a robot that is meant to end standing still.
"""
from __future__ import annotations

import numpy as np

from skillswitch.robot.constants import CONTROL_HZ

ON_FEET_TILT_DEG = 30.0
ON_FEET_HEIGHT_M = 0.15
ON_FEET_HOLD_S = 0.5
ON_FEET_HOLD_STEPS = int(round(ON_FEET_HOLD_S * CONTROL_HZ))
RECOVERED_TILT_DEG = 15.0
RECOVERED_HEIGHT_M = 0.22
RECOVERY_DEADLINE_S = 3.0   # a fall or a recovery episode has this long to end on its feet


def is_fallen(s, cos_fall_tilt: float) -> np.ndarray:
    """(N,) bool, down: the trunk, a hip or a thigh touches the floor, or the trunk tilts past the
    angle whose cosine is `cos_fall_tilt`.  A calf brushing the floor is no fall (it costs the
    body-contact reward), so early exploration is not cut short by it."""
    return s.base_contact | (s.base_rot[:, 2, 2] < cos_fall_tilt)


def on_its_feet(fallen: np.ndarray, tilt_deg: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Whether the robot stands as a fall's end asks (for ON_FEET_HOLD_S in a row)."""
    return ~fallen & (tilt_deg < ON_FEET_TILT_DEG) & (height > ON_FEET_HEIGHT_M)


def recovered_upright(tilt_deg: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Whether the robot stands as single-skill recovery's success asks (for ON_FEET_HOLD_S in a row)."""
    return (tilt_deg < RECOVERED_TILT_DEG) & (height > RECOVERED_HEIGHT_M)


class FallCounter:
    """A fall is the first step a robot is down after it was on its feet for ON_FEET_HOLD_S (since
    its start or its last fall): struggling on the floor is one fall, tipping over through a
    tilted step before the trunk goes down is still one, and a robot that starts down has not
    fallen."""

    def __init__(self, num: int):
        self.steps_on_feet = np.zeros(num, dtype=np.int64)
        self.armed = np.ones(num, dtype=bool)   # on its feet long enough that going down is a fall

    def reset(self, idx, started_down: np.ndarray) -> None:
        self.steps_on_feet[idx] = 0
        self.armed[idx] = ~np.asarray(started_down, dtype=bool)

    def update(self, fallen: np.ndarray, up: np.ndarray) -> np.ndarray:
        """(N,) bool: a fall begins at this step."""
        fell = fallen & self.armed
        self.steps_on_feet = np.where(up, self.steps_on_feet + 1, 0)
        self.armed = (self.armed & ~fell) | (self.steps_on_feet >= ON_FEET_HOLD_STEPS)
        return fell
