"""Observation layouts: named blocks in order, the one place that knows where a block lies.

A task builds its layout (`skill_layout`, `tasks.goal.goal_layout`) and writes
each block by name; policies, composites and saved-policy metadata read blocks
by name (`layout.slice("goal_xy")`, `layout.indices(names)`), so adding a block
changes the layout function and the code that fills it, nothing else.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property

from skillswitch.robot.constants import NUM_JOINTS

# What every task observes first: the paper's proprioceptive state.
STATE_BLOCKS = (("gravity_base", 3), ("ang_vel_base", 3), ("lin_vel_heading", 3),
                ("joint_pos_minus_nominal", NUM_JOINTS))


@dataclass(frozen=True)
class ObservationLayout:
    blocks: tuple[tuple[str, int], ...]

    @property
    def dim(self) -> int:
        return sum(size for _, size in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.blocks)

    def __contains__(self, name: str) -> bool:
        return name in self.names

    @cached_property
    def _slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.blocks:
            out[name] = slice(start, start + size)
            start += size
        return out

    def slice(self, name: str) -> slice:
        """Where block `name` lies in the observation (KeyError if this layout has none)."""
        if name not in self._slices:
            raise KeyError(f"observation layout {list(self.names)} has no block {name!r}")
        return self._slices[name]

    def indices(self, names: Iterable[str]) -> tuple[int, ...]:
        """The observation indices of blocks `names`, in the order given."""
        return tuple(i for name in names for i in range(self.slice(name).start, self.slice(name).stop))

    def to_list(self) -> list[list]:
        """`[[name, size], ...]`, as saved-policy metadata records it."""
        return [[name, size] for name, size in self.blocks]


def write_state(obs, layout: ObservationLayout, s) -> None:
    """Fill `layout`'s STATE_BLOCKS of `obs` (N, dim) from the RobotState `s`."""
    from skillswitch.robot.constants import NOMINAL_POSE

    obs[:, layout.slice("gravity_base")] = s.gravity_base
    obs[:, layout.slice("ang_vel_base")] = s.ang_vel_base
    obs[:, layout.slice("lin_vel_heading")] = s.lin_vel_heading
    obs[:, layout.slice("joint_pos_minus_nominal")] = s.joint_pos - NOMINAL_POSE


def skill_layout(periodic: bool, turning: bool = False, previous_action: bool = False) -> ObservationLayout:
    """A single skill's observation: the state, for periodic skills the clock (sin 2 pi phi,
    cos 2 pi phi), for turning experts the commanded yaw rate, and if asked the previous action."""
    return ObservationLayout(STATE_BLOCKS + (("phase_sin_cos", 2),) * periodic + (("yaw_rate_command", 1),) * turning
                             + (("previous_action", NUM_JOINTS),) * previous_action)
