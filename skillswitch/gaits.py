"""Gait contact patterns and phase clocks.

A gait is a stride period, a duty factor (fraction of the stride a foot is in
stance) and, per foot, the phase at which its stance starts.  Gait literature
(and docs/design.md's gait timing) lists feet FL, FR, RL, RR; skillswitch arrays
are FR, FL, RR, RL, and the conversion happens here, once.

Foot i is in stance at phase phi when (phi - offset_i) mod 1 < duty.

Gallop: the default `gallop` is the *transverse* gallop (offsets FL, FR, RL, RR
= 0, .8, .7, .5, duty .4), the dog's gallop.  With duty .4 each foot carries
its share of the body's weight impulse over 40 % of the stride, about half the
peak force the rotary gallop's duty .2 needs, which matters under the A1's
33.5 N m torque limit; its front and rear pairs land 0.2 stride apart, so it
stays distinct from the bound.  The cheetah's `rotary_gallop` is registered too
for ablations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from skillswitch.errors import SkillswitchError

# index of each FL-first foot in our FR, FL, RR, RL order
_FL_FIRST_TO_OURS = {"FL": 1, "FR": 0, "RL": 3, "RR": 2}


@dataclass(frozen=True)
class ContactPattern:
    """Stance timing of one gait; `offsets` are in FR, FL, RR, RL order."""

    name: str
    offsets: tuple[float, float, float, float]
    duty: float

    def desired_contact(self, phase: np.ndarray) -> np.ndarray:
        """(N, 4) bool: which feet should be in stance at `phase` (N,) in [0, 1)."""
        return _in_stance(np.asarray(phase, dtype=float), self._offsets, self.duty)

    @cached_property
    def _offsets(self) -> np.ndarray:
        return np.array(self.offsets)


def _from_literature(name: str, fl: float, fr: float, rl: float, rr: float, duty: float) -> ContactPattern:
    offsets = [0.0] * 4
    for foot, value in zip(("FL", "FR", "RL", "RR"), (fl, fr, rl, rr)):
        offsets[_FL_FIRST_TO_OURS[foot]] = value
    return ContactPattern(name, tuple(offsets), duty)


# Stance starts as a fraction of the stride, listed FL, FR, RL, RR.
PATTERNS: dict[str, ContactPattern] = {
    p.name: p
    for p in (
        _from_literature("trot", 0.0, 0.5, 0.5, 0.0, duty=0.5),
        _from_literature("pace", 0.0, 0.5, 0.0, 0.5, duty=0.5),
        _from_literature("bound", 0.0, 0.0, 0.5, 0.5, duty=0.4),
        _from_literature("gallop", 0.0, 0.8, 0.7, 0.5, duty=0.4),
        _from_literature("rotary_gallop", 0.0, 0.143, 0.643, 0.5, duty=0.2),
    )
}


def pattern(name: str, duty: float | None = None) -> ContactPattern:
    """The named contact pattern, optionally with another duty factor."""
    if name not in PATTERNS:
        raise SkillswitchError(f"unknown gait {name!r}; valid gaits: {', '.join(PATTERNS)}")
    base = PATTERNS[name]
    if duty is None:
        return base
    if not 0.0 < duty < 1.0:
        raise SkillswitchError(f"gait duty factor must be in (0, 1), got {duty}")
    return ContactPattern(base.name, base.offsets, float(duty))


def phase_features(phase: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(N, 2): (sin 2 pi phi, cos 2 pi phi), the policy's view of the clock of
    each robot (phase of shape (N,)); written into `out` when given."""
    phase = np.asarray(phase, dtype=float)
    if out is None:
        out = np.empty((phase.shape[0], 2))
    _phase_features(phase, out)
    return out


class PhaseClock:
    """One phase per robot, advancing by dt / period each policy step.

    The phase is computed from an integer step count, (phi0 + k dt / period)
    mod 1, so it does not drift by accumulated rounding over long episodes."""

    def __init__(self, num: int, period: float, dt: float):
        if not period > 0.0:
            raise SkillswitchError(f"gait period must be > 0 s, got {period}")
        self.period = float(period)
        self.dt = float(dt)
        self.start = np.zeros(int(num))
        self.count = np.zeros(int(num), dtype=np.int64)
        self.phase = np.zeros(int(num))

    def reset(self, idx, phase) -> None:
        self.start[idx] = np.mod(phase, 1.0)
        self.count[idx] = 0
        self.phase[idx] = self.start[idx]

    def advance(self) -> np.ndarray:
        self.phase = _advance(self.count, self.start, self.dt, self.period)
        return self.phase


# The clock's and the patterns' arithmetic as compiled loops, one call each a policy step (at one
# robot a numpy call costs more than its floats); the same operations in the same order as numpy's.
@njit(cache=True)
def _advance(count, start, dt, period):
    """count += 1, and a new phase array (count dt / period + start) mod 1."""
    phase = np.empty(count.shape[0])
    for i in range(count.shape[0]):
        count[i] += 1
        phase[i] = (count[i] * dt / period + start[i]) % 1.0
    return phase


@njit(cache=True)
def _phase_features(phase, out):
    """out[i] = (sin 2 pi phi_i, cos 2 pi phi_i)."""
    for i in range(phase.shape[0]):
        angle = phase[i] * (2.0 * np.pi)
        out[i, 0] = math.sin(angle)
        # cos x as sin(x + pi / 2), as the policies were trained (cos x's float can differ in the last bit)
        out[i, 1] = math.sin(angle + 0.5 * np.pi)


@njit(cache=True)
def _in_stance(phase, offsets, duty):
    """(N, feet) bool: (phase - offset) mod 1 < duty."""
    out = np.empty((phase.shape[0], offsets.shape[0]), dtype=np.bool_)
    for i in range(phase.shape[0]):
        for f in range(offsets.shape[0]):
            out[i, f] = (phase[i] - offsets[f]) % 1.0 < duty
    return out
