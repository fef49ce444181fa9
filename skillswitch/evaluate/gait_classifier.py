"""Name the gait in a footfall sequence.

From per-foot contact sequences: the stride period is the strongest period in
the feet's contact signals between 0.15 and 1.5 s; each foot's phase after FL
is the phase lag of its contact signal's component at the stride frequency
(the centre of its stance: for feet of equal duty factor, their touchdown
lag), and the nearest template gait is named.  Working on the stance as a
whole rather than on touchdowns makes the estimate robust to chatter: a foot
that taps the floor at the 25 Hz control rate, or brushes it during a swing,
shifts its stance centre by little, where it would add touchdowns.  Irregular
footfalls (little of a foot's contact variance at the stride frequency,
relative phases that change from stride to stride) or too few strides give
"none".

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
STRIDE_RANGE_S = (0.15, 1.5)  # stride periods searched
MIN_STRIDE_POWER = 0.25       # share of a foot's contact variance at the stride frequency (square wave: 0.44-0.81)
MIN_PHASE_COHERENCE = 0.8     # mean resultant length of a foot's per-stride phase lags below this: they scatter
MAX_TEMPLATE_ERROR = 0.125    # largest circular phase error (stride fraction) still called a match


@dataclass(frozen=True)
class GaitEstimate:
    gait: str                          # trot, pace, bound, gallop, pronk, walk, or none
    period_s: float | None = None      # stride period
    phases: tuple | None = None        # phase lag of FR, FL, RR, RL after FL, stride fraction
    duty: tuple | None = None          # fraction of time in stance, FR, FL, RR, RL
    error: float | None = None         # largest phase error to the named template
    reason: str = ""                   # why "none", when it is


def _circular_distance(a, b):
    d = np.mod(np.asarray(a) - np.asarray(b), 1.0)
    return np.minimum(d, 1.0 - d)


def _stride_period(x: np.ndarray, dt: float) -> float:
    """The period with the most power, summed over the feet, within STRIDE_RANGE_S."""
    n_fft = 8 * len(x)  # zero padding: period resolution well below a sample
    freqs = np.fft.rfftfreq(n_fft, dt)
    power = (np.abs(np.fft.rfft(x, n_fft, axis=0)) ** 2).sum(axis=1)
    band = np.flatnonzero((freqs >= 1.0 / STRIDE_RANGE_S[1]) & (freqs <= 1.0 / STRIDE_RANGE_S[0]))
    return float(1.0 / freqs[band[np.argmax(power[band])]])


def classify_gait(contact: np.ndarray, dt: float) -> GaitEstimate:
    """Classify a (T, 4) bool contact sequence (FR, FL, RR, RL) sampled every `dt` s."""
    contact = np.asarray(contact, dtype=bool)
    duty = tuple(float(x) for x in contact.mean(axis=0))
    x = contact - contact.mean(axis=0)
    variance = (x * x).sum(axis=0)
    if (variance == 0).any():
        return GaitEstimate("none", duty=duty, reason="some foot never changes contact")
    period = _stride_period(x, dt)
    strides = int(len(x) * dt / period)
    if strides < MIN_STRIDES:
        return GaitEstimate("none", period_s=period, duty=duty, reason=f"fewer than {MIN_STRIDES} strides")
    carrier = np.exp(-2j * np.pi * np.arange(len(x)) * dt / period)
    whole = carrier @ x                     # (4,) stride-frequency component of each foot
    power = 2 * np.abs(whole) ** 2 / (len(x) * variance)
    if power.min() < MIN_STRIDE_POWER:
        return GaitEstimate("none", period_s=period, duty=duty,
                            reason=f"foot {int(power.argmin())} has {power.min():.2f} of its contact variance at the stride frequency")
    # per stride: each foot's lag after FL, whose scatter says whether the phase relation holds
    edges = np.round(np.arange(strides + 1) * period / dt).astype(int)
    per_stride = np.stack([carrier[a:b] @ x[a:b] for a, b in zip(edges[:-1], edges[1:])])   # (strides, 4)
    lag = np.angle(per_stride[:, [FL]] * np.conj(per_stride))   # (strides, 4), radians
    resultant = np.abs(np.exp(1j * lag).mean(axis=0))
    if resultant.min() < MIN_PHASE_COHERENCE:
        foot = int(resultant.argmin())
        return GaitEstimate("none", period_s=period, duty=duty, reason=f"foot {foot} phase scatters (R={resultant[foot]:.2f})")
    phases = np.mod(np.angle(whole[FL] * np.conj(whole)) / (2 * np.pi), 1.0)
    phases[FL] = 0.0
    measured = (phases[FR], phases[RR], phases[RL])
    best, best_error = "none", np.inf
    for name, templates in TEMPLATES.items():
        for template in templates:
            error = float(_circular_distance(measured, template).max())
            if error < best_error:
                best, best_error = name, error
    phases = tuple(float(p) for p in phases)
    if best_error > MAX_TEMPLATE_ERROR:
        return GaitEstimate("none", period, phases, duty, best_error, reason=f"nearest gait {best} is {best_error:.2f} of a stride off")
    return GaitEstimate(best, period, phases, duty, best_error)
