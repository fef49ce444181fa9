"""Random pushes on the trunk, one scheme for every task (training and evaluation alike)."""
from __future__ import annotations

import numpy as np

from skillswitch.robot.constants import CONTROL_HZ

DT = 1.0 / CONTROL_HZ


class RandomPushes:
    """Horizontal pushes of `force` N in a uniformly random direction for `duration_s`; each
    robot's next push comes [0.5, 1.5] x `interval_s` after its last (or after its reset)."""

    def __init__(self, num: int, force: float, duration_s: float, interval_s: float, rng: np.random.Generator):
        self.force, self.duration_s, self.interval_s, self.rng = float(force), duration_s, interval_s, rng
        self.next_push = np.full(num, np.inf)

    def _interval(self, n: int) -> np.ndarray:
        return np.round(self.rng.uniform(0.5, 1.5, size=n) * self.interval_s / DT)

    def reset(self, idx: np.ndarray) -> None:
        """Robots `idx` start an episode: their first push comes one interval from now."""
        self.next_push[idx] = self._interval(len(idx))

    def apply(self, sim, steps: np.ndarray) -> None:
        """Start the pushes due at the robots' episode step counters `steps`."""
        due = np.flatnonzero(steps >= self.next_push)
        if len(due):
            angle = self.rng.uniform(-np.pi, np.pi, size=len(due))
            force = self.force * np.stack((np.cos(angle), np.sin(angle), np.zeros_like(angle)), axis=1)
            sim.push(due, force, self.duration_s)
            self.next_push[due] = steps[due] + self._interval(len(due))
