"""How smooth a gait change is: one definition for the composite and the rule-switched baseline.

A gait change is a change of the leading expert (the argmax of the gating
weights; for the baseline, whose weights are one-hot, the expert its rule
chose: the band's expert, or recovery while tilted) from one gait expert to
another.  Changes into or out of recovery are not gait changes: they follow a
fall rather than cause one.

Debounce: a new leader counts only once it has led DEBOUNCE_S (half a 0.4 s
stride) in a row; the change is dated to the first step it led.  Shorter
stretches are flicker and are ignored, so a leader that changes and reverts
within DEBOUNCE_S gives no change at all, and one that flickers A B A B ...
gives none either.  The first stretch of DEBOUNCE_S sets the initial leader.

Around each change at step k, in the window k - W .. k + W (W = WINDOW_S,
clipped to the record):
  * peak acceleration and jerk: the largest |a| and |j|, from finite differences
    of the trunk's world linear velocity at the 25 Hz control rate (a_t =
    (v_t - v_{t-1}) / dt, j_t = (a_t - a_{t-1}) / dt): what the trunk feels
    averaged over each 40 ms policy step, not the 1 kHz physics' spikes;
  * speed drop: the mean forward speed over the W steps before k minus the lowest
    forward speed from k to k + W, at least 0 (the speed the change cost);
  * roll and pitch excursion: max - min of each angle in the window, deg (it
    includes the gait's own rocking, alike for both policies);
  * fell: a fall (as `tasks.falls.FallCounter` counts them) begins within
    FALL_HORIZON_S after k.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from skillswitch.evaluate.rollout import DT
from skillswitch.robot.constants import CONTROL_HZ
from skillswitch.tasks.goal import EXPERTS, PERIODIC_EXPERTS

DEBOUNCE_S = 0.2
WINDOW_S = 0.5
FALL_HORIZON_S = 2.0
DEBOUNCE_STEPS = int(round(DEBOUNCE_S * CONTROL_HZ))      # 5
WINDOW_STEPS = int(round(WINDOW_S * CONTROL_HZ))          # 12 (0.48 s) each side
FALL_HORIZON_STEPS = int(round(FALL_HORIZON_S * CONTROL_HZ))
_GAITS = frozenset(EXPERTS.index(n) for n in PERIODIC_EXPERTS)


@dataclasses.dataclass(frozen=True)
class Transition:
    step: int                 # first step the new leader led
    source: str
    target: str
    peak_acceleration: float  # m/s^2
    peak_jerk: float          # m/s^3
    speed_drop: float         # m/s
    roll_excursion: float     # deg
    pitch_excursion: float    # deg
    fell: bool                # a fall began within FALL_HORIZON_S


def leader_changes(leader: np.ndarray, hold_steps: int = DEBOUNCE_STEPS) -> list[tuple[int, int, int]]:
    """(step, old, new) of each debounced change in one robot's leading-expert record (T,) of
    expert indices: a leader counts once it has led `hold_steps` in a row (see the module)."""
    edges = np.flatnonzero(np.diff(leader)) + 1
    starts = np.concatenate(([0], edges))
    stops = np.concatenate((edges, [len(leader)]))
    current, changes = None, []
    for start, stop in zip(starts.tolist(), stops.tolist()):
        label = int(leader[start])
        if stop - start < hold_steps or label == current:
            continue
        if current is not None:
            changes.append((start, current, label))
        current = label
    return changes


def robot_transitions(leader: np.ndarray, velocity: np.ndarray, forward_speed: np.ndarray, roll_deg: np.ndarray,
                      pitch_deg: np.ndarray, fall_onsets: list[int]) -> list[Transition]:
    """The gait changes of one robot's record: leader (T,), velocity (T, 3) world, forward speed,
    roll and pitch (T,), and the steps at which its falls began."""
    accel = np.full(len(leader), np.nan)
    jerk = np.full(len(leader), np.nan)
    accel[1:] = np.linalg.norm(np.diff(velocity, axis=0), axis=1) / DT
    jerk[2:] = np.linalg.norm(np.diff(np.diff(velocity, axis=0), axis=0), axis=1) / DT ** 2
    onsets = np.asarray(fall_onsets, dtype=int)
    out = []
    for k, old, new in leader_changes(leader):
        if old not in _GAITS or new not in _GAITS:
            continue
        lo, hi = max(0, k - WINDOW_STEPS), min(len(leader), k + WINDOW_STEPS + 1)
        before = forward_speed[lo:k]
        drop = float(before.mean() - forward_speed[k:hi].min()) if len(before) else 0.0
        out.append(Transition(
            step=k, source=EXPERTS[old], target=EXPERTS[new],
            peak_acceleration=float(np.nanmax(accel[lo:hi], initial=0.0)),
            peak_jerk=float(np.nanmax(jerk[lo:hi], initial=0.0)),
            speed_drop=max(0.0, drop),
            roll_excursion=float(np.ptp(roll_deg[lo:hi])),
            pitch_excursion=float(np.ptp(pitch_deg[lo:hi])),
            fell=bool(((onsets >= k) & (onsets <= k + FALL_HORIZON_STEPS)).any())))
    return out


def transition_statistics(weights: np.ndarray, velocity: np.ndarray, forward_speed: np.ndarray, roll_deg: np.ndarray,
                          pitch_deg: np.ndarray, fall_onsets: list[list[int]]) -> dict:
    """The gait changes of a batch record (T, N, ...; weights (T, N, 5) in EXPERTS order, each
    robot's fall onsets) summed up: count, falls within FALL_HORIZON_S, the metrics' means (None
    without a change), the largest jerk, and how often each (old -> new) change happened."""
    leader = weights.argmax(axis=-1)
    found = [t for n in range(leader.shape[1])
             for t in robot_transitions(leader[:, n], velocity[:, n], forward_speed[:, n], roll_deg[:, n],
                                        pitch_deg[:, n], fall_onsets[n])]

    def mean(key: str) -> float | None:
        return float(np.mean([getattr(t, key) for t in found])) if found else None

    pairs: dict[str, int] = {}
    for t in found:
        pairs[f"{t.source}->{t.target}"] = pairs.get(f"{t.source}->{t.target}", 0) + 1
    return {
        "count": len(found),
        "per_episode": len(found) / leader.shape[1],
        "falls_within_2s": sum(t.fell for t in found),
        "peak_acceleration_mean": mean("peak_acceleration"),
        "peak_jerk_mean": mean("peak_jerk"),
        "peak_jerk_max": max((t.peak_jerk for t in found), default=None),
        "speed_drop_mean": mean("speed_drop"),
        "roll_excursion_mean": mean("roll_excursion"),
        "pitch_excursion_mean": mean("pitch_excursion"),
        "pairs": dict(sorted(pairs.items())),
        "window_s": WINDOW_STEPS * DT,
        "debounce_s": DEBOUNCE_STEPS * DT,
    }


def format_transitions(stats: dict) -> str:
    """`transition_statistics` as one line per figure, for the CLI's table output."""
    def number(key: str, unit: str) -> str:
        return "-" if stats[key] is None else f"{stats[key]:.2f} {unit}"

    return "\n".join((
        f"gait changes (debounced {stats['debounce_s']:.2f} s, window +-{stats['window_s']:.2f} s): {stats['count']} "
        f"({stats['per_episode']:.2f} per episode; {', '.join(f'{k} {v}' for k, v in stats['pairs'].items()) or 'none'})",
        f"  falls within 2 s after one: {stats['falls_within_2s']}",
        f"  mean peak acceleration {number('peak_acceleration_mean', 'm/s^2')}, mean peak jerk "
        f"{number('peak_jerk_mean', 'm/s^3')}, mean speed drop {number('speed_drop_mean', 'm/s')}",
        f"  mean roll excursion {number('roll_excursion_mean', 'deg')}, mean pitch excursion "
        f"{number('pitch_excursion_mean', 'deg')}"))
