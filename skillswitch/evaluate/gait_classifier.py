"""Name the gait in a footfall sequence.

From per-foot contact sequences, find touchdowns (swing -> stance), take the
stride period as the median touchdown interval, measure each foot's phase
relative to FL as the circular mean of (t_foot - t_FL) / T over strides, and
name the nearest template gait.  Irregular footfalls (touchdown intervals that
vary, phases that scatter) or too few strides give "none".

Templates are written FL-first like the gait literature; our arrays are
FR, FL, RR, RL and are reordered here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FR, FL, RR, RL = range(4)

# Relative phase of (FR, RR, RL) touchdown after FL touchdown, as a fraction of the stride.
# Each gallop lead is its own template: a robot may lead with either side.
def _rel(fl, fr, rl, rr):
    return tuple(np.mod(np.array([fr, rr, rl]) - fl, 1.0))


TEMPLATES: dict[str, list[tuple[float, float, float]]] = {
    "trot": [_rel(0, 0.5, 0.5, 0)],
    "pace": [_rel(0, 0.5, 0, 0.5)],
    "bound": [_rel(0, 0, 0.5, 0.5)],
    "pronk": [_rel(0, 0, 0, 0)],
    "gallop": [_rel(0, 0.8, 0.7, 0.5), _rel(0.8, 0, 0.5, 0.7),            # transverse, both leads
               _rel(0, 0.143, 0.643, 0.5), _rel(0.143, 0, 0.5, 0.643)],   # rotary, both leads
    "walk": [_rel(0, 0.5, 0.75, 0.25), _rel(0, 0.5, 0.25, 0.75)],         # lateral and diagonal sequence
}

MIN_STRIDES = 3
MAX_INTERVAL_SPREAD = 0.25   # median |interval - T| / T above this: not periodic
MIN_PHASE_COHERENCE = 0.8    # mean resultant length of a foot's phases below this: scattered
MAX_TEMPLATE_ERROR = 0.125   # largest circular phase error (stride fraction) still called a match
# A lift or contact this short is chatter, not a step: one 25 Hz policy step. The
# shortest real phase here is the gallop's 0.14 s stance (duty 0.4 of 0.36 s).
CHATTER_S = 0.04


@dataclass(frozen=True)
class GaitEstimate:
    gait: str                          # trot, pace, bound, gallop, pronk, walk, or none
    period_s: float | None = None      # stride period
    phases: tuple | None = None        # touchdown phase of FR, FL, RR, RL after FL
    duty: tuple | None = None          # fraction of time in stance, FR, FL, RR, RL
    error: float | None = None         # largest phase error to the named template
    reason: str = ""                   # why "none", when it is


def _debounce(contact: np.ndarray, max_samples: int) -> np.ndarray:
    """Remove chatter: runs of at most `max_samples` samples between two runs of the
    other state.  Short lifts are filled first (a foot that bounces inside its
    stance has one touchdown, not two), then short contacts are dropped (a tap
    during a swing is not a step)."""
    out = contact.copy()
    if max_samples < 1:
        return out
    for foot in range(out.shape[1]):
        c = out[:, foot]
        for state in (False, True):
            change = np.flatnonzero(np.diff(c.astype(np.int8))) + 1
            bounds = np.concatenate(([0], change, [len(c)]))
            for start, stop in zip(bounds[:-1], bounds[1:]):
                if c[start] == state and stop - start <= max_samples and start > 0 and stop < len(c):
                    c[start:stop] = not state
    return out


def _circular_distance(a, b):
    d = np.mod(np.asarray(a) - np.asarray(b), 1.0)
    return np.minimum(d, 1.0 - d)


def classify_gait(contact: np.ndarray, dt: float, debounce_s: float = CHATTER_S) -> GaitEstimate:
    """Classify a (T, 4) bool contact sequence (FR, FL, RR, RL) sampled every `dt` s;
    lifts and contacts lasting at most `debounce_s` are chatter."""
    contact = _debounce(np.asarray(contact, dtype=bool), int(np.floor(debounce_s / dt + 1e-9)))
    duty = tuple(float(x) for x in contact.mean(axis=0))
    touchdowns = [np.flatnonzero(~contact[:-1, f] & contact[1:, f]) + 1 for f in range(4)]
    if min(len(t) for t in touchdowns) < MIN_STRIDES:
        return GaitEstimate("none", duty=duty, reason="fewer than 3 touchdowns on some foot")
    intervals = np.concatenate([np.diff(t) for t in touchdowns]).astype(float)
    period = float(np.median(intervals))
    spread = float(np.median(np.abs(intervals - period)) / period)
    if spread > MAX_INTERVAL_SPREAD:
        return GaitEstimate("none", period_s=period * dt, duty=duty, reason=f"touchdown intervals vary by {spread:.2f} of a stride")
    phases = [0.0] * 4
    for foot in (FR, RR, RL):
        rel = []
        for t0 in touchdowns[FL]:
            later = touchdowns[foot][touchdowns[foot] >= t0]
            if len(later) and later[0] - t0 < 1.5 * period:
                rel.append(((later[0] - t0) / period) % 1.0)
        angles = 2 * np.pi * np.asarray(rel)
        resultant = np.hypot(np.cos(angles).mean(), np.sin(angles).mean()) if len(rel) else 0.0
        if resultant < MIN_PHASE_COHERENCE:
            return GaitEstimate("none", period_s=period * dt, duty=duty, reason=f"foot {foot} phase scatters (R={resultant:.2f})")
        phases[foot] = float(np.mod(np.arctan2(np.sin(angles).mean(), np.cos(angles).mean()) / (2 * np.pi), 1.0))
    measured = (phases[FR], phases[RR], phases[RL])
    best, best_error = "none", np.inf
    for name, templates in TEMPLATES.items():
        for template in templates:
            error = float(_circular_distance(measured, template).max())
            if error < best_error:
                best, best_error = name, error
    if best_error > MAX_TEMPLATE_ERROR:
        return GaitEstimate("none", period * dt, tuple(phases), duty, best_error, reason=f"nearest gait {best} is {best_error:.2f} of a stride off")
    return GaitEstimate(best, period * dt, tuple(phases), duty, best_error)
