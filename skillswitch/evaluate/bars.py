"""The bars a recipe must pass on every training seed (issue 38), each defined once, by name.

A bar bounds one metric of the study summary (`evaluate.study_summary`):
it passes when lo <= value <= hi, and fails when the seed has no value (a
composite that cannot move its switches has no advantage to show).  The
thresholds below are the issue's; the 3 s of the recovery bar is the one the
evaluation already measures recovery in (`tasks.falls.RECOVERY_DEADLINE_S`).
"""
from __future__ import annotations

from dataclasses import dataclass

from skillswitch.tasks.falls import RECOVERY_DEADLINE_S
from skillswitch.tasks.goal import BANDS, EXPERTS, SWITCH_PATTERNS

GAITS = tuple(e for e in EXPERTS if e != "recovery")
CONTACT_MATCH_MIN = 0.8            # the fraction of steps whose four feet all match the gait's pattern
GALLOP_CONTACT_MATCH_MIN = 0.65    # the gallop's four-beat pattern is the hardest to hold exactly
SPEED_TOLERANCE_MS = 0.2           # a gait's mean forward speed within this of its target
GALLOP_SPEED_MIN_MS = 2.0          # the gallop maximises speed: it has a floor, not a target
RECOVERY_RATE_MIN = 0.95           # up within RECOVERY_DEADLINE_S
GOALS_AHEAD_MIN = 0.95             # goals within 45 deg of the initial heading, 10 s episodes
GOALS_ALL_MIN = 0.8                # goals in any direction, 10 s episodes
COMPOSITE_FALLS_MAX = 0.03         # episodes with a fall
BAND_LEAD_MIN = 0.6                # a band's steps on which its gait has the largest gating weight
ADVANTAGE_SE_MIN = 2.0             # the discovered pair over (2, 5), in paired standard errors


@dataclass(frozen=True)
class Bar:
    name: str
    metric: str            # the study summary's metric it bounds
    lo: float | None       # None: no lower bound
    hi: float | None       # None: no upper bound
    text: str

    def passes(self, value: float | None) -> bool:
        return value is not None and (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi)


def _expert_bars() -> list[Bar]:
    bars = [Bar(f"{e}: no falls", f"expert/{e}/fall_rate", None, 0.0, "no episode ends fallen") for e in EXPERTS]
    for gait in GAITS:
        least = GALLOP_CONTACT_MATCH_MIN if gait == "gallop" else CONTACT_MATCH_MIN
        bars.append(Bar(f"{gait}: contact match", f"expert/{gait}/contact_match", least, None,
                        f"contact match >= {least:g}"))
        bars.append(Bar(f"{gait}: speed", f"expert/{gait}/speed", GALLOP_SPEED_MIN_MS, None,
                        f"forward speed >= {GALLOP_SPEED_MIN_MS:g} m/s") if gait == "gallop" else
                    Bar(f"{gait}: speed", f"expert/{gait}/speed_error", -SPEED_TOLERANCE_MS, SPEED_TOLERANCE_MS,
                        f"forward speed within {SPEED_TOLERANCE_MS:g} m/s of its target"))
    bars.append(Bar("recovery: gets up", "expert/recovery/recovery_rate", RECOVERY_RATE_MIN, None,
                    f"up within {RECOVERY_DEADLINE_S:g} s in >= {RECOVERY_RATE_MIN:g} of episodes"))
    return bars


def _composite_bars() -> list[Bar]:
    bars = [Bar("composite: goals ahead", "composite/goal_reach_ahead", GOALS_AHEAD_MIN, None,
                f"goals within 45 deg ahead reached >= {GOALS_AHEAD_MIN:g} (10 s episodes)"),
            Bar("composite: all goals", "composite/goal_reach", GOALS_ALL_MIN, None,
                f"goals in any direction reached >= {GOALS_ALL_MIN:g} (10 s episodes)"),
            Bar("composite: falls", "composite/fall_rate", None, COMPOSITE_FALLS_MAX,
                f"episodes with a fall <= {COMPOSITE_FALLS_MAX:g}")]
    bars += [Bar(f"composite: {band} band led by {gait}", f"composite/lead_{band}", BAND_LEAD_MIN, None,
                 f"{gait} leads >= {BAND_LEAD_MIN:g} of the {band} band's steps")
             for band, gait in zip(BANDS, SWITCH_PATTERNS)]
    bars.append(Bar("discovered pair beats (2, 5)", "switch/advantage_se", ADVANTAGE_SE_MIN, None,
                    f">= {ADVANTAGE_SE_MIN:g} paired standard errors better on held-out episodes"))
    return bars


BARS: tuple[Bar, ...] = (*_expert_bars(), *_composite_bars())

__all__ = ["BARS", "Bar", "GAITS"]
