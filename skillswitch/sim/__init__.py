"""Batched MuJoCo physics for N A1 robots."""
from skillswitch.sim.physics import A1Batch, RobotState

__all__ = ["A1Batch", "RobotState"]
